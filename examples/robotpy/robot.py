#!/usr/bin/env python3
"""A mecanum robot program that keeps its pose estimate when the wheels slip.

Four motor controllers with wheel encoders and a gyro; autonomous drives the routine of
``path.ROUTINE`` (forward, strafe, turn, diagonal, back) with a pose controller on the
estimate of the project's drop-in, ``SlipAwareMecanumDrivePoseEstimator``; WPILib's own
``MecanumDrivePoseEstimator`` runs beside it with the same arguments and the same camera
fixes, for comparison. Every loop both estimates, the wheel positions, the gyro and the
wheel-speed set-points go to the robot's data log (WPILib's ``DataLogManager``), under the
entry names of ``mecanum.logs.entries``, which ``mecanum replay`` and ``mecanum calibrate``
read. Teleop drives field-relative from a joystick on port 0.

Run it in the simulator with ``python -m robotpy sim``; test it with ``python -m robotpy
test`` (see README.md).
"""

from __future__ import annotations

import math
import os

import drivetrain as dt
import path
import wpilib
from camera import Camera
from struct_log import StructEntry
from wpimath import applyDeadband
from wpimath.estimator import MecanumDrivePoseEstimator
from wpimath.geometry import Pose2d, Rotation2d, Translation2d
from wpimath.kinematics import (
    ChassisSpeeds,
    MecanumDriveKinematics,
    MecanumDriveWheelPositions,
)
from wpiutil.log import DoubleArrayLogEntry, DoubleLogEntry, StringLogEntry

from mecanum.logs import entries
from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

STATE_STD_DEVS = (0.1, 0.1, 0.1)
"""WPILib's estimator's trust in the odometry (x m, y m, heading rad): WPILib's defaults.
The drop-in is given ``None`` instead, its own odometry model (which grows with each
wheel's travel and learns the wheels' slip; docs/wpilib.md): given these, it makes
WPILib's corrections and hardly learned the slip on this routine (README.md)."""

FEEDFORWARD_V = 12.0 / 5.36
"""V per m/s of wheel surface: a NEO's free speed at 12 V through the gearbox."""

WHEEL_GAIN = 3.0
"""V per m/s of wheel-speed error (each wheel's own speed loop, on its encoder's rate)."""

LOG_ENV = "MECANUM_ROBOT_LOG"
"""Environment variable naming the .wpilog to write; unset, DataLogManager names it, in
``logs/`` beside this file in simulation, on a USB stick (or /home/lvuser/logs) on a
roboRIO."""

ESTIMATORS = ("SlipAware", "WPILib")
"""Names of the two estimates in the log (``/RealOutputs/Estimates/<name>``)."""


