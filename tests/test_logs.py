"""Drive logs: .wpilog and CSV round trips, the simulated drive, malformed logs, mapping files."""

from __future__ import annotations

import math
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum import cli, kinematics, logs, scenario, sim
from mecanum.errors import MecanumError
from mecanum.logs import DriveLog, csvlog, entries, simulated
from mecanum.params import VehicleParams

wpiutil = pytest.importorskip("wpiutil", reason="robotpy-wpiutil (mecanum[wpilib]) is absent")
from mecanum.logs import wpilog  # noqa: E402

SHORT = """\
name = "short_log"

[timing]
duration = 1.5

[trajectory]
kind = "step"
target = [0.3, 0.1, 0.2]

[slip]
kind = "constant"
values = [0.02, 0.03, 0.04, 0.05]

[encoder]
counts_per_rev = {counts}
noise_rad = {noise}
seed = 3

[vision]
period = 0.4
latency = 0.05
noise_xy = 0.01
noise_heading = 0.0
dropout = 0.3
seed = 2

[estimator]
kind = "both"
"""

FIELDS = (
    "t",
    "wheel_positions",
    "gyro",
    "commands",
    "fix_arrival",
    "fix_capture",
    "fix_pose",
    "fix_std",
    "true_pose",
    "true_slip",
)


def _same(a: DriveLog, b: DriveLog) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=f)
    assert a.vehicle == b.vehicle


def _one_line(exc: pytest.ExceptionInfo, *words: str) -> None:
    text = str(exc.value)
    assert "\n" not in text and len(text) <= 200, text
    for w in words:
        assert w in text, (w, text)


# --------------------------------------------------------------------------- round trips

_num = st.floats(-1e3, 1e3, allow_nan=False)


@st.composite
def drives(draw) -> DriveLog:
    n = draw(st.integers(2, 12))
    us = np.cumsum(draw(st.lists(st.integers(1, 50_000), min_size=n, max_size=n)))
    t = us / 1e6  # the .wpilog clock is integer microseconds

    def rows(w: int) -> np.ndarray:
        return np.array(
            draw(st.lists(st.lists(_num, min_size=w, max_size=w), min_size=n, max_size=n))
        )

    f = draw(st.integers(0, 4))
    arrival = (
        np.sort(
            np.array(draw(st.lists(st.integers(1, 10**7), min_size=f, max_size=f)), dtype=float)
        )
        / 1e6
    )
    lag = np.array(draw(st.lists(st.floats(0, 0.5), min_size=f, max_size=f)))
    std = np.array(
        draw(
            st.lists(
                st.lists(st.one_of(st.just(math.nan), st.floats(1e-6, 10)), min_size=3, max_size=3),
                min_size=f,
                max_size=f,
            )
        )
    ).reshape(f, 3)
    opt = draw(
        st.fixed_dictionaries(
            {k: st.booleans() for k in ("gyro", "commands", "true_pose", "true_slip", "vehicle")}
        )
    )
    return DriveLog(
        t=t,
        wheel_positions=rows(4),
        gyro=rows(1)[:, 0] if opt["gyro"] else None,
        commands=rows(4) if opt["commands"] else None,
        true_pose=rows(3) if opt["true_pose"] else None,
        true_slip=rows(4) if opt["true_slip"] else None,
        fix_arrival=arrival,
        fix_capture=arrival - lag,
        fix_pose=np.array(
            draw(st.lists(st.lists(_num, min_size=3, max_size=3), min_size=f, max_size=f))
        ).reshape(f, 3),
        fix_std=std,
        vehicle=VehicleParams(wheel_radius=draw(st.floats(0.02, 0.5))) if opt["vehicle"] else None,
    )


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(drive=drives())
def test_a_drive_reads_back_exactly_from_a_wpilog(tmp_path: Path, drive: DriveLog) -> None:
    path = tmp_path / "d.wpilog"
    wpilog.write(path, drive)
    _same(drive, logs.read(path))


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(drive=drives())
def test_a_drive_reads_back_exactly_from_csv(tmp_path: Path, drive: DriveLog) -> None:
    path = tmp_path / "d.csv"
    csvlog.write(path, drive)
    _same(drive, logs.read(path))


