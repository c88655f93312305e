"""The autonomous routine on a floor where the wheels slip: the drop-in's estimate stays
within :data:`WITHIN_M` of the simulated truth over the whole routine, WPILib's
``MecanumDrivePoseEstimator`` (fed the same sensors and camera fixes) does not; and the
robot's .wpilog holds the entries ``mecanum replay`` reads, under the names and types of
``mecanum.logs.entries``."""

from __future__ import annotations

import json
import os
import time

import drivetrain
import logread
import numpy as np
import physics
import pytest
import wpilib

from mecanum.logs import DriveLog, entries
from mecanum.params import VehicleParams

AUTO_S = 15.0
"""An FRC autonomous period, s."""

WITHIN_M = 0.16
"""The bound on the drop-in's position error over the routine, m. Measured over camera
seeds 0-7 (README.md): the drop-in's largest error 0.046-0.126 m, WPILib's 0.215-0.288."""

SEEDS = (0, 1, 2)
"""Camera seeds the test runs (2: the drop-in's largest error of seeds 0-7)."""


def run_autonomous(control, log_path, seed: int) -> dict:
    """Disabled 0.4 s, autonomous 15 s, disabled 0.4 s; the log read back."""
    os.environ["MECANUM_ROBOT_LOG"] = str(log_path)
    os.environ["MECANUM_SIM_SEED"] = str(seed)
    with control.run_robot():
        control.step_timing(seconds=0.4, autonomous=True, enabled=False)
        control.step_timing(seconds=AUTO_S, autonomous=True, enabled=True)
        control.step_timing(seconds=0.4, autonomous=True, enabled=False)
        end = wpilib.Timer.getFPGATimestamp() - 0.1  # about the last loop the robot ran
    wpilib.DataLogManager.getLog().flush()
    # the log's writer thread writes in the background (and stop() drops what it has not
    # written): wait until the file holds the run's last loops
    deadline = time.monotonic() + 60.0
    while True:
        time.sleep(0.25)
        try:
            log = logread.read(log_path)
        except ValueError:  # not even the header yet
            log = {}
        done = entries.TRUE_POSE in log and log[entries.TRUE_POSE][1][-1] >= end
        if done or time.monotonic() > deadline:
            break
    wpilib.DataLogManager.stop()
    assert done, f"{log_path}: the log was not written to its end within 60 s"
    return log


def position_errors(log: dict, name: str) -> np.ndarray:
    """Distance (m) between estimate ``name`` and the simulated truth logged at the same
    time stamp, at every loop."""
    _, t_est, est = log[entries.ESTIMATE_PREFIX + name]
    _, t_true, true = log[entries.TRUE_POSE]
    truth = dict(zip(np.round(t_true * 1e6).astype(int).tolist(), true, strict=True))
    keys = np.round(t_est * 1e6).astype(int).tolist()
    pairs = [(e, truth[k]) for k, e in zip(keys, est, strict=True) if k in truth]
    assert len(pairs) >= 0.95 * len(est), "the estimates and the truth are not on one clock"
    e, t = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    return np.hypot(e[:, 0] - t[:, 0], e[:, 1] - t[:, 1])


@pytest.mark.parametrize("seed", SEEDS)
def test_autonomous_estimate(control, tmp_path, seed):
    log = run_autonomous(control, tmp_path / "auto.wpilog", seed)
    ours, theirs = position_errors(log, "SlipAware"), position_errors(log, "WPILib")
    print(
        f"seed {seed}: largest error SlipAware {ours.max():.4f} m, WPILib {theirs.max():.4f} m;"
        f" rms {np.sqrt(np.mean(ours**2)):.4f} / {np.sqrt(np.mean(theirs**2)):.4f} m"
    )
    # the routine was driven: the truth went round the path and came back
    _, _, true = log[entries.TRUE_POSE]
    xy = np.array(true)[:, :2]
    assert xy[:, 0].max() > 2.5 and xy[:, 1].max() > 2.5
    assert np.hypot(*xy[-1]) < WITHIN_M
    assert ours.max() < WITHIN_M
    assert theirs.max() > WITHIN_M


