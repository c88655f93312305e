"""Closed-loop numbers of the control system (benchmark and step), seeded and deterministic."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mecanum import MecanumError, PositionParams, TimingParams, slip, trajectory
from mecanum.geometry import wrap_angle
from mecanum.scenario import Scenario
from mecanum.sim import LOG_COLUMNS, simulate


@functools.cache
def bench(estimator: str, slip_name: str):
    return simulate(
        Scenario(
            trajectory=trajectory.benchmark(),
            estimator=estimator,
            slip=slip.scenario(slip_name),
        )
    )


@pytest.mark.parametrize("estimator", ["oracle", "odometry"])
def test_benchmark_without_slip_tracks_to_millimetres(estimator):
    m = bench(estimator, "none").metrics
    assert m["tracking_position_rms_m"] <= 0.005  # measured 2.2 mm
    assert m["tracking_position_max_m"] <= 0.02  # measured 3.9 mm
    assert m["tracking_position_final_m"] <= 1e-6
    assert abs(m["tracking_heading_final_rad"]) <= 1e-6


def test_log_has_the_documented_columns_and_period():
    r = bench("oracle", "none")
    assert r.log.shape[1] == len(LOG_COLUMNS) == 37  # 10 pose, 4 x 5 wheel, 3 correction, 4 encoder
    np.testing.assert_allclose(np.diff(r.column("t")), 0.01, atol=1e-12)
    assert r.metrics["servo_steps"] == round(r.metrics["duration_s"] / 1e-3)


def test_heading_passes_pi_in_move_g_without_a_jump():
    r = bench("odometry", "none")
    th_ref = r.column("theta_ref")
    th_true = r.column("theta_true")
    assert th_ref[-1] == pytest.approx(2 * np.pi, abs=1e-12)
    assert th_true[-1] == pytest.approx(2 * np.pi, abs=1e-6)
    # the wrapped heading of the vehicle crosses +-pi during move G ...
    wrapped = wrap_angle(th_true)
    assert np.any(np.abs(np.diff(wrapped)) > np.pi)
    # ... but no logged error jumps
    for err in (
        wrap_angle(th_true - th_ref),
        wrap_angle(r.column("theta_est") - th_true),
        wrap_angle(r.column("theta_est") - th_ref),
    ):
        assert np.max(np.abs(np.diff(err))) < 0.01


def test_constant_slip_odometry_believes_on_course_while_falling_short():
    r = bench("odometry", "constant")
    est_vs_ref = np.hypot(
        r.column("x_est") - r.column("x_ref"), r.column("y_est") - r.column("y_ref")
    )
    assert est_vs_ref.max() <= 0.005  # the estimate stays on the reference
    assert r.metrics["tracking_position_final_m"] >= 0.3  # measured 0.496 m


def test_step_settles_to_its_estimate():
    r = simulate(
        Scenario(
            trajectory=trajectory.step((1.0, 0.0, 0.0)),
            estimator="odometry",
            slip=slip.scenario("constant"),
            position=PositionParams(speed_limit=0.4),
            timing=TimingParams(duration=30.0),
        )
    )
    assert abs(r.column("x_est")[-1] - 1.0) <= 1e-3
    # with 5 % slip and no fix the vehicle stops 5 cm short
    assert r.column("x_true")[-1] == pytest.approx(0.95, abs=1e-3)
    # the position loop saturates the commanded speed at 0.4 m/s
    v = np.diff(r.column("x_true")) / 0.01
    assert v.max() <= 0.4 * 1.001


def test_periods_not_multiple_of_servo_period_are_refused():
    with pytest.raises(MecanumError, match=r"timing\.position_period"):
        TimingParams(position_period=0.0105)
    with pytest.raises(MecanumError, match=r"vision\.period"):
        from mecanum import VisionParams

        simulate(
            Scenario(
                trajectory=trajectory.step((0.1, 0, 0)),
                vision=VisionParams(period=0.0015 + 1.0),
                timing=TimingParams(duration=2.0),
            )
        )


def test_integer_tick_schedule_has_no_drift_over_an_hour():
    r = simulate(
        Scenario(
            trajectory=trajectory.step((0.0, 0.0, 0.0)),
            estimator="symptomatic",
            timing=TimingParams(duration=3600.0),
            log_period=0.0,
        )
    )
    assert r.metrics["servo_steps"] == 3_600_000
    # fixes at exactly k * 3 s
    np.testing.assert_array_equal(r.fixes[:, 0], 3.0 * np.arange(1, 1201))
