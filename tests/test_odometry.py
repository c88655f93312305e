"""Tests of mecanum.estimation.odometry: SE(2) odometry, kappa, the time-stamped history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum import slip
from mecanum.errors import MecanumError
from mecanum.estimation.odometry import Odometry
from mecanum.estimation.ring import (
    TIME_TOLERANCE_S,
    new_ring,
    ring_at_or_before,
    ring_capacity,
    ring_interpolate,
    ring_push,
    ring_slot,
)
from mecanum.params import VehicleParams
from mecanum.plant import KinematicSlipPlant

P = VehicleParams()
T = 1e-3


def torques(t: float) -> np.ndarray:
    """A wandering torque pattern: forward, strafe and turn all mixed."""
    return np.array(
        [
            2.0 + 1.5 * math.sin(1.3 * t),
            3.0 + 2.5 * math.cos(0.7 * t),
            1.0 - math.sin(2.1 * t),
            3.0 + math.cos(1.1 * t),
        ]
    )


def drive(profile: slip.SlipProfile, kappa, seconds: float = 3.0):
    plant = KinematicSlipPlant(P, profile, T, initial_pose=(0.5, -0.3, 0.2))
    odo = Odometry(P, kappa=kappa, initial_pose=(0.5, -0.3, 0.2), history_s=seconds + 1.0)
    for k in range(round(seconds / T)):
        plant.step(torques(plant.time), T)
        odo.update((k + 1) * T, plant.wheel_angles)
    return plant, odo


def test_odometry_reproduces_slip_free_plant() -> None:
    plant, odo = drive(slip.none(), (1.0, 1.0, 1.0, 1.0))
    pose = plant.pose
    # the motion is really curved and really moves
    assert abs(pose[2] - 0.2) > 0.3 and np.hypot(pose[0] - 0.5, pose[1] + 0.3) > 0.2
    np.testing.assert_allclose(odo.pose, pose, rtol=0, atol=1e-9)


def test_odometry_with_matching_kappa_reproduces_slipping_plant() -> None:
    s = np.array([0.05, 0.08, 0.03, 0.06])
    plant, odo = drive(slip.constant(s), 1.0 - s)
    np.testing.assert_allclose(odo.pose, plant.pose, rtol=0, atol=1e-9)
    # and the unit-kappa odometry does not
    _, odo1 = drive(slip.constant(s), (1.0, 1.0, 1.0, 1.0))
    assert np.max(np.abs(odo1.pose[:2] - plant.pose[:2])) > 1e-3


@pytest.mark.parametrize("kappa", [1.0, 0.9, 1.1])
def test_kappa_scales_straight_displacement(kappa: float) -> None:
    odo = Odometry(P, kappa=(kappa,) * 4)
    pose = odo.update(1e-3, [10.0, 10.0, 10.0, 10.0])
    np.testing.assert_allclose(pose, [kappa * P.wheel_radius * 10.0, 0.0, 0.0], atol=1e-15)


def test_kappa_scales_spin() -> None:
    odo = Odometry(P, kappa=(0.8,) * 4)
    pose = odo.update(1e-3, [-1.0, 1.0, -1.0, 1.0])
    assert pose[2] == pytest.approx(0.8 * P.wheel_radius / P.lever, abs=1e-15)
    assert abs(pose[0]) < 1e-15 and abs(pose[1]) < 1e-15


def test_odometry_uses_increments_from_initial_angles() -> None:
    odo = Odometry(P, initial_angles=(5.0, 5.0, 5.0, 5.0), initial_pose=(1.0, 1.0, math.pi / 2))
    pose = odo.update(1e-3, [6.0, 6.0, 6.0, 6.0])
    np.testing.assert_allclose(pose, [1.0, 1.0 + P.wheel_radius, math.pi / 2], atol=1e-15)
    # a null-space (fighting) increment does not move it
    pose = odo.update(2e-3, [7.0, 7.0, 5.0, 5.0])
    np.testing.assert_allclose(pose, [1.0, 1.0 + P.wheel_radius, math.pi / 2], atol=1e-15)


def test_update_returns_copy_and_rejects_bad_input() -> None:
    odo = Odometry(P)
    pose = odo.update(1e-3, [1.0, 1.0, 1.0, 1.0])
    pose[0] = 99.0
    assert odo.pose[0] != 99.0
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.update(1e-3, [2.0, 2.0, 2.0, 2.0])  # not after the previous sample
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.update(0.5e-3, [2.0, 2.0, 2.0, 2.0])
    with pytest.raises(MecanumError, match=r"^wheel_angles:"):
        odo.update(2e-3, [2.0, 2.0, 2.0])
    with pytest.raises(MecanumError, match=r"^kappa:"):
        Odometry(P, kappa=(1.0, 1.0))
    with pytest.raises(MecanumError, match=r"^history_s:"):
        Odometry(P, history_s=0.0)


def test_first_update_before_history_start_is_rejected() -> None:
    odo = Odometry(P)
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.update(-1.0, [1.0, 1.0, 1.0, 1.0])


# ----------------------------------------------------------------------------- history


def test_pose_at_interpolates_between_samples() -> None:
    odo = Odometry(P)
    odo.update(1.0, [10.0, 10.0, 10.0, 10.0])  # x = 1.0 m
    odo.update(2.0, [30.0, 30.0, 30.0, 30.0])  # x = 3.0 m
    np.testing.assert_allclose(odo.pose_at(0.0), [0.0, 0.0, 0.0], atol=0)
    np.testing.assert_allclose(odo.pose_at(0.25), [0.25, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(odo.pose_at(1.0), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(odo.pose_at(1.5), [2.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(odo.pose_at(2.0), [3.0, 0.0, 0.0], atol=1e-15)
    for t in (-1e-9, 2.0 + 1e-9, 10.0):
        with pytest.raises(MecanumError, match=r"^t:.*outside the odometry history"):
            odo.pose_at(t)
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.pose_at(math.nan)


def test_pose_at_after_ring_wraps() -> None:
    odo = Odometry(P, history_s=0.01, sample_period_s=1e-3)
    assert ring_capacity(0.01, 1e-3) == 16  # floor of 16 entries
    for k in range(1, 41):
        odo.update(k * 1e-3, [k * 0.1] * 4)  # x = R * 0.1 k
    # 41 samples pushed (t = 0 .. 40 ms), the last 16 kept: t = 25 .. 40 ms
    x = lambda k: P.wheel_radius * 0.1 * k  # noqa: E731
    assert odo.pose_at(25e-3)[0] == pytest.approx(x(25), abs=1e-15)
    assert odo.pose_at(40e-3)[0] == pytest.approx(x(40), abs=1e-15)
    assert odo.pose_at(30.5e-3)[0] == pytest.approx(x(30.5), abs=1e-14)
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.pose_at(24.9e-3)
    with pytest.raises(MecanumError, match=r"^t:"):
        odo.pose_at(0.0)


def test_pose_at_along_plant_motion() -> None:
    plant = KinematicSlipPlant(P, slip.none(), T)
    odo = Odometry(P, history_s=2.0)
    poses = [plant.pose]
    for k in range(1000):
        plant.step(torques(plant.time), T)
        odo.update((k + 1) * T, plant.wheel_angles)
        poses.append(plant.pose)
    for k in (0, 1, 250, 999, 1000):
        np.testing.assert_allclose(odo.pose_at(k * T), poses[k], atol=1e-12)
    mid = odo.pose_at(500.5 * T)
    np.testing.assert_allclose(mid, 0.5 * (poses[500] + poses[501]), atol=1e-12)


def test_ring_capacity() -> None:
    assert ring_capacity(2.0, 1e-3) == 2002
    assert ring_capacity(1e-3, 1e-3) == 16
    assert ring_capacity(0.1, 1e-3) == 102


def test_ring_interpolate_codes() -> None:
    ring = new_ring(4, 2)
    out = np.full(2, np.nan)
    assert ring_interpolate(ring, 0.0, out) == -2  # empty buffer
    for t, row in [(1.0, (10.0, -1.0)), (2.0, (20.0, -2.0)), (4.0, (40.0, -4.0))]:
        ring_push(ring, t, np.array(row))
    assert list(ring.idx) == [3, 3]
    assert ring_interpolate(ring, 0.5, out) == -1  # older than the oldest
    np.testing.assert_array_equal(out, [10.0, -1.0])  # ... and out is the oldest row
    assert ring_interpolate(ring, 5.0, out) == 1  # newer than the newest
    np.testing.assert_array_equal(out, [40.0, -4.0])  # ... and out is the newest row
    assert ring_interpolate(ring, 1.0, out) == 0  # exactly the oldest
    np.testing.assert_array_equal(out, [10.0, -1.0])
    assert ring_interpolate(ring, 4.0, out) == 0  # exactly the newest
    np.testing.assert_array_equal(out, [40.0, -4.0])
    assert ring_interpolate(ring, 3.0, out) == 0
    np.testing.assert_allclose(out, [30.0, -3.0], atol=1e-15)
    assert ring_interpolate(ring, 2.0, out) == 0
    np.testing.assert_allclose(out, [20.0, -2.0], atol=1e-15)
    # wrap: two more pushes fill the ring and overwrite t = 1 (kept: t = 2, 4, 5, 7)
    ring_push(ring, 5.0, np.array([50.0, -5.0]))
    ring_push(ring, 7.0, np.array([70.0, -7.0]))
    assert list(ring.idx) == [1, 4]
    assert ring_interpolate(ring, 1.5, out) == -1
    np.testing.assert_array_equal(out, [20.0, -2.0])  # oldest kept is t = 2
    assert ring_interpolate(ring, 3.0, out) == 0
    np.testing.assert_allclose(out, [30.0, -3.0], atol=1e-15)
    assert ring_interpolate(ring, 6.0, out) == 0
    np.testing.assert_allclose(out, [60.0, -6.0], atol=1e-15)
    assert ring_interpolate(ring, 4.5, out) == 0
    np.testing.assert_allclose(out, [45.0, -4.5], atol=1e-15)
    assert ring_interpolate(ring, 8.0, out) == 1
    np.testing.assert_array_equal(out, [70.0, -7.0])


def test_ring_at_or_before_matches_brute_force() -> None:
    """The newest row at or before t (clock round-off tolerated), against a linear search of
    the rows pushed, before and after the ring wraps."""
    rng = np.random.default_rng(7)
    ring = new_ring(8, 1)
    assert ring_at_or_before(ring, 0.0) == -1  # empty
    times = np.cumsum(rng.uniform(0.1, 1.0, 13))
    for n, t_new in enumerate(times, start=1):
        ring_push(ring, t_new, np.array([10.0 * t_new]))
        kept = times[max(0, n - 8) : n]
        queries = np.concatenate(
            [
                rng.uniform(kept[0] - 1.0, kept[-1] + 1.0, 20),
                kept,  # exactly a stored time
                kept - 0.5 * TIME_TOLERANCE_S,  # round-off below a stored time: that row
                kept - 1e3 * TIME_TOLERANCE_S,  # really before it: the row before
            ]
        )
        for t in queries:
            want = -1
            for m, tm in enumerate(kept):
                if tm <= t + TIME_TOLERANCE_S:
                    want = m
            got = ring_at_or_before(ring, t)
            assert got == want, (n, t, got, want)
            if got >= 0:
                assert ring.v[ring_slot(ring, got), 0] == 10.0 * kept[got]
