"""Replay: every estimator run offline over a recorded drive, scored on the fixes it predicts.

:func:`replay` feeds each estimator what a robot program would have fed it, in time order:
every odometry sample of the :class:`~mecanum.logs.drive.DriveLog` as it comes (wheel rim
distances, m, and the gyro where the estimator takes one), and each vision fix in the loop in
which it arrived (the first odometry sample at or after its arrival time, after that sample's
update), stamped with its capture time: an estimator with a history applies a late fix at its
capture time (the compiled rectifiers and Kalman filter, the drop-in and WPILib's estimator
all do, within their history).

Estimators (:data:`REPLAYABLE`): the compiled ones of the registry
(:mod:`mecanum.estimation.registry`: ``odometry``, ``rectified``, ``symptomatic``,
``preventive-paper``, ``preventive-per-wheel``, ``both``, ``both-paper``, ``kalman``), fed
through their family kernels (:func:`~mecanum.estimation.family.estimator_encoder`,
``estimator_fix``, ``estimator_estimate``); ``dropin``, the WPILib drop-in
:class:`mecanum.wpilib.SlipAwareMecanumDrivePoseEstimator`, and ``wpilib``, WPILib's own
``wpimath.estimator.MecanumDrivePoseEstimator`` (both ``mecanum[wpilib]``), fed through their
``updateWithTime`` and ``addVisionMeasurement`` with the fix's logged standard deviations
where the log has them, both constructed with the same arguments (:func:`_wpilib_std_devs`).
``oracle`` and ``oracle-slip`` hand out the true pose: they run only on a log with truth
(their fix prediction error is then the fixes' own error).

Clock and sampling: the estimators run on the log's own sample times, shifted so that the
replay's start is 0 (their histories start there). The compiled kernels are configured for
one encoder period, here the median interval of the log's samples: the Kalman filter's
prediction, the drop-in and WPILib's estimator depend on the wheels' travel and the true
time between samples only, so a jittering log is replayed as it is; the rectifiers'
symptomatic low-pass advances by one step of the median period per sample (a sample 1.5x
the median moves it as far as one of the median does) and their skid test counts samples.
The history of every estimator spans ``history_s`` s at the shortest interval of the log.

Start (the anchor): without ``initial_pose``, the replay starts at the first fix's capture
time with that fix's pose as the known pose (the wheel positions there interpolated between
the samples around it); that fix is not fed and not scored: it only anchors. With
``initial_pose`` the replay starts at the first sample at that pose and every fix is scored.
A log without fixes starts at its first sample at ``initial_pose``, else at the true pose
there, else at the origin, and replays odometry only (nothing to learn from, nothing to
score; :attr:`ReplayResult.notes` says so).

Scores, per estimator (:attr:`EstimatorReplay.metrics`):

- ``fix_prediction_rms_m``, ``fix_prediction_max_m``, ``fix_prediction_heading_rms_rad``:
  every scored fix k against the estimate at its capture time c_k computed before the fix
  was fed: the estimate the estimator had handed out over the replay, linearly interpolated
  between the samples around c_k, with the sample of the fix's own loop at its value before
  that fix (fixes that arrived in earlier loops are in it; a fix arriving between another's
  capture and arrival, a latency above the fix spacing, is not in that one's prediction);
  position error |(x, y)_fix - (x, y)_pred|, heading error wrapped to (-pi, pi];
  ``fixes_scored`` counts them;
- ``nis_mean``, ``nis_fraction_95``, ``nis_consistent`` (estimators that report a pose
  covariance: ``kalman``, ``dropin``): the normalised innovation squared of each scored fix,
  e^T (P + R)^-1 e with e the fix prediction error (x, y, heading), P the pose covariance of
  the estimate handed out at the last sample at or before c_k (the drop-in's raised to its
  ``stateStdDevs`` floor, as it raises it at a fix) and R the fix's logged variances (else
  the estimator's assumed ones); for a consistent estimator NIS ~ chi2(3): its mean is
  near 3, ``nis_fraction_95`` (the fraction below chi2_3's 95 % quantile) near 0.95, and
  ``nis_consistent`` is whether m·mean lies in the central 95 % of chi2(3 m) (m scored fixes);
- with truth (a simulated log): ``estimation_position_rms_m``, ``estimation_position_max_m``,
  ``estimation_position_final_m``, ``estimation_heading_rms_rad``,
  ``estimation_heading_final_rad`` over every sample of the replay against ``true_pose``;
- ``fixes_used``, ``fixes_rejected``, ``late_fixes``: the estimator's own counters (WPILib's
  estimator reports none: the fixes handed to it, and those older than its history).

Tracking metrics need the closed loop (the estimate steering the vehicle): an offline
replay has none.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import _checks
from .errors import MecanumError
from .estimation import registry
from .estimation.family import (
    estimator_encoder,
    estimator_estimate,
    estimator_fix,
    make_estimator,
)
from .estimation.kalman import Kalman
from .geometry import wrap_angle
from .kinematics import jacobian_pinv
from .layout import FIX_SIZE, put_fix, record_dict
from .logs.drive import DriveLog
from .params import (
    KalmanParams,
    RectificationParams,
    TimingParams,
    VehicleParams,
    WpilibParams,
)

DROPIN = "dropin"
"""The WPILib drop-in, :class:`mecanum.wpilib.SlipAwareMecanumDrivePoseEstimator`."""

WPILIB = registry.WPILIB
"""WPILib's own ``MecanumDrivePoseEstimator``."""

