"""The MuJoCo plant (explicit rollers): the friction limits of the design reference within
25 %, rolling, the closed loop, and a clear error without the extra."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from mecanum.errors import MecanumError
from mecanum.params import VehicleParams
from mecanum.traction import GRAVITY

pytest.importorskip("mujoco")

from mecanum.mujoco_plant import MujocoPlant

V = VehicleParams()
T = 1e-3


def _push(mu: float, torques, n: int = 300) -> MujocoPlant:
    p = MujocoPlant(V, friction=mu)
    for _ in range(n):
        p.step(torques, T)
    return p


def test_full_torque_forward_reaches_the_friction_limit() -> None:
    p = _push(0.3, np.full(4, V.torque_limit))
    ax = p.body_velocity[0] / 0.3
    ratio = ax / (0.3 * GRAVITY / math.sqrt(2.0))
    assert 0.75 < ratio < 1.25, ratio
    assert abs(p.body_velocity[1]) < 0.05 * abs(p.body_velocity[0])


def test_full_torque_spin_reaches_the_yaw_limit() -> None:
    p = _push(0.3, V.torque_limit * np.array([-1.0, 1.0, -1.0, 1.0]))
    alpha = p.body_velocity[2] / 0.3
    ratio = alpha / (0.3 * V.mass * GRAVITY * V.lever / (math.sqrt(2.0) * V.yaw_inertia))
    assert 0.75 < ratio < 1.25, ratio


def test_gentle_torque_rolls_and_the_encoders_start_at_zero() -> None:
    p = MujocoPlant(V, friction=1.0)
    np.testing.assert_allclose(p.wheel_angles, 0.0, atol=1e-12)
    for _ in range(1500):
        p.step(np.full(4, 5.0), T)
    # capsule rollers make a slightly bumpy rim whose mean rolling radius is about 2 % above
    # R_w (measured slip -2.1 %): a geometric scale, not a loss of grip
    assert np.all(p.wheel_slip < 0.0) and np.max(np.abs(p.wheel_slip)) < 0.03
    assert p.pose[0] == pytest.approx(V.wheel_radius * np.mean(p.wheel_angles), rel=0.03)


def test_the_closed_loop_runs_on_the_mujoco_plant() -> None:
    from mecanum.scenario import from_dict
    from mecanum.sim import simulate

    r = simulate(
        from_dict(
            {
                "timing": {"duration": 8.0},
                "trajectory": {"kind": "step", "target": [1.0, 0.0, 0.0]},
                "estimator": {"kind": "oracle"},
                "plant": {"kind": "mujoco"},
            }
        )
    )
    assert r.metrics["tracking_position_final_m"] < 0.01
    assert np.all(np.isfinite(r.log))


def test_without_the_extra_the_error_names_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MecanumError, match=r"mecanum\[mujoco\]"):
        MujocoPlant(V)


def test_a_torque_too_small_to_roll_over_the_rollers_is_a_warning() -> None:
    """A 2 t vehicle with 40 N·m drives: the MuJoCo wheel never turned (the capsule rim is
    a polygon; measured: stays with 55 N·m, drives with 60). The start torque by hand:
    0.75 x 2000 x 9.81 / 4 N x 0.06 m x sin(15 deg) = 57.1 N·m; 40 N·m warns, 100 does not,
    and the default vehicle (2.86 N·m against 40) does not."""
    import warnings

    from mecanum.errors import MecanumWarning
    from mecanum.mujoco_plant import start_torque

    heavy = VehicleParams(mass=2000.0, yaw_inertia=400.0, wheel_inertia=0.5)
    by_hand = 0.75 * 2000.0 * GRAVITY / 4.0 * 0.06 * math.sin(math.pi / 12.0)
    assert start_torque(heavy) == pytest.approx(by_hand, rel=1e-12)
    assert by_hand == pytest.approx(57.1, abs=0.05)
    with pytest.warns(MecanumWarning, match=r"^vehicle\.torque_limit: 40 N·m is within 25 %"):
        MujocoPlant(heavy)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MujocoPlant(
            VehicleParams(mass=2000.0, yaw_inertia=400.0, wheel_inertia=0.5, torque_limit=100.0)
        )
        MujocoPlant(V)
