"""A :class:`~mecanum.logs.drive.DriveLog` to and from a WPILib ``.wpilog`` file.

Written through robotpy-wpiutil's ``DataLogWriter`` and read through its ``DataLogReader``
(``pip install 'mecanum[wpilib]'``; imported when called). The entries are
:mod:`mecanum.logs.entries`; docs/logs.md lists their types and units.

The log's clock: every record's timestamp is the drive's time in integer microseconds,
``round(t * 1e6)`` (so times are kept to the microsecond). DataLog stores a timestamp of 0 as
"now", so a drive must start at t >= 1 us (a robot's FPGA clock does; the simulator's drive
starts with the encoders' first sample, :mod:`mecanum.logs.simulated`).

Struct entries are written as WPILib writes them: the type ``struct:<Name>``, the payload the
struct's fields as little-endian doubles in schema order, and the schemas under
``/.schema/struct:<Name>`` (type ``structschema``) with WPILib's own schema strings, so
AdvantageScope and wpiutil's struct unpacking decode them:

- ``Pose2d``: ``Translation2d translation;Rotation2d rotation`` (x m, y m, heading rad);
- ``Rotation2d``: ``double value`` (rad);
- ``MecanumDriveWheelPositions``: ``double front_left;double front_right;double
  rear_left;double rear_right`` (m).

Records are written in time order (at one time: the order of :data:`entries.INPUTS`, then the
estimates). The reader takes records in any order between entries, an entry started several
times (its records joined), finish records, metadata records and entries it does not know;
within one entry, times must not decrease. A file that ends inside a record is refused
(DataLogReader stops there silently; the reader checks the framing itself).
"""

from __future__ import annotations

import errno
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..errors import MecanumError
from ..params import VehicleParams
from . import entries as E
from .drive import DriveLog

STRUCT_SCHEMAS = {
    "Translation2d": "double x;double y",
    "Rotation2d": "double value",
    "Pose2d": "Translation2d translation;Rotation2d rotation",
    "MecanumDriveWheelPositions": (
        "double front_left;double front_right;double rear_left;double rear_right"
    ),
}
"""WPILib's schema of every struct the project writes (type name: schema), nested first."""

_POSE, _ROT, _WHEELS = "struct:Pose2d", "struct:Rotation2d", "struct:MecanumDriveWheelPositions"
_DOUBLES = {_POSE: 3, _ROT: 1, _WHEELS: 4}
"""Struct types by the doubles they pack."""

ACCEPTED_TYPES = {
    "wheel_positions": (_WHEELS, "double[]"),
    "gyro": (_ROT, "double"),
    "commands": ("double[]",),
    "vision_pose": (_POSE, "double[]"),
    "vision_capture": ("double",),
    "vision_std_devs": ("double[]",),
    "true_pose": (_POSE, "double[]"),
    "true_slip": ("double[]",),
    "vehicle": ("json", "string"),
}
"""The types the reader takes for each input (the first is what the writer writes; a
``double[]`` holds the same numbers as the struct, in its order)."""

_WIDTH = {
    "wheel_positions": 4,
    "gyro": 1,
    "commands": 4,
    "vision_pose": 3,
    "vision_capture": 1,
    "vision_std_devs": 3,
    "true_pose": 3,
    "true_slip": 4,
}
"""Numbers in one record of each input."""

US = 1e6
"""Log timestamps per second (microseconds)."""

FLUSH_RECORDS = 4096
"""Records written between flushes: robotpy-wpiutil 2026.2.2's ``DataLogWriter`` hung for
good (a futex wait in ``appendRaw``) once about 4 MB had been appended unflushed (120,000
records of 24 bytes; a 54 s drive at 100 Hz with two estimates); flushed every 1,000 it
wrote them."""


def _wpiutil():
    try:
        import wpiutil
        import wpiutil.log
    except ImportError as exc:
        raise MecanumError(
            f".wpilog files need robotpy-wpiutil: pip install 'mecanum[wpilib]' ({exc})"
        ) from None
    return wpiutil