_ORACLES = (registry.ORACLE, registry.ORACLE_SLIP)

REPLAYABLE: tuple[str, ...] = (
    *(
        n
        for n in registry.names(compiled=True)
        if registry.ESTIMATORS[n].family is not registry.Family.GIVEN
    ),
    DROPIN,
    WPILIB,
    *_ORACLES,
)
"""Every estimator name :func:`replay` takes (the oracles only with truth)."""

DEFAULT_ESTIMATORS: tuple[str, ...] = (
    registry.ODOMETRY,
    registry.SYMPTOMATIC,
    registry.PREVENTIVE_PER_WHEEL,
    registry.BOTH,
    registry.KALMAN,
    DROPIN,
    WPILIB,
)
"""What :func:`replay` runs by default (``dropin`` and ``wpilib`` where robotpy-wpimath is
installed)."""

NEEDS_WPIMATH = (DROPIN, WPILIB)

DEFAULT_HISTORY_S = 2.0
"""Seconds of history each estimator keeps for late fixes (at least twice the log's
longest fix latency)."""

NIS_DOF = 3


@dataclass(frozen=True)
class EstimatorReplay:
    """One estimator's replay: the estimate at every replayed sample and its scores.

    ``t`` (n,) s on the log's clock (the anchor first, then every sample after it);
    ``estimate`` (n, 3) world (m, m, rad, heading continuous); ``fix_index`` (m,) the
    :class:`DriveLog` index of each scored fix, ``fix_time`` (m,) its capture time (s, log
    clock), ``fix_error`` (m, 3) fix minus prediction (m, m, rad wrapped), ``nis`` (m,) or
    None; ``metrics`` (see :mod:`mecanum.replay`); ``wall_s`` the replay's wall-clock time."""

    name: str
    t: np.ndarray
    estimate: np.ndarray
    fix_index: np.ndarray
    fix_time: np.ndarray
    fix_error: np.ndarray
    nis: np.ndarray | None
    metrics: dict[str, float | int | bool | None]
    wall_s: float


