"""The robotpy drop-in: WPILib's method names and types, learning slip, late fixes."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mecanum.errors import MecanumError

pytest.importorskip("wpimath")

from wpimath.estimator import MecanumDrivePoseEstimator
from wpimath.geometry import Pose2d, Rotation2d, Translation2d
from wpimath.kinematics import MecanumDriveKinematics, MecanumDriveWheelPositions

from mecanum.params import KalmanParams
from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

KIN = MecanumDriveKinematics(
    Translation2d(0.3, 0.25),
    Translation2d(0.3, -0.25),
    Translation2d(-0.3, 0.25),
    Translation2d(-0.3, -0.25),
)


def _learner(std) -> SlipAwareMecanumDrivePoseEstimator:
    """The drop-in at rest at the origin with the filters' own odometry model
    (``stateStdDevs=None``) and fixes of standard deviation ``std`` (one number for all
    three, or three)."""
    stds = (std,) * 3 if isinstance(std, float) else tuple(std)
    return SlipAwareMecanumDrivePoseEstimator(
        KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), stateStdDevs=None, visionMeasurementStdDevs=stds
    )


def _wp(d: float) -> MecanumDriveWheelPositions:
    w = MecanumDriveWheelPositions()
    w.frontLeft = w.frontRight = w.rearLeft = w.rearRight = d
    return w


def _drive(est, slip: float, seconds: float, fix_every: float = 1.0):
    """Straight ahead at 0.5 m/s on wheels that slip by ``slip``; exact fixes."""
    n = round(seconds / 0.01)
    for i in range(1, n + 1):
        t = i * 0.01
        wheels = 0.5 * t  # what the encoders report
        true_x = (1.0 - slip) * wheels
        est.updateWithTime(t, Rotation2d(0.0), _wp(wheels))
        if i % round(fix_every / 0.01) == 0:
            est.addVisionMeasurement(Pose2d(true_x, 0.0, Rotation2d(0.0)), t)
    return true_x


def test_same_api_and_no_slip_means_odometry() -> None:
    ours = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d())
    theirs = MecanumDrivePoseEstimator(
        KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), (0.1, 0.1, 0.1), (0.45, 0.45, 0.45)
    )
    for est in (ours, theirs):
        for i in range(1, 101):
            est.updateWithTime(i * 0.01, Rotation2d(0.0), _wp(0.005 * i))
    a, b = ours.getEstimatedPosition(), theirs.getEstimatedPosition()
    assert isinstance(a, Pose2d)
    assert a.X() == pytest.approx(b.X(), abs=1e-9) == pytest.approx(0.5)
    assert a.Y() == pytest.approx(0.0, abs=1e-12)


def test_it_learns_the_slip_and_stops_drifting() -> None:
    est = _learner(0.005)
    true_x = _drive(est, 0.1, 12.0)
    np.testing.assert_allclose(est.kappa, 0.9, atol=0.02)  # 1 - slip on every wheel
    # between fixes the estimate now follows the true pose: 0.9 s after the last fix
    for i in range(1, 91):
        t = 12.0 + i * 0.01
        est.updateWithTime(t, Rotation2d(0.0), _wp(0.5 * t))
    assert est.getEstimatedPosition().X() == pytest.approx(0.9 * 0.5 * (12.0 + 0.9), abs=0.01)
    assert true_x == pytest.approx(0.9 * 6.0)
    assert est.counters["fixes_used"] == 12


def test_a_late_fix_is_applied_at_its_timestamp_and_reset_keeps_kappa() -> None:
    def run(fix_time: float | None) -> tuple[float, SlipAwareMecanumDrivePoseEstimator]:
        est = _learner(0.005)
        for i in range(1, 301):
            est.updateWithTime(i * 0.01, Rotation2d(0.0), _wp(0.005 * i))
            if i == 200 and fix_time is not None:  # at t = 2 s, a fix taken at 1 s
                est.addVisionMeasurement(Pose2d(0.45, 0.0, Rotation2d(0.0)), fix_time)
        return est.getEstimatedPosition().X(), est

    x_none, _ = run(None)
    x_late, est = run(1.0)
    assert x_none == pytest.approx(1.5, abs=1e-9)
    # the fix says the vehicle made 0.45 m of the 0.5 m the wheels reported by 1 s: the
    # filter corrects the pose *and* learns kappa < 1, so by 3 s it is near 0.9 x 1.5 m
    assert 1.30 < x_late < 1.46
    assert np.all(est.kappa < 0.99)
    est.resetPosition(Rotation2d(1.0), _wp(0.0), Pose2d(2.0, 3.0, Rotation2d(0.5)))
    p = est.getEstimatedPosition()
    assert (p.X(), p.Y(), p.rotation().radians()) == pytest.approx((2.0, 3.0, 0.5))
    assert np.all(est.kappa < 0.99)  # what it learned survives the reset
    assert math.isfinite(x_late)


def test_an_asymmetric_layout_is_refused() -> None:
    kin = MecanumDriveKinematics(
        Translation2d(0.3, 0.25),
        Translation2d(0.3, -0.2),
        Translation2d(-0.3, 0.25),
        Translation2d(-0.3, -0.25),
    )
    with pytest.raises(MecanumError, match="symmetric"):
        SlipAwareMecanumDrivePoseEstimator(kin, Rotation2d(0.0), _wp(0.0), Pose2d())


def _drive_slips(est, slips, sigma: float, seed: int = 0) -> list[str]:
    """Straight ahead at 0.5 m/s through (slip, seconds) pieces, a fix every 1 s with
    noise ``sigma`` (m); the model handed out after each fix."""
    rng = np.random.default_rng(seed)
    x = wheels = 0.0
    k, models = 0, []
    for slip, seconds in slips:
        for _ in range(round(seconds / 0.01)):
            k += 1
            wheels += 0.005
            x += (1.0 - slip) * 0.005
            est.updateWithTime(k * 0.01, Rotation2d(0.0), _wp(wheels))
            if k % 100 == 0:
                z = Pose2d(x + sigma * rng.standard_normal(), sigma * rng.standard_normal(), 0.0)
                est.addVisionMeasurement(z, k * 0.01)
                models.append(est.model)
    return models


def test_the_fixes_choose_the_model() -> None:
    """Constant slip seen through 10 mm fixes: the still model explains them best (the
    others chase their noise). No slip, then a wheel that starts slipping by 30 % mid-run,
    exact fixes: the nominal model (factors held at 1) while the floor does not slip, the
    lively one from the second fix after the step on (the first, refused by the model
    handed out, scores only up to the gate: it could be an outlier; the second agrees with
    it and counts whole). Slip that keeps growing (1 % per second): neither the nominal
    nor the still one."""
    est = _learner(0.01)
    assert _drive_slips(est, [(0.05, 20.0)], 0.01)[-10:] == ["still"] * 10
    est = _learner(0.005)
    models = _drive_slips(est, [(0.0, 10.0), (0.3, 10.0)], 0.0)
    assert models[:11] == ["nominal"] * 11 and models[11:] == ["lively"] * 9
    est = _learner(0.01)
    models = _drive_slips(est, [(0.01 * k, 1.0) for k in range(30)], 0.01)
    assert not {"nominal", "still"} & set(models[-20:])
    given = SlipAwareMecanumDrivePoseEstimator(
        KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), kalman=KalmanParams()
    )
    assert set(_drive_slips(given, [(0.3, 3.0)], 0.0)) == {"given"}


def _first_fix_model(dx: float, dy: float) -> str:
    """The model handed out after one fix, told 10 mm, that lies (dx, dy) m off the
    odometry's pose after 3 s straight ahead at 0.5 m/s (no fix before)."""
    est = _learner(0.01)
    for k in range(1, 301):
        est.updateWithTime(k * 0.01, Rotation2d(0.0), _wp(0.005 * k))
    est.addVisionMeasurement(Pose2d(1.5 + dx, dy, Rotation2d(0.0)), 3.0)
    return est.model


