"""Cross-check of mecanum.kinematics against WPILib's MecanumDriveKinematics (robotpy)."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum.kinematics import forward, inverse
from mecanum.params import VehicleParams

wpimath = pytest.importorskip("wpimath")
from wpimath.geometry import Translation2d  # noqa: E402
from wpimath.kinematics import (  # noqa: E402
    ChassisSpeeds,
    MecanumDriveKinematics,
    MecanumDriveWheelSpeeds,
)

VEHICLES = [
    VehicleParams(),
    VehicleParams(half_wheelbase=0.42, half_track=0.17, wheel_radius=0.076),
]

TWISTS = [
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (1.0, 1.0, 0.0),
    (-0.4, 0.25, -0.8),
    (0.3, -0.7, 2.0),
]


def wpilib_kinematics(p: VehicleParams) -> MecanumDriveKinematics:
    big_l, small_l = p.half_wheelbase, p.half_track
    return MecanumDriveKinematics(
        Translation2d(big_l, small_l),  # front-left
        Translation2d(big_l, -small_l),  # front-right
        Translation2d(-big_l, small_l),  # rear-left
        Translation2d(-big_l, -small_l),  # rear-right
    )


def test_wpilib_pure_spin_reference_value() -> None:
    ws = wpilib_kinematics(VehicleParams()).toWheelSpeeds(ChassisSpeeds(0.0, 0.0, 1.0))
    got = [ws.frontLeft, ws.frontRight, ws.rearLeft, ws.rearRight]
    np.testing.assert_allclose(got, [-0.55, 0.55, -0.55, 0.55], rtol=0, atol=1e-12)


@pytest.mark.parametrize("p", VEHICLES)
@pytest.mark.parametrize("twist", TWISTS)
def test_inverse_matches_wpilib(p: VehicleParams, twist: tuple[float, float, float]) -> None:
    ws = wpilib_kinematics(p).toWheelSpeeds(ChassisSpeeds(*twist))
    theirs = np.array([ws.frontLeft, ws.frontRight, ws.rearLeft, ws.rearRight])  # m/s
    ours = p.wheel_radius * inverse(p, twist)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


@pytest.mark.parametrize("p", VEHICLES)
@pytest.mark.parametrize(
    "wheels",
    [
        (1.0, 1.0, 1.0, 1.0),
        (-1.0, 1.0, 1.0, -1.0),
        (0.5, -0.2, 0.9, 1.3),
        (1.0, 1.0, -1.0, -1.0),  # null direction: no motion
        (-2.0, 0.3, 0.0, 0.7),
    ],
)
def test_forward_matches_wpilib(p: VehicleParams, wheels: tuple[float, ...]) -> None:
    cs = wpilib_kinematics(p).toChassisSpeeds(MecanumDriveWheelSpeeds(*wheels))  # m/s in
    theirs = np.array([cs.vx, cs.vy, cs.omega])
    ours = forward(p, np.array(wheels) / p.wheel_radius)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
