"""The simulated robot for robotpy's simulator (pyfrc's ``PhysicsEngine`` interface).

Every robot loop (``update_sim``) the motor controllers' outputs become voltages on four
NEO motors (WPILib's ``DCMotor`` model: current from the voltage and the back-EMF of the
wheel's own rate through the gearbox, torque from the current, times the gearing), whose
wheel torques drive the project's traction plant (``mecanum.traction.TractionPlant``: a
rigid chassis on four Mecanum wheels; a wheel slips, or spins, when its torque asks more
than the floor's friction holds) in 1 ms steps. The plant's wheel angles go to the
encoders (quantised to the encoders' counts, ``mecanum.sensors.Encoders``), its heading to
the gyro, and the project's vision model (``mecanum.params.VisionParams``,
``mecanum.sensors.plan_fixes``: seeded Gaussian noise, a fixed latency) makes the camera's
pose fixes, handed to the robot program's ``Camera`` when they arrive.

Time: the robot program reads its sensors at loop time t, sets its motors, and then this
engine runs; so the voltages set at t drive the plant over [t, t + T] (T the loop
period) and the sensors it leaves are the plant's at t + T, when the program next reads
them. The true pose and slip are logged (``/Sim/TruePose``, ``/Sim/TrueSlip``) at that
time, the robot's own entries at its loop time: the same clock. The logged slip of wheel
i is what its odometry sees, 1 - (1 - s_plant)·(1 - s_i): the traction plant's measured
slip (0 while the wheel is nearly still) combined with :data:`WHEEL_SLIP`.

Environment (read when the simulation starts): ``MECANUM_SIM_SEED`` (default 0) seeds the
camera's noise; ``MECANUM_SIM_FRICTION`` (default :data:`FLOOR_FRICTION`) is the floor's
friction coefficient.
"""

from __future__ import annotations

import math
import os

import drivetrain as dt
import numpy as np
import wpilib
import wpilib.simulation as sim
from camera import Fix
from struct_log import StructEntry
from wpimath.geometry import Rotation2d
from wpimath.system.plant import DCMotor
from wpiutil.log import DoubleArrayLogEntry

from mecanum.logs import entries
from mecanum.params import EncoderParams, VisionParams
from mecanum.sensors import Encoders, plan_fixes
from mecanum.traction import TractionPlant

PLANT_PERIOD_S = 0.001
"""The traction plant's step, s (its own sub-steps are chosen for it)."""

FLOOR_FRICTION = 0.9
"""mu between rollers and floor (carpet): the wheels hold mu·g/√2 = 6.2 m/s² of
acceleration; a wheel spins only where the pose controller's 3 m/s² and a turn at once ask
more of it than its share."""

CAMERA = VisionParams(period=0.2, latency=0.05, noise_xy=0.03, noise_heading=0.02, seed=0)
"""The camera: a fix every 0.2 s, 50 ms late, 3 cm and 0.02 rad of noise (seed replaced
by ``MECANUM_SIM_SEED``)."""

WHEEL_SLIP = (0.08, 0.03, 0.10, 0.05)
"""Each wheel's steady slip s_i (FL, FR, RL, RR): the wheel's contact travels (1 - s_i) of
what its encoder counts (worn or unevenly compressed rollers on carpet: the robot
program's distance per pulse assumes the nominal 6-inch wheel). The plant's wheels roll on
one radius; the slip is applied where the odometry sees it, at the encoders (each reads
1 / (1 - s_i) of its wheel's turn), as the kinematic plant's constant slip; the traction
plant adds the spin its friction allows on top."""

CAMERA_HALF_FOV = math.radians(40.0)
"""The camera looks forward; the field's tags are on the wall ahead of the start pose
(field +x): it makes a fix only while the robot's heading is within this of 0 (turned
away, as on the routine's diagonal, it sees no tag)."""

CAMERA_HORIZON_S = 400.0
"""Seconds of fixes drawn ahead (a match is 150 s)."""


