"""A drop-in for robotpy users: WPILib's ``MecanumDrivePoseEstimator`` API, backed by the
project's Kalman filter with per-wheel slip states.

``pip install 'mecanum[wpilib]'``::

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator
    est = SlipAwareMecanumDrivePoseEstimator(kinematics, gyro_angle, wheel_positions, pose)
    est.updateWithTime(now, gyro_angle, wheel_positions)       # every loop
    est.addVisionMeasurement(camera_pose, capture_timestamp)   # when a fix arrives
    est.getEstimatedPosition()

The same method names, argument types (``MecanumDriveKinematics``, ``Rotation2d``,
``MecanumDriveWheelPositions``, ``Pose2d``) and units (metres, seconds) as WPILib's. What
differs inside: the filter learns each wheel's effective-radius factor kappa (so a slipping
wheel stops corrupting the odometry after a few fixes), a fix is compared with the state *at
its own timestamp* and the stored wheel increments are replayed, a fix inconsistent with the
predicted uncertainty is refused (counted in ``counters``), and the gyro is a heading
measurement of standard deviation ``gyro_std`` rad (WPILib trusts it completely).

The geometry: the filter uses the kinematics' wheel positions (|x| and |y| of the front-left
module: the usual symmetric Mecanum layout, as WPILib's default robots; an asymmetric layout
is refused) and works in wheel-surface metres (so the wheel radius is 1 inside).
"""

from __future__ import annotations

import time

import numpy as np

from .errors import MecanumError
from .estimation.kalman import (
    kalman_encoder,
    kalman_estimate,
    kalman_fix,
    kalman_heading,
    make_kalman,
)
from .estimation.wpilib import wpimath_modules
from .kinematics import jacobian_pinv
from .layout import FIX_SIZE, put_fix, record_dict
from .params import KalmanParams, VehicleParams


class SlipAwareMecanumDrivePoseEstimator:
    """WPILib's ``MecanumDrivePoseEstimator`` interface on the slip-learning Kalman filter.

    ``visionMeasurementStdDevs`` are the fixes' standard deviations (x m, y m, heading rad;
    x and y averaged); ``stateStdDevs`` is accepted for WPILib compatibility but not used:
    the filter's odometry noise grows with wheel travel and is set by ``kalman``
    (:class:`~mecanum.params.KalmanParams`, ``travel_noise`` in m per sqrt(m) here);
    ``gyro_std`` (rad) is the gyro's; ``history_s`` how late a fix may arrive.
    """

    def __init__(
        self,
        kinematics,
        gyroAngle,
        wheelPositions,
        initialPose,
        stateStdDevs=(0.1, 0.1, 0.1),
        visionMeasurementStdDevs=(0.45, 0.45, 0.45),
        *,
        gyro_std: float = 0.002,
        history_s: float = 1.5,
        kalman: KalmanParams | None = None,
    ) -> None:
        self._geo = wpimath_modules("SlipAwareMecanumDrivePoseEstimator")[1]
        fl = kinematics.getFrontLeft()
        L, l = abs(fl.X()), abs(fl.Y())
        for name, m, sx, sy in (
            ("getFrontRight", kinematics.getFrontRight(), 1, -1),
            ("getRearLeft", kinematics.getRearLeft(), -1, 1),
            ("getRearRight", kinematics.getRearRight(), -1, -1),
        ):
            if abs(m.X() - sx * L) > 1e-9 or abs(m.Y() - sy * l) > 1e-9:
                raise MecanumError(f"kinematics: {name}: expected a symmetric layout (±L, ±l)")
        self._vehicle = VehicleParams(half_wheelbase=L, half_track=l, wheel_radius=1.0)
        self._jp = jacobian_pinv(self._vehicle)  # R_w = 1: wheel positions are metres
        base = kalman or KalmanParams()
        sv = [float(v) for v in visionMeasurementStdDevs]
        self._params = KalmanParams(
            **{
                **{f: getattr(base, f) for f in base.__dataclass_fields__},
                "fix_sigma_xy": 0.5 * (sv[0] + sv[1]),
                "fix_sigma_heading": sv[2],
            }
        )
        if not gyro_std > 0.0:
            raise MecanumError(f"gyro_std: expected > 0 rad, got {gyro_std!r}")
        self._gyro_var = float(gyro_std) ** 2
        self._history = float(history_s)
        self._fix = np.zeros(FIX_SIZE)
        self._out = np.zeros(3)
        self.resetPosition(gyroAngle, wheelPositions, initialPose)

    @staticmethod
    def _positions(wp) -> np.ndarray:
        return np.array([wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight], dtype=float)

    def resetPosition(self, gyroAngle, wheelPositions, pose) -> None:
        """Start again at ``pose`` with these gyro and wheel readings (learned kappa kept)."""
        kappa = None if not hasattr(self, "_est") else self._est.state[0]["x"][3:7].copy()
        p0 = (pose.X(), pose.Y(), pose.rotation().radians())
        self._est = make_kalman(
            self._params, 1.0, 1e-3, self._history, p0, self._positions(wheelPositions)
        )
        if kappa is not None:
            self._est.state[0]["x"][3:7] = kappa
        self._gyro0 = gyroAngle.radians() - p0[2]
        self._t: float | None = None

    def updateWithTime(self, currentTime: float, gyroAngle, wheelPositions):
        """One odometry sample at ``currentTime`` s: returns the estimated ``Pose2d``."""
        t = float(currentTime)
        if self._t is not None and not t > self._t:
            return self.getEstimatedPosition()
        if self._t is None:
            self._t0 = t
        self._t = t
        kalman_encoder(self._est, self._jp, t - self._t0 + 1e-3, self._positions(wheelPositions))
        kalman_heading(self._est, gyroAngle.radians() - self._gyro0, self._gyro_var)
        return self.getEstimatedPosition()

    def update(self, gyroAngle, wheelPositions):
        """:meth:`updateWithTime` at ``time.monotonic()`` (give your robot's clock to
        :meth:`updateWithTime` and :meth:`addVisionMeasurement` instead when you can)."""
        return self.updateWithTime(time.monotonic(), gyroAngle, wheelPositions)

    def addVisionMeasurement(self, visionRobotPose, timestamp: float, stdDevs=None) -> None:
        """A fix of the pose taken at ``timestamp`` s (same clock as the updates)."""
        if stdDevs is not None:
            s = [float(v) for v in stdDevs]
            cfg = self._est.cfg[0]
            cfg["r_xy"] = (0.5 * (s[0] + s[1])) ** 2
            cfg["r_heading"] = s[2] ** 2
        if self._t is None:
            return
        p = visionRobotPose
        t = float(timestamp) - self._t0 + 1e-3
        put_fix(self._fix, t, p.X(), p.Y(), p.rotation().radians())
        kalman_fix(self._est, self._jp, self._fix)

    def getEstimatedPosition(self):
        """The estimated ``Pose2d`` (metres, heading as a ``Rotation2d``)."""
        kalman_estimate(self._est, self._out)
        g = self._geo
        return g.Pose2d(float(self._out[0]), float(self._out[1]), g.Rotation2d(float(self._out[2])))

    @property
    def kappa(self) -> np.ndarray:
        """The learned effective-radius factor of each wheel (FL, FR, RL, RR)."""
        return self._est.state[0]["x"][3:7].copy()

    @property
    def counters(self) -> dict[str, int]:
        """Fixes used, refused by the gate, too late for the history, ..."""
        return record_dict(self._est.counters)


__all__ = ["SlipAwareMecanumDrivePoseEstimator"]
