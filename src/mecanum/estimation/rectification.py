"""Position rectification (paper section IV): symptomatic, preventive, and both.

One compiled core serves every built-in encoder estimator: plain odometry (both blocks off),
symptomatic, preventive (``paper`` or ``per-wheel``) and both together. The state lives in a
:class:`RectifierState` of numpy arrays so the simulator and the deployable controller call
the same kernels.

Per encoder sample (period T_enc), :func:`rectifier_encoder`:

- odometry: pose ⊕= exp(J^+·R_w·diag(kappa)·Δtheta), the increment turned into the world
  frame at the corrected heading theta_odo + c_theta (the best heading there is; with
  symptomatic rectification off, c = 0; ``heading_feedback = false``: at theta_odo, the
  paper's form);
- regressor: Φ += Rot(theta_hat)·J^+·R_w·diag(Δtheta) (position rows rotated to the world
  frame at the midpoint heading estimate, heading row unrotated): the κ = 1 displacement,
  linear in kappa, that the preventive learner fits to the vision displacement; theta_hat
  is the corrected heading, and without symptomatic rectification the odometry's plus the
  heading error the last used fix showed (in the odometry's own frame a heading error turns
  Φ away from the fixes' displacement, and the fit shrinks kappa to make up: on a
  figure-eight with fixes every 10 s the paper learner went to 0.8 for a slip of 0.05);
- skid detector: the redundancy residual over blocks of ``skid_window`` s against the
  allowed slip differences plus the encoders' own noise bound (:mod:`.skid`);
- symptomatic low-pass: c[j+1] = c[j] + (1 - exp(-T_enc/T_f))·(e_held - c[j]) (exact
  discretisation of T_f·c' = e_held - c under the zero-order hold of e);
- history: (t, odometry pose, Φ, skid count) for the last ``history_s`` seconds.

Per arriving fix captured at t_k, :func:`rectifier_fix`:

- symptomatic: e_k = p_vis(t_k) - p_odo(t_k) (odometry looked up at the fix's own time:
  latency compensated; heading part wrapped) becomes the held error (the paper's form,
  ``symptomatic_drift = 0``); by default (beyond the paper) the low-pass follows instead the
  average of the e_k that two drift models give, a quiet floor (``symptomatic_drift``, 1e-5
  of the motion budget; 1e-4 before: traction plant, realistic fixes, 7.39 -> 7.24 mm
  against odometry's 7.24, MuJoCo `both` 36.5 -> 30.3, symptomatic alone 28.0 -> 30.3) and a
  slipping one (``gate_drift``): each a Kalman filter per axis on
  the odometry's error (random walk of that drift between fixes, the camera's noise), the
  likelier on the recent fixes handed out (:func:`_averaging_update`). Measured, realistic
  fixes (10 mm, 0.5 degrees; ``benchmarks/slip_learning.py``, seeds 200-209): on a slip-free
  floor symptomatic was 6.7x odometry (every fix's noise became the estimate's), now 1.0x;
  on the traction plant (mu 0.2-0.4, 18 runs) 1.9x, now 1.0x; on OU slip 6.9x the oracle,
  now 7.1x; on MuJoCo ``both`` 27.7 -> 33.3 mm (``mecanum compare --plant mujoco``). A
  third model, :data:`NO_DRIFT` (the odometry is right: held error 0), is handed out first,
  so the averaged noise moves the estimate only once a fix shows a drift (traction plant,
  realistic fixes: the rectified family was above odometry by 0.02 % on 7 runs of 18, and
  on 4 slip-free runs of 6, now on none; OU slip ``both`` 4.86x -> 4.90x the oracle). With
  exact fixes the first fix of a slipping floor hands out a drifting model and every model
  takes every fix whole: the paper's form;
- preventive, over the interval since the previous fix (the start pose counts as fix 0):
  ``paper``: one factor for all wheels, kappa = (Δp_vis·Δp_o1)/|Δp_o1|² with
  Δp_o1 = Φ·1 the κ = 1 odometry displacement (position part), skipped when |Δp_o1| is
  below ``min_travel``; beta = 1 - kappa is the paper's slip rate. Beyond the paper, the
  projection is taken on the displacement linearised at the kappa in use, S·1 (S below:
  the heading coupling included) and the fit dpl: on a straight interval at kappa = 1 it
  is the paper's formula; where the heading turns between fixes, a common factor also
  turns the path, which Φ·1 alone reads as a change of length (figure-eight at 1 m/s, a
  fix every 10 s, seeds 300-319 it was never tuned on: worse than odometry on 8 runs, up
  to 2.04x; now 1, 1.05x; benchmark uneven slip 321 -> 344 mm, realistic varying
  234 -> 196 mm). ``per-wheel``: recursive
  least squares on Δp_vis ≈ S·kappa (3 equations, the heading row weighted by
  ``heading_weight`` m/rad, each of standard deviation ``measurement_sigma`` m) with
  forgetting, and a covariance bound that regularises the
  unobservable front/rear split towards the previous estimate. S = Φ + C is the interval's
  displacement linearised at the kappa in use: C, the heading coupling, is how a factor's
  turn of the heading turns every later increment of the interval (accumulated per sample
  as Σ perp(w)·Φ_theta; without it a heading error grown over a figure-eight's 10 m
  interval left a misfit that linear kappa fitted with a split at its step limit). The
  fixes' heading change is taken modulo 2 pi nearest the odometry's;
  an interval that contained a skid teaches nothing; kappa is clipped to
  [kappa_min, kappa_max];
- validation (``validate_kappa``, beyond the paper): the learned kappa drives the odometry
  only while it has predicted the fixes better than the nominal kappa (1, or a
  calibration's): each new interval adds |dp - S·kappa_learned|² - |dp - S·kappa_nom|²
  (the learned kappa from the intervals before it: out of sample) to a score fading by
  ``validation_forgetting`` per interval, and the learned kappa is used while the score is
  :data:`LEARNED_MARGIN` noise units below 0 (the paper learner is scored with Φ, its own
  model; the per-wheel one with S, whose fit also takes the camera's noise when it is
  larger than ``measurement_sigma``). Before any out-of-sample evidence the score is the
  first interval's own: the nominal misfit against :data:`NOISE_RESIDUAL` times the
  variance the two fixes' noise gives it, counted as at most that much (it is in-sample:
  without the bound a large first misfit kept a learned kappa in use through several
  intervals it predicted worse than kappa = 1; figure-eight at 1 m/s, fixes every 10 s,
  per-wheel learner on eight seeds it was not tuned on: worse than odometry on 5, now 2).
  Otherwise the odometry keeps the nominal kappa (``kappa_fallbacks``) and the learner
  goes on learning. Measured: on a slip-free floor with realistic fixes (10 mm, 0.5
  degrees) both learners were 27-67x worse than plain odometry (kappa learned from the fix
  noise); with the validation they are plain odometry; on the traction plant (mu 0.2-0.4,
  18 runs) 5.0x and 14.6x on average, now 1.0x. The learned factors' long-run mean
  (``mean_gain``: it steps that fraction of the way toward them after each update) is
  scored the same way, and the odometry runs with it when its score is the lower and
  :data:`MEAN_MARGIN` noise units below 0 (``kappa_mean_uses``): where the slip changes
  faster than the fixes come, each interval teaches a kappa the next one no longer has,
  and the mean predicts it better.

The estimate is p_hat = p_odo + c (heading continuous).

Reading of the paper's beta = er/r: er is the position error that accumulated over the
interval and r the distance the odometry (with the uncorrected parameter) says was travelled,
so beta is the fraction of the commanded travel lost; the least-squares projection above is
that ratio taken along the direction of travel, which stays defined on curved paths.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from .. import _checks
from .._jit import njit
from .._linalg import copy_mat, copy_vec, inv3, matmul, matmul_bt, scale, symmetrize
from ..errors import MecanumError
from ..geometry import wrap_angle
from ..kinematics import jacobian_pinv, wheel_step
from ..layout import (
    COUNTERS_DTYPE,
    FIX_SIZE,
    Fix,
    Preventive,
    new_record,
    put_fix,
    record_dict,
    record_dtype,
)
from ..params import KALMAN_FIX_SIGMA_MIN, RectificationParams, VehicleParams
from .doubt import (
    ACCEPTED,
    DOUBT_WIDTH,
    REJECTED,
    allowance,
    doubt_step,
    judge,
    mahalanobis_diag,
    on_use,
    remember,
    undo_fits,
    undo_map,
    undone_pose,
)
from .odometry import clip_kappa
from .ring import Ring, new_ring, ring_capacity, ring_interpolate, ring_is_future, ring_push
from .skid import configure as skid_configure
from .skid import skid_step


class Row(IntEnum):
    """One history row (and the running accumulator): odometry pose, the kappa = 1
    displacement regressor Φ (3 x 4, row-major), the running skid count and the heading
    coupling's running sum A (2 x 4, row-major: Σ perp(w)·Φ_theta, w the world increment
    with the kappa in use, perp(x, y) = (-y, x))."""

    POSE = 0
    PHI = 3
    SKID = 15
    COUPLING = 16


ROW_WIDTH = 24

N_DRIFTS = 3
"""The averaged held errors' drift models: a quiet floor (``symptomatic_drift``), a
slipping one (``gate_drift``, the drift the fix test allows) and :data:`NO_DRIFT`."""

NO_DRIFT = 2
"""The drift model that says the odometry is right: its held error stays 0 (the odometry
since the start or the last re-anchor) and a fix is only the camera's noise about it. It is
handed out first, so a fix's noise moves the estimate only once the fixes show a drift
(on a floor whose odometry error is no drift, the traction plant's creep that comes and
goes with the forces, the averaged noise made symptomatic rectification 1.0002x odometry:
``benchmarks/slip_learning.py --cases traction-seeds``); one fix beyond the camera's noise
by the margin hands out a drifting model (with exact fixes, the first fix of a slipping
floor: the paper's form is unchanged)."""

DRIFT_MARGIN = 2.0
"""The averaged held error handed out changes when another's faded log-likelihood leads by
more than this (the Kalman filter's ``model_margin``)."""

DRIFT_VARIANCE_FLOOR = 1e-8
"""Smallest predicted variance of a fix component (m², rad²) the drift models score it
with: a standard deviation of 0.1 mm (0.1 mrad), finer than a camera resolves. A camera
that says its heading is exact (noise 0) on a floor whose heading does not drift gave the
quiet model a predicted heading variance of nearly 0 while the vehicle crept to a halt: its
log-determinant won it every fix by ~4 and, at rest, the heading's rounding (1e-13 rad
against the clamp at 1e-30) restarted the other model onto it at every fix; a 10 mm
position drift learned in motion was kept for good (0.2 m step on 5 % slip, 5 mm position
noise, 300 fixes). Only the scoring uses the floor: exact fixes are still taken whole."""

DRIFT_LEAD_MAX = 5.0
"""The one in the background trails by at most this (the Kalman filter's
``model_lead_max``)."""

NOISE_RESIDUAL = 11.34 / 3.0
"""Before any out-of-sample evidence, the learned kappa is used at once when the nominal
kappa's misfit of the first interval exceeds this many times the variance the two fixes'
noise alone gives it (11.34: the 99 % point of chi-squared with 3 dof, over its mean)."""

LEARNED_MARGIN = 0.25
"""The learned kappa is used once its out-of-sample score is this many noise units (the fix
noise's share of one interval's residual, ``noise_residual``) below the nominal kappa's,
not merely below: with realistic fixes a noise-learned kappa's score wanders around 0, and
every interval it is used leaves the preventive-only odometry an error it never loses
(traction plant, mu 0.2-0.4, realistic fixes, 18 runs: the per-wheel learner worse than
odometry on 3, up to 6.3x, at 0; on 2, up to 1.9x, at 0.25 with the camera's noise in
the fit)."""

MEAN_MARGIN = 0.5
"""The long-run mean is used once its score is this many noise units below the nominal
kappa's (and below the learned one's): it sits close to the nominal kappa, so its score
is small either way and, on a slip-free floor with realistic fixes, crossed 0 by chance
(per-wheel learner 1.22x odometry on average at 0, 1.00x at 0.5)."""

RECTIFIER_CONFIG_DTYPE = record_dtype(
    [
        ("symptomatic", np.bool_),
        ("heading_feedback", np.bool_),
        ("alpha", np.float64),  # 1 - exp(-T_enc / T_f)
        ("preventive", np.int64),  # a Preventive
        ("min_travel", np.float64),  # m
        ("smoothing", np.float64),
        ("forgetting", np.float64),
        ("covariance_limit", np.float64),
        ("heading_weight", np.float64),  # m/rad
        ("measurement_var", np.float64),  # m²: variance of one fix displacement component
        # (measurement_sigma², or twice the camera's variance when that is larger)
        ("kappa_min", np.float64),
        ("kappa_max", np.float64),
        ("max_kappa_step", np.float64),
        ("skid_threshold", np.float64),
        ("skid_bound", np.float64),  # rad: the encoders' bound + skid_floor * window
        ("skid_window", np.int64),  # encoder samples per skid-test block
        ("r_xy", np.float64),  # m²: assumed variance of a fix's x and y
        ("r_heading", np.float64),  # rad²
        ("gate_chi2", np.float64),
        ("gate_drift", np.float64),
        ("max_rejections", np.int64),
        ("validate", np.bool_),
        ("validation_forgetting", np.float64),
        ("mean_gain", np.float64),  # the long-run mean's step toward the learned factors
        ("noise_residual", np.float64),  # m²: NOISE_RESIDUAL x the fix noise of a residual
        ("avg_drift", np.float64, (N_DRIFTS,)),  # symptomatic_drift, gate_drift (0: off)
        ("avg_r_xy", np.float64),  # m²: the fixes' variance the averaging assumes
        ("avg_r_heading", np.float64),  # rad²
    ]
)
"""Constant numbers of the rectifier (derived from :class:`RectificationParams`)."""

RECTIFIER_STATE_DTYPE = record_dtype(
    [
        ("pose", np.float64, (3,)),  # odometry pose with kappa, world (m, m, rad)
        ("kappa", np.float64, (4,)),  # effective-radius factors in use
        ("learned", np.float64, (4,)),  # the learner's factors (in use once validated)
        ("score", np.float64),  # out-of-sample score: learned minus nominal residuals
        ("kappa_mean", np.float64, (4,)),  # the learned factors' long-run mean (mean_gain > 0)
        ("score_mean", np.float64),  # its out-of-sample score against the nominal factors
        ("nominal", np.float64, (4,)),  # the nominal factors: 1, or the calibration's
        ("corr", np.float64, (3,)),  # symptomatic correction c
        ("held", np.float64, (3,)),  # held error e_k
        # the averaged held errors (symptomatic_drift > 0): one per drift model
        ("held_avg", np.float64, (N_DRIFTS, 3)),
        ("P_avg", np.float64, (N_DRIFTS, 3)),  # their variances per axis (m², m², rad²)
        ("avg_score", np.float64, (N_DRIFTS,)),  # their faded log-likelihoods
        ("avg_best", np.int64),  # the one handed out (-1: the paper's held error)
        ("budget", np.float64, (3,)),  # scratch: (motion budget)² since the last used fix
        ("avg_d2", np.float64, (N_DRIFTS,)),  # scratch: each model's d² of the fix
        ("prev_theta", np.float64, (4,)),  # last encoder reading, rad
        ("acc", np.float64, (ROW_WIDTH,)),  # running Row
        ("prev_fix_pose", np.float64, (3,)),  # vision pose at the previous used fix
        ("prev_fix_row", np.float64, (ROW_WIDTH,)),  # accumulator at the previous used fix
        ("P", np.float64, (4, 4)),  # RLS covariance
        ("dtheta", np.float64, (4,)),  # the last encoder increment, rad
        ("skid_acc", np.float64, (3,)),  # skid-test block accumulator
        ("doubt", np.float64, (DOUBT_WIDTH,)),  # the fix test's state (doubt.Doubt)
        ("kappa_prev", np.float64, (4,)),  # kappa before the last update (for refusal)
        ("allow", np.float64, (3,)),  # scratch: the model allowance
        ("nu", np.float64, (3,)),  # scratch: the innovation
        # scratch of the fix update (the compiled loop allocates nothing)
        ("row", np.float64, (ROW_WIDTH,)),
        ("phi", np.float64, (3, 4)),
        ("sens", np.float64, (3, 4)),  # the interval's sensitivity of the displacement
        ("dpl", np.float64, (3,)),  # and the fixes' displacement it is fitted to
        ("h", np.float64, (3, 4)),
        ("dp", np.float64, (3,)),
        ("y", np.float64, (3,)),
        ("ph", np.float64, (4, 3)),
        ("s3", np.float64, (3, 3)),
        ("sinv", np.float64, (3, 3)),
        ("gain", np.float64, (4, 3)),
        ("kp", np.float64, (4, 4)),
        ("tgt", np.float64, (3,)),  # the estimate's target at the fix: pose + held
        ("alt", np.float64, (3,)),  # and had the last used fix not been used
        # what the last used fix changed, to undo it (:mod:`.doubt`)
        ("undo_kappa", np.float64, (4,)),
        ("undo_learned", np.float64, (4,)),
        ("undo_score", np.float64),
        ("undo_kappa_mean", np.float64, (4,)),
        ("undo_score_mean", np.float64),
        ("undo_kappa_prev", np.float64, (4,)),
        ("undo_P", np.float64, (4, 4)),
        ("undo_prev_pose", np.float64, (3,)),
        ("undo_prev_row", np.float64, (ROW_WIDTH,)),
        ("nu_undo", np.float64, (3,)),  # scratch: the odometry's pose undone
        ("undo_shifted", np.float64),  # 1: the last used fix re-anchored (shifted the odometry)
        ("shift_before", np.float64, (3,)),  # the odometry's pose just before that shift
        ("shift_after", np.float64, (3,)),  # and just after
        ("undo_held_avg", np.float64, (N_DRIFTS, 3)),
        ("undo_P_avg", np.float64, (N_DRIFTS, 3)),
        ("undo_avg_score", np.float64, (N_DRIFTS,)),
        ("undo_avg_best", np.int64),
    ]
)
"""State of the rectifier."""


class Rectifier(NamedTuple):
    """The rectifier family's record: ``cfg`` (:data:`RECTIFIER_CONFIG_DTYPE`), ``state``
    (:data:`RECTIFIER_STATE_DTYPE`), ``counters`` (:data:`~mecanum.layout.COUNTERS_DTYPE`)
    and the history ``ring`` of :class:`Row` rows."""

    cfg: np.ndarray
    state: np.ndarray
    counters: np.ndarray
    ring: Ring


def make_rectifier(
    rect: RectificationParams,
    encoder_period_s: float,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    encoder_counts: tuple[int, ...] = (0, 0, 0, 0),
    encoder_noise: float = 0.0,
    fix_noise: tuple[float, float] | None = None,
) -> Rectifier:
    """A fresh rectifier for ``rect`` with encoder samples every ``encoder_period_s`` s and
    ``history_s`` s of history: kappa = 1, no correction, the start pose as fix 0.
    ``encoder_counts`` (counts/rev per wheel, 0 ideal) and ``encoder_noise`` (rad) set the
    skid test's sensor bound; ``fix_noise`` (m, rad) the fixes' standard deviations (the
    simulator: the camera's; None: ``rect.fix_sigma_xy`` and ``rect.fix_sigma_heading``):
    the averaged held errors' measurement noise, and, at least
    :data:`~mecanum.params.KALMAN_FIX_SIGMA_MIN`, what the validation's first interval
    allows for."""
    t_enc = _checks.positive("encoder_period_s", encoder_period_s)
    cfg = new_record(RECTIFIER_CONFIG_DTYPE)
    c = cfg[0]
    c["symptomatic"] = bool(rect.symptomatic)
    c["heading_feedback"] = bool(rect.heading_feedback)
    t_f = rect.lowpass_time_constant
    if t_f is None:  # unset and not resolved by an estimator's law: the paper's 4 s
        from .registry import LOWPASS_FALLBACK

        t_f = LOWPASS_FALLBACK
    c["alpha"] = -math.expm1(-t_enc / t_f)
    c["preventive"] = int(rect.preventive_code)
    c["min_travel"] = rect.min_travel
    c["smoothing"] = rect.smoothing
    c["forgetting"] = rect.forgetting
    c["covariance_limit"] = rect.covariance_limit
    c["heading_weight"] = rect.heading_weight
    c["kappa_min"] = rect.kappa_min
    c["kappa_max"] = rect.kappa_max
    c["max_kappa_step"] = rect.max_kappa_step
    skid_configure(c, rect, t_enc, encoder_counts, encoder_noise)
    c["r_xy"] = rect.fix_sigma_xy**2
    c["r_heading"] = rect.fix_sigma_heading**2
    c["gate_chi2"] = rect.gate_chi2
    c["gate_drift"] = rect.gate_drift
    c["max_rejections"] = rect.max_rejections
    c["validate"] = bool(rect.validate_kappa)
    c["validation_forgetting"] = rect.validation_forgetting
    c["mean_gain"] = rect.mean_gain
    c["avg_drift"][0] = rect.symptomatic_drift
    c["avg_drift"][1] = max(rect.gate_drift, rect.symptomatic_drift)
    # the variance of one interval's weighted residual from the two fixes' noise alone
    if fix_noise is None:
        sig_xy, sig_th = rect.fix_sigma_xy, rect.fix_sigma_heading
    else:
        sig_xy, sig_th = float(fix_noise[0]), float(fix_noise[1])
    c["avg_r_xy"] = sig_xy**2
    # the per-wheel fit's noise: measurement_sigma, or the camera's own when that is larger
    c["measurement_var"] = max(rect.measurement_sigma**2, 2.0 * sig_xy**2)
    c["avg_r_heading"] = sig_th**2
    sig_xy = max(sig_xy, KALMAN_FIX_SIGMA_MIN[0])
    sig_th = max(sig_th, KALMAN_FIX_SIGMA_MIN[1])
    c["noise_residual"] = (
        NOISE_RESIDUAL * 2.0 * (2.0 * sig_xy**2 + (rect.heading_weight * sig_th) ** 2)
    )
    st = new_record(RECTIFIER_STATE_DTYPE)
    s = st[0]
    pose = _checks.array("initial_pose", initial_pose, (3,))
    s["pose"] = pose
    s["kappa"] = 1.0
    s["learned"] = 1.0
    s["nominal"] = 1.0
    s["score"] = math.nan
    s["kappa_mean"] = 1.0
    s["score_mean"] = math.nan
    s["avg_best"] = NO_DRIFT if rect.symptomatic and rect.symptomatic_drift > 0.0 else -1
    s["kappa_prev"] = 1.0
    s["prev_theta"] = _checks.array("initial_angles", initial_angles, (4,))
    s["P"] = np.eye(4) * rect.initial_covariance
    s["acc"][Row.POSE : Row.POSE + 3] = pose
    s["prev_fix_pose"] = pose  # the known start pose is fix 0
    s["prev_fix_row"] = s["acc"]
    ring = new_ring(ring_capacity(history_s, t_enc), ROW_WIDTH)
    ring_push(ring, 0.0, s["acc"])
    return Rectifier(cfg, st, new_record(COUNTERS_DTYPE), ring)


@njit
def rectifier_encoder(est, jp_r, t, theta):
    """One encoder sample at time t (s): angles theta (4,) rad. Updates ``est`` in place."""
    cfg = est.cfg[0]
    st = est.state[0]
    dtheta, prev, pose, corr, acc = st.dtheta, st.prev_theta, st.pose, st.corr, st.acc
    for c in range(4):
        dtheta[c] = theta[c] - prev[c]
        prev[c] = theta[c]
    th0 = pose[2] + corr[2]
    # the regressor's heading: the corrected one; without symptomatic rectification (no
    # correction) the odometry's plus the heading error the last used fix showed, so that
    # Φ is in the fixes' frame (a turned Φ fits best with kappa too small: the figure-eight)
    threg = th0 if cfg.symptomatic else pose[2] + st.held[2]
    # the increment is turned into the world by the best heading there is, the corrected
    # one: with the odometry's own heading a heading error (30 turns at 5 % slip: radians)
    # would send every displacement, and the position correction with it, the wrong way
    fb = corr[2] if cfg.heading_feedback else 0.0
    pose[2] += fb
    _, _, dth = wheel_step(jp_r, st.kappa, 0, dtheta, pose, 0)
    pose[2] -= fb
    # regressor at the midpoint heading estimate
    thm = threg + 0.5 * dth
    cm = math.cos(thm)
    sm = math.sin(thm)
    wx = 0.0
    wy = 0.0
    for c in range(4):
        px = jp_r[0, c] * dtheta[c]
        py = jp_r[1, c] * dtheta[c]
        ux = cm * px - sm * py
        uy = sm * px + cm * py
        acc[Row.PHI + c] += ux
        acc[Row.PHI + 4 + c] += uy
        wx += ux * st.kappa[c]
        wy += uy * st.kappa[c]
    # the heading coupling: this increment turns with the heading every earlier increment's
    # kappa set (Φ_theta at the midpoint)
    for c in range(4):
        dth_c = jp_r[2, c] * dtheta[c]
        mid = acc[Row.PHI + 8 + c] + 0.5 * dth_c
        acc[Row.COUPLING + c] -= wy * mid
        acc[Row.COUPLING + 4 + c] += wx * mid
        acc[Row.PHI + 8 + c] += dth_c
    if skid_step(st.skid_acc, dtheta, cfg.skid_threshold, cfg.skid_bound, cfg.skid_window):
        acc[Row.SKID] += 1.0
    doubt_step(st.doubt, jp_r, dtheta)
    for j in range(3):
        acc[Row.POSE + j] = pose[j]
    if cfg.symptomatic:
        b = st.avg_best
        for j in range(3):  # held[2] is continuous (see rectifier_fix): no wrap needed
            target = st.held_avg[b, j] if b >= 0 else st.held[j]
            corr[j] += cfg.alpha * (target - corr[j])
    ring_push(est.ring, t, acc)


@njit(inline=False)
def _rls_update(cfg, st, phi, dp):
    """RLS with forgetting on dp (3,) ≈ phi (3, 4)·kappa, heading row weighted."""
    h, y, ph, s, sinv, gain, kp = st.h, st.y, st.ph, st.s3, st.sinv, st.gain, st.kp
    P, kappa = st.P, st.learned
    for r in range(3):
        for c in range(4):
            h[r, c] = phi[r, c]
        y[r] = dp[r]
    for c in range(4):
        h[2, c] *= cfg.heading_weight
    y[2] *= cfg.heading_weight
    matmul_bt(P, h, ph)  # P·Hᵀ
    matmul(h, ph, s)  # H·P·Hᵀ
    for j in range(3):
        s[j, j] += cfg.forgetting * cfg.measurement_var
    if inv3(s, sinv) == 0.0:
        return
    matmul(ph, sinv, gain)
    for j in range(3):
        pred = 0.0
        for c in range(4):
            pred += h[j, c] * kappa[c]
        y[j] -= pred  # innovation
    for r in range(4):
        for j in range(3):
            kappa[r] += gain[r, j] * y[j]
    matmul_bt(gain, ph, kp)  # K·(P·Hᵀ)ᵀ = K·H·P
    tr = 0.0
    for r in range(4):
        for c in range(4):
            P[r, c] = (P[r, c] - kp[r, c]) / cfg.forgetting
    symmetrize(P)
    for r in range(4):
        tr += P[r, r]
    if tr > 4.0 * cfg.covariance_limit:
        scale(P, 4.0 * cfg.covariance_limit / tr)


@njit
def _sensitivity(st, row, prev_row):
    """The interval's displacement as a linear function of kappa, linearised at the kappa in
    use, st.kappa (constant over the interval): the fixes' displacement dp ≈ Φ·kappa +
    C·(kappa - kappa_in_use), C the heading coupling (a change of kappa_c turns the heading,
    and so every later increment of the interval: ∂p/∂kappa_c = Σ perp(w)·(Φ_theta,c since
    the interval began)), so S = Φ + C and dpl = dp + C·kappa_in_use fit dpl ≈ S·kappa.
    Without C a heading error that grew over the interval (0.2 rad over 10 m of a
    figure-eight) left a position misfit linear kappa could only fit by a split at its step
    limit."""
    phi, dp, sens, dpl, ku = st.phi, st.dp, st.sens, st.dpl, st.kappa
    wx = 0.0
    wy = 0.0
    for c in range(4):
        wx += phi[0, c] * ku[c]
        wy += phi[1, c] * ku[c]
    dpl[0] = dp[0]
    dpl[1] = dp[1]
    dpl[2] = dp[2]
    for c in range(4):
        th0 = prev_row[Row.PHI + 8 + c]
        cx = row[Row.COUPLING + c] - prev_row[Row.COUPLING + c] + wy * th0
        cy = row[Row.COUPLING + 4 + c] - prev_row[Row.COUPLING + 4 + c] - wx * th0
        sens[0, c] = phi[0, c] + cx
        sens[1, c] = phi[1, c] + cy
        sens[2, c] = phi[2, c]
        dpl[0] += cx * ku[c]
        dpl[1] += cy * ku[c]


@njit
def _residual(cfg, phi, dp, kappa):
    """Weighted squared residual |dp - Φ·kappa|² of one interval (heading row scaled by
    ``heading_weight``)."""
    r2 = 0.0
    for r in range(3):
        e = dp[r]
        for c in range(4):
            e -= phi[r, c] * kappa[c]
        if r == 2:
            e *= cfg.heading_weight
        r2 += e * e
    return r2


@njit
def _limit_step(cfg, st):
    """The learned kappa within ``max_kappa_step`` of its value before this update, and in
    its bounds: one interval (an outlier the gate let through, an undetectable skid) cannot
    throw the factors to their bounds; a real change of 0.3 takes three fixes."""
    for c in range(4):
        lo = st.kappa_prev[c] - cfg.max_kappa_step
        hi = st.kappa_prev[c] + cfg.max_kappa_step
        st.learned[c] = min(max(st.learned[c], lo), hi)
    clip_kappa(st.learned, 0, cfg.kappa_min, cfg.kappa_max)


@njit
def _refuse_if_worse(cfg, st, phi, dp, cnt):
    """The learner cannot make things worse, step by step: if the learned kappa fits this new
    interval worse than the kappa before the last update did, that update is refused (the
    learned kappa reverts) before the next one."""
    if _residual(cfg, phi, dp, st.learned) > _residual(cfg, phi, dp, st.kappa_prev):
        for c in range(4):
            st.learned[c] = st.kappa_prev[c]
        cnt.refused_updates += 1


@njit
def _paper_update(cfg, st, phi, dp, cnt):
    """The paper's one factor: the projection of the fit ``dp`` (the fixes' displacement) on
    the model's displacement at kappa = 1, ``phi``·1 (the caller gives S and dpl: the paper's
    Φ and Δp_vis when the heading does not turn), smoothed and step-limited (skipped,
    ``short_skips``, below ``min_travel``)."""
    d1x = _phi_one(phi, 0)
    d1y = _phi_one(phi, 1)
    n2 = d1x * d1x + d1y * d1y
    if n2 < cfg.min_travel * cfg.min_travel:
        cnt.short_skips += 1
        return
    k_new = (dp[0] * d1x + dp[1] * d1y) / n2
    for c in range(4):
        st.kappa_prev[c] = st.learned[c]
    k_old = st.learned[0]
    k = k_old + cfg.smoothing * (k_new - k_old)
    for c in range(4):
        st.learned[c] = k
    _limit_step(cfg, st)
    cnt.kappa_updates += 1


@njit
def _phi_one(phi, r):
    """Component r of Φ·1: the interval's odometry displacement with kappa = 1."""
    return phi[r, 0] + phi[r, 1] + phi[r, 2] + phi[r, 3]


@njit
def _informative(cfg, phi):
    """Whether the odometry moved at least ``min_travel`` over the interval (the heading
    change counted at ``heading_weight`` m/rad): the validation scores only such intervals,
    so a vehicle at rest does not fade the evidence for a learned kappa away (with
    :data:`LEARNED_MARGIN` the paper's step of Fig. 8 fell back to kappa = 1 after 20 s at
    rest)."""
    dx = _phi_one(phi, 0)
    dy = _phi_one(phi, 1)
    dh = cfg.heading_weight * _phi_one(phi, 2)
    return dx * dx + dy * dy + dh * dh >= cfg.min_travel * cfg.min_travel


@njit
def _validate(cfg, st, phi, dp):
    """Score the learned kappa and its long-run mean out of sample: how much worse each
    predicted this new interval (learned from the intervals before it) than the nominal kappa
    (1, or the calibration's) did, added to the faded score of the intervals before. The fix
    noise is in every residual alike, so a score's expectation is the difference of the two
    kappas' own errors."""
    r1 = _residual(cfg, phi, dp, st.nominal)
    if math.isnan(st.score):
        # no learned kappa has predicted an interval yet: the evidence is this interval's
        # own, the nominal misfit against what the fix noise alone explains, counted at most
        # as one such noise unit: it is in-sample, so the first interval the learned kappa
        # predicts worse than the nominal one out of sample outweighs it
        st.score = max(cfg.noise_residual - r1, -cfg.noise_residual)
        st.score_mean = st.score
    else:
        d = _residual(cfg, phi, dp, st.learned) - r1
        st.score = cfg.validation_forgetting * st.score + d
        d = _residual(cfg, phi, dp, st.kappa_mean) - r1
        st.score_mean = cfg.validation_forgetting * st.score_mean + d


@njit
def _step_mean(cfg, st):
    """The long-run mean steps by ``mean_gain`` toward the factors just learned."""
    for c in range(4):
        st.kappa_mean[c] += cfg.mean_gain * (st.learned[c] - st.kappa_mean[c])


@njit
def _apply_learned(cfg, st, cnt):
    """The kappa in use: without validation the learned one; with it, of the learned factors
    and their long-run mean (``mean_gain`` > 0) the one with the lower out-of-sample score
    while that is below -:data:`LEARNED_MARGIN` (the mean: -:data:`MEAN_MARGIN`) noise units
    (it predicted the fixes better than the nominal kappa; the mean counted as
    ``kappa_mean_uses``), else the nominal one (``kappa_fallbacks``)."""
    src = st.learned
    if cfg.validate:
        mean_bar = -MEAN_MARGIN * cfg.noise_residual
        use_mean = cfg.mean_gain > 0.0 and st.score_mean < min(st.score, mean_bar)
        if use_mean:
            src = st.kappa_mean
            cnt.kappa_mean_uses += 1
        elif not st.score < -LEARNED_MARGIN * cfg.noise_residual:
            src = st.nominal
            cnt.kappa_fallbacks += 1
    for c in range(4):
        st.kappa[c] = src[c]


@njit(inline=False)
def rectifier_fix(est, rec):
    """A fix arrives: ``rec`` is the fix record (:class:`~mecanum.layout.Fix`; the arrival
    flag is not read). Updates ``est`` in place.

    Returns 0 when used, 1 when the fix failed the consistency test (:mod:`.doubt`; counted
    as ``fixes_rejected``), 2 when the capture time is older than the history (dropped and
    counted as ``late_fixes``: the history span is too short for the latency), stamped in the
    future (counted as ``future_fixes``) or neither
    rectification is on (plain odometry uses no fix; nothing is counted).
    """
    cfg = est.cfg[0]
    if not (cfg.symptomatic or cfg.preventive != Preventive.OFF):
        return 2
    st = est.state[0]
    cnt = est.counters[0]
    row = st.row
    if ring_is_future(est.ring, rec[Fix.T]):
        cnt.future_fixes += 1
        return 2
    code = ring_interpolate(est.ring, rec[Fix.T], row)
    if code < 0:
        cnt.late_fixes += 1
        return 2
    fx, fy, fth = rec[Fix.X], rec[Fix.Y], rec[Fix.THETA]
    # the innovation: how much the odometry's error changed since the last used fix (the
    # heading as an angle difference)
    held, nu, al = st.held, st.nu, st.allow
    nu[0] = fx - row[Row.POSE] - held[0]
    nu[1] = fy - row[Row.POSE + 1] - held[1]
    nu[2] = wrap_angle(fth - row[Row.POSE + 2] - held[2])
    # the part of it the heading error predicts: the odometry's displacement since the last
    # used fix, turned by the error of the heading it was integrated with (v = the innovation
    # less that part)
    prev_row = st.prev_fix_row
    ox = row[Row.POSE] - prev_row[Row.POSE]
    oy = row[Row.POSE + 1] - prev_row[Row.POSE + 1]
    he = held[2] - (st.corr[2] if cfg.heading_feedback else 0.0)  # that the odometry used
    ce = math.cos(he) - 1.0
    se = math.sin(he)
    v = st.dp  # scratch here; the preventive block below recomputes it
    v[0] = nu[0] - (ce * ox - se * oy)
    v[1] = nu[1] - (se * ox + ce * oy)
    v[2] = nu[2]
    allowance(st.doubt, 1.0, st.budget)  # before on_use restarts it (squared)
    allowance(st.doubt, cfg.gate_drift, al)
    d2 = mahalanobis_diag(v, cfg.r_xy + al[0], cfg.r_xy + al[1], cfg.r_heading + al[2])
    tgt = st.tgt  # the estimate's target at the capture: odometry + held error
    for j in range(3):
        tgt[j] = row[Row.POSE + j] + held[j]
    verdict = ACCEPTED
    rolled = -1.0
    if d2 > cfg.gate_chi2:
        rolled = _roll_back(cfg, st, nu, v, al)
    if rolled >= 0.0:
        cnt.rollbacks += 1
        d2 = rolled
    else:
        # the odometry's own pose: the motion between two rejected fixes is compared in the
        # frame it was integrated in (doubt.on_reject)
        verdict = judge(
            st.doubt,
            v,
            d2,
            row[Row.POSE : Row.POSE + 3],
            rec[Fix.X : Fix.THETA + 1],
            rec[Fix.T],
            cfg,
            cnt,
        )
    if verdict == REJECTED:
        return 1
    copy_vec(st.kappa, st.undo_kappa)
    copy_vec(st.learned, st.undo_learned)
    st.undo_score = st.score
    copy_vec(st.kappa_mean, st.undo_kappa_mean)
    st.undo_score_mean = st.score_mean
    copy_vec(st.kappa_prev, st.undo_kappa_prev)
    copy_mat(st.P, st.undo_P)
    copy_vec(st.prev_fix_pose, st.undo_prev_pose)
    copy_vec(st.prev_fix_row, st.undo_prev_row)
    copy_mat(st.held_avg, st.undo_held_avg)
    copy_mat(st.P_avg, st.undo_P_avg)
    copy_vec(st.avg_score, st.undo_avg_score)
    st.undo_avg_best = st.avg_best
    reanchor = verdict != ACCEPTED
    if reanchor:
        # lost: the learned factors are the likely cause (one interval of an undetectable
        # skid teaches the per-wheel learner factors at its bounds); they go back to the
        # nominal ones (1, or a calibration's)
        for c in range(4):
            st.kappa[c] = st.nominal[c]
            st.learned[c] = st.nominal[c]
            st.kappa_prev[c] = st.nominal[c]
            st.kappa_mean[c] = st.nominal[c]
        st.score = math.nan
        st.score_mean = math.nan
    cnt.fixes_used += 1
    on_use(st.doubt)
    for j in range(3):
        st.alt[j] = tgt[j] + nu[j]  # the target after this fix: the fix itself
    remember(st.doubt, tgt, st.alt, math.inf if reanchor else d2)
    if reanchor:
        # the odometry itself moves onto the fix (its heading error would otherwise keep
        # turning every later displacement); the held error restarts at 0 and the correction
        # takes the opposite of the shift, so the estimate does not jump: the low-pass moves
        # it onto the fix (without symptomatic rectification the estimate is the odometry)
        copy_vec(st.pose, st.shift_before)
        st.undo_shifted = 1.0
        for j in range(3):
            e = held[j] + nu[j]
            al[j] = e  # the shift, kept for the interval's start row below
            st.pose[j] += e
            held[j] = 0.0
            for m in range(N_DRIFTS):
                st.held_avg[m, j] = 0.0
            if cfg.symptomatic:
                st.corr[j] -= e
        copy_vec(st.pose, st.shift_after)
        for m in range(N_DRIFTS):  # the fix's noise is in the shifted odometry now
            st.P_avg[m, 0] = cfg.avg_r_xy
            st.P_avg[m, 1] = cfg.avg_r_xy
            st.P_avg[m, 2] = cfg.avg_r_heading
    else:
        st.undo_shifted = 0.0
        if st.avg_best >= 0:
            _averaging_update(cfg, st, row, fx, fy, fth)
        # the held error, its heading continuous: the low-pass then turns the short way round
        for j in range(3):
            held[j] += nu[j]
    if cfg.preventive != Preventive.OFF:
        phi, dp, prev_row, prev_pose = st.phi, st.dp, st.prev_fix_row, st.prev_fix_pose
        for r in range(3):
            for c in range(4):
                phi[r, c] = row[Row.PHI + 4 * r + c] - prev_row[Row.PHI + 4 * r + c]
        dp[0] = fx - prev_pose[0]
        dp[1] = fy - prev_pose[1]
        # the fixes' heading change is known modulo 2 pi only: the one nearest the
        # odometry's kappa = 1 change (a figure-eight turns 10 rad between fixes 10 s apart;
        # the wrapped change made the learner fit a 2 pi residual)
        h1 = _phi_one(phi, 2)
        dp[2] = h1 + wrap_angle(fth - prev_pose[2] - h1)
        skidded = row[Row.SKID] - prev_row[Row.SKID] > 0.5
        if skidded or reanchor:  # the interval teaches nothing
            if not reanchor:
                cnt.skid_skips += 1
        else:
            # both learners fit the displacement linearised with the heading coupling (S,
            # dpl); the paper's factor is judged by the kappa-linear Φ, the per-wheel one by
            # S (scored by S the paper learner took noise for slip on the traction plant:
            # worse than odometry on 1 of 18 runs, 2.18x)
            paper = cfg.preventive == Preventive.PAPER
            _sensitivity(st, row, prev_row)
            model, fit = phi, dp
            if not paper:
                model, fit = st.sens, st.dpl
            if _informative(cfg, phi):  # an interval at rest is no evidence either way
                _validate(cfg, st, model, fit)
            _refuse_if_worse(cfg, st, model, fit, cnt)
            if paper:
                _paper_update(cfg, st, st.sens, st.dpl, cnt)
            else:
                for c in range(4):
                    st.kappa_prev[c] = st.learned[c]
                _rls_update(cfg, st, st.sens, st.dpl)
                _limit_step(cfg, st)
                cnt.kappa_updates += 1
            _step_mean(cfg, st)
            _apply_learned(cfg, st, cnt)
    prev_pose = st.prev_fix_pose
    prev_pose[0] = fx
    prev_pose[1] = fy
    prev_pose[2] = fth
    for j in range(ROW_WIDTH):
        prev_row[j] = row[j]
    if reanchor:  # the next interval starts from the shifted odometry
        for j in range(3):
            prev_row[Row.POSE + j] += al[j]
    return 0


@njit
def _averaging_update(cfg, st, row, fx, fy, fth):
    """The averaged held errors (``symptomatic_drift`` > 0; beyond the paper, which takes
    every fix whole): per drift model d (``avg_drift``: a quiet floor and a slipping one;
    the third, :data:`NO_DRIFT`, keeps its held error at 0 and is only scored), a
    Kalman filter per axis on the odometry's error, which random-walks by (d x the motion
    budget since the last used fix)² between fixes (``st.budget``), measured with the fixes'
    noise (``avg_r_*``). Each adds the fix's log-likelihood under it to a score fading by
    ``validation_forgetting`` per fix; the one handed out changes when another leads by
    :data:`DRIFT_MARGIN` (multiple-model adaptive estimation: a quiet floor averages the
    fixes' noise away, a slipping one follows its drift), and the other trails by at most
    :data:`DRIFT_LEAD_MAX`. A fix beyond ``gate_chi2`` of the one in the background restarts
    it from the posterior of the one handed out (a quiet floor that slipped for a while: the
    quiet model takes over again from where the slipping one is); the one handed out is not
    restarted (one fix of 4 sigma, which a camera gives now and then, would otherwise be
    taken whole and then averaged out slowly)."""
    nu = st.y  # scratch
    r0 = cfg.avg_r_xy
    r2 = cfg.avg_r_heading
    bp = st.budget[0]  # (motion budget)², m²
    bth = st.budget[2]  # rad²
    for m in range(N_DRIFTS):
        ha, pa = st.held_avg[m], st.P_avg[m]
        d = cfg.avg_drift[m]
        q0 = d * d * bp
        q2 = d * d * bth
        nu[0] = fx - row[Row.POSE] - ha[0]
        nu[1] = fy - row[Row.POSE + 1] - ha[1]
        nu[2] = wrap_angle(fth - row[Row.POSE + 2] - ha[2])
        s0 = max(pa[0] + q0 + r0, DRIFT_VARIANCE_FLOOR)
        s1 = max(pa[1] + q0 + r0, DRIFT_VARIANCE_FLOOR)
        s2 = max(pa[2] + q2 + r2, DRIFT_VARIANCE_FLOOR)
        d2 = mahalanobis_diag(nu, s0, s1, s2)
        ll = -0.5 * (d2 + math.log(s0) + math.log(s1) + math.log(s2))
        st.avg_score[m] = cfg.validation_forgetting * st.avg_score[m] + ll
        st.avg_d2[m] = d2
        if m == NO_DRIFT:  # its held error is 0 by hypothesis: nothing to learn
            continue
        for j in range(3):
            prior = pa[j] + (q2 if j == 2 else q0)
            sj = prior + (r2 if j == 2 else r0)
            k = prior / sj if sj > 0.0 else 1.0
            ha[j] += k * nu[j]
            pa[j] = (1.0 - k) * prior
    b = st.avg_best
    for m in range(N_DRIFTS):
        if m == b:
            continue
        if st.avg_d2[m] > cfg.gate_chi2 and m != NO_DRIFT:
            # it missed beyond its gate while the other is handed out: it restarts from
            # the other's posterior (its hypothesis: "my drift from this fix on")
            for j in range(3):
                st.held_avg[m, j] = st.held_avg[b, j]
                st.P_avg[m, j] = st.P_avg[b, j]
        # the model in the background trails by at most DRIFT_LEAD_MAX (one huge miss is
        # forgiven after a fix or two it predicts better)
        st.avg_score[m] = max(st.avg_score[m], st.avg_score[b] - DRIFT_LEAD_MAX)
    for m in range(N_DRIFTS):
        if st.avg_score[m] > st.avg_score[b] + DRIFT_MARGIN:
            b = m
    st.avg_best = b


@njit
def _roll_back(cfg, st, nu, v, al):
    """The fix failed the gate (innovation ``nu``, its heading-adjusted part ``v``, against
    the target ``st.tgt`` = pose + held at its capture): when it passes against the target
    had the last used fix not been used, undo that fix (the held error, the factors, the
    learner's covariance and the interval's start go back; the target becomes that one) and
    shift ``nu`` and ``v`` to the innovation there. Returns the fix's squared distance
    there when it did, -1 when not (:func:`~mecanum.estimation.doubt.undone_pose`,
    :func:`~mecanum.estimation.doubt.undo_fits`)."""
    tgt, alt = st.tgt, st.alt
    if not undone_pose(st.doubt, tgt, alt):
        return -1.0
    d0 = alt[0] - tgt[0]
    d1 = alt[1] - tgt[1]
    d2h = alt[2] - tgt[2]
    a = mahalanobis_diag(
        (v[0] - d0, v[1] - d1, v[2] - d2h),
        cfg.r_xy + al[0],
        cfg.r_xy + al[1],
        cfg.r_heading + al[2],
    )
    if a > cfg.gate_chi2 or not undo_fits(st.doubt, a):
        return -1.0
    st.held[0] += d0
    st.held[1] += d1
    st.held[2] += d2h
    nu[0] -= d0
    nu[1] -= d1
    nu[2] -= d2h
    v[0] -= d0
    v[1] -= d1
    v[2] -= d2h
    copy_vec(st.undo_kappa, st.kappa)
    copy_vec(st.undo_learned, st.learned)
    st.score = st.undo_score
    copy_vec(st.undo_kappa_mean, st.kappa_mean)
    st.score_mean = st.undo_score_mean
    copy_vec(st.undo_kappa_prev, st.kappa_prev)
    copy_mat(st.undo_P, st.P)
    copy_vec(st.undo_prev_pose, st.prev_fix_pose)
    copy_vec(st.undo_prev_row, st.prev_fix_row)
    copy_mat(st.undo_held_avg, st.held_avg)
    copy_mat(st.undo_P_avg, st.P_avg)
    copy_vec(st.undo_avg_score, st.avg_score)
    st.avg_best = st.undo_avg_best
    if st.undo_shifted > 0.5:
        # the undone fix re-anchored: it moved the odometry itself (the estimate of a
        # preventive-only rectifier), not the held error; the odometry goes back too, the
        # motion since turned by the heading it changed, and the held error keeps the target
        # at the undone one (the symptomatic correction takes the opposite of the move, so
        # the estimate does not jump: the low-pass brings it back)
        d = st.nu_undo
        undo_map(st.shift_before, st.shift_after, st.pose, d)
        for j in range(3):
            dj = d[j] - st.pose[j]
            st.pose[j] = d[j]
            st.held[j] -= dj
            if cfg.symptomatic:
                st.corr[j] -= dj
        st.undo_shifted = 0.0
    copy_vec(alt, tgt)  # = pose + the held error as shifted
    return a


@njit
def rectifier_estimate(est, out):
    """p_hat = p_odo + c into ``out`` (3,), world (m, m, rad continuous)."""
    st = est.state[0]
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
        self.record = make_rectifier(
            rect, encoder_period_s, history_s, initial_pose, initial_angles
        )
        self._state = self.record.state[0]
        self._jp_r = params.wheel_radius * jacobian_pinv(params)
        self._t = 0.0

    def encoder(self, t: float, wheel_angles: object) -> None:
        """One encoder sample: time t (s, increasing), angles (4,) rad."""
        t = _checks.finite("t", t)
        if t <= self._t:
            raise MecanumError(f"t: expected a time after {self._t} s, got {t} s")
        theta = _checks.array("wheel_angles", wheel_angles, (4,))
        rectifier_encoder(self.record, self._jp_r, t, theta)
        self._t = t

    def fix(self, capture_time: float | None, pose: object = None) -> bool:
        """Use the fix of ``pose`` (3,) captured at ``capture_time`` s; None means no fix.

        Returns True when the fix was used.
        """
        if capture_time is None:
            return False
        rec = np.empty(FIX_SIZE)
        p = _checks.array("pose", pose, (3,))
        put_fix(rec, _checks.finite("capture_time", capture_time), p[0], p[1], p[2])
        return rectifier_fix(self.record, rec) == 0

    @property
    def estimate(self) -> np.ndarray:
        """Estimated world pose (x m, y m, theta rad)."""
        out = np.empty(3)
        rectifier_estimate(self.record, out)
        return out

    @property
    def kappa(self) -> np.ndarray:
        """Effective-radius factors (4,) = 1 - beta."""
        return self._state["kappa"].copy()

    @property
    def odometry_pose(self) -> np.ndarray:
        """The odometry pose without the symptomatic correction."""
        return self._state["pose"].copy()

    @property
    def counters(self) -> dict[str, int]:
        """Decisions so far (:data:`~mecanum.layout.COUNTERS_DTYPE`)."""
        return record_dict(self.record.counters)
