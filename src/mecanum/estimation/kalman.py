"""A multi-rate extended Kalman filter: pose, per-wheel effective-radius factors and the
body-frame lateral multiplier.

The "optimal multi-sampling" direction the paper names as future work. State
x = [p_x (m), p_y (m), theta (rad), kappa_1..kappa_4, lambda], world frame, wheel order FL,
FR, RL, RR. The direction-aware state is lambda, the body-frame lateral multiplier (the true
lateral displacement is lambda times what the wheels say): a Mecanum wheel's rollers lose
sideways far more than forward, a loss no per-wheel factor can express (four factors scale
the wheels, not the directions), while per-wheel forward/reverse factors would double the
unobservable split of the four factors for a loss the floors we model do not show as
strongly. Its prior is wide (``lateral_initial_std`` 0.1) because that loss is large.

Prediction, once per encoder sample Δtheta (4,) rad (period T_enc), with (dx, dy, dθ) =
J^+·R_w·diag(kappa)·Δtheta:

    pose ⊕= exp(dx, lambda·dy, dθ)                 (SE(2) exponential map)
    P = F P Fᵀ + G diag(q_w·|Δtheta_i|) Gᵀ + diag(0, 0, 0, q_k·R_w·|Δtheta_i|, q_l·|dy|)

so the odometry noise grows with each wheel's travel (``travel_noise``² rad per rad), each
factor random-walks with its wheel's travel (``kappa_walk``² per metre) and lambda with the
lateral travel (``lateral_walk``² per metre). Over longer travels a factor is an
Ornstein-Uhlenbeck process in distance around its long-run mean kbar (``kappa_mean``,
which steps by ``kappa_mean_gain`` toward the factors at each fix that teaches them):
kappa_i <- kbar_i + a_i·(kappa_i - kbar_i), a_i = exp(-R_w·|Δtheta_i| / l), its row and
column of P times a_i and its variance plus ``kappa_walk``²·l/2·(1 - a_i²)
(``kappa_correlation_length`` l, 6 m; 0: the random walk). A factor learned from one
interval's slip is trusted over the next few metres and then fades to the floor's mean:
where the slip changes faster than the fixes come (a figure-eight at 1 m/s with a fix every
10 s) the random walk carried each interval's slip, mostly noise by the next, into the
next 10 m and turned the heading (seed 206: 0.67 rad off at the fourth fix, 1.16x
odometry; now 0.71x).

Update, when a fix of the pose captured at t_k arrives (possibly later, with latency): the
filter looks up its own state and covariance at t_k in a short history, doubts the fix
(:mod:`.doubt`: its Mahalanobis distance against P + R plus a model allowance that grows with
the motion since the last used fix; rejected fixes are counted, never silently dropped; a
rejected fix that agrees with the one rejected before it re-anchors the filter: its pose
covariance is reset so the pose takes the fix, the factors are left alone), updates there
(Joseph form) and replays the stored encoder increments up to now. Factors stay in
[kappa_min, kappa_max]; an interval in which the redundancy residual flagged a skid updates
the pose only, never the factors (the same guard as the preventive rectification).

Adaptation (a change detector): a used fix whose squared Mahalanobis distance against P + R
alone exceeds ``change_chi2`` says the factors changed faster than the random walk allows (a
wet patch, a new floor) or the fix is an outlier the gate let through: it corrects the pose
but teaches the factors nothing, and their variances are raised back to their prior, so the
next consistent fixes re-learn them quickly (the first fix always teaches: before it the
factors are only their prior); when the floor returns to normal the same test
fires again and the transient value is forgotten as quickly (counted as ``kappa_resets``).

The nominal shadow (``nominal_model``, on by default): beside the filter runs the same
odometry with the factors held at their nominal values (1, or a calibration's) and its own
pose covariance (3 x 3: the travel noise only, ``nominal_travel_noise``, the encoders' own
rather than the filter's model slack), updated by every fix the filter uses. Each
used fix scores both: its log-likelihood under each (the innovation against that model's
P_pose + R at the fix's capture), past scores fading by ``model_forgetting``; the one handed
out (pose to the estimate, factors to the controller) changes when the other leads by
``model_margin``, or at once when a fix is beyond ``switch_chi2`` of the handed-out model's own
prediction and likelier by the margin under the other (a floor that starts slipping; the
faded scores would take another fix period to catch up), counted as ``model_switches``;
re-anchors score nothing. The shadow is handed out first (before the first fix both are the
same odometry, and at the first fix, which has no past to weigh, the likelier model takes
over without the margin when the fix is beyond the shadow's own gate, with the margin
otherwise): the learned factors earn their use, as the rectifier's
validation makes a learned kappa earn its own (measured with realistic fixes, seeds
200-209: slip-free floor 2.70x -> 1.39x odometry, traction sweep 1.02x -> 0.99x on
average, worst 1.48x -> 1.06x, OU slip 4.36x -> 4.45x the oracle; with the margin at the
first fix too 1.03x, 0.99x and 4.52x, and an FRC-size robot on 5 % slip 20.1 -> 26.8 mm,
which the first fix's rule keeps at 20.1). Without the margin at every first fix, one
first fix 3.5 sigma off (35 mm, camera seed 301, traction plant) handed out the filter,
whose prior took it as a wheel-to-wheel slip pattern: 15.4 mm against odometry's 7.2 for
the rest of the run; with the margin unless the shadow is beyond its gate (measured,
``benchmarks/slip_learning.py``, realistic fixes): slip-free floor, seeds 200-207, 1.45x
odometry (worst 4.31x) -> 1.04x (1.10x); an FRC-size robot and a wheelchair-size one
(seeds 301-304) slip-free 1.68x / 2.05x (worst 3.69x / 5.15x) -> 1.01x / 1.02x, traction
plant 1.20x / 1.32x (worst 1.81x / 2.29x) -> 1.00x / 0.99x; the price, where such a
first fix told the truth and the filter is handed out a few fixes later: OU slip 4.23x ->
4.38x the oracle (seeds 200-209), the benchmark's constant, uneven and varying slip 28.1 /
28.1 / 30.3 -> 29.8 / 29.4 / 30.8 mm (camera seeds 1-12; two seeds of twelve each), the
FRC robot on 5 % slip 22.3 -> 23.4 mm (six seeds). The model in the
background trails by at most ``model_lead_max``, and the shadow, when a fix lands beyond
its gate while the filter is handed out, restarts from the filter's pose: its covariance
knows no slip, so after a wet patch its own pose would never catch up, and a score that
kept every miss would keep it out for tens of fixes (measured: wet patch on wheel 4 from
14 s, exact fixes, 18.7 -> 12.3 mm, WPILib 12.5). A floor that slips as per-wheel factors
say makes the shadow miss every fix, and the filter stays out; a floor that does not (no
slip, or slip that comes and goes with the forces, as on the traction plant) makes the
filter's factors learned from fix noise and transients the worse predictor, and the
odometry with kappa = 1 is handed out (measured: traction plant, mu 0.3, twice the speeds,
realistic fixes 28.3 -> 7.2 mm tracking RMS, odometry 7.2, WPILib 16.8; the kinematic
plant's slip scenarios unchanged). It is multiple-model adaptive estimation
with two models, the cheap one a pose-only filter.

Output smoothing: the estimate handed to the controller is x_pose + o, where o absorbs the
jump of each update and then decays with time constant ``output_time_constant``:
o[j+1] = exp(-T_enc/τ)·o[j]. The controller sees the correction spread over ~τ, not a step.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from .. import _checks
from .._jit import njit
from .._linalg import (
    add_gain,
    add_gram,
    add_scaled,
    column_over,
    copy_mat,
    copy_vec,
    get_flat,
    inv3,
    joseph,
    matmul,
    matmul_bt_identity_below,
    matmul_identity_below,
    minus_outer,
    put_flat,
    scale_cols,
    scale_row_col,
    set_identity,
    symmetrize,
)
from ..geometry import wrap_angle
from ..kinematics import advance, body_increment
from ..layout import COUNTERS_DTYPE, Fix, new_record, record_dtype
from ..params import KALMAN_FIX_SIGMA_MIN, KalmanParams
from .doubt import (
    ACCEPTED,
    AGREED,
    DOUBT_WIDTH,
    FORCED,
    REJECTED,
    allowance,
    doubt_step,
    growth_rate,
    judge,
    on_use,
    remember,
    undo_fits,
    undone_pose,
)
from .odometry import clip_kappa
from .ring import (
    TIME_TOLERANCE_S,
    Ring,
    new_ring,
    ring_advance,
    ring_at_or_before,
    ring_capacity,
    ring_is_future,
    ring_slot,
)
from .skid import configure as skid_configure
from .skid import skid_step

__all__ = [
    "Kalman",
    "KalmanParams",
    "kalman_encoder",
    "kalman_estimate",
    "kalman_fix",
    "kalman_heading",
    "log_likelihood",
]


NX = 8
"""State size: [x m, y m, theta rad, kappa_1..kappa_4, lambda]."""
LAT = 7
"""Index of lambda, the body-frame lateral multiplier (the true lateral displacement is
lambda times what the wheels say: a Mecanum wheel's rollers lose sideways far more than
forward)."""


class KRow(IntEnum):
    """One history row of the filter: state x (NX), covariance P (NX x NX, row-major), the
    encoder increment that led to it (4, rad), the running skid count, the nominal
    shadow's pose (3) and covariance (3 x 3, row-major), and the heading measurement taken
    at that sample (rad, and its variance rad²; 0: none), which a late fix's replay
    applies again."""

    X = 0
    P = NX
    D = NX + NX * NX
    SKID = NX + NX * NX + 4
    X0 = NX + NX * NX + 5
    P0 = NX + NX * NX + 8
    HEADING = NX + NX * NX + 17
    HEADING_VAR = NX + NX * NX + 18


K_ROW_WIDTH = NX + NX * NX + 19

KALMAN_CONFIG_DTYPE = record_dtype(
    [
        ("q_travel", np.float64),  # rad² per rad of wheel travel
        ("q_kappa", np.float64),  # per m of wheel surface travel
        ("wheel_radius", np.float64),  # m
        ("r_xy", np.float64),  # m²: the mean of r_x and r_y (the doubt test's)
        ("r_x", np.float64),  # m²: a fix's variance in world x
        ("r_y", np.float64),  # m²: in world y
        ("r_heading", np.float64),  # rad²
        ("pose_floor", np.float64, (3,)),  # m², m², rad²: P_pose's least diagonal at a fix
        ("gate_chi2", np.float64),
        ("gate_drift", np.float64),
        ("max_rejections", np.int64),
        ("change_chi2", np.float64),
        ("kappa_var0", np.float64),  # prior variance of each kappa, wheel by wheel
        ("kappa_common_var0", np.float64),  # prior variance of the common slip
        ("q_lateral", np.float64),  # per m of body lateral travel
        ("lateral_var0", np.float64),  # prior variance of lambda
        ("out_decay", np.float64),  # exp(-T_enc / tau) of the output smoothing
        ("out_tau", np.float64),  # s: its time constant tau (0: none)
        ("enc_period", np.float64),  # s: the nominal encoder period T_enc
        ("kappa_min", np.float64),
        ("kappa_max", np.float64),
        ("skid_threshold", np.float64),
        ("skid_bound", np.float64),  # rad: the encoders' bound + skid_floor * window
        ("skid_window", np.int64),  # encoder samples per skid-test block
        ("shadow", np.int64),  # 1: run the nominal shadow (KalmanParams.nominal_model)
        ("q_travel0", np.float64),  # the shadow's travel noise, rad² per rad
        ("model_forgetting", np.float64),
        ("model_margin", np.float64),
        ("switch_chi2", np.float64),
        ("model_lead_max", np.float64),
        ("kappa_length", np.float64),  # m: the factors' correlation length (0: random walk)
        ("kappa_mean_gain", np.float64),  # the long-run mean's step at a fix that teaches
    ]
)
"""Constant numbers of the filter (derived from :class:`~mecanum.params.KalmanParams`)."""

KALMAN_STATE_DTYPE = record_dtype(
    [
        ("x", np.float64, (NX,)),  # [x m, y m, theta rad, kappa_1..4, lambda]
        ("P", np.float64, (NX, NX)),
        ("out", np.float64, (3,)),  # output offset o
        ("prev_theta", np.float64, (4,)),  # last encoder reading, rad
        ("skid_count", np.float64),  # running skid count
        ("skid_at_fix", np.float64),  # skid count at the last used fix
        ("skid_acc", np.float64, (3,)),  # skid-test block accumulator
        ("doubt", np.float64, (DOUBT_WIDTH,)),  # the fix test's state (doubt.Doubt)
        ("allow", np.float64, (3,)),  # scratch: the model allowance
        ("undo_factors", np.float64, (NX - 3,)),  # the factors before the last used fix
        ("x0", np.float64, (NX,)),  # the nominal shadow: pose, factors held at nominal
        ("P0", np.float64, (3, 3)),  # its pose covariance
        ("score", np.float64, (2,)),  # faded log-likelihoods: [filter, shadow]
        ("score_t", np.float64),  # capture time of the last scored fix, s (-inf: none)
        ("shadow_out", np.bool_),  # the shadow is handed out
        ("shadow_lost", np.bool_),  # the last fix was beyond the shadow's gate
        ("kappa_out", np.float64, (4,)),  # the factors handed out
        ("kappa_mean", np.float64, (4,)),  # the factors' long-run mean (their reversion target)
        # scratch (the compiled loop allocates nothing)
        ("d", np.float64, (4,)),  # the last encoder increment
        ("f", np.float64, (NX, NX)),  # F
        ("fp", np.float64, (NX, NX)),  # F·P
        ("g", np.float64, (NX, 4)),  # G
        ("xc", np.float64, (NX,)),
        ("pc", np.float64, (NX, NX)),
        ("nu", np.float64, (3,)),
        ("s3", np.float64, (3, 3)),
        ("sinv", np.float64, (3, 3)),
        ("ph", np.float64, (NX, 3)),  # P Hᵀ
        ("gain", np.float64, (NX, 3)),
        ("ikh", np.float64, (NX, NX)),
        ("xb", np.float64, (NX,)),  # the state at the fix's capture before the update
        ("alt", np.float64, (3,)),  # the pose had the last used fix not been used
        ("nu_alt", np.float64, (3,)),  # the innovation against it
        ("x0c", np.float64, (NX,)),  # the shadow at the fix's capture
        ("p0c", np.float64, (3, 3)),
        ("nu0", np.float64, (3,)),
        ("off", np.float64, (3,)),  # the pose's motion from the history row to a capture
        ("zc", np.float64, (3,)),  # the fix's pose taken back to that row
    ]
)
"""State of the filter."""

SCRATCH_FIELDS = (
    "d",
    "f",
    "fp",
    "g",
    "xc",
    "pc",
    "nu",
    "s3",
    "sinv",
    "ph",
    "gain",
    "ikh",
    "allow",
    "xb",
    "alt",
    "nu_alt",
    "x0c",
    "p0c",
    "nu0",
    "off",
    "zc",
)
"""Fields of :data:`KALMAN_STATE_DTYPE` that are work space, not state."""


class Kalman(NamedTuple):
    """The Kalman family's record: ``cfg`` (:data:`KALMAN_CONFIG_DTYPE`), ``state``
    (:data:`KALMAN_STATE_DTYPE`), ``counters`` (:data:`~mecanum.layout.COUNTERS_DTYPE`) and
    the history ``ring`` of :class:`KRow` rows."""

    cfg: np.ndarray
    state: np.ndarray
    counters: np.ndarray
    ring: Ring


def kappa_length(params: KalmanParams) -> float:
    """The factors' correlation length the filter uses, m: ``kappa_correlation_length``, but
    at least 2·(prior variance)/``kappa_walk``², so the stationary variance it relaxes to is
    never below the prior's (driving alone must not make the filter surer of kappa than it
    was at the start); 0 stays 0 (the random walk)."""
    ell = params.kappa_correlation_length
    if ell <= 0.0:
        return 0.0
    var0 = params.kappa_initial_std**2 + params.kappa_common_std**2
    return max(ell, 2.0 * var0 / params.kappa_walk**2)


@njit
def chi2_sf_3(x):
    """P(chi^2 with 3 degrees of freedom > x), in closed form:
    erfc(sqrt(x/2)) + sqrt(2x/pi)·exp(-x/2) (1 for x <= 0)."""
    if not x > 0.0:
        return 1.0
    return math.erfc(math.sqrt(0.5 * x)) + math.sqrt(2.0 * x / math.pi) * math.exp(-0.5 * x)


@njit
def chi2_isf_3(p):
    """The x with P(chi^2 with 3 dof > x) = p (0 < p < 1): Newton's method on the log of
    the tail from a bracketing bisection start, to about 1e-13 relative."""
    lo, hi = 0.0, 1.0
    while chi2_sf_3(hi) > p:
        hi *= 2.0
    for _ in range(60):  # bisection to a few per cent
        mid = 0.5 * (lo + hi)
        if chi2_sf_3(mid) > p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-3 * hi:
            break
    x = 0.5 * (lo + hi)
    target = math.log(p)
    for _ in range(50):
        q = chi2_sf_3(x)
        pdf = math.sqrt(x / (2.0 * math.pi)) * math.exp(-0.5 * x)
        step = (math.log(q) - target) * q / pdf  # d(log q)/dx = -pdf / q
        x_new = min(max(x + step, lo), hi)
        if abs(x_new - x) <= 1e-14 * x:
            return x_new
        x = x_new
    return x


@njit
def change_threshold(base, age):
    """The change detector's squared-distance bar (3 dof) for a fix ``age`` s after the
    last one: the false alarms of ``base`` (``change_chi2``, 11.34: 1 % of consistent
    fixes) per :data:`FORGETTING_PERIOD_S` of fixes, not per fix: the chi2 (3 dof) quantile
    of sf(base)·age/3 s; at ``age`` >= 3 s ``base`` itself. At 1 % per fix a 10 Hz camera
    reset the learned factors a few times a run. The filter built for a scenario takes it
    at the camera's period (:func:`make_kalman`), the drop-in's bank at each fix's age."""
    rate = max(age, 1e-3) / FORGETTING_PERIOD_S
    if not rate < 1.0:
        return base
    return chi2_isf_3(chi2_sf_3(base) * rate)


