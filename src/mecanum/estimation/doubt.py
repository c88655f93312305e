"""Doubting fixes: the consistency test every fix-using estimator applies, and re-anchoring.

A fix is compared with the estimate at its capture time. The innovation ν = p_fix − p̂
(heading wrapped) has, for a consistent fix, the covariance

    S = P + R + diag(m_p², m_p², m_θ²)

with P the estimator's own pose covariance (zero for the rectified family, which keeps none),
R = diag(σ_xy², σ_xy², σ_θ²) the fix's, and a *model allowance* m that grows with the motion
since the last used fix: m_p = ``drift``·b_p, m_θ = ``drift``·b_θ, where the *budgets*

    b_p = Σ_samples Σ_i |(R_w·J^+)_{xy,i}|·|Δθ_i|,   b_θ = Σ_samples Σ_i |(R_w·J^+)_{θ,i}|·|Δθ_i|

are the largest displacement and heading error the odometry could have made had every wheel's
factor been off by 1 (``drift`` is the fraction of that allowed: 0.1 accepts any slip up to
about 10 % on every wheel, or a skid of one wheel, and refuses a 1 m outlier after 1 m of
travel). A fix whose squared Mahalanobis distance νᵀS⁻¹ν exceeds ``gate_chi2`` is rejected
and counted.

Never staying lost: when a fix is rejected right after another rejected one and the two
agree (the motion between the two fixes, seen from the first, is the motion the estimator
made between their captures, seen from its pose at the first: within the gate of 2R plus a
quarter of the allowance of that motion, :data:`AGREE_FRACTION`), the fixes agree with each
other and the estimator is what is wrong: the fix is accepted as a re-anchor (counted as
``reanchors``).
The innovations also agree when the second points within 10 degrees of the first and is no
smaller (:data:`GROWING_COS`): an error that grows in one direction is a wrong factor, not a
stray fix. Independent outliers rarely agree either way, so they seldom re-anchor the
estimator; a lost estimator needs two fixes to recover. An estimator whose error keeps
growing (a wrong learned factor turns the heading, and the position error grows faster than
any allowance) is re-anchored by force after ``max_rejections`` consecutive rejections, and
then also forgets its learned factors (they are what made it lost).

Undoing a fix the gate should not have let through: an outlier that arrives after a long gap
(the allowance has grown with the motion since the last used fix) or one that agreed by chance
with the outlier rejected before it passes, and the estimator is then wrong by the outlier; the
next true fix fails the gate against it, and would be refused. So each family remembers the
pose its last used fix moved it from and to (:func:`remember`). A fix that fails the gate
against the estimate is tested again against the estimate *had that last fix not been used*
(:func:`undone_pose`: the same motion since, from the pose before it); when it passes there,
and fits there better than the last fix fitted when it was used (:func:`undo_fits`), the
last fix was the stray one: the estimator goes back (its learned factors too) and uses the
new fix (counted as ``rollbacks``). Only the last used fix can be undone, and only by a
fix that the current estimate refuses, so a consistent estimator is never moved by it.

The state of the test is a (:data:`DOUBT_WIDTH`,) array per estimator
(:class:`Doubt` indices): the running budgets, the budgets at the last used fix, the number of
consecutive rejections, the last rejected innovation with its budgets, and the last used
fix's pose before and after it (with a flag: 1 when it can be undone).
"""

from __future__ import annotations

import math
from enum import IntEnum

from .._jit import njit
from ..geometry import wrap_angle


class Doubt(IntEnum):
    """Indices of the doubt state (:data:`DOUBT_WIDTH`,)."""

    BP = 0  # running position budget, m
    BTH = 1  # running heading budget, rad
    FIX_BP = 2  # budgets at the last used fix
    FIX_BTH = 3
    REJECTED = 4  # consecutive rejections
    NU = 5  # the last rejected innovation (3,)
    REJ_BP = 8  # budgets at it
    REJ_BTH = 9
    UNDO = 10  # 1: the last used fix can be undone
    BEFORE = 11  # the estimate at that fix's capture, before it was used (3,)
    AFTER = 14  # and after (3,)
    REJ_FIX = 17  # the last rejected fix's pose (3,)
    REJ_EST = 20  # the estimator's pose at its capture (3,)
    D2 = 23  # the last used fix's squared Mahalanobis distance when it was used
    REJ_T = 24  # capture time of the last rejected fix kept for the agreement test, s
    RUN_T = 25  # capture time of the first rejection of the run, s


