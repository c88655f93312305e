"""SE(2) helpers: heading wrap and the exponential map of a constant body twist.

These are compiled with numba so the simulator core calls them without Python overhead;
they are also plain callables on floats (and, for :func:`wrap_angle`, on numpy arrays).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit


@njit
def wrap_angle(a):
    """Wrap an angle (rad) to (-pi, pi]. Works on floats and numpy arrays."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@njit
def se2_exp(x, y, th, dx_b, dy_b, dth):
    """Compose the world pose (x, y, th) with the SE(2) exponential of a body displacement.

    (dx_b, dy_b) m and dth rad are the integral over one step of a body twist held constant
    over that step (body frame at the start of the step: x forward, y left). Returns the new
    world pose (x, y, th) with th continuous (not wrapped). Exact for a constant twist.
    """
    # sin(d)/d and (1 - cos d)/d; a servo step turns by well under 0.01 rad, where the
    # series (truncation error below 1e-17) is both exact to double precision and cheaper
    d2 = dth * dth
    if d2 < 1e-4:
        s = 1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0))
        c = dth / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))
    else:
        s = math.sin(dth) / dth
        c = (1.0 - math.cos(dth)) / dth
    # displacement in the start-of-step body frame
    ux = s * dx_b - c * dy_b
    uy = c * dx_b + s * dy_b
    ct = math.cos(th)
    st = math.sin(th)
    return x + ct * ux - st * uy, y + st * ux + ct * uy, th + dth


@njit
def rotate(th, vx, vy):
    """Rotate the planar vector (vx, vy) by th rad (body to world when th is the heading)."""
    c = math.cos(th)
    s = math.sin(th)
    return c * vx - s * vy, s * vx + c * vy
