"""Unit tests of the multi-rate EKF kernels (mecanum.estimation.kalman) and its consistency.

The kernels are called directly (as the controller does): ``kalman_encoder`` per encoder
sample, ``kalman_fix`` per arriving fix, ``kalman_estimate`` for the smoothed output.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from mecanum.estimation.doubt import Doubt
from mecanum.estimation.family import estimator_kappa
from mecanum.estimation.kalman import (
    KALMAN_STATE_DTYPE,
    SCRATCH_FIELDS,
    Kalman,
    KalmanParams,
    change_threshold,
    kalman_encoder,
    kalman_estimate,
    kalman_fix,
    make_kalman,
)
from mecanum.estimation.odometry import Odometry
from mecanum.geometry import wrap_angle
from mecanum.kinematics import inverse, jacobian, jacobian_pinv
from mecanum.layout import FIX_SIZE, Fix
from mecanum.params import VehicleParams

V = VehicleParams()
JP_R = V.wheel_radius * jacobian_pinv(V)
T_ENC = 1e-3


class _State:
    """Reads of a filter record by name: ``st.x`` is ``est.state[0]["x"]`` (a view),
    ``st.counters`` the row of ``est.counters``."""

    def __init__(self, est: Kalman) -> None:
        self._est = est

    def __getattr__(self, name: str):
        if name == "counters":
            return self._est.counters[0]
        return self._est.state[0][name]


def _filter(
    params: KalmanParams | None = None, period: float = T_ENC, history: float = 0.5
) -> tuple[Kalman, _State]:
    """A fresh filter record and its named view."""
    est = make_kalman(params or KalmanParams(), V.wheel_radius, period, history)
    return est, _State(est)


def _fix(est: Kalman, t_capture: float, z) -> int:
    """Hand a fix of pose z (3,) captured at t_capture to the filter; the kernel's code."""
    rec = np.zeros(FIX_SIZE)
    rec[Fix.ARRIVED] = 1.0
    rec[Fix.T] = float(t_capture)
    rec[Fix.X : Fix.THETA + 1] = np.asarray(z, dtype=float)
    return int(kalman_fix(est, JP_R, rec))


def _estimate(est: Kalman) -> np.ndarray:
    out = np.empty(3)
    kalman_estimate(est, out)
    return out


def _twist(t: float) -> np.ndarray:
    """A curvy drive (body frame): forward with some sideways and yaw."""
    return np.array([0.4, 0.1 * math.sin(0.7 * t), 0.5 * math.cos(0.3 * t)])


class _Drive:
    """Encoder samples of a drive: cumulative wheel angles every T_ENC."""

    def __init__(self) -> None:
        self.theta = np.zeros(4)
        self.k = 0

    def step(self, twist=None, extra=None) -> tuple[float, np.ndarray]:
        self.k += 1
        t = self.k * T_ENC
        tw = _twist(t) if twist is None else np.asarray(twist, dtype=float)
        self.theta = self.theta + inverse(V, tw) * T_ENC
        if extra is not None:
            self.theta = self.theta + np.asarray(extra, dtype=float)
        return t, self.theta.copy()


def _drive(est: Kalman, drive: _Drive, n: int, **kw) -> float:
    t = 0.0
    for _ in range(n):
        t, theta = drive.step(**kw)
        kalman_encoder(est, JP_R, t, theta)
    return t


def _snapshot(est: Kalman) -> dict[str, np.ndarray]:
    """Copies of every state field and of the history ring (not the counters)."""
    snap = {name: np.array(est.state[0][name], copy=True) for name in KALMAN_STATE_DTYPE.names}
    for name, value in est.ring._asdict().items():
        snap[f"ring.{name}"] = value.copy()
    return snap


# --------------------------------------------------------------------------- prediction


def test_prediction_without_fixes_is_the_odometry_pose() -> None:
    est, st = _filter()
    odo = Odometry(V, sample_period_s=T_ENC)
    drive = _Drive()
    trace = []
    for _ in range(3000):
        t, theta = drive.step()
        kalman_encoder(est, JP_R, t, theta)
        odo.update(t, theta)
        trace.append(np.trace(st.P[:3, :3]))
    np.testing.assert_allclose(st.x[:3], odo.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_estimate(est), odo.pose, rtol=0, atol=1e-12)  # no offset
    assert np.array_equal(st.x[3:7], np.ones(4))  # nothing teaches kappa without fixes
    assert np.allclose(st.P, st.P.T, rtol=0, atol=0)
    assert np.all(np.linalg.eigvalsh(st.P) > -1e-15)
    assert np.all(np.diff(trace) >= 0.0)  # uncertainty only grows with travel
    assert st.counters["fixes_used"] == 0


# --------------------------------------------------------------------------- update


