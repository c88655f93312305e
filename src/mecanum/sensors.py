"""Multi-rate sensors: wheel encoders (every millisecond) and an absolute pose fix (every few
seconds, with latency, noise, dropouts and outliers). All randomness comes from a seeded
``numpy.random.Generator``.

Also the encoders' plausibility check every consumer of wheel readings runs (the
:class:`~mecanum.control.controller.Controller`, the simulator's controller and the robotpy
drop-in): :func:`check_step`, a reading's step against the wheel's speed limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from ._jit import njit
from .errors import MecanumError
from .layout import record_dtype
from .params import EncoderParams, FaultParams, VisionParams


@njit
def quantise_angle(theta, counts_per_rev):
    """One encoder's reading of the angle theta rad: floored to whole counts (0 = ideal)."""
    if counts_per_rev <= 0:
        return theta
    q = 2.0 * math.pi / counts_per_rev
    return math.floor(theta / q) * q


@njit
def quantise(theta, counts_per_rev, out):
    """Encoder reading of the angles theta[0:4] rad into out (4,): floor to whole counts
    (0 = ideal). theta may be longer (the plant state [theta; theta_dot])."""
    for i in range(4):
        out[i] = quantise_angle(theta[i], counts_per_rev)


STEP_MARGIN = 10.0
"""k of the step check: a wheel reading that moved more than k·ω_max·Δt + slack since the
last accepted one (Δt the time between them) is implausible. ω_max is the wheel-speed limit
(:attr:`~mecanum.params.VehicleParams.wheel_speed_limit`, a commanded limit the wheel may
overshoot, slip or be pushed past), and k the margin the Controller already allows a
reported wheel rate (a rate beyond 10·ω_max is bad): the step check is that rate bound on the
readings' difference quotient."""

STEP_SLACK_COUNTS = 4
"""Encoder counts of slack in the step bound: a reading floored to whole counts moves up to
one count more than the wheel, and a few spare cover a count's jitter at an edge."""

STEP_SLACK_SIGMAS = 8.0
"""Encoder noise standard deviations of slack in the step bound: the step of two readings
with independent Gaussian noise σ has σ·√2, so 8σ is 5.7 of its standard deviations."""

IDEAL_COUNTS_PER_REV = 4096
"""The resolution the slack assumes for an ideal (unquantised) encoder, counts/rev."""

REZERO_SAMPLES = 10
"""Samples a wheel is held for after an implausible step that its later readings agree with
(each within the step bound of the one before): the next such reading re-zeroes the wheel
(the jump is taken as an encoder re-zero or wrap, not travel)."""

STEP_CHECK_DTYPE = record_dtype(
    [
        ("rate_bound", np.float64),  # k·ω_max: the largest plausible |dθ/dt|, rad/s (or m/s)
        ("slack", np.float64, (4,)),  # per wheel: counts and noise, rad (or m)
        ("value_bound", np.float64),  # |reading| above this (or non-finite) is missing
        ("rezero_samples", np.int64),  # REZERO_SAMPLES
        ("ref", np.float64, (4,)),  # the last accepted reading, offset removed
        ("ref_t", np.float64),  # its time, s (-inf: none yet, the next is taken as it is)
        ("offset", np.float64, (4,)),  # subtracted from each reading (the re-zeros)
        ("run", np.int64, (4,)),  # implausible readings in a row that agree with each other
        ("run_base", np.float64, (4,)),  # the first of them (raw)
        ("run_last", np.float64, (4,)),  # the last of them (raw)
        ("run_t", np.float64),  # time of the last held sample, s
        ("refused", np.int64),  # implausible readings so far (one per wheel and sample)
        ("rezeros", np.int64),  # re-zeros so far
    ]
)
"""State and bounds of :func:`check_step` (one record per set of four wheel encoders)."""


def step_slack(counts_per_rev: tuple[int, ...], noise_rad: float) -> np.ndarray:
    """The step bound's slack per wheel, rad: :data:`STEP_SLACK_COUNTS` counts of
    2π/counts_per_rev (:data:`IDEAL_COUNTS_PER_REV` for an ideal encoder, 0) plus
    :data:`STEP_SLACK_SIGMAS` noise standard deviations ``noise_rad``."""
    cpr = np.array([c if c > 0 else IDEAL_COUNTS_PER_REV for c in counts_per_rev], float)
    return STEP_SLACK_COUNTS * 2.0 * math.pi / cpr + STEP_SLACK_SIGMAS * float(noise_rad)


