"""The closed loop as one linear time-invariant system, where it is linear.

With no slip, no saturation (torque, wheel-speed and position-loop limits out of reach), the
oracle estimator and the heading held at 0 (so the world-to-body rotation is the identity),
the servo and the position loop are linear. The loop is multi-rate (servo every T_s, the
position loop every n·T_s holding its wheel references), so it is LTI when lifted to the
position period: with X = [theta; theta_dot; z] at the position samples,

    one servo tick, reference w held:  X⁺ = A1·X + B1·w
        A1 = [[A_d[:, :4], A_d[:, 4:] - B_d·h, B_d·k], [0, -I, I]],  B1 = [0; I]
    position loop:                    w_k = G·(r - C_p·theta_k),  G = (J/R_w)·diag(kp)
    lifted over n ticks:              X[k+1] = (A1^n - S·B1·G·C_p·E)·X[k] + S·B1·G·r
        S = Σ_{j<n} A1^j,  E selects theta,  output p = C_p·theta,  C_p = R_w·J^+.

:func:`lifted_closed_loop` returns it as a python-control discrete system (period T_p): what a
control engineer would simulate with ``control.forced_response``; the test suite checks that
the nonlinear multi-rate simulator reproduces it. python-control is not a run-time dependency
(the vehicle install stays lean): ``pip install 'mecanum[analysis]'`` for this module.
"""

from __future__ import annotations

import numpy as np

from ..errors import MecanumError
from ..params import PositionParams, ServoParams, TimingParams, VehicleParams
from .cascade import closed_matrix, lifted_parts, position_gains


def lifted_closed_loop(
    vehicle: VehicleParams,
    timing: TimingParams,
    servo: ServoParams,
    position: PositionParams,
):
    """The closed loop (reference pose r (3,) in, true pose p (3,) out) lifted to T_p, as a
    ``control.StateSpace`` (the position gains :func:`position_gains` resolves: the
    automatic ones when ``kp`` is None)."""
    try:
        import control
    except ImportError:
        raise MecanumError(
            "lifted_closed_loop: needs python-control (pip install 'mecanum[analysis]')"
        ) from None
    lift = lifted_parts(vehicle, timing, servo)
    kp = position_gains(vehicle, timing, servo, position)
    b_cl = lift.sb @ lift.j_over_r @ np.diag(kp)
    return control.ss(closed_matrix(lift, kp), b_cl, lift.c, np.zeros((3, 3)), lift.period)


def linear_step_scenario(target=(1.0, 0.0, 0.0), duration: float = 30.0):
    """A scenario on which the closed loop is linear: a step to ``target`` (heading 0), no
    slip, oracle estimator, no fixes, every limit out of reach (1e9), logged every position
    period. Simulate it and compare with ``control.forced_response`` of
    :func:`lifted_closed_loop` on its parameters."""
    from .. import trajectory
    from ..estimation import registry
    from ..params import VisionParams
    from ..scenario import Scenario

    big = 1e9
    timing = TimingParams(duration=duration)
    return Scenario(
        trajectory=trajectory.step(tuple(target)),
        vehicle=VehicleParams(torque_limit=big, wheel_speed_limit=big),
        timing=timing,
        position=PositionParams(speed_limit=big, yaw_rate_limit=big),
        servo=ServoParams(),
        estimator=registry.ORACLE,
        vision=VisionParams(enabled=False),
        log_period=timing.position_period,
    )
