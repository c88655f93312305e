"""Encoder odometry on SE(2) with per-wheel effective-radius factors kappa, and a short
time-stamped history so a late fix can be compared with the pose at its own time.

Each encoder sample gives Δtheta (4,) rad; the body displacement is J^+·R_w·diag(kappa)·Δtheta
and the world pose advances by the SE(2) exponential map (design reference section 6).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks
from .._jit import njit
from ..errors import MecanumError
from ..geometry import se2_exp
from ..kinematics import jacobian_pinv
from ..params import VehicleParams


@njit
def odometry_increment(jp_r, kappa, dtheta, pose):
    """Advance ``pose`` (3,) in place by one encoder increment ``dtheta`` (4,) rad.

    jp_r (3, 4) = R_w·J^+; kappa (4,) effective-radius factors. Returns the body
    displacement (dx m, dy m, dth rad) of the step.
    """
    dx = 0.0
    dy = 0.0
    dth = 0.0
    for c in range(4):
        d = kappa[c] * dtheta[c]
        dx += jp_r[0, c] * d
        dy += jp_r[1, c] * d
        dth += jp_r[2, c] * d
    pose[0], pose[1], pose[2] = se2_exp(pose[0], pose[1], pose[2], dx, dy, dth)
    return dx, dy, dth


@njit
def history_push(hist_t, hist_v, hist_i, t, row):
    """Append (t, row) to the ring buffer (hist_t (H,), hist_v (H, W)); hist_i = [next, n]."""
    h = hist_t.shape[0]
    k = hist_i[0]
    hist_t[k] = t
    for j in range(row.shape[0]):
        hist_v[k, j] = row[j]
    hist_i[0] = (k + 1) % h
    if hist_i[1] < h:
        hist_i[1] += 1


@njit
def history_lookup(hist_t, hist_v, hist_i, t, out):
    """Linearly interpolate the ring buffer at time t into ``out`` (W,).

    Returns 0 when t lies within the stored span, -1 when it is older than the oldest entry
    (out = oldest row), +1 when newer than the newest (out = newest row).
    """
    h = hist_t.shape[0]
    n = hist_i[1]
    if n == 0:
        return -2
    first = (hist_i[0] - n) % h
    last = (hist_i[0] - 1) % h
    w = out.shape[0]
    if t <= hist_t[first]:
        for j in range(w):
            out[j] = hist_v[first, j]
        return 0 if t == hist_t[first] else -1
    if t >= hist_t[last]:
        for j in range(w):
            out[j] = hist_v[last, j]
        return 0 if t == hist_t[last] else 1
    lo, hi = 0, n - 1  # logical indices, hist_t increasing along them
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if hist_t[(first + mid) % h] <= t:
            lo = mid
        else:
            hi = mid
    a = (first + lo) % h
    b = (first + hi) % h
    ta = hist_t[a]
    tb = hist_t[b]
    f = (t - ta) / (tb - ta) if tb > ta else 0.0
    for j in range(w):
        out[j] = hist_v[a, j] + f * (hist_v[b, j] - hist_v[a, j])
    return 0


def history_capacity(span_s: float, sample_period_s: float) -> int:
    """Ring entries needed to keep ``span_s`` seconds of samples every ``sample_period_s``."""
    return max(16, math.ceil(span_s / sample_period_s) + 2)


class Odometry:
    """Encoder odometry with effective-radius factors and a time-stamped pose history.

    ``update(t, wheel_angles)`` takes one encoder sample (time s, angles (4,) rad);
    ``pose`` is the current world pose; ``pose_at(t)`` interpolates the history (the last
    ``history_s`` seconds).
    """

    def __init__(
        self,
        params: VehicleParams,
        kappa: object = (1.0, 1.0, 1.0, 1.0),
        initial_pose: object = (0.0, 0.0, 0.0),
        initial_angles: object = (0.0, 0.0, 0.0, 0.0),
        history_s: float = 2.0,
        sample_period_s: float = 1e-3,
    ) -> None:
        self._jp_r = params.wheel_radius * jacobian_pinv(params)
        self.kappa = _checks.array("kappa", kappa, (4,)).copy()
        self._pose = _checks.array("initial_pose", initial_pose, (3,)).copy()
        self._prev = _checks.array("initial_angles", initial_angles, (4,)).copy()
        cap = history_capacity(
            _checks.positive("history_s", history_s),
            _checks.positive("sample_period_s", sample_period_s),
        )
        self._ht = np.zeros(cap)
        self._hv = np.zeros((cap, 3))
        self._hi = np.zeros(2, dtype=np.int64)
        self._t = 0.0
        history_push(self._ht, self._hv, self._hi, 0.0, self._pose)

    @property
    def pose(self) -> np.ndarray:
        """World pose (x m, y m, theta rad continuous)."""
        return self._pose.copy()

    def update(self, t: float, wheel_angles: object) -> np.ndarray:
        """Take the encoder sample at time t (s, increasing); return the new pose."""
        t = _checks.finite("t", t)
        if t <= self._t:
            raise MecanumError(f"t: expected a time after {self._t} s, got {t} s")
        theta = _checks.array("wheel_angles", wheel_angles, (4,))
        odometry_increment(self._jp_r, self.kappa, theta - self._prev, self._pose)
        self._prev = theta.copy()
        self._t = t
        history_push(self._ht, self._hv, self._hi, t, self._pose)
        return self.pose

    def pose_at(self, t: float) -> np.ndarray:
        """Pose at time t (s) interpolated from the history; an error outside it."""
        out = np.empty(3)
        code = history_lookup(self._ht, self._hv, self._hi, _checks.finite("t", t), out)
        if code != 0:
            raise MecanumError(f"t: {t} s is outside the odometry history")
        return out
