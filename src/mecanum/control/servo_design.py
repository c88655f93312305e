"""The design of the digital velocity servo (paper eq. 26-28): LQ or pole placement on the
reduced (theta_dot, z) model, checked on the locked and the free-wheel models.

Pure Python on SciPy (``scipy.linalg.solve_discrete_are`` for LQ, ``scipy.signal.place_poles``
for pole placement): the scenario schema checks a design when it loads, without importing the
compiled servo law (:mod:`mecanum.control.servo`). The test suite checks both against
python-control's ``dlqr`` and ``place``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..dynamics import discretize, free_wheel_mass_matrix
from ..errors import MecanumError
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


def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The discrete LQ state-feedback gain K of u = -K x minimising sum(x'Qx + u'Ru) for
    x[i+1] = A x[i] + B u[i]: K = (R + B'PB)^-1 B'PA, with P the stabilising solution of the
    discrete algebraic Riccati equation P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q."""
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    bp = b.T @ p
    return np.linalg.solve(r + bp @ b, bp @ a)


def place(a: np.ndarray, b: np.ndarray, poles) -> np.ndarray:
    """The state-feedback gain K of u = -K x that puts the eigenvalues of A - B K at
    ``poles`` (the Yang-Tits method of ``scipy.signal.place_poles``)."""
    import scipy.signal  # here: a slow import, and only pole placement needs it

    return np.asarray(scipy.signal.place_poles(a, b, poles, method="YT").gain_matrix)


def design(params: VehicleParams, servo: ServoParams, period_s: float) -> ServoGains:
    """Design the servo gains by LQ (:func:`dlqr`) or pole placement (:func:`place`).

    Raises MecanumError when the closed loop is not stable (some |pole| >= 1) on the locked
    model or on the free-wheel model. The design is a pure function of its (frozen)
    arguments: it is cached, and the returned arrays are read-only, so sweeps over many
    scenarios with the same vehicle and servo design it once.
    """
    return _design(params, servo, float(period_s))


RADIUS_TIME = 1.0
"""The slowest closed-loop time constant, s, an automatic design accepts on both models:
every |pole| < exp(-T / 1 s) (0.999 at the design reference's 1 ms). A time constant, not a
fixed z-plane radius: 0.999 meant 0.5 s at 0.5 ms (refusing stable designs) and 5 s at 5 ms
(accepting a velocity loop far slower than the position loop)."""

RADIUS_LIMIT = math.exp(-1e-3 / RADIUS_TIME)
"""The radius limit at the design reference's 1 ms period (:func:`radius_limit`)."""


def radius_limit(period_s: float) -> float:
    """The largest |pole| an automatic design accepts at ``period_s`` (s)."""
    return math.exp(-period_s / RADIUS_TIME)


R_TORQUE_BASE = 1e-4
"""The LQ torque weight the automatic design starts from (the design reference's vehicle)."""


def _lq_poles(params: VehicleParams, servo: ServoParams, period_s: float, r_torque: float):
    """(gain, locked poles, free-wheel poles) of the LQ design with torque weight r."""
    a, b = augmented(params, period_s)
    q = np.diag([servo.q_velocity] * 4 + [servo.q_integral] * 4)
    gain = dlqr(a, b, q, np.eye(4) * r_torque)
    h_rate, k = gain[:, :4], -gain[:, 4:]
    af, bf = augmented(params, period_s, free_wheel_mass_matrix(params))
    locked = np.linalg.eigvals(closed_loop(a, b, h_rate, k))
    free = np.linalg.eigvals(closed_loop(af, bf, h_rate, k))
    return gain, locked, free


def _radius(params, servo, period_s, r_torque) -> float:
    """Largest |pole| of the LQ design with torque weight r over both models; inf when the
    Riccati solver fails (an ill-conditioned weight: the search goes on past it)."""
    try:
        _, locked, free = _lq_poles(params, servo, period_s, r_torque)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError):
        return math.inf
    return float(max(np.max(np.abs(locked)), np.max(np.abs(free))))


def min_r_torque(
    params: VehicleParams, servo: ServoParams, period_s: float, radius: float | None = None
) -> float:
    """The smallest LQ torque weight (within 10 %) whose design has every pole, locked and
    free-wheel, inside ``radius`` (default :func:`radius_limit`; a larger r means gentler
    gains); inf if none up to 1e12x the base."""
    if radius is None:
        radius = radius_limit(period_s)
    lo = R_TORQUE_BASE * 1e-6
    if _radius(params, servo, period_s, lo) < radius:
        return lo
    hi = R_TORQUE_BASE
    while _radius(params, servo, period_s, hi) >= radius:
        hi *= 10.0
        if hi > R_TORQUE_BASE * 1e12:
            return math.inf
    while hi / lo > 1.1:  # bisection in log
        mid = math.sqrt(lo * hi)
        if _radius(params, servo, period_s, mid) < radius:
            hi = mid
        else:
            lo = mid
    return hi


def auto_r_torque(params: VehicleParams, servo: ServoParams, period_s: float) -> float:
    """The torque weight of the default design: the base weight (the design reference's
    vehicle at 1 ms, unchanged) when that is stable on both models with margin, else twice
    the smallest weight that is (:func:`min_r_torque`): the stiffest servo that stays stable
    when a wheel loses traction and carries only J_w."""
    if _radius(params, servo, period_s, R_TORQUE_BASE) < radius_limit(period_s):
        return R_TORQUE_BASE
    r = min_r_torque(params, servo, period_s)
    if not math.isfinite(r):
        raise MecanumError(
            f"timing.servo_period: no torque weight keeps every servo pole inside "
            f"exp(-T/{RADIUS_TIME:g} s), locked and free-wheel (J_w {params.wheel_inertia:g}), "
            f"at {period_s:g} s; shorten it (or give servo.r_torque for a slower loop)"
        )
    return 2.0 * r


@functools.lru_cache(maxsize=256)
def _design(params: VehicleParams, servo: ServoParams, period_s: float) -> ServoGains:
    a, b = augmented(params, period_s)
    if servo.design == "lq":
        r_torque = servo.r_torque
        if r_torque is None:
            r_torque = auto_r_torque(params, servo, period_s)
        try:
            gain, _, _ = _lq_poles(params, servo, period_s, r_torque)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            raise MecanumError(
                f"servo.r_torque: the LQ design fails with {r_torque:g} for this vehicle at "
                f"timing.servo_period = {period_s:g} s ({type(exc).__name__}: the Riccati "
                "equation is ill-conditioned); choose another torque weight"
            ) from exc
    else:
        poles = list(servo.poles)
        if len(poles) == 2:
            poles = [poles[0]] * 4 + [poles[1]] * 4
        try:
            gain = place(a, b, poles)
        except (ValueError, np.linalg.LinAlgError) as exc:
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
            if servo.design == "lq":
                need = min_r_torque(params, servo, period_s, 1.0)
                raise MecanumError(
                    f"servo.r_torque: raise it to at least {need:.3g} so that the closed loop "
                    f"on the {name} model is stable (largest |pole| = {rho:.4f} with "
                    f"{servo.r_torque:g})"
                )
            raise MecanumError(
                f"servo.poles: the closed loop on the {name} model is unstable "
                f"(largest |pole| = {rho:.6f}, expected < 1); choose slower poles"
            )
    h = np.hstack([np.zeros((4, 4)), h_rate])
    arrays = (h, h_rate, k, locked, free)
    for a in arrays:
        a.setflags(write=False)
    return ServoGains(h, h_rate, k, float(period_s), locked, free)