def test_a_first_fix_the_nominal_model_did_not_expect_hands_out_a_learner(monkeypatch) -> None:
    """The first fix has no past to weigh: one 33.5 mm off the odometry (d^2 = 11.25 > 9
    against the nominal model's own prediction, 10 mm fixes), which a learner explains
    better by less than the margin, hands that learner out at once; held to the margin,
    the nominal model stayed (a whole fix interval of drift on a slipping floor). One 25 mm
    off (d^2 6.25, within the bar) keeps the nominal model."""
    import mecanum.wpilib as dropin

    assert _first_fix_model(-0.015, 0.03) != "nominal"
    assert _first_fix_model(-0.015, 0.02) == "nominal"
    monkeypatch.setattr(dropin, "FIRST_FIX_CHI2", math.inf)
    assert _first_fix_model(-0.015, 0.03) == "nominal"


def _kappa_resets_at_10_hz(seed: int = 3) -> int:
    """Straight ahead at 0.5 m/s on wheels slipping 5 %, 30 s, a 10 mm fix at 10 Hz: the
    factor resets of the model handed out."""
    rng = np.random.default_rng(seed)
    est = _learner(0.01)
    for k in range(1, 1501):
        t = 0.02 * k
        est.updateWithTime(t, Rotation2d(0.0), _wp(0.5 * t))
        if k % 5 == 0:
            x, y = 0.95 * 0.5 * t + 0.01 * rng.standard_normal(), 0.01 * rng.standard_normal()
            est.addVisionMeasurement(Pose2d(x, y, Rotation2d(0.01 * rng.standard_normal())), t)
    return est.counters["kappa_resets"]