def _small_drive(**kw) -> DriveLog:
    t = np.arange(1, 6) * 0.02
    base = dict(
        t=t,
        wheel_positions=np.outer(t, [1.0, 2.0, 3.0, 4.0]),
        fix_arrival=np.array([0.05]),
        fix_capture=np.array([0.04]),
        fix_pose=np.array([[1.0, 2.0, 0.5]]),
        fix_std=np.array([[0.1, 0.1, 0.05]]),
        true_pose=np.column_stack([t, -t, 0.1 * t]),
    )
    return DriveLog(**(base | kw))


# --------------------------------------------------------------------------- struct entries


def _records(path: Path) -> dict[str, tuple[str, list[int], list[bytes]]]:
    """Every entry of a .wpilog by name: type, timestamps, payloads (wpiutil only)."""
    reader = wpiutil.log.DataLogReader(str(path))
    names, out = {}, {}
    for rec in reader:
        if rec.isStart():
            d = rec.getStartData()
            names[d.entry] = d.name
            out.setdefault(d.name, (d.type, [], []))
        elif not rec.isControl():
            _, ts, raw = out[names[rec.getEntry()]]
            ts.append(rec.getTimestamp())
            raw.append(rec.getRaw())
    return out


def test_struct_entries_decode_with_wpilibs_own_struct_unpacking(tmp_path: Path) -> None:
    wpistruct = pytest.importorskip("wpiutil.wpistruct")
    geometry = pytest.importorskip("wpimath.geometry")
    drive = _small_drive(gyro=np.linspace(0.1, 0.5, 5))
    path = tmp_path / "d.wpilog"
    wpilog.write(path, drive, {"both": (drive.t, drive.true_pose + 1.0)})
    rec = _records(path)
    kind, ts, raw = rec[entries.VISION_POSE]
    assert kind == "struct:Pose2d" and ts == [50_000]
    pose = wpistruct.unpack(geometry.Pose2d, raw[0])
    assert (pose.X(), pose.Y(), pose.rotation().radians()) == (1.0, 2.0, 0.5)
    kind, ts, raw = rec[entries.ESTIMATE_PREFIX + "both"]
    assert kind == "struct:Pose2d" and ts == [20_000, 40_000, 60_000, 80_000, 100_000]
    p = wpistruct.unpack(geometry.Pose2d, raw[2])
    assert (p.X(), p.Y(), p.rotation().radians()) == pytest.approx((1.06, 0.94, 1.006), abs=1e-15)
    kind, _, raw = rec[entries.GYRO]
    assert kind == "struct:Rotation2d"
    assert wpistruct.unpack(geometry.Rotation2d, raw[4]).radians() == 0.5
    kind, _, raw = rec[entries.WHEEL_POSITIONS]
    assert kind == "struct:MecanumDriveWheelPositions"
    assert struct.unpack("<4d", raw[1]) == pytest.approx((0.04, 0.08, 0.12, 0.16), abs=1e-17)
    # the schemas, as WPILib writes them (wpimath's own for Pose2d and Rotation2d)
    for name in ("Pose2d", "Rotation2d", "Translation2d"):
        t = getattr(geometry, name)
        assert rec[f"/.schema/struct:{name}"][2] == [wpistruct.getSchema(t).encode()]
    assert rec["/.schema/struct:MecanumDriveWheelPositions"][2] == [
        b"double front_left;double front_right;double rear_left;double rear_right"
    ]
    kind, ts, raw = rec[entries.VISION_CAPTURE]
    assert kind == "double" and struct.unpack("<d", raw[0]) == (0.04,) and ts == [50_000]


# --------------------------------------------------------------------------- the simulated drive


