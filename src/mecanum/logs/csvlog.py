"""A :class:`~mecanum.logs.drive.DriveLog` to and from CSV files (what a spreadsheet exports).

Two files, one row per sample, a header row of column names (any order), SI units, numbers
as text (``.`` decimal point):

- the odometry, ``NAME.csv``: ``t`` (s), ``wheel1`` .. ``wheel4`` (m, FL, FR, RL, RR:
  distance each wheel's rim has turned), optional groups ``gyro`` (rad), ``cmd1`` .. ``cmd4``
  (rad/s), ``x_true, y_true, theta_true`` (m, m, rad), ``slip1`` .. ``slip4`` (1); a group is
  all there or absent;
- the fixes, ``NAME.fixes.csv`` beside it (absent: no fixes): ``t_arrival``, ``t_capture``
  (s), ``x, y, theta`` (m, m, rad), optional ``std_x, std_y, std_theta`` (m, m, rad; an empty
  cell: not reported).

Lines starting with ``#`` are comments; ``# vehicle: {JSON}`` (the VehicleParams fields)
gives the geometry. Numbers are written with 17 significant digits, so a drive reads back
exactly.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np

from ..errors import MecanumError
from .drive import DriveLog
from .wpilog import _where, vehicle_from_json, vehicle_json

ODOMETRY_GROUPS: dict[str, tuple[str, ...]] = {
    "t": ("t",),
    "wheel_positions": tuple(f"wheel{i}" for i in range(1, 5)),
    "gyro": ("gyro",),
    "commands": tuple(f"cmd{i}" for i in range(1, 5)),
    "true_pose": ("x_true", "y_true", "theta_true"),
    "true_slip": tuple(f"slip{i}" for i in range(1, 5)),
}
"""Columns of the odometry CSV by DriveLog field (``t`` and ``wheel_positions`` required)."""

FIX_GROUPS: dict[str, tuple[str, ...]] = {
    "fix_arrival": ("t_arrival",),
    "fix_capture": ("t_capture",),
    "fix_pose": ("x", "y", "theta"),
    "fix_std": ("std_x", "std_y", "std_theta"),
}
"""Columns of the fixes CSV by DriveLog field (``fix_std`` optional)."""

_REQUIRED = {"t", "wheel_positions", "fix_arrival", "fix_capture", "fix_pose"}
VEHICLE_PREFIX = "# vehicle:"


def fixes_path(path: str | os.PathLike[str]) -> Path:
    """The fixes file of the odometry CSV ``path``: ``NAME.fixes.csv`` beside it."""
    p = Path(path)
    stem = p.name[:-4] if p.name.lower().endswith(".csv") else p.name
    return p.with_name(f"{stem}.fixes.csv")


def _fmt(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def _table(groups: dict[str, tuple[str, ...]], arrays: dict[str, np.ndarray]) -> str:
    cols = [c for g in groups if g in arrays for c in groups[g]]
    parts = [
        arrays[g] if arrays[g].ndim == 2 else arrays[g][:, None] for g in groups if g in arrays
    ]
    block = np.hstack(parts)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    for row in block.tolist():
        buf.write(",".join(_fmt(v) for v in row) + "\n")
    return buf.getvalue()


def write(path: str | os.PathLike[str], drive: DriveLog) -> tuple[Path, Path]:
    """Write ``drive`` as ``path`` (the odometry) and :func:`fixes_path` (the fixes, a
    header only when there are none); returns both paths. Each file is replaced whole."""
    from ..output import atomic_write_bytes

    odo = {"t": drive.t, "wheel_positions": drive.wheel_positions}
    for name in ("gyro", "commands", "true_pose", "true_slip"):
        if getattr(drive, name) is not None:
            odo[name] = getattr(drive, name)
    text = _table(ODOMETRY_GROUPS, odo)
    if drive.vehicle is not None:
        text = f"{VEHICLE_PREFIX} {vehicle_json(drive.vehicle)}\n" + text
    fixes = {
        "fix_arrival": drive.fix_arrival,
        "fix_capture": drive.fix_capture,
        "fix_pose": drive.fix_pose,
    }
    if np.isfinite(drive.fix_std).any():
        fixes["fix_std"] = drive.fix_std
    p, fp = Path(path), fixes_path(path)
    atomic_write_bytes(p, text.encode("utf-8"))
    atomic_write_bytes(fp, _table(FIX_GROUPS, fixes).encode("utf-8"))
    return p, fp


def _parse(
    path: Path, groups: dict[str, tuple[str, ...]], nan_ok: set[str]
) -> tuple[dict[str, np.ndarray], str | None]:
    """The groups of one CSV file (each (rows, width)) and its ``# vehicle:`` JSON."""
    where = _where(path)
    try:
        text = path.read_text("utf-8")
    except OSError as exc:
        raise MecanumError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise MecanumError(f"{where}: not UTF-8 text") from None
    vehicle = None
    lines = []
    for no, line in enumerate(text.splitlines(), 1):
        if line.startswith(VEHICLE_PREFIX):
            vehicle = line[len(VEHICLE_PREFIX) :].strip()
        elif line.strip() and not line.startswith("#"):
            lines.append((no, line))
    if not lines:
        raise MecanumError(f"{where}: no header row")
    rows = list(csv.reader([line for _, line in lines]))
    header = [h.strip() for h in rows[0]]
    known = {c: g for g, cols in groups.items() for c in cols}
    for c in header:
        if c not in known:
            raise MecanumError(
                f"{where}: unknown column {c[:40]!r} (expected {', '.join(known)})"[:200]
            )
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise MecanumError(f"{where}: column {dup!r} appears twice")
    index = {c: j for j, c in enumerate(header)}
    out: dict[str, np.ndarray] = {}
    for g, cols in groups.items():
        have = [c for c in cols if c in index]
        if not have:
            if g in _REQUIRED:
                raise MecanumError(f"{where}: column {cols[0]!r} missing")
            continue
        if len(have) != len(cols):
            miss = next(c for c in cols if c not in index)
            raise MecanumError(f"{where}: column {miss!r} missing (its group: {', '.join(cols)})")
        out[g] = np.empty((len(rows) - 1, len(cols)))
    for r, row in enumerate(rows[1:]):
        no = lines[r + 1][0]
        if len(row) != len(header):
            raise MecanumError(
                f"{where}: line {no}: {len(row)} cells, expected {len(header)} (the header's)"
            )
        for g in out:
            for j, c in enumerate(groups[g]):
                cell = row[index[c]].strip()
                if cell == "" and g in nan_ok:
                    v = math.nan
                else:
                    try:
                        v = float(cell)
                    except ValueError:
                        raise MecanumError(
                            f"{where}: line {no}, column {c}: {cell[:40]!r} is not a number"
                        ) from None
                    if not math.isfinite(v):
                        raise MecanumError(
                            f"{where}: line {no}, column {c}: not finite ({cell[:20]})"
                        )
                out[g][r, j] = v
    return out, vehicle


