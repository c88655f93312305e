"""Digital servo of the wheel velocities (paper section III.A, eq. 26-28, Fig. 3).

Per servo sample (period T_s): e[i] = theta_dot_ref - theta_dot[i], u[i] = -h·x[i] + k·z[i],
z[i+1] = z[i] + e[i] with x = [theta; theta_dot]. The wheel angles theta do not enter the
velocity loop (they make the full augmented pair undetectable for LQ), so the gains are
designed on the reduced augmented model of (theta_dot, z):

    [theta_dot; z][i+1] = [[Phi, 0], [-I, I]]·[theta_dot; z][i] + [[Gamma], [0]]·u[i]
                          + [[0], [I]]·theta_dot_ref

and reported as h = [0 | h_v] (4x8, zeros on theta) and k (4x4).

Torque limit |tau_i| <= tau_max with anti-windup by conditional integration: while wheel i
is saturated and its error e_i has the sign of its unsaturated command (so integrating would
push it further into the limit), z_i is frozen.

Traction loss: a wheel spinning freely on the floor carries only its own inertia J_w instead
of its share of M. :func:`design` reports the closed-loop poles on that free-wheel model
(diag(J_w)) too, and refuses a design unstable on either model.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..layout import new_record, record_dtype
from .servo_design import (  # noqa: F401  (the design's names, re-exported)
    R_TORQUE_BASE,
    RADIUS_LIMIT,
    RADIUS_TIME,
    ServoGains,
    augmented,
    auto_r_torque,
    closed_loop,
    design,
    min_r_torque,
    radius_limit,
)

SERVO_DTYPE = record_dtype(
    [
        ("h_rate", np.float64, (4, 4)),  # state feedback on theta_dot, N·m per rad/s
        ("k", np.float64, (4, 4)),  # integral gain, N·m per rad/s (z sums rate errors)
        ("tau_max", np.float64),  # N·m
        ("anti_windup", np.bool_),
    ]
)
"""The servo law's numbers (one record; see :func:`servo_step`)."""


def servo_record(gains: ServoGains, torque_limit: float, anti_windup: bool) -> np.ndarray:
    """The :data:`SERVO_DTYPE` record of a design."""
    rec = new_record(SERVO_DTYPE)
    r = rec[0]
    r["h_rate"] = gains.h_rate
    r["k"] = gains.k
    r["tau_max"] = float(torque_limit)
    r["anti_windup"] = bool(anti_windup)
    return rec


@njit
def servo_step(servo, rate, ref, z, tau):
    """One servo sample (eq. 26-28): u[i] = -h·theta_dot[i] + k·z[i], clipped to
    ±tau_max into ``tau`` (4,) N·m; z[i+1] = z[i] + (ref - theta_dot[i]) unless the wheel is
    saturated in the error's direction (anti-windup). ``servo`` is a :data:`SERVO_DTYPE`
    record (``servo[0]``); rates and references (4,) rad/s; z (4,) updated in place."""
    cfg = servo[0]
    h_rate, k, tau_max, anti_windup = cfg.h_rate, cfg.k, cfg.tau_max, cfg.anti_windup
    for r in range(4):
        u = 0.0
        for c in range(4):
            u += -h_rate[r, c] * rate[c] + k[r, c] * z[c]
        tau[r] = u
    for r in range(4):
        e = ref[r] - rate[r]
        u = tau[r]
        if u > tau_max:
            tau[r] = tau_max
        elif u < -tau_max:
            tau[r] = -tau_max
        if anti_windup and abs(u) > tau_max and e * u > 0.0:
            continue
        z[r] += e


class VelocityServo:
    """The digital servo with its integrator state (one per vehicle, four wheels)."""

    def __init__(self, gains: ServoGains, torque_limit: float, anti_windup: bool = True) -> None:
        self.gains = gains
        self.torque_limit = float(torque_limit)
        self.anti_windup = bool(anti_windup)
        self.z = np.zeros(4)
        self._rec = servo_record(gains, self.torque_limit, self.anti_windup)

    def step(self, wheel_rates: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Torques (4,) N·m for measured ``wheel_rates`` and ``reference`` (4,) rad/s."""
        tau = np.empty(4)
        servo_step(
            self._rec,
            np.asarray(wheel_rates, float),
            np.asarray(reference, float),
            self.z,
            tau,
        )
        return tau
