"""Slip learning that holds on floors it was not tuned for: skid detection that knows its
encoders, fixes that are doubted, estimators that never stay lost, headings on the circle,
learners that cannot make things worse, and the oracle that knows the slip."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mecanum.estimation import registry
from mecanum.estimation.doubt import (
    AGREED,
    DOUBT_WIDTH,
    FORCED,
    KEEP,
    Doubt,
    allowance,
    doubt_step,
    growth_rate,
    on_reject,
    on_use,
    remember,
    undo_fits,
    undone_pose,
)
from mecanum.estimation.rectification import NO_DRIFT, RectifiedOdometry
from mecanum.kinematics import inverse, jacobian_pinv
from mecanum.layout import LOG_COLUMNS
from mecanum.params import RectificationParams, VehicleParams
from mecanum.scenario import from_dict
from mecanum.sim import simulate

V = VehicleParams()
BENCH = {"kind": "benchmark"}


def _run(est: str, **sections) -> object:
    data = {"name": "t", "trajectory": BENCH, "estimator": {"kind": est}, **sections}
    return simulate(from_dict(data))


# ------------------------------------------------------------------ the doubt test by hand


def test_budgets_by_hand() -> None:
    """Straight ahead, every wheel turning a rad: each wheel's (x, y) column of R_w·J^+ has
    length sqrt(2)·R_w/4 and its heading entry R_w/(4·(L + l)), so b_p = sqrt(2)·R_w·a and
    b_θ = R_w·a/(L + l)."""
    jp_r = V.wheel_radius * jacobian_pinv(V)
    d = np.zeros(DOUBT_WIDTH)
    a = 0.3
    doubt_step(d, jp_r, np.full(4, a))
    assert d[Doubt.BP] == pytest.approx(math.sqrt(2) * V.wheel_radius * a)
    assert d[Doubt.BTH] == pytest.approx(V.wheel_radius * a / V.lever)
    al = np.zeros(3)
    allowance(d, 0.1, al)
    assert al[0] == al[1] == pytest.approx((0.1 * math.sqrt(2) * V.wheel_radius * a) ** 2)
    on_use(d)
    allowance(d, 0.1, al)
    assert np.all(al == 0.0)  # the allowance restarts at every used fix


def _reject(d, nu, est=(0.0, 0.0, 0.0), t=None):
    """on_reject of a fix est + nu (R = (10 mm)², (10 mrad)², drift 0.05, 99.9 % gate, at
    most 3 rejections in a row) captured at t s (default: 3 s after the last rejected)."""
    est = np.asarray(est, dtype=float)
    nu = np.asarray(nu, dtype=float)
    if t is None:
        t = d[Doubt.REJ_T] + 3.0
    return on_reject(d, nu, est, est + nu, t, 0.01**2, 0.01**2, 0.05, 16.27, 3)


def test_two_rejections_agree_only_when_they_say_the_same() -> None:
    d = np.zeros(DOUBT_WIDTH)
    # the first rejection is recorded, never accepted
    assert _reject(d, [0.5, 0.0, 0.0]) == KEEP
    # a second fix 2 cm from the first (no motion in between): agrees (20 mm < 4σ·sqrt(2)·10 mm)
    assert _reject(d, [0.52, 0.0, 0.0]) == AGREED
    d = np.zeros(DOUBT_WIDTH)
    _reject(d, [0.5, 0.0, 0.0])
    # an outlier the other way: no agreement, and a smaller one in another direction neither
    assert _reject(d, [-0.6, 0.3, 0.0]) == KEEP
    assert _reject(d, [0.0, 0.3, 0.0]) == KEEP
    # a larger error within 10 degrees of the last one: a growing error, the estimator is
    # lost; 20 degrees off is not (two 1 m outliers point within 30 degrees one time in 12)
    d[Doubt.REJECTED] = 1
    saved = d.copy()
    assert _reject(d, [0.45 * math.sin(0.35), 0.45 * math.cos(0.35), 0.0]) == KEEP
    d = saved
    assert _reject(d, [0.05, 0.45, 0.0]) == AGREED
    # after max_rejections in a row, the next one re-anchors by force
    d = np.zeros(DOUBT_WIDTH)
    for k in range(3):
        assert _reject(d, [(-1) ** k * 1.0, 0.0, 0.0]) == KEEP
    assert _reject(d, [5.0, 5.0, 0.0]) == FORCED


def test_rejections_close_together_neither_agree_nor_force_a_re_anchor() -> None:
    # a camera at 10 Hz: two outliers 0.1 s apart that say the same are not tested for
    # agreement (AGREE_MIN_S 0.5 s), and three more in a row within 0.4 s do not force
    # a re-anchor (FORCE_MIN_S 1 s); the same fixes 0.5 s and 1 s on do
    d = np.zeros(DOUBT_WIDTH)
    assert _reject(d, [0.5, 0.0, 0.0], t=10.0) == KEEP
    assert _reject(d, [0.52, 0.0, 0.0], t=10.1) == KEEP  # would agree, seconds apart
    assert _reject(d, [0.52, 0.0, 0.0], t=10.5) == AGREED  # the kept one is still 10.0's
    d = np.zeros(DOUBT_WIDTH)
    for k, t in enumerate((10.0, 10.1, 10.2, 10.3, 10.4)):
        assert _reject(d, [(-1) ** k * 1.0, 0.0, 0.0], t=t) == KEEP
    assert d[Doubt.REJECTED] == 5
    assert _reject(d, [5.0, 5.0, 0.0], t=10.9) == KEEP  # 5 in a row, but 0.9 s
    assert _reject(d, [5.0, -5.0, 0.0], t=11.0) == FORCED


def test_a_heading_error_does_not_stop_two_true_fixes_agreeing() -> None:
    """The estimator is at (1, 0) heading 0.3 rad, the vehicle at (1.2, 0.1) heading 0; it
    drives 1 m straight ahead: the fixes move 1 m along world x, the estimator 1 m along its
    own heading. The world-frame innovations differ by 2·sin(0.15) = 0.30 m (the old test
    refused), the
    motion seen from each start pose is the same 1 m ahead: they agree. Two outliers 0.3 m
    apart after the same motion do not."""
    d = np.zeros(DOUBT_WIDTH)
    est1, fix1 = np.array([1.0, 0.0, 0.3]), np.array([1.2, 0.1, 0.0])
    est2 = est1 + np.array([math.cos(0.3), math.sin(0.3), 0.0])
    fix2 = fix1 + np.array([1.0, 0.0, 0.0])
    args = (0.01**2, 0.01**2, 0.05, 16.27, 3)
    assert on_reject(d, fix1 - est1, est1, fix1, 3.0, *args) == KEEP
    d[Doubt.BP] += math.sqrt(2) * 1.0  # the budget of 1 m straight ahead
    nu1, nu2 = fix1 - est1, fix2 - est2
    assert math.hypot(*(nu2 - nu1)[:2]) == pytest.approx(2 * math.sin(0.15), abs=1e-9)
    saved = d.copy()
    assert on_reject(d, nu2, est2, fix2, 6.0, *args) == AGREED
    d = saved
    stray = fix2 - np.array([0.0, 0.3, 0.0])
    assert on_reject(d, stray - est2, est2, stray, 6.0, *args) == KEEP


def test_undone_pose_by_hand() -> None:
    """The last used fix moved the estimate from (1, 0, 0) to (1, 1, pi/2); since then the
    estimate moved 0.5 m along its +x (world +y): (1, 1.5, pi/2). Undone: the same 0.5 m
    along the old heading, from (1, 0, 0): (1.5, 0, 0)."""
    d = np.zeros(DOUBT_WIDTH)
    out = np.full(3, 7.0)
    assert not undone_pose(d, np.array([1.0, 1.5, math.pi / 2]), out)
    assert np.all(out == 7.0)  # nothing to undo before the first used fix
    remember(d, np.array([1.0, 0.0, 0.0]), np.array([1.0, 1.0, math.pi / 2]), 4.0)
    assert undone_pose(d, np.array([1.0, 1.5, math.pi / 2]), out)
    np.testing.assert_allclose(out, [1.5, 0.0, 0.0], atol=1e-12)
    # only a fix that fits the undone estimate better than the undone fix fitted its own
    assert undo_fits(d, 3.9) and not undo_fits(d, 4.0)
    remember(d, np.zeros(3), np.zeros(3), math.inf)  # a re-anchor: any better fit undoes it
    assert undo_fits(d, 1e6)


# ------------------------------------------------------------------ skid detection


@pytest.mark.parametrize(
    "encoder", [{"counts_per_rev": 256}, {"counts_per_rev": 4096}, {"noise_rad": 1e-3}]
)
@pytest.mark.parametrize("est", [registry.KALMAN, registry.PREVENTIVE_PER_WHEEL])
def test_quantisation_and_noise_are_not_skids(encoder, est) -> None:
    """Slip-free runs: the false-alarm rate is 1e-6 per 50 ms block (about 1,000 blocks per
    run), so no interval may be skipped for a skid; the detector of the previous version
    (threshold blind to the sensor) skipped 16 of 17 intervals at 256 counts/rev."""
    r = _run(est, encoder=encoder, vision={"period": 3.0})
    assert r.counters["skid_skips"] == 0
    assert r.counters["kappa_updates"] == r.counters["fixes_used"] > 10


def test_a_locked_wheel_on_the_traction_plant_is_a_skid() -> None:
    """Wheel 1 braked for 3 s while the others drive: its encoder stops, the vehicle keeps
    going; the redundancy residual flags it and the interval teaches the factors nothing."""
    r = _run(
        registry.KALMAN,
        plant={"kind": "traction", "friction": 0.6},
        encoder={"counts_per_rev": 4096},
        faults={"locked_wheel": 1, "locked_start": 4.0, "locked_end": 7.0},
        vision={"period": 3.0},
    )
    assert r.counters["skid_skips"] >= 1


# ------------------------------------------------------------------ doubt in closed loop


@pytest.mark.parametrize("est", registry.names(uses_fixes=True, compiled=True))
def test_outliers_of_1_m_cost_little(est) -> None:
    """20 % outliers of 1 m: every compiled estimator that uses fixes stays within 2x of its
    clean run (the previous version: `both` 2,826 mm, 60x)."""
    if est == registry.RECTIFIED:
        pytest.skip("the section as written: no rectification by default")
    clean = _run(est, slip={"kind": "varying"}, vision={"period": 3.0, "seed": 5})
    dirty = _run(
        est,
        slip={"kind": "varying"},
        vision={"period": 3.0, "outliers": 0.2, "outlier_size": 1.0, "seed": 5},
    )
    assert dirty.counters["fixes_rejected"] >= 2
    ratio = dirty.metrics["tracking_position_rms_m"] / clean.metrics["tracking_position_rms_m"]
    assert ratio <= 2.0


@pytest.mark.parametrize("est", [registry.KALMAN, registry.BOTH, registry.PREVENTIVE_PAPER])
def test_an_outlier_the_gate_let_through_is_undone_by_the_next_fix(est) -> None:
    """Uneven slip, 20 % outliers of 1 m, seed 11: after a true fix at 6 s, three outliers
    in a row (9, 12, 15 s); the third arrives 9 s after the last used fix, when the gate's
    allowance is wide, and is used. The true fix at 18 s fails the gate against that
    estimate but passes without the outlier: the outlier is undone (a rollback) and the
    estimate is back on the true pose. Without the roll-back the true fixes were refused
    until 24 s (kalman 383 mm RMS against 6.8 mm clean)."""

    def run(outliers: float) -> object:
        vision = {"period": 3.0, "outliers": outliers, "outlier_size": 1.0, "seed": 11}
        slip = {"kind": "constant", "values": [0.05] * 4}
        return _run(est, slip=slip, vision=vision, output={"log_period": 0.01})

    r, clean = run(0.2), run(0.0)
    ft = r.fix_table
    off = np.hypot(ft["x_fix"] - ft["x_true"], ft["y_fix"] - ft["y_true"])
    outlier = off > 0.5
    assert list(np.flatnonzero(outlier)[:4]) == [0, 2, 3, 4]  # the seed's draw
    assert list(ft["verdict"]).count("rollback") == r.counters["rollbacks"] >= 1
    assert ft["verdict"][5] == "rollback" and not outlier[5]

    def err(res: object, t: float) -> float:
        k = int(np.searchsorted(res.column("t"), t))
        c = res.column
        return math.hypot(c("x_est")[k] - c("x_true")[k], c("y_est")[k] - c("y_true")[k])

    # 4 s after the roll-back the estimate is as good as the clean run's, give or take 20 mm
    # (the clean run used the fixes at 9-15 s; this one had only the true fix at 6 s;
    # preventive-paper's estimate is its odometry, which no fix moves)
    t = ft["t_arrival"][5] + 4.0
    if est != registry.PREVENTIVE_PAPER:
        assert err(r, t) <= err(clean, t) + 0.02
    # and no true fix after it is refused
    later = ~outlier & (np.arange(len(ft)) > 5)
    assert set(ft["verdict"][later]) <= {"accepted"}


@pytest.mark.parametrize("est", [registry.KALMAN, registry.SYMPTOMATIC])
def test_a_frozen_encoder_does_not_leave_the_estimator_lost(est) -> None:
    """Wheel 2's encoder freezes for 10 s: the estimate runs away and the true fixes are
    rejected, then re-anchor it; 20 s later the estimate is back within 50 mm (the previous
    Kalman filter rejected every later fix and ended metres off)."""
    r = _run(
        est,
        slip={"kind": "varying"},
        vision={"period": 3.0},
        faults={"stuck_wheel": 2, "stuck_start": 10.0, "stuck_end": 20.0},
    )
    assert r.counters["reanchors"] >= 1
    t = r.column("t")
    err = np.hypot(r.column("x_est") - r.column("x_true"), r.column("y_est") - r.column("y_true"))
    assert err[np.searchsorted(t, 19.0)] > 1.0  # it was lost
    assert err[t > 40.0].max() < 0.05


def test_a_wet_patch_costs_the_kalman_filter_no_exact_fix() -> None:
    """One wheel at s = 0.3 for 5 s: every exact fix is used (the previous gate rejected
    two and the filter dead-reckoned for 6 s)."""
    table = [[0, 0, 0, 0, 0], [11, 0, 0, 0, 0], [11, 0, 0.3, 0, 0], [16, 0, 0.3, 0, 0]]
    table += [[16, 0, 0, 0, 0]]
    r = _run(registry.KALMAN, slip={"kind": "table", "table": table}, vision={"period": 3.0})
    assert r.counters["fixes_rejected"] == 0
    assert r.metrics["tracking_position_rms_m"] < 0.04


def test_future_stamped_fixes_are_refused_and_counted() -> None:
    r = _run(
        registry.KALMAN,
        vision={"period": 3.0},
        faults={"future_fraction": 1.0, "future_offset": 1.0},
    )
    assert r.counters["fixes_used"] == 0
    assert r.counters["future_fixes"] == int(r.fixes[:, 1].sum()) > 10


# ------------------------------------------------------------------ headings on the circle


def test_symptomatic_heading_correction_turns_the_short_way() -> None:
    """30 turns in place with 5 % slip: the odometry's heading error passes pi many times.
    The held error is tracked as an angle difference, so the correction never swings the
    long way round; the vehicle ends on its target (the previous version: 5.3 m off)."""
    moves = {"kind": "moves", "moves": [{"kind": "rotate", "to": 60 * math.pi}]}
    r = simulate(
        from_dict(
            {
                "name": "spin",
                "trajectory": {**moves, "omega_max": 1.0, "alpha_max": 1.0},
                "slip": {"kind": "constant"},
                "vision": {"period": 3.0},
                "estimator": {"kind": registry.SYMPTOMATIC},
                "timing": {"duration": 220.0},
            }
        )
    )
    assert r.metrics["tracking_position_final_m"] < 0.05
    assert abs(math.remainder(r.final_pose[2] - 60 * math.pi, 2 * math.pi)) < 0.05


# ------------------------------------------------------------------ learners cannot make it worse


def test_a_kappa_that_fits_the_next_interval_worse_than_one_is_refused() -> None:
    """Interval 1 slips 10 % (kappa learns ~0.9); interval 2 does not slip at all: kappa =
    0.9 explains it worse than the kappa before that update (1) did, so it is refused (back
    to 1) before the next update. (Without the long-run mean, which, one fifth of the way to
    0.9, would be the kappa in use: tested below.)"""
    rect = RectificationParams(preventive="paper", gate_chi2=1e6, mean_gain=0.0)
    est = RectifiedOdometry(V, rect, 1e-3)
    w = inverse(V, (0.4, 0.0, 0.0)) * 1e-3
    theta = np.zeros(4)
    x = 0.0
    for i in range(1, 6001):
        theta += w
        x += 0.4e-3 * (0.9 if i <= 3000 else 1.0)
        est.encoder(i * 1e-3, theta)
        if i in (3000, 6000):
            assert est.fix(i * 1e-3, (x, 0.0, 0.0))
            if i == 3000:
                assert est.kappa == pytest.approx(np.full(4, 0.9), abs=1e-6)
    assert est.counters["refused_updates"] == 1
    np.testing.assert_allclose(est.kappa, 1.0, atol=1e-6)  # refused, then re-learned: 1


def _straight_drive(rect: RectificationParams, slip: float, fixes):
    """A rectifier for ``rect`` on a straight drive at 0.4 m/s (body x; the odometry sees
    heading 0), the vehicle losing ``slip`` of it; a fix every 3 s (1.2 m), the k-th at
    ``fixes[k](s)`` (s: the distance truly travelled, m). Returns the rectifier and the
    kappa in use after each fix."""
    est = RectifiedOdometry(V, rect, 1e-3)
    w = inverse(V, (0.4, 0.0, 0.0)) * 1e-3
    theta = np.zeros(4)
    s = 0.0
    in_use = []
    for k, fix_at in enumerate(fixes):
        for i in range(3000 * k + 1, 3000 * (k + 1) + 1):
            theta += w
            s += 0.4e-3 * (1.0 - slip)
            est.encoder(i * 1e-3, theta)
        assert est.fix(3000 * (k + 1) * 1e-3, fix_at(s))
        in_use.append(est.kappa[0])
    return est, in_use


def _straight_paper_learner(slip: float, intervals: int, heading: float = 0.0):
    """The paper learner on :func:`_straight_drive`, the vehicle truly along ``heading``
    rad, exact fixes, without the long-run mean (its own test is below): (the learner, the
    kappa in use after each fix)."""

    def fix(s):
        return (s * math.cos(heading), s * math.sin(heading), heading)

    rect = RectificationParams(preventive="paper", gate_chi2=1e6, mean_gain=0.0)
    return _straight_drive(rect, slip, [fix] * intervals)


def test_a_small_slip_waits_for_out_of_sample_evidence() -> None:
    """2 % slip on a straight 1.2 m interval: the nominal misfit 0.024² = 5.76e-4 m² is below
    what the fix noise alone may give it (one noise unit, NOISE_RESIDUAL·2·(2·0.01² +
    (0.55·0.01)²) = 1.7408e-3 m²), so after fix 1 the learned 0.98 is not used (score
    1.165e-3). Fix 2: 0.98 predicted interval 2 exactly, 1 missed by 5.76e-4: score
    0.8·1.165e-3 - 5.76e-4 = 3.56e-4, still 1. Fix 3: 0.8·3.56e-4 - 5.76e-4 = -2.91e-4,
    not yet a quarter of a noise unit (LEARNED_MARGIN: -4.35e-4) below 0: still 1. Fix 4:
    0.8·-2.91e-4 - 5.76e-4 = -8.09e-4: 0.98 from then on."""
    est, in_use = _straight_paper_learner(0.02, 4)
    assert in_use == pytest.approx([1.0, 1.0, 1.0, 0.98], abs=1e-9)
    assert est.counters["kappa_fallbacks"] == 3


def test_the_first_intervals_own_evidence_counts_as_one_noise_unit() -> None:
    """Interval 1 slips 10 %: the nominal misfit 0.12² = 0.0144 m² is far beyond the fix
    noise's 1.7408e-3, so 0.9 is used at once, but the score is -1.7408e-3 (one noise unit),
    not 1.7408e-3 - 0.0144 = -0.012659: the evidence is in-sample. Interval 2 slips 3 %
    (1.164 m): 0.9 predicted it 0.084 m short, 1 0.036 m long, d = 0.084² - 0.036² =
    5.76e-3; 0.8·(-1.7408e-3) + 5.76e-3 > 0: back to 1 (with the whole in-sample misfit the
    score would be -4.37e-3, and the odometry would keep a kappa that had just predicted
    worse than 1). Interval 3 slips 3 % again: the 0.97 learned from interval 2 predicts it
    exactly, d = -0.036², 0.8·4.367e-3 - 1.296e-3 > 0: still 1, until the evidence says.
    (Without the long-run mean: tested below.)"""
    rect = RectificationParams(preventive="paper", gate_chi2=1e6, mean_gain=0.0)
    est = RectifiedOdometry(V, rect, 1e-3)
    w = inverse(V, (0.4, 0.0, 0.0)) * 1e-3
    theta, x, in_use = np.zeros(4), 0.0, []
    for i in range(1, 9001):
        theta += w
        x += 0.4e-3 * (0.9 if i <= 3000 else 0.97)
        est.encoder(i * 1e-3, theta)
        if i % 3000 == 0:
            assert est.fix(i * 1e-3, (x, 0.0, 0.0))
            in_use.append(est.kappa[0])
    assert in_use == pytest.approx([0.9, 1.0, 1.0], abs=1e-6)
    score = est.record.state[0]["score"]
    assert score == pytest.approx(0.8 * (0.8 * -1.7408e-3 + 5.76e-3) - 0.036**2, rel=1e-4)


def test_the_regressor_is_turned_into_the_fixes_frame() -> None:
    """Preventive alone, the odometry's heading 0.3 rad off (the vehicle drives along 0.3
    rad, the odometry along 0), 5 % slip, 1.2 m per interval. Interval 1 knows no heading
    error yet: the projection gives 0.95·cos(0.3) = 0.90757. After fix 1 the held heading
    error (0.3) turns the regressor into the fixes' frame: interval 2 gives 0.95 exactly
    (in the odometry's frame it would give 0.90757 again)."""
    _, kappas = _straight_paper_learner(0.05, 2, heading=0.3)
    assert kappas == pytest.approx([0.95 * math.cos(0.3), 0.95], abs=1e-6)


def _alternating_paper_learner(mean_gain: float, intervals: int = 12):
    """The paper learner on a straight 0.4 m/s drive, exact fixes every 3 s, the odometry
    intervals slipping 10 % and 0 % in turn: the kappa in use after each fix, and the
    learner."""
    rect = RectificationParams(preventive="paper", gate_chi2=1e6, mean_gain=mean_gain)
    est = RectifiedOdometry(V, rect, 1e-3)
    w = inverse(V, (0.4, 0.0, 0.0)) * 1e-3
    theta, x, in_use = np.zeros(4), 0.0, []
    for k in range(intervals):
        for i in range(3000 * k + 1, 3000 * (k + 1) + 1):
            theta += w
            x += 0.4e-3 * (0.9 if k % 2 == 0 else 1.0)
            est.encoder(i * 1e-3, theta)
        assert est.fix(3000 * (k + 1) * 1e-3, (x, 0.0, 0.0))
        in_use.append(float(est.kappa[0]))
    return in_use, est


def test_the_long_run_mean_is_used_once_it_predicts_best() -> None:
    """Slip of 10 % and 0 % in turn, interval by interval: the learner's kappa, the last
    interval's, always predicts the next one 0.12 m wrong (0.0144 m²), kappa = 1 alternately
    0.12 m and 0 (0.0072 m² on average), and the long-run mean, stepping a fifth of the way
    toward each learned kappa, settles between 0.9 and 1 (0.944 / 0.956: at most 0.067 m
    wrong, 0.0036 m² on average). Once its faded score leads, the mean is the kappa in use
    (counted); without it the odometry only ever runs with 0.9 or 1."""
    in_use, est = _alternating_paper_learner(0.2)
    assert all(0.93 < k < 0.97 for k in in_use[6:])
    assert est.counters["kappa_mean_uses"] >= 6
    plain, est0 = _alternating_paper_learner(0.0)
    assert all(min(abs(k - 0.9), abs(k - 1.0)) < 1e-6 for k in plain)
    assert est0.counters["kappa_mean_uses"] == 0


def _integrate(jp_r: np.ndarray, kappa: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """The odometry by hand: per sample the body twist J^+·R_w·diag(kappa)·Δtheta, turned
    into the world at the midpoint heading; the world displacement (x, y, theta) from 0."""
    pose = np.zeros(3)
    for d in dtheta:
        b = jp_r @ (kappa * d)
        th = pose[2] + 0.5 * b[2]
        pose += (
            b[0] * math.cos(th) - b[1] * math.sin(th),
            b[0] * math.sin(th) + b[1] * math.cos(th),
            b[2],
        )
    return pose


def test_the_learners_regression_includes_the_heading_a_factor_turns() -> None:
    """On a curve a factor changes the heading, and the heading every later increment's
    direction: the per-wheel learner's regressor (the fitted displacement's derivative with
    respect to kappa) is that whole derivative, checked against central differences of the
    odometry integrated by hand (2 m/s... an arc of 0.5 m/s and 0.8 rad/s for 5 s, the wheels
    jittering). Without the heading part (Φ alone) the position rows miss by metres per unit
    kappa."""
    rng = np.random.default_rng(3)
    n = 5000
    base = inverse(V, (0.5, 0.1, 0.8)) * 1e-3
    dtheta = base * (1.0 + 0.2 * rng.standard_normal((n, 4)))
    rect = RectificationParams(preventive="per-wheel", gate_chi2=1e6, validate_kappa=False)
    est = RectifiedOdometry(V, rect, 1e-3)
    theta = np.zeros(4)
    for i in range(n):
        theta = theta + dtheta[i]
        est.encoder((i + 1) * 1e-3, theta)
    jp_r = jacobian_pinv(V) * V.wheel_radius
    ones = np.ones(4)
    truth = _integrate(jp_r, ones, dtheta)
    assert est.fix(n * 1e-3, tuple(truth))
    sens = est.record.state[0]["sens"]
    fd = np.empty((3, 4))
    for c in range(4):
        e = np.zeros(4)
        e[c] = 1e-5
        fd[:, c] = (_integrate(jp_r, ones + e, dtheta) - _integrate(jp_r, ones - e, dtheta)) / 2e-5
    np.testing.assert_allclose(sens, fd, atol=2e-4 * np.abs(fd).max())
    phi = est.record.state[0]["phi"]
    assert np.abs(phi[:2] - fd[:2]).max() > 0.5


def _circle_drive(preventive: str, period: float, fixes: int):
    """Every wheel 5 % short on a circle at 0.5 m/s and 1 rad/s (the true twist is 0.95 x the
    wheels' one), an exact fix every ``period`` s, its heading wrapped to ±pi. Returns the
    wheel increment per 1 ms sample and the kappa in use after each fix."""
    rect = RectificationParams(preventive=preventive, gate_chi2=1e6)
    est = RectifiedOdometry(V, rect, 1e-3)
    w = inverse(V, (0.5, 0.0, 1.0)) * 1e-3
    theta = np.zeros(4)
    v, om = 0.95 * 0.5, 0.95 * 1.0
    n = round(period / 1e-3)
    kappas = []
    for k in range(1, fixes + 1):
        for i in range(n * (k - 1) + 1, n * k + 1):
            theta = theta + w
            est.encoder(i * 1e-3, theta)
        t = period * k
        th = om * t
        pose = (
            v / om * math.sin(th),
            v / om * (1.0 - math.cos(th)),
            math.remainder(th, 2 * math.pi),
        )
        assert est.fix(t, pose)
        kappas.append(est.kappa.copy())
    return w, kappas


def test_a_turn_of_more_than_pi_between_fixes_teaches_the_true_factors() -> None:
    """Every wheel 5 % short on a circle, an exact fix every 10 s, heading wrapped: between
    two fixes the vehicle turns 9.5 rad. The fixes' heading change is taken nearest the
    odometry's (a wrapped one left a 2 pi misfit the learner fitted with a front/rear split
    at its step limit): the per-wheel learner's factors give the true twist (with one
    wheel-rate pattern all the way, the factors along the Jacobian's null direction stay
    unobservable; the twist they give is what the fixes teach)."""
    w, kappas = _circle_drive("per-wheel", 10.0, 6)
    jp_r = jacobian_pinv(V) * V.wheel_radius
    np.testing.assert_allclose(jp_r @ (kappas[-1] * w), 0.95 * (jp_r @ w), atol=2e-3 * 1e-3)


@pytest.mark.parametrize("period", [3.0, 10.0])
def test_the_paper_learner_on_a_circle_learns_the_common_factor(period: float) -> None:
    """Every wheel 5 % short on a circle, exact fixes every ``period`` s (2.85 and 9.5 rad of
    turn between them): a common factor scales the whole twist, so kappa = 0.95 makes the
    odometry exact. The paper's projection on the kappa = 1 chord (Φ·1) reads the turn a
    factor gives the path as a change of length: it crept from 0.989 to 0.962 over six 3 s
    intervals and stayed at 1.0 with 10 s ones (checked on the code before the heading
    coupling). Linearised with the coupling, the first fix gives 0.95 to 3e-3 and the next
    ones to 1e-4."""
    _, learned = _circle_drive("paper", period, 4)
    np.testing.assert_allclose(learned[0], 0.95, atol=3e-3)
    np.testing.assert_allclose(np.array(learned[1:]), 0.95, atol=1e-4)


@pytest.mark.parametrize("name", [registry.PREVENTIVE_PAPER, registry.PREVENTIVE_PER_WHEEL])
def test_noisy_fixes_on_a_slip_free_floor_teach_the_odometry_nothing(name: str) -> None:
    """No slip, realistic fixes (10 mm, 0.5 degrees, latency, dropouts, outliers): a kappa
    learned from the fix noise never predicts the next interval better than 1, so the
    odometry keeps kappa = 1 and tracks as plain odometry does; without the validation the
    same learner is tens of times worse (measured 60-150 mm against 2.2 mm)."""
    from mecanum.compare import REALISTIC_VISION

    vis = {**REALISTIC_VISION, "seed": 2}
    odo = _run(registry.ODOMETRY, vision=vis).metrics["tracking_position_rms_m"]
    on = _run(name, vision=vis)
    off = _run(name, vision=vis, rectification={"validate_kappa": False})
    assert on.metrics["tracking_position_rms_m"] == pytest.approx(odo, rel=1e-6)
    assert on.counters["kappa_fallbacks"] == on.counters["fixes_used"]
    assert off.metrics["tracking_position_rms_m"] > 10.0 * odo


def _straight_symptomatic(slip: float, offsets, rect: RectificationParams):
    """Symptomatic ``rect`` on :func:`_straight_drive`, the k-th fix the true pose plus
    ``offsets[k]`` in x (m). Returns the rectifier and the true x."""
    fixes = [lambda s, off=off: (s + off, 0.0, 0.0) for off in offsets]
    est, _ = _straight_drive(rect, slip, fixes)
    return est, 0.4 * 3.0 * len(offsets) * (1.0 - slip)


def _scalar_kalman(offsets, drift: float, budget: float, r: float) -> float:
    """The held error of one drift model by hand: x errors ``offsets`` measured with
    variance r, the odometry's error random-walking (drift x budget)² between fixes."""
    q = (drift * budget) ** 2
    h = p = 0.0
    for z in offsets:
        prior = p + q
        k = prior / (prior + r)
        h += k * (z - h)
        p = (1.0 - k) * prior
    return h


def test_on_a_quiet_floor_the_fixes_noise_is_averaged_away() -> None:
    """No slip, fixes 10 mm off alternately ahead and behind (the rectifier assumes 10 mm
    fixes): the paper's held error is the last fix's error (-10 mm); each drift model is the
    scalar Kalman filter of its drift over the motion budget (sqrt(2) x the 1.2 m driven per
    interval: the four wheels' travel, each along its roller direction), the quiet floor's
    (drift 1e-5: gain below 1e-4) beats the slipping floor's (S ~ R against
    R + (0.05 x 1.7 m)²), and neither leads the no-drift model (held error 0, S = R),
    handed out first, by the margin: it stays out, and the estimate is the odometry."""
    offsets = [0.01, -0.01] * 4
    rect = RectificationParams(symptomatic=True)
    paper, x = _straight_symptomatic(0.0, offsets, replace(rect, symptomatic_drift=0.0))
    avg, _ = _straight_symptomatic(0.0, offsets, rect)
    st = avg.record.state[0]
    assert paper.record.state[0]["held"][0] == pytest.approx(-0.01, abs=1e-9)
    budget = math.sqrt(2.0) * 1.2
    quiet = _scalar_kalman(offsets, 1e-5, budget, 1e-4)
    slipping = _scalar_kalman(offsets, 0.05, budget, 1e-4)
    assert abs(quiet) < 2e-5  # 10 mm fixes: 0.02 mm
    assert st["held_avg"][0, 0] == pytest.approx(quiet, abs=1e-9)
    assert st["held_avg"][1, 0] == pytest.approx(slipping, abs=1e-9)
    assert st["avg_score"][0] > st["avg_score"][1]
    assert st["avg_best"] == NO_DRIFT
    np.testing.assert_array_equal(st["held_avg"][NO_DRIFT], np.zeros(3))
    assert st["pose"][0] == pytest.approx(x, abs=1e-9)  # the odometry: exact here
    np.testing.assert_array_equal(st["corr"], np.zeros(3))  # and so is the estimate


def test_on_a_slipping_floor_every_fix_is_taken_nearly_whole() -> None:
    """5 % slip, exact fixes: the quiet floor's model misses the first fix by the slip (60
    mm, 6 sigma of its 10 mm: beyond the gate, so it restarts on it) and the slipping
    floor's is handed out; the held error is the paper's within 1 %."""
    rect = RectificationParams(symptomatic=True)
    avg, _ = _straight_symptomatic(0.05, [0.0] * 4, rect)
    paper, _ = _straight_symptomatic(0.05, [0.0] * 4, replace(rect, symptomatic_drift=0.0))
    st = avg.record.state[0]
    held = paper.record.state[0]["held"][0]
    assert held == pytest.approx(-0.05 * 0.4 * 12.0, rel=1e-6)
    assert st["avg_best"] == 1
    assert st["held_avg"][1, 0] == pytest.approx(held, rel=0.01)


def test_an_exact_heading_does_not_freeze_the_drift_models() -> None:
    """A 0.2 m step on a 5 % slip (the odometry ends 10 mm long), then standing still; fixes
    every 1 s with 5 mm of noise in position and an exact heading. With the predicted
    heading variance clamped at 1e-30, the heading's rounding scored as a huge miss at every
    fix at rest, both models restarted onto each other, and the estimate kept the whole
    10 mm for good (also with 300 fixes). Scored with the 1 nm floor, the slipping model
    takes over at rest and averages the 5 mm noise over some 25 fixes (about 1 mm; measured
    0.5-0.8 mm with heading noise 1e-9 to 1e-3 rad, 0.8 mm at 0)."""
    data = {
        "name": "t",
        "trajectory": {"kind": "step", "target": [0.2, 0.0, 0.0]},
        "slip": {"kind": "constant", "values": [0.05] * 4},
        "estimator": {"kind": registry.SYMPTOMATIC},
        "vision": {"period": 1.0, "noise_xy": 0.005},
        "timing": {"duration": 30.0},
    }
    r = simulate(from_dict(data))
    assert r.counters["fixes_used"] == 30
    assert r.metrics["estimation_position_final_m"] < 3e-3


def test_exact_fixes_are_taken_whole_by_both_drift_models() -> None:
    """The camera says its fixes are exact: each model's gain is 1 at every fix, and the run
    is the paper's form to the last digit (slip of the benchmark, symptomatic and both)."""
    for name in (registry.SYMPTOMATIC, registry.BOTH):
        a = _run(name, slip={"kind": "varying"}, vision={"period": 3.0})
        b = _run(
            name,
            slip={"kind": "varying"},
            vision={"period": 3.0},
            rectification={"symptomatic_drift": 0.0},
        )
        np.testing.assert_array_equal(a.log, b.log)


@pytest.mark.parametrize("name", [registry.SYMPTOMATIC, registry.BOTH])
def test_a_noisy_camera_on_a_slip_free_floor_costs_symptomatic_rectification_little(name) -> None:
    """No slip, realistic fixes (seed 2): the paper's form adds every fix's noise to the
    estimate (measured 15.9 mm against odometry's 2.2); the averaged held error keeps it
    within 1.3x odometry (measured 2.2 mm)."""
    from mecanum.compare import REALISTIC_VISION

    vis = {**REALISTIC_VISION, "seed": 2}
    rms = "tracking_position_rms_m"
    odo = _run(registry.ODOMETRY, vision=vis).metrics[rms]
    on = _run(name, vision=vis).metrics[rms]
    off = _run(name, vision=vis, rectification={"symptomatic_drift": 0.0}).metrics[rms]
    assert on < 1.3 * odo
    assert off > 4.0 * odo


def test_where_the_fixes_show_no_drift_symptomatic_rectification_is_the_odometry() -> None:
    """Traction plant (mu 0.3, twice the benchmark's speeds), realistic fixes (seed 200):
    the odometry's error is the creep that comes and goes with the forces, and no fix lies
    beyond the camera's noise by the drift models' margin, so the no-drift model stays
    handed out and symptomatic rectification tracks exactly as the odometry (the averaged
    noise made it 7.2406 against 7.2391 mm with camera seed 7, above it on 6 seeds of 10)."""
    from mecanum.compare import REALISTIC_VISION

    data = {
        "trajectory": {
            "kind": "benchmark",
            "v_max": 0.8,
            "a_max": 0.4,
            "omega_max": 1.0,
            "alpha_max": 1.0,
        },
        "position": {"speed_limit": 1.0},
        "plant": {"kind": "traction", "friction": 0.3},
        "vision": {**REALISTIC_VISION, "seed": 200},
    }
    odo = _run(registry.ODOMETRY, **data)
    sym = _run(registry.SYMPTOMATIC, **data)
    assert sym.counters["fixes_used"] >= 8
    rms = "tracking_position_rms_m"
    assert sym.metrics[rms] == pytest.approx(odo.metrics[rms], rel=1e-12)


def test_the_kalman_filters_nominal_shadow_helps_where_slip_is_no_factor_and_only_there() -> None:
    """Slip-free floor, realistic fixes (seed 2): the filter learns kappa from the fix noise
    and tracks several times worse than odometry; with its nominal shadow (the default) the
    odometry with kappa = 1 is handed out (measured 2.45 against 23.4 mm, odometry 2.2).
    Constant 5 % slip, exact fixes: the shadow, handed out first, misses the first fix by
    the slip and gives way (one switch), and the run is the filter's to the last digit
    (before the first fix both are the same odometry)."""
    from mecanum.compare import REALISTIC_VISION

    vis = {**REALISTIC_VISION, "seed": 2}
    on = _run(registry.KALMAN, vision=vis)
    off = _run(registry.KALMAN, vision=vis, kalman={"nominal_model": False})
    rms = "tracking_position_rms_m"
    np.testing.assert_array_equal(on.kappa, np.ones(4))  # the shadow's, handed out
    assert on.metrics[rms] < 0.5 * off.metrics[rms]
    slip = {"kind": "constant", "values": [0.05] * 4}
    on = _run(registry.KALMAN, slip=slip, vision={"period": 3.0})
    off = _run(registry.KALMAN, slip=slip, vision={"period": 3.0}, kalman={"nominal_model": False})
    assert on.counters["model_switches"] == 1
    assert on.metrics == off.metrics


def test_a_first_fix_within_the_shadows_gate_does_not_hand_out_the_filter() -> None:
    """A floor that does not slip, realistic fixes (camera seed 205): the first fix is off
    by its noise, within the shadow's gate, yet likelier under the filter, whose wide prior
    reads it as a slip pattern. Weighed without the margin it handed out the filter, and
    the run tracked to 9.4 mm where the odometry alone gives 2.2; with the margin (it is
    waived only for a fix beyond the shadow's gate) the shadow stays out: no switch, and
    within 10 % of the odometry. Constant 5 % slip (camera seed 4), where such a first fix
    told the truth: the filter is handed out a few fixes later (one switch), not never."""
    from mecanum.compare import REALISTIC_VISION

    free = _run(registry.KALMAN, vision={**REALISTIC_VISION, "seed": 205})
    odo = _run(registry.ODOMETRY, vision={**REALISTIC_VISION, "seed": 205})
    rms = "tracking_position_rms_m"
    assert free.counters["model_switches"] == 0
    assert free.metrics[rms] < 1.1 * odo.metrics[rms]
    slip = {"kind": "constant", "values": [0.05] * 4}
    on = _run(registry.KALMAN, slip=slip, vision={**REALISTIC_VISION, "seed": 4})
    assert on.counters["model_switches"] == 1


def test_the_nominal_shadow_gives_way_at_the_first_fix_of_a_patch() -> None:
    """Slip-free until wheel 1 slips by 0.3 from 20 s to 25 s, exact fixes: the shadow is
    handed out on the slip-free stretch, and the first fix inside the patch is far beyond
    its prediction (past the gate's chi-square) and likelier under the filter, which is
    handed out at that fix, not after the faded scores catch up (that took one more fix
    period: 29.6 against 25.0 mm). Once the patch is over the shadow (restarted from the
    filter's pose, trailing by at most model_lead_max) is handed out again: two switches
    (the shadow is handed out first), kappa = 1 at the end, and a lower RMS than the filter
    alone (25.0 mm)."""
    off4, on4 = [0.0] * 4, [0.3, 0.0, 0.0, 0.0]
    rows = [[0.0, *off4], [20.0, *off4], [20.0, *on4], [25.0, *on4], [25.0, *off4]]
    pulse = {"kind": "table", "table": rows}
    on = _run(registry.KALMAN, slip=pulse, vision={"period": 3.0})
    off = _run(registry.KALMAN, slip=pulse, vision={"period": 3.0}, kalman={"nominal_model": False})
    assert on.counters["model_switches"] == 2
    np.testing.assert_array_equal(on.kappa, np.ones(4))
    rms = "tracking_position_rms_m"
    assert on.metrics[rms] < 0.97 * off.metrics[rms]


# ------------------------------------------------------------------ the oracle that knows the slip


def test_oracle_slip_removes_the_slip_lag() -> None:
    """With kappa = 1 - s in the inverse kinematics, a kinematic-slip plant under constant
    slip tracks exactly as the slip-free plant does with the plain oracle (an independent
    run); the plain oracle lags by s·v/((1 - s)·K_p)."""
    free = _run(registry.ORACLE)
    knows = _run(registry.ORACLE_SLIP, slip={"kind": "constant"})
    lags = _run(registry.ORACLE, slip={"kind": "constant"})
    assert knows.metrics["tracking_position_rms_m"] == pytest.approx(
        free.metrics["tracking_position_rms_m"], rel=0.05
    )
    assert lags.metrics["tracking_position_rms_m"] > 2 * knows.metrics["tracking_position_rms_m"]
    np.testing.assert_allclose(knows.kappa, 0.95)


def test_after_first_fix_metric_is_the_rms_from_the_first_arrival() -> None:
    r = _run(registry.ODOMETRY, slip={"kind": "constant"}, vision={"period": 3.0})
    t = r.column("t")
    e = np.hypot(r.column("x_true") - r.column("x_ref"), r.column("y_true") - r.column("y_ref"))
    want = math.sqrt(np.mean(e[t >= 3.0 - 1e-9] ** 2))
    assert r.metrics["tracking_position_rms_after_first_fix_m"] == pytest.approx(want, rel=1e-6)
    assert "tracking_position_rms_after_first_fix_m" in r.metrics
    assert LOG_COLUMNS[0] == "t"


# ------------------------------------------------------------------ calibration warm start


def test_calibration_round_trip_warm_starts_the_next_run(tmp_path) -> None:
    """Run 1 learns the slip and writes it ([output] calibration); run 2 reads it
    ([estimator] calibration) and tracks better before its first fix than a cold start."""
    from mecanum import calibration
    from mecanum.sim import simulate_to_dir

    base = {
        "trajectory": BENCH,
        "slip": {"kind": "uneven"},
        "vision": {"period": 3.0},
        "estimator": {"kind": registry.KALMAN},
    }
    first = from_dict({**base, "name": "learn", "output": {"calibration": "cal.json"}})
    result, files = simulate_to_dir(first, tmp_path / "run1")
    cal = calibration.load(files["cal.json"])
    np.testing.assert_allclose(cal.kappa, result.kappa)
    assert np.mean(cal.kappa) == pytest.approx(1 - np.mean([0.05, 0.08, 0.03, 0.06]), abs=0.02)
    warm = simulate(
        from_dict(
            {
                **base,
                "name": "warm",
                "estimator": {**base["estimator"], "calibration": str(files["cal.json"])},
            }
        )
    )
    cold = simulate(from_dict({**base, "name": "cold"}))
    t = cold.column("t")

    def before_first_fix(r):
        e = np.hypot(r.column("x_true") - r.column("x_ref"), r.column("y_true") - r.column("y_ref"))
        return float(np.sqrt(np.mean(e[t < 3.0] ** 2)))

    assert before_first_fix(warm) < 0.5 * before_first_fix(cold)


def test_calibration_keys_are_refused_for_estimators_that_learn_nothing(tmp_path) -> None:
    with pytest.raises(Exception, match=r"output.calibration: the 'symptomatic' estimator learns"):
        from_dict(
            {
                "trajectory": BENCH,
                "estimator": {"kind": registry.SYMPTOMATIC},
                "output": {"calibration": "cal.json"},
            }
        )
    with pytest.raises(Exception, match=r"estimator.calibration: .*no such calibration file"):
        from_dict(
            {
                "trajectory": BENCH,
                "estimator": {"kind": registry.KALMAN, "calibration": str(tmp_path / "x.json")},
            }
        )
    with pytest.raises(Exception, match=r"output.calibration: expected a file name"):
        from_dict(
            {
                "trajectory": BENCH,
                "estimator": {"kind": registry.KALMAN},
                "output": {"calibration": "../x.json"},
            }
        )


def test_the_growth_rate_of_two_rejected_fixes() -> None:
    # the last rejected innovation (0.1, 0) m at a budget of 1.0 m, this one (0.2, 0.05)
    # at 1.5 m: |(0.1, 0.05)| / 0.5 m; no budget spent in between: 0
    d = np.zeros(DOUBT_WIDTH)
    d[Doubt.NU : Doubt.NU + 3] = (0.1, 0.0, 0.0)
    d[Doubt.REJ_BP], d[Doubt.BP] = 1.0, 1.5
    assert growth_rate(d, np.array([0.2, 0.05, 0.3])) == pytest.approx(math.hypot(0.1, 0.05) / 0.5)
    d[Doubt.BP] = 1.0
    assert growth_rate(d, np.array([0.2, 0.05, 0.3])) == 0.0
