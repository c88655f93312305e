"""Tests of mecanum.dynamics: the Lagrangian mass matrix, state space and ZOH model."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import vehicle_params
from mecanum.dynamics import (
    StateSpace,
    discretize,
    free_wheel_mass_matrix,
    mass_matrix,
    state_space,
    zoh,
)
from mecanum.errors import MecanumError
from mecanum.kinematics import jacobian_pinv
from mecanum.params import VehicleParams

P = VehicleParams()


def explicit_mass_matrix(p: VehicleParams) -> np.ndarray:
    """The A/B formula of the design reference, written out entry by entry."""
    a = p.mass * p.wheel_radius**2 / 8.0
    b = p.yaw_inertia * p.wheel_radius**2 / (16.0 * (p.half_wheelbase + p.half_track) ** 2)
    d = a + b + p.wheel_inertia
    return np.array(
        [
            [d, -b, b, a - b],
            [-b, d, a - b, b],
            [b, a - b, d, -b],
            [a - b, b, -b, d],
        ]
    )


def lagrangian_mass_matrix(p: VehicleParams) -> np.ndarray:
    """Hessian of T = 1/2 m (vx^2 + vy^2) + 1/2 Jz w^2 + 1/2 Jw |theta_dot|^2 with
    V0 = R J^+ theta_dot: M = R^2 Jp^T diag(m, m, Jz) Jp + Jw I."""
    jp = jacobian_pinv(p)
    return p.wheel_radius**2 * jp.T @ np.diag(
        [p.mass, p.mass, p.yaw_inertia]
    ) @ jp + p.wheel_inertia * np.eye(4)


def test_mass_matrix_default_numbers() -> None:
    m = mass_matrix(P)
    a = 100.0 * 0.01 / 8.0  # 0.125
    b = 8.0 * 0.01 / (16.0 * 0.55**2)
    assert m[0, 0] == pytest.approx(a + b + 0.05, abs=1e-15)
    assert m[0, 1] == pytest.approx(-b, abs=1e-15)
    assert m[0, 2] == pytest.approx(b, abs=1e-15)
    assert m[0, 3] == pytest.approx(a - b, abs=1e-15)
    # eigen-directions: the three motions and the null (fighting) direction
    for vec, lam in [
        (np.ones(4), 2 * a + 0.05),  # forward: 2A + Jw
        (np.array([-1.0, 1.0, 1.0, -1.0]), 2 * a + 0.05),  # strafe
        (np.array([-1.0, 1.0, -1.0, 1.0]), 4 * b + 0.05),  # spin
        (np.array([1.0, 1.0, -1.0, -1.0]), 0.05),  # null space: wheel inertia only
    ]:
        np.testing.assert_allclose(m @ vec, lam * vec, rtol=0, atol=1e-14)


def test_mass_matrix_equals_kinetic_energy() -> None:
    rng = np.random.default_rng(3)
    m = mass_matrix(P)
    jp = jacobian_pinv(P)
    for _ in range(5):
        td = rng.normal(size=4)
        vx, vy, w = P.wheel_radius * jp @ td
        t_kin = 0.5 * P.mass * (vx**2 + vy**2) + 0.5 * P.yaw_inertia * w**2
        t_kin += 0.5 * P.wheel_inertia * td @ td
        assert 0.5 * td @ m @ td == pytest.approx(t_kin, rel=1e-12)


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params)
def test_mass_matrix_formula_and_lagrangian(params: VehicleParams) -> None:
    m = mass_matrix(params)
    np.testing.assert_allclose(m, explicit_mass_matrix(params), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(m, lagrangian_mass_matrix(params), rtol=1e-12, atol=1e-12)


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params)
def test_mass_matrix_spd(params: VehicleParams) -> None:
    m = mass_matrix(params)
    np.testing.assert_array_equal(m, m.T)
    eig = np.linalg.eigvalsh(m)
    assert np.all(eig > 0.0)
    # the smallest eigenvalue is J_w (null direction); none is below it
    assert eig.min() == pytest.approx(params.wheel_inertia, rel=1e-9)


def test_free_wheel_mass_matrix() -> None:
    np.testing.assert_array_equal(free_wheel_mass_matrix(P), 0.05 * np.eye(4))


# ----------------------------------------------------------------------------- state space


def test_state_space_structure() -> None:
    ss = state_space(P)
    assert isinstance(ss, StateSpace) and ss.period_s is None
    assert ss.A.shape == (8, 8) and ss.B.shape == (8, 4)
    assert ss.C.shape == (4, 8) and ss.D.shape == (4, 4)
    minv = np.linalg.inv(mass_matrix(P))
    np.testing.assert_array_equal(ss.A[:4, :4], np.zeros((4, 4)))
    np.testing.assert_array_equal(ss.A[:4, 4:], np.eye(4))
    np.testing.assert_array_equal(ss.A[4:, :4], np.zeros((4, 4)))
    np.testing.assert_allclose(ss.A[4:, 4:], -minv * 0.5, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(ss.B[:4], np.zeros((4, 4)))
    np.testing.assert_allclose(ss.B[4:], minv, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(ss.C, np.hstack([np.zeros((4, 4)), np.eye(4)]))
    np.testing.assert_array_equal(ss.D, np.zeros((4, 4)))


def test_state_space_mass_override() -> None:
    ss = state_space(P, free_wheel_mass_matrix(P))
    np.testing.assert_allclose(ss.B[4:], np.eye(4) / 0.05, rtol=1e-14)
    np.testing.assert_allclose(ss.A[4:, 4:], -np.eye(4) * 0.5 / 0.05, rtol=1e-14)
    with pytest.raises(MecanumError, match=r"^mass:"):
        state_space(P, np.eye(3))
    with pytest.raises(MecanumError, match=r"^mass:"):
        state_space(P, np.full((4, 4), np.nan))


# ----------------------------------------------------------------------------- ZOH


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params, period=st.floats(1e-4, 1e-1))
def test_discretize_agrees_with_control_c2d(params: VehicleParams, period: float) -> None:
    ss = state_space(params)
    ref = control.c2d(control.ss(ss.A, ss.B, ss.C, ss.D), period, method="zoh")
    d = discretize(params, period)
    assert d.period_s == period
    np.testing.assert_allclose(d.A, ref.A, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(d.B, ref.B, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(d.C, ref.C, rtol=0, atol=0)
    np.testing.assert_allclose(d.D, ref.D, rtol=0, atol=0)


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params, period=st.floats(1e-4, 1e-1))
def test_discretize_rate_block_is_expm(params: VehicleParams, period: float) -> None:
    d = discretize(params, period)
    minv = np.linalg.inv(mass_matrix(params))
    arr = -minv * params.viscous_friction
    np.testing.assert_allclose(d.A[4:, 4:], scipy.linalg.expm(arr * period), atol=1e-12)
    np.testing.assert_array_equal(d.A[:4, :4], np.eye(4))
    np.testing.assert_array_equal(d.A[4:, :4], np.zeros((4, 4)))
    # B rate block: integral of expm(arr s) ds M^-1 = arr^-1 (expm(arr T) - I) M^-1
    bd = np.linalg.solve(arr, scipy.linalg.expm(arr * period) - np.eye(4)) @ minv
    np.testing.assert_allclose(d.B[4:], bd, rtol=1e-9, atol=1e-12)


def test_discretize_steady_state_gain() -> None:
    """Held torque tau -> wheel rate tends to tau / D (viscous steady state)."""
    d = discretize(P, 1e-2)
    x = np.zeros(8)
    tau = np.array([1.0, -0.5, 0.2, 2.0])
    for _ in range(3000):  # 30 s >> every time constant (<= 0.6 s)
        x = d.A @ x + d.B @ tau
    np.testing.assert_allclose(x[4:], tau / 0.5, rtol=1e-9)


def test_zoh_rejects_bad_input() -> None:
    with pytest.raises(MecanumError, match=r"^period_s:"):
        discretize(P, 0.0)
    with pytest.raises(MecanumError, match=r"^period_s:"):
        discretize(P, -1e-3)
    with pytest.raises(MecanumError, match=r"^period_s:"):
        discretize(P, np.nan)
    with pytest.raises(MecanumError, match=r"^model:"):
        zoh(discretize(P, 1e-3), 1e-3)