def _scenario(tmp_path: Path, counts: int = 0, noise: float = 0.0, **more: str) -> Path:
    text = SHORT.format(counts=counts, noise=noise)
    for section, body in more.items():
        text += f"\n[{section}]\n{body}\n"
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_simulate_wpilog_reads_back_as_the_simulated_drive(tmp_path: Path) -> None:
    path = _scenario(tmp_path, counts=4096, noise=0.002)
    assert cli.main(["-q", "simulate", str(path), "--out", str(tmp_path / "run"), "--wpilog"]) == 0
    got = logs.read(tmp_path / "run" / simulated.RUN_WPILOG)
    result, want = simulated.drive_log(scenario.load(path))
    np.testing.assert_allclose(got.t, want.t, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(np.rint(got.t * 1e6), np.rint(want.t * 1e6))
    _same(replace(got, t=want.t, fix_arrival=want.fix_arrival), want)
    np.testing.assert_allclose(got.fix_arrival, want.fix_arrival, rtol=1e-15)
    # what the simulator's own files say, independently of the drive log
    log = np.loadtxt(tmp_path / "run" / "log.csv", delimiter=",", skiprows=1)
    head = (tmp_path / "run" / "log.csv").read_text().splitlines()[0].split(",")
    col = {c: i for i, c in enumerate(head)}
    log = log[log[:, 0] > 0]
    assert got.t.shape == (150,) and got.gyro is None
    np.testing.assert_allclose(got.true_pose[:, 0], log[:, col["x_true"]], atol=1e-8)
    np.testing.assert_allclose(got.commands[:, 2], log[:, col["w3_ref"]], atol=1e-7)
    fixes = np.genfromtxt(
        tmp_path / "run" / "fixes.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    arrived = fixes[fixes["verdict"] != "dropped"]
    assert 0 < arrived.shape[0] < fixes.shape[0]  # dropped fixes are not logged
    np.testing.assert_allclose(got.fix_capture, arrived["t_stamp"], atol=1e-9)
    np.testing.assert_allclose(got.fix_pose[:, 1], arrived["y_fix"], atol=1e-8)
    np.testing.assert_array_equal(got.fix_std[0], [0.01, 0.01, np.nan])
    # quantised encoders: every rim distance is R_w x a whole number of counts (+ noise)
    counts = got.wheel_positions / got.vehicle.wheel_radius / (2 * math.pi / 4096)
    assert np.abs(counts - np.rint(counts)).max() > 0.05  # the noise is in the log
    assert result.scenario.encoder.noise_rad == 0.002


def test_ideal_encoders_log_the_plants_wheel_angles(tmp_path: Path) -> None:
    sc = scenario.load(_scenario(tmp_path))
    p = sim.prepare(sc)
    sim.run_prepared(p)
    result = p.result()
    drive = simulated.from_run(result, result.log)
    q = p.record.plant.state[0]["q"][:4]  # the plant's wheel angles at the last sample
    assert drive.t[-1] == pytest.approx(sc.timing.duration)
    np.testing.assert_allclose(
        drive.wheel_positions[-1], sc.vehicle.wheel_radius * q, rtol=0, atol=1e-15
    )
    # and the wheel increments drive the kinematic plant's pose (slip 1 - s per wheel)
    jp_r = sc.vehicle.wheel_radius * kinematics.jacobian_pinv(sc.vehicle)
    pose = drive.true_pose[0].copy()
    for k in range(1, drive.t.shape[0]):
        d_theta = (
            drive.wheel_positions[k] - drive.wheel_positions[k - 1]
        ) / sc.vehicle.wheel_radius
        kinematics.wheel_step(jp_r, 1.0 - drive.true_slip[k], 0, d_theta, pose, 0)
    np.testing.assert_allclose(pose[:2], drive.true_pose[-1, :2], atol=2e-4)


def test_simulate_wpilog_refuses_a_run_without_a_log_and_writes_nothing(tmp_path: Path) -> None:
    path = _scenario(tmp_path, output="log_period = 0")
    out = tmp_path / "run"
    assert cli.main(["-q", "simulate", str(path), "--out", str(out), "--wpilog"]) == 2
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["short.toml"]


# --------------------------------------------------------------------------- malformed logs


def _raw_log(path: Path, records: list[tuple[str, str, int, bytes]]) -> Path:
    """A .wpilog of raw records (name, type, timestamp us, payload), in the given order."""
    log = wpiutil.DataLogWriter(str(path))
    ids = {}
    for name, kind, ts, data in records:
        if name not in ids:
            ids[name] = log.start(name, kind, "", 1)
        log.appendRaw(ids[name], data, ts)
    log.flush()
    log.stop()
    del log
    return path


def _wheels(*v: float) -> bytes:
    return struct.pack("<4d", *v)


W = "struct:MecanumDriveWheelPositions"


def test_a_truncated_wpilog_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "d.wpilog"
    wpilog.write(path, _small_drive())
    data = path.read_bytes()
    (tmp_path / "cut.wpilog").write_bytes(data[:-7])
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "cut.wpilog")
    _one_line(exc, "cut.wpilog", "truncated")
    (tmp_path / "junk.wpilog").write_bytes(b"WPILOX" + data[6:])
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "junk.wpilog")
    _one_line(exc, "not a .wpilog")


