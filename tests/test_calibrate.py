"""mecanum.calibrate: the batch fit of kappa, lateral efficiency, lever and gyro scale.

Logs are simulated here with known truth: the true pose integrated with the project's
kernels (kinematics.body_increment, geometry.se2_exp) from the true wheel rotations, with
rim contact speed kappa_i x R_w x wheel rate, the lateral travel times eta, the yaw divided by
the lever scale, optionally a white per-step jitter of each kappa (odometry drift that
correlates the residuals); encoders quantised to 4096 counts per revolution; the gyro
g x heading + offset + white noise; fixes = truth + N(0, 10 mm) (heading N(0, 0.01 rad)) at
2 Hz with 0.1 s latency. Seeds 7000-7999 are used nowhere else (the fit was tried on
seeds 1-5 and 1000-1099).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from mecanum import calibrate, calibration, kinematics
from mecanum.errors import MecanumError
from mecanum.geometry import se2_exp
from mecanum.logs.drive import DriveLog
from mecanum.params import VehicleParams

TRUTH = np.array([0.97, 0.95, 0.99, 0.96, 0.90, 1.05, 1.01])
"""kappa_1..4, lateral efficiency, lever scale, gyro scale of the simulated vehicle."""

MOVES = [
    (0.4, 0.0, 0.0),
    (0.0, 0.4, 0.0),
    (0.0, 0.0, 0.6),
    (0.3, 0.3, 0.0),
    (-0.4, 0.0, 0.0),
    (0.0, -0.4, 0.0),
    (0.0, 0.0, -0.6),
    (-0.3, -0.3, 0.0),
    (0.3, 0.0, 0.4),
    (0.0, 0.3, -0.4),
]
"""Body twists (m/s, m/s, rad/s): forward, lateral, rotation, diagonals, combined."""


def drive(
    seed: int,
    duration: float = 40.0,
    truth: np.ndarray = TRUTH,
    moves=MOVES,
    move_time: float = 2.0,
    jitter: float = 0.0,
    fix_std: float = 0.01,
    rate: float = 50.0,
    vehicle: VehicleParams | None = None,
) -> DriveLog:
    vehicle = VehicleParams() if vehicle is None else vehicle
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    n = round(duration * rate)
    t = np.arange(n + 1) * dt
    j = kinematics.jacobian(vehicle)
    jp_r = kinematics.jacobian_pinv(vehicle) * vehicle.wheel_radius
    kappa, eta, lever, gyro = truth[:4], truth[4], truth[5], truth[6]
    angle = np.zeros((n + 1, 4))
    pose = np.zeros((n + 1, 3))
    pose[0] = (1.0, 2.0, 0.3)
    for i in range(n):
        twist = np.array(moves[int(t[i] // move_time) % len(moves)])
        d = j @ twist / vehicle.wheel_radius * dt
        angle[i + 1] = angle[i] + d
        k = kappa * (1.0 + jitter * rng.standard_normal(4)) if jitter else kappa
        dx, dy, dth = kinematics.body_increment(jp_r, k, 0, d)
        pose[i + 1] = se2_exp(*pose[i], dx, eta * dy, dth / lever)
    q = 2.0 * np.pi / 4096
    wheels = np.round(angle / q) * q * vehicle.wheel_radius
    gyro_read = gyro * pose[:, 2] + 0.2 + 5e-4 * rng.standard_normal(n + 1)
    step = round(0.5 * rate)
    at = np.arange(step, n + 1, step)
    std = np.array([fix_std, fix_std, 0.01])
    return DriveLog(
        t=t,
        wheel_positions=wheels,
        gyro=gyro_read,
        fix_arrival=t[at] + 0.1,
        fix_capture=t[at],
        fix_pose=pose[at] + rng.standard_normal((at.size, 3)) * std,
        fix_std=np.tile(std, (at.size, 1)),
        true_pose=pose,
        vehicle=vehicle,
        source="simulated",
    )


def test_the_batch_dead_reckoning_is_the_kernels_wheel_step() -> None:
    """calibrate.dead_reckon against kinematics.wheel_step applied sample by sample."""
    rng = np.random.default_rng(7000)
    vp = VehicleParams()
    wheels = np.cumsum(rng.normal(0.0, 0.02, (300, 4)), axis=0)  # rim distances, m
    params = np.array([0.97, 1.02, 0.95, 1.01, 1.0, 1.0])
    got = calibrate.dead_reckon(vp, wheels, params, np.array([0.5, -1.0, 2.0]))
    jp_r = kinematics.jacobian_pinv(vp) * vp.wheel_radius
    pose = np.array([0.5, -1.0, 2.0])
    want = [pose.copy()]
    for d in np.diff(wheels, axis=0) / vp.wheel_radius:
        kinematics.wheel_step(jp_r, params[:4], 0, d, pose, 0)
        want.append(pose.copy())
    np.testing.assert_allclose(got, np.array(want), atol=1e-12)


@pytest.mark.parametrize("seed", [7001, 7002])
def test_kappa_within_0_01_from_a_two_minute_drive(seed: int) -> None:
    """A 120 s drive through every move (10 mm fixes at 2 Hz, 240 of them): each kappa within
    0.01 of the truth, every scale within 0.02, nothing undetermined."""
    log = drive(seed, duration=120.0)
    t0 = time.perf_counter()
    fit = calibrate.fit(log)
    elapsed = time.perf_counter() - t0
    assert fit.undetermined == ()
    assert np.abs(fit.kappa - TRUTH[:4]).max() < 0.01, fit.kappa
    assert np.abs(fit.values[4:] - TRUTH[4:]).max() < 0.02, fit.values
    assert fit.fixes_used == 240
    assert 0.008 < fit.residual_rms["fix_xy"] < 0.012
    assert elapsed < 20.0


def test_the_95_intervals_cover_the_truth_at_their_rate() -> None:
    """60 seeds of a 10 s drive (every move for 1 s) with a 2 % per-step kappa jitter (drift
    that correlates consecutive residuals): over the 7 parameters x 60 seeds = 420 intervals
    the coverage is in [0.90, 0.99] (at a true 0.95 a binomial's standard deviation is 0.011
    on 420: the band is about 4 standard deviations wide either side, allowing for the
    parameters of one seed not being independent); a plain (J^T W J)^-1 without the AR(1)
    sandwich covers visibly less on the same logs."""
    hits = []
    plain_hits = []
    for seed in range(7100, 7160):
        log = drive(seed, duration=10.0, move_time=1.0, jitter=0.02)
        fit = calibrate.fit(log)
        assert fit.undetermined == (), fit.undetermined
        for i, name in enumerate(calibrate.PARAMETERS):
            lo, hi = fit.ci95[name]
            hits.append(lo <= TRUTH[i] <= hi)
            half = calibrate.Z95 * np.sqrt(fit.plain_covariance[i, i])
            plain_hits.append(abs(fit.values[i] - TRUTH[i]) <= half)
    coverage = float(np.mean(hits))
    assert 0.90 <= coverage <= 0.99, coverage
    assert np.mean(plain_hits) < coverage


def test_pure_forward_motion_leaves_split_lever_and_eta_undetermined() -> None:
    """Forward and back only: the front/rear split, the lever scale, the lateral efficiency
    and the gyro scale are not excited; they are fixed at nominal and said so, the kappa of
    each wheel has no interval, and the mean kappa (which forward travel measures) does and
    covers the truth."""
    log = drive(7200, duration=40.0, moves=[(0.4, 0.0, 0.0), (-0.4, 0.0, 0.0)])
    fit = calibrate.fit(log)
    text = " | ".join(fit.undetermined)
    for what in ("front/rear split", "lever_scale", "lateral_efficiency", "gyro_scale"):
        assert what in text, text
    for name in ("kappa_1", "kappa_2", "kappa_3", "kappa_4", "lever_scale", "kappa_split"):
        assert fit.ci95[name] is None
    lo, hi = fit.ci95["kappa_mean"]
    assert lo <= TRUTH[:4].mean() <= hi
    assert hi - lo < 0.05
    cal = calibrate.to_calibration(fit, "forward.wpilog")
    assert cal.lever_scale is None and cal.lateral_efficiency is None
    # the warm start's covariance is wide along the split (the filter's prior), narrow on the mean
    p = np.asarray(cal.kappa_covariance)
    split = np.array([1, 1, -1, -1]) / 2.0
    mean = np.ones(4) / 2.0
    assert split @ p @ split == pytest.approx(0.05**2, rel=0.05)
    assert mean @ p @ mean < 0.25 * 0.05**2


def test_lateral_only_cannot_separate_eta_from_the_mean_kappa() -> None:
    log = drive(7201, duration=30.0, moves=[(0.0, 0.4, 0.0), (0.0, -0.4, 0.0)])
    fit = calibrate.fit(log)
    eta = next(line for line in fit.undetermined if line.startswith("lateral_efficiency"))
    assert "kappa mean" in eta
    assert fit.ci95["kappa_mean"] is None and fit.ci95["lateral_efficiency"] is None


def test_the_calibration_file_round_trips_and_old_files_still_load(tmp_path) -> None:
    fit = calibrate.fit(drive(7300, duration=20.0, move_time=1.0))
    cal = calibrate.to_calibration(fit, "drive.wpilog")
    path = calibration.save(cal, tmp_path / "cal.json")
    data = json.loads(path.read_text())
    assert data["format"] == "mecanum-calibration/1"
    assert set(data["ci95"]) >= set(calibrate.PARAMETERS)
    assert data["source"] == "drive.wpilog" and data["undetermined"] == []
    assert data["lateral_efficiency"] == pytest.approx(fit.value("lateral_efficiency"))
    back = calibration.load(path)
    assert back == cal
    np.testing.assert_allclose(back.kappa_covariance, fit.kappa_covariance, rtol=1e-12)
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"format": "mecanum-calibration/1", "kappa": [1, 1, 1, 0.9]}))
    assert calibration.load(old).kappa == (1.0, 1.0, 1.0, 0.9)
    assert "ci95" not in calibration.Calibration((1, 1, 1, 1)).to_json()


@pytest.mark.parametrize(
    ("key", "value", "why"),
    [
        ("ci95", {"kappa_1": [1.0, 0.5]}, r"ci95\.kappa_1: expected \[low, high\]"),
        ("ci95", [1, 2], "ci95: expected a table"),
        ("lateral_efficiency", -1, "lateral_efficiency: expected a positive number"),
        ("gyro_scale", "1", "gyro_scale: expected a positive number"),
        ("undetermined", "split", "undetermined: expected a list of strings"),
        ("residual_rms", {"fix_xy": -1}, "residual_rms: expected a table of non-negative"),
        ("fit", {"fixes": [1]}, "fit: expected a table of numbers and strings"),
        ("source", 3, "source: expected a string"),
    ],
)
def test_malformed_fit_fields_are_one_line_errors(tmp_path, key, value, why) -> None:
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"format": "mecanum-calibration/1", "kappa": [1] * 4, key: value}))
    with pytest.raises(MecanumError, match=why) as info:
        calibration.load(f)
    assert "\n" not in str(info.value) and len(str(info.value)) <= 200


def test_logs_that_cannot_be_calibrated_are_refused_in_one_line() -> None:
    log = drive(7400, duration=6.0, move_time=1.0)
    bare = DriveLog(t=log.t, wheel_positions=log.wheel_positions, gyro=log.gyro)
    few = DriveLog(
        t=log.t,
        wheel_positions=log.wheel_positions,
        fix_arrival=log.fix_arrival[:3],
        fix_capture=log.fix_capture[:3],
        fix_pose=log.fix_pose[:3],
    )
    still = DriveLog(
        t=log.t,
        wheel_positions=np.zeros_like(log.wheel_positions),
        fix_arrival=log.fix_arrival,
        fix_capture=log.fix_capture,
        fix_pose=log.fix_pose,
    )
    cases = [
        (bare, "cannot calibrate: no fixes"),
        (few, "cannot calibrate: 3 fixes"),
        (still, "the wheels never turned"),
        ("log.wpilog", "log: expected a DriveLog"),
    ]
    for log_, why in cases:
        with pytest.raises(MecanumError, match=why) as info:
            calibrate.fit(log_)
        assert "\n" not in str(info.value) and len(str(info.value)) <= 200
    with pytest.raises(MecanumError, match="vehicle: expected a VehicleParams"):
        calibrate.fit(log, vehicle="big")


def test_a_log_without_gyro_fits_the_rest_and_says_so() -> None:
    log = drive(7401, duration=20.0, move_time=1.0)
    no_gyro = DriveLog(
        t=log.t,
        wheel_positions=log.wheel_positions,
        fix_arrival=log.fix_arrival,
        fix_capture=log.fix_capture,
        fix_pose=log.fix_pose,
        fix_std=log.fix_std,
    )
    fit = calibrate.fit(no_gyro)
    assert any(line.startswith("gyro_scale: no gyro") for line in fit.undetermined)
    assert fit.ci95["gyro_scale"] is None and fit.ci95["kappa_1"] is not None
    assert "gyro" not in fit.residual_rms


def test_a_warm_started_kalman_run_beats_a_cold_one(tmp_path) -> None:
    """Calibrate on one drive over a floor of uneven slip (s = 0.05, 0.08, 0.03, 0.06: kappa
    = 1 - s), then run the benchmark locus with the Kalman filter on that slip, cold and
    warm-started from the file through ``[estimator] calibration``: the warm run's
    estimation error is smaller (the cold filter spends the first fixes learning kappa)."""
    from mecanum import scenario, sim

    s = np.array([0.05, 0.08, 0.03, 0.06])
    truth = np.concatenate([1.0 - s, [1.0, 1.0, 1.0]])
    fit = calibrate.fit(drive(7500, duration=60.0, truth=truth))
    assert np.abs(fit.kappa - (1.0 - s)).max() < 0.01
    path = calibration.save(calibrate.to_calibration(fit, "floor"), tmp_path / "cal.json")
    base = (
        '[trajectory]\nkind = "benchmark"\n[slip]\nkind = "constant"\n'
        "values = [0.05, 0.08, 0.03, 0.06]\n[vision]\nperiod = 3.0\nseed = 7501\n"
        "noise_xy = 0.01\n"
    )
    cold_f = tmp_path / "cold.toml"
    cold_f.write_text(base + '[estimator]\nkind = "kalman"\n')
    warm_f = tmp_path / "warm.toml"
    warm_f.write_text(base + f'[estimator]\nkind = "kalman"\ncalibration = "{path}"\n')
    cold = sim.simulate(scenario.load(cold_f)).metrics["estimation_position_rms_m"]
    warm = sim.simulate(scenario.load(warm_f)).metrics["estimation_position_rms_m"]
    assert warm < 0.8 * cold, (warm, cold)


def test_the_cli_writes_the_file_and_prints_the_table(tmp_path, monkeypatch, capsys) -> None:
    """``mecanum calibrate LOG --out CAL.json`` on a log the reader hands over (the reader
    itself, mecanum.logs.read, is another module's: stood in for here)."""
    import mecanum.logs
    from mecanum import cli

    log = drive(7600, duration=20.0, move_time=1.0)
    seen = {}

    def read(path, mapping=None):
        seen["args"] = (path, mapping)
        return log

    monkeypatch.setattr(mecanum.logs, "read", read, raising=False)
    out = tmp_path / "cal.json"
    m = tmp_path / "m.toml"
    m.write_text("[vehicle]\nwheel_radius = 0.1\n")
    assert cli.main(["calibrate", "drive.wpilog", "--out", str(out), "--map", str(m)]) == 0
    printed = capsys.readouterr().out
    for name in calibrate.PARAMETERS:
        assert name in printed
    assert seen["args"] == ("drive.wpilog", str(m))
    cal = calibration.load(out)
    assert cal.source == "drive.wpilog" and cal.ci95["kappa_1"] is not None

    # refused, exit 2, one line, nothing written
    bare = DriveLog(t=log.t, wheel_positions=log.wheel_positions)
    monkeypatch.setattr(mecanum.logs, "read", lambda path, mapping=None: bare, raising=False)
    other = tmp_path / "none.json"
    assert cli.main(["calibrate", "drive.wpilog", "--out", str(other)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mecanum: error")]
    assert len(err) == 1 and "cannot calibrate: no fixes" in err[0] and len(err[0]) <= 200
    assert not other.exists()
    assert cli.main(["calibrate", "drive.wpilog", "--out", str(tmp_path)]) == 2
    assert "is an existing directory" in capsys.readouterr().err
    assert cli.main(["calibrate", "drive.wpilog", "--out", str(out / "x.json")]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err


def test_a_log_whose_sensors_disagree_is_refused_in_one_line() -> None:
    """A gyro that never moves while the fixes turn: the fitted gyro scale is 0, refused;
    odometry of 1e300 m: non-finite, refused (never a traceback, never a partial file)."""
    log = drive(7402, duration=10.0, move_time=1.0)
    fields = {
        "t": log.t,
        "wheel_positions": log.wheel_positions,
        "gyro": log.gyro,
        "fix_arrival": log.fix_arrival,
        "fix_capture": log.fix_capture,
        "fix_pose": log.fix_pose,
    }
    cases = [
        ({"gyro": np.zeros_like(log.gyro)}, "fitted gyro_scale is .*not positive"),
        ({"wheel_positions": log.wheel_positions * 1e300}, "did not converge"),
    ]
    for change, why in cases:
        with pytest.raises(MecanumError, match=f"cannot calibrate: .*{why}") as info:
            calibrate.fit(DriveLog(**{**fields, **change}))
        assert "\n" not in str(info.value) and len(str(info.value)) <= 200


def test_the_controller_starts_from_a_fitted_file(tmp_path) -> None:
    """Controller.load_calibration reads a fitted file: the Kalman filter's kappa and its
    kappa covariance are the fit's."""
    from mecanum.control.controller import Controller

    fit = calibrate.fit(drive(7700, duration=20.0, move_time=1.0))
    path = calibration.save(calibrate.to_calibration(fit, "x"), tmp_path / "cal.json")
    ctl = Controller(VehicleParams(), estimator="kalman")
    ctl.load_calibration(path)
    got = ctl.calibration()
    np.testing.assert_allclose(got.kappa, fit.kappa, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got.kappa_covariance, fit.kappa_covariance, rtol=1e-9)


def test_the_dropin_starts_from_a_fitted_file(tmp_path) -> None:
    """SlipAwareMecanumDrivePoseEstimator.load_calibration: every slip-learning model starts
    from the file's kappa and covariance; the nominal model holds the kappa, its own (tiny)
    covariance kept; the factors handed out are the file's."""
    pytest.importorskip("wpimath")
    from wpimath.geometry import Pose2d, Rotation2d, Translation2d
    from wpimath.kinematics import MecanumDriveKinematics, MecanumDriveWheelPositions

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

    vp = VehicleParams()
    L, l = vp.half_wheelbase, vp.half_track
    kin = MecanumDriveKinematics(
        Translation2d(L, l), Translation2d(L, -l), Translation2d(-L, l), Translation2d(-L, -l)
    )
    est = SlipAwareMecanumDrivePoseEstimator(
        kin, Rotation2d(0.0), MecanumDriveWheelPositions(), Pose2d()
    )
    nominal_p = est._models["nominal"].state[0]["P"][3:7, 3:7].copy()
    fit = calibrate.fit(drive(7800, duration=20.0, move_time=1.0))
    path = calibration.save(calibrate.to_calibration(fit, "x"), tmp_path / "cal.json")
    est.load_calibration(path)
    np.testing.assert_allclose(est.kappa, fit.kappa, rtol=0, atol=1e-15)
    for name, model in est._models.items():
        st = model.state[0]
        np.testing.assert_allclose(st["x"][3:7], fit.kappa, rtol=0, atol=1e-15)
        want = nominal_p if name == "nominal" else fit.kappa_covariance
        np.testing.assert_allclose(st["P"][3:7, 3:7], want, rtol=1e-9, atol=1e-30)
    with pytest.raises(MecanumError, match="no such calibration file"):
        est.load_calibration(tmp_path / "missing.json")


def test_a_simulated_log_end_to_end(tmp_path, capsys) -> None:
    """``mecanum simulate --wpilog`` then ``mecanum calibrate run.wpilog``: the fitted kappa
    are the scenario's 1 - s (uneven slip: 0.05, 0.08, 0.03, 0.06) within 0.01, each 95 %
    interval around its value and the truth, and the file loads as a calibration."""
    pytest.importorskip("wpiutil")
    from mecanum import cli

    scen = tmp_path / "drive.toml"
    scen.write_text(
        'name = "drive"\n[timing]\nduration = 30.0\n[trajectory]\nkind = "benchmark"\n'
        '[slip]\nkind = "uneven"\n[vision]\nperiod = 0.5\nlatency = 0.05\nnoise_xy = 0.01\n'
        'noise_heading = 0.005\nseed = 7777\n[estimator]\nkind = "odometry"\n'
    )
    run = tmp_path / "run"
    assert cli.main(["-q", "simulate", str(scen), "--out", str(run), "--wpilog"]) == 0
    out = tmp_path / "cal.json"
    assert cli.main(["calibrate", str(run / "run.wpilog"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "kappa_1" in printed and "wrote" in printed
    cal = calibration.load(out)
    truth = np.array([0.95, 0.92, 0.97, 0.94])
    assert np.abs(np.array(cal.kappa) - truth).max() < 0.01, cal.kappa
    for i, k in enumerate(cal.kappa):
        lo, hi = cal.ci95[f"kappa_{i + 1}"]
        assert lo < k < hi and hi - lo < 0.02
        assert lo < truth[i] < hi  # this seed's; the coverage rate is tested above