@dataclass(frozen=True)
class ReplayResult:
    """Every estimator's :class:`EstimatorReplay` (``runs``, in the order asked), the drive
    and vehicle they ran on, the replay's ``start`` (s, log clock) and what anchored it
    (``anchor``), the odometry period's median, least and largest interval (``period``, s)
    and ``notes``: one line each for what was not run or not scored, and why."""

    drive: DriveLog
    vehicle: VehicleParams
    runs: dict[str, EstimatorReplay]
    start: float
    anchor: str
    period: tuple[float, float, float]
    notes: tuple[str, ...] = field(default=())

    def rows(self) -> list[dict[str, object]]:
        """One row per estimator: ``estimator`` first, then :data:`METRIC_NAMES`."""
        return [{"estimator": name, **r.metrics} for name, r in self.runs.items()]

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{name: (t, poses)}`` of every estimator (what ``logs.wpilog.write`` takes)."""
        return {name: (r.t, r.estimate) for name, r in self.runs.items()}


METRIC_NAMES: tuple[str, ...] = (
    "fixes_scored",
    "fix_prediction_rms_m",
    "fix_prediction_max_m",
    "fix_prediction_heading_rms_rad",
    "nis_mean",
    "nis_fraction_95",
    "nis_consistent",
    "estimation_position_rms_m",
    "estimation_position_max_m",
    "estimation_position_final_m",
    "estimation_heading_rms_rad",
    "estimation_heading_final_rad",
    "fixes_used",
    "fixes_rejected",
    "late_fixes",
)
"""The columns of ``replay.csv`` after ``estimator`` (None where not defined)."""


# --------------------------------------------------------------------------- choosing


def check_estimators(names: object, drive: DriveLog | None = None, field: str = "estimators"):
    """The estimator names as a tuple, each checked: one of :data:`REPLAYABLE` (else a
    :class:`MecanumError` naming ``field``), an oracle only on a ``drive`` with truth,
    ``dropin``/``wpilib`` only with robotpy-wpimath installed; no name twice."""
    if isinstance(names, str) or not isinstance(names, list | tuple):
        raise MecanumError(
            f"{field}: expected a list of estimator names, got {_checks.show(names)}"
        )
    if not names:
        raise MecanumError(f"{field}: expected at least one estimator")
    out: list[str] = []
    for name in names:
        if name not in REPLAYABLE:
            raise MecanumError(
                f"{field}: expected one of {', '.join(REPLAYABLE)}, got {str(name)[:40]!r}"
            )
        if name in out:
            raise MecanumError(f"{field}: {name!r} is named twice")
        if name in _ORACLES and drive is not None and not drive.has_truth:
            raise MecanumError(
                f"{field}: {name!r} hands out the true pose, and this log has no truth "
                "(/Sim/TruePose): not replayable"
            )
        if name in NEEDS_WPIMATH and not _has_wpimath():
            raise MecanumError(
                f"{field}: {name!r} needs robotpy-wpimath: pip install 'mecanum[wpilib]'"
            )
        out.append(name)
    return tuple(out)


def _has_wpimath() -> bool:
    return registry.available(registry.ESTIMATORS[registry.WPILIB])


def default_estimators() -> tuple[str, ...]:
    """:data:`DEFAULT_ESTIMATORS` less those needing robotpy-wpimath where it is missing."""
    ok = _has_wpimath()
    return tuple(n for n in DEFAULT_ESTIMATORS if ok or n not in NEEDS_WPIMATH)


# --------------------------------------------------------------------------- runners


@dataclass(frozen=True)
class _Setup:
    """What every runner is built from."""

    vehicle: VehicleParams
    t0: float  # replay start, log clock
    pose0: np.ndarray
    wheels0: np.ndarray  # m
    gyro0: float | None
    period: float  # nominal sample period, s
    history_s: float  # scaled to the shortest interval
    vision_period: float
    fix_std: tuple[float, float] | None  # median (xy, heading) of the log's, or None


class _Compiled:
    """A compiled registry estimator through its family kernels."""

    def __init__(self, name: str, s: _Setup) -> None:
        spec = registry.spec(name, "estimators")
        v = s.vehicle
        self.radius = v.wheel_radius
        self.jp_r = v.wheel_radius * jacobian_pinv(v)
        kalman = KalmanParams()
        if s.fix_std is not None:
            kalman = replace(kalman, fix_sigma_xy=s.fix_std[0], fix_sigma_heading=s.fix_std[1])
        timing = TimingParams(
            servo_period=s.period, position_period=s.period, encoder_period=s.period
        )
        self.est = make_estimator(
            spec,
            v,
            timing,
            RectificationParams(),
            kalman,
            s.history_s,
            initial_pose=s.pose0,
            initial_angles=s.wheels0 / v.wheel_radius,
            vision_period=s.vision_period,
            fix_noise=s.fix_std,
        )
        self.kalman = isinstance(self.est, Kalman)
        self._fix = np.zeros(FIX_SIZE)
        self._given = np.zeros(3)
        self._out = np.zeros(3)
        self._theta = np.zeros(4)

    def encoder(self, t: float, wheels: np.ndarray, gyro: float) -> None:
        np.divide(wheels, self.radius, out=self._theta)
        estimator_encoder(self.est, self.jp_r, t, self._theta)

    def fix(self, capture: float, pose: np.ndarray, std: np.ndarray) -> None:
        put_fix(self._fix, capture, pose[0], pose[1], pose[2])
        estimator_fix(self.est, self.jp_r, self._fix)

    def estimate(self) -> np.ndarray:
        estimator_estimate(self.est, self._given, self._out)
        return self._out

    def covariance(self) -> np.ndarray | None:
        if not self.kalman:
            return None
        st = self.est.state[0]
        return np.array(st["P0"] if st["shadow_out"] else st["P"][:3, :3])

    def fix_variance(self) -> np.ndarray:
        c = self.est.cfg[0]
        return np.array([c["r_x"], c["r_y"], c["r_heading"]])

    def counters(self) -> dict[str, int]:
        return record_dict(self.est.counters)


def _wpimath_types(vehicle: VehicleParams):
    from .estimation.wpilib import wpimath_modules

    est_mod, geo, kin = wpimath_modules("replay: 'dropin' and 'wpilib'")
    L, l = vehicle.half_wheelbase, vehicle.half_track
    kinematics = kin.MecanumDriveKinematics(
        geo.Translation2d(L, l),
        geo.Translation2d(L, -l),
        geo.Translation2d(-L, l),
        geo.Translation2d(-L, -l),
    )
    return est_mod, geo, kin, kinematics


class _Wpimath:
    """Shared by the drop-in and WPILib's estimator: WPILib's types, the heading unwrapped."""

    def _setup(self, s: _Setup) -> None:
        self.est_mod, self.geo, self.kin, self.kinematics = _wpimath_types(s.vehicle)
        self._heading = float(s.pose0[2])
        self._vision_std = None if s.fix_std is None else (s.fix_std[0], s.fix_std[0], s.fix_std[1])
        # the heading a gyro-less log gives: the wheels' (kappa = 1), theta0 + J+[2]·(d - d0)
        self._jp2 = jacobian_pinv(s.vehicle)[2]
        self._wheels0 = s.wheels0.copy()
        self._theta0 = float(s.pose0[2])

    def _wp(self, w: np.ndarray):
        wp = self.kin.MecanumDriveWheelPositions()
        wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight = (float(v) for v in w)
        return wp

    def _pose(self, p: np.ndarray):
        return self.geo.Pose2d(float(p[0]), float(p[1]), self.geo.Rotation2d(float(p[2])))

    def _unwrapped(self, p) -> np.ndarray:
        th = self._heading + float(wrap_angle(p.rotation().radians() - self._heading))
        self._heading = th
        return np.array([p.X(), p.Y(), th])

    @staticmethod
    def _std(std: np.ndarray):
        return tuple(float(v) for v in std) if np.isfinite(std).all() else None


def _wpilib_std_devs(vision_std) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(stateStdDevs, visionMeasurementStdDevs) that both WPILib's estimator and the drop-in
    are constructed with: the project's WPILib comparator's state std devs
    (:class:`~mecanum.params.WpilibParams`) and the log's fix std devs (their median), else
    the comparator's vision std devs (a fix's own std devs, where logged, are handed with
    it to both)."""
    params = WpilibParams()
    vision = vision_std or tuple(float(v) for v in params.vision_std)
    return tuple(float(v) for v in params.state_std), tuple(vision)