def read(path: str | os.PathLike[str]) -> DriveLog:
    """The :class:`DriveLog` of the odometry CSV ``path`` and its fixes file (absent: no
    fixes). Every problem is one :class:`MecanumError` naming the file, the line or the
    column."""
    p = Path(path)
    where = _where(p)
    odo, vehicle_text = _parse(p, ODOMETRY_GROUPS, set())
    kw: dict[str, object] = {k: v for k, v in odo.items()}
    kw["t"] = odo["t"][:, 0]
    if "gyro" in odo:
        kw["gyro"] = odo["gyro"][:, 0]
    fp = fixes_path(p)
    if fp.exists():
        fixes, _ = _parse(fp, FIX_GROUPS, {"fix_std"})
        kw["fix_arrival"] = fixes["fix_arrival"][:, 0]
        kw["fix_capture"] = fixes["fix_capture"][:, 0]
        kw["fix_pose"] = fixes["fix_pose"]
        if "fix_std" in fixes:
            kw["fix_std"] = fixes["fix_std"]
    if vehicle_text is not None:
        kw["vehicle"] = vehicle_from_json(vehicle_text, f"{where}: {VEHICLE_PREFIX[2:-1]}")
    try:
        return DriveLog(source=os.fspath(path), **kw)
    except MecanumError as exc:
        field = str(exc).split(":", 1)[0]
        cols = {**ODOMETRY_GROUPS, **FIX_GROUPS}.get(field)
        file = _where(fp) if field.startswith("fix_") else where
        what = f"column {'/'.join(cols)}" if cols else field
        raise MecanumError(f"{file}: {what}: {str(exc).split(': ', 1)[-1]}"[:200]) from None
