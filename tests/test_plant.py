"""Tests of mecanum.plant: the compiled kinematic-slip step and the KinematicSlipPlant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum import slip
from mecanum.errors import MecanumError
from mecanum.kinematics import inverse, jacobian_pinv
from mecanum.params import VehicleParams
from mecanum.plant import KinematicSlipPlant, kinematic_plant, plant_step

P = VehicleParams()
R = P.wheel_radius
LEVER = P.lever
T = 1e-3


def constant_rate_model(period: float) -> tuple[np.ndarray, np.ndarray]:
    """ad = [[I, T I], [0, I]], bd = 0: wheels keep their rate, angles integrate it."""
    ad = np.eye(8)
    ad[:4, 4:] = period * np.eye(4)
    return ad, np.zeros((8, 4))


def run_kernel(rates: np.ndarray, s: np.ndarray, n: int, pose0=(0.0, 0.0, 0.0)):
    ad, bd = constant_rate_model(T)
    plant = kinematic_plant(ad, bd, R * jacobian_pinv(P), pose0)
    st = plant.state[0]
    st["q"][4:] = rates
    st["slip"] = s
    tau = np.zeros(4)
    for _ in range(n):
        plant_step(plant, tau, np.zeros(4))
    return st["q"].copy(), st["pose"].copy()


# ----------------------------------------------------------------------------- kernel


@pytest.mark.parametrize("s", [0.0, 0.05, -0.1, 0.3])
def test_kernel_straight_line(s: float) -> None:
    w, n = 7.0, 1000
    q, pose = run_kernel(np.full(4, w), np.full(4, s), n)
    np.testing.assert_allclose(q[:4], w * n * T, rtol=1e-12)
    np.testing.assert_allclose(q[4:], w, rtol=0, atol=0)
    assert pose[0] == pytest.approx((1.0 - s) * R * w * n * T, abs=1e-12)
    assert abs(pose[1]) < 1e-12 and abs(pose[2]) < 1e-12


@pytest.mark.parametrize("s", [0.0, 0.05, 0.2])
def test_kernel_pure_spin(s: float) -> None:
    w, n = 5.0, 2000
    _, pose = run_kernel(w * np.array([-1.0, 1.0, -1.0, 1.0]), np.full(4, s), n)
    assert pose[2] == pytest.approx((1.0 - s) * R * w / LEVER * n * T, abs=1e-12)
    assert abs(pose[0]) < 1e-12 and abs(pose[1]) < 1e-12


def test_kernel_strafe_with_heading() -> None:
    """Strafing left from heading th0 moves along (-sin th0, cos th0)."""
    th0, v, n = 0.7, 0.4, 500
    rates = inverse(P, [0.0, v, 0.0])
    _, pose = run_kernel(rates, np.zeros(4), n, pose0=(1.0, -2.0, th0))
    d = v * n * T
    np.testing.assert_allclose(
        pose, [1.0 - d * math.sin(th0), -2.0 + d * math.cos(th0), th0], atol=1e-12
    )


@pytest.mark.parametrize("s", [0.0, 0.08])
def test_kernel_circle(s: float) -> None:
    v, omega, n = 0.5, 0.8, 5000  # 5 s: 4 rad of arc
    rates = inverse(P, [v, 0.0, omega])
    assert rates[0] < rates[1] and rates[2] < rates[3]  # left wheels slower than right
    _, pose = run_kernel(rates, np.full(4, s), n)
    ve, we, t = (1.0 - s) * v, (1.0 - s) * omega, n * T
    want = [ve / we * math.sin(we * t), ve / we * (1.0 - math.cos(we * t)), we * t]
    np.testing.assert_allclose(pose, want, rtol=0, atol=1e-9)


def test_kernel_uneven_slip_matches_formula() -> None:
    """One step: body displacement = J^+ R diag(1 - s) dtheta, then the SE(2) exponential."""
    s = np.array([0.05, 0.08, 0.03, 0.06])
    rates = np.array([3.0, 4.0, 2.0, 5.0])
    _, pose = run_kernel(rates, s, 1)
    dx, dy, dth = R * jacobian_pinv(P) @ ((1.0 - s) * rates * T)
    want_x = (math.sin(dth) * dx - (1 - math.cos(dth)) * dy) / dth
    want_y = ((1 - math.cos(dth)) * dx + math.sin(dth) * dy) / dth
    np.testing.assert_allclose(pose, [want_x, want_y, dth], rtol=1e-12, atol=1e-15)


def test_kernel_applies_bd_and_ad() -> None:
    rng = np.random.default_rng(5)
    ad, bd = rng.normal(size=(8, 8)), rng.normal(size=(8, 4))
    q0, tau = rng.normal(size=8), rng.normal(size=4)
    plant = kinematic_plant(ad, bd, R * jacobian_pinv(P))
    st = plant.state[0]
    st["q"] = q0
    st["slip"] = np.zeros(4)
    plant_step(plant, tau, np.zeros(4))
    np.testing.assert_allclose(st["q"], ad @ q0 + bd @ tau, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- plant object


def test_plant_initial_state() -> None:
    plant = KinematicSlipPlant(P, slip.none(), 1e-3, initial_pose=(1.0, 2.0, 0.5))
    assert plant.time == 0.0
    np.testing.assert_array_equal(plant.pose, [1.0, 2.0, 0.5])
    np.testing.assert_array_equal(plant.wheel_angles, np.zeros(4))
    np.testing.assert_array_equal(plant.wheel_rates, np.zeros(4))
    # accessors return copies
    plant.pose[0] = 99.0
    plant.wheel_angles[0] = 99.0
    assert plant.pose[0] == 1.0 and plant.wheel_angles[0] == 0.0


def test_plant_rejects_other_dt() -> None:
    plant = KinematicSlipPlant(P, slip.none(), 1e-3)
    for dt in (2e-3, 1e-2, 0.0, 0.999e-3):
        with pytest.raises(MecanumError, match=r"^dt:"):
            plant.step(np.zeros(4), dt)
    assert plant.time == 0.0
    plant.step(np.zeros(4), 1e-3)
    assert plant.time == 1e-3


def test_plant_rejects_nan_dt() -> None:
    plant = KinematicSlipPlant(P, slip.none(), 1e-3)
    with pytest.raises(MecanumError, match=r"^dt:"):
        plant.step(np.zeros(4), math.nan)


@pytest.mark.parametrize("dt", [None, "0.001"])
def test_plant_rejects_non_number_dt(dt: object) -> None:
    plant = KinematicSlipPlant(P, slip.none(), 1e-3)
    with pytest.raises(MecanumError, match=r"^dt:"):
        plant.step(np.zeros(4), dt)  # type: ignore[arg-type]


def test_plant_rejects_bad_arguments() -> None:
    with pytest.raises(MecanumError, match=r"^period_s:"):
        KinematicSlipPlant(P, slip.none(), 0.0)
    with pytest.raises(MecanumError, match=r"^initial_pose:"):
        KinematicSlipPlant(P, slip.none(), 1e-3, initial_pose=(0.0, 0.0))
    plant = KinematicSlipPlant(P, slip.none(), 1e-3)
    with pytest.raises(MecanumError, match=r"^torques:"):
        plant.step([1.0, 1.0, 1.0], 1e-3)
    with pytest.raises(MecanumError, match=r"^torques:"):
        plant.step([1.0, math.nan, 1.0, 1.0], 1e-3)


def test_plant_zero_torque_stays_at_rest() -> None:
    plant = KinematicSlipPlant(P, slip.scenario("uneven"), 1e-3, initial_pose=(0.3, -0.2, 1.0))
    for _ in range(500):
        plant.step(np.zeros(4), 1e-3)
    np.testing.assert_array_equal(plant.pose, [0.3, -0.2, 1.0])
    np.testing.assert_array_equal(plant.wheel_angles, np.zeros(4))
    np.testing.assert_array_equal(plant.wheel_rates, np.zeros(4))
    assert plant.time == pytest.approx(0.5, abs=1e-12)


def test_plant_constant_torque_drives_forward_to_viscous_steady_state() -> None:
    tau = 1.0
    plant = KinematicSlipPlant(P, slip.none(), 1e-2)
    xs = []
    for _ in range(1500):  # 15 s; forward time constant (2A + Jw)/D = 0.6 s
        plant.step(np.full(4, tau), 1e-2)
        xs.append(plant.pose[0])
    assert np.all(np.diff(xs) > 0.0)
    pose = plant.pose
    assert abs(pose[1]) < 1e-12 and abs(pose[2]) < 1e-12
    np.testing.assert_allclose(plant.wheel_rates, tau / P.viscous_friction, rtol=1e-9)
    # slip-free: x is R times the (common) wheel angle
    theta = plant.wheel_angles
    np.testing.assert_allclose(theta, theta[0], rtol=1e-12)
    assert pose[0] == pytest.approx(R * theta[0], rel=1e-12)
    # analytic wheel angle of the first-order response, tc = (2A + Jw) / D
    tc = (2.0 * P.mass * R**2 / 8.0 + P.wheel_inertia) / P.viscous_friction
    w_ss, t = tau / P.viscous_friction, plant.time
    assert theta[0] == pytest.approx(w_ss * (t - tc * (1.0 - math.exp(-t / tc))), rel=1e-9)


def test_plant_uniform_slip_shortens_travel() -> None:
    s = 0.1
    a = KinematicSlipPlant(P, slip.none(), 1e-3)
    b = KinematicSlipPlant(P, slip.constant((s,) * 4), 1e-3)
    tau = np.array([2.0, 2.5, 2.0, 2.5])  # a gentle left turn
    for _ in range(2000):
        a.step(tau, 1e-3)
        b.step(tau, 1e-3)
    # the wheels do not feel slip
    np.testing.assert_array_equal(a.wheel_angles, b.wheel_angles)
    np.testing.assert_array_equal(a.wheel_rates, b.wheel_rates)
    np.testing.assert_allclose(b.slip, [s] * 4, atol=0)
    # heading is the integral of the scaled yaw rate
    assert b.pose[2] == pytest.approx((1.0 - s) * a.pose[2], rel=1e-9)
    assert np.hypot(*b.pose[:2]) < np.hypot(*a.pose[:2])


def test_plant_evaluates_slip_at_step_start() -> None:
    profile = slip.step(0.005, (0.0,) * 4, (0.2,) * 4)
    plant = KinematicSlipPlant(P, profile, 1e-3)
    seen = []
    for _ in range(8):
        plant.step(np.ones(4), 1e-3)
        seen.append(plant.slip[0])
    # steps start at 0, 1, ..., 7 ms; the one starting at 5 ms is the first with slip
    np.testing.assert_allclose(seen, [0.0] * 5 + [0.2] * 3, atol=0)