def make_kalman(
    params: KalmanParams,
    wheel_radius: float,
    encoder_period_s: float,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    encoder_counts: tuple[int, ...] = (0, 0, 0, 0),
    encoder_noise: float = 0.0,
    fix_period: float | None = None,
) -> Kalman:
    """A fresh filter: kappa = 1 with its prior, the pose known exactly. ``encoder_counts``
    (counts/rev per wheel, 0 ideal) and ``encoder_noise`` (rad) set the skid test's bound;
    ``fix_period`` (s, the camera's) sets the change detector's bar
    (:func:`change_threshold`; None: ``change_chi2`` itself)."""
    t_enc = _checks.positive("encoder_period_s", encoder_period_s)
    tau = params.output_time_constant
    cfg = new_record(KALMAN_CONFIG_DTYPE)
    c = cfg[0]
    c["q_travel"] = params.travel_noise**2
    c["q_kappa"] = params.kappa_walk**2
    c["wheel_radius"] = float(wheel_radius)
    sig_xy, sig_th = params.fix_sigma_xy, params.fix_sigma_heading
    c["r_xy"] = (KALMAN_FIX_SIGMA_MIN[0] if sig_xy is None else sig_xy) ** 2
    c["r_x"] = c["r_xy"]
    c["r_y"] = c["r_xy"]
    c["r_heading"] = (KALMAN_FIX_SIGMA_MIN[1] if sig_th is None else sig_th) ** 2
    c["gate_chi2"] = params.gate_chi2
    c["gate_drift"] = params.gate_drift
    c["max_rejections"] = params.max_rejections
    change = params.change_chi2
    c["change_chi2"] = change if fix_period is None else change_threshold(change, float(fix_period))
    c["kappa_var0"] = params.kappa_initial_std**2
    c["kappa_common_var0"] = params.kappa_common_std**2
    c["q_lateral"] = params.lateral_walk**2
    c["lateral_var0"] = params.lateral_initial_std**2
    c["out_decay"] = math.exp(-t_enc / tau) if tau > 0.0 else 0.0
    c["out_tau"] = tau
    c["enc_period"] = t_enc
    c["kappa_min"] = params.kappa_min
    c["kappa_max"] = params.kappa_max
    skid_configure(c, params, t_enc, encoder_counts, encoder_noise)
    c["shadow"] = int(params.nominal_model)
    c["q_travel0"] = params.nominal_travel_noise**2
    c["model_forgetting"] = params.model_forgetting
    c["model_margin"] = params.model_margin
    c["switch_chi2"] = params.switch_chi2
    c["model_lead_max"] = params.model_lead_max
    c["kappa_length"] = kappa_length(params)
    c["kappa_mean_gain"] = params.kappa_mean_gain
    st = new_record(KALMAN_STATE_DTYPE)
    s = st[0]
    s["x"][:3] = _checks.array("initial_pose", initial_pose, (3,))
    s["x"][3:] = 1.0
    s["x0"] = s["x"]
    s["kappa_out"] = 1.0
    s["kappa_mean"] = 1.0
    s["score_t"] = -math.inf
    # the nominal model is handed out until a fix says otherwise: the learned factors earn
    # their use (before the first fix both models are the same odometry)
    s["shadow_out"] = bool(params.nominal_model)
    s["P"][3:7, 3:7] = c["kappa_common_var0"] + c["kappa_var0"] * np.eye(4)
    s["P"][LAT, LAT] = params.lateral_initial_std**2
    s["prev_theta"] = _checks.array("initial_angles", initial_angles, (4,))
    est = Kalman(
        cfg, st, new_record(COUNTERS_DTYPE), new_ring(ring_capacity(history_s, t_enc), K_ROW_WIDTH)
    )
    _push(est.ring, st[0], 0.0, s["d"], c["shadow"])
    return est