DOUBT_WIDTH = 26

AGREE_FRACTION = 0.25
"""The agreement test of two rejected fixes allows a quarter of the gate's drift between
them: a lost estimator whose error has stopped growing fast re-anchors; two independent
outliers rarely agree that closely (1 m outliers after 1.7 m of budget: only when their
directions are within about 5 degrees; at half the drift, 10 degrees, 20 % outliers of 1 m
re-anchored the estimators onto an outlier in about one run in 15)."""


@njit
def doubt_step(doubt, jp_r, dtheta):
    """Add one encoder increment dtheta (4,) rad to the budgets (jp_r (3, 4) = R_w·J^+)."""
    bp = 0.0
    bth = 0.0
    for c in range(4):
        a = abs(dtheta[c])
        bp += math.sqrt(jp_r[0, c] * jp_r[0, c] + jp_r[1, c] * jp_r[1, c]) * a
        bth += abs(jp_r[2, c]) * a
    doubt[Doubt.BP] += bp
    doubt[Doubt.BTH] += bth


@njit
def allowance(doubt, drift, out):
    """The model allowance variances (m², m², rad²) since the last used fix into out (3,)."""
    mp = drift * (doubt[Doubt.BP] - doubt[Doubt.FIX_BP])
    mth = drift * (doubt[Doubt.BTH] - doubt[Doubt.FIX_BTH])
    out[0] = mp * mp
    out[1] = mp * mp
    out[2] = mth * mth


@njit
def mahalanobis_diag(nu, v0, v1, v2):
    """νᵀ diag(v)⁻¹ ν for a diagonal covariance (a zero variance counts as 1e-30)."""
    return (
        nu[0] * nu[0] / max(v0, 1e-30)
        + nu[1] * nu[1] / max(v1, 1e-30)
        + nu[2] * nu[2] / max(v2, 1e-30)
    )


GROWING_COS = math.cos(math.radians(10.0))
"""Two rejected innovations whose positions point within 10 degrees of each other, the second
no smaller, are an error that grows: the estimator is lost (two independent outliers of one
size do that with probability 1/36; at 30 degrees, 1/12, it was the commonest way 20 %
outliers of 1 m re-anchored an estimator onto an outlier)."""

KEEP = 0
"""on_reject: the fix stays rejected."""
AGREED = 1
"""on_reject: it agrees with the fix rejected before it: use it as a re-anchor."""
FORCED = 2
"""on_reject: ``max_rejections`` in a row: re-anchor on it and forget the learned factors."""


AGREE_MIN_S = 0.5
"""Two rejected fixes are tested for agreement only when captured at least this far apart
(s); a rejected fix closer after the one kept for the test is counted but does not replace
it. A camera at 10 Hz gives consecutive outliers tenths of a second apart, which the
agreement test was not made for (tuned on fixes seconds apart, where this changes nothing):
5 % outliers of 1 m re-anchored the drop-in onto an outlier twice a minute."""

FORCE_MIN_S = 1.0
"""A forced re-anchor needs ``max_rejections`` rejections in a row spanning at least this
long (s): three outliers in a row at 10 Hz are 0.2 s, not an estimator lost for good."""


