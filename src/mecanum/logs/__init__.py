"""Drive logs: what a robot records on one drive, read from and written to files.

:class:`~mecanum.logs.drive.DriveLog` is the in-memory form every consumer takes (replay,
calibration); :mod:`mecanum.logs.entries` names the WPILib DataLog entries the project writes
and, by default, reads; :func:`read` reads a ``.wpilog`` (:mod:`mecanum.logs.wpilog`) or a
CSV (:mod:`mecanum.logs.csvlog`) with an optional mapping file
(:mod:`mecanum.logs.mapping`); :func:`mecanum.logs.simulated.drive_log` makes one from a
simulated run.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from .drive import DriveLog

__all__ = ["DriveLog", "read"]

SUFFIXES = (".wpilog", ".csv")
"""The log files :func:`read` takes, by suffix."""


def read(path: str | os.PathLike[str], mapping: str | os.PathLike[str] | None = None) -> DriveLog:
    """The :class:`DriveLog` of the log ``path`` (``.wpilog`` or ``.csv``, by its suffix),
    read with the mapping file ``mapping`` (None: the default entry names, no scaling).

    The mapping's ``[entries]`` rename a ``.wpilog``'s entries (a CSV's columns are fixed:
    ``[entries]`` with a CSV is an error); its ``[vehicle]`` replaces the log's geometry; its
    ``[scale]`` factors multiply what was read. Every problem is one
    :class:`~mecanum.errors.MecanumError` naming the file, the entry and the reason.
    """
    from ..errors import MecanumError
    from . import mapping as mapping_file

    m = mapping_file.load(mapping) if mapping is not None else mapping_file.Mapping()
    suffix = Path(path).suffix.lower()
    if suffix == ".wpilog":
        from . import wpilog

        drive = wpilog.read(path, m.entries)
    elif suffix == ".csv":
        from . import csvlog

        if m.entries:
            raise MecanumError(
                f"{mapping}: [entries] applies to .wpilog files; a CSV's columns are fixed "
                "(docs/logs.md)"
            )
        drive = csvlog.read(path)
    else:
        raise MecanumError(
            f"{os.fspath(path)[-60:]}: expected a log file ending in .wpilog or .csv, got "
            f"{suffix or 'no suffix'!r}"
        )
    changes: dict[str, object] = {}
    if m.vehicle is not None:
        changes["vehicle"] = m.vehicle
    for key, factor in m.scale.items():
        value = getattr(drive, key)
        if value is not None:
            changes[key] = value * factor
    return dataclasses.replace(drive, **changes) if changes else drive
