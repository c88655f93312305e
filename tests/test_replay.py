"""mecanum.replay: every estimator offline over constructed drives with known truth.

The drives are built here, independently of the package's kinematics: a body twist per
sample interval turned into rim distances by the Mecanum Jacobian written out below, the
true motion the rim distances times (1 - s) per wheel through its pseudo-inverse, integrated
by the SE(2) exponential written out below; fixes are the truth at their capture time plus
seeded noise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum import cli, logs, replay
from mecanum.errors import MecanumError
from mecanum.logs.drive import DriveLog
from mecanum.params import VehicleParams

VEHICLE = VehicleParams()
WPIMATH = replay._has_wpimath()
ALL = [
    "odometry",
    "symptomatic",
    "preventive-per-wheel",
    "both",
    "kalman",
    *(["dropin", "wpilib"] if WPIMATH else []),
]
LEARNERS = ["both", "kalman", *(["dropin"] if WPIMATH else [])]


def _jacobian(v: VehicleParams) -> np.ndarray:
    a = v.half_wheelbase + v.half_track
    return np.array([[1, -1, -a], [1, 1, a], [1, 1, -a], [1, -1, a]], dtype=float)


def _exp_step(p, d):
    x, y, th = p
    dx, dy, dth = d
    if abs(dth) < 1e-12:
        s, c = 1.0, 0.0
    else:
        s, c = math.sin(dth) / dth, (1.0 - math.cos(dth)) / dth
    ux, uy = s * dx - c * dy, c * dx + s * dy
    return np.array(
        [
            x + math.cos(th) * ux - math.sin(th) * uy,
            y + math.sin(th) * ux + math.cos(th) * uy,
            th + dth,
        ]
    )


def _integrate(wheels: np.ndarray, k, v: VehicleParams, pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The pose after each row of rim distances (m), each increment scaled by k (4,)."""
    jp = np.linalg.pinv(_jacobian(v))
    out = [np.array(pose0, dtype=float)]
    for i in range(1, wheels.shape[0]):
        out.append(_exp_step(out[-1], jp @ (np.asarray(k) * (wheels[i] - wheels[i - 1]))))
    return np.array(out)


def _drive(
    duration=30.0,
    dt=0.02,
    slip=(0.0, 0.0, 0.0, 0.0),
    fix_period=1.0,
    noise=(0.0, 0.0),
    latency=0.0,
    seed=0,
    jitter=0.0,
    fixes=True,
    truth=True,
    told=None,
    t0=0.0,
):
    """A drive on a smooth path; ``told`` the std devs the fixes are logged with (default:
    their noise, at least 0.1 mm / 0.01 mrad)."""
    rng = np.random.default_rng(seed)
    n = round(duration / dt) + 1
    t = t0 + np.arange(n) * dt
    if jitter:
        t[1:] += rng.uniform(-jitter, jitter, n - 1)
    J = _jacobian(VEHICLE)
    mid = 0.5 * (t[1:] + t[:-1]) - t0
    h = np.diff(t)
    xi = np.column_stack(
        [0.6 * np.cos(0.3 * mid), 0.4 * np.sin(0.21 * mid), 0.3 * np.sin(0.5 * mid)]
    )
    wheels = np.vstack([np.zeros(4), np.cumsum((xi @ J.T) * h[:, None], axis=0)])
    pose = _integrate(wheels, 1.0 - np.asarray(slip), VEHICLE)
    kw = {}
    if fixes:
        step = max(1, round(fix_period / dt))
        cap = t[::step]
        true_at = np.column_stack([np.interp(cap, t, pose[:, j]) for j in range(3)])
        fp = true_at.copy()
        fp[:, :2] += rng.normal(0.0, noise[0], (cap.size, 2))
        fp[:, 2] += rng.normal(0.0, noise[1], cap.size)
        sx, sh = told if told is not None else (max(noise[0], 1e-4), max(noise[1], 1e-5))
        kw = dict(
            fix_arrival=cap + latency,
            fix_capture=cap,
            fix_pose=fp,
            fix_std=np.tile([sx, sx, sh], (cap.size, 1)),
        )
    return DriveLog(
        t=t, wheel_positions=wheels, true_pose=pose if truth else None, vehicle=VEHICLE, **kw
    )


def _scorable(d: DriveLog) -> int:
    """Fixes after the anchor that arrive within the log (the ones a replay scores)."""
    return int(np.sum(d.fix_arrival[1:] <= d.t[-1]))


# --------------------------------------------------------------------------- odometry