class _Dropin(_Wpimath):
    def __init__(self, name: str, s: _Setup) -> None:
        from .wpilib import SlipAwareMecanumDrivePoseEstimator

        self._setup(s)
        self.no_gyro = s.gyro0 is None
        gyro = math.nan if s.gyro0 is None else s.gyro0
        state, vision = _wpilib_std_devs(self._vision_std)  # the arguments WPILib's gets
        self.est = SlipAwareMecanumDrivePoseEstimator(
            self.kinematics,
            self.geo.Rotation2d(s.pose0[2] if self.no_gyro else gyro),
            self._wp(s.wheels0),
            self._pose(s.pose0),
            stateStdDevs=state,
            visionMeasurementStdDevs=vision,
            history_s=s.history_s,
        )
        self._last = np.array(s.pose0, dtype=float)

    def encoder(self, t: float, wheels: np.ndarray, gyro: float) -> None:
        # no gyro in the log: a missing heading measurement (the drop-in's NaN gyro)
        p = self.est.updateWithTime(float(t), self.geo.Rotation2d(gyro), self._wp(wheels))
        self._last = self._unwrapped(p)

    def fix(self, capture: float, pose: np.ndarray, std: np.ndarray) -> None:
        self.est.addVisionMeasurement(self._pose(pose), float(capture), self._std(std))
        self._last = self._unwrapped(self.est.getEstimatedPosition())

    def estimate(self) -> np.ndarray:
        return self._last

    def covariance(self) -> np.ndarray:
        m = self.est._est
        p = np.array(m.state[0]["P"][:3, :3])
        floor = m.cfg[0]["pose_floor"]
        for i in range(3):
            p[i, i] = max(p[i, i], floor[i])
        return p

    def fix_variance(self) -> np.ndarray:
        return np.array(self.est._vision_std, dtype=float) ** 2

    def counters(self) -> dict[str, int]:
        c = dict(self.est.counters)
        if self.no_gyro:  # every update's gyro was missing by design, not bad input
            c["bad_samples"] = 0
        return c


class _Wpilib(_Wpimath):
    def __init__(self, name: str, s: _Setup) -> None:
        self._setup(s)
        state, vision = _wpilib_std_devs(self._vision_std)
        self.no_gyro = s.gyro0 is None
        gyro0 = float(s.pose0[2]) if self.no_gyro else s.gyro0
        self.est = self.est_mod.MecanumDrivePoseEstimator(
            self.kinematics,
            self.geo.Rotation2d(gyro0),
            self._wp(s.wheels0),
            self._pose(s.pose0),
            state,
            vision,
        )
        self._t = 0.0
        self.used = 0
        self.late = 0
        self._last = np.array(s.pose0, dtype=float)

    def encoder(self, t: float, wheels: np.ndarray, gyro: float) -> None:
        if self.no_gyro:
            gyro = self._theta0 + float(self._jp2 @ (wheels - self._wheels0))
        self._t = float(t)
        p = self.est.updateWithTime(float(t), self.geo.Rotation2d(gyro), self._wp(wheels))
        self._last = self._unwrapped(p)

    def fix(self, capture: float, pose: np.ndarray, std: np.ndarray) -> None:
        from .estimation.wpilib import WPILIB_HISTORY_S

        if self._t - capture > WPILIB_HISTORY_S:
            self.late += 1  # WPILib ignores it without a word
            return
        s = self._std(std)
        if s is None:
            self.est.addVisionMeasurement(self._pose(pose), float(capture))
        else:
            self.est.addVisionMeasurement(self._pose(pose), float(capture), s)
        self.used += 1
        self._last = self._unwrapped(self.est.getEstimatedPosition())

    def estimate(self) -> np.ndarray:
        return self._last

    def covariance(self) -> None:
        return None

    def counters(self) -> dict[str, int]:
        return {"fixes_used": self.used, "fixes_rejected": 0, "late_fixes": self.late}


