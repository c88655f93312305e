"""The multi-rate simulator against the lifted LTI closed loop and control.forced_response."""

from __future__ import annotations

import control
import numpy as np

from mecanum.control.linear import lifted_closed_loop, linear_step_scenario
from mecanum.sim import simulate


def test_simulator_matches_forced_response_of_the_lifted_linear_loop():
    target = np.array([1.0, 0.5, 0.0])
    sc = linear_step_scenario(target, duration=10.0)
    res = simulate(sc)
    sys = lifted_closed_loop(sc.vehicle, sc.timing, sc.servo, sc.position)
    n = res.log.shape[0]
    t = np.arange(n) * sc.timing.position_period
    out = control.forced_response(sys, T=t, U=np.repeat(target[:, None], n, axis=1))
    y = np.asarray(out.outputs)
    np.testing.assert_allclose(res.column("x_true"), y[0], atol=1e-6)
    np.testing.assert_allclose(res.column("y_true"), y[1], atol=1e-6)
    np.testing.assert_allclose(res.column("theta_true"), y[2], atol=1e-6)
    assert abs(res.column("x_true")[-1] - 1.0) < 1e-3  # and it gets there