def test_precise_fix_pulls_the_state_onto_it_and_shrinks_the_covariance() -> None:
    params = KalmanParams(fix_sigma_xy=1e-6, fix_sigma_heading=1e-6)
    est, st = _filter(params)
    drive = _Drive()
    t = _drive(est, drive, 2000)
    before = st.P[:3, :3].copy()
    est_before = _estimate(est)
    # a fix 0.5 sigma away along each principal axis: well inside the gate
    z = st.x[:3] + np.linalg.cholesky(before) @ np.full(3, 0.5)
    assert _fix(est, t, z) == 0
    np.testing.assert_allclose(st.x[:3], z, rtol=0, atol=1e-9)
    after = st.P[:3, :3]
    assert np.trace(after) < 1e-3 * np.trace(before)
    assert np.all(np.linalg.eigvalsh(before - after) > -1e-18)  # shrinks in every direction
    # output smoothing: the controller's estimate does not jump, then converges to the fix
    np.testing.assert_allclose(_estimate(est), est_before, rtol=0, atol=1e-12)
    _drive(est, drive, 1000, twist=(0.0, 0.0, 0.0))  # standing still: no motion
    tau = params.output_time_constant
    err = np.abs(_estimate(est) - z)
    assert np.all(err <= math.exp(-1.0 / tau) * np.abs(z - est_before) + 1e-9)


