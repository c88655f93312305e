"""A time-stamped ring buffer: the short history an estimator keeps so that a late fix is
compared with (or applied to) the state at the fix's own capture time.

One :class:`Ring` holds ``H`` rows of ``W`` floats with their times (strictly increasing in
push order); the oldest row is overwritten when it is full. The kernels:

- :func:`ring_push` / :func:`ring_advance`: append a row (or claim the slot and fill it);
- :func:`ring_at_or_before`: the newest row stamped at or before t (a replaying filter);
- :func:`ring_interpolate`: the row linearly interpolated at t (an odometry look-up);
- :func:`ring_slot`: the storage index of the m-th oldest row.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import njit

TIME_TOLERANCE_S = 1e-12
"""A capture time this close after a stored time counts as that time (clock round-off)."""


class Ring(NamedTuple):
    """``t`` (H,) s; ``v`` (H, W) rows; ``idx`` int64 (2,) = [next slot, number stored]."""

    t: np.ndarray
    v: np.ndarray
    idx: np.ndarray


def ring_capacity(span_s: float, sample_period_s: float) -> int:
    """Rows needed to keep ``span_s`` seconds of samples every ``sample_period_s`` s."""
    return max(16, math.ceil(span_s / sample_period_s) + 2)


def new_ring(capacity: int, width: int) -> Ring:
    """An empty ring of ``capacity`` rows of ``width`` floats."""
    return Ring(np.zeros(capacity), np.zeros((capacity, width)), np.zeros(2, dtype=np.int64))


@njit
def ring_advance(ring, t):
    """Claim the next slot for a row stamped t (s); returns its storage index (the caller
    fills ``ring.v[k]``)."""
    idx = ring.idx
    h = ring.t.shape[0]
    k = idx[0]
    ring.t[k] = t
    idx[0] = (k + 1) % h
    if idx[1] < h:
        idx[1] += 1
    return k


@njit
def ring_push(ring, t, row):
    """Append ``row`` (W,) stamped t (s)."""
    k = ring_advance(ring, t)
    v = ring.v
    for j in range(row.shape[0]):
        v[k, j] = row[j]


@njit
def ring_slot(ring, m):
    """Storage index of the m-th oldest stored row (0 = oldest)."""
    h = ring.t.shape[0]
    return (ring.idx[0] - ring.idx[1] + m) % h


@njit
def _newest_not_after(ring, lim, lo, hi):
    """Binary search between logical indices lo < hi with t[lo] <= lim < t[hi] (hi may be
    one past the newest): the largest m with t[m] <= lim."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ring.t[ring_slot(ring, mid)] <= lim:
            lo = mid
        else:
            hi = mid
    return lo


@njit
def ring_at_or_before(ring, t):
    """Logical index (0 = oldest) of the newest row stamped at or before t (within
    ``TIME_TOLERANCE_S``), or -1 when every stored row is newer (or none is stored)."""
    n = ring.idx[1]
    if n == 0:
        return -1
    lim = t + TIME_TOLERANCE_S
    if ring.t[ring_slot(ring, 0)] > lim:
        return -1
    return _newest_not_after(ring, lim, 0, n)


@njit
def ring_is_future(ring, t):
    """Whether t (s) lies more than one sample spacing after the newest row (a time stamp
    from the future: a clock error, never a measurement to apply as current)."""
    n = ring.idx[1]
    if n < 2:
        return False
    last = ring.t[ring_slot(ring, n - 1)]
    step = last - ring.t[ring_slot(ring, n - 2)]
    return t > last + step + TIME_TOLERANCE_S


@njit
def ring_interpolate(ring, t, out):
    """The row linearly interpolated at t (s) into ``out`` (W,).

    Returns 0 when t lies within the stored span, -1 when it is older than the oldest row
    (out = the oldest), +1 when newer than the newest (out = the newest), -2 when empty.
    """
    n = ring.idx[1]
    if n == 0:
        return -2
    first = ring_slot(ring, 0)
    last = ring_slot(ring, n - 1)
    v = ring.v
    w = out.shape[0]
    if t <= ring.t[first]:
        for j in range(w):
            out[j] = v[first, j]
        return 0 if t == ring.t[first] else -1
    if t >= ring.t[last]:
        for j in range(w):
            out[j] = v[last, j]
        return 0 if t == ring.t[last] else 1
    lo = _newest_not_after(ring, t, 0, n - 1)  # t[0] < t < t[n - 1]
    a = ring_slot(ring, lo)
    b = ring_slot(ring, lo + 1)
    ta = ring.t[a]
    tb = ring.t[b]
    f = (t - ta) / (tb - ta) if tb > ta else 0.0
    for j in range(w):
        out[j] = v[a, j] + f * (v[b, j] - v[a, j])
    return 0
