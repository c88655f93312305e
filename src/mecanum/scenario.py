"""A scenario: everything one closed-loop run needs, as validated, frozen data.

:class:`Scenario` is what :func:`mecanum.sim.simulate` runs. TOML scenario files are read by
:func:`load` / :func:`from_dict` (schema in ``docs/scenario.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import MecanumError
from .params import (
    EncoderParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
)
from .slip import SlipProfile
from .slip import none as no_slip
from .trajectory import Trajectory

ESTIMATORS = (
    "oracle",
    "odometry",
    "rectified",
    "symptomatic",
    "preventive-paper",
    "preventive-per-wheel",
    "both",
    "kalman",
    "wpilib",
)
"""Estimator names. ``rectified`` takes the ``[rectification]`` section as written; the named
presets ``symptomatic``, ``preventive-paper``, ``preventive-per-wheel`` and ``both``
(symptomatic + per-wheel) override its ``symptomatic``/``preventive`` switches."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run. ``trajectory`` gives r(t), r_dot(t) (world frame)."""

    trajectory: Trajectory
    name: str = "scenario"
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    timing: TimingParams = field(default_factory=TimingParams)
    servo: ServoParams = field(default_factory=ServoParams)
    position: PositionParams = field(default_factory=PositionParams)
    slip: SlipProfile = field(default_factory=no_slip)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    vision: VisionParams = field(default_factory=VisionParams)
    estimator: str = "odometry"
    rectification: RectificationParams = field(default_factory=RectificationParams)
    log_period: float = 0.01
    """Log sample period, s (a multiple of the position period); 0 turns logging off."""

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise MecanumError(
                f"estimator.kind: expected one of {', '.join(ESTIMATORS)}, got {self.estimator!r}"
            )
        if not (self.log_period >= 0.0):
            raise MecanumError(f"output.log_period: expected >= 0 s, got {self.log_period!r}")

    @property
    def duration(self) -> float:
        """Simulated time, s: timing.duration, or the trajectory's end plus 5 s."""
        if self.timing.duration is not None:
            return self.timing.duration
        return self.trajectory.duration + 5.0

    def effective_rectification(self) -> RectificationParams:
        """The rectification settings the estimator name implies."""
        from dataclasses import replace

        r = self.rectification
        presets = {
            "oracle": (False, "off"),
            "odometry": (False, "off"),
            "symptomatic": (True, "off"),
            "preventive-paper": (False, "paper"),
            "preventive-per-wheel": (False, "per-wheel"),
            "both": (True, "per-wheel"),
        }
        if self.estimator in presets:
            sym, prev = presets[self.estimator]
            return replace(r, symptomatic=sym, preventive=prev)
        return r