def test_late_fix_is_applied_at_its_capture_time_and_replayed() -> None:
    est_a, st_a = _filter()
    est_b, st_b = _filter()
    drive_a, drive_b = _Drive(), _Drive()
    t_k = _drive(est_a, drive_a, 1500)
    _drive(est_b, drive_b, 1500)
    z = st_a.x[:3] + np.array([0.01, -0.005, 0.004])
    # B: the fix arrives at once, then 100 ms of driving
    assert _fix(est_b, t_k, z) == 0
    _drive(est_b, drive_b, 100)
    # A: 100 ms of driving first, then the fix captured 100 ms ago arrives
    _drive(est_a, drive_a, 100)
    assert _fix(est_a, t_k, z) == 0
    np.testing.assert_allclose(st_a.x, st_b.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(st_a.P, st_b.P, rtol=0, atol=1e-12)
    assert st_a.counters["fixes_used"] == st_b.counters["fixes_used"] == 1
    # and later samples continue from the same state
    _drive(est_a, drive_a, 10)
    _drive(est_b, drive_b, 10)
    np.testing.assert_allclose(st_a.x, st_b.x, rtol=0, atol=1e-12)


def test_fix_older_than_the_history_is_counted_late() -> None:
    est, st = _filter(history=0.1)
    _drive(est, _Drive(), 500)
    before = _snapshot(est)
    assert _fix(est, 0.05, st.x[:3]) == 2
    assert st.counters["late_fixes"] == 1
    np.testing.assert_array_equal(st.x, before["x"])


def test_gate_rejects_a_1_m_outlier_and_leaves_the_state_unchanged() -> None:
    est, st = _filter()
    t = _drive(est, _Drive(), 2000)
    before = _snapshot(est)
    assert _fix(est, t, st.x[:3] + np.array([1.0, 0.0, 0.0])) == 1
    assert st.counters["fixes_rejected"] == 1 and st.counters["fixes_used"] == 0
    after = _snapshot(est)
    for name, value in before.items():
        if name not in SCRATCH_FIELDS and name != "doubt":
            np.testing.assert_array_equal(after[name], value, err_msg=name)
    assert after["doubt"][Doubt.REJECTED] == 1  # the doubt test remembers the rejection
    # a fix near the prediction passes the same gate
    assert _fix(est, t, st.x[:3] + np.array([0.002, 0.0, 0.0])) == 0


@pytest.mark.parametrize("target_x, bound", [(1.5, "kappa_max"), (0.05, "kappa_min")])
def test_kappa_is_clipped_to_its_bounds(target_x: float, bound: str) -> None:
    params = KalmanParams(kappa_initial_std=1.0, gate_chi2=1e6, fix_sigma_xy=1e-3)
    est, st = _filter(params)
    t = _drive(est, _Drive(), 1000, twist=(0.5, 0.0, 0.0))  # 0.5 m straight ahead
    assert st.x[0] == pytest.approx(0.5)
    assert _fix(est, t, (target_x, 0.0, 0.0)) == 0  # implies kappa ~ 3 or ~ 0.1
    kappa = st.x[3:7]
    assert np.all(kappa >= params.kappa_min) and np.all(kappa <= params.kappa_max)
    assert np.any(kappa == getattr(params, bound))


def _skid_run(skid: bool):
    params = KalmanParams(gate_chi2=1e6)
    est, st = _filter(params)
    drive = _Drive()
    t = _drive(est, drive, 1000, twist=(0.4, 0.0, 0.0))
    # 100 ms in which the front wheels spin 10 rad/s more than the motion needs: the
    # redundancy residual (d1 + d2 - d3 - d4)/2 is far above the skid threshold
    extra = (0.01, 0.01, 0.0, 0.0) if skid else None
    t = _drive(est, drive, 100, twist=(0.4, 0.0, 0.0), extra=extra)
    t = _drive(est, drive, 100, twist=(0.4, 0.0, 0.0))
    kappa_before = st.x[3:7].copy()
    pose_before = st.x[:3].copy()
    z = pose_before + np.array([-0.03, 0.01, 0.0])
    assert _fix(est, t, z) == 0
    return st, kappa_before, pose_before


def test_skid_freezes_kappa_but_not_the_pose() -> None:
    st, kappa_before, pose_before = _skid_run(skid=True)
    assert st.counters["skid_skips"] == 1
    np.testing.assert_array_equal(st.x[3:7], kappa_before)
    assert np.linalg.norm(st.x[:2] - pose_before[:2]) > 0.01
    # without the skid the same fix teaches kappa (the test above has teeth)
    st2, kappa2, _ = _skid_run(skid=False)
    assert st2.counters["skid_skips"] == 0
    assert np.max(np.abs(st2.x[3:7] - kappa2)) > 1e-3


# --------------------------------------------------------------------------- consistency


def _truth(rng: np.random.Generator, params: KalmanParams, n: int, dt: float):
    """An open-loop run that follows the filter's own model.

    Returns (measured increments (n, 4) rad, true poses (n + 1, 3)). True kappa: drawn
    from the filter's prior, then a random walk with variance kappa_walk²·R_w·|Δθ_i| per
    sample; each measured increment is the true one plus noise of variance
    travel_noise²·|Δθ_i|; the pose advances by the SE(2) exponential of
    J^+·R_w·diag(kappa)·Δθ_true (exact for a constant twist over the sample).
    """
    t = dt * np.arange(n)
    twist = np.stack(
        [0.4 + 0.1 * np.sin(0.2 * t), 0.05 * np.sin(0.3 * t), 0.2 * np.sin(0.1 * t)], axis=1
    )
    d_true = twist @ jacobian(V).T / V.wheel_radius * dt  # (n, 4) rad
    a = np.abs(d_true)
    walk = rng.standard_normal((n, 4)) * np.sqrt(params.kappa_walk**2 * V.wheel_radius * a)
    kappa0 = 1.0 + params.kappa_initial_std * rng.standard_normal(4)
    kappa = kappa0 + np.cumsum(walk, axis=0) - walk  # kappa during sample k
    d_meas = d_true + rng.standard_normal((n, 4)) * np.sqrt(params.travel_noise**2 * a)
    body = (kappa * d_true) @ JP_R.T  # (n, 3) body displacement of each sample
    dth = body[:, 2]
    th = np.concatenate([[0.0], np.cumsum(dth)])
    small = dth * dth < 1e-4
    safe = np.where(small, 1.0, dth)
    s = np.where(small, 1.0 - dth**2 / 6.0, np.sin(safe) / safe)
    c = np.where(small, dth / 2.0, (1.0 - np.cos(safe)) / safe)
    ux = s * body[:, 0] - c * body[:, 1]
    uy = c * body[:, 0] + s * body[:, 1]
    ct, st_ = np.cos(th[:-1]), np.sin(th[:-1])
    x = np.concatenate([[0.0], np.cumsum(ct * ux - st_ * uy)])
    y = np.concatenate([[0.0], np.cumsum(st_ * ux + ct * uy)])
    return d_meas, np.stack([x, y, th], axis=1)


def test_pose_nees_is_consistent_with_the_filters_model() -> None:
    """Normalised estimation error squared of the pose, just before each update: averaged
    over N fixes it must lie in the two-sided 99 % chi-square band of 3N dof over N.

    The truth follows the filter's documented model (see :func:`_truth`), including its
    bounds on kappa: over long runs the true walk (standard deviation 0.04·sqrt(travel in
    m) on top of the 0.05 prior) leaves [kappa_min, kappa_max] = [0.5, 1.2], where the
    filter clips its estimate and becomes overconfident (measured: mean NEES 4.6 with 60 s
    runs; 3.07 with the same runs and the bounds widened to [0.01, 5]). Runs of 10 s
    (4 m) keep the truth inside the model; many seeds give the statistics. Over 12
    independent sets of 48 such seeds the mean NEES measured 3.03 +- 0.12; seeds 0-63
    below give 2.86 (band 2.76-3.26). The truth's factors random-walk, so the filter's do
    too (``kappa_correlation_length = 0``).
    """
    params = KalmanParams(fix_sigma_xy=0.005, fix_sigma_heading=0.005, kappa_correlation_length=0)
    dt = 0.01  # the model is per unit travel: 10 ms samples keep the test fast
    fix_every = 100  # samples: a fix every 1 s
    n = 1000  # 10 s
    sig = np.array([params.fix_sigma_xy, params.fix_sigma_xy, params.fix_sigma_heading])
    nees = []
    for seed in range(64):
        rng = np.random.default_rng(seed)
        d_meas, truth = _truth(rng, params, n, dt)
        est, st = _filter(params, period=dt, history=0.5)
        theta = np.zeros(4)
        for k in range(1, n + 1):
            theta = theta + d_meas[k - 1]
            kalman_encoder(est, JP_R, k * dt, theta)
            if k % fix_every == 0:
                e = truth[k] - st.x[:3]
                e[2] = wrap_angle(e[2])
                nees.append(float(e @ np.linalg.solve(st.P[:3, :3], e)))
                z = truth[k] + sig * rng.standard_normal(3)
                _fix(est, k * dt, z)
    m = len(nees)
    mean = float(np.mean(nees))
    lo, hi = chi2.ppf([0.005, 0.995], 3 * m) / m
    assert lo <= mean <= hi, (mean, lo, hi, m)


def test_unset_fix_sigmas_are_the_cameras() -> None:
    """Unset, the filter's fix standard deviations are the scenario's vision noise, at least
    2 mm / 2 mrad; set, they are kept; with no scenario (make_kalman from bare params) they
    are 5 mm / 5 mrad."""
    from mecanum.params import VisionParams, kalman_for_vision

    k = kalman_for_vision(KalmanParams(), VisionParams(noise_xy=0.01, noise_heading=0.0087))
    assert (k.fix_sigma_xy, k.fix_sigma_heading) == (0.01, 0.0087)
    k = kalman_for_vision(KalmanParams(), VisionParams())
    assert (k.fix_sigma_xy, k.fix_sigma_heading) == (0.002, 0.002)
    k = kalman_for_vision(KalmanParams(), VisionParams(noise_xy=0.003, noise_heading=0.001))
    assert (k.fix_sigma_xy, k.fix_sigma_heading) == (0.003, 0.002)
    k = kalman_for_vision(KalmanParams(fix_sigma_xy=0.02), VisionParams(noise_xy=0.01))
    assert (k.fix_sigma_xy, k.fix_sigma_heading) == (0.02, 0.002)
    est = make_kalman(KalmanParams(), 0.1, 1e-3, 1.0)
    assert est.cfg[0]["r_xy"] == pytest.approx(0.005**2)
    assert est.cfg[0]["r_heading"] == pytest.approx(0.005**2)


# --------------------------------------------------------------------------- common slip


def test_a_common_slip_prior_is_c2_ones_plus_s2_identity_and_resets_to_it() -> None:
    """kappa_common_std c, kappa_initial_std s: the kappas' prior covariance is
    c²·11ᵀ + s²·I (0.0025 everywhere plus 0.0004 on the diagonal for 0.05 and 0.02); a
    reset of a collapsed covariance restores exactly that block and leaves P a covariance."""
    from mecanum.estimation.kalman import _reset_factor_variances

    params = KalmanParams(kappa_common_std=0.05, kappa_initial_std=0.02)
    est, st = _filter(params)
    expected = np.full((4, 4), 0.0025) + 0.0004 * np.eye(4)
    np.testing.assert_allclose(st.P[3:7, 3:7], expected, rtol=1e-12, atol=0)
    p = 1e-6 * np.eye(8)
    _reset_factor_variances(est.cfg[0], p)
    np.testing.assert_allclose(p[3:7, 3:7], expected, rtol=1e-12, atol=0)
    assert p[7, 7] == pytest.approx(params.lateral_initial_std**2)
    assert np.all(np.linalg.eigvalsh(p) > 0.0)
    _reset_factor_variances(est.cfg[0], p)  # nothing left to raise: unchanged
    np.testing.assert_allclose(p[3:7, 3:7], expected, rtol=1e-12, atol=0)


def test_with_a_common_prior_one_sideways_fix_teaches_less_of_a_wheel_pattern() -> None:
    """2.5 s straight ahead at 0.4 m/s, then a fix 20 mm to the left of the odometry
    (noise: nothing slipped sideways); factors that barely random-walk (1e-4 per sqrt(m)),
    so the prior is what speaks. With independent factors (each of variance 0.0029)
    the filter explains part of it by the sideways pattern -k1 + k2 + k3 - k4; with the same
    per-wheel variance split into a common 0.05² and a wheel's own 0.02² that pattern's
    prior variance is 7.25x smaller (4·0.0004/16 against 4·0.0029/16). Over 1 m that
    variance is the sideways displacement's (mm²: 725 and 100) against the fix's 100, so
    the pattern learned is 20 mm/m times 725/825 (17.6 mm/m) and times 100/200 (10 mm/m); both
    still learn the common 5 % shortfall in x."""
    patterns = {}
    for name, params in {
        "independent": KalmanParams(kappa_initial_std=math.sqrt(0.0029)),
        "common": KalmanParams(kappa_common_std=0.05, kappa_initial_std=0.02),
    }.items():
        params = replace(params, kappa_walk=1e-4, fix_sigma_xy=0.01)
        est, st = _filter(params, history=3.0)
        t = _drive(est, _Drive(), 2500, twist=(0.4, 0.0, 0.0))
        assert _fix(est, t, (0.95 * st.x[0], st.x[1] + 0.02, st.x[2])) == 0
        k = st.x[3:7]
        patterns[name] = (-k[0] + k[1] + k[2] - k[3]) / 4.0
        assert np.mean(k) == pytest.approx(0.95, abs=0.01)
    assert patterns["independent"] == pytest.approx(0.02 * 725 / 825, rel=0.05)
    assert patterns["common"] == pytest.approx(0.02 * 100 / 200, rel=0.05)


# ------------------------------------------------------------- factors' correlation length


def test_a_factor_reverts_to_its_long_run_mean_over_its_correlation_length() -> None:
    """2.5 s straight ahead at 0.4 m/s: each wheel's surface travels 1 m. Factor 1 starts
    at 0.9 with variance 0.003 (its long-run mean 1). Ornstein-Uhlenbeck in distance with
    l = 6 m and kappa_walk 0.04: A = exp(-1/6), kappa_1 = 1 - 0.1·A, its variance
    0.003·A² + (0.04²·6/2)·(1 - A²); the other factors' variances relax from the prior
    0.0025 the same way. The random walk (l = 0): kappa_1 stays 0.9 and its variance is
    0.003 + 0.04²·1 m."""
    a = math.exp(-1.0 / 6.0)
    stat = 0.04**2 * 6.0 / 2.0

    def relax(v0: float) -> float:
        return v0 * a * a + stat * (1 - a * a)

    for ell, k_expect, v_expect, v_other in (
        (6.0, 1.0 - 0.1 * a, relax(0.003), relax(0.0025)),
        (0.0, 0.9, 0.003 + 0.04**2, 0.0025 + 0.04**2),
    ):
        est, st = _filter(KalmanParams(kappa_correlation_length=ell))
        st.x[3] = 0.9
        st.P[3, 3] = 0.003
        _drive(est, _Drive(), 2500, twist=(0.4, 0.0, 0.0))
        assert st.x[3] == pytest.approx(k_expect, rel=1e-9)
        assert st.P[3, 3] == pytest.approx(v_expect, rel=1e-6)
        for c in (4, 5, 6):
            assert st.x[c] == pytest.approx(1.0, abs=1e-12)
            assert st.P[c, c] == pytest.approx(v_other, rel=1e-6)


def test_a_fix_that_teaches_moves_the_long_run_mean_by_its_gain() -> None:
    """After a fix that teaches the factors, their long-run mean steps by kappa_mean_gain
    toward them: kbar = 1 + 0.2·(kappa - 1); a forced re-anchor puts it back at nominal."""
    est, st = _filter(KalmanParams(fix_sigma_xy=0.01))
    t = _drive(est, _Drive(), 2500, twist=(0.4, 0.0, 0.0))
    assert _fix(est, t, (0.95 * st.x[0], st.x[1], st.x[2])) == 0
    assert np.mean(st.x[3:7]) < 0.97
    np.testing.assert_allclose(st.kappa_mean, 1.0 + 0.2 * (st.x[3:7] - 1.0), rtol=0, atol=1e-12)


def test_the_correlation_length_is_never_below_what_keeps_the_prior_spread() -> None:
    """l_used = max(l, 2·(kappa_initial_std² + kappa_common_std²)/kappa_walk²): the
    defaults (0.05, 0, 0.04) give max(6, 3.125) = 6; a walk of 0.001 gives 5000 m (a random
    walk in all but name); 0 stays 0."""
    from mecanum.estimation.kalman import kappa_length

    assert kappa_length(KalmanParams()) == 6.0
    assert kappa_length(KalmanParams(kappa_walk=0.001)) == pytest.approx(5000.0)
    assert kappa_length(KalmanParams(kappa_correlation_length=0.0)) == 0.0
    common = KalmanParams(kappa_common_std=0.05, kappa_initial_std=0.02, kappa_walk=0.02)
    assert kappa_length(common) == pytest.approx(2 * (0.05**2 + 0.02**2) / 0.02**2)


# --------------------------------------------------------------------------- nominal shadow


def test_log_likelihood_is_the_gaussian_of_the_innovation_by_hand() -> None:
    """Diagonal P_pose (4, 9, 1) mm² / mrad² with R (1, 1, 3): S = diag(5, 10, 4) (1e-6);
    nu = (1, 2, 2) mm / mrad: -0.5·(1/5 + 4/10 + 4/4 + log(5·10·4·1e-18))."""
    from mecanum.estimation.kalman import log_likelihood

    est, _ = _filter(KalmanParams(fix_sigma_xy=1e-3, fix_sigma_heading=math.sqrt(3e-6)))
    p = np.zeros((8, 8))
    p[0, 0], p[1, 1], p[2, 2] = 4e-6, 9e-6, 1e-6
    nu = np.array([1e-3, 2e-3, 2e-3])
    got = log_likelihood(est.cfg[0], p, nu, np.empty((3, 3)), np.empty((3, 3)))
    assert got == pytest.approx(-0.5 * (0.2 + 0.4 + 1.0 + math.log(200e-18)), rel=1e-12)


def _straight_with_fixes(params: KalmanParams, slip: float, sigma: float, n_fixes: int):
    """Straight ahead at 0.4 m/s with every wheel's contact at (1 - slip); a fix of the true
    pose (noise ``sigma`` m in x and y, seed 3) every 2 s. Returns the filter, its view and
    the (shadow handed out, estimate before, estimate after) of each fix."""
    rng = np.random.default_rng(3)
    est, st = _filter(params, history=3.0)
    drive = _Drive()
    x_true, seen = 0.0, []
    for _ in range(n_fixes):
        t = _drive(est, drive, 2000, twist=(0.4, 0.0, 0.0))
        x_true += (1.0 - slip) * 0.4 * 2.0
        before = _estimate(est)
        z = (x_true + sigma * rng.standard_normal(), sigma * rng.standard_normal(), 0.0)
        assert _fix(est, t, z) == 0
        seen.append((bool(st.shadow_out), before, _estimate(est)))
    return est, st, seen


def test_on_a_floor_that_does_not_slip_the_nominal_shadow_is_handed_out() -> None:
    """No slip, 10 mm fixes: the filter reads their noise as slip (its factors move off 1),
    the shadow's odometry with kappa = 1, handed out first, explains them better and stays
    out: its pose, and kappa = 1 exactly to the controller; the estimate does not jump at a
    fix. The first fix alone happens to be likelier under the filter, but it lies within the
    shadow's gate, so the margin holds the shadow (weighed without it, the filter was handed
    out there and the shadow came back at the second fix)."""
    params = KalmanParams(fix_sigma_xy=0.01)
    est, st, seen = _straight_with_fixes(params, 0.0, 0.01, 12)
    assert [s for s, _, _ in seen] == [True] * 12
    assert st.counters["model_switches"] == 0
    assert np.any(np.abs(st.x[3:7] - 1.0) > 1e-3)  # the filter learned something from noise
    kappa, k0 = estimator_kappa(est)
    np.testing.assert_array_equal(kappa[k0 : k0 + 4], np.ones(4))
    np.testing.assert_allclose(_estimate(est), st.x0[:3] + st.out, rtol=0, atol=1e-15)
    for _, before, after in seen:
        np.testing.assert_allclose(after, before, rtol=0, atol=1e-12)


def test_on_a_slipping_floor_the_filter_stays_out_and_without_the_shadow_nothing_changes() -> None:
    """10 % slip: the shadow's odometry misses every fix by 80 mm; the shadow, handed out
    first, gives way at the first fix, and the filter, which learns kappa 0.9 (on average
    over the wheels: the fixes' noise moves the pattern), is never replaced; with
    ``nominal_model = false`` the filter's state is exactly the same (the shadow only
    watches)."""
    on, st_on, seen = _straight_with_fixes(KalmanParams(fix_sigma_xy=0.01), 0.1, 0.01, 8)
    assert not any(s for s, _, _ in seen) and st_on.counters["model_switches"] == 1
    assert np.mean(st_on.x[3:7]) == pytest.approx(0.9, abs=0.01)
    kappa, k0 = estimator_kappa(on)
    np.testing.assert_array_equal(kappa[k0 : k0 + 4], st_on.x[3:7])
    _, st_off, _ = _straight_with_fixes(
        KalmanParams(fix_sigma_xy=0.01, nominal_model=False), 0.1, 0.01, 8
    )
    np.testing.assert_array_equal(st_off.x, st_on.x)
    np.testing.assert_array_equal(st_off.P, st_on.P)
    np.testing.assert_array_equal(st_off.x0[:3], np.zeros(3))  # never predicted


def test_after_a_patch_the_shadow_restarts_from_the_filter_and_is_handed_out_again() -> None:
    """Straight ahead at 0.4 m/s, an exact fix every 2 s; every wheel slips by 5 % in the
    5th and 6th intervals only (40 mm a fix). The shadow, handed out before, gives way at
    the first fix of the patch; at both fixes inside it the shadow misses beyond its gate
    and restarts from the filter's pose (without that its pose, whose covariance knows no
    slip, would stay ~80 mm off). At the first fix after the patch its odometry with
    kappa = 1 has predicted the truth where the filter (kappa 0.95 learned in the patch)
    misses by 40 mm (random-walk factors, ``kappa_correlation_length = 0``: they carry the
    0.95 whole): it is handed out again, and 2 s later its estimate is the truth."""
    params = KalmanParams(fix_sigma_xy=0.002, fix_sigma_heading=0.002, kappa_correlation_length=0)
    est, st = _filter(params, history=3.0)
    drive = _Drive()
    x_true, outs = 0.0, []
    for i in range(10):
        slip = 0.05 if i in (4, 5) else 0.0
        t = _drive(est, drive, 2000, twist=(0.4, 0.0, 0.0))
        x_true += (1.0 - slip) * 0.4 * 2.0
        before = _estimate(est)
        assert _fix(est, t, (x_true, 0.0, 0.0)) == 0
        outs.append(bool(st.shadow_out))
        if i in (4, 5):
            np.testing.assert_array_equal(st.x0[:3], st.x[:3])  # restarted from the filter
        if i == 6:
            assert before[0] - x_true == pytest.approx(-0.04, abs=2e-3)  # the filter's
        if i == 7:
            np.testing.assert_allclose(before, (x_true, 0.0, 0.0), rtol=0, atol=1e-3)
    assert outs == [True] * 4 + [False] * 2 + [True] * 4
    kappa, k0 = estimator_kappa(est)
    np.testing.assert_array_equal(kappa[k0 : k0 + 4], np.ones(4))


def test_the_model_in_the_background_trails_by_at_most_model_lead_max() -> None:
    """Scores by hand: filter handed out with score 10, shadow 0; a fix the filter predicts
    (nu = 0, P_pose = R = 4 mm² in x and y, 4e-6 in heading) and the shadow misses by 100 mm
    in x (same covariance): the filter's score 0.8·10 + ll(0), the shadow's 0.8·0 +
    ll(100 mm) = -625 below, held at the filter's minus model_lead_max (5); with 1e6 it
    keeps the whole miss."""
    from mecanum.estimation.kalman import _score_models

    for lead_max in (5.0, 1e6):
        est, _ = _filter(
            KalmanParams(fix_sigma_xy=0.002, fix_sigma_heading=0.002, model_lead_max=lead_max)
        )
        state = est.state[0]
        state["score"][:] = (10.0, 0.0)
        state["score_t"] = 1.0  # the last scored fix's capture, 3 s before this one
        state["shadow_out"] = False
        p = np.zeros((8, 8))
        p[0, 0] = p[1, 1] = p[2, 2] = 4e-6
        p0 = p[:3, :3].copy()
        nu, nu0 = np.zeros(3), np.array([0.1, 0.0, 0.0])
        ll0 = -0.5 * math.log((8e-6) ** 3)
        _score_models(est.cfg[0], state, p, nu, p0, nu0, np.empty((3, 3)), np.empty((3, 3)), 4.0)
        assert state["score"][0] == pytest.approx(8.0 + ll0, rel=1e-12)
        miss = ll0 - 0.5 * 0.1**2 / 8e-6
        expected = max(miss, 8.0 + ll0 - lead_max)
        assert state["score"][1] == pytest.approx(expected, rel=1e-12)
        assert bool(state["shadow_lost"])


def test_the_scores_fade_with_time_not_with_the_number_of_fixes() -> None:
    """model_forgetting (0.8) is per 3 s: a fix 0.3 s after the last scored one fades the
    past scores by 0.8^0.1, one 6 s after by 0.64; one at the same capture time not at all."""
    from mecanum.estimation.kalman import _score_models

    est, _ = _filter(KalmanParams(fix_sigma_xy=0.002, fix_sigma_heading=0.002))
    state = est.state[0]
    p = np.zeros((8, 8))
    p[0, 0] = p[1, 1] = p[2, 2] = 4e-6
    ll0 = -0.5 * math.log((8e-6) ** 3)
    state["score_t"] = 2.0
    for t, fade in ((2.3, 0.8**0.1), (8.3, 0.64), (8.3, 1.0)):
        state["score"][:] = (10.0, 10.0)
        state["shadow_out"] = False
        args = (p, np.zeros(3), p[:3, :3].copy(), np.zeros(3), np.empty((3, 3)), np.empty((3, 3)))
        _score_models(est.cfg[0], state, *args, t)
        np.testing.assert_allclose(state["score"], 10.0 * fade + ll0, rtol=1e-12)
        assert state["score_t"] == t


def test_a_calibration_is_the_shadows_nominal_factors() -> None:
    """A warm start (calibration.apply) sets the filter's factors, the shadow's nominal ones
    and those handed out; the shadow's odometry then runs with them."""
    from mecanum.calibration import Calibration, apply

    est, st = _filter(KalmanParams())
    apply(est, Calibration((0.9, 0.92, 0.94, 0.96), None, "kalman"))
    for got in (st.x[3:7], st.x0[3:7], st.kappa_out):
        np.testing.assert_array_equal(got, [0.9, 0.92, 0.94, 0.96])
    _drive(est, _Drive(), 1000, twist=(0.4, 0.0, 0.0))
    odo = Odometry(V, sample_period_s=T_ENC, kappa=np.array([0.9, 0.92, 0.94, 0.96]))
    drive = _Drive()
    for _ in range(1000):
        odo.update(*drive.step(twist=(0.4, 0.0, 0.0)))
    np.testing.assert_allclose(st.x0[:3], odo.pose, rtol=0, atol=1e-12)


def test_a_forced_re_anchor_returns_the_factors_to_the_calibration() -> None:
    """Warm-started at kappa 0.9..0.96, the filter meets fixes 1 m off on alternating sides
    (they never agree): after ``max_rejections`` (3) rejections the next one re-anchors by
    force, and the factors go back to the calibration's, the nominal ones, not to 1."""
    from mecanum.calibration import Calibration, apply

    cal = (0.9, 0.92, 0.94, 0.96)
    est, st = _filter(KalmanParams(fix_sigma_xy=0.01), history=3.0)
    apply(est, Calibration(cal, None, "kalman"))
    drive = _Drive()
    codes = []
    for i in range(4):
        t = _drive(est, drive, 1000, twist=(0.4, 0.0, 0.0))
        codes.append(_fix(est, t, (_estimate(est)[0], (-1.0) ** i, 0.0)))
    assert codes == [1, 1, 1, 0] and st.counters["reanchors"] == 1
    np.testing.assert_array_equal(st.x[3:7], cal)


def _chi2_sf_3(x: float) -> float:
    """P(chi^2 with 3 dof > x), in closed form."""
    return math.erfc(math.sqrt(x / 2.0)) + math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)


