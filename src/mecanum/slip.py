"""Wheel-floor slip profiles s_i(t), as data.

Slip acts between wheel and floor only (the design's "kinematic slip"): the contact speed of
wheel i is (1 - s_i(t))·R_w·theta_dot_i. s > 0 makes the vehicle fall short of what the
encoders say; every value must lie in (-1, 1).

Every profile is one :class:`SlipProfile`: a piecewise-linear table of breakpoints (held
constant before the first and after the last; two rows at the same time make a step) plus a
per-wheel sine term. Constant, table, sine, step and the seeded Ornstein-Uhlenbeck process
all compile to that one form, which the simulator core evaluates with :func:`slip_at`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _checks
from ._jit import njit
from .errors import MecanumError


@dataclass(frozen=True)
class SlipProfile:
    """s(t) = table(t) + amplitude·sin(2·pi·t/period + phase), per wheel (FL, FR, RL, RR).

    ``times`` (K,) s non-decreasing; ``values`` (K, 4) dimensionless; ``amplitude``,
    ``period`` (s) and ``phase`` (rad) of shape (4,). A wheel with zero amplitude has no sine
    term (its period is ignored).
    """

    times: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        t = _checks.array("slip.times", self.times, (None,))
        v = _checks.array("slip.values", self.values, (t.shape[0], 4))
        if t.shape[0] == 0:
            raise MecanumError("slip.times: expected at least one breakpoint, got none")
        if np.any(np.diff(t) < 0.0):
            raise MecanumError("slip.times: expected non-decreasing breakpoint times")
        amp = _checks.array("slip.amplitude", self.amplitude, (4,))
        per = _checks.array("slip.period", self.period, (4,))
        ph = _checks.array("slip.phase", self.phase, (4,))
        if np.any((amp != 0.0) & (per <= 0.0)):
            raise MecanumError("slip.period: expected a positive period for every sine term")
        peak = np.max(np.abs(v), axis=0) + np.abs(amp)
        if np.any(peak >= 1.0):
            i = int(np.argmax(peak))
            raise MecanumError(
                f"slip: expected |s| < 1 on every wheel, wheel {i + 1} reaches {peak[i]:.3g}"
            )
        for name, arr in (
            ("times", t),
            ("values", v),
            ("amplitude", amp),
            ("period", per),
            ("phase", ph),
        ):
            arr = np.ascontiguousarray(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def at(self, t: object) -> np.ndarray:
        """Slip rates at time(s) t (s): shape (4,) for a float, (N, 4) for an array."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((ts.shape[0], 4))
        for k in range(ts.shape[0]):
            slip_at(self.table, float(ts[k]), out[k])
        return out[0] if np.ndim(t) == 0 else out

    @property
    def table(self) -> SlipTable:
        """The profile as the record the compiled core takes."""
        return SlipTable(self.times, self.values, self.amplitude, self.period, self.phase)


class SlipTable(NamedTuple):
    """A :class:`SlipProfile`'s arrays, as the compiled core takes them."""

    times: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray


@njit
def slip_at(table, t, out):
    """Evaluate a slip table (:class:`SlipTable`) at time t (s) into ``out`` (4,)."""
    times, values, amplitude, period, phase = (
        table.times,
        table.values,
        table.amplitude,
        table.period,
        table.phase,
    )
    k = times.shape[0]
    # last breakpoint with times[j] <= t (binary search); a step is two rows at one time
    lo, hi = 0, k
    while lo < hi:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid + 1
        else:
            hi = mid
    j = lo - 1
    for i in range(4):
        if j < 0:
            s = values[0, i]
        elif j >= k - 1:
            s = values[k - 1, i]
        else:
            dt = times[j + 1] - times[j]
            w = (t - times[j]) / dt if dt > 0.0 else 1.0
            s = values[j, i] + w * (values[j + 1, i] - values[j, i])
        if amplitude[i] != 0.0:
            s += amplitude[i] * math.sin(2.0 * math.pi * t / period[i] + phase[i])
        out[i] = s


_ZERO4 = (0.0, 0.0, 0.0, 0.0)


def _four(name: str, value: object) -> np.ndarray:
    return _checks.array(name, value, (4,))


def none() -> SlipProfile:
    """No slip on any wheel."""
    return constant(_ZERO4)


def constant(values: object) -> SlipProfile:
    """Constant slip rates (4,) per wheel."""
    v = _four("slip.values", values)
    return SlipProfile(np.zeros(1), v[None, :], np.zeros(4), np.ones(4), np.zeros(4))