def test_a_10_hz_camera_does_not_reset_the_learned_slip_by_chance(monkeypatch) -> None:
    """300 consistent fixes in 30 s: at 1 % false alarms per fix the change detector reset
    the learned factors a few times a run; at 1 % per 3 s, about once in ten runs."""
    import mecanum.wpilib as dropin

    assert _kappa_resets_at_10_hz() == 0
    monkeypatch.setattr(dropin, "CHANGE_PERIOD_S", 1e-9)  # false alarms per fix
    assert _kappa_resets_at_10_hz() >= 2


@pytest.mark.parametrize("what", ["wheel", "gyro", "fix", "fix_std0", "fix_stdnan", "fix_far"])
def test_one_bad_reading_or_fix_never_poisons_it(what: str) -> None:
    """One NaN wheel position or gyro angle, one NaN or 1e200 m fix, or zero / NaN standard
    deviations: dropped and counted; the estimate stays on the true path (each made it NaN
    for good; WPILib's own estimator survives the NaN gyro only)."""
    e = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0), _wp(0.0), Pose2d())
    nan = float("nan")
    for i in range(1, 3001):
        t, d = i * 1e-3, i * 1e-3 * 0.5
        w = _wp(nan) if (what == "wheel" and i == 1000) else _wp(d)
        g = Rotation2d(nan) if (what == "gyro" and i == 1000) else Rotation2d(0)
        e.updateWithTime(t, g, w)
        if i % 500 == 0:
            pose, std = Pose2d(d, 0, Rotation2d(0)), None
            if i == 1000:
                pose = {
                    "fix": Pose2d(nan, 0, Rotation2d(0)),
                    "fix_far": Pose2d(1e200, 0, Rotation2d(0)),
                }.get(what, pose)
                std = {"fix_std0": (0.0, 0.0, 0.0), "fix_stdnan": (nan,) * 3}.get(what)
            e.addVisionMeasurement(pose, t, std) if std else e.addVisionMeasurement(pose, t)
    p = e.getEstimatedPosition()
    assert abs(p.X() - 1.5) < 1e-3 and abs(p.Y()) < 1e-3, (p.X(), p.Y())
    bad = e.counters["bad_samples"] + e.counters["bad_fixes"]
    assert bad == 1


def test_a_reset_to_a_non_finite_pose_is_refused() -> None:
    e = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0), _wp(0.0), Pose2d())
    with pytest.raises(MecanumError, match=r"^pose"):
        e.resetPosition(Rotation2d(0), _wp(0.0), Pose2d(float("nan"), 0, Rotation2d(0)))


# ------------------------------------------------------------ the audit's API fuzzer, pinned


