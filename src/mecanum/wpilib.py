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
1.79 / 5.95). With ``smoothing_s`` > 0 a switch hands the difference of the two estimates
to the output smoothing, so the estimate does not jump (the figures of this docstring were
measured with ``stateStdDevs=None`` and ``smoothing_s=0.05``: ``benchmarks/bench_dropin.py``'s
main table; what ``stateStdDevs`` mean is :class:`SlipAwareMecanumDrivePoseEstimator`'s and
docs/wpilib.md's).

A robot loop of any period: the output smoothing decays over the time between updates
(``smoothing_s`` at 1 ms or at WPILib's 20 ms; it was counted in samples of 1 ms, so a 20 ms loop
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
from .estimation.bank import (
    Bank,
    bank_fix,
    bank_hand_out,
    bank_sample,
    bank_update,
    fix_ok,
    model_view,
    new_bank,
    set_std_devs,
    warm_args,
)
from .estimation.kalman import Kalman, make_kalman
from .estimation.wpilib import wpimath_modules
from .kinematics import jacobian_pinv
from .layout import record_dict
from .params import KalmanParams, VehicleParams
from .sensors import STEP_MARGIN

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

WPILIB_GATE_CHI2 = 40.0
"""The fix gate (squared Mahalanobis distance, 3 dof) with WPILib's semantics
(``stateStdDevs`` given): robot code's vision standard deviations are a tuning knob, often
a third of the camera's real noise, and at the filter's own gate (16.27, 0.1 % of
consistent fixes) a tenth of such fixes were refused where WPILib's estimator takes them
all; at 40 (2e-8 of consistent fixes, 6.3 sigma in one axis) a 1 m outlier of a camera
told 3 cm is still refused (d² ~ 1e3)."""

CHANGE_PERIOD_S = 3.0
"""The change detector's false alarms (``change_chi2``'s 1 % of consistent fixes) are
counted per this time of fixes, s, not per fix
(:func:`~mecanum.estimation.kalman.change_threshold`): at 1 % per fix a 10 Hz camera reset
the learned factors a few times a run."""

FORGETTING = KalmanParams.model_forgetting
"""Weight of a model's past log-likelihood after 3 s of time: the Kalman filter's own
``model_forgetting`` and ``FORGETTING_PERIOD_S`` (0.8: with a fix every 3 s, the last ~5
count; :func:`~mecanum.estimation.kalman.score_fade`)."""


MAX_WHEEL_SPEED = 15.0
"""Default ``max_wheel_speed``, m/s of wheel surface: the vehicle's default wheel-speed
limit (15 rad/s) at the drop-in's unit wheel radius, above any FRC robot's top speed; the
step bound is :data:`~mecanum.sensors.STEP_MARGIN` (10) times it: 3 m per 20 ms loop."""

STEP_SLACK_M = 0.01
"""Slack of the wheels' step bound, m: a few counts of a coarse encoder (a 42-count-per-rev
motor encoder through 8:1 gearing on a 0.0508 m wheel reads 2π·0.0508/336 = 0.95 mm a
count)."""


class SlipAwareMecanumDrivePoseEstimator:
    """WPILib's ``MecanumDrivePoseEstimator`` interface on a bank of slip-learning Kalman
    filters (:mod:`mecanum.estimation.bank`).

    ``stateStdDevs`` (x m, y m, heading rad) mean what they mean in WPILib, the trust in the
    odometry: at a fix each model's pose variances are at least stateStdDev x visionStdDev
    per axis (the variance for which the filter's gain is WPILib's steady-state gain
    q / (q + sqrt(q r))), on top of what the filter knows of its own drift (its travel
    noise, ``kalman``'s ``travel_noise`` in m per sqrt(m) here); between fixes the heading
    follows the gyro (a measurement of standard deviation ``gyro_std`` at every update).
    A learner is handed out only when it has also predicted the fixes clearly closer than
    the nominal model (:data:`~mecanum.estimation.bank.ERROR_LEAD`), which then makes
    WPILib's corrections. ``stateStdDevs=None`` (an extension) leaves the filters' own
    odometry model alone and hands out the likeliest model. ``visionMeasurementStdDevs``
    are the fixes' standard deviations, x, y and heading each its own (per measurement
    too: ``addVisionMeasurement(pose, t, stdDevs)``, which, as in WPILib, stay from then
    on). ``gyro_std`` (rad) is the gyro's; ``history_s`` how late a fix may arrive;
    ``smoothing_s`` (s, default 0: as WPILib's, the estimate takes each fix at once) the
    time constant over which a fix's correction, or a change of model, is handed out
    instead (0.05 s: no jump for a closed loop to react to). ``max_wheel_speed`` (m/s of
    wheel surface, default :data:`MAX_WHEEL_SPEED`) bounds a wheel position's plausible
    step: beyond 10 x ``max_wheel_speed`` x the time since the last accepted update, plus
    :data:`STEP_SLACK_M`, the update is dropped (see :meth:`updateWithTime`).
    Without ``kalman`` the four models of :data:`MODELS` run and the most likely one is
    handed out (:attr:`model`; by a lead of :data:`MARGIN`); with it, that one filter.

    Every kernel is compiled (or loaded from the cache) when the estimator is constructed
    (``warmup=False`` defers it to :meth:`warmup`), so no update or fix compiles.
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
        smoothing_s: float = 0.0,
        max_wheel_speed: float = MAX_WHEEL_SPEED,
        warmup: bool = True,
    ) -> None:
        self._geo = wpimath_modules("SlipAwareMecanumDrivePoseEstimator")[1]
        self._Pose2d = self._geo.Pose2d
        self._Rotation2d = self._geo.Rotation2d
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
        speed = _checks.bounded("max_wheel_speed", max_wheel_speed, 1e-3, 1e12, "m/s")
        self._vehicle = VehicleParams(
            half_wheelbase=L, half_track=l, wheel_radius=1.0, wheel_speed_limit=speed
        )
        self._jp = jacobian_pinv(self._vehicle)  # R_w = 1: wheel positions are metres
        self._state_std = None if stateStdDevs is None else _std_devs("stateStdDevs", stateStdDevs)
        self._vision_std = _std_devs("visionMeasurementStdDevs", visionMeasurementStdDevs)
        if kalman is not None and not isinstance(kalman, KalmanParams):
            raise MecanumError(f"kalman: expected a KalmanParams, got {_checks.show(kalman)}")
        if kalman is not None:
            bases = {"given": kalman}
        else:
            tau = _checks.bounded("smoothing_s", smoothing_s, 0.0, 10.0, "s")
            bases = {
                name: KalmanParams(**{**o, "output_time_constant": tau})
                for name, o in MODELS.items()
            }
        sig = _sigmas(self._vision_std)
        if self._state_std is not None and kalman is None:
            sig["gate_chi2"] = WPILIB_GATE_CHI2
        self._params = {name: replace(b, **sig) for name, b in bases.items()}
        self._names = tuple(self._params)
        self._gyro_var = _checks.bounded("gyro_std", gyro_std, 1e-9, 10.0, "rad") ** 2
        self._history = _checks.bounded("history_s", history_s, 1e-3, 3600.0, "s")
        self._bank: Bank | None = None
        self.resetPosition(gyroAngle, wheelPositions, initialPose)
        if warmup:
            self.warmup()

    def warmup(self) -> float:
        """Compile (or load from the cache) every kernel the estimator calls; returns the
        seconds it took. One line on stderr when something had to be compiled."""
        from . import _jit

        return _jit.warm("the drop-in's kernels", warm_args(self._bank, self._jp))

    @staticmethod
    def _positions(wp) -> np.ndarray:
        try:
            return np.array([wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight], dtype=float)
        except (AttributeError, TypeError, ValueError, OverflowError):
            raise MecanumError(
                f"wheelPositions: expected a MecanumDriveWheelPositions, got {_checks.show(wp)}"
            ) from None

    @property
    def _raw(self) -> tuple[float, np.ndarray]:
        h = self._bank.head[0]
        return float(h["raw_gyro"]), np.array(h["raw_wheels"])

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
        self._reset(*self._raw, _checked_pose((x, y, float(self._out[2]))))

    def resetRotation(self, rotation) -> None:
        """Turn the estimate to ``rotation`` (a ``Rotation2d``), position kept."""
        r = _radians("rotation", rotation)
        p = self._out
        self._reset(*self._raw, _checked_pose((float(p[0]), float(p[1]), r)))

    def _reset(self, gyro: float, wheels: np.ndarray, p0: tuple[float, float, float]) -> None:
        """Every model restarts at p0 with these raw gyro (rad) and wheel (m) readings; what
        each model learned (its factors), the scores, the model handed out and the
        bad-input counts survive."""
        old = self._bank
        filters = [
            make_kalman(params, 1.0, 1e-3, self._history, p0, wheels)
            for params in self._params.values()
        ]
        if old is not None:
            for m, f in enumerate(filters):
                f.state[0]["x"][3:7] = old.models["state"][m]["x"][3:7]
        bank = new_bank(filters, STEP_MARGIN * self._vehicle.wheel_speed_limit, STEP_SLACK_M)
        h = bank.head[0]
        if old is not None:
            oh = old.head[0]
            for name in ("active", "scored", "score", "sq_error", "bad_samples", "bad_fixes"):
                h[name] = oh[name]
        h["margin"] = MARGIN
        h["first_fix_chi2"] = FIRST_FIX_CHI2
        h["forgetting"] = FORGETTING
        h["change_period"] = CHANGE_PERIOD_S
        # with WPILib's semantics the nominal model is WPILib's estimator: another is handed
        # out only when it also predicted the fixes closer (never worse than WPILib's)
        h["error_rule"] = self._state_std is not None
        h["max_step"] = MAX_STEP_S
        h["rebase_samples"] = REBASE_SAMPLES
        h["nominal_step"] = NOMINAL_STEP_S
        h["wheel_bound"] = WHEEL_BOUND
        h["gyro0"] = gyro - p0[2]
        h["gyro_var"] = self._gyro_var
        h["raw_gyro"] = gyro
        h["raw_wheels"] = wheels
        h["change_base"][: len(filters)] = [p.change_chi2 for p in self._params.values()]
        self._bank = bank
        self._arrays = (bank.models, bank.ring_t, bank.ring_v, bank.ring_idx, bank.head)
        self._out = h["out"]
        self._set_std_devs(self._vision_std)
        bank_hand_out(*self._arrays)

    def updateWithTime(self, currentTime: float, gyroAngle, wheelPositions):
        """One odometry sample at ``currentTime`` s: returns the estimated ``Pose2d``.

        A sample not after the last one, or more than :data:`MAX_STEP_S` after it, is
        dropped and counted (``bad_samples``); after :data:`REBASE_SAMPLES` such samples in a
        row the clock is taken as reset and the filter goes on from the new time base (one
        timestamp of 1e300 froze the estimate for good). A non-finite wheel position is a
        dropped sample, a non-finite gyro a missing heading measurement (both counted).

        A wheel position that moved more than the wheel can since the last update used,
        |Δd| > 10·``max_wheel_speed``·Δt + :data:`STEP_SLACK_M` (Δt the time since that
        update; :func:`mecanum.sensors.check_step`), drops the update as a non-finite one
        does (counted in ``bad_samples``; the next update used carries the motion, so a
        one-update glitch costs nothing once the reading is back: one 1e5 m glitch was
        1e5 m of travel). A wheel that stays off by a jump, going on consistently from
        there (an encoder re-zeroed or wrapped without :meth:`resetPosition`), drops
        :data:`~mecanum.sensors.REZERO_SAMPLES` updates and is then re-zeroed: the jump is
        dropped, the motion read since counts. Re-zero the encoders the WPILib way, with
        :meth:`resetPosition` and the new readings: the update after a reset, as the
        first after construction, is taken as it comes."""
        t = currentTime if type(currentTime) is float else _time("currentTime", currentTime)
        try:
            fl = float(wheelPositions.frontLeft)
            fr = float(wheelPositions.frontRight)
            rl = float(wheelPositions.rearLeft)
            rr = float(wheelPositions.rearRight)
        except (AttributeError, TypeError, ValueError, OverflowError):
            raise MecanumError(
                "wheelPositions: expected a MecanumDriveWheelPositions, got "
                + _checks.show(wheelPositions)
            ) from None
        _, x, y, h = bank_update(
            *self._arrays, self._jp, t, fl, fr, rl, rr, _radians("gyroAngle", gyroAngle)
        )
        return self._Pose2d(x, y, self._Rotation2d(h))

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
        the estimate NaN for good. ``stdDevs`` (x m, y m, heading rad), as in WPILib, are
        the vision standard deviations from this fix on. Standard deviations beyond the
        filter's range (:data:`SIGMA_XY_MAX`, :data:`SIGMA_HEADING_MAX`) are taken as its
        top: robot code that gives the heading 9999999 to ignore the camera's heading is
        followed."""
        x, y, th = _pose_tuple("visionRobotPose", visionRobotPose)
        ts = timestamp if type(timestamp) is float else _time("timestamp", timestamp)
        if stdDevs is not None:
            s = _std_devs("stdDevs", stdDevs, strict=False)
            if not (fix_ok(x, y, th, ts) and all(math.isfinite(v) and 0 < v for v in s)):
                self._bank.head[0]["bad_fixes"] += 1
                return
            self._set_std_devs(s)
        bank_fix(*self._arrays, self._jp, x, y, th, ts)

    def setVisionMeasurementStdDevs(self, visionMeasurementStdDevs) -> None:
        """The fixes' standard deviations from now on (x m, y m, heading rad), as WPILib's;
        kept across resets."""
        self._set_std_devs(_std_devs("visionMeasurementStdDevs", visionMeasurementStdDevs))

    def _set_std_devs(self, s: list[float]) -> None:
        self._vision_std = list(s)
        set_std_devs(
            self._bank.models,
            len(self._params),
            float(s[0]),
            float(s[1]),
            float(s[2]),
            SIGMA_XY_MAX,
            SIGMA_HEADING_MAX,
            self._pose_floor(s),
        )

    def _pose_floor(self, s: list[float]) -> np.ndarray:
        """stateStdDev x visionStdDev per axis (m², m², rad²; the vision ones clamped as
        the filter takes them), or zeros without ``stateStdDevs``."""
        if self._state_std is None:
            return np.zeros(3)
        top = (SIGMA_XY_MAX, SIGMA_XY_MAX, SIGMA_HEADING_MAX)
        return np.array(
            [q * min(max(v, 1e-9), m) for q, v, m in zip(self._state_std, s, top, strict=True)]
        )

    def sampleAt(self, timestamp: float):
        """The estimated ``Pose2d`` at ``timestamp`` s (the updates' clock), as WPILib's:
        the filter's state there (every fix captured up to then applied), interpolated
        between the updates around it and clamped to the history kept; at or after the last
        update, :meth:`getEstimatedPosition`. None before the first update since a reset."""
        ts = _time("timestamp", timestamp)
        h = self._bank.head[0]
        if not h["started"] or not np.isfinite(ts):
            return None
        if ts >= h["t"]:
            return self.getEstimatedPosition()
        found, x, y, th = bank_sample(*self._arrays[1:], ts)
        if not found:  # pragma: no cover - started implies a history row
            return None
        return self._Pose2d(x, y, self._Rotation2d(th))

    def getEstimatedPosition(self):
        """The estimated ``Pose2d`` (metres, heading as a ``Rotation2d``)."""
        o = self._out
        return self._Pose2d(float(o[0]), float(o[1]), self._Rotation2d(float(o[2])))

    @property
    def _models(self) -> dict[str, Kalman]:
        """Each model's filter record, by name (views into the bank)."""
        return {name: model_view(self._bank, m) for m, name in enumerate(self._names)}

    @property
    def _est(self) -> Kalman:
        """The filter record of the model handed out (views into the bank)."""
        return model_view(self._bank, int(self._bank.head[0]["active"]))

    @property
    def kappa(self) -> np.ndarray:
        """The learned effective-radius factor of each wheel (FL, FR, RL, RR)."""
        return self._est.state[0]["x"][3:7].copy()

    def load_calibration(self, path) -> None:
        """Start from a calibration file (:mod:`mecanum.calibration`: ``mecanum calibrate``'s
        fit or a run's learned kappa): every slip-learning model takes its kappa and, where
        the file has one, its kappa covariance as the start of its own; the nominal model
        holds its kappa (the nominal factors, as it holds 1 without one). Learned since is
        replaced; the pose is left alone. A bad file is a MecanumError naming the field."""
        from . import calibration

        cal = calibration.load(path)
        held = replace(cal, kappa_covariance=None)
        for m, name in enumerate(self._names):
            calibration.apply(model_view(self._bank, m), held if name == "nominal" else cal)
        bank_hand_out(*self._arrays)

    @property
    def counters(self) -> dict[str, int]:
        """Fixes used, refused by the gate, too late for the history, ... (of the model
        handed out), and the samples and fixes dropped as bad input (``bad_samples``,
        ``bad_fixes``)."""
        h = self._bank.head[0]
        bad = {"bad_samples": int(h["bad_samples"]), "bad_fixes": int(h["bad_fixes"])}
        return {**record_dict(self._est.counters), **bad}

    @property
    def model(self) -> str:
        """The model handed out: ``"nominal"``, ``"still"``, ``"steady"`` or ``"lively"``
        (:data:`MODELS`), or ``"given"`` with ``kalman=``."""
        return self._names[int(self._bank.head[0]["active"])]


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
    heading rad; x and y averaged), each clamped into the filter's range: the parameters a
    model is made from (each model's x and y variances are then set apart,
    :func:`~mecanum.estimation.bank.set_std_devs`)."""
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


__all__ = ["SlipAwareMecanumDrivePoseEstimator"]