def test_the_compiled_chi2_tail_and_quantile_equal_scipys() -> None:
    """The closed-form chi2 (3 dof) tail and its Newton inverse, which the kernels use,
    against SciPy's chdtrc / chdtri (an independent implementation) to 1e-12."""
    from scipy.special import chdtrc, chdtri

    from mecanum.estimation.kalman import chi2_isf_3, chi2_sf_3

    for x in (1e-6, 0.1, 1.0, 3.0, 11.34, 16.27, 40.0, 100.0):
        assert chi2_sf_3(x) == pytest.approx(float(chdtrc(3, x)), rel=1e-12, abs=1e-300)
    for p in (1e-15, 1e-9, 1e-4, 0.01, 0.3, 0.9, 0.999999):
        assert chi2_isf_3(p) == pytest.approx(float(chdtri(3, p)), rel=1e-12)
    assert chi2_sf_3(0.0) == 1.0 and chi2_sf_3(-1.0) == 1.0


def test_the_change_detector_false_alarms_per_time_not_per_fix() -> None:
    """The bar for a fix 0.1 s after the last is crossed 30 times less often by chance
    than the filter's own (11.34: 1 % of fixes) at a fix every 3 s or more."""
    assert change_threshold(11.34, 3.0) == pytest.approx(11.34, abs=1e-9)
    assert change_threshold(11.34, math.inf) == pytest.approx(11.34, abs=1e-9)
    assert _chi2_sf_3(11.34) == pytest.approx(0.01, rel=3e-3)
    for age in (0.1, 0.02, 1.0):
        p = _chi2_sf_3(change_threshold(11.34, age))
        assert p == pytest.approx(_chi2_sf_3(11.34) * age / 3.0, rel=1e-6)


def test_a_fast_camera_raises_the_change_detectors_bar_to_the_same_false_alarms_per_time():
    """Built for a camera every 0.1 s, the change detector's bar is crossed by a consistent
    fix 30 times less often than ``change_chi2`` (1 % of fixes), so the factors are not
    reset a few times a run by chance; at 3 s or more, or without a period, the bar is
    ``change_chi2`` itself (the closed-form tail of chi2 with 3 dof, not scipy's)."""
    base = KalmanParams().change_chi2
    for period, rate in ((None, 1.0), (3.0, 1.0), (10.0, 1.0), (0.1, 1 / 30), (1.0, 1 / 3)):
        est = make_kalman(KalmanParams(), 0.1, 1e-3, 1.5, fix_period=period)
        bar = float(est.cfg[0]["change_chi2"])
        assert _chi2_sf_3(bar) == pytest.approx(_chi2_sf_3(base) * rate, rel=1e-6)