def _fresh() -> SlipAwareMecanumDrivePoseEstimator:
    return SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d())


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(None, Rotation2d(0), _wp(0), Pose2d()),
            "kinematics: expected a MecanumDriveKinematics",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(KIN, 0.0, _wp(0), Pose2d()),
            "gyroAngle: expected a Rotation2d",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0), [0] * 4, Pose2d()),
            "wheelPositions: expected a MecanumDriveWheelPositions",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0), _wp(0), (0, 0, 0)),
            "pose: expected a Pose2d",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(
                KIN, Rotation2d(0), _wp(0), Pose2d(), (0.1,) * 3, (0.1, 0.1)
            ),
            "visionMeasurementStdDevs: expected 3 numbers",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(
                KIN, Rotation2d(0), _wp(0), Pose2d(), gyro_std=1e-300
            ),
            "gyro_std: expected a value in",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(
                KIN, Rotation2d(0), _wp(0), Pose2d(), history_s=1e9
            ),
            "history_s: expected a value in",
        ),
        (
            lambda: SlipAwareMecanumDrivePoseEstimator(
                KIN, Rotation2d(0), _wp(0), Pose2d(), kalman="x"
            ),
            "kalman: expected a KalmanParams",
        ),
        (lambda: _fresh().updateWithTime("abc", Rotation2d(0), _wp(0)), "currentTime: expected"),
        (lambda: _fresh().addVisionMeasurement((0.5, 0, 0), 1.0), "visionRobotPose: expected"),
        (lambda: _fresh().addVisionMeasurement(Pose2d(), None), "timestamp: expected a time"),
        (lambda: _fresh().addVisionMeasurement(Pose2d(), 1.0, 0.1), "stdDevs: expected 3"),
    ],
)
def test_a_bad_argument_of_the_drop_in_is_named(call, message: str) -> None:
    """Each was an AttributeError, IndexError, TypeError or MemoryError (1e9 s of history:
    7 TiB) from inside, or was taken (a 1e-300 gyro sigma, whose variance is 0)."""
    with pytest.raises(MecanumError) as exc:
        call()
    assert str(exc.value).startswith(message), str(exc.value)


def test_a_clock_glitch_does_not_freeze_the_drop_in_and_a_reset_is_followed() -> None:
    """One update stamped 1e300 s made every later one "not after the last": the estimate
    froze for good. Now it is dropped and counted; and a clock that really restarts (back
    to 0) is taken as reset after REBASE_SAMPLES samples."""
    from mecanum.wpilib import REBASE_SAMPLES

    est = _fresh()
    for i in range(1, 51):
        est.updateWithTime(0.02 * i, Rotation2d(0), _wp(0.01 * i))
    est.updateWithTime(1e300, Rotation2d(0), _wp(0.5))
    for i in range(51, 101):
        est.updateWithTime(0.02 * i, Rotation2d(0), _wp(0.01 * i))
    assert est.getEstimatedPosition().X() == pytest.approx(1.0, abs=0.01)  # it kept going
    assert est.counters["bad_samples"] == 1
    for i in range(1, 51):  # the robot's clock restarts at 0; the wheels go on
        est.updateWithTime(0.02 * i, Rotation2d(0), _wp(1.0 + 0.01 * i))
    assert est.counters["bad_samples"] == 1 + REBASE_SAMPLES
    assert est.getEstimatedPosition().X() == pytest.approx(1.5, abs=0.01)


def test_a_fix_before_the_first_update_is_counted() -> None:
    est = _fresh()
    est.addVisionMeasurement(Pose2d(1.0, 0.0, Rotation2d(0)), 0.0)
    assert est.counters["bad_fixes"] == 1


def test_a_fix_between_loop_samples_is_compared_with_the_pose_at_its_capture() -> None:
    # a 20 ms robot loop driving straight at 2 m/s on wheels that do not slip; the camera's
    # clock is not in phase with the loop: the exact fix is captured 7 ms after a sample,
    # where the true x is 2·t. Read as the pose of the sample before it, it would be 14 mm of
    # error; taken at its own time it agrees with the (exact) odometry.
    est = _learner(0.005)
    for i in range(1, 101):
        t = 0.02 * i
        est.updateWithTime(t, Rotation2d(0.0), _wp(2.0 * t))
        if i == 60:  # arrives 53 ms after its capture at 1.147 s
            est.addVisionMeasurement(Pose2d(2.0 * 1.147, 0.0, Rotation2d(0.0)), 1.147)
    assert est.counters["fixes_used"] == 1
    assert est.getEstimatedPosition().X() == pytest.approx(4.0, abs=1e-6)
    np.testing.assert_allclose(est.kappa, 1.0, atol=1e-6)


