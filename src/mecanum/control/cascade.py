"""The position loop on top of the servo: its automatic gains and the check of given ones.

The cascade is judged on its linearisation (:mod:`.linear`: no slip, no saturation, the
heading at 0), lifted to the position period: the modes of X[k+1] = A_cl·X[k] without the
wheels' redundant one. Pure Python (python-control's design, numpy), so the scenario schema
checks a position loop when a file loads.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from ..dynamics import discretize
from ..errors import MecanumError
from ..kinematics import jacobian, jacobian_pinv
from ..params import PositionParams, ServoParams, TimingParams, VehicleParams
from .servo_design import design

KP_NOMINAL = (3.0, 3.0, 3.0)
"""The automatic position gains' upper end, 1/s on x, y, heading (the design reference's)."""

ZETA_MIN = 0.7
"""The least damping ratio the automatic position gains leave the linearised cascade (its
least-damped mode; 0.7: about 5 % overshoot). The design reference's vehicle is at 0.88-1.0
with (3, 3, 3) at servo periods 0.5-2 ms (kept), 0.53 at 5 ms; a vehicle whose servo is
capped by the free-wheel stability (light wheels, long periods) fell to 0 and below: a 1 m
step that oscillated for good."""


class LiftedParts(NamedTuple):
    """The parts of the lifted loop that do not depend on the position gains."""

    p: np.ndarray  # A1^n (12, 12)
    sb: np.ndarray  # S·B1 (12, 4)
    j_over_r: np.ndarray  # J / R_w (4, 3)
    c: np.ndarray  # C_p·E (3, 12): pose from X
    period: float  # T_p, s


@functools.lru_cache(maxsize=256)
def lifted_parts(vehicle: VehicleParams, timing: TimingParams, servo: ServoParams) -> LiftedParts:
    ts = timing.servo_period
    d = discretize(vehicle, ts)
    g = design(vehicle, servo, ts)
    z4, i4 = np.zeros((4, 4)), np.eye(4)
    top = np.hstack([d.A[:, :4], d.A[:, 4:] - d.B @ g.h_rate, d.B @ g.k])
    bottom = np.hstack([z4, -i4, i4])
    a1 = np.vstack([top, bottom])
    b1 = np.vstack([np.zeros((8, 4)), i4])
    s = np.zeros((12, 12))
    p = np.eye(12)
    for _ in range(timing.position_ticks):
        s += p
        p = a1 @ p
    c_p = vehicle.wheel_radius * jacobian_pinv(vehicle)  # (3, 4): pose from wheel angles
    e = np.hstack([i4, z4, z4])  # theta from X
    return LiftedParts(
        p, s @ b1, jacobian(vehicle) / vehicle.wheel_radius, c_p @ e, timing.position_period
    )


def closed_matrix(lift: LiftedParts, kp) -> np.ndarray:
    return lift.p - lift.sb @ (lift.j_over_r @ np.diag(kp)) @ lift.c


def _modes(lift: LiftedParts, kp) -> np.ndarray:
    """The lifted loop's poles without the wheels' redundant mode (the angle of the wheel
    motion no pose shows, a pole at exactly 1 whatever the gains)."""
    z = np.linalg.eigvals(closed_matrix(lift, kp))
    return z[np.abs(z - 1.0) > 1e-7]


def loop_damping(lift: LiftedParts, kp) -> float:
    """The least damping ratio of the lifted loop's modes (-inf when one is unstable): each
    pole z as s = ln(z)/T_p, zeta = -Re(s)/|s|."""
    z = _modes(lift, kp)
    if z.size == 0:
        return 1.0
    if np.max(np.abs(z)) >= 1.0:
        return -math.inf
    sc = np.log(z.astype(complex)) / lift.period
    return float(np.min(-sc.real / np.abs(sc)))


def _largest_scale(ok, lo: float = 1e-3) -> float:
    """The largest a in [lo, 1] with ok(a) (scanned down by 10 %, then bisected); 0 if none."""
    if ok(1.0):
        return 1.0
    hi, a = 1.0, 1.0 / 1.1
    while a >= lo and not ok(a):
        hi, a = a, a / 1.1
    if a < lo:
        return 0.0
    for _ in range(8):
        mid = 0.5 * (a + hi)
        a, hi = (mid, hi) if ok(mid) else (a, mid)
    return a


def position_gains(
    vehicle: VehicleParams, timing: TimingParams, servo: ServoParams, position: PositionParams
) -> tuple[float, float, float]:
    """The position loop's gains kp (1/s on x, y, heading): ``position.kp`` when given,
    checked (a loop the servo makes unstable is refused, naming the largest stable scale of
    the gains given); None: :data:`KP_NOMINAL` scaled down together to the largest gains
    whose linearised cascade (:func:`lifted_closed_loop`) is damped at least
    :data:`ZETA_MIN`. Raises MecanumError naming ``position.kp``."""
    kp = None if position.kp is None else tuple(float(k) for k in position.kp)
    return _position_gains(vehicle, timing, servo, kp)


@functools.lru_cache(maxsize=256)
def _position_gains(vehicle, timing, servo, kp) -> tuple[float, float, float]:
    lift = lifted_parts(vehicle, timing, servo)
    if kp is not None:
        if loop_damping(lift, kp) > -math.inf:
            return kp
        a = _largest_scale(lambda a: loop_damping(lift, [a * k for k in kp]) > -math.inf)
        hint = f"lower them to at most {_show([a * k for k in kp])}" if a > 0 else "lower them"
        raise MecanumError(
            f"position.kp: the position loop {_show(kp)} with this servo at "
            f"timing.servo_period = {timing.servo_period:g} s is unstable; {hint}, or leave "
            "position.kp out for the automatic gains"
        )
    a = _largest_scale(lambda a: loop_damping(lift, [a * k for k in KP_NOMINAL]) >= ZETA_MIN)
    if a == 0.0:
        raise MecanumError(
            f"position.kp: no automatic gain damps the position loop to {ZETA_MIN} with this "
            f"servo at timing.servo_period = {timing.servo_period:g} s; shorten the servo "
            "period or give position.kp"
        )
    return tuple(a * k for k in KP_NOMINAL)


def _show(kp) -> str:
    return "[" + ", ".join(f"{k:.3g}" for k in kp) + "]"
