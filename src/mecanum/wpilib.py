"""A drop-in for robotpy users: WPILib's ``MecanumDrivePoseEstimator`` API, backed by the
project's Kalman filter with per-wheel slip states.

``pip install 'mecanum[wpilib]'``::

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator
    est = SlipAwareMecanumDrivePoseEstimator(kinematics, gyro_angle, wheel_positions, pose)
    est.updateWithTime(now, gyro_angle, wheel_positions)       # every loop
    est.addVisionMeasurement(camera_pose, capture_timestamp)   # when a fix arrives
    est.getEstimatedPosition()

The same method names (all of robotpy-wpimath 2026's: also ``setVisionMeasurementStdDevs``,
``sampleAt``, ``resetPose``, ``resetTranslation``, ``resetRotation``), argument types
(``MecanumDriveKinematics``, ``Rotation2d``, ``MecanumDriveWheelPositions``, ``Pose2d``,
``Translation2d``) and units (metres, seconds) as WPILib's. ``resetRotation`` keeps the
position and turns the heading, with the gyro reading what it reads: WPILib's corrected
form (its C++ ``ResetRotation`` lacked a negation until allwpilib pull request 8949, and
robotpy-wpimath 2026.2.2 still turns to the wrong heading). ``sampleAt`` reaches back as
far as the history keeps (``history_s`` at 1 kHz; WPILib's keeps 1.5 s). What
differs inside: the filter learns each wheel's effective-radius factor kappa (so a slipping
wheel stops corrupting the odometry after a few fixes), a fix is compared with the state *at
its own timestamp* and the stored wheel increments are replayed, a fix inconsistent with the
predicted uncertainty is refused (counted in ``counters``), and the gyro is a heading
measurement of standard deviation ``gyro_std`` rad (WPILib trusts it completely).

Four models, chosen by the fixes: unless ``kalman`` is given, four filters run side by
side, a *nominal* one (the factors held at 1: a floor that does not slip, the odometry
WPILib's own estimator runs, with the fixes weighed by the encoders' own noise), a *still*
one (each kappa random-walks 0.001 per sqrt(m): a floor whose slip does not change), a
*steady* one (0.005: slip that drifts slowly) and a *lively* one (the project's default
0.04: slip that changes as the wheels go), and the estimate is the one whose
predictions explain the recent fixes better: each fix adds its log-likelihood under each
model (the innovation against the model's state and covariance at the fix's capture time),
older fixes fading by :data:`FORGETTING` per 3 s (multiple-model adaptive estimation; a
fix the model handed out refuses scores each model with its distance counted up to the
gate, so outliers do not vote for the model whose covariance is widest). The
three learners take the slip as mostly common to the four wheels (``kappa_common_std``
0.05 on top of 0.02 wheel by wheel): one noisy fix then teaches the floor's slip, not a
wheel-to-wheel pattern that would steer the estimate sideways. Fed the same noisy fixes
(10 mm, 0.01 rad, 100 ms late) on the benchmark drive, over camera seeds 5-9 (tuned on
0-4), the estimate after the first fix is 3.4x (constant slip), 3.6x (uneven), 2.0x
(varying; 1.9x before the first-fix rule of :data:`FIRST_FIX_CHI2`) and 1.7x (no slip)
better than a best-tuned WPILib's (the three learners alone
gave 3.3x, 3.6x and 2.0x with slip, and 9.99 mm against WPILib's 1.11 without; the former
steady + lively pair 2.6x, 2.9x and 2.0x; ``benchmarks/bench_dropin.py``). How much better
any slip learner fed these fixes could be, the benchmark's fix-limit comparators say: told
each wheel's true slip averaged over every fix interval (the most a fix interval can teach)
and fusing the same fixes with a best-tuned position filter, 5.8x, 6.4x and 2.8x better
than WPILib (told the true slip at every capture, which no fix tells: 3.5x on varying
slip), and this estimator's error 1.71x, 1.74x and 1.42x the first comparator's. The nominal
model is the one handed out first (before any fix every model is the same odometry), and
another takes over when its faded log-likelihood leads by :data:`MARGIN` (at the first
fix without it, when the nominal model predicted that fix poorly: :data:`FIRST_FIX_CHI2`):
without them, on
a floor that does not slip, the three learners read the fixes' noise as slip and the
estimate after the first fix was 9.99 mm off on average where the odometry alone is exact
(the same drive, 10 mm fixes, camera seeds 5-9; best-tuned WPILib 1.11 mm, by ignoring the
fixes); with the nominal model 4.10 mm, and with the margin too 0.64 mm; what they cost
where the wheels slip: after the first fix 9.75 / 9.92 / 14.56 mm on constant, uneven and
varying slip against 10.03 / 10.12 / 13.51 (exact fixes: 1.36 / 1.95 / 6.85 against 1.36 /
1.79 / 5.95). Switching hands the difference of the two estimates to the output smoothing,
so the estimate does not jump.

A robot loop of any period: the output smoothing decays over the time between updates
(0.05 s at 1 ms or at WPILib's 20 ms; it was counted in samples of 1 ms, so a 20 ms loop
smoothed over 2 s), and a fix is compared with the estimate at its own capture time,
interpolated between the two updates around it, as WPILib's estimator does (it was compared
with the update before: up to a loop's travel of error, 60 mm at 3 m/s and 20 ms). At a
20 ms loop with the camera 7 ms out of phase (``benchmarks/bench_dropin.py --loop 0.02``),
after the first fix: exact fixes 20.8x (constant slip), 15.6x (uneven), 3.0x (varying)
better than a best-tuned WPILib's (3.3x, 3.5x, 1.9x before), 10 mm fixes 3.4x, 3.6x and 2.2x
(2.6x, 2.7x, 1.55x before; 2.1x on varying slip before the first-fix rule), no slip 1.7x;
its largest estimate jump 10-17 mm against WPILib's 54-90 mm (16.2x, 13.4x, 3.0x and
jumps of 5-9 mm with the smoothing at 0.1 s).
With a 10 Hz camera as well (``--fix-period 0.1``) little slip is left to learn between
fixes: 10 mm fixes 2.8x, 2.9x, 1.8x (2.3x, 2.4x, 1.7x with the change detector's false
alarms counted per fix,
:func:`~mecanum.estimation.kalman.change_threshold`), no slip 1.3x, exact fixes (told 5 mm)
1.3x, 1.6x and 0.42x on varying slip (WPILib snaps to each exact fix; the fix-limit
comparators, told the slip from the first fix on, say nothing there). The history keeps
``history_s`` of updates at up to 1 kHz (30 s at 50 Hz); the skid test's block is 50
updates.

The geometry: the filter uses the kinematics' wheel positions (|x| and |y| of the front-left
module: the usual symmetric Mecanum layout, as WPILib's default robots; an asymmetric layout
is refused) and works in wheel-surface metres (so the wheel radius is 1 inside).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from . import _checks
from ._checks import pose_in_range
from .errors import MecanumError
from .estimation.kalman import (
    NX,
    KRow,
    capture_offset,
    change_threshold,
    kalman_encoder,
    kalman_estimate,
    kalman_fix,
    kalman_heading,
    log_likelihood,
    make_kalman,
    score_fade,
)
from .estimation.ring import ring_at_or_before, ring_interpolate, ring_slot
from .estimation.wpilib import wpimath_modules
from .geometry import wrap_angle
from .kinematics import jacobian_pinv
from .layout import FIX_SIZE, put_fix, record_dict
from .params import KalmanParams, VehicleParams

_COMMON = {
    "kappa_common_std": 0.05,
    "kappa_initial_std": 0.02,
    "nominal_model": False,
    # random-walk factors: the three walks are the models' hypotheses (with the simulator's
    # 6 m correlation length the lively one did slightly worse: after the first fix 3.29x /
    # 3.51x / 1.98x WPILib against 3.30x / 3.55x / 2.04x, benchmarks/bench_dropin.py)
    "kappa_correlation_length": 0.0,
}
MODELS = {
    # the factors held at 1 (their prior and walk at the smallest the parameters allow) and
    # the encoders' own increment noise: the floor does not slip
    "nominal": {
        **_COMMON,
        "kappa_walk": 1e-9,
        "kappa_initial_std": 1e-9,
        "kappa_common_std": 0.0,
        "lateral_walk": 1e-9,
        "lateral_initial_std": 1e-9,
        "travel_noise": 0.001,
    },
    "still": {
        **_COMMON,
        "kappa_walk": 0.001,
        "travel_noise": 0.001,
        "lateral_walk": 0.001,
        "lateral_initial_std": 0.02,
    },
    "steady": {**_COMMON, "kappa_walk": 0.005, "lateral_initial_std": 0.02},
    "lively": {**_COMMON},
}
"""The four filters of the estimator (overrides of :class:`~mecanum.params.KalmanParams`);
the first is handed out until a fix says otherwise."""

MARGIN = KalmanParams.model_margin
"""Faded log-likelihood lead a model needs over the one handed out to take over: the Kalman
filter's own ``model_margin`` (2)."""

