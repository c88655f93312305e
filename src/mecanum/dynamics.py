"""Wheel dynamics (paper section II.B and III.A, eq. 19-25).

tau = M·theta_ddot + D_theta·theta_dot (eq. 21) with the Lagrangian mass matrix M of the
wheels locked to the chassis through the slip-free kinematics. State x = [theta; theta_dot]
(rad, rad/s, wheel order FL, FR, RL, RR), input tau (N·m), output theta_dot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from . import _checks
from .errors import MecanumError
from .params import VehicleParams


def mass_matrix(params: VehicleParams) -> np.ndarray:
    """M (4x4, kg·m²) of eq. 21: A = m R²/8, B = J_z R² / (16 (L+l)²).

    M = A/2·(a aᵀ + b bᵀ) + B·c cᵀ + J_w·I with the kinematic rows a = [1,1,1,1] (v_x),
    b = [-1,1,1,-1] (v_y) and c = [-1,1,-1,1] (omega_z) of eq. 16-18; symmetric positive
    definite because J_w > 0.
    """
    r2 = params.wheel_radius**2
    a = params.mass * r2 / 8.0
    b = params.yaw_inertia * r2 / (16.0 * params.lever**2)
    d = a + b + params.wheel_inertia
    return np.array(
        [
            [d, -b, b, a - b],
            [-b, d, a - b, b],
            [b, a - b, d, -b],
            [a - b, b, -b, d],
        ]
    )


def free_wheel_mass_matrix(params: VehicleParams) -> np.ndarray:
    """diag(J_w): wheels that have lost traction carry only their own inertia, kg·m²."""
    return params.wheel_inertia * np.eye(4)


@dataclass(frozen=True)
class StateSpace:
    """x_dot = A x + B u, y = C x + D u (continuous) or x[i+1] = A x[i] + B u[i] (discrete).

    ``period_s`` is None for a continuous-time model, else the sample period of the ZOH model.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    period_s: float | None = None


def state_space(params: VehicleParams, mass: np.ndarray | None = None) -> StateSpace:
    """Continuous state equation (eq. 22-23), x = [theta; theta_dot], u = tau, y = theta_dot.

    ``mass`` overrides M (e.g. :func:`free_wheel_mass_matrix`).
    """
    m = mass_matrix(params) if mass is None else _checks.array("mass", mass, (4, 4))
    minv = np.linalg.inv(m)
    z, i = np.zeros((4, 4)), np.eye(4)
    a = np.block([[z, i], [z, -minv * params.viscous_friction]])
    b = np.vstack([z, minv])
    c = np.hstack([z, i])
    return StateSpace(a, b, c, np.zeros((4, 4)))


def zoh(model: StateSpace, period_s: float) -> StateSpace:
    """Exact zero-order-hold discretisation by the matrix exponential (eq. 24-25).

    expm([[A, B], [0, 0]]·T) = [[A_d, B_d], [0, I]]: the input is held constant over each
    period T (s).
    """
    t = _checks.positive("period_s", period_s)
    if model.period_s is not None:
        raise MecanumError("model: expected a continuous-time model, got a discrete one")
    n, m = model.B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = model.A
    blk[:n, n:] = model.B
    e = scipy.linalg.expm(blk * t)
    return StateSpace(e[:n, :n], e[:n, n:], model.C.copy(), model.D.copy(), t)


def discretize(
    params: VehicleParams, period_s: float, mass: np.ndarray | None = None
) -> StateSpace:
    """A_d, B_d, C_d of eq. 24-25 for the sample period ``period_s`` (s)."""
    return zoh(state_space(params, mass), period_s)