def test_log_entries(control, tmp_path):
    """Every entry the project reads, of its type, one sample a loop; fixes with their
    capture times before their arrival."""
    log = run_autonomous(control, tmp_path / "auto.wpilog", 0)
    want = {
        entries.WHEEL_POSITIONS: "struct:MecanumDriveWheelPositions",
        entries.GYRO: "struct:Rotation2d",
        entries.COMMANDS: "double[]",
        entries.VISION_POSE: "struct:Pose2d",
        entries.VISION_CAPTURE: "double",
        entries.VISION_STD_DEVS: "double[]",
        entries.TRUE_POSE: "struct:Pose2d",
        entries.TRUE_SLIP: "double[]",
        entries.VEHICLE: "string",
        entries.ESTIMATE_PREFIX + "SlipAware": "struct:Pose2d",
        entries.ESTIMATE_PREFIX + "WPILib": "struct:Pose2d",
    }
    for name, typ in want.items():
        assert name in log, name
        assert log[name][0] == typ, name
    n = (AUTO_S + 0.8) / 0.02
    _, t, wheels = log[entries.WHEEL_POSITIONS]
    assert len(t) > 0.9 * n and all(len(w) == 4 for w in wheels)
    assert (np.diff(t) > 0).all()
    _, t_fix, fixes = log[entries.VISION_POSE]
    _, t_cap, capture = log[entries.VISION_CAPTURE]
    assert len(fixes) > 20 and np.array_equal(t_fix, t_cap)
    assert (np.array(capture) < t_fix).all() and (np.array(capture) > t_fix - 0.1).all()
    _, _, vehicle = log[entries.VEHICLE]
    assert json.loads(vehicle[0])["wheel_radius"] == drivetrain.WHEEL_RADIUS
    # the schemas AdvantageScope and the reader decode the structs with
    assert "/.schema/struct:Pose2d" in log and "/.schema/struct:MecanumDriveWheelPositions" in log


def test_log_is_a_drive_log(control, tmp_path):
    """The log's samples make a :class:`mecanum.logs.DriveLog` (the form ``mecanum replay``
    and ``mecanum calibrate`` take; its checks: increasing times, fixes captured before they
    arrived, finite values), the odometry and the truth on one clock, and the logged slip
    the wheels' steady slip while the robot stands."""
    log = run_autonomous(control, tmp_path / "auto.wpilog", 1)
    _, t, wheels = log[entries.WHEEL_POSITIONS]
    _, t_gyro, gyro = log[entries.GYRO]
    _, t_cmd, commands = log[entries.COMMANDS]
    assert np.array_equal(t, t_gyro) and np.array_equal(t, t_cmd)
    _, t_true, true = log[entries.TRUE_POSE]
    _, _, slip = log[entries.TRUE_SLIP]
    at = {k: i for i, k in enumerate(np.round(t_true * 1e6).astype(int).tolist())}
    rows = [(i, at[k]) for i, k in enumerate(np.round(t * 1e6).astype(int).tolist()) if k in at]
    assert len(rows) >= 0.95 * len(t)
    odo, sim = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    t_fix, fixes = log[entries.VISION_POSE][1:]
    drive = DriveLog(
        t=t[odo],
        wheel_positions=np.array(wheels)[odo],
        gyro=np.array(gyro)[odo, 0],
        commands=np.array(commands)[odo],
        fix_arrival=t_fix,
        fix_capture=log[entries.VISION_CAPTURE][2],
        fix_pose=np.array(fixes),
        fix_std=np.array(log[entries.VISION_STD_DEVS][2]),
        true_pose=np.array(true)[sim],
        true_slip=np.array(slip)[sim],
        vehicle=VehicleParams(**json.loads(log[entries.VEHICLE][2][0])),
    )
    assert drive.has_truth and drive.duration > AUTO_S
    assert drive.vehicle == drivetrain.VEHICLE
    # standing still before autonomous: no spin, the slip is the wheels' own
    np.testing.assert_allclose(drive.true_slip[:5], [physics.WHEEL_SLIP] * 5, atol=1e-9)
    cam = physics.CAMERA
    want = [[cam.noise_xy, cam.noise_xy, cam.noise_heading]] * len(drive.fix_std)
    np.testing.assert_allclose(drive.fix_std, want)


def test_the_project_reads_and_calibrates_the_log(control, tmp_path):
    """``mecanum.logs.read`` (what ``mecanum replay`` and ``mecanum calibrate`` read with)
    takes the robot's log as written; ``mecanum.calibrate`` finds each wheel's steady slip
    from it (kappa = 1 - WHEEL_SLIP, the encoders' over-read) within 0.01; ``mecanum.replay``
    runs the Kalman filter over it."""
    from mecanum import calibrate, logs, replay

    path = tmp_path / "auto.wpilog"
    run_autonomous(control, path, 2)
    drive = logs.read(path)
    assert drive.vehicle == drivetrain.VEHICLE and drive.gyro is not None
    kappa = calibrate.to_calibration(calibrate.fit(drive)).kappa
    want = 1.0 - np.array(physics.WHEEL_SLIP)
    assert np.abs(np.array(kappa) - want).max() < 0.01, kappa
    rows = {r["estimator"]: r for r in replay.replay(drive, ["odometry", "kalman"]).rows()}
    assert rows["kalman"]["fix_prediction_rms_m"] < rows["odometry"]["fix_prediction_rms_m"]
