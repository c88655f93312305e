"""The multi-rate simulator against the lifted LTI closed loop and control.forced_response."""

from __future__ import annotations

import control
import numpy as np

from mecanum import (
    PositionParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
    trajectory,
)
from mecanum.control.linear import lifted_closed_loop
from mecanum.scenario import Scenario
from mecanum.sim import simulate

BIG = 1e9


def test_simulator_matches_forced_response_of_the_lifted_linear_loop():
    vehicle = VehicleParams(torque_limit=BIG, wheel_speed_limit=BIG)
    timing = TimingParams(duration=10.0)
    position = PositionParams(speed_limit=BIG, yaw_rate_limit=BIG)
    servo = ServoParams()
    target = np.array([1.0, 0.5, 0.0])
    res = simulate(
        Scenario(
            trajectory=trajectory.step(tuple(target)),
            vehicle=vehicle,
            timing=timing,
            position=position,
            servo=servo,
            estimator="oracle",
            vision=VisionParams(enabled=False),
            log_period=timing.position_period,
        )
    )
    sys = lifted_closed_loop(vehicle, timing, servo, position)
    n = res.log.shape[0]
    t = np.arange(n) * timing.position_period
    out = control.forced_response(sys, T=t, U=np.repeat(target[:, None], n, axis=1))
    y = np.asarray(out.outputs)
    np.testing.assert_allclose(res.column("x_true"), y[0], atol=1e-6)
    np.testing.assert_allclose(res.column("y_true"), y[1], atol=1e-6)
    np.testing.assert_allclose(res.column("theta_true"), y[2], atol=1e-6)
    assert abs(res.column("x_true")[-1] - 1.0) < 1e-3  # and it gets there
