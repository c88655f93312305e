"""Entry names of the ``.wpilog`` files the project writes and, by default, reads.

Inputs (what a robot logs) follow AdvantageKit's layout of one subsystem per prefix
(``/Drive/...``, ``/Vision/...``); what only a simulator knows is under ``/Sim/...``; outputs
(every estimator's pose) under ``/RealOutputs/...`` as AdvantageKit logs them. Struct entries
(``Pose2d``, ``Rotation2d``, ``MecanumDriveWheelPositions``) are written as WPILib writes them,
so AdvantageScope shows them. A mapping file (``mecanum replay --map``) points the reader at
other names.
"""

from __future__ import annotations

WHEEL_POSITIONS = "/Drive/WheelPositions"
"""struct:MecanumDriveWheelPositions, m: distance each wheel's rim has turned (R_w x angle,
FL, FR, RL, RR), as WPILib's ``MecanumDriveWheelPositions`` (a ``double[4]`` is read too).
Every record is one odometry sample."""

GYRO = "/Drive/Gyro"
"""struct:Rotation2d: the gyro's heading (counter-clockwise positive)."""

COMMANDS = "/Drive/WheelCommands"
"""double[4], rad/s: the four wheel-rate set-points the position loop commanded (FL, FR, RL,
RR)."""

VISION_POSE = "/Vision/Pose"
"""struct:Pose2d: one vision fix, logged when it arrived."""

VISION_CAPTURE = "/Vision/CaptureTimestamp"
"""double, s: when the fix logged beside it (same timestamp) was captured, on the log's
clock (what ``addVisionMeasurement`` takes)."""

VISION_STD_DEVS = "/Vision/StdDevs"
"""double[3] (m, m, rad): the standard deviations the fix was reported with."""

TRUE_POSE = "/Sim/TruePose"
"""struct:Pose2d: the true pose (only a simulator knows it)."""

TRUE_SLIP = "/Sim/TrueSlip"
"""double[4], 1: the true slip rate s of each wheel (only a simulator knows it)."""

VEHICLE = "/Mecanum/Vehicle"
"""json (a string entry of type ``json``, as WPILib types JSON; ``string`` is read too): the
vehicle's geometry, ``{"wheel_radius": m, "half_wheelbase": m, "half_track": m, ...}`` (the
:class:`~mecanum.params.VehicleParams` fields), written once."""

ESTIMATE_PREFIX = "/RealOutputs/Estimates/"
"""struct:Pose2d per estimator: ``/RealOutputs/Estimates/<estimator name>``."""

INPUTS = {
    "wheel_positions": WHEEL_POSITIONS,
    "gyro": GYRO,
    "commands": COMMANDS,
    "vision_pose": VISION_POSE,
    "vision_capture": VISION_CAPTURE,
    "vision_std_devs": VISION_STD_DEVS,
    "true_pose": TRUE_POSE,
    "true_slip": TRUE_SLIP,
    "vehicle": VEHICLE,
}
"""The reader's inputs by key (the keys of a mapping file's ``[entries]`` table) and their
default entry names."""