def require() -> None:
    """Raise a one-line :class:`MecanumError` naming the extra when robotpy-wpiutil is
    missing (call it before a long run whose output includes a ``.wpilog``)."""
    _wpiutil()


def _where(path: str | os.PathLike[str]) -> str:
    """The file as a message names it (its name; the whole path when short)."""
    text = os.fspath(path)
    return text if len(text) <= 60 else Path(text).name


def _stamps(name: str, t: np.ndarray) -> np.ndarray:
    us = np.rint(np.asarray(t, dtype=float) * US)
    if us.size and (us < 1).any():
        bad = int(np.argmax(us < 1))
        raise MecanumError(
            f"{name}: sample {bad} at {t[bad]:.9g} s: a .wpilog timestamp must be >= 1 us "
            "(DataLog stores 0 as 'now')"
        )
    if us.size and (us >= 2.0**62).any():
        raise MecanumError(f"{name}: a time is too large for a .wpilog timestamp")
    return us.astype(np.int64)


def _check_estimate(name: str, t: object, poses: object) -> tuple[np.ndarray, np.ndarray]:
    label = f"estimates[{name!r}]"
    try:
        tt = np.array(t, dtype=float)
        pp = np.array(poses, dtype=float)
    except (TypeError, ValueError):
        raise MecanumError(f"{label}: expected (t, poses) of numbers") from None
    if tt.ndim != 1 or pp.shape != (tt.shape[0], 3):
        raise MecanumError(f"{label}: expected t (N,) and poses (N, 3), got {tt.shape}, {pp.shape}")
    if not (np.isfinite(tt).all() and np.isfinite(pp).all()):
        raise MecanumError(f"{label}: not finite")
    if (np.diff(tt) < 0).any():
        raise MecanumError(f"{label}: times decrease")
    return tt, pp