FIRST_FIX_CHI2 = 9.0
"""At the first fix, which has no past to weigh, the likelier model is handed out without
the :data:`MARGIN` when this fix lies beyond this squared Mahalanobis distance (3 dof;
a consistent fix does so 3 % of the time) of the handed-out nominal model's prediction: the
Kalman filter's first-fix rule, at a lower bar (its gate, 16.27, left the nominal model
handed out for a whole fix interval after a first fix 31 mm off on varying slip, the
odometry's own drift, with 10 mm fixes). Measured (``benchmarks/bench_dropin.py``'s drive
and fixes, after the first fix, mean of camera seeds 0-19 / 20-39): varying slip 15.18 /
16.58 mm -> 14.60 / 16.28; no slip 1.62 / 1.12 mm unchanged, constant slip unchanged on
seeds 0-4, 10-14 and 20-39 (at a bar of 6: varying 14.38, no slip 2.08 on seeds 0-19)."""

FORGETTING = KalmanParams.model_forgetting
"""Weight of a model's past log-likelihood after 3 s of time: the Kalman filter's own
``model_forgetting`` and ``FORGETTING_PERIOD_S`` (0.8: with a fix every 3 s, the last ~5
count; :func:`~mecanum.estimation.kalman.score_fade`)."""


class SlipAwareMecanumDrivePoseEstimator:
    """WPILib's ``MecanumDrivePoseEstimator`` interface on the slip-learning Kalman filter.

    ``visionMeasurementStdDevs`` are the fixes' standard deviations (x m, y m, heading rad;
    x and y averaged); ``stateStdDevs`` is accepted for WPILib compatibility but not used:
    the filter's odometry noise grows with wheel travel and is set by ``kalman``
    (:class:`~mecanum.params.KalmanParams`, ``travel_noise`` in m per sqrt(m) here);
    ``gyro_std`` (rad) is the gyro's; ``history_s`` how late a fix may arrive. Without
    ``kalman`` the four models of :data:`MODELS` run and the most likely one is handed out
    (:attr:`model`; by a lead of :data:`MARGIN`); with it, that one filter.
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
        try:
            fl = kinematics.getFrontLeft()
            corners = (
                ("getFrontRight", kinematics.getFrontRight(), 1, -1),
                ("getRearLeft", kinematics.getRearLeft(), -1, 1),
                ("getRearRight", kinematics.getRearRight(), -1, -1),
            )
            L, l = abs(fl.X()), abs(fl.Y())
        except AttributeError:
            raise MecanumError(
                f"kinematics: expected a MecanumDriveKinematics, got {_checks.show(kinematics)}"
            ) from None
        for name, m, sx, sy in corners:
            if abs(m.X() - sx * L) > 1e-9 or abs(m.Y() - sy * l) > 1e-9:
                raise MecanumError(f"kinematics: {name}: expected a symmetric layout (±L, ±l)")
        self._vehicle = VehicleParams(half_wheelbase=L, half_track=l, wheel_radius=1.0)
        self._jp = jacobian_pinv(self._vehicle)  # R_w = 1: wheel positions are metres
        _std_devs("stateStdDevs", stateStdDevs)  # not used (see above), but checked
        sv = _std_devs("visionMeasurementStdDevs", visionMeasurementStdDevs)
        sigmas = _sigmas(sv)
        if kalman is not None and not isinstance(kalman, KalmanParams):
            raise MecanumError(f"kalman: expected a KalmanParams, got {_checks.show(kalman)}")
        if kalman is not None:
            bases = {"given": kalman}
        else:
            bases = {name: KalmanParams(**o) for name, o in MODELS.items()}
        self._params = {name: replace(b, **sigmas) for name, b in bases.items()}
        self._gyro_var = _checks.bounded("gyro_std", gyro_std, 1e-9, 10.0, "rad") ** 2
        self._history = _checks.bounded("history_s", history_s, 1e-3, 3600.0, "s")
        self._fix = np.zeros(FIX_SIZE)
        self._out = np.zeros(3)
        self._bad = {"bad_samples": 0, "bad_fixes": 0}
        self.resetPosition(gyroAngle, wheelPositions, initialPose)

    @staticmethod
    def _positions(wp) -> np.ndarray:
        try:
            return np.array([wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight], dtype=float)
        except (AttributeError, TypeError, ValueError, OverflowError):
            raise MecanumError(
                f"wheelPositions: expected a MecanumDriveWheelPositions, got {_checks.show(wp)}"
            ) from None

    def resetPosition(self, gyroAngle, wheelPositions, pose) -> None:
        """Start again at ``pose`` with these gyro and wheel readings (learned kappa kept).
        Non-finite or out-of-range values are a MecanumError naming the argument (a reset
        is the program's, not a sensor's)."""
        p0 = _checked_pose(_pose_tuple("pose", pose))
        wheels = self._positions(wheelPositions)
        if not _wheels_ok(wheels):
            raise MecanumError("wheelPositions: expected finite wheel positions")
        gyro = _radians("gyroAngle", gyroAngle)
        if not np.isfinite(gyro):
            raise MecanumError("gyroAngle: expected a finite angle")
        self._reset(gyro, wheels, p0)

    def resetPose(self, pose) -> None:
        """Start again at ``pose``, the gyro and wheels reading what they read now (the last
        update's readings; the constructor's or the last reset's before any), as WPILib's."""
        self._reset(*self._raw, _checked_pose(_pose_tuple("pose", pose)))

    def resetTranslation(self, translation) -> None:
        """Move the estimate to ``translation`` (a ``Translation2d``, m), heading kept."""
        try:
            x, y = float(translation.X()), float(translation.Y())  # type: ignore[attr-defined]
        except (AttributeError, TypeError):
            raise MecanumError(
                f"translation: expected a Translation2d, got {_checks.show(translation)}"
            ) from None
        self._reset(*self._raw, _checked_pose((x, y, float(self._pose_of(self._est)[2]))))

    def resetRotation(self, rotation) -> None:
        """Turn the estimate to ``rotation`` (a ``Rotation2d``), position kept."""
        r = _radians("rotation", rotation)
        p = self._pose_of(self._est)
        self._reset(*self._raw, _checked_pose((float(p[0]), float(p[1]), r)))

    def _reset(self, gyro: float, wheels: np.ndarray, p0: tuple[float, float, float]) -> None:
        """Every model restarts at p0 with these raw gyro (rad) and wheel (m) readings."""
        old = getattr(self, "_models", None)
        self._raw = (gyro, wheels.copy())
        self._models = {}
        for name, params in self._params.items():
            est = make_kalman(params, 1.0, 1e-3, self._history, p0, wheels)
            if old is not None:  # what each model learned survives the reset
                est.state[0]["x"][3:7] = old[name].state[0]["x"][3:7]
            self._models[name] = est
        if old is None:
            self._score = dict.fromkeys(self._params, 0.0)
            self._scored = False  # no fix scored yet (kept across resets, as the scores)
            self._active = next(iter(self._params))
        self._last_fix_t = -math.inf  # the filter's clock restarts
        self._est = self._models[self._active]
        self._gyro0 = gyro - p0[2]
        self._t: float | None = None
        self._off_clock = 0  # samples in a row off the clock (behind it, or far ahead)

    def updateWithTime(self, currentTime: float, gyroAngle, wheelPositions):
        """One odometry sample at ``currentTime`` s: returns the estimated ``Pose2d``.

        A sample not after the last one, or more than :data:`MAX_STEP_S` after it, is
        dropped and counted (``bad_samples``); after :data:`REBASE_SAMPLES` such samples in a
        row the clock is taken as reset and the filter goes on from the new time base (one
        timestamp of 1e300 froze the estimate for good)."""
        t = _time("currentTime", currentTime)
        wheels = self._positions(wheelPositions)
        heading = _radians("gyroAngle", gyroAngle) - self._gyro0
        if not (np.isfinite(t) and _wheels_ok(wheels)):
            # a sample that cannot be placed: skipped (the next good one carries the motion)
            self._bad["bad_samples"] += 1
            return self.getEstimatedPosition()
        if self._t is not None and not self._t < t <= self._t + MAX_STEP_S:
            self._off_clock += 1
            self._bad["bad_samples"] += 1
            if self._off_clock < REBASE_SAMPLES:
                return self.getEstimatedPosition()
            # the clock was reset (or jumped for good): the filter's time goes on from here
            self._t0 += t - self._t - NOMINAL_STEP_S
        self._off_clock = 0
        if self._t is None:
            self._t0 = t
        self._t = t
        gyro_ok = bool(np.isfinite(heading) and abs(heading) <= _checks.HEADING_BOUND)
        if not gyro_ok:  # the wheels still count; the heading measurement is missing
            self._bad["bad_samples"] += 1
        self._raw = (heading + self._gyro0 if gyro_ok else self._raw[0], wheels)
        for est in self._models.values():
            kalman_encoder(est, self._jp, t - self._t0 + 1e-3, wheels)
            if gyro_ok:
                kalman_heading(est, heading, self._gyro_var)
        return self.getEstimatedPosition()

    def update(self, gyroAngle, wheelPositions):
        """:meth:`updateWithTime` now, on the robot's clock: robotpy's
        ``wpilib.Timer.getFPGATimestamp()`` when ``wpilib`` is installed (WPILib's own
        ``update`` and the vision libraries' capture timestamps use that clock, so a fix
        stamped by PhotonVision or a Limelight lands where it was captured), else
        ``time.monotonic()`` (then stamp the fixes with that clock, or give both
        :meth:`updateWithTime` and :meth:`addVisionMeasurement` your own)."""
        return self.updateWithTime(_robot_clock()(), gyroAngle, wheelPositions)

    def addVisionMeasurement(self, visionRobotPose, timestamp: float, stdDevs=None) -> None:
        """A fix of the pose taken at ``timestamp`` s (same clock as the updates). A fix
        with a non-finite or out-of-range pose or timestamp, or standard deviations that are
        not finite and positive, is dropped and counted (``bad_fixes``): one such fix made
        the estimate NaN for good. Standard deviations beyond the filter's range
        (:data:`SIGMA_XY_MAX`, :data:`SIGMA_HEADING_MAX`) are taken as its top: robot code
        that gives the heading 9999999 to ignore the camera's heading is followed."""
        z = np.array(_pose_tuple("visionRobotPose", visionRobotPose))
        ts = _time("timestamp", timestamp)
        s = None if stdDevs is None else _std_devs("stdDevs", stdDevs, strict=False)
        if not (
            pose_in_range(z)
            and np.isfinite(ts)
            and (s is None or all(np.isfinite(v) and 0 < v for v in s))
        ):
            self._bad["bad_fixes"] += 1
            return
        if s is not None:  # WPILib's: they stay the vision standard deviations from now on
            self._set_std_devs(s)
        if self._t is None:  # before the first update: no time base yet
            self._bad["bad_fixes"] += 1
            return
        t = ts - self._t0 + 1e-3
        put_fix(self._fix, t, *z)
        # the past fades by FORGETTING per 3 s of time, not per fix: at 10
        # fixes a second a fade per fix would leave half a second of memory, and chance
        # leads of a few fixes would hand out a learner on a floor that does not slip
        age = t - self._last_fix_t
        fade = score_fade(FORGETTING, age)
        self._last_fix_t = max(t, self._last_fix_t)
        scored = {name: _log_likelihood(est, t, z) for name, est in self._models.items()}
        for name, est in self._models.items():
            est.cfg[0]["change_chi2"] = change_threshold(self._params[name].change_chi2, age)
        verdict = {name: kalman_fix(est, self._jp, self._fix) for name, est in self._models.items()}
        # a fix the model handed out refused (an outlier, until fixes agree it is not)
        # scores each model with its distance counted up to the gate only: it votes by the
        # models' spread, not for the widest; one it used counts whole
        refused = verdict[self._active] == 1
        for name, ll in scored.items():
            if ll is not None:
                self._score[name] = fade * self._score[name] + ll[1 if refused else 0]
        best = max(self._score, key=self._score.__getitem__)
        margin = MARGIN
        if not self._scored and scored[self._active] is not None:
            self._scored = True
            # the first fix has no past to weigh: one the model handed out (the nominal)
            # predicted poorly hands out the likelier model without the margin
            if scored[self._active][2] > FIRST_FIX_CHI2:
                margin = 0.0
        if best != self._active and self._score[best] > self._score[self._active] + margin:
            # hand the difference to the new model's output smoothing
            before = self._pose_of(self._est)
            self._active, self._est = best, self._models[best]
            self._est.state[0]["out"] += before - self._pose_of(self._est)

    def setVisionMeasurementStdDevs(self, visionMeasurementStdDevs) -> None:
        """The fixes' standard deviations from now on (x m, y m, heading rad; x and y
        averaged), as WPILib's; kept across resets."""
        self._set_std_devs(_std_devs("visionMeasurementStdDevs", visionMeasurementStdDevs))

    def _set_std_devs(self, s: list[float]) -> None:
        sig = _sigmas(s)
        self._params = {name: replace(p, **sig) for name, p in self._params.items()}
        for est in self._models.values():
            cfg = est.cfg[0]
            cfg["r_xy"] = sig["fix_sigma_xy"] ** 2
            cfg["r_heading"] = sig["fix_sigma_heading"] ** 2

    def sampleAt(self, timestamp: float):
        """The estimated ``Pose2d`` at ``timestamp`` s (the updates' clock), as WPILib's:
        the filter's state there (every fix captured up to then applied), interpolated
        between the updates around it and clamped to the history kept; at or after the last
        update, :meth:`getEstimatedPosition`. None before the first update since a reset."""
        ts = _time("timestamp", timestamp)
        if self._t is None or not np.isfinite(ts):
            return None
        if ts >= self._t:
            return self.getEstimatedPosition()
        ring = self._est.ring
        row = np.empty(ring.v.shape[1])
        ring_interpolate(ring, ts - self._t0 + 1e-3, row)
        x, y, h = (float(v) for v in row[KRow.X : KRow.X + 3])
        g = self._geo
        return g.Pose2d(x, y, g.Rotation2d(h))

    def _pose_of(self, est) -> np.ndarray:
        kalman_estimate(est, self._out)
        return self._out.copy()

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
        """Fixes used, refused by the gate, too late for the history, ... (of the model
        handed out), and the samples and fixes dropped as bad input (``bad_samples``,
        ``bad_fixes``)."""
        return {**record_dict(self._est.counters), **self._bad}

    @property
    def model(self) -> str:
        """The model handed out: ``"nominal"``, ``"still"``, ``"steady"`` or ``"lively"``
        (:data:`MODELS`), or ``"given"`` with ``kalman=``."""
        return self._active


WHEEL_BOUND = 1e9
"""|wheel position| above this (m) is out of range."""

MAX_STEP_S = 60.0
"""Largest time (s) between two odometry samples; a sample further ahead is off the clock."""

REBASE_SAMPLES = 10
"""Samples in a row off the clock after which it is taken as reset."""

NOMINAL_STEP_S = 0.02
"""The step (s) the filter's time advances by at a clock reset (WPILib's 20 ms loop)."""

SIGMA_XY_MAX = 1e3
"""Largest fix standard deviation in x and y the filter takes (m, the top of
``kalman.fix_sigma_xy``); a larger one is taken as this (the fix's position is ignored)."""

SIGMA_HEADING_MAX = 10.0
"""Largest fix heading standard deviation the filter takes (rad, the top of
``kalman.fix_sigma_heading``); a larger one, as robot code's 9999999 for "ignore the
camera's heading", is taken as this (it was a dropped fix: every fix, for such a program)."""


def _sigmas(s: list[float]) -> dict[str, float]:
    """The filter's fix_sigma_xy and fix_sigma_heading for standard deviations s (x m, y m,
    heading rad; x and y averaged), each clamped into the filter's range."""
    xy = min(max(0.5 * (s[0] + s[1]), 1e-9), SIGMA_XY_MAX)
    return {"fix_sigma_xy": xy, "fix_sigma_heading": min(max(s[2], 1e-9), SIGMA_HEADING_MAX)}


def _robot_clock():
    """The clock :meth:`SlipAwareMecanumDrivePoseEstimator.update` reads (s): robotpy's FPGA
    timestamp when ``wpilib`` imports (on a robot and in robotpy's simulation), else
    ``time.monotonic`` (a monotonic clock had WPILib's estimator and the cameras' timestamps
    on different clocks: every fix late or from the future)."""
    try:
        import wpilib  # robotpy-wpilib: not a dependency of this package
    except ImportError:
        return time.monotonic
    return wpilib.Timer.getFPGATimestamp


def _checked_pose(p0: tuple[float, float, float]) -> tuple[float, float, float]:
    """A reset's pose, or a MecanumError when it is not finite and within range."""
    if not pose_in_range(np.array(p0)):
        bound = _checks.POSE_BOUND
        raise MecanumError(f"pose: expected a finite pose within {bound:g} m, got {p0}")
    return p0


def _time(name: str, value: object) -> float:
    """A timestamp, s: a number (non-finite passes: the caller counts it), else a
    MecanumError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise MecanumError(f"{name}: expected a time in seconds, got {_checks.show(value)}")
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _radians(name: str, rotation: object) -> float:
    try:
        return float(rotation.radians())  # type: ignore[attr-defined]
    except (AttributeError, TypeError):
        raise MecanumError(f"{name}: expected a Rotation2d, got {_checks.show(rotation)}") from None


def _pose_tuple(name: str, pose: object) -> tuple[float, float, float]:
    try:
        return (float(pose.X()), float(pose.Y()), _radians(name, pose.rotation()))  # type: ignore[attr-defined]
    except (AttributeError, TypeError):
        raise MecanumError(f"{name}: expected a Pose2d, got {_checks.show(pose)}") from None


def _std_devs(name: str, value: object, strict: bool = True) -> list[float]:
    """Three standard deviations (x m, y m, heading rad). ``strict``: each finite and
    positive, else a MecanumError (the constructor's); otherwise only three numbers (a fix's:
    a bad value drops the fix, counted)."""
    try:
        s = [float(v) for v in value]  # type: ignore[union-attr]
    except (TypeError, ValueError, OverflowError):
        raise MecanumError(f"{name}: expected 3 numbers, got {_checks.show(value)}") from None
    if len(s) != 3:
        raise MecanumError(f"{name}: expected 3 numbers (x, y, heading), got {len(s)}")
    if strict and not all(math.isfinite(v) and 0.0 < v for v in s):
        raise MecanumError(f"{name}: expected 3 finite positive numbers, got {s}")
    return s


def _wheels_ok(w: np.ndarray) -> bool:
    return bool(np.isfinite(w).all() and (np.abs(w) <= WHEEL_BOUND).all())


def _log_likelihood(est, t: float, z: np.ndarray) -> tuple[float, float, float] | None:
    """(log N(z; x, P_pose + R), the same with the squared distance counted only up to the
    filter's gate, the squared distance) of the fix z (3,) at capture time t under the
    filter's state at t (the history row at or before t, moved on to t; up to a constant:
    the filter's own, :func:`~mecanum.estimation.kalman.log_likelihood`), or None when t is
    outside its history."""
    ring = est.ring
    j = ring_at_or_before(ring, t)
    if j < 0:
        return None
    row = ring.v[ring_slot(ring, j)]
    p = row[KRow.P : KRow.P + NX * NX].reshape(NX, NX).copy()
    off = np.zeros(3)
    capture_offset(ring, j, t, KRow.X, off)  # the motion from the row to t
    nu = z - off - row[KRow.X : KRow.X + 3]
    nu[2] = wrap_angle(float(nu[2]))
    sinv = np.empty((3, 3))
    ll = log_likelihood(est.cfg[0], p, nu, np.empty((3, 3)), sinv)
    if ll <= -1e299:
        return None
    # counted up to the gate, a fix beyond it scores as the gate's edge: an outlier every
    # model misses scores the models by their spread alone, and one that only the vaguer
    # models explain still gives them the lead
    d2 = float(nu @ sinv @ nu)
    return float(ll), float(ll) + 0.5 * max(0.0, d2 - float(est.cfg[0]["gate_chi2"])), d2


__all__ = ["SlipAwareMecanumDrivePoseEstimator"]
