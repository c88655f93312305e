"""Multi-rate sensors: wheel encoders (every millisecond) and an absolute pose fix (every few
seconds, with latency, noise, dropouts and outliers). All randomness comes from a seeded
``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from ._jit import njit
from .errors import MecanumError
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
