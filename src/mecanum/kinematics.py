"""Kinematics of the four-Mecanum-wheel vehicle (paper section II.A, eq. 9-18).

Body twist ``twist_B = [v_x, v_y, omega_z]`` (m/s forward, m/s left, rad/s counter-clockwise)
in the body frame; wheel rates ``theta_dot`` (rad/s) in the order front-left, front-right,
rear-left, rear-right, positive driving the vehicle forward (WPILib's order and signs).

Every function takes a leading batch axis: ``twist_B`` of shape (..., 3), wheel arrays of
shape (..., 4).
"""

from __future__ import annotations

import numpy as np

from . import _checks
from ._jit import njit
from .geometry import se2_exp
from .params import VehicleParams

NULL_DIRECTION = np.array([1.0, 1.0, -1.0, -1.0]) / 2.0
"""Unit vector spanning the null space of J^+ (wheels fighting each other: no motion)."""


def jacobian(params: VehicleParams) -> np.ndarray:
    """J (4x3, eq. 13): wheel surface speeds V_w = J·twist_B, m/s per (m/s, m/s, rad/s)."""
    a = params.lever
    return np.array(
        [
            [1.0, -1.0, -a],
            [1.0, 1.0, a],
            [1.0, 1.0, -a],
            [1.0, -1.0, a],
        ]
    )


def jacobian_pinv(params: VehicleParams) -> np.ndarray:
    """J^+ = (J^T J)^-1 J^T (3x4, eq. 14-15): twist_B = J^+ · V_w."""
    j = jacobian(params)
    return np.linalg.solve(j.T @ j, j.T)


def inverse(params: VehicleParams, twist_B: object) -> np.ndarray:
    """Wheel rates (..., 4) rad/s that produce the body twist (..., 3) without slip."""
    v = _checks.trailing("twist_B", twist_B, 3)
    return v @ jacobian(params).T / params.wheel_radius


def forward(params: VehicleParams, wheel_rates: object) -> np.ndarray:
    """Body twist (..., 3) from wheel rates (..., 4) rad/s by the pseudo-inverse (eq. 15).

    The component of the wheel rates along :data:`NULL_DIRECTION` produces no motion.
    """
    w = _checks.trailing("wheel_rates", wheel_rates, 4)
    return params.wheel_radius * w @ jacobian_pinv(params).T


def desaturate(wheel_rates: object, limit: float) -> np.ndarray:
    """Scale all four wheel rates down together so that none exceeds ``limit`` rad/s.

    The direction of motion is kept (a common scale factor); rates already within the limit
    are returned unchanged. Batched over leading axes.
    """
    w = _checks.trailing("wheel_rates", wheel_rates, 4)
    lim = _checks.positive("limit", limit)
    flat = np.ascontiguousarray(w.reshape(-1, 4)).copy()
    for row in flat:
        desaturate_inplace(row, lim)
    return flat.reshape(w.shape)


@njit
def desaturate_inplace(w, limit):
    """Compiled kernel of :func:`desaturate` on one (4,) array, in place."""
    peak = 0.0
    for i in range(4):
        peak = max(peak, abs(w[i]))
    if peak > limit:
        s = limit / peak
        for i in range(4):
            w[i] *= s


def redundancy_residual(wheel_rates: object) -> np.ndarray:
    """Null-space component n·theta_dot (rad/s) with n = [1, 1, -1, -1]/2, shape (...).

    (I - J J^+)·theta_dot = n·(n·theta_dot): zero for every rigid (slip-free) motion whatever
    the vehicle geometry; it grows when a wheel spins or skids on the floor, which makes it the
    cheapest slip detector a four-wheel vehicle has.
    """
    w = _checks.trailing("wheel_rates", wheel_rates, 4)
    return w @ NULL_DIRECTION


@njit
def body_increment(jp_r, factor, f0, dtheta):
    """The body displacement (dx m, dy m, dth rad) of one wheel increment: R_w·J^+·diag(
    factor[f0 : f0 + 4])·dtheta (dtheta (4,) rad; the factors are the contact-speed ratios:
    1 - s for the true plant, kappa for an estimator). jp_r (3, 4) = R_w·J^+."""
    dx = 0.0
    dy = 0.0
    dth = 0.0
    for c in range(4):
        d = factor[f0 + c] * dtheta[c]
        dx += jp_r[0, c] * d
        dy += jp_r[1, c] * d
        dth += jp_r[2, c] * d
    return dx, dy, dth


@njit
def advance(pose, p0, dx, dy, dth):
    """pose[p0 : p0 + 3] (world x m, y m, theta rad) advanced by the SE(2) exponential map of
    the body displacement (exact for a twist held constant over the increment)."""
    x, y, th = se2_exp(pose[p0], pose[p0 + 1], pose[p0 + 2], dx, dy, dth)
    pose[p0] = x
    pose[p0 + 1] = y
    pose[p0 + 2] = th


@njit
def wheel_step(jp_r, factor, f0, dtheta, pose, p0):
    """Advance a world pose by one wheel increment (:func:`body_increment`, then
    :func:`advance`): the one integration of the plant, the odometry and the filter.
    Returns the body displacement (dx m, dy m, dth rad)."""
    dx, dy, dth = body_increment(jp_r, factor, f0, dtheta)
    advance(pose, p0, dx, dy, dth)
    return dx, dy, dth


def wheel_positions(params: VehicleParams) -> np.ndarray:
    """(4, 2) body-frame contact positions (x m, y m) of the wheels FL, FR, RL, RR."""
    L, l = params.half_wheelbase, params.half_track
    return np.array([[L, l], [L, -l], [-L, l], [-L, -l]])