def write(
    path: str | os.PathLike[str],
    drive: DriveLog,
    estimates: Mapping[str, tuple[object, object]] | None = None,
) -> Path:
    """Write ``drive`` (and every estimate, ``name: (t (N,) s, poses (N, 3))``, as a
    ``struct:Pose2d`` entry :data:`entries.ESTIMATE_PREFIX` + name) to ``path`` as a
    ``.wpilog``; returns the path.

    Entries: wheel positions, gyro, commands, true pose and true slip at every odometry
    sample (each only when the drive has it), one vision pose, capture timestamp and std
    devs (when any is finite) per fix at its arrival, the vehicle (JSON) once at the first
    sample when known. The file appears whole or not at all (written beside it, then
    renamed). A drive starting before 1 us, or an estimate that is not finite, is a
    :class:`MecanumError`.
    """
    wpiutil = _wpiutil()
    estimates = dict(estimates or {})
    checked = {n: _check_estimate(n, *v) for n, v in estimates.items()}
    for n in checked:
        if not isinstance(n, str) or not n or "/" in n:
            raise MecanumError(f"estimates: {n!r} is not an entry name (no '/', not empty)")
    t_us = _stamps("t", drive.t)
    series: list[tuple[str, str, np.ndarray, np.ndarray]] = []  # name, type, stamps, values

    def add(name: str, kind: str, stamps: np.ndarray, values: np.ndarray) -> None:
        series.append((name, kind, stamps, np.ascontiguousarray(values, dtype="<f8")))

    add(E.WHEEL_POSITIONS, _WHEELS, t_us, drive.wheel_positions)
    if drive.gyro is not None:
        add(E.GYRO, _ROT, t_us, drive.gyro[:, None])
    if drive.commands is not None:
        add(E.COMMANDS, "double[]", t_us, drive.commands)
    if drive.fix_arrival.size:
        f_us = _stamps("fix_arrival", drive.fix_arrival)
        add(E.VISION_POSE, _POSE, f_us, drive.fix_pose)
        add(E.VISION_CAPTURE, "double", f_us, drive.fix_capture[:, None])
        has_std = np.isfinite(drive.fix_std).any(axis=1)
        if has_std.any():
            add(E.VISION_STD_DEVS, "double[]", f_us[has_std], drive.fix_std[has_std])
    if drive.true_pose is not None:
        add(E.TRUE_POSE, _POSE, t_us, drive.true_pose)
    if drive.true_slip is not None:
        add(E.TRUE_SLIP, "double[]", t_us, drive.true_slip)
    for name, (tt, pp) in checked.items():
        add(E.ESTIMATE_PREFIX + name, _POSE, _stamps(f"estimates[{name!r}]", tt), pp)

    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    t0 = int(t_us[0])
    try:
        try:
            log = wpiutil.DataLogWriter(str(tmp))
        except RuntimeError as exc:  # DataLogWriter's open failed: an OS error on the file
            code = errno.ENOENT if "No such file" in str(exc) else errno.EIO
            raise OSError(code, str(exc), str(target)) from None
        try:
            for type_name, schema in STRUCT_SCHEMAS.items():
                log.addSchema(f"struct:{type_name}", "structschema", schema, t0)
            ids = [log.start(name, kind, "", t0) for name, kind, _, _ in series]
            if drive.vehicle is not None:
                vid = log.start(E.VEHICLE, "json", "", t0)
                log.appendString(vid, vehicle_json(drive.vehicle), t0)
            stamps = np.concatenate([s for _, _, s, _ in series])
            which = np.concatenate(
                [np.full(s.shape[0], k) for k, (_, _, s, _) in enumerate(series)]
            )
            row = np.concatenate([np.arange(s.shape[0]) for _, _, s, _ in series])
            order = np.argsort(stamps, kind="stable")  # time order; at one time, entry order
            blobs = [[v.tobytes() for v in vals] for _, _, _, vals in series]
            doubles = [kind == "double" for _, kind, _, _ in series]
            arrays = [kind == "double[]" for _, kind, _, _ in series]
            for n, j in enumerate(order.tolist()):
                if n and n % FLUSH_RECORDS == 0:
                    log.flush()  # DataLogWriter deadlocks once a few MB wait unflushed
                k, r, ts = int(which[j]), int(row[j]), int(stamps[j])
                if doubles[k]:
                    log.appendDouble(ids[k], float(series[k][3][r, 0]), ts)
                elif arrays[k]:
                    log.appendDoubleArray(ids[k], series[k][3][r].tolist(), ts)
                else:
                    log.appendRaw(ids[k], blobs[k][r], ts)
            log.flush()
        finally:
            log.stop()
            del log
        if not tmp.exists():
            raise MecanumError(f"{_where(target)}: DataLog could not create the file")
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def vehicle_json(vehicle: VehicleParams) -> str:
    """The vehicle as the :data:`entries.VEHICLE` JSON (every VehicleParams field, SI)."""
    return json.dumps({f.name: getattr(vehicle, f.name) for f in fields(vehicle)})


