"""Ahead-of-time compilation: fill the kernel cache before a robot or a sweep needs it.

``mecanum precompile`` (or :func:`precompile`) compiles, or loads from the cache, the
deployable parts with their default sizes: the :class:`~mecanum.control.controller.Controller`
of every compiled estimator, the robotpy drop-in (when robotpy-wpimath is installed), and
with ``simulator=True`` the simulator's loop for every compiled estimator on the paper's
benchmark. Scenario files add their own Controller (their vehicle, timing and history) and
simulation. Run it once on the machine that will run the code, after installing: numba's
cache is keyed by the installed sources, so a cache made elsewhere is not reused. On the
Python backend (:func:`mecanum.backend`) there is nothing to compile.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from . import _jit


def precompile(
    scenarios: Sequence[str] = (),
    simulator: bool = False,
    say: Callable[[str], None] = print,
) -> dict[str, float]:
    """Compile what is named in the module docstring; ``say`` gets one line per part.
    Returns the seconds each part took, by name."""
    from .control.controller import Controller
    from .estimation import registry
    from .params import VehicleParams
    from .scenario import load

    loaded = [(path, load(path)) for path in scenarios]  # a bad file: refused before any work
    times: dict[str, float] = {}
    if not _jit.COMPILED:
        say(f"nothing to compile: the kernels run as Python ({_jit.backend_description()})")
        return times

    def part(name: str, build: Callable[[], object]) -> None:
        t0 = time.perf_counter()
        build()
        times[name] = time.perf_counter() - t0
        say(f"{name}: ready in {times[name]:.1f} s")

    say(f"kernel cache: {_jit.cache_dir()}")
    for est in registry.names(compiled=True):
        part(f"Controller({est!r})", lambda est=est: Controller(VehicleParams(), estimator=est))
    try:
        import wpimath  # noqa: F401
    except ImportError:
        say("drop-in: skipped (robotpy-wpimath is not installed: pip install 'mecanum[wpilib]')")
    else:
        part("SlipAwareMecanumDrivePoseEstimator", _dropin)
    for path, sc in loaded:
        part(f"{path}: Controller", lambda sc=sc: _scenario_controller(sc))
        part(f"{path}: simulate", lambda sc=sc: _simulate_briefly(sc))
    if simulator:
        from . import slip, trajectory
        from .params import TimingParams
        from .scenario import Scenario

        for est in registry.names(compiled=True):
            sc = Scenario(
                trajectory=trajectory.benchmark(),
                slip=slip.scenario("varying"),
                estimator=est,
                timing=TimingParams(duration=0.05),
            )
            part(f"simulate({est!r})", lambda sc=sc: _simulate_briefly(sc))
    return times


def _dropin() -> None:
    from wpimath.geometry import Pose2d, Rotation2d, Translation2d
    from wpimath.kinematics import MecanumDriveKinematics, MecanumDriveWheelPositions

    from .wpilib import SlipAwareMecanumDrivePoseEstimator

    kin = MecanumDriveKinematics(
        Translation2d(0.3, 0.3),
        Translation2d(0.3, -0.3),
        Translation2d(-0.3, 0.3),
        Translation2d(-0.3, -0.3),
    )
    SlipAwareMecanumDrivePoseEstimator(kin, Rotation2d(0.0), MecanumDriveWheelPositions(), Pose2d())


def _scenario_controller(sc) -> None:
    from .control.controller import Controller
    from .estimation import registry

    if not registry.spec(sc.estimator, "estimator").compiled:
        return
    Controller(
        sc.vehicle,
        sc.timing,
        sc.servo,
        sc.position,
        sc.rectification,
        estimator=sc.estimator,
        kalman=sc.kalman,
        vision_period=sc.vision.period,
    )


def _simulate_briefly(sc) -> None:
    from dataclasses import replace

    from .sim import simulate

    simulate(replace(sc, timing=replace(sc.timing, duration=min(sc.timing.duration, 0.05))))