def table(rows: object) -> SlipProfile:
    """Piecewise-linear slip from rows (t, s1, s2, s3, s4); two rows at one t make a step."""
    r = _checks.array("slip.table", rows, (None, 5))
    return SlipProfile(r[:, 0], r[:, 1:], np.zeros(4), np.ones(4), np.zeros(4))


def sine(offset: object, amplitude: object, period: object, phase: object = _ZERO4) -> SlipProfile:
    """s_i(t) = offset_i + amplitude_i·sin(2·pi·t/period_i + phase_i)."""
    off = _four("slip.offset", offset)
    per = _four("slip.period", period)
    if np.any(per <= 0.0):
        raise MecanumError(f"slip.period: expected positive periods (s), got {per.tolist()}")
    return SlipProfile(
        np.zeros(1),
        off[None, :],
        _four("slip.amplitude", amplitude),
        per,
        _four("slip.phase", phase),
    )


def step(time: float, before: object, after: object) -> SlipProfile:
    """Slip ``before`` (4,) until ``time`` s, ``after`` (4,) from then on."""
    t = _checks.nonnegative("slip.time", time)
    b, a = _four("slip.before", before), _four("slip.after", after)
    return SlipProfile(np.array([t, t]), np.vstack([b, a]), np.zeros(4), np.ones(4), np.zeros(4))


def random_ou(
    mean: object,
    sigma: object,
    time_constant: float,
    duration: float,
    seed: int,
    low: float = -0.2,
    high: float = 0.3,
    sample_period: float = 0.01,
) -> SlipProfile:
    """A seeded Ornstein-Uhlenbeck slip process per wheel, clipped to [low, high].

    ds = -(s - mean)/time_constant·dt + sigma·sqrt(2/time_constant)·dW, so ``sigma`` is the
    stationary standard deviation. Sampled exactly every ``sample_period`` s over
    ``duration`` s and interpolated linearly in between.
    """
    mu, sd = _four("slip.mean", mean), _four("slip.sigma", sigma)
    if np.any(sd < 0.0):
        raise MecanumError(f"slip.sigma: expected standard deviations >= 0, got {sd.tolist()}")
    tau = _checks.positive("slip.time_constant", time_constant)
    dur = _checks.positive("slip.duration", duration)
    dt = _checks.positive("slip.sample_period", sample_period)
    lo = _checks.in_range("slip.low", low, -1.0, 1.0, closed=False)
    hi = _checks.in_range("slip.high", high, -1.0, 1.0, closed=False)
    if not lo < hi:
        raise MecanumError(f"slip.low/high: expected low < high, got {lo}, {hi}")
    rng = np.random.default_rng(seed)
    n = math.ceil(dur / dt) + 1
    a = math.exp(-dt / tau)
    q = sd * math.sqrt(1.0 - a * a)
    s = np.empty((n, 4))
    s[0] = mu
    noise = rng.standard_normal((n - 1, 4))
    for k in range(1, n):
        s[k] = mu + a * (s[k - 1] - mu) + q * noise[k - 1]
    return table(np.column_stack([np.arange(n) * dt, np.clip(s, lo, hi)]))


SCENARIOS = ("none", "constant", "uneven", "varying")


def scenario(name: str) -> SlipProfile:
    """The named slip scenarios of the benchmark (the paper's Fig. 13 and Fig. 14).

    ``constant``: s = 0.05 on every wheel. ``uneven``: (0.05, 0.08, 0.03, 0.06).
    ``varying``: s1 0.02 ramping to 0.06 from 10 s to 20 s; s2 = 0.04 + 0.02·sin(2·pi·t/20 s);
    s3 0.03 stepping to 0.06 at 25 s; s4 0.04.
    """
    if name == "none":
        return none()
    if name == "constant":
        return constant((0.05, 0.05, 0.05, 0.05))
    if name == "uneven":
        return constant((0.05, 0.08, 0.03, 0.06))
    if name == "varying":
        rows = np.array(
            [
                [0.0, 0.02, 0.04, 0.03, 0.04],
                [10.0, 0.02, 0.04, 0.03, 0.04],
                [20.0, 0.06, 0.04, 0.03, 0.04],
                [25.0, 0.06, 0.04, 0.03, 0.04],
                [25.0, 0.06, 0.04, 0.06, 0.04],
            ]
        )
        return SlipProfile(
            rows[:, 0],
            rows[:, 1:],
            np.array([0.0, 0.02, 0.0, 0.0]),
            np.array([1.0, 20.0, 1.0, 1.0]),
            np.zeros(4),
        )
    raise MecanumError(f"slip.kind: expected one of {', '.join(SCENARIOS)}, got {name!r}")
