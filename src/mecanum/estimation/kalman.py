"""A multi-rate extended Kalman filter: pose plus per-wheel effective-radius factors.

The "optimal multi-sampling" direction the paper names as future work. State
x = [p_x (m), p_y (m), theta (rad), kappa_1..kappa_4], world frame, wheel order FL, FR, RL, RR.

Prediction, once per encoder sample Δtheta (4,) rad (period T_enc):

    pose ⊕= exp(J^+·R_w·diag(kappa)·Δtheta)       (SE(2) exponential map)
    P = F P Fᵀ + G diag(q_w·|Δtheta_i|) Gᵀ + diag(0, 0, 0, q_k·R_w·|Δtheta_i|)

so the odometry noise grows with each wheel's travel (``travel_noise``² rad per rad) and each
factor random-walks with its wheel's travel (``kappa_walk``² per metre).

Update, when a fix of the pose captured at t_k arrives (possibly later, with latency): the
filter looks up its own state and covariance at t_k in a short history, gates the innovation
by its Mahalanobis distance (rejected fixes are counted, never silently dropped), updates there
(Joseph form) and replays the stored encoder increments up to now. Factors stay in
[kappa_min, kappa_max]; an interval in which the redundancy residual flagged a skid updates
the pose only, never the factors (the same guard as the preventive rectification).

Output smoothing: the estimate handed to the controller is x_pose + o, where o absorbs the
jump of each update and then decays with time constant ``output_time_constant``:
o[j+1] = exp(-T_enc/τ)·o[j]. The controller sees the correction spread over ~τ, not a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _checks
from .._jit import njit
from .._linalg import (
    copy_mat,
    copy_vec,
    inv3,
    matmul,
    matmul_bt,
    put_mat,
    put_row,
    symmetrize,
    take_mat,
    take_row,
)
from ..geometry import se2_exp, wrap_angle
from ..kinematics import skid_detected
from .odometry import history_capacity

K_FIXES = 0
K_REJECTED = 1
K_LATE = 2
K_SKID_SKIPS = 3
N_KCOUNTERS = 4


@dataclass(frozen=True)
class KalmanParams:
    """Tuning of the EKF in physical terms (standard deviations)."""

    travel_noise: float = 0.01
    """Wheel-increment noise, rad per sqrt(rad) of that wheel's travel."""
    kappa_walk: float = 0.04
    """Random walk of each kappa, per sqrt(m) of that wheel's surface travel."""
    kappa_initial_std: float = 0.05
    """Prior standard deviation of each kappa (prior mean 1)."""
    fix_sigma_xy: float = 0.005
    """Standard deviation of a fix's x and y, m."""
    fix_sigma_heading: float = 0.005
    """Standard deviation of a fix's heading, rad."""
    gate_chi2: float = 16.27
    """Innovation gate on the squared Mahalanobis distance (3 dof; 16.27 = 99.9 %)."""
    output_time_constant: float = 0.1
    """Time constant of the output smoothing, s (0: hand over the raw state)."""
    kappa_min: float = 0.5
    kappa_max: float = 1.2
    skid_threshold: float = 0.2
    skid_floor: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "travel_noise",
            "kappa_walk",
            "kappa_initial_std",
            "fix_sigma_xy",
            "fix_sigma_heading",
            "gate_chi2",
            "skid_threshold",
        ):
            _checks.positive(f"kalman.{name}", getattr(self, name))
        _checks.nonnegative("kalman.output_time_constant", self.output_time_constant)
        _checks.nonnegative("kalman.skid_floor", self.skid_floor)
        _checks.kappa_bounds("kalman", self.kappa_min, self.kappa_max)


class KalmanConfig(NamedTuple):
    """Kernel numbers derived from :class:`KalmanParams`."""

    q_travel: float
    q_kappa: float
    wheel_radius: float
    r_xy: float
    r_heading: float
    gate_chi2: float
    out_decay: float
    kappa_min: float
    kappa_max: float
    skid_threshold: float
    skid_floor_step: float


SCRATCH_FIELDS = ("d", "f", "fp", "g", "xc", "pc", "nu", "s3", "sinv", "ph", "gain", "ikh")
"""Fields of :class:`KalmanState` that are work space, not state."""


class KalmanState(NamedTuple):
    """Mutable arrays of the filter."""

    x: np.ndarray  # (7,)
    P: np.ndarray  # (7, 7)
    out: np.ndarray  # (3,) output offset o
    prev_theta: np.ndarray  # (4,)
    hist_t: np.ndarray  # (H,)
    hist_x: np.ndarray  # (H, 7)
    hist_P: np.ndarray  # (H, 7, 7)
    hist_d: np.ndarray  # (H, 4) encoder increments
    hist_skid: np.ndarray  # (H,) running skid count at each sample
    hist_i: np.ndarray  # int64 [next, count]
    skid: np.ndarray  # (2,) [running skid count, count at the last used fix]
    counters: np.ndarray  # int64 (4,)
    d: np.ndarray  # (4,) scratch: the last encoder increment
    f: np.ndarray  # (7, 7) scratch: F
    fp: np.ndarray  # (7, 7) scratch: F·P
    g: np.ndarray  # (7, 4) scratch: G
    # scratch of the fix update (the compiled loop allocates nothing)
    xc: np.ndarray  # (7,)
    pc: np.ndarray  # (7, 7)
    nu: np.ndarray  # (3,)
    s3: np.ndarray  # (3, 3)
    sinv: np.ndarray  # (3, 3)
    ph: np.ndarray  # (7, 3) P Hᵀ
    gain: np.ndarray  # (7, 3)
    ikh: np.ndarray  # (7, 7)