def configure_step_check(
    p, rate_bound: float, slack: object, value_bound: float, reference: object
) -> None:
    """Set up the :data:`STEP_CHECK_DTYPE` record element ``p`` (``rec[0]``): the bounds
    (``rate_bound`` = k·ω_max, per-second units of the readings; ``slack`` (4,) or a number;
    ``value_bound``) and a fresh state: ``reference`` (4,) the readings to start from, no
    offset, and no time yet (the first sample is taken as it comes: how long ago the
    reference was read is unknown)."""
    p["rate_bound"] = rate_bound
    p["slack"] = slack
    p["value_bound"] = value_bound
    p["rezero_samples"] = REZERO_SAMPLES
    p["ref"] = reference
    p["ref_t"] = -math.inf
    p["offset"] = 0.0
    p["run"] = 0
    p["run_t"] = -math.inf


@njit
def _accept(p, t, raw, out):
    for c in range(4):
        v = raw[c] - p.offset[c]
        p.ref[c] = v
        p.run[c] = 0
        out[c] = v
    p.ref_t = t


@njit
def _plausible(p, c, v, dt, dt_run):
    """Whether wheel c's raw reading v is plausible against the last accepted one (see
    :func:`check_step`)."""
    step = abs(v - p.offset[c] - p.ref[c])
    if not step <= p.rate_bound * dt + p.slack[c]:
        return False
    if p.run[c] == 0:
        return True
    step_run = abs(v - p.run_last[c])
    if not step_run <= p.rate_bound * dt_run + p.slack[c]:
        return True
    # both agree with it: the slower of the two motions is the reading's
    return step * dt_run <= step_run * dt


@njit
def check_step(p, t, raw, out):
    """The encoder sample ``raw`` (4,) taken at t (s), checked against the wheels' speed
    limit; the readings to use into ``out`` (4,) (``raw`` itself may be ``out``). Returns
    how many wheels' readings were implausible (0 when the sample is used).

    With the last accepted sample ``ref`` at ``ref_t`` and ``offset`` the re-zeros so far,
    wheel c's reading is implausible when

        |raw_c - offset_c - ref_c| > rate_bound·(t - ref_t) + slack_c

    (rate_bound = :data:`STEP_MARGIN`·ω_max; no bound before the first accepted sample).
    A sample with any implausible wheel is held as a whole: ``out`` = ``ref`` (the caller
    takes the wheels as not having moved, or drops the sample); ``ref_t`` stays, so the
    next sample's bound covers the time since, and a one-sample glitch costs nothing once
    the reading is back. An implausible reading starts a run; a later one that agrees with
    the run's last (within rate_bound·(time since the last held sample) + slack_c) goes on
    with it, and where it is plausible against ``ref`` as well, the slower of the two
    motions decides (|step to ref| / its time against |step to the run| / its time: a
    reading that came back, or one that goes on from a jump). A wheel whose run has held
    :data:`REZERO_SAMPLES` samples is re-zeroed by the next reading that goes on with it:
    offset_c is set so that the run's first reading maps to ``ref_c`` (the jump is not
    travel, the motion read since it is) and the sample is used. A missing reading
    (non-finite, or beyond ``value_bound``: the caller counts it) holds the sample without
    counting.
    """
    for c in range(4):
        if not abs(raw[c]) <= p.value_bound:  # NaN fails too
            for j in range(4):
                out[j] = p.ref[j]
            return 0
    dt = t - p.ref_t
    dt_run = t - p.run_t
    bad = 0
    for c in range(4):
        if not _plausible(p, c, raw[c], dt, dt_run):
            bad += 1
    if bad == 0:
        _accept(p, t, raw, out)
        return 0
    settled = True  # every implausible wheel's run has held rezero_samples and goes on
    for c in range(4):
        v = raw[c]
        if _plausible(p, c, v, dt, dt_run):
            p.run[c] = 0
            continue
        goes_on = p.run[c] > 0 and abs(v - p.run_last[c]) <= p.rate_bound * dt_run + p.slack[c]
        if not goes_on:
            p.run[c] = 1
            p.run_base[c] = v
            settled = False
        elif p.run[c] < p.rezero_samples:
            p.run[c] += 1
            settled = False
        p.run_last[c] = v
    p.run_t = t
    if settled:
        for c in range(4):
            if p.run[c] > 0:
                p.offset[c] = p.run_base[c] - p.ref[c]
        p.rezeros += 1
        _accept(p, t, raw, out)
        return 0
    p.refused += bad
    for c in range(4):
        out[c] = p.ref[c]
    return bad


class Encoders:
    """The four wheel encoders: quantisation (counts per revolution) and Gaussian noise."""

    def __init__(self, params: EncoderParams, rng: np.random.Generator | None = None) -> None:
        self.params = params
        self._rng = rng if rng is not None else np.random.default_rng(params.seed)

    def measure(self, wheel_angles: object) -> np.ndarray:
        """Measured angles (4,) rad for the true wheel angles (4,) rad."""
        theta = _checks.array("wheel_angles", wheel_angles, (4,))
        out = np.empty(4)
        quantise(theta, self.params.counts_per_rev, out)
        if self.params.noise_rad > 0.0:
            out += self._rng.normal(0.0, self.params.noise_rad, 4)
        return out


