"""Position rectification (paper section IV): symptomatic, preventive, and both.

One compiled core serves every built-in encoder estimator: plain odometry (both blocks off),
symptomatic, preventive (``paper`` or ``per-wheel``) and both together. The state lives in a
:class:`RectifierState` of numpy arrays so the simulator and the deployable controller call
the same kernels.

Per encoder sample (period T_enc), :func:`rectifier_encoder`:

- odometry: pose ⊕= exp(J^+·R_w·diag(kappa)·Δtheta);
- regressor: Φ += Rot(theta_hat)·J^+·R_w·diag(Δtheta) (position rows rotated to the world
  frame at the midpoint heading estimate, heading row unrotated): the κ = 1 displacement,
  linear in kappa, that the preventive learner fits to the vision displacement;
- skid detector: the redundancy residual n·Δtheta (n = [1, 1, -1, -1]/2) against
  ``skid_threshold``·mean|Δtheta| + ``skid_floor``·T_enc; a sample over it is a skid;
- symptomatic low-pass: c[j+1] = c[j] + (1 - exp(-T_enc/T_f))·(e_held - c[j]) (exact
  discretisation of T_f·c' = e_held - c under the zero-order hold of e);
- history: (t, odometry pose, Φ, skid count) for the last ``history_s`` seconds.

Per arriving fix captured at t_k, :func:`rectifier_fix`:

- symptomatic: e_k = p_vis(t_k) - p_odo(t_k) (odometry looked up at the fix's own time:
  latency compensated; heading part wrapped) becomes the held error;
- preventive, over the interval since the previous fix (the start pose counts as fix 0):
  ``paper``: one factor for all wheels, kappa = (Δp_vis·Δp_o1)/|Δp_o1|² with
  Δp_o1 = Φ·1 the κ = 1 odometry displacement (position part), skipped when |Δp_o1| is
  below ``min_travel``; beta = 1 - kappa is the paper's slip rate. ``per-wheel``: recursive
  least squares on Δp_vis ≈ Φ·kappa (3 equations, the heading row weighted by
  ``heading_weight`` m/rad, each of standard deviation ``measurement_sigma`` m) with
  forgetting, and a covariance bound that regularises the
  unobservable front/rear split towards the previous estimate;
  an interval that contained a skid teaches nothing; kappa is clipped to
  [kappa_min, kappa_max].

The estimate is p_hat = p_odo + c (heading continuous).

Reading of the paper's beta = er/r: er is the position error that accumulated over the
interval and r the distance the odometry (with the uncorrected parameter) says was travelled,
so beta is the fraction of the commanded travel lost; the least-squares projection above is
that ratio taken along the direction of travel, which stays defined on curved paths.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _checks
from .._jit import njit
from .._linalg import inv3, matmul, matmul_bt, scale, symmetrize
from ..errors import MecanumError
from ..geometry import wrap_angle
from ..kinematics import jacobian_pinv, skid_detected
from ..params import RectificationParams, VehicleParams
from .odometry import history_capacity, history_lookup, history_push, odometry_increment

# layout of one history row / accumulator: [pose (3), phi (12, row-major 3x4), skids (1)]
ROW_POSE = 0
ROW_PHI = 3
ROW_SKID = 15
ROW_WIDTH = 16

# counters
C_FIXES = 0
C_UPDATES = 1
C_SKID_SKIPS = 2
C_SHORT_SKIPS = 3
C_LATE = 4
N_COUNTERS = 5


class RectifierConfig(NamedTuple):
    """Numbers the compiled kernels need (derived from the parameter dataclasses)."""

    symptomatic: bool
    alpha: float  # 1 - exp(-T_enc / T_f)
    preventive: int  # 0 off, 1 paper, 2 per-wheel
    min_travel: float
    smoothing: float
    forgetting: float
    covariance_limit: float
    heading_weight: float
    measurement_var: float  # (m)^2: variance of one fix displacement component
    kappa_min: float
    kappa_max: float
    skid_threshold: float
    skid_floor_step: float  # skid_floor (rad/s) * T_enc: a threshold on Δtheta (rad)


class RectifierState(NamedTuple):
    """Mutable arrays of one estimator (all float64 unless stated)."""

    pose: np.ndarray  # (3,) odometry pose with kappa, world (m, m, rad)
    kappa: np.ndarray  # (4,) effective-radius factors
    corr: np.ndarray  # (3,) symptomatic correction c
    held: np.ndarray  # (3,) held error e_k
    prev_theta: np.ndarray  # (4,) last encoder reading, rad
    acc: np.ndarray  # (16,) running [pose, phi, skids]
    prev_fix: np.ndarray  # (19,) [vision pose (3), acc row (16) at the previous fix]
    P: np.ndarray  # (4, 4) RLS covariance
    dtheta: np.ndarray  # (4,) the last encoder increment, rad
    hist_t: np.ndarray  # (H,) sample times, s
    hist_v: np.ndarray  # (H, 16) rows
    hist_i: np.ndarray  # int64 (2,) ring [next, count]
    counters: np.ndarray  # int64 (5,)
    # scratch of the fix update (the compiled loop allocates nothing)
    row: np.ndarray  # (16,)
    phi: np.ndarray  # (3, 4)
    h: np.ndarray  # (3, 4)
    dp: np.ndarray  # (3,)
    y: np.ndarray  # (3,)
    ph: np.ndarray  # (4, 3)
    s3: np.ndarray  # (3, 3)
    sinv: np.ndarray  # (3, 3)
    gain: np.ndarray  # (4, 3)
    kp: np.ndarray  # (4, 4)


def make_config(rect: RectificationParams, encoder_period_s: float) -> RectifierConfig:
    """Kernel numbers for ``rect`` with encoder samples every ``encoder_period_s`` s."""
    t_enc = _checks.positive("encoder_period_s", encoder_period_s)
    return RectifierConfig(
        symptomatic=bool(rect.symptomatic),
        alpha=-math.expm1(-t_enc / rect.lowpass_time_constant),
        preventive=rect.preventive_code,
        min_travel=rect.min_travel,
        smoothing=rect.smoothing,
        forgetting=rect.forgetting,
        covariance_limit=rect.covariance_limit,
        heading_weight=rect.heading_weight,
        measurement_var=rect.measurement_sigma**2,
        kappa_min=rect.kappa_min,
        kappa_max=rect.kappa_max,
        skid_threshold=rect.skid_threshold,
        skid_floor_step=rect.skid_floor * t_enc,
    )


def make_state(
    rect: RectificationParams,
    encoder_period_s: float,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
) -> RectifierState:
    """Fresh estimator state: kappa = 1, no correction, history holding the start pose."""
    pose = _checks.array("initial_pose", initial_pose, (3,)).copy()
    theta = _checks.array("initial_angles", initial_angles, (4,)).copy()
    cap = history_capacity(history_s, encoder_period_s)
    st = RectifierState(
        pose=pose,
        kappa=np.ones(4),
        corr=np.zeros(3),
        held=np.zeros(3),
        prev_theta=theta,
        acc=np.zeros(ROW_WIDTH),
        prev_fix=np.zeros(3 + ROW_WIDTH),
        P=np.eye(4) * rect.initial_covariance,
        dtheta=np.zeros(4),
        hist_t=np.zeros(cap),
        hist_v=np.zeros((cap, ROW_WIDTH)),
        hist_i=np.zeros(2, dtype=np.int64),
        counters=np.zeros(N_COUNTERS, dtype=np.int64),
        row=np.zeros(ROW_WIDTH),
        phi=np.zeros((3, 4)),
        h=np.zeros((3, 4)),
        dp=np.zeros(3),
        y=np.zeros(3),
        ph=np.zeros((4, 3)),
        s3=np.zeros((3, 3)),
        sinv=np.zeros((3, 3)),
        gain=np.zeros((4, 3)),
        kp=np.zeros((4, 4)),
    )
    st.acc[ROW_POSE : ROW_POSE + 3] = pose
    st.prev_fix[:3] = pose  # the known start pose is fix 0
    st.prev_fix[3:] = st.acc
    history_push(st.hist_t, st.hist_v, st.hist_i, 0.0, st.acc)
    return st


@njit
def rectifier_encoder(cfg, jp_r, st, t, theta):
    """One encoder sample at time t (s): angles theta (4,) rad. Updates ``st`` in place."""
    # each field is read once: a state-tuple access inside a loop costs a reference-count
    # round trip per iteration in compiled code
    dtheta, prev, pose, corr, acc = st.dtheta, st.prev_theta, st.pose, st.corr, st.acc
    for c in range(4):
        dtheta[c] = theta[c] - prev[c]
        prev[c] = theta[c]
    th0 = pose[2] + corr[2]
    _, _, dth = odometry_increment(jp_r, st.kappa, dtheta, pose)
    # regressor at the midpoint heading estimate
    thm = th0 + 0.5 * dth
    cm = math.cos(thm)
    sm = math.sin(thm)
    for c in range(4):
        px = jp_r[0, c] * dtheta[c]
        py = jp_r[1, c] * dtheta[c]
        acc[ROW_PHI + c] += cm * px - sm * py
        acc[ROW_PHI + 4 + c] += sm * px + cm * py
        acc[ROW_PHI + 8 + c] += jp_r[2, c] * dtheta[c]
    if skid_detected(dtheta, cfg.skid_threshold, cfg.skid_floor_step):
        acc[ROW_SKID] += 1.0
    for j in range(3):
        acc[ROW_POSE + j] = pose[j]
    if cfg.symptomatic:
        held = st.held
        for j in range(3):
            corr[j] += cfg.alpha * (held[j] - corr[j])
    history_push(st.hist_t, st.hist_v, st.hist_i, t, acc)


@njit
def _clip_kappa(cfg, kappa):
    for c in range(4):
        kappa[c] = min(max(kappa[c], cfg.kappa_min), cfg.kappa_max)


@njit(inline=False)
def _rls_update(cfg, st, phi, dp):
    """RLS with forgetting on dp (3,) ≈ phi (3, 4)·kappa, heading row weighted."""
    h, y, ph, s, sinv, gain, kp = st.h, st.y, st.ph, st.s3, st.sinv, st.gain, st.kp
    for r in range(3):
        for c in range(4):
            h[r, c] = phi[r, c]
        y[r] = dp[r]
    for c in range(4):
        h[2, c] *= cfg.heading_weight
    y[2] *= cfg.heading_weight
    matmul_bt(st.P, h, ph)  # P·Hᵀ
    matmul(h, ph, s)  # H·P·Hᵀ
    for j in range(3):
        s[j, j] += cfg.forgetting * cfg.measurement_var
    if inv3(s, sinv) == 0.0:
        return
    matmul(ph, sinv, gain)
    for j in range(3):
        pred = 0.0
        for c in range(4):
            pred += h[j, c] * st.kappa[c]
        y[j] -= pred  # innovation
    for r in range(4):
        for j in range(3):
            st.kappa[r] += gain[r, j] * y[j]
    matmul_bt(gain, ph, kp)  # K·(P·Hᵀ)ᵀ = K·H·P
    tr = 0.0
    for r in range(4):
        for c in range(4):
            st.P[r, c] = (st.P[r, c] - kp[r, c]) / cfg.forgetting
    symmetrize(st.P)
    for r in range(4):
        tr += st.P[r, r]
    if tr > 4.0 * cfg.covariance_limit:
        scale(st.P, 4.0 * cfg.covariance_limit / tr)


@njit(inline=False)
def rectifier_fix(cfg, st, rec):
    """A fix arrives: ``rec`` (5,) is the fix record [flag, capture time t_k s, x m, y m,
    theta rad] (the flag is not read). Updates ``st`` in place.

    Returns 0 when used, 1 when the capture time is older than the history (the fix is then
    dropped and counted: the history span is too short for the latency).
    """
    t_capture = rec[1]
    fix = rec[2:5]
    row = st.row
    code = history_lookup(st.hist_t, st.hist_v, st.hist_i, t_capture, row)
    if code < 0:
        st.counters[C_LATE] += 1
        return 1
    st.counters[C_FIXES] += 1
    if cfg.symptomatic:
        st.held[0] = fix[0] - row[ROW_POSE]
        st.held[1] = fix[1] - row[ROW_POSE + 1]
        st.held[2] = wrap_angle(fix[2] - row[ROW_POSE + 2])
    if cfg.preventive > 0:
        phi, dp = st.phi, st.dp
        for r in range(3):
            for c in range(4):
                phi[r, c] = row[ROW_PHI + 4 * r + c] - st.prev_fix[3 + ROW_PHI + 4 * r + c]
        dp[0] = fix[0] - st.prev_fix[0]
        dp[1] = fix[1] - st.prev_fix[1]
        dp[2] = wrap_angle(fix[2] - st.prev_fix[2])
        skidded = row[ROW_SKID] - st.prev_fix[3 + ROW_SKID] > 0.5
        if skidded:
            st.counters[C_SKID_SKIPS] += 1
        elif cfg.preventive == 1:
            d1x = phi[0, 0] + phi[0, 1] + phi[0, 2] + phi[0, 3]
            d1y = phi[1, 0] + phi[1, 1] + phi[1, 2] + phi[1, 3]
            n2 = d1x * d1x + d1y * d1y
            if n2 < cfg.min_travel * cfg.min_travel:
                st.counters[C_SHORT_SKIPS] += 1
            else:
                k_new = (dp[0] * d1x + dp[1] * d1y) / n2
                k_old = st.kappa[0]
                k = k_old + cfg.smoothing * (k_new - k_old)
                for c in range(4):
                    st.kappa[c] = k
                _clip_kappa(cfg, st.kappa)
                st.counters[C_UPDATES] += 1
        else:
            _rls_update(cfg, st, phi, dp)
            _clip_kappa(cfg, st.kappa)
            st.counters[C_UPDATES] += 1
        for j in range(3):
            st.prev_fix[j] = fix[j]
        for j in range(ROW_WIDTH):
            st.prev_fix[3 + j] = row[j]
    return 0


@njit
def rectifier_estimate(st, out):
    """p_hat = p_odo + c into ``out`` (3,), world (m, m, rad continuous)."""
    pose, corr = st.pose, st.corr
    for j in range(3):
        out[j] = pose[j] + corr[j]


class RectifiedOdometry:
    """Odometry with symptomatic and/or preventive rectification (Python-facing object).

    ``encoder(t, wheel_angles)`` once per encoder sample (period ``encoder_period_s``),
    ``fix(capture_time, pose)`` when a fix arrives (None: no measurement this tick), and
    ``estimate`` / ``kappa`` to read. The same kernels run inside the simulator.
    """

    def __init__(
        self,
        params: VehicleParams,
        rect: RectificationParams,
        encoder_period_s: float = 1e-3,
        history_s: float = 2.0,
        initial_pose: object = (0.0, 0.0, 0.0),
        initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        self.cfg = make_config(rect, encoder_period_s)
        self.state = make_state(rect, encoder_period_s, history_s, initial_pose, initial_angles)
        self._jp_r = params.wheel_radius * jacobian_pinv(params)
        self._t = 0.0

    def encoder(self, t: float, wheel_angles: object) -> None:
        """One encoder sample: time t (s, increasing), angles (4,) rad."""
        t = _checks.finite("t", t)
        if t <= self._t:
            raise MecanumError(f"t: expected a time after {self._t} s, got {t} s")
        theta = _checks.array("wheel_angles", wheel_angles, (4,))
        rectifier_encoder(self.cfg, self._jp_r, self.state, t, theta)
        self._t = t

    def fix(self, capture_time: float | None, pose: object = None) -> bool:
        """Use the fix of ``pose`` (3,) captured at ``capture_time`` s; None means no fix.

        Returns True when the fix was used.
        """
        if capture_time is None:
            return False
        rec = np.empty(5)
        rec[0] = 1.0
        rec[1] = _checks.finite("capture_time", capture_time)
        rec[2:] = _checks.array("pose", pose, (3,))
        return rectifier_fix(self.cfg, self.state, rec) == 0

    @property
    def estimate(self) -> np.ndarray:
        """Estimated world pose (x m, y m, theta rad)."""
        out = np.empty(3)
        rectifier_estimate(self.state, out)
        return out

    @property
    def kappa(self) -> np.ndarray:
        """Effective-radius factors (4,) = 1 - beta."""
        return self.state.kappa.copy()

    @property
    def odometry_pose(self) -> np.ndarray:
        """The odometry pose without the symptomatic correction."""
        return self.state.pose.copy()
