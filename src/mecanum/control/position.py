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
from ..errors import MecanumError
from ..geometry import rotate, wrap_angle
from ..kinematics import desaturate_inplace, jacobian
from ..layout import new_record, record_dtype
from ..params import PositionParams, ServoParams, TimingParams, VehicleParams

POSITION_DTYPE = record_dtype(
    [
        ("kp", np.float64, (3,)),  # 1/s on x, y, heading
        ("speed_limit", np.float64),  # m/s
        ("yaw_rate_limit", np.float64),  # rad/s
        ("j_over_r", np.float64, (4, 3)),  # J / R_w
        ("wheel_limit", np.float64),  # rad/s
    ]
)
"""The position loop's numbers (one record; see :func:`position_step`)."""


def position_record(
    vehicle: VehicleParams, position: PositionParams, kp: object = None
) -> np.ndarray:
    """The :data:`POSITION_DTYPE` record of a vehicle and its position-loop parameters;
    ``kp`` (3,) 1/s overrides ``position.kp`` (the resolved gains when that is None:
    :func:`mecanum.control.cascade.position_gains`)."""
    gains = position.kp if kp is None else kp
    if gains is None:
        raise MecanumError("position.kp: automatic gains need the servo: resolve them first")
    rec = new_record(POSITION_DTYPE)
    r = rec[0]
    r["kp"] = np.array(gains, dtype=float)
    r["speed_limit"] = float(position.speed_limit)
    r["yaw_rate_limit"] = float(position.yaw_rate_limit)
    r["j_over_r"] = jacobian(vehicle) / vehicle.wheel_radius
    r["wheel_limit"] = float(vehicle.wheel_speed_limit)
    return rec


@njit
def position_step(pos, kappa, k0, r, r_dot, est, ref):
    """Wheel-rate references ``ref`` (4,) rad/s from the reference pose ``r`` (3,), its rate
    ``r_dot`` (3,) and the estimate ``est`` (3,), world frame; ``pos`` is a
    :data:`POSITION_DTYPE` record; the factors are kappa[k0 : k0 + 4]."""
    cfg = pos[0]
    kp, j_over_r = cfg.kp, cfg.j_over_r
    vx = r_dot[0] + kp[0] * (r[0] - est[0])
    vy = r_dot[1] + kp[1] * (r[1] - est[1])
    w = r_dot[2] + kp[2] * wrap_angle(r[2] - est[2])
    sp = math.sqrt(vx * vx + vy * vy)
    if sp > cfg.speed_limit:
        vx *= cfg.speed_limit / sp
        vy *= cfg.speed_limit / sp
    w = min(max(w, -cfg.yaw_rate_limit), cfg.yaw_rate_limit)
    bx, by = rotate(-est[2], vx, vy)
    for i in range(4):
        ref[i] = (j_over_r[i, 0] * bx + j_over_r[i, 1] * by + j_over_r[i, 2] * w) / kappa[k0 + i]
    desaturate_inplace(ref, cfg.wheel_limit)


class PositionController:
    """The outer loop as an object: ``step(r, r_dot, estimate, kappa)`` -> wheel references."""

    def __init__(
        self,
        vehicle: VehicleParams,
        position: PositionParams,
        timing: TimingParams | None = None,
        servo: ServoParams | None = None,
    ) -> None:
        """``timing`` and ``servo`` (default: their defaults) resolve automatic gains
        (``position.kp`` None: :func:`mecanum.control.cascade.position_gains`)."""
        from .cascade import position_gains

        self.vehicle = vehicle
        self.position = position
        self.kp = position_gains(
            vehicle, timing or TimingParams(), servo or ServoParams(), position
        )
        self._rec = position_record(vehicle, position, self.kp)

    def step(
        self, r: object, r_dot: object, estimate: object, kappa: object = (1.0, 1.0, 1.0, 1.0)
    ) -> np.ndarray:
        """Wheel-rate references (4,) rad/s (world poses in m, m, rad)."""
        ref = np.empty(4)
        position_step(
            self._rec,
            _checks.array("kappa", kappa, (4,)),
            0,
            _checks.array("r", r, (3,)),
            _checks.array("r_dot", r_dot, (3,)),
            _checks.array("estimate", estimate, (3,)),
            ref,
        )
        return ref
