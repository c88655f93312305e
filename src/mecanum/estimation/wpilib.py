"""Comparator: WPILib's ``MecanumDrivePoseEstimator`` (robotpy-wpimath) in our closed loop.

Install with ``pip install mecanum[wpilib]``. The adapter feeds WPILib exactly what a robot
would: at every encoder sample ``updateWithTime(t, heading, wheel_positions)`` on *simulated*
time (never the wall-clock ``update``), wheel positions in metres (R_w·theta) in its order
front-left, front-right, rear-left, rear-right (ours); the heading from our encoder odometry
(kappa = 1: the paper's vehicle has no gyro; ``ideal_gyro=True`` hands it the true heading
instead); each arriving fix through ``addVisionMeasurement(pose, capture_time)``.

What it cannot do, by design: its gain is fixed by the standard deviations (no adaptation),
it has no slip or scale state (it never learns kappa, so the wheel commands are never
corrected and the drift restarts after every fix), and it keeps a 1.5 s pose history: a fix
older than that is ignored by WPILib without a word (this adapter counts such fixes as late).
"""

from __future__ import annotations

import numpy as np

from .. import _checks
from ..errors import MecanumError
from ..geometry import wrap_angle
from ..layout import COUNTERS_DTYPE
from ..params import VehicleParams, WpilibParams
from .odometry import Odometry
from .registry import WPILIB

__all__ = ["WPILIB_HISTORY_S", "WpilibEstimator", "WpilibParams"]

WPILIB_HISTORY_S = 1.5


def wpimath_modules(what: str = f"estimator.kind: {WPILIB!r}"):
    """(estimator, geometry, kinematics) of robotpy-wpimath; without it a MecanumError says
    that ``what`` needs it and how to install it."""
    try:
        from wpimath import estimator, geometry, kinematics
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MecanumError(
            f"{what} needs robotpy-wpimath: pip install 'mecanum[{WPILIB}]'"
        ) from exc
    return estimator, geometry, kinematics


class WpilibEstimator:
    """Adapter with the estimator interface: ``encoder(t, angles)``, ``fix(t_k, pose)``,
    ``estimate`` (x m, y m, theta rad continuous) and ``kappa`` (always ones)."""

    def __init__(
        self,
        vehicle: VehicleParams,
        params: WpilibParams | None = None,
        sample_period_s: float = 1e-3,
        initial_pose: object = (0.0, 0.0, 0.0),
    ) -> None:
        est_mod, geo, kin = wpimath_modules()
        self._geo = geo
        self._kin_mod = kin
        self.params = params or WpilibParams()
        L, l = vehicle.half_wheelbase, vehicle.half_track
        self._kinematics = kin.MecanumDriveKinematics(
            geo.Translation2d(L, l),
            geo.Translation2d(L, -l),
            geo.Translation2d(-L, l),
            geo.Translation2d(-L, -l),
        )
        pose0 = _checks.array("initial_pose", initial_pose, (3,))
        self._radius = vehicle.wheel_radius
        self._odo = Odometry(
            vehicle, initial_pose=pose0, sample_period_s=sample_period_s, history_s=0.05
        )
        self._est = est_mod.MecanumDrivePoseEstimator(
            self._kinematics,
            geo.Rotation2d(float(pose0[2])),
            kin.MecanumDriveWheelPositions(),
            geo.Pose2d(float(pose0[0]), float(pose0[1]), geo.Rotation2d(float(pose0[2]))),
            tuple(float(s) for s in self.params.state_std),
            tuple(float(s) for s in self.params.vision_std),
        )
        self._heading = float(pose0[2])
        self._t = 0.0
        self.late_fixes = 0
        self.fixes = 0

    def encoder(self, t: float, wheel_angles: np.ndarray, true_heading: float | None = None):
        """One encoder sample at simulated time t (s): angles (4,) rad."""
        odo_heading = self._odo.update(t, wheel_angles)[2]
        heading = (
            true_heading if self.params.ideal_gyro and true_heading is not None else odo_heading
        )
        wp = self._kin_mod.MecanumDriveWheelPositions()
        r = self._radius
        wp.frontLeft = r * float(wheel_angles[0])
        wp.frontRight = r * float(wheel_angles[1])
        wp.rearLeft = r * float(wheel_angles[2])
        wp.rearRight = r * float(wheel_angles[3])
        self._est.updateWithTime(float(t), self._geo.Rotation2d(float(heading)), wp)
        self._t = float(t)

    def fix(self, capture_time: float | None, pose: object = None) -> bool:
        """Hand a fix to WPILib; None means no measurement. Returns False for a fix WPILib
        will ignore (older than its 1.5 s history)."""
        if capture_time is None:
            return False
        p = _checks.array("pose", pose, (3,))
        if self._t - capture_time > WPILIB_HISTORY_S:
            self.late_fixes += 1
            return False
        self._est.addVisionMeasurement(
            self._geo.Pose2d(float(p[0]), float(p[1]), self._geo.Rotation2d(float(p[2]))),
            float(capture_time),
        )
        self.fixes += 1
        return True

    @property
    def estimate(self) -> np.ndarray:
        """WPILib's pose, heading unwrapped to stay continuous with the previous estimate."""
        p = self._est.getEstimatedPosition()
        th = self._heading + float(wrap_angle(p.rotation().radians() - self._heading))
        self._heading = th
        return np.array([p.X(), p.Y(), th])

    @property
    def kappa(self) -> np.ndarray:
        """WPILib has no scale state: always ones."""
        return np.ones(4)

    @property
    def counters(self) -> dict[str, int]:
        """Fixes handed to WPILib and fixes older than its history (the other decisions of
        :data:`~mecanum.layout.COUNTERS_DTYPE` are WPILib's own and not visible: zero)."""
        out = dict.fromkeys(COUNTERS_DTYPE.names, 0)
        out["fixes_used"] = self.fixes
        out["late_fixes"] = self.late_fixes
        return out
