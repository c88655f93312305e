"""The traction plant: friction limits from the design reference (μ·g/√2 forward,
μ·m·g·(L + l)/(√2·J_z) in yaw), rigid rolling under small forces, a wheel spinning past its
friction limit (seen by the redundancy residual), and the closed loop against the kinematic
plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum.errors import MecanumError
from mecanum.kinematics import forward, redundancy_residual
from mecanum.params import VehicleParams
from mecanum.scenario import ScenarioError, from_dict
from mecanum.sim import simulate
from mecanum.traction import GRAVITY, TractionPlant

V = VehicleParams()
T = 1e-3


def _accelerate(mu: float, torques, n: int = 300) -> TractionPlant:
    p = TractionPlant(V, friction=mu)
    for _ in range(n):
        p.step(torques, T)
    return p


def test_full_torque_forward_reaches_the_friction_limit() -> None:
    p = _accelerate(0.3, np.full(4, V.torque_limit))
    ax = p.body_velocity[0] / 0.3
    assert ax == pytest.approx(0.3 * GRAVITY / math.sqrt(2.0), rel=0.10)
    assert abs(p.body_velocity[1]) < 1e-9 and abs(p.body_velocity[2]) < 1e-9
    assert np.all(p.wheel_slip > 0.5)  # the wheels spin: their surfaces outrun the chassis


def test_full_torque_spin_reaches_the_yaw_limit() -> None:
    p = _accelerate(0.3, V.torque_limit * np.array([-1.0, 1.0, -1.0, 1.0]))
    alpha = p.body_velocity[2] / 0.3
    want = 0.3 * V.mass * GRAVITY * V.lever / (math.sqrt(2.0) * V.yaw_inertia)
    assert alpha == pytest.approx(want, rel=0.10)


def test_gentle_torque_rolls_without_slip() -> None:
    p = TractionPlant(V, friction=1.0)
    start = p.wheel_angles
    for _ in range(3000):
        p.step(np.array([3.0, 3.5, 3.0, 3.5]), T)  # forward and a gentle left turn
    assert np.max(np.abs(p.wheel_slip)) < 1e-3
    # the chassis twist is the wheels' forward kinematics up to the friction law's creep: the
    # turn's centripetal force m·v·omega = 5.8 N is 0.6 % of the friction limit, so the
    # rollers creep by about creep_speed·0.6 % = 0.06 mm/s (0.5 mm/s allowed)
    np.testing.assert_allclose(p.body_velocity, forward(V, p.wheel_rates), rtol=0, atol=5e-4)
    assert np.all(p.wheel_angles > start)


def test_a_wheel_past_its_friction_limit_spins_and_the_residual_sees_it() -> None:
    p = TractionPlant(V, friction=0.3)
    for _ in range(300):
        p.step(np.array([V.torque_limit, 0.0, 0.0, 0.0]), T)
    rates = p.wheel_rates
    assert p.wheel_slip[0] > 0.5
    resid = abs(float(redundancy_residual(rates)))
    assert resid > 0.2 * np.mean(np.abs(rates))  # far above the default skid threshold
    q = TractionPlant(V, friction=0.3)
    for _ in range(300):
        q.step(np.full(4, 2.0), T)  # rolling: residual ~ 0
    assert abs(float(redundancy_residual(q.wheel_rates))) < 1e-3 * np.mean(q.wheel_rates)


def test_the_step_must_be_the_period() -> None:
    with pytest.raises(MecanumError, match="dt"):
        TractionPlant(V).step(np.zeros(4), 2e-3)


def _benchmark(plant: dict) -> dict:
    return {"trajectory": {"kind": "benchmark"}, "estimator": {"kind": "oracle"}, "plant": plant}


def test_oracle_tracking_on_the_traction_plant_matches_the_kinematic_plant() -> None:
    kin = simulate(from_dict(_benchmark({"kind": "kinematic"})))
    tr = simulate(from_dict(_benchmark({"kind": "traction", "friction": 1.0})))
    a, b = (r.metrics["tracking_position_rms_m"] for r in (kin, tr))
    assert abs(a - b) < 1e-3
    assert (
        abs(kin.metrics["tracking_position_max_m"] - tr.metrics["tracking_position_max_m"]) < 1e-3
    )
    assert np.max(np.abs(tr.column("slip1"))) > 0.0  # the log shows the measured slip


def test_scenario_checks_the_plant_section() -> None:
    with pytest.raises(ScenarioError) as err:
        from_dict({**_benchmark({"kind": "traction"}), "slip": {"kind": "constant"}})
    assert any(p.startswith("slip:") and "traction" in p for p in err.value.problems)
    with pytest.raises(ScenarioError) as err:
        from_dict(_benchmark({"kind": "wet"}))
    assert any(p.startswith("plant.kind") for p in err.value.problems)
    with pytest.raises(ScenarioError) as err:
        from_dict(_benchmark({"kind": "traction", "friction": -1}))
    assert any(p.startswith("plant.friction") for p in err.value.problems)