@pytest.mark.parametrize("dt", [0.001, 0.02])
def test_the_output_smoothing_runs_on_the_clock_not_on_the_samples(dt: float) -> None:
    # the filter hands out its estimate plus an offset that decays with time constant
    # output_time_constant (0.1 s): after 0.2 s it is exp(-2) of what it was, at a 1 ms loop
    # (200 samples) and at a 20 ms one (10 samples) alike
    est = SlipAwareMecanumDrivePoseEstimator(
        KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), kalman=KalmanParams(output_time_constant=0.1)
    )
    est.updateWithTime(dt, Rotation2d(0.0), _wp(0.0))
    est._est.state[0]["out"][:] = (0.1, 0.0, 0.0)  # as a fix's jump leaves it
    n = round(0.2 / dt)
    for i in range(2, n + 2):
        est.updateWithTime(i * dt, Rotation2d(0.0), _wp(0.0))
    assert est.getEstimatedPosition().X() == pytest.approx(0.1 * math.exp(-2.0), rel=1e-9)


def _weave(seconds: float, dt: float = 0.001):
    """(t, true poses, wheel positions) of a weaving drive at up to ~2 m/s and 2 rad/s on
    wheels that do not slip (the WPILib kinematics' wheel speeds, integrated)."""
    t = np.arange(round(seconds / dt)) * dt
    v = np.stack(
        [
            1.5 * np.sin(2 * np.pi * 0.11 * t) + 0.5 * np.sin(2 * np.pi * 0.37 * t + 1.0),
            1.2 * np.sin(2 * np.pi * 0.07 * t + 2.0),
            1.5 * np.sin(2 * np.pi * 0.19 * t + 0.5),
        ],
        axis=1,
    )
    k = 0.3 + 0.25
    jac = np.array([[1, -1, -k], [1, 1, k], [1, 1, -k], [1, -1, k]], float)
    pose = np.zeros((t.size, 3))
    for i in range(1, t.size):
        th = pose[i - 1, 2] + 0.5 * v[i - 1, 2] * dt
        c, s = math.cos(th), math.sin(th)
        vx, vy, w = v[i - 1]
        pose[i] = pose[i - 1] + dt * np.array([c * vx - s * vy, s * vx + c * vy, w])
    wheels = np.vstack([np.zeros(4), np.cumsum(dt * v[:-1] @ jac.T, axis=0)])
    return t, pose, wheels


def _weave_with_camera(t, pose, wheels, seed: int, outliers: float = 0.0):
    """The weaving drive fed to the drop-in at a 20 ms loop with a 10 Hz camera (30 mm,
    0.006 rad, 40 ms late) from 0.5 s on; ``outliers`` of the fixes 1 m off in a random
    direction and 0.3 rad. Returns (position RMS m, fraction of samples with the nominal
    model handed out, the estimator)."""
    rng = np.random.default_rng(seed)
    est = _learner((0.03, 0.03, 0.006))
    fixes = [(k + 40, k) for k in range(500, t.size - 40, 100)]  # (arrival, capture)
    err, models = [], []
    for i in range(0, t.size, 20):
        est.updateWithTime(t[i], Rotation2d(float(pose[i, 2])), _wheels(wheels[i]))
        while fixes and fixes[0][0] <= i:
            _, k = fixes.pop(0)
            z = pose[k] + np.array([0.03, 0.03, 0.006]) * rng.standard_normal(3)
            if outliers and rng.uniform() < outliers:
                a = rng.uniform(0.0, 2 * np.pi)
                z = z + np.array([math.cos(a), math.sin(a), 0.3])
            est.addVisionMeasurement(Pose2d(z[0], z[1], Rotation2d(float(z[2]))), t[k])
        e = est.getEstimatedPosition()
        err.append(math.hypot(e.X() - pose[i, 0], e.Y() - pose[i, 1]))
        models.append(est.model == "nominal")
    return math.sqrt(np.mean(np.square(err))), float(np.mean(models)), est