@njit
def _push(ring, st, t, d, shadow):
    """Append (x, P, d, skid count and, when ``shadow``, the shadow's pose and covariance)
    stamped t to the history."""
    k = ring_advance(ring, t)
    _store(ring, k, st.x, st.P)
    if shadow:
        _store(ring, k, st.x0, st.P0)
    v = ring.v
    for c in range(4):
        v[k, KRow.D + c] = d[c]
    v[k, KRow.SKID] = st.skid_count
    v[k, KRow.HEADING_VAR] = 0.0  # no heading measurement at this sample (yet)


@njit
def _columns(p):
    """(state column, covariance column) of a history row for a covariance p: the filter's
    (NX x NX) or the shadow's (3 x 3)."""
    if p.shape[0] == NX:
        return KRow.X, KRow.P
    return KRow.X0, KRow.P0


@njit
def _store(ring, k, x, p):
    """Row k of the history takes x and p (the filter's or the shadow's, by p's size)."""
    cx, _ = _columns(p)
    put_flat(ring.v[k], cx, x, p)


@njit
def _load(ring, k, x, p):
    """x and p from row k of the history (the filter's or the shadow's, by p's size; the
    shadow's factors, not in the history, are left as they are)."""
    cx, _ = _columns(p)
    get_flat(ring.v[k], cx, x, p)