@pytest.mark.parametrize(
    "records, words",
    [
        (
            [(entries.WHEEL_POSITIONS, "struct:Pose2d", 10, b"\0" * 24)] * 2,
            ["/Drive/WheelPositions", "struct:Pose2d"],
        ),
        ([(entries.GYRO, "double", 10, b"\0" * 8)], ["/Drive/WheelPositions", "missing"]),
        (
            [
                (entries.WHEEL_POSITIONS, W, 20, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 10, _wheels(1, 1, 1, 1)),
            ],
            ["/Drive/WheelPositions", "earlier"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 20, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, _wheels(1, 1, 1, 1)),
            ],
            ["/Drive/WheelPositions", "time of the one before"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 10, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, _wheels(1, math.nan, 1, 1)),
            ],
            ["/Drive/WheelPositions", "record 1", "not finite"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 10, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, b"\0" * 24),
            ],
            ["/Drive/WheelPositions", "3 numbers"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 10, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, _wheels(1, 1, 1, 1)),
                (entries.VISION_POSE, "struct:Pose2d", 15, struct.pack("<3d", 0, math.inf, 0)),
            ],
            ["/Vision/Pose", "not finite"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 10, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, _wheels(1, 1, 1, 1)),
                (entries.VISION_POSE, "struct:Pose2d", 15, struct.pack("<3d", 0, 0, 0)),
                (entries.VISION_CAPTURE, "double", 15, struct.pack("<d", 1.0)),
            ],
            ["/Vision/CaptureTimestamp", "after it arrived"],
        ),
        (
            [
                (entries.WHEEL_POSITIONS, W, 10, _wheels(0, 0, 0, 0)),
                (entries.WHEEL_POSITIONS, W, 20, _wheels(1, 1, 1, 1)),
                (entries.VEHICLE, "json", 10, b'{"wheel_radius": -1}'),
            ],
            ["/Mecanum/Vehicle", "wheel_radius"],
        ),
    ],
    ids=[
        "wrong-struct",
        "no-wheels",
        "time-goes-back",
        "same-time",
        "nan",
        "short-record",
        "inf-fix",
        "capture-late",
        "bad-vehicle",
    ],
)
def test_a_malformed_wpilog_is_one_line_naming_the_entry(tmp_path: Path, records, words) -> None:
    path = _raw_log(tmp_path / "bad.wpilog", records)
    with pytest.raises(MecanumError) as exc:
        logs.read(path)
    _one_line(exc, "bad.wpilog", *words)


def test_entries_in_any_order_restarted_entries_and_no_fixes_still_read(tmp_path: Path) -> None:
    path = tmp_path / "any.wpilog"
    log = wpiutil.DataLogWriter(str(path))
    g = log.start(entries.GYRO, "struct:Rotation2d", "", 1)
    log.appendRaw(g, struct.pack("<d", 0.1), 10)
    log.appendRaw(g, struct.pack("<d", 0.3), 30)
    w = log.start(entries.WHEEL_POSITIONS, W, "", 1)
    log.appendRaw(w, _wheels(1, 2, 3, 4), 10)
    log.appendRaw(w, _wheels(2, 3, 4, 5), 20)
    log.finish(w, 25)
    other = log.start("/Something/Else", "string", "", 1)
    log.appendString(other, "ignored", 22)
    w2 = log.start(entries.WHEEL_POSITIONS, W, "", 26)  # the same entry again: joined
    log.appendRaw(w2, _wheels(3, 4, 5, 6), 30)
    log.flush()
    log.stop()
    del log
    drive = logs.read(path)
    np.testing.assert_array_equal(drive.t, [10e-6, 20e-6, 30e-6])
    np.testing.assert_array_equal(drive.wheel_positions[:, 0], [1, 2, 3])
    np.testing.assert_allclose(drive.gyro, [0.1, 0.2, 0.3])  # interpolated at 20 us
    assert drive.fix_arrival.shape == (0,) and drive.commands is None and drive.vehicle is None