@njit
def on_reject(doubt, nu, est, fix, t, r_xy, r_heading, drift, gate_chi2, max_rejections):
    """A fix ``fix`` (3,) captured at t s failed the gate with innovation nu (3,) against
    the estimator's pose ``est`` (3,) at its capture (m, m, rad): :data:`KEEP` (it is
    recorded as the last rejected one, unless it came within :data:`AGREE_MIN_S` of that),
    :data:`AGREED` or :data:`FORCED` (``max_rejections`` > 0 rejections in a row before it,
    spanning :data:`FORCE_MIN_S`).

    Two rejected fixes agree when the motion between them is the motion the estimator made
    between their captures, each seen from its own start pose (the body frame of the first
    fix against the estimator's frame at it): a lost estimator is wrong about where it is,
    not about how it moved since, and a heading error it picked up (a skid while turning)
    turns its world-frame error with every metre but leaves this relative motion right;
    two independent outliers differ by their offsets."""
    run = doubt[Doubt.REJECTED]
    if run == 0.0:
        doubt[Doubt.RUN_T] = t
    elif max_rejections > 0 and run >= max_rejections and t - doubt[Doubt.RUN_T] >= FORCE_MIN_S:
        return FORCED
    agree = False
    soon = run >= 1.0 and t - doubt[Doubt.REJ_T] < AGREE_MIN_S
    if soon:  # too close after the kept one to tell an outlier from a lost estimator
        doubt[Doubt.REJECTED] += 1.0
        return KEEP
    if run >= 1.0:
        mp = AGREE_FRACTION * drift * (doubt[Doubt.BP] - doubt[Doubt.REJ_BP])
        mth = AGREE_FRACTION * drift * (doubt[Doubt.BTH] - doubt[Doubt.REJ_BTH])
        f, e = Doubt.REJ_FIX, Doubt.REJ_EST
        cf = math.cos(doubt[f + 2])
        sf = math.sin(doubt[f + 2])
        ce = math.cos(doubt[e + 2])
        se = math.sin(doubt[e + 2])
        fx = fix[0] - doubt[f]
        fy = fix[1] - doubt[f + 1]
        ex = est[0] - doubt[e]
        ey = est[1] - doubt[e + 1]
        d0 = (cf * fx + sf * fy) - (ce * ex + se * ey)
        d1 = (-sf * fx + cf * fy) - (-se * ex + ce * ey)
        d2 = wrap_angle((fix[2] - doubt[f + 2]) - (est[2] - doubt[e + 2]))
        vp = 2.0 * r_xy + mp * mp
        vth = 2.0 * r_heading + mth * mth
        agree = d0 * d0 / vp + d1 * d1 / vp + d2 * d2 / max(vth, 1e-30) <= gate_chi2
        # or the error grows in one direction (a wrong factor, not a stray fix)
        n1 = math.hypot(doubt[Doubt.NU], doubt[Doubt.NU + 1])
        n2 = math.hypot(nu[0], nu[1])
        if n1 > 0.0 and n2 >= n1:
            cos = (nu[0] * doubt[Doubt.NU] + nu[1] * doubt[Doubt.NU + 1]) / (n1 * n2)
            agree = agree or cos >= GROWING_COS
    if agree:
        return AGREED
    doubt[Doubt.REJECTED] += 1.0
    doubt[Doubt.REJ_T] = t
    for j in range(3):
        doubt[Doubt.NU + j] = nu[j]
        doubt[Doubt.REJ_FIX + j] = fix[j]
        doubt[Doubt.REJ_EST + j] = est[j]
    doubt[Doubt.REJ_BP] = doubt[Doubt.BP]
    doubt[Doubt.REJ_BTH] = doubt[Doubt.BTH]
    return KEEP


ACCEPTED = -1
"""judge: the fix passed the gate."""
REJECTED = KEEP
"""judge: the fix is rejected (and counted)."""