def vehicle_from_json(text: str, where: str) -> VehicleParams:
    """The :class:`VehicleParams` of an :data:`entries.VEHICLE` JSON string (``where``
    names it in a message)."""
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise MecanumError(f"{where}: not JSON ({exc.args[0][:60]})") from None
    if not isinstance(data, dict):
        raise MecanumError(f"{where}: expected a JSON object of VehicleParams fields")
    known = {f.name for f in fields(VehicleParams)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise MecanumError(f"{where}: unknown field {unknown[0][:40]!r}")
    try:
        return VehicleParams(**data)
    except MecanumError as exc:
        raise MecanumError(f"{where}: {exc}") from None
    except TypeError:
        raise MecanumError(f"{where}: expected numbers") from None


# --------------------------------------------------------------------------- reading


def _framing_end(buf: bytes) -> tuple[int, int]:
    """(records, end): how many whole records the file's framing holds and the byte where
    the last whole one ends (the length of the file when it is not truncated). The header:
    ``WPILOG``, version (2 bytes), extra header length (4 bytes, little-endian) and the extra
    header; each record: a byte of field lengths (entry id 1-4, payload size 1-4, timestamp
    1-8 bytes), the fields, the payload."""
    if len(buf) < 12:
        return 0, 0
    pos = 12 + int.from_bytes(buf[8:12], "little")
    n = 0
    size = len(buf)
    while pos < size:
        bits = buf[pos]
        le, ls, lt = (bits & 3) + 1, ((bits >> 2) & 3) + 1, ((bits >> 4) & 7) + 1
        head = 1 + le + ls + lt
        if pos + head > size:
            break
        payload = int.from_bytes(buf[pos + 1 + le : pos + 1 + le + ls], "little")
        if pos + head + payload > size:
            break
        pos += head + payload
        n += 1
    return n, pos


class _Entry:
    """The records of one entry name: its type, timestamps (us) and payloads."""

    __slots__ = ("kind", "stamps", "values")

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.stamps: list[int] = []
        self.values: list[object] = []


def _scan(path: str | os.PathLike[str], wanted: set[str]) -> dict[str, _Entry]:
    """Every record of the entries named in ``wanted``, by name, in file order."""
    wpiutil = _wpiutil()
    where = _where(path)
    try:
        buf = Path(path).read_bytes()
    except OSError as exc:
        raise MecanumError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    reader = wpiutil.log.DataLogReader(buf, where)
    if not reader.isValid():
        raise MecanumError(f"{where}: not a .wpilog file (no WPILOG header of version 1.0)")
    whole, end = _framing_end(buf)
    if end != len(buf):
        raise MecanumError(
            f"{where}: truncated: the record at byte {end} is cut off (the file ends at byte "
            f"{len(buf)})"
        )
    live: dict[int, tuple[str, str]] = {}  # entry id: (name, type)
    found: dict[str, _Entry] = {}
    count = 0
    for rec in reader:
        count += 1
        if rec.isControl():
            if rec.isStart():
                d = rec.getStartData()
                live[d.entry] = (d.name, d.type)
                if d.name in wanted:
                    have = found.get(d.name)
                    if have is None:
                        found[d.name] = _Entry(d.type)
                    elif have.kind != d.type:
                        raise MecanumError(
                            f"{where}: entry {d.name}: started as {have.kind} and again as {d.type}"
                        )
            elif rec.isFinish():
                live.pop(rec.getFinishEntry(), None)
            continue
        info = live.get(rec.getEntry())
        if info is None:
            raise MecanumError(
                f"{where}: record {count} (entry id {rec.getEntry()}) has no start record before it"
            )
        if info[0] in found:
            e = found[info[0]]
            e.stamps.append(rec.getTimestamp())
            e.values.append(rec.getString() if e.kind in ("string", "json") else rec.getRaw())
    if count != whole:
        raise MecanumError(
            f"{where}: DataLogReader stopped after {count} of {whole} records (a damaged record)"
        )
    return found


def _numbers(
    where: str, name: str, e: _Entry, width: int, nan: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,) us, values (n, width)) of a numeric entry, checked: sizes, finite (NaN
    allowed with ``nan``), times not decreasing."""
    n = len(e.values)
    t = np.array(e.stamps, dtype=np.int64)
    if e.kind == "double":
        want = 8
    elif e.kind in _DOUBLES:
        want = 8 * _DOUBLES[e.kind]
    else:
        want = None  # double[]: any multiple of 8, checked below
    out = np.empty((n, width))
    for k, raw in enumerate(e.values):
        size = len(raw)
        if (want is not None and size != want) or (want is None and size != 8 * width):
            got = f"{size // 8} numbers" if size % 8 == 0 else f"{size} bytes"
            raise MecanumError(
                f"{where}: entry {name} ({e.kind}): record {k} at {t[k] / US:.6g} s holds {got}, "
                f"expected {width}"
            )
        out[k] = np.frombuffer(raw, dtype="<f8")
    bad = np.isinf(out) if nan else ~np.isfinite(out)
    if n and bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise MecanumError(f"{where}: entry {name}: record {k} at {t[k] / US:.6g} s is not finite")
    if n > 1 and (np.diff(t) < 0).any():
        k = int(np.argmax(np.diff(t) < 0)) + 1
        raise MecanumError(
            f"{where}: entry {name}: record {k} at {t[k] / US:.6g} s is earlier than the one "
            "before it"
        )
    return t, out


def _at(t_src: np.ndarray, v: np.ndarray, t: np.ndarray, hold: bool) -> np.ndarray:
    """``v`` (sampled at ``t_src``) at the odometry times ``t``: itself when logged at the
    same times; otherwise the last value at or before each time (``hold``, for set-points)
    or linear interpolation (for continuous signals), the first or last value outside the
    records' span."""
    if t_src.shape == t.shape and (t_src == t).all():
        return v
    if hold:
        idx = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, t_src.shape[0] - 1)
        return v[idx]
    return np.column_stack([np.interp(t, t_src, v[:, j]) for j in range(v.shape[1])])