def test_an_entry_restarted_with_another_type_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "two.wpilog"
    log = wpiutil.DataLogWriter(str(path))
    w = log.start(entries.WHEEL_POSITIONS, W, "", 1)
    log.appendRaw(w, _wheels(1, 2, 3, 4), 10)
    log.finish(w, 12)
    w = log.start(entries.WHEEL_POSITIONS, "double[]", "", 13)
    log.flush()
    log.stop()
    del log
    with pytest.raises(MecanumError) as exc:
        logs.read(path)
    _one_line(exc, "/Drive/WheelPositions", "double[]")


def test_a_drive_starting_at_zero_cannot_be_a_wpilog(tmp_path: Path) -> None:
    drive = _small_drive(t=np.arange(5) * 0.02)
    with pytest.raises(MecanumError) as exc:
        wpilog.write(tmp_path / "z.wpilog", drive)
    _one_line(exc, "t: sample 0", "1 us")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "odometry, fixes, words",
    [
        (
            "t,wheel1,wheel2,wheel3,wheel4\n0.1,0,0,0,0\n0.2,1,nan,1,1\n",
            None,
            ["line 3", "wheel2", "not finite"],
        ),
        ("t,wheel1,wheel2,wheel3\n0.1,0,0,0\n0.2,1,1,1\n", None, ["wheel4", "missing"]),
        (
            "t,wheel1,wheel2,wheel3,wheel4\n0.2,0,0,0,0\n0.1,1,1,1,1\n",
            None,
            ["column t", "not later"],
        ),
        (
            "t,wheel1,wheel2,wheel3,wheel4\n0.1,0,0,0,0\n0.2,1,x,1,1\n",
            None,
            ["line 3", "wheel2", "not a number"],
        ),
        (
            "t,wheel1,wheel2,wheel3,wheel4,gyro,cmd1\n0.1,0,0,0,0,0,0\n0.2,1,1,1,1,0,0\n",
            None,
            ["cmd2", "missing"],
        ),
        (
            "t,wheel1,wheel2,wheel3,wheel4,speed\n0.1,0,0,0,0,0\n0.2,1,1,1,1,0\n",
            None,
            ["unknown column 'speed'"],
        ),
        ("t,wheel1,wheel2,wheel3,wheel4\n0.1,0,0,0,0\n0.2,1,1,1\n", None, ["line 3", "4 cells"]),
        (
            "t,wheel1,wheel2,wheel3,wheel4\n0.1,0,0,0,0\n0.2,1,1,1,1\n",
            "t_arrival,t_capture,x,y,theta\n0.1,0.2,0,0,0\n",
            ["d.fixes.csv", "t_capture", "after it arrived"],
        ),
    ],
    ids=[
        "nan",
        "no-wheel4",
        "time-goes-back",
        "text",
        "half-a-group",
        "unknown",
        "short-row",
        "capture-late",
    ],
)
def test_a_malformed_csv_is_one_line_naming_the_column(
    tmp_path: Path, odometry, fixes, words
) -> None:
    (tmp_path / "d.csv").write_text(odometry)
    if fixes is not None:
        (tmp_path / "d.fixes.csv").write_text(fixes)
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "d.csv")
    _one_line(exc, *words)


