"""The mapping file: how a user's log names what the reader needs (TOML, docs/logs.md).

::

    [entries]                      # .wpilog only: input key = the log's entry name
    wheel_positions = "/MyDrive/Positions"   # or four double entries, FL, FR, RL, RR:
    # wheel_positions = ["/Drive/FL/Position", "/Drive/FR/Position", "/Drive/RL/Position", ...]
    gyro = ""                      # empty: not read

    [vehicle]                      # the geometry, when the log holds none (or to override it)
    wheel_radius = 0.0762

    [scale]                        # multiply what was read (units other than SI)
    wheel_positions = 0.4788       # e.g. rotations to m: 2 pi R_w
    gyro = 0.017453292519943295    # degrees to rad

Keys of ``[entries]``: :data:`mecanum.logs.entries.INPUTS`; of ``[vehicle]``: the
:class:`~mecanum.params.VehicleParams` fields; of ``[scale]``: :data:`SCALED`.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from ..errors import MecanumError
from ..params import VehicleParams
from . import entries as E

SCALED = ("wheel_positions", "gyro", "commands")
"""The inputs a ``[scale]`` factor may multiply."""


@dataclass(frozen=True)
class Mapping:
    """A parsed mapping file: entry names by input key (only those given), the vehicle (or
    None), the scale factors by input key."""

    entries: dict[str, str | list[str]] = field(default_factory=dict)
    vehicle: VehicleParams | None = None
    scale: dict[str, float] = field(default_factory=dict)


def load(path: str | os.PathLike[str]) -> Mapping:
    """Read and check a mapping file; every problem is one :class:`MecanumError` naming the
    file and the key."""
    where = os.fspath(path)
    where = where if len(where) <= 60 else Path(where).name
    try:
        data = tomllib.loads(Path(path).read_text("utf-8"))
    except OSError as exc:
        raise MecanumError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MecanumError(f"{where}: not a TOML file ({str(exc)[:80]})") from None
    unknown = sorted(set(data) - {"entries", "vehicle", "scale"})
    if unknown:
        raise MecanumError(
            f"{where}: unknown table {unknown[0][:40]!r} (expected entries, vehicle, scale)"
        )
    tables = {}
    for name in ("entries", "vehicle", "scale"):
        t = data.get(name, {})
        if not isinstance(t, dict):
            raise MecanumError(f"{where}: {name}: expected a table")
        tables[name] = t
    entries = {}
    for key, value in tables["entries"].items():
        if key not in E.INPUTS:
            expected = ", ".join(E.INPUTS)
            raise MecanumError(
                f"{where}: entries.{key[:40]}: unknown input (expected one of {expected})"[:200]
            )
        four = (
            key == "wheel_positions"
            and isinstance(value, list)
            and len(value) == 4
            and all(isinstance(v, str) and v for v in value)
        )
        if not (isinstance(value, str) or four):
            raise MecanumError(
                f"{where}: entries.{key}: expected an entry name (a string)"
                + (", or four (FL, FR, RL, RR)" if key == "wheel_positions" else "")
            )
        entries[key] = value
    known = {f.name for f in fields(VehicleParams)}
    vehicle = None
    if tables["vehicle"]:
        for key, value in tables["vehicle"].items():
            if key not in known:
                raise MecanumError(f"{where}: vehicle.{key[:40]}: unknown field")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MecanumError(f"{where}: vehicle.{key}: expected a number")
        try:
            vehicle = VehicleParams(**{k: float(v) for k, v in tables["vehicle"].items()})
        except MecanumError as exc:
            raise MecanumError(f"{where}: {exc}") from None
    scale = {}
    for key, value in tables["scale"].items():
        if key not in SCALED:
            raise MecanumError(f"{where}: scale.{key[:40]}: expected one of {', '.join(SCALED)}")
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value == 0
        ):
            raise MecanumError(f"{where}: scale.{key}: expected a finite non-zero number")
        scale[key] = float(value)
    return Mapping(entries=entries, vehicle=vehicle, scale=scale)