def test_odometry_replay_is_dead_reckoning():
    """Odometry equals the dead reckoning of the rim distances (kappa = 1) from the first
    fix, to 1e-9, on a slipping drive with a jittering clock."""
    d = _drive(slip=(0.05, 0.02, 0.08, 0.0), jitter=0.004, noise=(0.01, 0.005), seed=3)
    r = replay.replay(d, ["odometry"])
    run = r.runs["odometry"]
    expected = _integrate(d.wheel_positions, np.ones(4), VEHICLE, d.fix_pose[0])
    assert r.start == d.t[0]
    np.testing.assert_allclose(run.estimate, expected, atol=1e-9, rtol=0)
    # its fix prediction errors are the fixes minus that dead reckoning
    k = run.fix_index
    want = d.fix_pose[k] - expected[np.searchsorted(d.t, d.fix_capture[k])]
    np.testing.assert_allclose(run.fix_error, want, atol=1e-9, rtol=0)


def test_anchor_between_samples():
    """The first fix, captured between two samples, anchors there: the wheels interpolated,
    the first fix not scored."""
    d = _drive(duration=10.0, fix_period=2.0)
    shift = 0.013
    d2 = DriveLog(
        t=d.t,
        wheel_positions=d.wheel_positions,
        fix_arrival=d.fix_arrival + shift,
        fix_capture=d.fix_capture + shift,
        fix_pose=d.fix_pose,
        fix_std=d.fix_std,
        vehicle=VEHICLE,
    )
    r = replay.replay(d2, ["odometry"])
    assert r.start == pytest.approx(shift)
    assert r.runs["odometry"].metrics["fixes_scored"] == _scorable(d2)
    assert 0 not in r.runs["odometry"].fix_index


# --------------------------------------------------------------------------- scores


@pytest.mark.parametrize("jitter", [0.0, 0.005])
def test_exact_fixes_no_slip_predict_exactly(jitter):
    """Exact fixes, 40 ms late, no slip: nothing to correct, every prediction exact (also
    with the loop's period jittering by +-5 ms around 20 ms, fed at the true times)."""
    d = _drive(latency=0.04, jitter=jitter)
    r = replay.replay(d, ALL)
    for name, run in r.runs.items():
        m = run.metrics
        assert m["fixes_scored"] == _scorable(d), name
        assert m["fix_prediction_rms_m"] < 1e-6, (name, m["fix_prediction_rms_m"])
        assert m["fix_prediction_heading_rms_rad"] < 1e-6, name
        assert m["estimation_position_max_m"] < 1e-6, name


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_learners_beat_odometry_on_constant_slip(seed):
    """5 % slip on every wheel, 3 mm fixes every second: after the learners have seen the
    floor, they predict each next fix better than odometry (measured: odometry about
    0.3 m, the learners below 25 mm; required: 3x better)."""
    d = _drive(duration=40.0, slip=(0.05,) * 4, noise=(0.003, 0.002), latency=0.05, seed=seed)
    r = replay.replay(d, ["odometry", *LEARNERS, "oracle"])
    odo = r.runs["odometry"].metrics["fix_prediction_rms_m"]
    assert odo > 0.1
    for name in LEARNERS:
        rms = r.runs[name].metrics["fix_prediction_rms_m"]
        assert rms < odo / 3, (name, rms, odo)
    # the oracle predicts each fix as the truth: its error is the fixes' own noise
    oracle = r.runs["oracle"].metrics["fix_prediction_rms_m"]
    assert oracle == pytest.approx(0.003 * math.sqrt(2), rel=0.35)


def test_a_fix_is_scored_before_it_is_fed():
    """A fix 1 m off shows as a 1 m error for itself, not absorbed by the estimate."""
    d = _drive(noise=(0.0, 0.0))
    pose = np.array(d.fix_pose)
    bad = 10
    pose[bad, 0] += 1.0
    d2 = DriveLog(
        t=d.t,
        wheel_positions=d.wheel_positions,
        fix_arrival=d.fix_arrival,
        fix_capture=d.fix_capture,
        fix_pose=pose,
        fix_std=d.fix_std,
        true_pose=d.true_pose,
        vehicle=VEHICLE,
    )
    r = replay.replay(d2, ALL)
    for name, run in r.runs.items():
        j = int(np.flatnonzero(run.fix_index == bad)[0])
        assert run.fix_error[j, 0] == pytest.approx(1.0, abs=1e-6), name
        assert abs(run.fix_error[j - 1, 0]) < 1e-6, name