class MecanumRobot(wpilib.TimedRobot):
    def robotInit(self) -> None:
        self.motors = [wpilib.PWMSparkMax(ch) for ch in dt.MOTOR_CHANNELS]
        self.encoders = []
        for a, b in dt.ENCODER_CHANNELS:
            enc = wpilib.Encoder(a, b)
            enc.setDistancePerPulse(2.0 * math.pi * dt.WHEEL_RADIUS / dt.COUNTS_PER_REV)
            self.encoders.append(enc)
        self.gyro = wpilib.AnalogGyro(dt.GYRO_CHANNEL)
        self.camera = Camera()
        self.stick = wpilib.Joystick(0)
        L, l = dt.HALF_WHEELBASE, dt.HALF_TRACK
        self.kinematics = MecanumDriveKinematics(
            Translation2d(L, l), Translation2d(L, -l), Translation2d(-L, l), Translation2d(-L, -l)
        )
        start = Pose2d()
        args = (self.kinematics, self.gyro.getRotation2d(), self.wheel_positions(), start)
        # (1, 1, 1): a placeholder; each fix comes with the camera's own std devs
        self.estimators = {
            "SlipAware": SlipAwareMecanumDrivePoseEstimator(*args, None, (1, 1, 1)),
            "WPILib": MecanumDrivePoseEstimator(*args, STATE_STD_DEVS, (1, 1, 1)),
        }
        self.controller = path.PoseController()
        self.waypoint = len(path.ROUTINE)
        self.command = (0.0, 0.0, 0.0)
        self.wheel_targets = (0.0, 0.0, 0.0, 0.0)
        self._start_log()

    # --- sensors -------------------------------------------------------------------
    def wheel_positions(self) -> MecanumDriveWheelPositions:
        """Distance each wheel's rim has turned, m (FL, FR, RL, RR)."""
        wp = MecanumDriveWheelPositions()
        wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight = (
            e.getDistance() for e in self.encoders
        )
        return wp

    @property
    def estimate(self) -> Pose2d:
        """The pose the robot drives on: the drop-in's."""
        return self.estimators["SlipAware"].getEstimatedPosition()

    # --- every loop ----------------------------------------------------------------
    def robotPeriodic(self) -> None:
        now = wpilib.Timer.getFPGATimestamp()
        us = round(now * 1e6)
        gyro, wheels = self.gyro.getRotation2d(), self.wheel_positions()
        for est in self.estimators.values():
            est.updateWithTime(now, gyro, wheels)
        for fix in self.camera.poll():
            pose = Pose2d(fix.x, fix.y, Rotation2d(fix.heading))
            for est in self.estimators.values():
                est.addVisionMeasurement(pose, fix.capture_s, fix.std_devs)
            self.log_fix_pose.append((fix.x, fix.y, fix.heading), us)
            self.log_fix_capture.append(fix.capture_s, us)
            self.log_fix_std.append(list(fix.std_devs), us)
        self.log_wheels.append(
            (wheels.frontLeft, wheels.frontRight, wheels.rearLeft, wheels.rearRight), us
        )
        self.log_gyro.append((gyro.radians(),), us)
        self.log_commands.append([v / dt.WHEEL_RADIUS for v in self.wheel_targets], us)
        for name, est in self.estimators.items():
            p = est.getEstimatedPosition()
            self.log_estimates[name].append((p.X(), p.Y(), p.rotation().radians()), us)

    # --- modes ---------------------------------------------------------------------
    def autonomousInit(self) -> None:
        self.waypoint = 0
        self.command = (0.0, 0.0, 0.0)

    def autonomousPeriodic(self) -> None:
        p = self.estimate
        pose = (p.X(), p.Y(), p.rotation().radians())
        while self.waypoint < len(path.ROUTINE) and path.reached(
            pose, path.ROUTINE[self.waypoint], self.controller
        ):
            self.waypoint += 1
        target = path.ROUTINE[min(self.waypoint, len(path.ROUTINE) - 1)]
        self.command = path.chassis_command(
            pose, target, self.command, self.getPeriod(), self.controller
        )
        self.drive_field(*self.command)

    def teleopPeriodic(self) -> None:
        axes = (self.stick.getY(), self.stick.getX(), self.stick.getZ())
        x, y, z = (applyDeadband(-v, 0.1) for v in axes)
        self.drive_field(x * dt.MAX_SPEED, y * dt.MAX_SPEED, z * 3.0)

    def disabledInit(self) -> None:
        self.command = (0.0, 0.0, 0.0)
        self.drive_wheels((0.0, 0.0, 0.0, 0.0))
        wpilib.DataLogManager.getLog().flush()

    def disabledPeriodic(self) -> None:
        self.drive_wheels((0.0, 0.0, 0.0, 0.0))

    # --- the drive -----------------------------------------------------------------
    def drive_field(self, vx: float, vy: float, omega: float) -> None:
        """Drive at field-relative speeds (m/s, m/s, rad/s), turned into the robot's frame
        by the estimate's heading."""
        speeds = ChassisSpeeds.fromFieldRelativeSpeeds(vx, vy, omega, self.estimate.rotation())
        wheels = self.kinematics.toWheelSpeeds(speeds)
        wheels.desaturate(dt.MAX_SPEED)
        self.drive_wheels((wheels.frontLeft, wheels.frontRight, wheels.rearLeft, wheels.rearRight))

    def drive_wheels(self, targets) -> None:
        """Each wheel's speed loop: feedforward plus a proportional term on its encoder's
        rate (m/s of wheel surface)."""
        self.wheel_targets = tuple(targets)
        for motor, enc, v in zip(self.motors, self.encoders, targets, strict=True):
            volts = FEEDFORWARD_V * v + WHEEL_GAIN * (v - enc.getRate()) if v else 0.0
            motor.setVoltage(volts)

    # --- the log -------------------------------------------------------------------
    def _start_log(self) -> None:
        where = os.environ.get(LOG_ENV, "")
        if where:
            wpilib.DataLogManager.start(os.path.dirname(where) or ".", os.path.basename(where))
        elif wpilib.RobotBase.isSimulation():
            logs = os.path.join(os.path.dirname(os.path.abspath(__file__)), "logs")
            os.makedirs(logs, exist_ok=True)
            wpilib.DataLogManager.start(logs)
        else:  # a USB stick if there is one, else /home/lvuser/logs
            wpilib.DataLogManager.start()
        log = wpilib.DataLogManager.getLog()
        self.log_wheels = StructEntry(log, entries.WHEEL_POSITIONS, "MecanumDriveWheelPositions")
        self.log_gyro = StructEntry(log, entries.GYRO, "Rotation2d")
        self.log_commands = DoubleArrayLogEntry(log, entries.COMMANDS)
        self.log_fix_pose = StructEntry(log, entries.VISION_POSE, "Pose2d")
        self.log_fix_capture = DoubleLogEntry(log, entries.VISION_CAPTURE)
        self.log_fix_std = DoubleArrayLogEntry(log, entries.VISION_STD_DEVS)
        self.log_estimates = {
            name: StructEntry(log, entries.ESTIMATE_PREFIX + name, "Pose2d") for name in ESTIMATORS
        }
        StringLogEntry(log, entries.VEHICLE).append(dt.vehicle_json())


if __name__ == "__main__":
    wpilib.run(MecanumRobot)