@njit
def judge(doubt, nu, d2, est, fix, t, cfg, cnt):
    """The verdict on a fix ``fix`` (3,) captured at t s with innovation nu (3,) against the
    estimator's pose ``est`` (3,) at its capture and squared Mahalanobis distance d2 against the
    estimator's gate covariance: :data:`ACCEPTED`, :data:`REJECTED` (counted as
    ``fixes_rejected``), or a re-anchor, :data:`AGREED` or :data:`FORCED` (counted as
    ``reanchors``). ``cfg`` is the estimator's config record (``r_xy``, ``r_heading``,
    ``gate_drift``, ``gate_chi2``, ``max_rejections``), ``cnt`` its counters."""
    if d2 <= cfg.gate_chi2:
        return ACCEPTED
    verdict = on_reject(
        doubt,
        nu,
        est,
        fix,
        t,
        cfg.r_xy,
        cfg.r_heading,
        cfg.gate_drift,
        cfg.gate_chi2,
        cfg.max_rejections,
    )
    if verdict == KEEP:
        cnt.fixes_rejected += 1
    else:
        cnt.reanchors += 1
    return verdict


@njit
def growth_rate(doubt, nu):
    """How fast the error grew between the last rejected fix and this one (innovation nu
    (3,)): |Δν_xy| over the position budget between them (a fraction of the error every
    wheel's factor off by 1 would have made; 0 when no budget was spent)."""
    db = doubt[Doubt.BP] - doubt[Doubt.REJ_BP]
    if not db > 0.0:
        return 0.0
    return math.hypot(nu[0] - doubt[Doubt.NU], nu[1] - doubt[Doubt.NU + 1]) / db


@njit
def remember(doubt, before, after, d2):
    """A fix was used: the estimate at its capture time was ``before`` (3,) and became
    ``after`` (3,) (m, m, rad), and it lay at squared Mahalanobis distance ``d2`` from the
    estimate it was tested against (inf for a re-anchor): it can be undone until the next
    used fix, by a fix that fits the undone estimate better (:func:`undo_fits`)."""
    doubt[Doubt.UNDO] = 1.0
    doubt[Doubt.D2] = d2
    for j in range(3):
        doubt[Doubt.BEFORE + j] = before[j]
        doubt[Doubt.AFTER + j] = after[j]


@njit
def undone_pose(doubt, pose, out):
    """The estimate ``pose`` (3,) had the last used fix not been used, into ``out`` (3,):
    the motion since that fix (from ``after``) turned by the heading it changed and added to
    ``before``. Returns False (``out`` untouched) when there is no fix to undo."""
    if doubt[Doubt.UNDO] < 0.5:
        return False
    b, a = Doubt.BEFORE, Doubt.AFTER
    undo_map(doubt[b : b + 3], doubt[a : a + 3], pose, out)
    return True


@njit
def undo_fits(doubt, d2):
    """Whether a fix at squared distance ``d2`` from the estimate had the last used fix not
    been used may undo it: it must fit there better than the last fix fitted when it was
    used. Of the two fixes one is the stray one; the one kept is the one that fits its
    estimate better (a true fix that corrected a large drift, followed by an outlier that
    fits the uncorrected estimate within the gate's allowance, keeps the true fix:
    measured, the 1 h soak of ``benchmarks/soak.py``, `both (paper)`, a 484 mm outlier
    rolled back the fix before it and the estimate went 523 mm off)."""
    return d2 < doubt[Doubt.D2]


@njit
def undo_map(before, after, pose, out):
    """Undo a jump of a pose from ``before`` to ``after`` (3,) for a pose that has moved on
    since, to ``pose`` (3,): the motion since ``after``, turned by the heading the jump
    changed, added to ``before``, into ``out`` (3,) (m, m, rad)."""
    dth = before[2] - after[2]
    c = math.cos(dth)
    s = math.sin(dth)
    ex = pose[0] - after[0]
    ey = pose[1] - after[1]
    out[0] = before[0] + c * ex - s * ey
    out[1] = before[1] + s * ex + c * ey
    out[2] = pose[2] + dth


@njit
def on_use(doubt):
    """A fix was used: the allowance restarts from here, the rejection run ends."""
    doubt[Doubt.FIX_BP] = doubt[Doubt.BP]
    doubt[Doubt.FIX_BTH] = doubt[Doubt.BTH]
    doubt[Doubt.REJECTED] = 0.0