@njit
def _predict(cfg, jp_r, x, p, d, f, fp, g, kbar):
    """Propagate mean x (NX,) and covariance p in place by increments d (4,) rad. p is
    (NX, NX) for the filter, or (3, 3) for the nominal shadow, whose factors in x stay at
    their nominal values (the pose block of the same model). f, fp (NX, NX) and g (NX, 4)
    are scratch arrays. The body displacement is R_w·J^+·diag(kappa)·d with its lateral
    part scaled by lambda; then each factor reverts toward its long-run mean kbar (4,) over
    ``kappa_correlation_length`` of its wheel's travel (or random-walks, length 0)."""
    n = p.shape[0]
    full = n == NX
    th0 = x[2]
    lam = x[LAT]
    dx, dy0, dth = body_increment(jp_r, x, 3, d)
    dy = lam * dy0
    advance(x, 0, dx, dy, dth)
    thm = th0 + 0.5 * dth
    cm = math.cos(thm)
    sm = math.sin(thm)
    wx = cm * dx - sm * dy
    wy = sm * dx + cm * dy
    fn = f[:n, :n]
    fpn = fp[:n, :n]
    set_identity(fn, n)
    fn[0, 2] = -wy
    fn[1, 2] = wx
    if full:
        f[0, LAT] = -sm * dy0
        f[1, LAT] = cm * dy0
    # B = Rot(th_mid)·diag(1, lambda, 1)·R_w J^+ (3 x 4): the world pose's change per radian
    # of each wheel (rot and b in fp, scratch until F P is formed below)
    rot = fp[:3, :3]
    b = fp[3:6, :4]
    set_identity(rot, 3)
    rot[0, 0] = cm
    rot[0, 1] = -sm * lam
    rot[1, 0] = sm
    rot[1, 1] = cm * lam
    matmul(rot, jp_r, b)
    if full:
        scale_cols(b, d, f[:3, 3:7])  # dF/dkappa: B·diag(d)
    scale_cols(b, x[3:7], g[:3])  # the travel noise's input: B·diag(kappa)
    # P <- F P Fᵀ; F differs from the identity in the pose rows only
    matmul_identity_below(fn, p, fpn, 3)
    matmul_bt_identity_below(fpn, fn, p, 3)
    q = cfg.q_travel if full else cfg.q_travel0
    add_gram(p, g, q, d, 3)  # the pose block: the four wheels' travel noise
    if full:  # the factors' rows and columns (the pose block is not theirs)
        for c in range(4):
            _kappa_step(cfg, x, p, c, cfg.wheel_radius * abs(d[c]), kbar[c])
    if full:
        p[LAT, LAT] += cfg.q_lateral * abs(dy0)
    symmetrize(p)