@dataclass(frozen=True)
class FixPlan:
    """The random draws of every vision fix of a run, made before the run (seeded).

    Row k describes fix k+1, captured at t = (k+1)·period: ``arrives`` (False = dropped),
    ``offset`` (3,) additive error (x m, y m, theta rad: noise plus any outlier); with
    faults, ``delay`` (s) added to the latency (jitter, stale fixes) and ``stamp_offset``
    (s) added to the capture time it is stamped with (future-stamped fixes).
    """

    capture_times: np.ndarray
    arrives: np.ndarray
    offset: np.ndarray
    outlier: np.ndarray
    delay: np.ndarray | None = None
    stamp_offset: np.ndarray | None = None


def _bursty_arrivals(n: int, dropout: float, burst: float, rng: np.random.Generator):
    """Gilbert-Elliott dropouts: stationary loss probability ``dropout``, mean burst length
    ``burst`` fixes (P(lost -> arrives) = 1/burst)."""
    if dropout <= 0.0:
        return np.ones(n, dtype=bool)
    if dropout >= 1.0:
        return np.zeros(n, dtype=bool)
    p_recover = 1.0 / burst
    p_lose = min(1.0, dropout * p_recover / (1.0 - dropout))
    u = rng.random(n)
    lost = np.empty(n, dtype=bool)
    state = rng.random() < dropout
    for k in range(n):
        lost[k] = state
        state = (u[k] >= p_recover) if state else (u[k] < p_lose)
    return ~lost


def plan_fixes(params: VisionParams, duration: float, faults: FaultParams | None = None) -> FixPlan:
    """Draw dropouts, noise and outliers for every fix within ``duration`` s (seeded by
    ``vision.seed``) and, with ``faults``, their timing faults (seeded by ``faults.seed``)."""
    dur = _checks.positive("duration", duration)
    n = math.floor(dur / params.period + 1e-9) if params.enabled else 0
    rng = np.random.default_rng(params.seed)
    times = params.period * np.arange(1, n + 1)
    arrives = rng.random(n) >= params.dropout
    noise = rng.standard_normal((n, 3)) * np.array(
        [params.noise_xy, params.noise_xy, params.noise_heading]
    )
    outlier = rng.random(n) < params.outliers
    ang = rng.uniform(-math.pi, math.pi, n)
    sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    off = noise.copy()
    off[:, 0] += np.where(outlier, params.outlier_size * np.cos(ang), 0.0)
    off[:, 1] += np.where(outlier, params.outlier_size * np.sin(ang), 0.0)
    off[:, 2] += np.where(outlier, params.outlier_heading * sign, 0.0)
    delay, stamp = np.zeros(n), np.zeros(n)
    if faults is not None:
        frng = np.random.default_rng([faults.seed, 2])
        if faults.burst_length > 1.0:
            arrives = _bursty_arrivals(n, params.dropout, faults.burst_length, frng)
        delay = frng.uniform(0.0, faults.fix_latency_jitter, n)
        delay += np.where(frng.random(n) < faults.stale_fraction, faults.stale_delay, 0.0)
        stamp = np.where(frng.random(n) < faults.future_fraction, faults.future_offset, 0.0)
    return FixPlan(times, arrives, off, outlier, delay, stamp)


@dataclass(frozen=True)
class Fix:
    """One absolute pose fix: the pose (x m, y m, theta rad) at ``capture_time`` s."""

    capture_time: float
    pose: np.ndarray


class Vision:
    """Absolute pose sensor for the Python-level loop: ``capture(t, true_pose)`` at each
    capture instant, ``poll(t)`` returns the fix arriving at t, or None ("no measurement").
    A dropped fix is None, never a stale value.
    """

    def __init__(self, params: VisionParams, duration: float) -> None:
        self.params = params
        self.plan = plan_fixes(params, duration)
        self._pending: list[tuple[float, Fix]] = []

    def capture(self, k: int, true_pose: object) -> None:
        """Record fix k (0-based, captured at plan.capture_times[k]) of the true pose."""
        n = self.plan.capture_times.shape[0]
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < n:
            raise MecanumError(f"k: expected a fix index in [0, {n}), got {k!r}")
        if not self.plan.arrives[k]:
            return
        pose = _checks.array("true_pose", true_pose, (3,)) + self.plan.offset[k]
        t = float(self.plan.capture_times[k])
        self._pending.append((t + self.params.latency, Fix(t, pose)))

    def poll(self, t: float) -> Fix | None:
        """The fix that has arrived by time t (s), oldest first, or None."""
        if self._pending and self._pending[0][0] <= t + 1e-12:
            return self._pending.pop(0)[1]
        return None
