"""The paper's claims about position rectification (section IV), as closed-loop numbers."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mecanum import (
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
    slip,
    trajectory,
)
from mecanum.control.servo import VelocityServo, design
from mecanum.estimation.rectification import RectifiedOdometry
from mecanum.kinematics import inverse
from mecanum.plant import KinematicSlipPlant
from mecanum.scenario import Scenario
from mecanum.sim import simulate

SLIPS = ("constant", "uneven", "varying")


@functools.cache
def bench(
    estimator: str,
    slip_name: str,
    tf: float = 4.0,
    period: float = 3.0,
    heading_feedback: bool = True,
):
    return simulate(
        Scenario(
            trajectory=trajectory.benchmark(),
            estimator=estimator,
            slip=slip.scenario(slip_name),
            rectification=RectificationParams(
                lowpass_time_constant=tf, heading_feedback=heading_feedback
            ),
            vision=VisionParams(period=period),
            log_period=0.01,
        )
    )


def test_nothing_is_rectified_before_the_first_fix():
    odo = bench("odometry", "constant")
    for est in ("symptomatic", "preventive-paper", "preventive-per-wheel", "both"):
        r = bench(est, "constant")
        before = r.column("t") < 3.0
        for c in ("x_est", "y_est", "theta_est", "x_true", "kappa1", "kappa3"):
            np.testing.assert_array_equal(r.column(c)[before], odo.column(c)[before])
        after = r.column("t") > 3.5  # from the first fix on, the vehicle is steered elsewhere
        moved = np.hypot(
            r.column("x_true") - odo.column("x_true"), r.column("y_true") - odo.column("y_true")
        )
        assert np.max(moved[after]) > 0.01


def _straight_run(rect: RectificationParams, s: float, seconds: float, fixes_at=()):
    """Wheels driven at a constant forward rate through the plant; the rectifier fed every
    millisecond, fixes of the true pose at ``fixes_at``. Returns per-sample arrays."""
    v = VehicleParams()
    t_s = 1e-3
    plant = KinematicSlipPlant(v, slip.constant((s, s, s, s)), t_s)
    est = RectifiedOdometry(v, rect, t_s)
    w = inverse(v, (0.3, 0.0, 0.0))
    servo = VelocityServo(design(v, ServoParams(), t_s), v.torque_limit)
    fix_ticks = {round(f / t_s) for f in fixes_at}
    state = est.record.state[0]
    corr, held, kappa = [], [], []
    for i in range(1, round(seconds / t_s) + 1):
        tau = servo.step(plant.wheel_rates, w)
        plant.step(tau, t_s)
        est.encoder(i * t_s, plant.wheel_angles)
        if i in fix_ticks:
            est.fix(i * t_s, plant.pose)
        corr.append(state["corr"].copy())
        held.append(state["held"].copy())
        kappa.append(est.kappa)
    return np.array(corr), np.array(held), np.array(kappa), fix_ticks


def test_correction_moves_monotonically_towards_the_held_error_without_overshoot():
    rect = RectificationParams(symptomatic=True, lowpass_time_constant=4.0)
    corr, held, _, _ = _straight_run(rect, 0.05, 12.0, fixes_at=(3.0, 6.0, 9.0))
    assert np.all(corr[: 3000 - 1] == 0.0)  # nothing before the first fix
    dist = held - corr
    for a, b in ((3000, 6000), (6000, 9000), (9000, 12000)):
        seg = dist[a - 1 : b - 1, 0]  # x component, from the fix at a to the next
        assert seg[0] < -0.01  # the vehicle fell short: vision x below odometry x
        assert np.all(seg < 0)  # never crosses the held error: no overshoot
        assert np.all(np.diff(np.abs(seg)) < 0)  # strictly approaching it
        step = np.abs(np.diff(corr[a - 1 : b - 1, 0]))
        assert step.max() <= (1 - np.exp(-1e-3 / 4.0)) * abs(seg[0]) * (1 + 1e-9)


def test_estimate_has_no_jump_at_a_fix():
    # largest change of the estimate between servo samples, minus the vehicle's own motion
    for est in ("symptomatic", "both"):
        for s in SLIPS:
            m = bench(est, s).metrics
            assert m["max_estimate_jump_m"] <= 0.4 * 1e-3  # below v_max * T_s


@pytest.mark.parametrize("mode", ["paper", "per-wheel"])
def test_preventive_factor_converges_to_one_minus_slip_after_three_fixes(mode):
    s = 0.05
    rect = RectificationParams(preventive=mode)
    _, _, kappa, _ = _straight_run(rect, s, 9.5, fixes_at=(3.0, 6.0, 9.0))
    k_after = kappa[9000]  # just after the third fix
    np.testing.assert_allclose(k_after, 1 - s, rtol=0.01)


@pytest.mark.parametrize("s", SLIPS)
def test_both_beat_symptomatic_alone(s):
    both = bench("both", s).metrics["tracking_position_rms_m"]
    sym = bench("symptomatic", s).metrics["tracking_position_rms_m"]
    assert both < sym


def test_varying_benchmark_with_both_rectifications():
    m = bench("both", "varying").metrics
    assert m["tracking_position_rms_m"] <= 0.05  # measured 4.6 cm
    assert m["tracking_position_final_m"] <= 0.02  # measured 0.5 cm


def test_constant_benchmark_with_both_rectifications():
    m = bench("both", "constant").metrics
    assert m["tracking_position_rms_m"] <= 0.015  # measured 1.0 cm


def test_kappa_is_logged_and_used():
    r = bench("both", "uneven")
    k2 = r.column("kappa2")
    assert k2[0] == 1.0
    assert abs(k2[-1] - (1 - 0.08)) < 0.02  # the slippiest wheel is learned


def test_the_shortest_lowpass_time_constant_tracks_best_at_every_vision_period():
    """The paper's closing remark: good T_f depend heavily on the vision period. For the
    tracking error they no longer do here: ``both``, varying slip, ideal fixes, the shortest
    T_f of the grid tracks best at a 1 s and a 6 s period, in the paper's form (p_odo + c, no
    heading feedback) and with feedback. (In the paper's form the best T_f at 6 s was 2 s
    while the per-wheel learner's regressor left out the heading a factor turns: a
    correction fighting a wrongly learned kappa wanted smoothing. With it, 0.25 s: 34.7 mm
    against 38.8 before.) What grows with the period is the T_f the smoothness of the
    estimate needs (the next test)."""
    grid = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)

    def best(period, feedback=False):
        rms = [
            bench("both", "varying", tf, period, feedback).metrics["tracking_position_rms_m"]
            for tf in grid
        ]
        return grid[int(np.argmin(rms))]

    assert best(6.0) == best(1.0) == 0.25
    assert best(6.0, True) == best(1.0, True) == 0.25


def test_smooth_correction_needs_a_longer_time_constant_for_a_longer_vision_period():
    """Symptomatic only: the shortest T_f whose estimate never jumps by more than 0.1 mm per
    servo sample grows with the vision period (more drift accumulates between fixes)."""
    grid = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)

    def shortest_smooth(period):
        for tf in grid:
            if bench("symptomatic", "varying", tf, period).metrics["max_estimate_jump_m"] <= 1e-4:
                return tf
        return np.inf

    assert shortest_smooth(1.0) < shortest_smooth(3.0)


def test_step_response_with_both_settles_faster_than_symptomatic():
    def run(est, rect):
        return simulate(
            Scenario(
                trajectory=trajectory.step((1.0, 0.0, 0.0)),
                estimator=est,
                rectification=rect,
                slip=slip.scenario("constant"),
                position=PositionParams(speed_limit=0.4),
                timing=TimingParams(duration=30.0),
            )
        )

    sym = run("symptomatic", RectificationParams(lowpass_time_constant=4.0))
    both = run("rectified", RectificationParams(symptomatic=True, preventive="paper"))
    t = sym.column("t")
    e_sym = np.abs(sym.column("x_true") - 1.0)
    e_both = np.abs(both.column("x_true") - 1.0)
    # no rectification in the first 3 s: the vehicle stops 5 % short of what it believes
    assert e_sym[t < 3.0].min() > 0.05 - 0.01
    late = t > 9.0
    assert np.all(e_both[late] <= e_sym[late] + 1e-9)
    assert e_both[-1] < 1e-3


def test_skid_detector_ignores_rigid_motion_and_flags_a_spinning_wheel():
    from mecanum.estimation.skid import skid_step

    v = VehicleParams()
    for twist in ((0.4, 0.0, 0.0), (0.0, 0.3, 0.0), (0.2, -0.1, 0.5), (0.0, 0.0, -0.5)):
        d = inverse(v, twist) * 1e-3
        acc = np.zeros(3)
        assert not any(skid_step(acc, d, 0.2, 0.0, 10) for _ in range(50))
    d = inverse(v, (0.4, 0.0, 0.0)) * 1e-3
    d[0] *= 3.0  # front-left spins on the floor
    acc = np.zeros(3)
    flags = [skid_step(acc, d, 0.2, 0.0, 10) for _ in range(50)]
    assert flags == [i % 10 == 9 for i in range(50)]  # one verdict per block of 10


def test_skid_noise_bound_by_hand():
    """Quantisation: sum of half a count per wheel; noise: z(1e-6 two-sided) = 4.8916."""
    from mecanum.estimation.skid import noise_bound

    q = 2 * np.pi / 256
    assert noise_bound((256,) * 4, 0.0, 1e-6) == pytest.approx(2 * q)
    assert noise_bound((0, 0, 0, 0), 1e-3, 1e-6) == pytest.approx(
        4.8916 * np.sqrt(2) * 1e-3, rel=1e-4
    )
    assert noise_bound((0, 4096, 0, 0), 0.0, 1e-6) == pytest.approx(np.pi / 4096)


@pytest.mark.parametrize("mode", ["paper", "per-wheel"])
def test_a_skid_teaches_nothing(mode):
    """Wheel 1 spins (its encoder runs 3x) while the vehicle moves rigidly forward: the guarded
    learner skips the interval; an unguarded one reads the spin as a smaller radius."""
    v = VehicleParams()
    w = inverse(v, (0.3, 0.0, 0.0))

    def run(threshold):
        rect = RectificationParams(preventive=mode, skid_threshold=threshold)
        est = RectifiedOdometry(v, rect, 1e-3)
        theta = np.zeros(4)
        x = 0.0
        for i in range(1, 3001):
            step = w * 1e-3
            if 1000 <= i < 1500:
                step = step.copy()
                step[0] *= 3.0
            theta += step
            x += 0.3e-3
            est.encoder(i * 1e-3, theta)
        est.fix(3.0, (x, 0.0, 0.0))
        return est.kappa, est.counters

    kappa, counters = run(0.2)
    assert counters["skid_skips"] == 1  # one skid skip
    np.testing.assert_array_equal(kappa, 1.0)
    kappa_unguarded, _ = run(1e3)
    assert kappa_unguarded.min() < 0.95  # the spin is read as a radius change


def test_a_forced_re_anchor_returns_kappa_to_the_calibration() -> None:
    """The per-wheel learner warm-started at kappa 0.9..0.96 meets fixes 1 m off on
    alternating sides (they never agree): after ``max_rejections`` (3) rejections the next
    one re-anchors by force, and kappa goes back to the calibration's, not to 1."""
    from mecanum.calibration import Calibration, apply
    from mecanum.estimation.rectification import RectifiedOdometry
    from mecanum.kinematics import inverse
    from mecanum.params import RectificationParams, VehicleParams

    v = VehicleParams()
    cal = (0.9, 0.92, 0.94, 0.96)
    est = RectifiedOdometry(v, RectificationParams(preventive="per-wheel"), 1e-3)
    apply(est.record, Calibration(cal, None, "preventive-per-wheel"))
    w = inverse(v, (0.4, 0.0, 0.0)) * 1e-3
    theta = np.zeros(4)
    used = []
    for i in range(1, 4001):
        theta = theta + w
        est.encoder(i * 1e-3, theta)
        if i % 1000 == 0:
            used.append(est.fix(i * 1e-3, (est.estimate[0], (-1.0) ** (i // 1000), 0.0)))
    assert used == [False, False, False, True] and est.counters["reanchors"] == 1
    np.testing.assert_array_equal(est.kappa, cal)
