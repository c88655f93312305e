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

import functools
from dataclasses import dataclass

import control
import numpy as np

from .._jit import njit
from ..dynamics import discretize, free_wheel_mass_matrix
from ..errors import MecanumError
from ..layout import new_record, record_dtype
from ..params import ServoParams, VehicleParams


@dataclass(frozen=True)
class ServoGains:
    """Gains of eq. 28 and the closed-loop poles they give (z-plane, period ``period_s``).

    ``h`` (4, 8) acts on x = [theta; theta_dot] (its theta columns are zero); ``h_rate``
    (4, 4) is its theta_dot part; ``k`` (4, 4) acts on the integrators z.
    """

    h: np.ndarray
    h_rate: np.ndarray
    k: np.ndarray
    period_s: float
    poles_locked: np.ndarray
    """Closed-loop poles with the wheels locked to the chassis (mass matrix M)."""
    poles_free: np.ndarray
    """Closed-loop poles with every wheel free (diag(J_w)): traction lost."""

    @property
    def spectral_radius(self) -> float:
        """Largest |pole| over both models (< 1 for every accepted design)."""
        return float(max(np.max(np.abs(self.poles_locked)), np.max(np.abs(self.poles_free))))


def augmented(params: VehicleParams, period_s: float, mass: np.ndarray | None = None):
    """Reduced augmented pair (A_a 8x8, B_a 8x4) of (theta_dot, z) for the period (s)."""
    d = discretize(params, period_s, mass)
    phi = d.A[4:, 4:]
    gam = d.B[4:, :]
    z, i = np.zeros((4, 4)), np.eye(4)
    a = np.block([[phi, z], [-i, i]])
    b = np.vstack([gam, z])
    return a, b


def closed_loop(a: np.ndarray, b: np.ndarray, h_rate: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Closed-loop matrix of u = -h_rate·theta_dot + k·z on the pair (a, b)."""
    return a - b @ np.hstack([h_rate, -k])


def design(params: VehicleParams, servo: ServoParams, period_s: float) -> ServoGains:
    """Design the servo gains by LQ (``control.dlqr``) or pole placement (``control.place``).

    Raises MecanumError when the closed loop is not stable (some |pole| >= 1) on the locked
    model or on the free-wheel model. The design is a pure function of its (frozen)
    arguments: it is cached, and the returned arrays are read-only, so sweeps over many
    scenarios with the same vehicle and servo design it once.
    """
    return _design(params, servo, float(period_s))


@functools.lru_cache(maxsize=256)
def _design(params: VehicleParams, servo: ServoParams, period_s: float) -> ServoGains:
    a, b = augmented(params, period_s)
    if servo.design == "lq":
        q = np.diag([servo.q_velocity] * 4 + [servo.q_integral] * 4)
        r = np.eye(4) * servo.r_torque
        gain, _, _ = control.dlqr(a, b, q, r)
    else:
        poles = list(servo.poles)
        if len(poles) == 2:
            poles = [poles[0]] * 4 + [poles[1]] * 4
        try:
            gain = control.place(a, b, poles)
        except Exception as exc:  # python-control raises several types here
            raise MecanumError(f"servo.poles: cannot place {poles}: {exc}") from exc
    gain = np.asarray(gain, dtype=float)
    h_rate = gain[:, :4].copy()
    k = -gain[:, 4:].copy()
    locked = np.linalg.eigvals(closed_loop(a, b, h_rate, k))
    af, bf = augmented(params, period_s, free_wheel_mass_matrix(params))
    free = np.linalg.eigvals(closed_loop(af, bf, h_rate, k))
    for name, poles_ in (("locked (M)", locked), ("free-wheel (diag(J_w))", free)):
        rho = float(np.max(np.abs(poles_)))
        if not rho < 1.0:
            raise MecanumError(
                f"servo: the closed loop on the {name} model is unstable "
                f"(largest |pole| = {rho:.6f}, expected < 1); lower the gains"
            )
    h = np.hstack([np.zeros((4, 4)), h_rate])
    arrays = (h, h_rate, k, locked, free)
    for a in arrays:
        a.setflags(write=False)
    return ServoGains(h, h_rate, k, float(period_s), locked, free)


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