@njit
def _kappa_step(cfg, x, p, c, travel, kbar):
    """Factor c over ``travel`` m of its wheel's surface: with a correlation length l > 0 an
    Ornstein-Uhlenbeck step in distance (a = exp(-travel / l): kappa <- kbar + a·(kappa -
    kbar), its row and column of P times a, its variance plus q_k·l/2·(1 - a²), the
    stationary variance q_k·l/2 approached), else the random walk (variance plus
    q_k·travel). Both add q_k·travel for a short step."""
    i = 3 + c
    ell = cfg.kappa_length
    if ell > 0.0:
        a = math.exp(-travel / ell)
        scale_row_col(p, i, a)
        x[i] = kbar + a * (x[i] - kbar)
        p[i, i] += 0.5 * cfg.q_kappa * ell * (1.0 - a * a)
    else:
        p[i, i] += cfg.q_kappa * travel


@njit
def kalman_encoder(est, jp_r, t, theta):
    """One encoder sample at t (s), angles theta (4,) rad: predict, record, decay output."""
    cfg = est.cfg[0]
    st = est.state[0]
    d, prev = st.d, st.prev_theta
    for c in range(4):
        d[c] = theta[c] - prev[c]
        prev[c] = theta[c]
    if skid_step(st.skid_acc, d, cfg.skid_threshold, cfg.skid_bound, cfg.skid_window):
        st.skid_count += 1.0
    _predict(cfg, jp_r, st.x, st.P, d, st.f, st.fp, st.g, st.kappa_mean)
    if cfg.shadow:
        _predict(cfg, jp_r, st.x0, st.P0, d, st.f, st.fp, st.g, st.kappa_mean)
    doubt_step(st.doubt, jp_r, d)
    out = st.out
    decay = _out_decay(cfg, est.ring, t)
    for j in range(3):
        out[j] *= decay
    _push(est.ring, st, t, d, cfg.shadow)


@njit
def capture_offset(ring, j, t, col, off):
    """The pose's motion (3,) from history row j (logical, the newest at or before t) to the
    capture time t, into ``off``: the fraction (t - t_j) / (t_j+1 - t_j) of the increment to
    the next row, the pose columns from ``col`` (``KRow.X`` the filter's, ``KRow.X0`` the
    shadow's); zero when t is row j's time or no later row is stored. At 1 kHz a fix's
    capture time is within a millisecond of a row; at a 20 ms loop the motion in between
    is up to 20 ms of travel (60 mm at 3 m/s), which the fix would otherwise read as error."""
    for i in range(3):
        off[i] = 0.0
    if j + 1 >= ring.idx[1]:
        return
    a = ring_slot(ring, j)
    b = ring_slot(ring, j + 1)
    ta = ring.t[a]
    tb = ring.t[b]
    if not (t > ta + TIME_TOLERANCE_S and tb > ta):
        return
    f = min(1.0, (t - ta) / (tb - ta))
    v = ring.v
    for i in range(3):
        off[i] = f * (v[b, col + i] - v[a, col + i])


@njit
def _out_decay(cfg, ring, t):
    """The output smoothing's factor for the time since the last sample: exp(-dt / tau)
    of the real dt (a loop of 20 ms decays in 20 ms what one of 1 ms decays in 20 samples),
    the precomputed factor when dt is the nominal period (the closed loop: no exp)."""
    n = ring.idx[1]
    if n == 0 or cfg.out_tau <= 0.0:
        return cfg.out_decay
    dt = t - ring.t[ring_slot(ring, n - 1)]
    if abs(dt - cfg.enc_period) <= 1e-6 * cfg.enc_period or dt <= 0.0:
        return cfg.out_decay
    return math.exp(-dt / cfg.out_tau)