def make_kalman(
    params: KalmanParams,
    wheel_radius: float,
    encoder_period_s: float,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
) -> tuple[KalmanConfig, KalmanState]:
    """Config and fresh state (kappa = 1 with its prior, pose known exactly)."""
    t_enc = _checks.positive("encoder_period_s", encoder_period_s)
    tau = params.output_time_constant
    cfg = KalmanConfig(
        q_travel=params.travel_noise**2,
        q_kappa=params.kappa_walk**2,
        wheel_radius=float(wheel_radius),
        r_xy=params.fix_sigma_xy**2,
        r_heading=params.fix_sigma_heading**2,
        gate_chi2=params.gate_chi2,
        out_decay=math.exp(-t_enc / tau) if tau > 0.0 else 0.0,
        kappa_min=params.kappa_min,
        kappa_max=params.kappa_max,
        skid_threshold=params.skid_threshold,
        skid_floor_step=params.skid_floor * t_enc,
    )
    cap = history_capacity(history_s, t_enc)
    x = np.zeros(7)
    x[:3] = _checks.array("initial_pose", initial_pose, (3,))
    x[3:] = 1.0
    p = np.zeros((7, 7))
    for i in range(3, 7):
        p[i, i] = params.kappa_initial_std**2
    st = KalmanState(
        x=x,
        P=p,
        out=np.zeros(3),
        prev_theta=_checks.array("initial_angles", initial_angles, (4,)).copy(),
        hist_t=np.zeros(cap),
        hist_x=np.zeros((cap, 7)),
        hist_P=np.zeros((cap, 7, 7)),
        hist_d=np.zeros((cap, 4)),
        hist_skid=np.zeros(cap),
        hist_i=np.zeros(2, dtype=np.int64),
        skid=np.zeros(2),
        counters=np.zeros(N_KCOUNTERS, dtype=np.int64),
        d=np.zeros(4),
        f=np.zeros((7, 7)),
        fp=np.zeros((7, 7)),
        g=np.zeros((7, 4)),
        xc=np.zeros(7),
        pc=np.zeros((7, 7)),
        nu=np.zeros(3),
        s3=np.zeros((3, 3)),
        sinv=np.zeros((3, 3)),
        ph=np.zeros((7, 3)),
        gain=np.zeros((7, 3)),
        ikh=np.zeros((7, 7)),
    )
    _push(st, 0.0, np.zeros(4))
    return cfg, st


@njit
def _push(st, t, d):
    h = st.hist_t.shape[0]
    k = st.hist_i[0]
    st.hist_t[k] = t
    put_row(st.hist_x, k, st.x)
    put_mat(st.hist_P, k, st.P)
    put_row(st.hist_d, k, d)
    st.hist_skid[k] = st.skid[0]
    st.hist_i[0] = (k + 1) % h
    if st.hist_i[1] < h:
        st.hist_i[1] += 1


@njit
def _predict(cfg, jp_r, x, p, d, f, fp, g):
    """Propagate mean x (7,) and covariance p (7, 7) in place by increments d (4,) rad.

    f, fp (7, 7) and g (7, 4) are scratch arrays."""
    dx = 0.0
    dy = 0.0
    dth = 0.0
    for c in range(4):
        w = x[3 + c] * d[c]
        dx += jp_r[0, c] * w
        dy += jp_r[1, c] * w
        dth += jp_r[2, c] * w
    thm = x[2] + 0.5 * dth
    cm = math.cos(thm)
    sm = math.sin(thm)
    wx = cm * dx - sm * dy
    wy = sm * dx + cm * dy
    for i in range(7):
        for j in range(7):
            f[i, j] = 1.0 if i == j else 0.0
    f[0, 2] = -wy
    f[1, 2] = wx
    for c in range(4):
        bx = cm * jp_r[0, c] - sm * jp_r[1, c]
        by = sm * jp_r[0, c] + cm * jp_r[1, c]
        f[0, 3 + c] = bx * d[c]
        f[1, 3 + c] = by * d[c]
        f[2, 3 + c] = jp_r[2, c] * d[c]
        g[0, c] = bx * x[3 + c]
        g[1, c] = by * x[3 + c]
        g[2, c] = jp_r[2, c] * x[3 + c]
    x[0], x[1], x[2] = se2_exp(x[0], x[1], x[2], dx, dy, dth)
    matmul(f, p, fp)
    matmul_bt(fp, f, p)  # P <- F P Fᵀ
    for c in range(4):
        a = cfg.q_travel * abs(d[c])
        for r in range(3):
            for s in range(3):
                p[r, s] += g[r, c] * a * g[s, c]
        p[3 + c, 3 + c] += cfg.q_kappa * cfg.wheel_radius * abs(d[c])
    symmetrize(p)