def test_nis_consistent_kalman():
    """No slip, 2 cm fixes told as such: the Kalman filter's NIS mean is near 3."""
    d = _drive(duration=60.0, noise=(0.02, 0.01), fix_period=0.5, seed=11)
    names = ["kalman", *(["dropin"] if WPIMATH else [])]
    r = replay.replay(d, names)
    m = r.runs["kalman"].metrics
    assert m["fixes_scored"] == _scorable(d) == 120
    assert 2.3 < m["nis_mean"] < 3.7, m["nis_mean"]
    assert m["nis_consistent"] is True
    assert 0.88 < m["nis_fraction_95"] <= 1.0
    # estimators without a covariance report none
    r2 = replay.replay(d, ["odometry"])
    assert r2.runs["odometry"].metrics["nis_mean"] is None


def test_nis_flags_overconfident_fixes():
    """The same fixes told 10x tighter than they are: NIS far above 3, not consistent."""
    d = _drive(duration=60.0, noise=(0.02, 0.01), fix_period=0.5, seed=11, told=(0.002, 0.001))
    m = replay.replay(d, ["kalman"]).runs["kalman"].metrics
    assert m["nis_mean"] > 10.0
    assert m["nis_consistent"] is False


def test_nis_band():
    """The band of the mean of m chi2(3) values (against a seeded sample)."""
    rng = np.random.default_rng(0)
    lo, hi = replay.nis_band(50)
    means = rng.chisquare(3, (20000, 50)).mean(axis=1)
    assert np.mean((means >= lo) & (means <= hi)) == pytest.approx(0.95, abs=0.01)


# --------------------------------------------------------------------------- logs


def test_no_fix_log_replays_odometry_only():
    d = _drive(fixes=False, slip=(0.03,) * 4)
    r = replay.replay(d, ["odometry", "both", "kalman"])
    assert list(r.runs) == ["odometry"]
    assert r.runs["odometry"].metrics["fixes_scored"] == 0
    assert r.runs["odometry"].metrics["fix_prediction_rms_m"] is None
    assert any("no vision fixes" in n for n in r.notes)
    np.testing.assert_allclose(
        r.runs["odometry"].estimate, _integrate(d.wheel_positions, np.ones(4), VEHICLE), atol=1e-9
    )
    assert r.runs["odometry"].metrics["estimation_position_final_m"] > 0.02


def test_no_truth_no_estimation_metrics():
    d = _drive(truth=False, noise=(0.005, 0.002))
    m = replay.replay(d, ["both"]).runs["both"].metrics
    assert m["estimation_position_rms_m"] is None
    assert m["fixes_scored"] == _scorable(d)


def test_initial_pose_scores_every_fix():
    d = _drive(duration=10.0)
    r = replay.replay(d, ["odometry"], initial_pose=(0.0, 0.0, 0.0))
    assert r.runs["odometry"].metrics["fixes_scored"] == d.fix_arrival.size
    assert r.runs["odometry"].metrics["fix_prediction_rms_m"] < 1e-9


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("names", "needle"),
    [
        (["odometry", "nonsense"], "expected one of"),
        (["oracle"], "no truth"),
        (["both", "both"], "named twice"),
        ([], "at least one"),
        ("both", "expected a list"),
    ],
)
def test_refusals(names, needle):
    d = _drive(duration=5.0, truth=False)
    with pytest.raises(MecanumError) as exc:
        replay.replay(d, names)
    text = str(exc.value)
    assert needle in text
    assert "\n" not in text and len(text) <= 200


def test_vehicle_needed():
    d = _drive(duration=5.0)
    d2 = DriveLog(t=d.t, wheel_positions=d.wheel_positions)
    with pytest.raises(MecanumError, match="vehicle"):
        replay.replay(d2, ["odometry"])
    r = replay.replay(d2, ["odometry"], vehicle=VEHICLE)  # given: runs
    assert r.runs["odometry"].estimate.shape == (d.t.size, 3)


# --------------------------------------------------------------------------- outputs, CLI


def test_outputs(tmp_path):
    d = _drive(duration=10.0, noise=(0.005, 0.002), slip=(0.05,) * 4)
    r = replay.replay(d, ["odometry", "kalman"])
    missing = replay.write_outputs(r, tmp_path, "constructed")
    text = (tmp_path / "replay.csv").read_text().splitlines()
    assert text[0].split(",")[:3] == ["estimator", "fixes_scored", "fix_prediction_rms_m"]
    assert [row.split(",")[0] for row in text[1:]] == ["odometry", "kalman"]
    assert "| kalman |" in (tmp_path / "replay.md").read_text()
    assert any(m.startswith("estimates.wpilog not written") for m in missing)  # t starts at 0
    for line in missing:
        assert "not written" in line
    if not any(m.startswith("fix_error.png") for m in missing):
        assert (tmp_path / "fix_error.png").stat().st_size > 1000