@njit(inline=False)
def kalman_fix(est, jp_r, rec):
    """A fix arrives: ``rec`` is the fix record (:class:`~mecanum.layout.Fix`). Returns 0
    used, 1 rejected by the gate, 2 older than the history or stamped in the future."""
    cfg = est.cfg[0]
    st = est.state[0]
    cnt = est.counters[0]
    ring = est.ring
    if ring_is_future(ring, rec[Fix.T]):
        cnt.future_fixes += 1
        return 2
    j = ring_at_or_before(ring, rec[Fix.T])
    if j < 0:
        cnt.late_fixes += 1
        return 2
    k0 = ring_slot(ring, j)
    xc, pc, nu, s, sinv, ph, gain, ikh = st.xc, st.pc, st.nu, st.s3, st.sinv, st.ph, st.gain, st.ikh
    _load(ring, k0, xc, pc)
    floor_pose(cfg, pc)
    # the fix taken back to the row's time (by the estimate's own motion to its capture)
    off, zc = st.off, st.zc
    capture_offset(ring, j, rec[Fix.T], KRow.X, off)
    for i in range(3):
        zc[i] = rec[Fix.X + i] - off[i]
    nu[0] = zc[0] - xc[0]
    nu[1] = zc[1] - xc[1]
    nu[2] = wrap_angle(zc[2] - xc[2])
    al = st.allow
    allowance(st.doubt, cfg.gate_drift, al)
    _innovation_cov(cfg, pc, al, s)
    if inv3(s, sinv) == 0.0:
        cnt.fixes_rejected += 1
        return 1
    d2 = _mahalanobis(nu, sinv)
    verdict = ACCEPTED
    rolled = False
    if d2 > cfg.gate_chi2:
        a = _roll_back(st, cfg, zc, nu, sinv)
        rolled = a >= 0.0
        if rolled:
            cnt.rollbacks += 1
            d2 = a
    if not rolled:
        verdict = judge(st.doubt, nu, d2, xc, zc, rec[Fix.T], cfg, cnt)
    if verdict == REJECTED:
        return 1
    # a roll-back is handled as a re-anchor: the covariance the stray fix collapsed says
    # nothing, so the pose takes this fix and the factors learn nothing from it
    reanchor = verdict != ACCEPTED or rolled
    shadow = cfg.shadow != 0
    was_shadow = st.shadow_out
    surprised = False
    shadow_lost = False
    x0c, p0c, nu0 = st.x0c, st.p0c, st.nu0
    if shadow:
        for r in range(3, NX):
            x0c[r] = st.x0[r]  # the nominal factors
        _load(ring, k0, x0c, p0c)
        floor_pose(cfg, p0c)
        capture_offset(ring, j, rec[Fix.T], KRow.X0, off)
        nu0[0] = rec[Fix.X] - x0c[0] - off[0]
        nu0[1] = rec[Fix.Y] - x0c[1] - off[1]
        nu0[2] = wrap_angle(rec[Fix.THETA] - x0c[2] - off[2])
        if not reanchor:  # a re-anchor compares nothing: the filter was lost
            surprised = _score_models(cfg, st, pc, nu, p0c, nu0, s, sinv, rec[Fix.T])
            shadow_lost = st.shadow_lost
    if reanchor:
        if verdict == FORCED:  # lost: the learned factors go back to the prior mean, the
            for r in range(3, NX):  # nominal ones (1, or a calibration's: the shadow's)
                xc[r] = st.x0[r]
            for c in range(4):  # and so does their long-run mean
                st.kappa_mean[c] = st.x0[3 + c]
        for r in range(NX):
            for c in range(3):
                if r != c:
                    pc[r, c] = 0.0
                    pc[c, r] = 0.0
        for r in range(3):
            pc[r, r] = 1e4 * (nu[r] * nu[r] + al[r]) + 1.0
        _reset_factor_variances(cfg, pc)
        copy_mat(pc, p0c)  # the shadow takes the pose block
    al[0] = 0.0
    al[1] = 0.0
    al[2] = 0.0
    _gain(cfg, pc, s, sinv, ph, gain)
    # the first fix always teaches: before it the factors are only the prior
    changed = not reanchor and cnt.fixes_used > 0 and _mahalanobis(nu, sinv) > cfg.change_chi2
    if changed:
        cnt.kappa_resets += 1
    cnt.fixes_used += 1
    cnt.kappa_updates += 1
    copy_vec(xc, st.xb)
    skid_then = ring.v[k0, KRow.SKID]
    skidded = skid_then - st.skid_at_fix > 0.5
    if skidded and not reanchor:
        cnt.skid_skips += 1
    if skidded or reanchor or changed:
        for r in range(3, NX):
            for c in range(3):
                gain[r, c] = 0.0
    st.skid_at_fix = skid_then
    _apply_gain(cfg, xc, pc, nu, gain, ikh, st.fp)
    _clip_factors(cfg, xc)
    if not (skidded or reanchor or changed):  # what the factors learned moves their mean
        for c in range(4):
            st.kappa_mean[c] += cfg.kappa_mean_gain * (xc[3 + c] - st.kappa_mean[c])
    if changed or reanchor:
        _reset_factor_variances(cfg, pc)
    if verdict == AGREED:
        # the error grew between the two agreeing fixes at this rate of the budget: the
        # factors are off by about that much (twice it: the budget exceeds the motion; at
        # most 0.5, the factors' range), so their variance covers it and the next fix
        # teaches them; with the prior's variance every later fix was refused and
        # re-anchored in turn (30 % slip from one fix to the next: kappa 1.0 for good)
        g = min(2.0 * growth_rate(st.doubt, nu), 0.5)
        for r in range(3, 7):
            pc[r, r] = max(pc[r, r], g * g)
    remember(st.doubt, st.xb, xc, math.inf if verdict != ACCEPTED else d2)
    for r in range(3, NX):
        st.undo_factors[r - 3] = st.xb[r]
    _store(ring, k0, xc, pc)
    if shadow:
        _gain(cfg, p0c, s, sinv, ph, gain)
        _apply_gain(cfg, x0c, p0c, nu0, gain, ikh, st.fp)
        if not reanchor:
            lead = st.score[0] - st.score[1] if was_shadow else st.score[1] - st.score[0]
            # at the first fix the likelier model is handed out when the shadow missed it
            # beyond its gate: no past to hold it
            margin = cfg.model_margin if cnt.fixes_used > 1 or not shadow_lost else 0.0
            if lead > margin or surprised:
                st.shadow_out = not was_shadow
                cnt.model_switches += 1
        if shadow_lost and not st.shadow_out:
            # the shadow, in the background, missed this fix beyond its gate: the floor
            # slipped under it, and its own pose (whose covariance knows no slip) would
            # never catch up; it restarts from the filter's, so its hypothesis is "no slip
            # from this fix on", scored by how well it predicts the next fixes
            for r in range(3):
                x0c[r] = xc[r]
            copy_mat(pc, p0c)  # the pose block
        _store(ring, k0, x0c, p0c)
    # replay the stored increments up to now, and the heading measurements taken with them
    # (without them a replayed row kept the odometry's heading, and at a 10 Hz camera with
    # 100 ms of latency every fix replayed rows a fix before had replayed: the history's
    # heading became the odometry's, the gyro only pulling each new estimate back)
    for m in range(j + 1, ring.idx[1]):
        k = ring_slot(ring, m)
        dk = ring.v[k, KRow.D : KRow.D + 4]
        h_var = ring.v[k, KRow.HEADING_VAR]
        _predict(cfg, jp_r, xc, pc, dk, st.f, st.fp, st.g, st.kappa_mean)
        if h_var > 0.0:
            _heading_update(cfg, xc, pc, st.xb, st.fp, ring.v[k, KRow.HEADING], h_var)
        _store(ring, k, xc, pc)
        if shadow:
            _predict(cfg, jp_r, x0c, p0c, dk, st.f, st.fp, st.g, st.kappa_mean)
            if h_var > 0.0:
                _heading_update(cfg, x0c, p0c, st.xb, st.fp, ring.v[k, KRow.HEADING], h_var)
            _store(ring, k, x0c, p0c)
    # the jump of the estimate handed out (an update, or a switch of model) goes to the
    # output smoothing
    before = st.x0 if was_shadow else st.x
    after = x0c if st.shadow_out else xc
    if cfg.out_tau > 0.0:  # without smoothing the estimate takes the fix at once
        for i in range(3):
            st.out[i] += before[i] - after[i]
    copy_vec(xc, st.x)
    copy_mat(pc, st.P)
    if shadow:
        copy_vec(x0c, st.x0)
        copy_mat(p0c, st.P0)
    _hand_out_factors(st)
    on_use(st.doubt)
    return 0