def test_a_csv_a_spreadsheet_wrote_reads(tmp_path: Path) -> None:
    (tmp_path / "drive.csv").write_text(
        "wheel1,wheel2,wheel3,wheel4,t\r\n0,0,0,0,0.5\r\n0.1,0.1,0.1,0.1,0.52\r\n"
    )
    (tmp_path / "drive.fixes.csv").write_text(
        "t_arrival,x,y,theta,t_capture,std_x\n0.51,1,2,3,0.5,0.2\n"
    )
    with pytest.raises(MecanumError) as exc:  # std_x without std_y and std_theta
        logs.read(tmp_path / "drive.csv")
    _one_line(exc, "std_y", "missing")
    (tmp_path / "drive.fixes.csv").write_text(
        "t_arrival,x,y,theta,t_capture,std_x,std_y,std_theta\n0.51,1,2,3,0.5,0.2,,\n"
    )
    drive = logs.read(tmp_path / "drive.csv")
    np.testing.assert_array_equal(drive.t, [0.5, 0.52])
    np.testing.assert_array_equal(drive.fix_std, [[0.2, np.nan, np.nan]])
    assert drive.fix_capture.tolist() == [0.5] and drive.vehicle is None


# --------------------------------------------------------------------------- mapping files


def test_a_mapping_file_renames_entries_scales_and_sets_the_vehicle(tmp_path: Path) -> None:
    path = _raw_log(
        tmp_path / "robot.wpilog",
        [
            ("/MyDrive/Positions", "double[]", 1_000_000, _wheels(0, 0, 0, 0)),
            ("/MyDrive/Yaw", "double", 1_000_000, struct.pack("<d", 90.0)),
            ("/MyDrive/Positions", "double[]", 1_020_000, _wheels(1, 2, 3, 4)),
            ("/MyDrive/Yaw", "double", 1_020_000, struct.pack("<d", 180.0)),
            ("/Drive/Gyro", "struct:Rotation2d", 1_000_000, struct.pack("<d", 7.0)),
            ("/Cam/Pose", "double[]", 1_010_000, struct.pack("<3d", 1, 2, 3)),
        ],
    )
    mapping = tmp_path / "map.toml"
    mapping.write_text(
        '[entries]\nwheel_positions = "/MyDrive/Positions"\ngyro = "/MyDrive/Yaw"\n'
        'vision_pose = "/Cam/Pose"\n\n[vehicle]\nwheel_radius = 0.05\n\n'
        f"[scale]\nwheel_positions = {2 * math.pi * 0.05!r}\ngyro = {math.pi / 180!r}\n"
    )
    drive = logs.read(path, mapping)
    np.testing.assert_allclose(
        drive.wheel_positions[1], np.array([1, 2, 3, 4]) * 2 * math.pi * 0.05
    )
    np.testing.assert_allclose(drive.gyro, [math.pi / 2, math.pi])
    assert drive.vehicle.wheel_radius == 0.05
    np.testing.assert_array_equal(drive.fix_pose, [[1, 2, 3]])
    assert drive.fix_capture.tolist() == [1.01]  # no capture entry: the arrival
    assert np.isnan(drive.fix_std).all()
    with pytest.raises(MecanumError) as exc:  # the defaults do not find the odometry
        logs.read(path)
    _one_line(exc, "/Drive/WheelPositions", "missing")


@pytest.mark.parametrize(
    "text, words",
    [
        ('[entries]\nwheels = "/x"\n', ["map.toml", "entries.wheels", "unknown input"]),
        ("[entries]\ngyro = 3\n", ["entries.gyro", "entry name"]),
        ("[vehicle]\nwheel_radius = -1\n", ["map.toml", "wheel_radius"]),
        ("[vehicle]\ncolour = 1\n", ["vehicle.colour", "unknown field"]),
        ("[scale]\ngyro = 0\n", ["scale.gyro", "non-zero"]),
        ("[scale]\ntrue_pose = 2\n", ["scale.true_pose"]),
        ("[mapping]\n", ["unknown table"]),
        ("[entries\n", ["not a TOML file"]),
    ],
)
def test_a_bad_mapping_file_is_one_line_naming_the_key(tmp_path: Path, text: str, words) -> None:
    path = tmp_path / "d.wpilog"
    wpilog.write(path, _small_drive())
    (tmp_path / "map.toml").write_text(text)
    with pytest.raises(MecanumError) as exc:
        logs.read(path, tmp_path / "map.toml")
    _one_line(exc, *words)