def test_frequent_noisy_fixes_on_a_floor_that_does_not_slip_keep_the_odometry() -> None:
    # a 20 ms loop, a camera at 10 Hz (30 mm, 40 ms late), exact odometry, six camera
    # seeds: the nominal model should be the one handed out. With the models' memory
    # counted in fixes (0.8 per fix: half a second at 10 Hz) chance leads handed a learner
    # out, which chased the noise (this drive: 11.0 mm RMS on average, nominal handed out
    # 60 % of the time); counted in time (~15 s) 3.7 mm and 94 %.
    drive = _weave(40.0)
    rms, nominal = [], []
    for seed in range(3, 9):
        r, n, _ = _weave_with_camera(*drive, seed)
        rms.append(r)
        nominal.append(n)
    assert np.mean(rms) < 0.005
    assert np.mean(nominal) > 0.8


def _wheels(row) -> MecanumDriveWheelPositions:
    w = MecanumDriveWheelPositions()
    w.frontLeft, w.frontRight, w.rearLeft, w.rearRight = (float(x) for x in row)
    return w


def test_the_rest_of_wpilibs_api_agrees_with_wpilib_on_exact_odometry() -> None:
    # resetPose / resetTranslation / resetRotation mid-drive, then sampleAt between updates:
    # on exact wheels and gyro, without fixes, WPILib's estimator is its odometry and ours
    # must give the same poses (its pose exponential against our midpoint rule: < 1 mm)
    t, pose, wheels = _weave(12.0)
    g0 = Rotation2d(0.3)  # a gyro that does not read 0 at the start
    ours = SlipAwareMecanumDrivePoseEstimator(KIN, g0, _wp(0.0), Pose2d())
    theirs = MecanumDrivePoseEstimator(
        KIN, g0, _wp(0.0), Pose2d(), (0.1, 0.1, 0.1), (0.45, 0.45, 0.45)
    )

    # WPILib's C++ ResetRotation lacks a negation in this robotpy release (allwpilib pull
    # request 8949, merged 2026-06): its reference is resetPose with the translation kept
    def turn(e):
        if e is ours:
            e.resetRotation(Rotation2d(-2.0))
        else:
            e.resetPose(Pose2d(e.getEstimatedPosition().translation(), Rotation2d(-2.0)))

    resets = {
        150: lambda e: e.resetPose(Pose2d(1.0, -2.0, Rotation2d(0.5))),
        300: lambda e: e.resetTranslation(Translation2d(-3.0, 0.25)),
        450: turn,
    }
    for i in range(0, t.size, 20):
        gyro = Rotation2d(float(pose[i, 2]) + 0.3)
        for e in (ours, theirs):
            e.updateWithTime(float(t[i]), gyro, _wheels(wheels[i]))
            if i // 20 in resets:
                resets[i // 20](e)
        a, b = ours.getEstimatedPosition(), theirs.getEstimatedPosition()
        assert a.X() == pytest.approx(b.X(), abs=1e-3)
        assert a.Y() == pytest.approx(b.Y(), abs=1e-3)
        assert math.remainder(a.rotation().radians() - b.rotation().radians(), math.tau) == (
            pytest.approx(0.0, abs=1e-6)
        )
    assert b.rotation().radians() != pytest.approx(pose[-1, 2] + 0.3)  # the resets counted
    for ts in (10.6, 11.013, 11.377, 11.99, 20.0):  # between updates (WPILib keeps 1.5 s)
        a, b = ours.sampleAt(ts), theirs.sampleAt(ts)
        assert a.X() == pytest.approx(b.X(), abs=1e-3)
        assert a.Y() == pytest.approx(b.Y(), abs=1e-3)


def test_vision_std_devs_are_kept_from_now_on_and_across_resets() -> None:
    est = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d())
    assert est.sampleAt(1.0) is None  # no update yet
    est.setVisionMeasurementStdDevs((0.3, 0.5, 0.2))
    est.resetPosition(Rotation2d(0.0), _wp(0.0), Pose2d())
    for model in est._models.values():
        assert model.cfg[0]["r_x"] == pytest.approx(0.09)  # x and y each their own
        assert model.cfg[0]["r_y"] == pytest.approx(0.25)
        assert model.cfg[0]["r_heading"] == pytest.approx(0.04)
    est.updateWithTime(0.02, Rotation2d(0.0), _wp(0.0))
    est.addVisionMeasurement(Pose2d(), 0.02, (0.01, 0.01, 0.01))  # WPILib's: from now on
    est.resetPose(Pose2d())
    assert est._est.cfg[0]["r_x"] == est._est.cfg[0]["r_y"] == pytest.approx(1e-4)
    with pytest.raises(MecanumError, match="visionMeasurementStdDevs"):
        est.setVisionMeasurementStdDevs((0.1, -1.0, 0.1))
    with pytest.raises(MecanumError, match="translation"):
        est.resetTranslation((1.0, 2.0))