FORGETTING_PERIOD_S = 3.0
"""The time (s) over which the models' past log-likelihoods fade by ``model_forgetting``
(the fix period it was tuned at)."""


@njit
def score_fade(forgetting, age):
    """The weight of the models' past scores at a fix ``age`` s after the last scored one:
    ``forgetting`` per :data:`FORGETTING_PERIOD_S` (1 at an age of 0 or less)."""
    if not age > 0.0:
        return 1.0
    return forgetting ** (age / FORGETTING_PERIOD_S)


@njit
def _score_models(cfg, st, pc, nu, p0c, nu0, s, sinv, t):
    """Fade both models' scores by ``model_forgetting`` per :data:`FORGETTING_PERIOD_S` of
    time since the last scored fix (captured at t s; with a fix every 3 s, once per fix: at
    10 fixes a second a fade per fix left half a second of memory, and chance leads of a
    few fixes handed the other model out) and add the fix's log-likelihood
    under each: the filter's innovation nu against its P + R, the shadow's nu0 against its
    P0 + R (both at the fix's capture, before this fix). Returns whether the model handed
    out is surprised: this fix is beyond ``switch_chi2`` of its own prediction and likelier by
    ``model_margin`` under the other (then the other is handed out at once, and the old
    one's score is brought down to the new one's, so it has to earn the lead again)."""
    lam = score_fade(cfg.model_forgetting, t - st.score_t)
    st.score_t = max(st.score_t, t)
    ll_f = log_likelihood(cfg, pc, nu, s, sinv)
    d2_f = _mahalanobis(nu, sinv)
    ll_s = log_likelihood(cfg, p0c, nu0, s, sinv)
    d2_s = _mahalanobis(nu0, sinv)
    st.score[0] = lam * st.score[0] + ll_f
    st.score[1] = lam * st.score[1] + ll_s
    # the model in the background trails by at most model_lead_max, however badly it
    # missed: once it predicts better again (the patch is over), a fix or two bring it back
    if st.shadow_out:
        st.score[0] = max(st.score[0], st.score[1] - cfg.model_lead_max)
    else:
        st.score[1] = max(st.score[1], st.score[0] - cfg.model_lead_max)
    st.shadow_lost = d2_s > cfg.gate_chi2
    if st.shadow_out:
        surprised = d2_s > cfg.switch_chi2 and ll_f - ll_s > cfg.model_margin
    else:
        surprised = d2_f > cfg.switch_chi2 and ll_s - ll_f > cfg.model_margin
    if surprised:
        old, new = (1, 0) if st.shadow_out else (0, 1)
        st.score[old] = min(st.score[old], st.score[new])
    return surprised


@njit
def log_likelihood(cfg, p, nu, s, sinv):
    """log N(nu; 0, P_pose + R) up to a constant, for the innovation nu (3,) of a fix
    against a state of pose covariance p[:3, :3] (s, sinv (3, 3) scratch); -1e300 when
    P_pose + R is not positive definite."""
    _fix_cov(cfg, p, s)
    det = inv3(s, sinv)
    if not det > 0.0:
        return -1e300
    return -0.5 * (_mahalanobis(nu, sinv) + math.log(det))


@njit
def _gain(cfg, p, s, sinv, ph, gain):
    """The Kalman gain P Hᵀ (P_pose + R)⁻¹ (H = [I3 0]) into gain[:n] for a covariance p
    (n x n: the filter's or the shadow's); s and sinv hold P_pose + R and its inverse."""
    n = p.shape[0]
    _fix_cov(cfg, p, s)
    inv3(s, sinv)
    for r in range(n):
        for c in range(3):
            ph[r, c] = p[r, c]
    matmul(ph[:n], sinv, gain[:n])


@njit
def _apply_gain(cfg, x, p, nu, gain, ikh, fp):
    """x += K nu and the Joseph form P = (I - K H) P (I - K H)ᵀ + K R Kᵀ, for p of size n
    (the filter's or the shadow's); ikh and fp are scratch."""
    add_gain(x, gain, nu, p.shape[0])
    joseph(p, gain, cfg.r_x, cfg.r_y, cfg.r_heading, ikh, fp)