class _Oracle:
    """The true pose (interpolated at each time asked; a log with truth only)."""

    def __init__(self, name: str, s: _Setup, drive: DriveLog) -> None:
        self.t = drive.t - s.t0
        self.true = drive.true_pose
        self._out = np.zeros(3)

    def encoder(self, t: float, wheels: np.ndarray, gyro: float) -> None:
        self._out[:] = _interp_rows(self.t, self.true, t)

    def fix(self, capture: float, pose: np.ndarray, std: np.ndarray) -> None:
        pass

    def estimate(self) -> np.ndarray:
        return self._out

    def covariance(self) -> None:
        return None

    def counters(self) -> dict[str, int]:
        return {"fixes_used": 0, "fixes_rejected": 0, "late_fixes": 0}


def _runner(name: str, s: _Setup, drive: DriveLog):
    if name in _ORACLES:
        return _Oracle(name, s, drive)
    if name == DROPIN:
        return _Dropin(name, s)
    if name == WPILIB:
        return _Wpilib(name, s)
    return _Compiled(name, s)


# --------------------------------------------------------------------------- the replay


def _interp_rows(t: np.ndarray, rows: np.ndarray, tq: float) -> np.ndarray:
    """rows (k, 3) at times t (k,) linearly interpolated at tq (t[0] <= tq <= t[-1])."""
    j = int(np.searchsorted(t, tq, side="right")) - 1
    j = min(max(j, 0), len(t) - 1)
    if j == len(t) - 1 or tq <= t[j]:
        return rows[j].copy()
    f = (tq - t[j]) / (t[j + 1] - t[j])
    return rows[j] + f * (rows[j + 1] - rows[j])


def _plan(drive: DriveLog, initial_pose):
    """(start time, start pose, start wheels, start gyro, first fix fed, anchor text)."""
    if initial_pose is not None:
        pose0 = _checks.array("initial_pose", initial_pose, (3,))
        return (
            drive.t[0],
            pose0,
            drive.wheel_positions[0],
            _gyro_at(drive, drive.t[0]),
            0,
            ("the given initial pose at the first sample"),
        )
    if drive.fix_arrival.shape[0] == 0:
        if drive.has_truth:
            return (
                drive.t[0],
                drive.true_pose[0],
                drive.wheel_positions[0],
                _gyro_at(drive, drive.t[0]),
                0,
                "the true pose at the first sample (the log has no fixes)",
            )
        return (
            drive.t[0],
            np.zeros(3),
            drive.wheel_positions[0],
            _gyro_at(drive, drive.t[0]),
            0,
            ("the origin at the first sample (the log has neither fixes nor truth)"),
        )
    c0 = float(drive.fix_capture[0])
    if c0 >= drive.t[-1]:
        raise MecanumError(
            f"fix_capture: the first fix (captured at {c0:g} s) is at or after the log's last "
            f"odometry sample ({drive.t[-1]:g} s): nothing to replay after it"
        )
    t0 = max(c0, float(drive.t[0]))
    wheels0 = np.array([np.interp(t0, drive.t, drive.wheel_positions[:, c]) for c in range(4)])
    return (
        t0,
        np.array(drive.fix_pose[0]),
        wheels0,
        _gyro_at(drive, t0),
        1,
        (f"the first fix (captured at {c0:.3f} s): its pose is the start pose, it is not scored"),
    )


def _gyro_at(drive: DriveLog, t: float) -> float | None:
    if drive.gyro is None:
        return None
    return float(np.interp(t, drive.t, drive.gyro))


