"""A bank of Kalman filters chosen by the fixes (multiple-model adaptive estimation), compiled
as one update and one fix: the robotpy drop-in's estimator (:mod:`mecanum.wpilib`).

The bank holds M filters of :mod:`~mecanum.estimation.kalman` (the same kernels as the
``kalman`` estimator), each a hypothesis about the floor, fed the same odometry, gyro and
fixes. Each fix adds to each model's score its log-likelihood: the fix z against the
model's own state and covariance at the capture time t (the history row at or before t,
moved on to t), log N(z; x(t), P_pose(t) + R), past scores fading by ``forgetting`` per
:data:`~mecanum.estimation.kalman.FORGETTING_PERIOD_S` of time:

    score_m <- forgetting^(age / 3 s) · score_m + log N_m(z)

A fix the model handed out refuses (an outlier, until fixes agree it is not) scores each
model with its squared distance counted only up to the gate, so outliers do not vote for
the model whose covariance is widest. The model handed out changes when another leads by
``margin``; at the first scored fix, which has no past to weigh, without the margin when
the model handed out predicted that fix beyond ``first_fix_chi2``. With ``error_rule`` a
model also has to have predicted the fixes clearly closer than the one handed out (their
faded sum of squared position errors, before each fix was seen, below :data:`ERROR_LEAD`
of its): a likelihood rewards a vaguer model
when the fixes' stated noise is too small, and the learner it hands out then reads that
noise as slip. A switch hands the difference of the two estimates to the new model's
output smoothing (when it has one), so the estimate does not jump.

Layout (all plain arrays, so a new history length is new data, not a new compiled
specialisation): ``models`` (M,) of :data:`MODEL_DTYPE` (each filter's config, state and
counters), the histories ``ring_t`` (M, H), ``ring_v`` (M, H, W) and ``ring_idx`` (M, 2),
and the bank's own record ``head`` (1,) of :data:`HEAD_DTYPE` (the clock, the scores, the
model handed out, the bad-input counts). Times inside are the bank's clock: the caller's
time minus its first sample's, plus 1 ms (the filters' history starts at 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._checks import HEADING_BOUND, POSE_BOUND
from .._jit import COMPILED, njit
from ..geometry import wrap_angle
from ..layout import COUNTERS_DTYPE, FIX_SIZE, Fix, new_record, new_records, record_dtype
from ..sensors import STEP_CHECK_DTYPE, check_step, configure_step_check
from .kalman import (
    FORGETTING_PERIOD_S,
    K_ROW_WIDTH,
    KALMAN_CONFIG_DTYPE,
    KALMAN_STATE_DTYPE,
    Kalman,
    KRow,
    _load,
    _mahalanobis,
    capture_offset,
    change_threshold,
    floor_pose,
    kalman_encoder,
    kalman_estimate,
    kalman_fix,
    kalman_heading,
    log_likelihood,
    score_fade,
)
from .ring import Ring, ring_at_or_before, ring_interpolate, ring_slot

MAX_MODELS = 4
"""Models a bank holds at most."""

ERROR_LEAD = 0.5
"""With ``error_rule``, a model takes over only when its faded squared prediction error is
below this fraction of the handed-out model's (its predictions about 30 % closer in RMS):
on a floor that does not slip, a learner reading the fixes' noise as slip came out a
little closer by chance now and then."""

MODEL_DTYPE = record_dtype(
    [("cfg", KALMAN_CONFIG_DTYPE), ("state", KALMAN_STATE_DTYPE), ("counters", COUNTERS_DTYPE)]
)
"""One filter of the bank (its history lives in the bank's ring arrays)."""

HEAD_DTYPE = record_dtype(
    [
        ("n_models", np.int64),
        ("active", np.int64),  # the model handed out
        ("scored", np.bool_),  # a fix has been scored (kept across resets)
        ("score", np.float64, (MAX_MODELS,)),  # faded log-likelihoods
        ("sq_error", np.float64, (MAX_MODELS,)),  # faded squared position prediction errors
        ("error_rule", np.bool_),  # a model takes over only if it also predicted closer
        ("change_base", np.float64, (MAX_MODELS,)),  # each model's change_chi2
        ("margin", np.float64),  # the lead a model needs to take over
        ("first_fix_chi2", np.float64),  # the first fix's bar (see the module docstring)
        ("forgetting", np.float64),  # the scores' weight after 3 s
        ("change_period", np.float64),  # s: the change detector's false alarms are per this
        ("last_fix_t", np.float64),  # capture time of the last fix (bank clock, s)
        ("started", np.bool_),  # a sample has set the time base
        ("t0", np.float64),  # caller's time of the bank clock's origin, s
        ("t", np.float64),  # caller's time of the last sample, s
        ("off_clock", np.int64),  # samples in a row off the clock
        ("max_step", np.float64),  # s: the longest step between two samples
        ("rebase_samples", np.int64),  # off-clock samples in a row that rebase the clock
        ("nominal_step", np.float64),  # s: the step the clock advances by at a rebase
        ("wheel_bound", np.float64),  # m: |wheel position| above this is a bad sample
        ("gyro0", np.float64),  # raw gyro reading of heading 0, rad
        ("gyro_var", np.float64),  # rad²: the gyro's variance
        ("raw_gyro", np.float64),  # the last good raw gyro reading, rad
        ("raw_wheels", np.float64, (4,)),  # the last good wheel positions, m
        ("encoders", STEP_CHECK_DTYPE),  # the wheels' step check (m, m/s)
        ("wheels", np.float64, (4,)),  # scratch: this sample's
        ("out", np.float64, (3,)),  # the estimate handed out (x m, y m, theta rad)
        ("bad_samples", np.int64),
        ("bad_fixes", np.int64),
        ("fix", np.float64, (FIX_SIZE,)),  # scratch: the fix record
        ("ll", np.float64, (MAX_MODELS, 4)),  # scratch: (ll, gated ll, d², |error|²)
        ("ll_ok", np.int64, (MAX_MODELS,)),  # scratch: 1 when the fix lies in the model's history
        ("verdict", np.int64, (MAX_MODELS,)),  # scratch: each model's kalman_fix verdict
        ("pose_a", np.float64, (3,)),  # scratch
        ("pose_b", np.float64, (3,)),  # scratch
        ("row", np.float64, (K_ROW_WIDTH,)),  # scratch: an interpolated history row
    ]
)
"""The bank's own record."""


class Bank(NamedTuple):
    """The arrays of a bank (see the module docstring)."""

    models: np.ndarray
    ring_t: np.ndarray
    ring_v: np.ndarray
    ring_idx: np.ndarray
    head: np.ndarray


def model_view(bank: Bank, m: int) -> Kalman:
    """Model m as a :class:`~mecanum.estimation.kalman.Kalman` record (views, not copies),
    for Python code."""
    mo = bank.models
    return Kalman(
        mo["cfg"][m : m + 1],
        mo["state"][m : m + 1],
        mo["counters"][m : m + 1],
        Ring(bank.ring_t[m], bank.ring_v[m], bank.ring_idx[m]),
    )


@njit
def _model(models, ring_t, ring_v, ring_idx, m):
    return Kalman(
        models.cfg[m : m + 1],
        models.state[m : m + 1],
        models.counters[m : m + 1],
        Ring(ring_t[m], ring_v[m], ring_idx[m]),
    )


if not COMPILED:  # the Python backend: the views are made once per model and kept
    _model_views = _model

    def _model(models, ring_t, ring_v, ring_idx, m):
        views = models.__dict__.setdefault("_models", {})
        est = views.get(m)
        if est is None:
            est = views[m] = _model_views(models, ring_t, ring_v, ring_idx, m)
        return est


# ------------------------------------------------------------------ the update


@njit
def _wheels_ok(w, bound):
    for c in range(4):
        if not abs(w[c]) <= bound:  # NaN fails too
            return False
    return True


@njit(inline=False)
def bank_update(models, ring_t, ring_v, ring_idx, head, jp, t, fl, fr, rl, rr, gyro):
    """One odometry sample at the caller's time t (s): wheel positions fl, fr, rl, rr (m),
    raw gyro reading (rad). Returns (status, x, y, theta) of the estimate handed out;
    status 0 used, 1 dropped (a non-finite or out-of-range time or wheel, or a time not
    after the last sample or more than ``max_step`` after it; after ``rebase_samples`` such
    samples in a row the clock is taken as reset and the bank goes on from the new time
    base), counted in ``bad_samples``; so is a sample with a wheel that moved more than it
    can since the last sample used (:func:`mecanum.sensors.check_step` on ``head.encoders``
    over the bank clock; after ``REZERO_SAMPLES`` of a wheel that goes on consistently from
    a jump, the wheel is re-zeroed and the sample used). A non-finite or out-of-range gyro
    leaves the heading unmeasured (counted) while the wheels still count."""
    h = head[0]
    w = h.wheels
    w[0] = fl
    w[1] = fr
    w[2] = rl
    w[3] = rr
    if not (math.isfinite(t) and _wheels_ok(w, h.wheel_bound)):
        h.bad_samples += 1
        return 1, h.out[0], h.out[1], h.out[2]
    t0 = h.t0 if h.started else t
    counted = False
    if h.started and not (h.t < t <= h.t + h.max_step):
        h.off_clock += 1
        h.bad_samples += 1
        if h.off_clock < h.rebase_samples:
            return 1, h.out[0], h.out[1], h.out[2]
        t0 += t - h.t - h.nominal_step  # the clock was reset: go on from here
        counted = True
    tb = t - t0 + 1e-3
    if check_step(h.encoders, tb, w, w) > 0:  # a wheel moved more than it can
        if not counted:
            h.bad_samples += 1
        return 1, h.out[0], h.out[1], h.out[2]
    h.off_clock = 0
    h.t0 = t0
    h.started = True
    h.t = t
    heading = gyro - h.gyro0
    gyro_ok = math.isfinite(heading) and abs(heading) <= HEADING_BOUND
    if gyro_ok:
        h.raw_gyro = gyro
    else:
        h.bad_samples += 1
    for c in range(4):
        h.raw_wheels[c] = w[c] + h.encoders.offset[c]  # as read (w: re-zeros taken out)
    for m in range(h.n_models):
        est = _model(models, ring_t, ring_v, ring_idx, m)
        kalman_encoder(est, jp, tb, w)
        if gyro_ok:
            kalman_heading(est, heading, h.gyro_var)
    bank_hand_out(models, ring_t, ring_v, ring_idx, head)
    return 0, h.out[0], h.out[1], h.out[2]


@njit(inline=False)
def bank_hand_out(models, ring_t, ring_v, ring_idx, head):
    """The active model's estimate into ``head.out``."""
    h = head[0]
    kalman_estimate(_model(models, ring_t, ring_v, ring_idx, h.active), h.out)


# ------------------------------------------------------------------ the fix


@njit
def _score(est, t, z, out):
    """(log N(z; x(t), P_pose(t) + R), the same with the squared distance counted only up
    to the gate, the squared distance, the squared position error |z_xy - x_xy(t)|² m²) of
    the fix z (3,) captured at t (bank clock) into ``out`` (4,), under model ``est``'s state
    at t (the history row at or before t, moved on
    to t; P_pose floored as a fix sees it, :func:`~mecanum.estimation.kalman.floor_pose`).
    Returns False when t is outside the model's history or P_pose + R is singular."""
    ring = est.ring
    j = ring_at_or_before(ring, t)
    if j < 0:
        return False
    st = est.state[0]
    cfg = est.cfg[0]
    x, p = st.xc, st.pc
    _load(ring, ring_slot(ring, j), x, p)
    floor_pose(cfg, p)
    off = st.off
    capture_offset(ring, j, t, KRow.X, off)
    nu = st.nu
    for i in range(3):
        nu[i] = z[i] - off[i] - x[i]
    nu[2] = wrap_angle(nu[2])
    ll = log_likelihood(cfg, p, nu, st.s3, st.sinv)
    if ll <= -1e299:
        return False
    d2 = _mahalanobis(nu, st.sinv)
    out[0] = ll
    out[1] = ll + 0.5 * max(0.0, d2 - cfg.gate_chi2)
    out[2] = d2
    out[3] = nu[0] * nu[0] + nu[1] * nu[1]
    return True


@njit
def fix_ok(x, y, theta, ts):
    """Whether a fix's pose (m, m, rad) is finite and within range and its time finite."""
    in_range = abs(x) <= POSE_BOUND and abs(y) <= POSE_BOUND and abs(theta) <= HEADING_BOUND
    return in_range and math.isfinite(ts)


@njit
def set_std_devs(models, n_models, sx, sy, sh, sigma_xy_max, sigma_heading_max, floor):
    """The fixes' standard deviations (x m, y m, heading rad), each clamped into
    [1e-9, max], and the pose floor ``floor`` (3,) (m², m², rad²) into every model."""
    sx = min(max(sx, 1e-9), sigma_xy_max)
    sy = min(max(sy, 1e-9), sigma_xy_max)
    sh = min(max(sh, 1e-9), sigma_heading_max)
    for m in range(n_models):
        c = models.cfg[m : m + 1][0]
        c.r_x = sx * sx
        c.r_y = sy * sy
        c.r_xy = 0.5 * (c.r_x + c.r_y)
        c.r_heading = sh * sh
        for i in range(3):
            c.pose_floor[i] = floor[i]


@njit(inline=False)
def bank_fix(models, ring_t, ring_v, ring_idx, head, jp, x, y, theta, ts):
    """A fix of the pose (x m, y m, theta rad) captured at the caller's time ts (s).
    Returns (status, x, y, theta) of the estimate handed out afterwards: status 0
    processed (each model used or refused it, counted in its counters), 1 dropped as bad
    input (non-finite or out-of-range; counted in ``bad_fixes``), 2 before the first
    sample (no time base yet; counted in ``bad_fixes``)."""
    h = head[0]
    if not fix_ok(x, y, theta, ts):
        h.bad_fixes += 1
        return 1, h.out[0], h.out[1], h.out[2]
    if not h.started:
        h.bad_fixes += 1
        return 2, h.out[0], h.out[1], h.out[2]
    t = ts - h.t0 + 1e-3
    fix = h.fix
    fix[Fix.ARRIVED] = 1.0
    fix[Fix.T] = t
    fix[Fix.X] = x
    fix[Fix.Y] = y
    fix[Fix.THETA] = theta
    z = h.pose_a
    z[0] = x
    z[1] = y
    z[2] = theta
    age = t - h.last_fix_t
    fade = score_fade(h.forgetting, age)
    h.last_fix_t = max(t, h.last_fix_t)
    n = h.n_models
    for m in range(n):
        est = _model(models, ring_t, ring_v, ring_idx, m)
        h.ll_ok[m] = 1 if _score(est, t, z, h.ll[m]) else 0
    for m in range(n):
        est = _model(models, ring_t, ring_v, ring_idx, m)
        est.cfg[0].change_chi2 = change_threshold(
            h.change_base[m], age * FORGETTING_PERIOD_S / h.change_period
        )
        h.verdict[m] = kalman_fix(est, jp, fix)
    active = h.active
    refused = h.verdict[active] == 1
    for m in range(n):
        if h.ll_ok[m] == 1:
            h.score[m] = fade * h.score[m] + h.ll[m, 1 if refused else 0]
            h.sq_error[m] = fade * h.sq_error[m] + h.ll[m, 3]
    best = 0
    for m in range(1, n):
        if h.score[m] > h.score[best]:
            best = m
    margin = h.margin
    if not h.scored and h.ll_ok[active] == 1:
        h.scored = True
        if h.ll[active, 2] > h.first_fix_chi2:
            margin = 0.0
    closer = not h.error_rule or h.sq_error[best] < ERROR_LEAD * h.sq_error[active]
    if best != active and h.score[best] > h.score[active] + margin and closer:
        before = h.pose_a
        after = h.pose_b
        kalman_estimate(_model(models, ring_t, ring_v, ring_idx, active), before)
        new = _model(models, ring_t, ring_v, ring_idx, best)
        kalman_estimate(new, after)
        if new.cfg[0].out_tau > 0.0:  # smoothed: the switch does not jump either
            out = new.state[0].out
            for i in range(3):
                out[i] += before[i] - after[i]
        h.active = best
    bank_hand_out(models, ring_t, ring_v, ring_idx, head)
    return 0, h.out[0], h.out[1], h.out[2]


@njit(inline=False)
def bank_sample(ring_t, ring_v, ring_idx, head, ts):
    """The handed-out model's pose at the caller's time ts (s), interpolated between the
    updates around it and clamped to its history: (found, x, y, theta); found is False
    before the first sample."""
    h = head[0]
    m = h.active
    ring = Ring(ring_t[m], ring_v[m], ring_idx[m])
    if ring.idx[1] == 0 or not h.started:
        return False, 0.0, 0.0, 0.0
    row = h.row
    ring_interpolate(ring, ts - h.t0 + 1e-3, row)
    return True, row[KRow.X], row[KRow.X + 1], row[KRow.X + 2]


def new_bank(
    filters: list[Kalman], step_rate_bound: float = math.inf, step_slack: float = 0.0
) -> Bank:
    """A bank of the given filters (fresh from :func:`~mecanum.estimation.kalman.make_kalman`,
    all with the same history length), the first handed out, its clock not started; the
    wheels' step check bounds a wheel's step at ``step_rate_bound`` (m/s) x the time since
    its last accepted sample + ``step_slack`` (m) (default: no bound), from the first
    filter's wheel readings."""
    n = len(filters)
    if not 1 <= n <= MAX_MODELS:
        raise ValueError(f"a bank holds 1 to {MAX_MODELS} models, got {n}")
    h_len, width = filters[0].ring.v.shape
    models = new_records(MODEL_DTYPE, n)
    ring_t = np.zeros((n, h_len))
    ring_v = np.zeros((n, h_len, width))
    ring_idx = np.zeros((n, 2), dtype=np.int64)
    head = new_record(HEAD_DTYPE)
    bank = Bank(models, ring_t, ring_v, ring_idx, head)
    for m, f in enumerate(filters):
        put_model(bank, m, f)
    h = head[0]
    h["n_models"] = n
    h["last_fix_t"] = -math.inf
    ref = filters[0].state[0]["prev_theta"]
    configure_step_check(h["encoders"], step_rate_bound, step_slack, math.inf, ref)
    return bank


def put_model(bank: Bank, m: int, f: Kalman) -> None:
    """Model m of the bank takes the filter f's config, state, counters and history."""
    bank.models["cfg"][m] = f.cfg[0]
    bank.models["state"][m] = f.state[0]
    bank.models["counters"][m] = f.counters[0]
    bank.ring_t[m] = f.ring.t
    bank.ring_v[m] = f.ring.v
    bank.ring_idx[m] = f.ring.idx


def warm_args(bank: Bank, jp: np.ndarray) -> list[tuple]:
    """``(entry point, arguments)`` of every compiled entry point the drop-in calls (for
    :func:`mecanum._jit.warm`)."""
    ring = (bank.models, bank.ring_t, bank.ring_v, bank.ring_idx, bank.head)
    return [
        (bank_update, (*ring, jp, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (bank_fix, (*ring, jp, 0.0, 0.0, 0.0, 0.0)),
        (bank_sample, (*ring[1:], 0.0)),
        (bank_hand_out, ring),
        (fix_ok, (0.0, 0.0, 0.0, 0.0)),
        (set_std_devs, (bank.models, 1, 1.0, 1.0, 1.0, 1.0, 1.0, np.zeros(3))),
    ]


__all__ = [
    "HEAD_DTYPE",
    "MAX_MODELS",
    "MODEL_DTYPE",
    "Bank",
    "bank_fix",
    "bank_hand_out",
    "bank_sample",
    "bank_update",
    "model_view",
    "new_bank",
    "put_model",
    "set_std_devs",
]
