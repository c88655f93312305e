"""The autonomous routine: a list of field poses to drive to, and a pose controller.

Pure functions of the estimate (no WPILib objects): the robot program calls
:func:`chassis_command` once a loop with its pose estimate and the current waypoint.
Poses are field (x m, y m, heading rad, counter-clockwise); speeds are field-relative
(v_x, v_y m/s; omega rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ROUTINE = (
    (3.0, 0.0, 0.0),  # forward 3 m
    (3.0, 1.5, 0.0),  # strafe left 1.5 m
    (3.0, 1.5, math.pi / 2),  # turn a quarter on the spot
    (1.0, 3.5, math.pi / 2),  # diagonal, 2 m forward and 2 m left (field)
    (0.0, 1.0, 0.0),  # back towards the start, turning as it goes
    (0.0, 0.0, 0.0),  # strafe right onto the start
)
"""The waypoints, driven in order from the start pose (0, 0, 0)."""


@dataclass(frozen=True)
class PoseController:
    """Drive to a waypoint: speed toward it ``min(max_speed, sqrt(2·max_accel·d),
    gain·d)`` at distance d (m) (the speed from which ``max_accel`` stops the robot on
    the spot), heading rate ``min(max_turn, turn_gain·|dθ|)``; the commanded speeds
    change by at most ``max_accel`` m/s² (and ``max_turn_accel`` rad/s²) from one loop
    to the next. A waypoint is reached within ``tolerance`` m and ``heading_tolerance``
    rad."""

    max_speed: float = 2.5
    max_accel: float = 3.0
    gain: float = 3.0
    max_turn: float = 3.0
    max_turn_accel: float = 8.0
    turn_gain: float = 4.0
    tolerance: float = 0.04
    heading_tolerance: float = 0.04


def wrap(angle: float) -> float:
    """``angle`` wrapped to (-pi, pi], rad."""
    return math.atan2(math.sin(angle), math.cos(angle))


def reached(pose, target, ctl: PoseController) -> bool:
    """Whether ``pose`` is within the controller's tolerances of ``target``."""
    d = math.hypot(target[0] - pose[0], target[1] - pose[1])
    return d < ctl.tolerance and abs(wrap(target[2] - pose[2])) < ctl.heading_tolerance


def chassis_command(pose, target, last, dt: float, ctl: PoseController):
    """Field-relative speeds (v_x, v_y, omega) toward ``target`` from ``pose``, limited
    in change from ``last`` (the previous command) over ``dt`` s."""
    ex, ey = target[0] - pose[0], target[1] - pose[1]
    d = math.hypot(ex, ey)
    v = min(ctl.max_speed, math.sqrt(2.0 * ctl.max_accel * d), ctl.gain * d)
    vx, vy = (v * ex / d, v * ey / d) if d > 1e-9 else (0.0, 0.0)
    dth = wrap(target[2] - pose[2])
    w = math.copysign(
        min(ctl.max_turn, math.sqrt(2.0 * ctl.max_turn_accel * abs(dth)), ctl.turn_gain * abs(dth)),
        dth,
    )
    dvx, dvy = vx - last[0], vy - last[1]
    dv = math.hypot(dvx, dvy)
    step = ctl.max_accel * dt
    if dv > step:
        vx, vy = last[0] + dvx * step / dv, last[1] + dvy * step / dv
    wstep = ctl.max_turn_accel * dt
    w = min(max(w, last[2] - wstep), last[2] + wstep)
    return vx, vy, w