@njit
def _hand_out_factors(st):
    """The factors the controller gets: the filter's, or the nominal ones while the shadow
    is handed out."""
    src = st.x0 if st.shadow_out else st.x
    for c in range(4):
        st.kappa_out[c] = src[3 + c]


@njit
def _roll_back(st, cfg, z, nu, sinv):
    """The fix ``z`` (3,: its pose taken back to the history row) failed the gate against
    the state xc at its capture (innovation ``nu``): when it passes against the state had
    the last used fix not been used, go back to that state (pose and factors; the
    covariance is kept) and make ``nu`` the innovation there, when it also fits there better
    than the last fix did when it was used. Returns the fix's squared distance there when it
    did, -1 when not (:func:`~mecanum.estimation.doubt.undone_pose`,
    :func:`~mecanum.estimation.doubt.undo_fits`; as the rectifier's ``_roll_back``)."""
    xc, alt, nu_alt = st.xc, st.alt, st.nu_alt
    if not undone_pose(st.doubt, xc, alt):
        return -1.0
    nu_alt[0] = z[0] - alt[0]
    nu_alt[1] = z[1] - alt[1]
    nu_alt[2] = wrap_angle(z[2] - alt[2])
    a = _mahalanobis(nu_alt, sinv)
    if a > cfg.gate_chi2 or not undo_fits(st.doubt, a):
        return -1.0
    for j in range(3):
        xc[j] = alt[j]
        nu[j] = nu_alt[j]
    for r in range(3, NX):
        xc[r] = st.undo_factors[r - 3]
    return a


@njit
def _clip_factors(cfg, x):
    """kappa and lambda into [kappa_min, kappa_max]."""
    clip_kappa(x, 3, cfg.kappa_min, cfg.kappa_max)
    x[LAT] = min(max(x[LAT], cfg.kappa_min), cfg.kappa_max)


@njit
def _reset_factor_variances(cfg, pc):
    """The factors' variances back to at least their priors: each kappa's own, then the
    common mode's (the variance of the four's mean, raised by adding a multiple of 11ᵀ: a
    positive semi-definite addition, so P stays a covariance)."""
    for r in range(3, 7):
        pc[r, r] = max(pc[r, r], cfg.kappa_var0)
    if cfg.kappa_common_var0 > 0.0:
        mean_var = 0.0
        for r in range(3, 7):
            for c in range(3, 7):
                mean_var += pc[r, c]
        top = cfg.kappa_common_var0 + 0.25 * cfg.kappa_var0  # the prior's variance of the mean
        add = top - mean_var / 16.0
        if add > 0.0:
            for r in range(3, 7):
                for c in range(3, 7):
                    pc[r, c] += add
    pc[LAT, LAT] = max(pc[LAT, LAT], cfg.lateral_var0)


@njit
def _fix_cov(cfg, p, s):
    """S = P_pose + R into s (3, 3), for the filter's or the shadow's covariance p."""
    for r in range(3):
        for c in range(3):
            s[r, c] = p[r, c]
    s[0, 0] += cfg.r_x
    s[1, 1] += cfg.r_y
    s[2, 2] += cfg.r_heading


@njit
def floor_pose(cfg, p):
    """Raise the pose variances of p (the filter's or the shadow's) to at least
    ``pose_floor`` (a fix's view of the odometry: WPILib's state standard deviations,
    :mod:`mecanum.wpilib`; 0 in the simulator, where nothing changes)."""
    for i in range(3):
        if p[i, i] < cfg.pose_floor[i]:
            p[i, i] = cfg.pose_floor[i]


@njit
def _innovation_cov(cfg, pc, al, s):
    """S = P_pose + R + diag(max(al - diag(P_pose), 0)) into s (3, 3): the allowance
    covers only what the filter's own covariance does not (the two describe the same
    drift; their sum would widen the gate for the outliers that arrive after a long gap)."""
    _fix_cov(cfg, pc, s)
    s[0, 0] += max(al[0] - pc[0, 0], 0.0)
    s[1, 1] += max(al[1] - pc[1, 1], 0.0)
    s[2, 2] += max(al[2] - pc[2, 2], 0.0)


@njit
def _mahalanobis(nu, sinv):
    d2 = 0.0
    for r in range(3):
        for c in range(3):
            d2 += nu[r] * sinv[r, c] * nu[c]
    return d2


@njit(inline=False)
def kalman_heading(est, heading, var):
    """A heading measurement (a gyro) at the current time: heading rad (continuous or not:
    the innovation is wrapped), variance var rad². Updates the state, the covariance and the
    newest history row (so a late fix replays from the corrected state), the shadow's too."""
    st = est.state[0]
    _heading_update(est.cfg[0], st.x, st.P, st.xc, st.fp, heading, var)
    shadow = est.cfg[0].shadow != 0
    if shadow:
        _heading_update(est.cfg[0], st.x0, st.P0, st.xc, st.fp, heading, var)
    _hand_out_factors(st)
    ring = est.ring
    if ring.idx[1] > 0:
        k = ring_slot(ring, ring.idx[1] - 1)
        _store(ring, k, st.x, st.P)
        if shadow:
            _store(ring, k, st.x0, st.P0)
        ring.v[k, KRow.HEADING] = heading  # for a late fix's replay
        ring.v[k, KRow.HEADING_VAR] = var


@njit
def _heading_update(cfg, x, p, g, fp, heading, var):
    """The scalar heading update of x and p (the filter's NX or the shadow's 3 states; g
    and fp scratch); the factors stay in their bounds."""
    n = p.shape[0]
    s = p[2, 2] + var
    if not s > 0.0:
        return
    nu = wrap_angle(heading - x[2])
    column_over(p, 2, s, g)
    add_scaled(x, g, nu, n)
    fpn = fp[:n, :n]
    minus_outer(p, g, 2, fpn)
    copy_mat(fpn, p)
    symmetrize(p)
    if n == NX:
        _clip_factors(cfg, x)


@njit
def kalman_estimate(est, out):
    """The smoothed pose estimate handed to the controller, into out (3,): the filter's
    pose, or the nominal shadow's while that explains the fixes better."""
    st = est.state[0]
    x = st.x0 if st.shadow_out else st.x
    o = st.out
    for j in range(3):
        out[j] = x[j] + o[j]