def test_outliers_the_gate_refuses_do_not_hand_out_a_vaguer_model() -> None:
    # the weaving drive on wheels that do not slip, a 10 Hz camera (30 mm) of which 5 % of
    # the fixes are 1 m off: every model refuses them, they must not vote for the model whose
    # covariance is widest, and a few in a row must not re-anchor it. Scored at their full
    # distance, each outlier gave the lively model tens of nats (this drive: 37.4 mm RMS,
    # nominal handed out 11 % of the time); counted up to the gate, 27.9 mm and 97 %: three
    # outliers in a row, 0.2 s, forced a re-anchor onto the third (one run 78 mm); with
    # the doubt test's time spans (doubt.AGREE_MIN_S, FORCE_MIN_S) 3.4 mm and 97 %.
    drive = _weave(40.0)
    rms, nominal = [], []
    for seed in (3, 4, 5):
        r, n, est = _weave_with_camera(*drive, seed, outliers=0.05)
        assert est.counters["fixes_rejected"] >= 15  # the outliers (about 20 a run)
        rms.append(r)
        nominal.append(n)
    assert np.mean(rms) < 0.006
    assert np.mean(nominal) > 0.8


def test_a_floor_that_starts_slipping_hard_is_learned_not_re_anchored_for_good() -> None:
    # straight ahead at 0.5 m/s, exact fixes every 1 s (told 5 mm), every wheel slipping
    # 30 % from 10 s on: the first fix after the step is refused (150 mm, beyond the 5 %
    # allowance), the second agrees with it (the error grew in one direction) and
    # re-anchors. A re-anchor teaches the factors nothing and left them their prior
    # variance, so every later fix was refused and re-anchored in turn (kappa 1.0 for good,
    # the estimate 150-300 mm off at every fix); the growth between the two agreeing fixes
    # now widens the factors' variance to cover it, and the next fix teaches kappa = 0.7.
    est = _learner(0.005)
    _drive_slips(est, [(0.0, 10.0), (0.3, 10.0)], 0.0)
    np.testing.assert_allclose(est.kappa, 0.7, atol=0.01)
    assert est.counters["reanchors"] == 1
    assert est.getEstimatedPosition().X() == pytest.approx(5.0 + 0.7 * 5.0, abs=0.005)


def test_a_huge_standard_deviation_ignores_that_component_instead_of_the_fix() -> None:
    # robot code's idiom for "do not trust the camera's heading": (0.7, 0.7, 9999999). The
    # fix is used for its position (it was dropped as bad: every fix, for such a program),
    # its heading ignored; the same given to the constructor or to setVisionMeasurementStdDevs
    est = _learner((0.7, 0.7, 9999999))
    est.setVisionMeasurementStdDevs((0.05, 0.05, 9999999))
    est.updateWithTime(0.02, Rotation2d(0.0), _wp(0.0))
    for i in range(2, 40):
        est.updateWithTime(0.02 * i, Rotation2d(0.0), _wp(0.0))
        if i % 5 == 0:
            est.addVisionMeasurement(
                Pose2d(0.02, 0.0, Rotation2d(0.5)), 0.02 * i, (0.05, 0.05, 9999999)
            )
    assert est.counters["bad_fixes"] == 0 and est.counters["fixes_used"] == 7
    assert abs(est.getEstimatedPosition().rotation().radians()) < 1e-3  # 0.5 rad ignored
    for model in est._models.values():
        assert model.cfg[0]["r_heading"] == pytest.approx(100.0)  # SIGMA_HEADING_MAX²


