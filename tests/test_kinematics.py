"""Tests of mecanum.kinematics: hand-derived wheel rates, J and J^+, round trips, desaturation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import twists, vehicle_params
from mecanum.errors import MecanumError
from mecanum.kinematics import (
    NULL_DIRECTION,
    desaturate,
    forward,
    inverse,
    jacobian,
    jacobian_pinv,
    redundancy_residual,
)
from mecanum.params import VehicleParams

P = VehicleParams()
R = 0.10
LEVER = 0.55  # L + l

HAND_CASES = [
    # twist [vx, vy, omega] -> wheel rates (FL, FR, RL, RR), rad/s
    ((1.0, 0.0, 0.0), np.array([1.0, 1.0, 1.0, 1.0]) / R),
    ((0.0, 1.0, 0.0), np.array([-1.0, 1.0, 1.0, -1.0]) / R),
    ((0.0, 0.0, 1.0), LEVER * np.array([-1.0, 1.0, -1.0, 1.0]) / R),
    ((1.0, 1.0, 0.0), np.array([0.0, 2.0, 2.0, 0.0]) / R),
    ((1.0, -1.0, 0.0), np.array([2.0, 0.0, 0.0, 2.0]) / R),
    ((-0.3, 0.0, 0.0), np.array([-3.0, -3.0, -3.0, -3.0])),
]


# ----------------------------------------------------------------------------- hand values


@pytest.mark.parametrize(("twist", "wheels"), HAND_CASES)
def test_inverse_hand_derived(twist: tuple[float, float, float], wheels: np.ndarray) -> None:
    np.testing.assert_allclose(inverse(P, twist), wheels, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("twist", "wheels"), HAND_CASES)
def test_forward_hand_derived(twist: tuple[float, float, float], wheels: np.ndarray) -> None:
    np.testing.assert_allclose(forward(P, wheels), twist, rtol=0, atol=1e-12)


def test_forward_explicit_formula() -> None:
    t1, t2, t3, t4 = 1.0, -2.0, 3.5, 0.25
    got = forward(P, [t1, t2, t3, t4])
    want = [
        R / 4 * (t1 + t2 + t3 + t4),
        R / 4 * (-t1 + t2 + t3 - t4),
        R / (4 * LEVER) * (-t1 + t2 - t3 + t4),
    ]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_jacobian_entries() -> None:
    a = LEVER
    want = np.array([[1, -1, -a], [1, 1, a], [1, 1, -a], [1, -1, a]], dtype=float)
    j = jacobian(P)
    assert j.shape == (4, 3)
    np.testing.assert_allclose(j, want, rtol=0, atol=1e-15)


def test_jacobian_pinv_equals_eq15() -> None:
    a = LEVER
    want = 0.25 * np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [-1.0, 1.0, 1.0, -1.0],
            [-1.0 / a, 1.0 / a, -1.0 / a, 1.0 / a],
        ]
    )
    jp = jacobian_pinv(P)
    assert jp.shape == (3, 4)
    np.testing.assert_allclose(jp, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(jp, np.linalg.pinv(jacobian(P)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jp @ jacobian(P), np.eye(3), rtol=0, atol=1e-12)


def test_null_direction_is_unit_and_in_kernel() -> None:
    np.testing.assert_allclose(NULL_DIRECTION, [0.5, 0.5, -0.5, -0.5], rtol=0, atol=0)
    assert np.linalg.norm(NULL_DIRECTION) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(jacobian_pinv(P) @ NULL_DIRECTION, 0.0, rtol=0, atol=1e-15)
    # I - J J^+ is the projector n n^T
    proj = np.eye(4) - jacobian(P) @ jacobian_pinv(P)
    np.testing.assert_allclose(proj, np.outer(NULL_DIRECTION, NULL_DIRECTION), atol=1e-12)


# ----------------------------------------------------------------------------- properties


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params)
def test_pinv_is_left_inverse(params: VehicleParams) -> None:
    jp, j = jacobian_pinv(params), jacobian(params)
    np.testing.assert_allclose(jp @ j, np.eye(3), rtol=0, atol=1e-12)


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params, twist=twists)
def test_forward_inverse_round_trip(params: VehicleParams, twist: list[float]) -> None:
    np.testing.assert_allclose(forward(params, inverse(params, twist)), twist, atol=1e-12)


@settings(deadline=None, max_examples=50)
@given(params=vehicle_params, twist=twists)
def test_inverse_is_rigid(params: VehicleParams, twist: list[float]) -> None:
    assert abs(float(redundancy_residual(inverse(params, twist)))) < 1e-11


@settings(deadline=None, max_examples=50)
@given(
    params=vehicle_params,
    twist=twists,
    c=st.floats(-10.0, 10.0, allow_nan=False),
)
def test_residual_measures_null_component(
    params: VehicleParams, twist: list[float], c: float
) -> None:
    w = inverse(params, twist) + c * np.array([1.0, 1.0, -1.0, -1.0])
    n = np.array([1.0, 1.0, -1.0, -1.0]) / 2.0
    assert float(redundancy_residual(w)) == pytest.approx(float(n @ w), abs=1e-11)
    assert float(redundancy_residual(w)) == pytest.approx(2.0 * c, abs=1e-11)
    # the null component does not move the vehicle
    np.testing.assert_allclose(forward(params, w), twist, atol=1e-11)


def test_batched_shapes() -> None:
    rng = np.random.default_rng(1)
    v = rng.normal(size=(7, 3))
    w = inverse(P, v)
    assert w.shape == (7, 4)
    for k in range(7):
        np.testing.assert_allclose(w[k], inverse(P, v[k]), rtol=0, atol=1e-12)
    back = forward(P, w)
    assert back.shape == (7, 3)
    np.testing.assert_allclose(back, v, atol=1e-12)
    assert redundancy_residual(w).shape == (7,)
    v3 = rng.normal(size=(2, 5, 3))
    assert inverse(P, v3).shape == (2, 5, 4)
    assert forward(P, inverse(P, v3)).shape == (2, 5, 3)
    assert inverse(P, [1.0, 0.0, 0.0]).shape == (4,)


# ----------------------------------------------------------------------------- desaturate


def test_desaturate_below_limit_unchanged() -> None:
    w = np.array([1.0, -14.9, 3.0, 15.0])
    out = desaturate(w, 15.0)
    np.testing.assert_array_equal(out, w)
    assert out is not w


def test_desaturate_does_not_modify_input() -> None:
    w = np.array([30.0, -10.0, 5.0, 0.0])
    keep = w.copy()
    desaturate(w, 15.0)
    np.testing.assert_array_equal(w, keep)


def test_desaturate_hand_value() -> None:
    out = desaturate([30.0, -10.0, 5.0, 0.0], 15.0)
    np.testing.assert_allclose(out, [15.0, -5.0, 2.5, 0.0], rtol=0, atol=1e-12)


@settings(deadline=None, max_examples=50)
@given(
    w=st.lists(
        st.floats(-100.0, 100.0, allow_nan=False, allow_subnormal=False), min_size=4, max_size=4
    ),
    limit=st.floats(0.1, 50.0),
)
def test_desaturate_properties(w: list[float], limit: float) -> None:
    wa = np.array(w)
    out = desaturate(wa, limit)
    peak = np.max(np.abs(wa))
    if peak <= limit:
        np.testing.assert_array_equal(out, wa)
    else:
        assert np.max(np.abs(out)) == pytest.approx(limit, rel=1e-12)
        # a common positive scale factor: direction preserved
        scale = limit / peak
        np.testing.assert_allclose(out, scale * wa, rtol=1e-12, atol=1e-12)
        assert np.all(np.sign(out[wa != 0]) == np.sign(wa[wa != 0]))


def test_desaturate_batched() -> None:
    rng = np.random.default_rng(2)
    w = rng.normal(scale=20.0, size=(3, 6, 4))
    out = desaturate(w, 15.0)
    assert out.shape == w.shape
    for idx in np.ndindex(3, 6):
        np.testing.assert_allclose(out[idx], desaturate(w[idx], 15.0), rtol=0, atol=0)
    assert np.all(np.max(np.abs(out), axis=-1) <= 15.0 + 1e-12)


def test_desaturate_keeps_twist_direction() -> None:
    w = inverse(P, [2.0, 1.0, 0.5])
    out = desaturate(w, P.wheel_speed_limit)
    v_in, v_out = forward(P, w), forward(P, out)
    k = v_out[0] / v_in[0]
    assert 0.0 < k < 1.0
    np.testing.assert_allclose(v_out, k * v_in, rtol=1e-12)


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("func", "arg", "name"),
    [
        (lambda a: inverse(P, a), [1.0, 0.0], "twist_B"),
        (lambda a: inverse(P, a), [1.0, 0.0, 0.0, 0.0], "twist_B"),
        (lambda a: inverse(P, a), 1.0, "twist_B"),
        (lambda a: inverse(P, a), [1.0, math.nan, 0.0], "twist_B"),
        (lambda a: inverse(P, a), [1.0, math.inf, 0.0], "twist_B"),
        (lambda a: inverse(P, a), ["a", "b", "c"], "twist_B"),
        (lambda a: forward(P, a), [1.0, 0.0, 0.0], "wheel_rates"),
        (lambda a: forward(P, a), np.zeros((2, 5)), "wheel_rates"),
        (lambda a: forward(P, a), [1.0, 0.0, 0.0, math.nan], "wheel_rates"),
        (lambda a: desaturate(a, 1.0), [1.0, 0.0, 0.0], "wheel_rates"),
        (lambda a: desaturate(a, 1.0), [1.0, 0.0, math.inf, 0.0], "wheel_rates"),
        (lambda a: desaturate([1.0, 2.0, 3.0, 4.0], a), 0.0, "limit"),
        (lambda a: desaturate([1.0, 2.0, 3.0, 4.0], a), -1.0, "limit"),
        (lambda a: desaturate([1.0, 2.0, 3.0, 4.0], a), math.nan, "limit"),
        (lambda a: redundancy_residual(a), [1.0, 2.0], "wheel_rates"),
        (lambda a: redundancy_residual(a), [1.0, 2.0, 3.0, math.nan], "wheel_rates"),
    ],
)
def test_errors_name_the_argument(func, arg: object, name: str) -> None:
    with pytest.raises(MecanumError, match=rf"^{name}:"):
        func(arg)