def replay(
    drive: DriveLog,
    estimators: list[str] | tuple[str, ...] | None = None,
    vehicle: VehicleParams | None = None,
    initial_pose: object = None,
    history_s: float = DEFAULT_HISTORY_S,
    progress=None,
) -> ReplayResult:
    """Run every estimator of ``estimators`` (names of :data:`REPLAYABLE`; None:
    :func:`default_estimators`) over ``drive`` and score it (see the module docstring).

    ``vehicle`` (the geometry the estimators run with) overrides ``drive.vehicle``; one of
    them is needed. ``initial_pose`` (3,) starts the replay at the first sample at that pose
    (every fix scored) instead of at the first fix. ``history_s`` (s): the span of samples
    each estimator keeps for late fixes (raised to twice the log's longest latency).
    ``progress`` (a callable taking one line, or None) is told each estimator as it starts
    (the first replay of an installation compiles the kernels' entry points it calls: a
    minute or more each; later ones load them from the cache). A :class:`MecanumError`
    names what is refused."""
    if not isinstance(drive, DriveLog):
        raise MecanumError(f"drive: expected a DriveLog, got {_checks.show(drive)}")
    if vehicle is None:
        vehicle = drive.vehicle
    if vehicle is None:
        raise MecanumError(
            "vehicle: the log records no vehicle geometry (/Mecanum/Vehicle); give one "
            "(mecanum replay --vehicle SCENARIO.toml)"
        )
    if not isinstance(vehicle, VehicleParams):
        raise MecanumError(f"vehicle: expected a VehicleParams, got {_checks.show(vehicle)}")
    history_s = _checks.bounded("history_s", history_s, 1e-3, 3600.0, "s")
    notes: list[str] = []
    has_fixes = drive.fix_arrival.shape[0] > 0
    if estimators is None:
        names = default_estimators()
        if not _has_wpimath():
            notes.append(
                "dropin, wpilib: not run (robotpy-wpimath missing: pip install 'mecanum[wpilib]')"
            )
    else:
        names = check_estimators(estimators, drive)
    if not has_fixes:
        skipped = [n for n in names if n != registry.ODOMETRY]
        names = (registry.ODOMETRY,)
        notes.append(
            "no fix score: the log has no vision fixes, so odometry only was replayed"
            + (f" ({', '.join(skipped)} have nothing to learn from)" if skipped else "")
        )
    elif initial_pose is None and drive.fix_arrival.shape[0] == 1:
        notes.append("no fix score: the log's one fix anchors the replay, none is left to score")
    t0, pose0, wheels0, gyro0, first_fed, anchor = _plan(drive, initial_pose)
    dts = np.diff(drive.t)
    period = (float(np.median(dts)), float(dts.min()), float(dts.max()))
    latency = drive.fix_arrival - drive.fix_capture
    span = max(history_s, 2.0 * float(latency.max()) if latency.size else 0.0)
    arrivals = np.diff(drive.fix_arrival)
    vision_period = float(np.median(arrivals)) if arrivals.size and np.median(arrivals) > 0 else 3.0
    std = drive.fix_std
    fix_std = None
    if std.shape[0] and np.isfinite(std).all(axis=1).any():
        ok = std[np.isfinite(std).all(axis=1)]
        fix_std = (float(np.median(0.5 * (ok[:, 0] + ok[:, 1]))), float(np.median(ok[:, 2])))
    setup = _Setup(
        vehicle=vehicle,
        t0=float(t0),
        pose0=np.array(pose0, dtype=float),
        wheels0=np.array(wheels0, dtype=float),
        gyro0=gyro0,
        period=period[0],
        history_s=min(span * period[0] / period[1], 3600.0),
        vision_period=min(max(vision_period, 1e-3), 1e4),
        fix_std=fix_std,
    )
    runs = {}
    for name in names:
        if progress is not None:
            progress(f"replaying {name} over {drive.t.shape[0]} samples")
        runs[name] = _run(name, setup, drive, first_fed)
    late = [
        k
        for k in range(first_fed, drive.fix_arrival.shape[0])
        if drive.fix_arrival[k] > drive.t[-1]
    ]
    if late:
        notes.append(
            f"{len(late)} fix(es) arrived after the last odometry sample: not fed, not scored"
        )
    return ReplayResult(drive, vehicle, runs, float(t0), anchor, period, tuple(notes))


def _run(name: str, s: _Setup, drive: DriveLog, first_fed: int) -> EstimatorReplay:
    wall = time.perf_counter()
    est = _runner(name, s, drive)
    t_log = drive.t
    i0 = int(np.searchsorted(t_log, s.t0, side="right"))  # first sample after the start
    n = len(t_log) - i0 + 1
    tt = np.empty(n)  # replay clock: 0 at the start
    tt[0] = 0.0
    tt[1:] = t_log[i0:] - s.t0
    traj = np.empty((n, 3))
    traj[0] = s.pose0
    cov0 = est.covariance()
    covs = None if cov0 is None else np.empty((n, 3, 3))
    if covs is not None:
        covs[0] = cov0
    nfix = drive.fix_arrival.shape[0]
    k = first_fed
    # fixes captured before the start (out of order) are never fed
    scored_k: list[int] = []
    errors: list[np.ndarray] = []
    nis: list[float] = []
    gyro = drive.gyro
    wheels = drive.wheel_positions
    for r in range(1, n):
        i = i0 + r - 1
        g = math.nan if gyro is None else float(gyro[i])
        est.encoder(float(tt[r]), wheels[i], g)
        traj[r] = est.estimate()
        if covs is not None:
            covs[r] = est.covariance()
        while k < nfix and drive.fix_arrival[k] <= t_log[i]:
            c = float(drive.fix_capture[k]) - s.t0
            if c >= 0.0:
                pred = _interp_rows(tt[: r + 1], traj[: r + 1], c)
                e = drive.fix_pose[k] - pred
                e[2] = wrap_angle(e[2])
                scored_k.append(k)
                errors.append(e)
                if covs is not None:
                    j = max(int(np.searchsorted(tt[: r + 1], c, side="right")) - 1, 0)
                    rv = drive.fix_std[k] ** 2
                    rv = np.where(np.isfinite(rv), rv, est.fix_variance())
                    sm = covs[j] + np.diag(rv)
                    nis.append(float(e @ np.linalg.solve(sm, e)))
                est.fix(c, drive.fix_pose[k], drive.fix_std[k])
                traj[r] = est.estimate()
                if covs is not None:
                    covs[r] = est.covariance()
            k += 1
    wall = time.perf_counter() - wall
    err = np.array(errors).reshape(-1, 3)
    idx = np.array(scored_k, dtype=int)
    nis_arr = np.array(nis) if covs is not None else None
    metrics = _metrics(err, nis_arr, drive, tt + s.t0, traj, est.counters())
    return EstimatorReplay(
        name,
        tt + s.t0,
        traj,
        idx,
        drive.fix_capture[idx] if idx.size else np.zeros(0),
        err,
        nis_arr,
        metrics,
        wall,
    )