def test_update_reads_the_robots_clock_when_wpilib_is_there(monkeypatch) -> None:
    # robotpy's wpilib present (a stand-in here): update() stamps with its FPGA clock, the
    # clock the cameras' capture timestamps use, so a fix stamped on it is used; without
    # wpilib, time.monotonic()
    import sys
    import types

    fpga = {"t": 100.0}
    fake = types.ModuleType("wpilib")
    fake.Timer = types.SimpleNamespace(getFPGATimestamp=lambda: fpga["t"])
    monkeypatch.setitem(sys.modules, "wpilib", fake)
    est = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d())
    for i in range(1, 51):
        fpga["t"] = 100.0 + 0.02 * i
        est.update(Rotation2d(0.0), _wp(0.01 * i))
    est.addVisionMeasurement(Pose2d(0.3, 0.0, Rotation2d(0.0)), 100.6)  # on the FPGA clock
    assert est.counters["fixes_used"] == 1
    assert est.counters["future_fixes"] == 0 and est.counters["late_fixes"] == 0
    monkeypatch.setitem(sys.modules, "wpilib", None)  # import wpilib: ImportError
    from mecanum.wpilib import _robot_clock

    assert _robot_clock() is time.monotonic


def test_state_std_devs_give_wpilibs_gain_when_the_filter_knows_no_better() -> None:
    """stateStdDevs are WPILib's trust in the odometry: standing still, one fix 0.1 m off
    moves both estimators by WPILib's gain q / (q + sqrt(q r)) of it, for several argument
    pairs (the learners' models, which explain the fix no better, stay in the
    background); x and y each by its own pair."""
    for st, vi in (((0.1, 0.1, 0.1), (0.45, 0.45, 0.45)), ((0.05, 0.2, 0.1), (0.3, 0.1, 0.5))):
        ours = SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), st, vi)
        theirs = MecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), st, vi)
        for est in (ours, theirs):
            for i in range(1, 51):
                est.updateWithTime(0.02 * i, Rotation2d(0.0), _wp(0.0))
            est.addVisionMeasurement(Pose2d(0.1, -0.1, Rotation2d(0.0)), 1.0)
            for i in range(51, 151):  # the output smoothing settles
                est.updateWithTime(0.02 * i, Rotation2d(0.0), _wp(0.0))
        for axis, k in (("X", 0), ("Y", 1)):
            q, r = st[k] ** 2, vi[k] ** 2
            gain = q / (q + math.sqrt(q * r))
            want = (0.1 if axis == "X" else -0.1) * gain
            assert getattr(theirs.getEstimatedPosition(), axis)() == pytest.approx(want, rel=1e-6)
            assert getattr(ours.getEstimatedPosition(), axis)() == pytest.approx(want, rel=1e-3)
        assert ours.model == "nominal"


def test_at_wpilibs_defaults_it_is_not_worse_than_wpilib_on_a_slipping_floor() -> None:
    """Both at WPILib's default arguments (0.1, 0.45), wheels slipping 10 %, exact fixes
    every second: the drop-in ignored stateStdDevs and took the fixes as 0.45 m noisy, so it
    corrected less than WPILib (twice its error); now its RMS is at most WPILib's (to
    rounding: here the nominal model, handed out throughout, makes WPILib's corrections)."""
    errs = {}
    for name, cls in (("ours", SlipAwareMecanumDrivePoseEstimator), ("wpilib", None)):
        if cls is None:
            est = MecanumDrivePoseEstimator(
                KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), (0.1, 0.1, 0.1), (0.45, 0.45, 0.45)
            )
        else:
            est = cls(KIN, Rotation2d(0.0), _wp(0.0), Pose2d())
        sq = []
        for i in range(1, 1501):
            t = 0.02 * i
            est.updateWithTime(t, Rotation2d(0.0), _wp(0.5 * t))
            if i % 50 == 0:
                est.addVisionMeasurement(Pose2d(0.9 * 0.5 * t, 0.0, Rotation2d(0.0)), t)
            sq.append((est.getEstimatedPosition().X() - 0.9 * 0.5 * t) ** 2)
        errs[name] = math.sqrt(sum(sq) / len(sq))
    assert errs["ours"] <= errs["wpilib"] * (1.0 + 1e-9)