@njit
def kalman_encoder(cfg, jp_r, st, t, theta):
    """One encoder sample at t (s), angles theta (4,) rad: predict, record, decay output."""
    d = st.d
    for c in range(4):
        d[c] = theta[c] - st.prev_theta[c]
        st.prev_theta[c] = theta[c]
    if skid_detected(d, cfg.skid_threshold, cfg.skid_floor_step):
        st.skid[0] += 1.0
    _predict(cfg, jp_r, st.x, st.P, d, st.f, st.fp, st.g)
    for j in range(3):
        st.out[j] *= cfg.out_decay
    _push(st, t, d)


@njit(inline=False)
def kalman_fix(cfg, jp_r, st, rec):
    """A fix arrives: ``rec`` (5,) is the fix record [flag, capture time s, x m, y m,
    theta rad]. Returns 0 used, 1 rejected by the gate, 2 older than the history."""
    t_capture = rec[1]
    z = rec[2:5]
    h = st.hist_t.shape[0]
    n = st.hist_i[1]
    first = (st.hist_i[0] - n) % h
    # newest stored sample at or before t_capture
    j = -1
    for m in range(n - 1, -1, -1):
        k = (first + m) % h
        if st.hist_t[k] <= t_capture + 1e-12:
            j = m
            break
    if j < 0:
        st.counters[K_LATE] += 1
        return 2
    k0 = (first + j) % h
    xc, pc, nu, s, sinv, ph, gain, ikh = st.xc, st.pc, st.nu, st.s3, st.sinv, st.ph, st.gain, st.ikh
    take_row(st.hist_x, k0, xc)
    take_mat(st.hist_P, k0, pc)
    nu[0] = z[0] - xc[0]
    nu[1] = z[1] - xc[1]
    nu[2] = wrap_angle(z[2] - xc[2])
    for r in range(3):
        for c in range(3):
            s[r, c] = pc[r, c]
    s[0, 0] += cfg.r_xy
    s[1, 1] += cfg.r_xy
    s[2, 2] += cfg.r_heading
    if inv3(s, sinv) == 0.0:
        st.counters[K_REJECTED] += 1
        return 1
    d2 = 0.0
    for r in range(3):
        for c in range(3):
            d2 += nu[r] * sinv[r, c] * nu[c]
    if d2 > cfg.gate_chi2:
        st.counters[K_REJECTED] += 1
        return 1
    st.counters[K_FIXES] += 1
    for r in range(7):
        for c in range(3):
            ph[r, c] = pc[r, c]  # P Hᵀ with H = [I3 0]
    matmul(ph, sinv, gain)  # P Hᵀ S⁻¹
    skidded = st.hist_skid[k0] - st.skid[1] > 0.5
    if skidded:
        st.counters[K_SKID_SKIPS] += 1
        for r in range(3, 7):
            for c in range(3):
                gain[r, c] = 0.0
    st.skid[1] = st.hist_skid[k0]
    for r in range(7):
        for c in range(3):
            xc[r] += gain[r, c] * nu[c]
    for c in range(4):
        xc[3 + c] = min(max(xc[3 + c], cfg.kappa_min), cfg.kappa_max)
    # Joseph form: P = (I - K H) P (I - K H)ᵀ + K R Kᵀ
    for r in range(7):
        for c in range(7):
            ikh[r, c] = (1.0 if r == c else 0.0) - (gain[r, c] if c < 3 else 0.0)
    matmul(ikh, pc, st.fp)
    matmul_bt(st.fp, ikh, pc)
    for r in range(7):
        for c in range(7):
            pc[r, c] += cfg.r_xy * (gain[r, 0] * gain[c, 0] + gain[r, 1] * gain[c, 1])
            pc[r, c] += cfg.r_heading * gain[r, 2] * gain[c, 2]
    symmetrize(pc)
    put_row(st.hist_x, k0, xc)
    put_mat(st.hist_P, k0, pc)
    # replay the stored increments up to now
    for m in range(j + 1, n):
        k = (first + m) % h
        _predict(cfg, jp_r, xc, pc, st.hist_d[k], st.f, st.fp, st.g)
        put_row(st.hist_x, k, xc)
        put_mat(st.hist_P, k, pc)
    for i in range(3):
        st.out[i] += st.x[i] - xc[i]
    copy_vec(xc, st.x)
    copy_mat(pc, st.P)
    return 0


@njit
def kalman_estimate(st, out):
    """The smoothed pose estimate handed to the controller, into out (3,)."""
    for j in range(3):
        out[j] = st.x[j] + st.out[j]