def nis_band(m: int, level: float = 0.95) -> tuple[float, float]:
    """The central ``level`` interval of the mean of m independent chi2(3) values."""
    from scipy.stats import chi2

    lo, hi = chi2.ppf([(1 - level) / 2, (1 + level) / 2], NIS_DOF * m)
    return float(lo / m), float(hi / m)


def _metrics(err, nis, drive: DriveLog, t, traj, counters) -> dict:
    m: dict[str, float | int | bool | None] = dict.fromkeys(METRIC_NAMES)
    n = err.shape[0]
    m["fixes_scored"] = n
    if n:
        d = np.hypot(err[:, 0], err[:, 1])
        m["fix_prediction_rms_m"] = float(np.sqrt(np.mean(d * d)))
        m["fix_prediction_max_m"] = float(d.max())
        m["fix_prediction_heading_rms_rad"] = float(np.sqrt(np.mean(err[:, 2] ** 2)))
    if nis is not None and nis.size:
        from scipy.stats import chi2

        m["nis_mean"] = float(nis.mean())
        m["nis_fraction_95"] = float(np.mean(nis <= chi2.ppf(0.95, NIS_DOF)))
        lo, hi = nis_band(nis.size)
        m["nis_consistent"] = bool(lo <= nis.mean() <= hi)
    if drive.has_truth:
        true = np.column_stack([np.interp(t, drive.t, drive.true_pose[:, j]) for j in range(3)])
        d = np.hypot(traj[:, 0] - true[:, 0], traj[:, 1] - true[:, 1])
        h = np.array([wrap_angle(v) for v in traj[:, 2] - true[:, 2]])
        m["estimation_position_rms_m"] = float(np.sqrt(np.mean(d * d)))
        m["estimation_position_max_m"] = float(d.max())
        m["estimation_position_final_m"] = float(d[-1])
        m["estimation_heading_rms_rad"] = float(np.sqrt(np.mean(h * h)))
        m["estimation_heading_final_rad"] = float(h[-1])
    for key in ("fixes_used", "fixes_rejected", "late_fixes"):
        m[key] = int(counters.get(key, 0))
    return m


# --------------------------------------------------------------------------- outputs

CSV_NAME = "replay.csv"
MD_NAME = "replay.md"
FIGURE_NAME = "fix_error.png"
WPILOG_NAME = "estimates.wpilog"


def csv_text(result: ReplayResult) -> str:
    """``replay.csv``: one row per estimator, ``estimator`` first, then :data:`METRIC_NAMES`
    (empty where a metric is not defined for that estimator or log)."""
    from .report.tables import rows_to_csv

    header = ["estimator", *METRIC_NAMES]
    rows = [
        [r["estimator"], *("" if r[k] is None else r[k] for k in METRIC_NAMES)]
        for r in result.rows()
    ]
    return rows_to_csv(header, rows)


def _mm(v) -> object:
    return "" if v is None else float(v) * 1e3


def _deg(v) -> object:
    return "" if v is None else math.degrees(float(v))


