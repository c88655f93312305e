"""The deployable Controller: the packed tick equals the simulator's tick on the same records,
every compiled registry estimator by name, named counters, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum import MecanumError
from mecanum.control.controller import Controller, controller_tick, make_controller
from mecanum.estimation import registry
from mecanum.estimation.family import make_estimator
from mecanum.layout import FIX_SIZE, Fix
from mecanum.params import (
    KalmanParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
)

V, T = VehicleParams(), TimingParams()


def _inputs(i: int):
    angles = np.array([1.0, 1.1, 0.9, 1.05]) * 2e-3 * i
    rates = np.array([2.0, 2.2, 1.8, 2.1])
    fix = (0.2, np.array([0.001, -0.002, 0.003])) if i in (300, 450) else None
    return angles, rates, np.array([0.05, 0.02, 0.1]), np.array([0.1, 0.0, 0.0]), fix


@pytest.mark.parametrize("name", registry.names(compiled=True))
def test_packed_tick_equals_the_simulators_tick(name: str) -> None:
    spec = registry.spec(name)
    rect = RectificationParams(symptomatic=True, preventive="paper")
    ctl = Controller(V, rectification=rect, estimator=name)
    est = make_estimator(spec, V, T, rect, KalmanParams(), 2.0)
    rec, _ = make_controller(V, T, ServoParams(), PositionParams(), est)
    fix_rec = np.zeros(FIX_SIZE)
    pose = np.array([0.01, 0.0, 0.02])
    for i in range(600):
        angles, rates, r, rd, fix = _inputs(i)
        kw = {"pose": pose} if spec.takes_pose else {}
        tau = ctl.tick(angles, rates, r, rd, fix, **kw)
        fix_rec[Fix.ARRIVED] = 0.0
        if fix is not None:
            fix_rec[Fix.ARRIVED], fix_rec[Fix.T] = 1.0, fix[0]
            fix_rec[Fix.X : Fix.THETA + 1] = fix[1]
        controller_tick(rec, i, angles, rates, fix_rec, r, rd, pose)
        np.testing.assert_array_equal(tau, rec.state[0]["tau"])
    np.testing.assert_array_equal(ctl.estimate, rec.state[0]["est"])
    want = {k: int(rec.estimator.counters[0][k]) for k in rec.estimator.counters.dtype.names}
    assert ctl.counters == want | {"bad_samples": 0, "bad_fixes": 0, "future_fixes": 0}
    assert ctl.time == pytest.approx(600 * T.servo_period)
    if (spec.uses_fixes and name != registry.RECTIFIED) or name == registry.RECTIFIED:
        assert np.any(np.abs(tau) > 0.0)


def test_counters_are_named_and_count_fixes() -> None:
    ctl = Controller(V, estimator=registry.BOTH)
    for i in range(600):
        angles, rates, r, rd, fix = _inputs(i)
        ctl.tick(angles, rates, r, rd, fix)
    assert ctl.counters["fixes_used"] == 2
    assert set(ctl.counters) == {
        "fixes_used",
        "fixes_rejected",
        "kappa_updates",
        "skid_skips",
        "short_skips",
        "late_fixes",
        "reanchors",
        "refused_updates",
        "kappa_resets",
        "future_fixes",
        "rollbacks",
        "kappa_fallbacks",
        "kappa_mean_uses",
        "model_switches",
        "bad_samples",
        "bad_fixes",
    }


def test_given_pose_estimators_need_the_pose() -> None:
    ctl = Controller(V, estimator=registry.ORACLE)
    with pytest.raises(MecanumError, match="pose"):
        ctl.tick(np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3))
    ctl.tick(np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), pose=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(ctl.estimate, [1.0, 2.0, 0.5])


def test_python_level_and_unknown_estimators_are_refused() -> None:
    with pytest.raises(MecanumError, match="runs in Python"):
        Controller(V, estimator=registry.WPILIB)
    with pytest.raises(MecanumError, match="estimator: expected one of"):
        Controller(V, estimator="nope")
