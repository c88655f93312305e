"""The floor's slip field on the kinematic plant: body-frame lateral and yaw losses, reverse
slip, patches; and their scenario keys. Expected values are derived by hand from the
kinematics (J^+ of the design reference, wheel positions (±L, ±l))."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mecanum import slip
from mecanum.errors import MecanumError
from mecanum.params import VehicleParams
from mecanum.plant import KinematicSlipPlant
from mecanum.scenario import ScenarioError, from_dict

P = VehicleParams()
R, L, LW = P.wheel_radius, P.half_wheelbase, P.half_track
T = 1e-3


def _held(profile, rates, n, pose0=(0.0, 0.0, 0.0)):
    """Pose after n steps with the wheel rates held constant (torques balancing damping
    and inertia are irrelevant: the test drives the plant's state directly)."""
    plant = KinematicSlipPlant(P, profile, T, initial_pose=pose0)
    # replace the ZOH matrices by a constant-rate model: theta += T·theta_dot, rates kept
    cfg = plant._plant.cfg[0]
    ad = np.eye(8)
    ad[:4, 4:] = T * np.eye(4)
    cfg["ad"] = ad
    cfg["bd"] = 0.0
    plant._q[4:] = rates
    slips, starts = [], []
    for _ in range(n):
        starts.append(plant.pose)
        plant.step(np.zeros(4), T)
        slips.append(plant.slip)
    _held.starts = np.array(starts)  # the pose at the start of each step
    return plant.pose, np.array(slips)


def test_lateral_loss_scales_only_the_sideways_travel() -> None:
    w, n = 5.0, 1000
    strafe = w * np.array([-1.0, 1.0, 1.0, -1.0])  # v_y = R·w (J rows FL [1, -1, -(L+l)])
    field = replace(slip.none(), lateral=0.1)
    pose, _ = _held(field, strafe, n)
    assert pose[1] == pytest.approx(0.9 * R * w * n * T, rel=1e-12)
    assert abs(pose[0]) < 1e-12 and abs(pose[2]) < 1e-12
    pose, _ = _held(field, np.full(4, w), n)  # forward: unaffected
    assert pose[0] == pytest.approx(R * w * n * T, rel=1e-12)


def test_yaw_loss_scales_the_turn() -> None:
    w, n = 4.0, 1500
    spin = w * np.array([-1.0, 1.0, -1.0, 1.0])  # omega = R·w/(L + l)
    pose, _ = _held(replace(slip.constant((0.05,) * 4), yaw=0.2), spin, n)
    assert pose[2] == pytest.approx(0.8 * 0.95 * R * w / (L + LW) * n * T, rel=1e-12)


def test_reverse_slip_applies_only_while_turning_backwards() -> None:
    w, n = 6.0, 800
    field = replace(slip.constant((0.02,) * 4), reverse=(0.1, 0.1, 0.1, 0.1))
    pose, s = _held(field, np.full(4, -w), n)
    assert pose[0] == pytest.approx(-(1 - 0.1) * R * w * n * T, rel=1e-12)
    np.testing.assert_array_equal(s[-1], 0.1)
    pose, s = _held(field, np.full(4, w), n)
    assert pose[0] == pytest.approx((1 - 0.02) * R * w * n * T, rel=1e-12)
    np.testing.assert_array_equal(s[-1], 0.02)


def test_a_box_patch_slips_only_its_wheel_while_the_wheel_is_on_it() -> None:
    w, n = 5.0, 1600  # 0.8 m forward at 0.5 m/s
    patch = slip.Patch(slip=0.3, box=(0.5, -1.0, 0.8, 1.0), wheels=(1,))
    pose, s = _held(replace(slip.none(), patches=(patch,)), np.full(4, w), n)
    p = _held.starts
    # wheel 1 (FL) contact in the world: pose + Rot(theta)·(L, l)
    wx = p[:, 0] + np.cos(p[:, 2]) * L - np.sin(p[:, 2]) * LW
    wy = p[:, 1] + np.sin(p[:, 2]) * L + np.cos(p[:, 2]) * LW
    inside = (wx >= 0.5) & (wx <= 0.8) & (wy >= -1.0) & (wy <= 1.0)
    assert 100 < inside.sum() < n - 100  # it drove onto the patch and off again
    np.testing.assert_array_equal(s[:, 0], np.where(inside, 0.3, 0.0))
    assert not s[:, 1:].any()  # the other wheels never slip
    # the patch cost travel; the slower front-left wheel turns it left (counter-clockwise)
    assert pose[0] < R * w * n * T and pose[2] > 0.0


def test_a_circular_patch_uses_the_rotated_contact_point() -> None:
    # heading +90 deg: wheel 1 (FL at (L, l)) is at world (x - l, y + L)
    field = replace(slip.none(), patches=(slip.Patch(slip=0.5, center=(-LW, L), radius=0.05),))
    _, s = _held(field, np.zeros(4), 3, pose0=(0.0, 0.0, np.pi / 2))
    np.testing.assert_array_equal(s[-1], [0.5, 0.0, 0.0, 0.0])


def _scenario(slip_table: dict) -> dict:
    return {"trajectory": {"kind": "step", "target": [1.0, 0.0, 0.0]}, "slip": slip_table}


def test_scenario_reads_the_field() -> None:
    sc = from_dict(
        _scenario(
            {
                "kind": "constant",
                "values": [0.02] * 4,
                "lateral": 0.1,
                "yaw": 0.05,
                "reverse": [0.1, 0.2, 0.3, 0.4],
                "patch": [{"box": [1.0, -5.0, 1.5, 5.0], "wheels": [1, 3], "slip": 0.3}],
            }
        )
    )
    assert sc.slip.body_scale == (1.0, 0.9, 0.95)
    np.testing.assert_array_equal(sc.slip.reverse, [0.1, 0.2, 0.3, 0.4])
    assert sc.slip.patches[0].wheels == (1, 3)
    np.testing.assert_array_equal(sc.slip.at(0.0), [0.02] * 4)


@pytest.mark.parametrize(
    ("table", "where"),
    [
        ({"lateral": 1.5}, "slip.lateral"),
        ({"reverse": [0.1, 0.1]}, "slip.reverse"),
        ({"patch": [{"box": [1.0, 0.0, 0.5, 1.0], "slip": 0.2}]}, "slip.patch[0].box"),
        ({"patch": [{"center": [0.0, 0.0], "slip": 0.2}]}, "slip.patch[0].radius"),
        ({"patch": [{"box": [0, 0, 1, 1], "slip": 0.2, "wheels": [5]}]}, "slip.patch[0].wheels"),
        ({"patch": [{"box": [0, 0, 1, 1], "slip": 0.2, "size": 3}]}, "slip.patch[0].size"),
        ({"patch": [{"box": [0, 0, 1, 1]}]}, "slip.patch[0].slip"),
    ],
)
def test_scenario_refuses_a_bad_field_naming_it(table: dict, where: str) -> None:
    with pytest.raises(ScenarioError) as err:
        from_dict(_scenario({"kind": "none", **table}))
    assert any(p.startswith(where) for p in err.value.problems), err.value.problems


def test_patch_needs_one_shape() -> None:
    with pytest.raises(MecanumError, match="either box or center"):
        slip.Patch(slip=0.1)
    with pytest.raises(MecanumError, match="either box or center"):
        slip.Patch(slip=0.1, box=(0, 0, 1, 1), center=(0, 0), radius=1.0)


def test_a_negative_random_slip_seed_is_refused_naming_the_field() -> None:
    """Found by the scenario fuzzer (case 9592 of seed 11): numpy's ValueError escaped."""
    import pytest

    from mecanum.scenario import ScenarioError, from_dict

    with pytest.raises(ScenarioError, match=r"slip\.seed: expected an integer >= 0"):
        from_dict(
            {
                "trajectory": {"kind": "benchmark"},
                "slip": {
                    "kind": "random",
                    "mean": [0.05] * 4,
                    "sigma": [0.01] * 4,
                    "time_constant": 5.0,
                    "seed": -3,
                },
            }
        )