def markdown(result: ReplayResult, log_name: str = "", figure: bool = True) -> str:
    """``replay.md``: what was replayed on what, the table (mm and degrees) and the notes."""
    from .report.tables import markdown_table

    d = result.drive
    med, lo, hi = result.period
    lines = [
        f"# Replay of {log_name or d.source or 'a drive log'}",
        "",
        f"- odometry: {d.t.shape[0]} samples over {d.duration:.3f} s, every {med * 1e3:.2f} ms "
        f"(median; {lo * 1e3:.2f} to {hi * 1e3:.2f} ms), fed at their logged times",
        f"- fixes: {d.fix_arrival.shape[0]}"
        + ("" if d.fix_std is None or not np.isfinite(d.fix_std).any() else ", with std devs"),
        f"- truth: {'yes (a simulated log)' if d.has_truth else 'no'}; gyro: "
        + ("yes (dropin, wpilib)" if d.gyro is not None else "no (wpilib: the wheels' heading)"),
        f"- vehicle: R_w {result.vehicle.wheel_radius:g} m, L {result.vehicle.half_wheelbase:g} m, "
        f"l {result.vehicle.half_track:g} m",
        f"- start: {result.start:.3f} s, at {result.anchor}",
        "",
    ]
    header = [
        "estimator",
        "fixes scored",
        "fix prediction RMS (mm)",
        "max (mm)",
        "heading RMS (deg)",
        "NIS mean (3 expected)",
        "NIS consistent",
    ]
    truth = d.has_truth
    if truth:
        header += ["estimate RMS vs truth (mm)", "final (mm)", "heading RMS (deg)"]
    header += ["used", "rejected", "late", "wall (s)"]
    rows = []
    for name, r in result.runs.items():
        m = r.metrics
        nc = m["nis_consistent"]
        row = [
            name,
            m["fixes_scored"],
            _mm(m["fix_prediction_rms_m"]),
            _mm(m["fix_prediction_max_m"]),
            _deg(m["fix_prediction_heading_rms_rad"]),
            "" if m["nis_mean"] is None else m["nis_mean"],
            "" if nc is None else ("yes" if nc else "no"),
        ]
        if truth:
            row += [
                _mm(m["estimation_position_rms_m"]),
                _mm(m["estimation_position_final_m"]),
                _deg(m["estimation_heading_rms_rad"]),
            ]
        row += [m["fixes_used"], m["fixes_rejected"], m["late_fixes"], r.wall_s]
        rows.append(row)
    lines += [markdown_table(header, rows), ""]
    lines += [
        "Fix prediction: each fix against the estimate at its capture time from everything "
        "the estimator was fed before the fix (docs/logs.md#replay).",
        "",
    ]
    if figure:
        lines += [f"![fix prediction error of every estimator over time]({FIGURE_NAME})", ""]
    if result.notes:
        lines += ["Notes:", "", *(f"- {n}" for n in result.notes), ""]
    return "\n".join(lines)


def figure_png(result: ReplayResult, path) -> None:
    """``fix_error.png``: every estimator's fix prediction error (position, mm) over the
    fixes' capture times (matplotlib, ``mecanum[plots]``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), dpi=110)
    ax = fig.add_subplot()
    for name, r in result.runs.items():
        if r.fix_time.size:
            e = 1e3 * np.hypot(r.fix_error[:, 0], r.fix_error[:, 1])
            ax.plot(r.fix_time, e, marker=".", label=name)
    ax.set_xlabel("fix capture time (s, log clock)")
    ax.set_ylabel("fix prediction error (mm)")
    ax.set_title("each fix against the estimate before it was fed")
    ax.grid(True, alpha=0.3)
    if any(r.fix_time.size for r in result.runs.values()):
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no fix scored", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path)


def write_outputs(result: ReplayResult, out_dir, log_name: str = "") -> list[str]:
    """Write ``replay.csv``, ``replay.md``, ``fix_error.png`` (where matplotlib is
    installed) and ``estimates.wpilog`` (through ``mecanum.logs.wpilog.write``) into the
    existing directory ``out_dir``; returns one line for each file not written and why."""
    from pathlib import Path

    from .output import write_text

    out = Path(out_dir)
    missing: list[str] = []
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        missing.append(
            f"{FIGURE_NAME} not written: it needs matplotlib: pip install 'mecanum[plots]'"
        )
    else:
        figure_png(result, out / FIGURE_NAME)
    from .logs import wpilog

    try:
        wpilog.require()
    except MecanumError as exc:
        missing.append(f"{WPILOG_NAME} not written: {exc}")
    else:
        if result.drive.t[0] < 1e-6:  # a CSV's clock may start at 0
            missing.append(
                f"{WPILOG_NAME} not written: the log starts at {result.drive.t[0]:g} s and a "
                ".wpilog timestamp must be >= 1 us"
            )
        else:
            wpilog.write(out / WPILOG_NAME, result.drive, estimates=result.estimates())
    write_text(out / CSV_NAME, csv_text(result))
    write_text(
        out / MD_NAME,
        markdown(result, log_name, figure=not any(m.startswith(FIGURE_NAME) for m in missing)),
    )
    return missing


def run(
    log,
    out_dir,
    mapping=None,
    estimators: list[str] | tuple[str, ...] | None = None,
    vehicle_file=None,
    progress=None,
) -> tuple[ReplayResult, list[str]]:
    """``mecanum replay``: read ``log`` (.wpilog or .csv, ``mapping`` a mapping TOML) with
    :func:`mecanum.logs.read`, the vehicle from ``vehicle_file`` (a scenario) or the log,
    replay and write the outputs into ``out_dir`` whole (:func:`mecanum.output.building`).
    Returns the result and the lines of what was not written or not scored."""
    from . import output

    output.check_out_dir(out_dir, "--out")
    if estimators is not None:
        estimators = check_estimators(list(estimators), None, "--estimator")
    vehicle = None
    if vehicle_file is not None:
        from . import scenario

        vehicle = scenario.load(vehicle_file).vehicle
    from . import logs

    drive = logs.read(log, mapping)
    if estimators is not None:  # again with the log: an oracle needs its truth
        check_estimators(list(estimators), drive, "--estimator")
    result = replay(drive, estimators, vehicle, progress=progress)
    with output.building(out_dir, "--out") as tmp:
        missing = write_outputs(result, tmp, log_name=str(log))
    return result, [*result.notes, *missing]