def test_an_unknown_suffix_and_entries_with_a_csv_are_refused(tmp_path: Path) -> None:
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "drive.txt")
    _one_line(exc, ".wpilog or .csv")
    csvlog.write(tmp_path / "d.csv", _small_drive())
    (tmp_path / "map.toml").write_text('[entries]\ngyro = "/G"\n')
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "d.csv", tmp_path / "map.toml")
    _one_line(exc, "[entries]", "CSV")


def test_docs_logs_md_lists_every_entry_and_column() -> None:
    text = (Path(__file__).resolve().parents[1] / "docs" / "logs.md").read_text("utf-8")
    for key, name in entries.INPUTS.items():
        assert f"| `{name}` | `{wpilog.ACCEPTED_TYPES[key][0]}`" in text, name
        assert f"`{key}`" in text, key
    assert f"| `{entries.ESTIMATE_PREFIX}<name>` | `struct:Pose2d`" in text
    for cols in (*csvlog.ODOMETRY_GROUPS.values(), *csvlog.FIX_GROUPS.values()):
        shown = (
            f"`{cols[0]}` … `{cols[-1]}`" if len(cols) == 4 else ", ".join(f"`{c}`" for c in cols)
        )
        assert f"| {shown} |" in text, cols
    for schema in wpilog.STRUCT_SCHEMAS.values():
        assert " ".join(schema.split()) in " ".join(text.split()), schema


def test_simulate_wpilog_refuses_future_stamped_fixes_and_writes_nothing(tmp_path: Path) -> None:
    path = _scenario(tmp_path, faults="future_fraction = 1.0\nfuture_offset = 0.2")
    out = tmp_path / "run"
    assert cli.main(["-q", "simulate", str(path), "--out", str(out), "--wpilog"]) == 2
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["short.toml"]


def test_without_robotpy_wpiutil_a_wpilog_is_one_line_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setitem(__import__("sys").modules, "wpiutil", None)  # import wpiutil fails
    with pytest.raises(MecanumError) as exc:
        logs.read(tmp_path / "d.wpilog")
    _one_line(exc, "robotpy-wpiutil", "mecanum[wpilib]")
    path = _scenario(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["-q", "simulate", str(path), "--out", str(out), "--wpilog"]) == 2
    assert "mecanum[wpilib]" in capsys.readouterr().err and not out.exists()


def test_four_wheel_entries_make_the_wheel_positions(tmp_path: Path) -> None:
    """AdvantageKit logs each module's input as its own ``double`` entry: a mapping file's
    ``wheel_positions`` may name four (FL, FR, RL, RR). A wheel logged at other times is
    interpolated onto the first wheel's; a missing or mistyped one is one line naming it."""
    names = [f"/Drive/Module{i}/PositionMeters" for i in range(4)]
    recs = []
    for k in range(1, 6):
        for i, name in enumerate(names):
            ts = 20_000 * k + (0 if i < 3 else 10_000)  # RR logged half a loop later
            recs.append((name, "double", ts, struct.pack("<d", 0.1 * k * (i + 1))))
    path = _raw_log(tmp_path / "ak.wpilog", recs)
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        "[entries]\nwheel_positions = [" + ", ".join(f'"{n}"' for n in names) + "]\n"
    )
    drive = logs.read(path, mapping)
    np.testing.assert_allclose(drive.t, 0.02 * np.arange(1, 6))
    k = np.arange(1, 6)
    want = np.column_stack([0.1 * k, 0.2 * k, 0.3 * k, 0.4 * (k - 0.5)])
    want[0, 3] = 0.4  # before its first record: the first value
    np.testing.assert_allclose(drive.wheel_positions, want, atol=1e-12)
    short = tmp_path / "short.toml"
    short.write_text(f'[entries]\nwheel_positions = ["{names[0]}", "{names[1]}"]\n')
    with pytest.raises(MecanumError) as exc:
        logs.read(path, short)
    _one_line(exc, "entries.wheel_positions", "four")
    other = tmp_path / "other.toml"
    other.write_text(
        "[entries]\nwheel_positions = ["
        + ", ".join(f'"{n}"' for n in [*names[:3], "/Drive/Module9/PositionMeters"])
        + "]\n"
    )
    with pytest.raises(MecanumError) as exc:
        logs.read(path, other)
    _one_line(exc, "/Drive/Module9/PositionMeters", "missing")
