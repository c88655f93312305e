"""Encoder odometry on SE(2) with per-wheel effective-radius factors kappa, and a short
time-stamped history (:mod:`mecanum.estimation.ring`) so a late fix can be compared with the
pose at its own time.

Each encoder sample gives Δtheta (4,) rad; the body displacement is J^+·R_w·diag(kappa)·Δtheta
and the world pose advances by the SE(2) exponential map (design reference section 6).
"""

from __future__ import annotations

import numpy as np

from .. import _checks
from .._jit import njit
from ..errors import MecanumError
from ..kinematics import jacobian_pinv, wheel_step
from ..params import VehicleParams
from .ring import new_ring, ring_capacity, ring_interpolate, ring_push


@njit
def clip_kappa(kappa, k0, lo, hi):
    """Keep the factors kappa[k0 : k0 + 4] in [lo, hi] (the physical range), in place."""
    for c in range(4):
        kappa[k0 + c] = min(max(kappa[k0 + c], lo), hi)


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
        cap = ring_capacity(
            _checks.positive("history_s", history_s),
            _checks.positive("sample_period_s", sample_period_s),
        )
        self._ring = new_ring(cap, 3)
        self._t = 0.0
        ring_push(self._ring, 0.0, self._pose)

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
        wheel_step(self._jp_r, self.kappa, 0, theta - self._prev, self._pose, 0)
        self._prev = theta.copy()
        self._t = t
        ring_push(self._ring, t, self._pose)
        return self.pose

    def pose_at(self, t: float) -> np.ndarray:
        """Pose at time t (s) interpolated from the history; an error outside it."""
        out = np.empty(3)
        code = ring_interpolate(self._ring, _checks.finite("t", t), out)
        if code != 0:
            raise MecanumError(f"t: {t} s is outside the odometry history")
        return out
