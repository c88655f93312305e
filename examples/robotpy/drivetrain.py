"""The robot's drivetrain as both sides know it: geometry, gearing, sensors.

Shared by ``robot.py`` (what the robot program is configured with) and ``physics.py``
(what the simulated robot is built of). Units: metres, kilograms, seconds, radians.
Wheels are ordered FL, FR, RL, RR (WPILib's ``MecanumDriveKinematics`` order); the body
frame is WPILib's: +x forward, +y left, headings counter-clockwise.
"""

from __future__ import annotations

import dataclasses
import json

from mecanum.params import VehicleParams

WHEEL_RADIUS = 0.0762
"""R_w, m: a 6-inch Mecanum wheel."""

HALF_WHEELBASE = 0.26
"""L, m: from the robot's centre to the front (and rear) axle."""

HALF_TRACK = 0.27
"""l, m: from the robot's centre to the left (and right) wheels' contact points."""

GEARING = 8.45
"""Motor revolutions per wheel revolution (a NEO on a KitBot-style 8.45:1 gearbox)."""

COUNTS_PER_REV = 2048
"""Encoder counts per wheel revolution (a 512-line wheel encoder, 4x decoding)."""

MOTOR_CHANNELS = (0, 1, 2, 3)
"""PWM channels of the FL, FR, RL, RR motor controllers (positive drives the wheel
forward: the right side's reversal is wired in, not inverted in software)."""

ENCODER_CHANNELS = ((0, 1), (2, 3), (4, 5), (6, 7))
"""DIO channel pairs (A, B) of the FL, FR, RL, RR wheel encoders."""

GYRO_CHANNEL = 0
"""Analog input of the gyro."""

MAX_SPEED = 3.0
"""m/s of wheel surface the robot program commands at most (a NEO at 8.45:1 turns a
6-inch wheel at about 5.4 m/s free)."""

VEHICLE = VehicleParams(
    mass=55.0,
    yaw_inertia=5.0,
    wheel_inertia=0.012,
    wheel_radius=WHEEL_RADIUS,
    half_wheelbase=HALF_WHEELBASE,
    half_track=HALF_TRACK,
    viscous_friction=0.01,
    torque_limit=30.0,
    wheel_speed_limit=70.0,
)
"""The simulated robot (55 kg with battery and bumpers; J_w the wheel plus the NEO's
rotor seen through the gearbox; D_theta the gearbox's drag only: the motor's back-EMF is
the motor model's, in ``physics.py``)."""


def vehicle_json() -> str:
    """The vehicle as the project's ``/Mecanum/Vehicle`` log entry holds it (its
    :class:`~mecanum.params.VehicleParams` fields, JSON)."""
    return json.dumps(dataclasses.asdict(VEHICLE), sort_keys=True)
