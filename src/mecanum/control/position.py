"""Outer position loop (paper Fig. 4), period T_p (a multiple of the servo period).

World command v = r_dot + diag(kp)·(r - p_hat) (heading error wrapped to (-pi, pi]); the
translation part is limited to ``speed_limit`` m/s in norm and the yaw rate to
``yaw_rate_limit`` rad/s; body twist V0 = Rot(-theta_hat)·v; wheel references
theta_dot_ref_i = (J·V0)_i / (R_w·kappa_i), all four scaled down together when any exceeds
the wheel-speed limit (the direction of motion is kept).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks
from .._jit import njit
from ..geometry import rotate, wrap_angle
from ..kinematics import desaturate_inplace, jacobian
from ..params import PositionParams, VehicleParams


@njit
def position_step(
    kp, speed_limit, yaw_rate_limit, j_over_r, wheel_limit, kappa, k0, r, r_dot, ir, est, ref
):
    """Wheel-rate references ``ref`` (4,) rad/s from row ``ir`` of the reference poses ``r``
    (N, 3) and rates ``r_dot`` (N, 3), and the estimate ``est`` (3,), world frame.
    j_over_r = J / R_w (4, 3); the factors are kappa[k0 : k0 + 4].

    (Rows and offsets instead of slices: a slice in the compiled tick costs more than the
    arithmetic.)
    """
    vx = r_dot[ir, 0] + kp[0] * (r[ir, 0] - est[0])
    vy = r_dot[ir, 1] + kp[1] * (r[ir, 1] - est[1])
    w = r_dot[ir, 2] + kp[2] * wrap_angle(r[ir, 2] - est[2])
    sp = math.sqrt(vx * vx + vy * vy)
    if sp > speed_limit:
        vx *= speed_limit / sp
        vy *= speed_limit / sp
    w = min(max(w, -yaw_rate_limit), yaw_rate_limit)
    bx, by = rotate(-est[2], vx, vy)
    for i in range(4):
        ref[i] = (j_over_r[i, 0] * bx + j_over_r[i, 1] * by + j_over_r[i, 2] * w) / kappa[k0 + i]
    desaturate_inplace(ref, wheel_limit)


class PositionController:
    """The outer loop as an object: ``step(r, r_dot, estimate, kappa)`` -> wheel references."""

    def __init__(self, vehicle: VehicleParams, position: PositionParams) -> None:
        self.vehicle = vehicle
        self.position = position
        self._kp = np.array(position.kp, dtype=float)
        self._j_over_r = jacobian(vehicle) / vehicle.wheel_radius

    def step(
        self, r: object, r_dot: object, estimate: object, kappa: object = (1.0, 1.0, 1.0, 1.0)
    ) -> np.ndarray:
        """Wheel-rate references (4,) rad/s (world poses in m, m, rad)."""
        ref = np.empty(4)
        position_step(
            self._kp,
            self.position.speed_limit,
            self.position.yaw_rate_limit,
            self._j_over_r,
            self.vehicle.wheel_speed_limit,
            _checks.array("kappa", kappa, (4,)),
            0,
            _checks.array("r", r, (3,))[None, :],
            _checks.array("r_dot", r_dot, (3,))[None, :],
            0,
            _checks.array("estimate", estimate, (3,)),
            ref,
        )
        return ref