@pytest.fixture
def fake_reader(monkeypatch):
    """mecanum.logs.read stood in by a reader of constructed drives by name."""
    import mecanum.logs

    drives = {"slip.wpilog": _drive(duration=10.0, noise=(0.005, 0.002), slip=(0.05,) * 4)}
    drives["nofix.csv"] = _drive(duration=5.0, fixes=False)
    drives["notruth.wpilog"] = _drive(duration=5.0, truth=False)

    def read(path, mapping=None):
        name = str(path).rsplit("/", 1)[-1]
        if name not in drives:
            raise MecanumError(f"{path}: no such log")
        return drives[name]

    monkeypatch.setattr(mecanum.logs, "read", read, raising=False)
    return drives


def test_cli_replay(tmp_path, fake_reader, capsys):
    out = tmp_path / "out"
    code = cli.main(["replay", "slip.wpilog", "--out", str(out), "--estimator", "odometry,both"])
    assert code == 0, capsys.readouterr().err
    assert (out / "replay.csv").exists() and (out / "replay.md").exists()
    assert "both: fix prediction RMS" in capsys.readouterr().out


def test_cli_no_fixes_says_why(tmp_path, fake_reader, capsys):
    out = tmp_path / "out"
    assert cli.main(["replay", "nofix.csv", "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "no fix score" in line]
    assert len(err) == 1 and len(err[0]) <= 200
    assert "no vision fixes" in (out / "replay.md").read_text()


@pytest.mark.parametrize(
    "extra",
    [
        ["slip.wpilog", "--estimator", "odometry,bogus"],
        ["slip.wpilog", "--estimator", ","],
        ["missing.wpilog"],
        ["slip.wpilog", "--vehicle", "no-such-scenario.toml"],
        ["notruth.wpilog", "--estimator", "oracle"],
    ],
)
def test_cli_bad_input(tmp_path, fake_reader, capsys, extra):
    out = tmp_path / "out"
    assert cli.main(["replay", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mecanum: error: ") and len(err[0]) <= 200
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no partial output, no temporary left


@pytest.mark.skipif(not WPIMATH, reason="robotpy-wpiutil (mecanum[wpilib]) is not installed")
def test_cli_wpilog_end_to_end(tmp_path, capsys):
    """A drive written as a .wpilog (mecanum.logs.wpilog), replayed by the command line: the
    scores those of the drive itself (the file's microsecond stamps aside), the estimates
    written back as /RealOutputs/Estimates/<name>."""
    from mecanum.logs import wpilog

    d = _drive(duration=12.0, noise=(0.005, 0.002), slip=(0.05,) * 4, latency=0.05, t0=2.0)
    log = wpilog.write(tmp_path / "drive.wpilog", d)
    out = tmp_path / "out"
    code = cli.main(["replay", str(log), "--out", str(out), "--estimator", "odometry,both,dropin"])
    assert code == 0, capsys.readouterr().err
    rows = (out / "replay.csv").read_text().splitlines()
    head = rows[0].split(",")
    direct = replay.replay(d, ["odometry", "both", "dropin"])
    for line in rows[1:]:
        cells = dict(zip(head, line.split(","), strict=True))
        want = direct.runs[cells["estimator"]].metrics["fix_prediction_rms_m"]
        assert float(cells["fix_prediction_rms_m"]) == pytest.approx(want, rel=1e-3)
    data = (out / "estimates.wpilog").read_bytes()
    for name in ("odometry", "both", "dropin"):
        assert f"/RealOutputs/Estimates/{name}".encode() in data
    assert (out / "fix_error.png").exists()


@pytest.mark.skipif(not WPIMATH, reason="robotpy-wpiutil (mecanum[wpilib]) is not installed")
def test_estimates_wpilog_of_a_long_drive(tmp_path):
    """30,000 samples and three estimates (about 6 MB of records): written whole (the
    DataLogWriter hung for good on a 54 s drive with two estimates when nothing flushed)."""
    from mecanum.logs import wpilog

    d = _drive(duration=60.0, dt=0.002, fixes=False, t0=1.0)
    est = {name: (d.t, d.true_pose) for name in ("a", "b", "c")}
    path = wpilog.write(tmp_path / "long.wpilog", d, est)
    back = replay.replay(logs.read(path), ["odometry"])
    assert back.runs["odometry"].estimate.shape == (d.t.size, 3)