class PhysicsEngine:
    """pyfrc's physics interface: constructed once the robot program's ``robotInit`` ran,
    ``update_sim(now, tm_diff)`` after every loop."""

    def __init__(self, physics_controller, robot) -> None:
        self.physics_controller = physics_controller
        self.robot = robot
        seed = int(os.environ.get("MECANUM_SIM_SEED", "0"))
        friction = float(os.environ.get("MECANUM_SIM_FRICTION", str(FLOOR_FRICTION)))
        self.plant = TractionPlant(dt.VEHICLE, friction=friction, period_s=PLANT_PERIOD_S)
        self.motor = DCMotor.NEO(1)
        self.pwms = [sim.PWMSim(ch) for ch in dt.MOTOR_CHANNELS]
        self.encoders = [sim.EncoderSim.createForChannel(a) for a, _ in dt.ENCODER_CHANNELS]
        self.gyro = sim.AnalogGyroSim(dt.GYRO_CHANNEL)
        rng = np.random.default_rng([seed, 1])
        self.encoder_model = Encoders(EncoderParams(counts_per_rev=dt.COUNTS_PER_REV), rng)
        camera = VisionParams(**{**CAMERA.__dict__, "seed": seed})
        self.camera = camera
        self.fixes = plan_fixes(camera, CAMERA_HORIZON_S)
        self.next_fix = 0
        self.in_flight: list[tuple[float, Fix]] = []
        # the sensors now show the plant at this time (its start)
        self.t0 = wpilib.Timer.getFPGATimestamp() + robot.getPeriod()
        self.t = self.t0
        log = wpilib.DataLogManager.getLog()
        self.log_pose = StructEntry(log, entries.TRUE_POSE, "Pose2d")
        self.log_slip = DoubleArrayLogEntry(log, entries.TRUE_SLIP)
        self._publish()

    def update_sim(self, now: float, tm_diff: float) -> None:
        battery = wpilib.RobotController.getBatteryVoltage()
        volts = [max(-1.0, min(1.0, p.getSpeed())) * battery for p in self.pwms]
        end = now + self.robot.getPeriod()
        steps = max(0, round((end - self.t) / PLANT_PERIOD_S))
        g = dt.GEARING
        for _ in range(steps):
            rates = self.plant.wheel_rates
            torques = [
                g * self.motor.torque(self.motor.current(g * w, v))
                for w, v in zip(rates, volts, strict=True)
            ]
            self.plant.step(torques, PLANT_PERIOD_S)
            self.t += PLANT_PERIOD_S
            self._capture()
        self._deliver()
        self._publish()

    def _capture(self) -> None:
        """Take the fixes whose capture time the plant has reached."""
        plan = self.fixes
        while (
            self.next_fix < plan.capture_times.shape[0]
            and self.t0 + plan.capture_times[self.next_fix] <= self.t + 1e-9
        ):
            k = self.next_fix
            self.next_fix += 1
            if not plan.arrives[k]:
                continue
            if abs(math.remainder(self.plant.pose[2], 2.0 * math.pi)) > CAMERA_HALF_FOV:
                continue
            x, y, th = self.plant.pose + plan.offset[k]
            std = (self.camera.noise_xy, self.camera.noise_xy, self.camera.noise_heading)
            fix = Fix(self.t, float(x), float(y), float(th), std)
            self.in_flight.append((self.t + self.camera.latency, fix))

    def _deliver(self) -> None:
        """Hand the robot program the fixes that have arrived by the time it next runs."""
        while self.in_flight and self.in_flight[0][0] <= self.t + 1e-9:
            self.robot.camera.deliver(self.in_flight.pop(0)[1])

    def _publish(self) -> None:
        """Sensors, field widget and log from the plant's state at ``self.t``."""
        over_read = 1.0 / (1.0 - np.array(WHEEL_SLIP))
        measured = self.encoder_model.measure(self.plant.wheel_angles * over_read)
        rates = self.plant.wheel_rates * over_read
        for enc, angle, rate in zip(self.encoders, measured, rates, strict=True):
            enc.setDistance(angle * dt.WHEEL_RADIUS)
            enc.setRate(rate * dt.WHEEL_RADIUS)
        x, y, th = self.plant.pose
        self.gyro.setAngle(-math.degrees(th))  # WPILib gyros read clockwise positive
        self.physics_controller.field.setRobotPose(x, y, Rotation2d(th))
        us = round(self.t * 1e6)
        self.log_pose.append((x, y, th), us)
        # what the odometry sees: contact travel / counted travel = (1 - s_plant)·(1 - s_i)
        slip = 1.0 - (1.0 - self.plant.wheel_slip) * (1.0 - np.array(WHEEL_SLIP))
        self.log_slip.append([float(s) for s in slip], us)