def _per_wheel(
    where: str, found: dict[str, _Entry], names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray] | None:
    """(t us, (n, 4) positions) from four ``double`` entries (FL, FR, RL, RR; AdvantageKit logs
    each module's input as its own entry): the first wheel's records are the odometry
    samples, the others taken at those times (as logged when logged at the same
    timestamps, else interpolated linearly)."""
    cols = []
    for name in names:
        e = found.get(name)
        if e is None or not e.values:
            raise MecanumError(f"{where}: entry {name}: missing (a wheel's position)")
        cols.append(_numbers(where, name, e, 1))
    t0 = cols[0][0]
    return t0, np.column_stack([_at(t, v, t0, hold=False)[:, 0] for t, v in cols])


def read(
    path: str | os.PathLike[str], entries: Mapping[str, str | Sequence[str]] | None = None
) -> DriveLog:
    """The :class:`DriveLog` of a ``.wpilog``; ``entries`` maps input keys
    (:data:`entries.INPUTS`) to the log's entry names (missing keys: the defaults; an empty
    name: not read; ``wheel_positions`` may be four names of ``double`` entries, FL, FR, RL,
    RR, one per wheel: :func:`_per_wheel`).

    Odometry samples are the wheel-position records (required, times strictly increasing).
    The gyro, commands, true pose and true slip are taken at those times: as logged when
    logged at the same timestamps, else the gyro and true pose interpolated linearly (the
    gyro as logged: continuous, not wrapped), the commands and slip held from the last
    record at or before
    (the first record before it). A vision fix is a pose record; its capture time is the
    capture record at the same timestamp (else its arrival: no latency), its std devs the
    std-dev record at the same timestamp (else NaN). Every problem is one
    :class:`MecanumError` naming the file and the entry.
    """
    where = _where(path)
    names = dict(E.INPUTS)
    for key, value in (entries or {}).items():
        if key not in names:
            raise MecanumError(
                f"{where}: unknown input {key!r} (expected one of {', '.join(E.INPUTS)})"
            )
        four = key == "wheel_positions" and isinstance(value, list | tuple) and len(value) == 4
        if not (isinstance(value, str) or (four and all(isinstance(v, str) and v for v in value))):
            raise MecanumError(
                f"{where}: input {key}: expected an entry name, got {str(value)[:60]!r}"
            )
        names[key] = value
    per_wheel = names["wheel_positions"] if not isinstance(names["wheel_positions"], str) else ()
    if per_wheel:
        names["wheel_positions"] = ""  # read from the four below
    wanted = {n for n in names.values() if n} | set(per_wheel)
    found = _scan(path, wanted)
    for name in per_wheel:
        e = found.get(name)
        if e is not None and e.kind != "double":
            raise MecanumError(f"{where}: entry {name}: type {e.kind[:60]}, expected double")
    for key, name in names.items():
        e = found.get(name) if name else None
        if e is not None and e.kind not in ACCEPTED_TYPES[key]:
            raise MecanumError(
                f"{where}: entry {name}: type {e.kind[:60]}, expected "
                + " or ".join(ACCEPTED_TYPES[key])
            )

    def numbers(key: str) -> tuple[np.ndarray, np.ndarray] | None:
        name = names[key]
        e = found.get(name) if name else None
        if e is None or not e.values:
            return None
        return _numbers(where, name, e, _WIDTH[key], nan=key == "vision_std_devs")

    wname = names["wheel_positions"]
    wheels = _per_wheel(where, found, per_wheel) if per_wheel else numbers("wheel_positions")
    if per_wheel:
        wname = per_wheel[0]
    if wheels is None:
        raise MecanumError(f"{where}: entry {wname or '(wheel_positions)'}: missing (the odometry)")
    t_us, wheel_positions = wheels
    if t_us.shape[0] < 2:
        raise MecanumError(
            f"{where}: entry {wname}: {t_us.shape[0]} record(s), expected at least 2"
        )
    if (np.diff(t_us) == 0).any():
        k = int(np.argmax(np.diff(t_us) == 0)) + 1
        raise MecanumError(
            f"{where}: entry {wname}: record {k} at {t_us[k] / US:.6g} s has the "
            "time of the one before it"
        )
    t = t_us / US
    kw: dict[str, object] = {}
    for key, hold in (
        ("gyro", False),
        ("commands", True),
        ("true_pose", False),
        ("true_slip", True),
    ):
        got = numbers(key)
        if got is None:
            continue
        ts, v = got
        kw[key] = _at(ts, v, t_us, hold)
    if "gyro" in kw:
        kw["gyro"] = kw["gyro"][:, 0]
    pose = numbers("vision_pose")
    if pose is not None:
        f_us, fix_pose = pose
        capture = _same_stamp(numbers("vision_capture"), f_us, f_us[:, None] / US)[:, 0]
        std = _same_stamp(numbers("vision_std_devs"), f_us, np.full((f_us.shape[0], 3), np.nan))
        kw.update(fix_arrival=f_us / US, fix_capture=capture, fix_pose=fix_pose, fix_std=std)
        bad = np.isfinite(std) & (std <= 0)
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            raise MecanumError(
                f"{where}: entry {names['vision_std_devs']}: fix {k}: a std dev <= 0"
            )
        late = capture > f_us / US
        if late.any():
            k = int(np.argmax(late))
            raise MecanumError(
                f"{where}: entry {names['vision_capture']}: fix {k} captured at {capture[k]:.6g} "
                "s, "
                f"after it arrived ({f_us[k] / US:.6g} s)"
            )
    vname = names["vehicle"]
    ve = found.get(vname) if vname else None
    if ve is not None and ve.values:
        kw["vehicle"] = vehicle_from_json(str(ve.values[-1]), f"{where}: entry {vname}")
    try:
        return DriveLog(t=t, wheel_positions=wheel_positions, source=os.fspath(path), **kw)
    except MecanumError as exc:
        raise MecanumError(f"{where}: {exc}") from None


def _same_stamp(
    got: tuple[np.ndarray, np.ndarray] | None, f_us: np.ndarray, default: np.ndarray
) -> np.ndarray:
    """The records of ``got`` logged at each fix's timestamp (the j-th at one timestamp for
    the j-th fix there), ``default`` where there is none."""
    out = default.copy()
    if got is None:
        return out
    ts, v = got
    by: dict[int, list[int]] = {}
    for k, s in enumerate(ts.tolist()):
        by.setdefault(s, []).append(k)
    for i, s in enumerate(f_us.tolist()):
        rows = by.get(s)
        if rows:
            out[i] = v[rows.pop(0)]
    return out
