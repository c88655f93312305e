"""A scenario: everything one closed-loop run needs, as validated, frozen data.

:class:`Scenario` is what :func:`mecanum.sim.simulate` runs. TOML scenario files are read by
:func:`load` / :func:`from_dict` (schema in ``docs/scenario.md``).
"""

from __future__ import annotations

import difflib
import functools
import math
import os
import re
import stat
import tomllib
import types
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Union, get_args, get_origin, get_type_hints

import numpy as np

from . import _checks
from . import calibration as calibration_module
from . import slip as slip_module
from . import trajectory as trajectory_module
from .calibration import Calibration
from .control.cascade import position_gains
from .control.servo_design import design
from .errors import MecanumError, MecanumWarning
from .estimation import registry
from .layout import LOG_WIDTH
from .output import RUN_FILES
from .params import (
    RANGES,
    EncoderParams,
    FaultParams,
    KalmanParams,
    PlantParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
    WpilibParams,
)
from .slip import SlipProfile
from .slip import none as no_slip
from .trajectory import DEFAULT_LIMITS, Limits, Trajectory

ESTIMATORS = tuple(registry.ESTIMATORS)
"""Estimator names (see :mod:`mecanum.estimation.registry`). ``rectified`` takes the
``[rectification]`` section as written; the named presets (``symptomatic``,
``preventive-paper``, ``preventive-per-wheel``, ``both``) override its
``symptomatic``/``preventive`` switches."""


def calibration_out_problem(name: object) -> str | None:
    """Why ``[output] calibration`` = ``name`` cannot be written (None: it can, or it is
    None): it must be a plain file name inside the output directory, not one of the run's
    own files."""
    if name is None:
        return None
    if (
        not isinstance(name, str)
        or name in ("", ".", "..")
        or any(c in name for c in ("/", "\\", "\x00"))
        or len(name.encode("utf-8", "replace")) > 255
    ):
        return (
            "output.calibration: expected a file name (written inside the output directory), "
            f"got {_checks.show(name)}"
        )
    if name.lower() in {n.lower() for n in RUN_FILES}:
        return (
            f"output.calibration: {_checks.show(name)} is a file of the run's output "
            f"({', '.join(RUN_FILES)}); choose another name"
        )
    return None


_PARAM_SECTIONS: dict[str, type] = {
    "vehicle": VehicleParams,
    "plant": PlantParams,
    "timing": TimingParams,
    "servo": ServoParams,
    "position": PositionParams,
    "encoder": EncoderParams,
    "vision": VisionParams,
    "rectification": RectificationParams,
    "kalman": KalmanParams,
    "wpilib": WpilibParams,
    "faults": FaultParams,
}
"""Sections whose keys are the field names of a parameter dataclass."""

_SECTION_TYPES: dict[str, type] = {
    "trajectory": Trajectory,
    **_PARAM_SECTIONS,
    "slip": SlipProfile,
}
"""Scenario field -> the class its value must be."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run. ``trajectory`` gives r(t), r_dot(t) (world frame)."""

    trajectory: Trajectory
    name: str = "scenario"
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    plant: PlantParams = field(default_factory=PlantParams)
    """The true vehicle: the kinematic-slip plant or the traction plant."""
    timing: TimingParams = field(default_factory=TimingParams)
    servo: ServoParams = field(default_factory=ServoParams)
    position: PositionParams = field(default_factory=PositionParams)
    slip: SlipProfile = field(default_factory=no_slip)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    vision: VisionParams = field(default_factory=VisionParams)
    estimator: str = registry.DEFAULT
    rectification: RectificationParams = field(default_factory=RectificationParams)
    kalman: KalmanParams = field(default_factory=KalmanParams)
    """Tuning of the ``kalman`` estimator."""
    wpilib: WpilibParams = field(default_factory=WpilibParams)
    """Tuning of the ``wpilib`` comparator."""
    faults: FaultParams = field(default_factory=FaultParams)
    """Faults of the drives, encoders and fixes (none by default)."""
    log_period: float = 0.01
    """Log sample period, s (a multiple of the position period); 0 turns logging off."""
    calibration: Calibration | None = None
    """Warm start (``[estimator] calibration``): the learned kappa the estimator starts from."""
    calibration_out: str | None = None
    """``[output] calibration``: the file name, inside the output directory, the learned kappa
    is written to at the end of the run."""

    def __post_init__(self) -> None:
        for key, cls in _SECTION_TYPES.items():
            value = getattr(self, key)
            if not isinstance(value, cls):
                raise MecanumError(
                    f"{key}: expected a {cls.__name__}, got {_checks.show(value, 60)}"
                )
        if not isinstance(self.name, str):
            raise MecanumError(f"name: expected a string, got {_checks.show(self.name)}")
        if not isinstance(self.estimator, str) or self.estimator not in ESTIMATORS:
            raise MecanumError(
                f"estimator.kind: expected one of {', '.join(ESTIMATORS)}, got "
                f"{_checks.show(self.estimator, 40)}"
            )
        _checks.nonnegative("output.log_period", self.log_period)
        problems = log_period_problems(self.log_period)
        if self.calibration is not None and not isinstance(self.calibration, Calibration):
            problems.append(
                "estimator.calibration: expected a Calibration (mecanum.calibration.load), got "
                f"{_checks.show(self.calibration, 60)}"
            )
        why = calibration_out_problem(self.calibration_out)
        if why is not None:
            problems.append(why)
        for key, value in (
            ("estimator.calibration", self.calibration),
            ("output.calibration", self.calibration_out),
        ):
            if value is not None and not self.learns_kappa:
                problems.append(
                    f"{key}: the {self.estimator!r} estimator learns no kappa (expected "
                    "kalman or a preventive rectification)"
                )
        problems += size_problems(
            self.duration,
            self.trajectory.duration,
            self.timing,
            self.vision,
            self.log_period,
            self.faults,
        )
        if problems:
            raise MecanumError("\n".join(problems))
        for message in reference_beyond_limits(self.trajectory, self.position, self.timing):
            warnings.warn(MecanumWarning(message), stacklevel=3)

    @property
    def duration(self) -> float:
        """Simulated time, s: timing.duration, or the trajectory's end plus 5 s."""
        if self.timing.duration is not None:
            return self.timing.duration
        return self.trajectory.duration + 5.0

    def effective_rectification(self) -> RectificationParams:
        """The rectification settings the estimator name implies (its registry preset; an
        unset T_f from its tuned law at this scenario's vision period)."""
        return registry.rectification_for(
            registry.spec(self.estimator), self.rectification, self.vision.period
        )

    @property
    def learns_kappa(self) -> bool:
        """Whether the estimator learns kappa (the Kalman filter; a rectifier with preventive
        rectification on): what ``[estimator] calibration`` and ``[output] calibration``
        need."""
        fam = registry.spec(self.estimator).family
        if fam is registry.Family.KALMAN:
            return True
        return fam is registry.Family.RECTIFIER and (
            self.effective_rectification().preventive != "off"
        )


MAX_DURATION_S = 86400.0
"""Longest simulated run, s (24 h): the scenario's duration and the trajectory's own."""
MAX_TICKS = 1_000_000_000
"""Most servo ticks of one run (duration / timing.servo_period)."""
MAX_LOG_ROWS = 10_000_000
"""Most rows of log.csv (duration / output.log_period + 1)."""
MAX_FIXES = 10_000_000
"""Most vision fixes planned for one run (duration / vision.period)."""
MAX_GLITCHES = 1_000_000
"""Most encoder glitches drawn for one run (4 wheels x faults.glitch_rate x duration)."""
MAX_SLIP_SAMPLES = 1_000_000
"""Most samples of a ``random`` slip profile (duration / slip.sample_period)."""
MAX_MEMORY_BYTES = 4 * 2**30
"""Largest estimate of the memory one run holds (log kept in memory, fix plan, glitches,
one chunk of reference and noise), bytes."""
LOG_PERIOD_RANGE = (1e-5, 1e4)
"""The range of a non-zero ``output.log_period``, s."""

_FIX_BYTES = 8 * 24  # the fix plan's arrays per fix (capture, arrival, offsets, stamps, ...)
_CHUNK_S = 60.0  # simulated seconds per chunk of the loop (mecanum.sim.CHUNK_S)


def log_period_problems(log_period: float) -> list[str]:
    """``output.log_period``: 0 (no log) or in its physical range."""
    lo, hi = LOG_PERIOD_RANGE
    if log_period == 0.0 or lo <= log_period <= hi:
        return []
    return [
        f"output.log_period: expected 0 (no log) or a value in [{lo:g}, {hi:g}] s, got "
        f"{_checks.show(log_period)}"
    ]


def size_problems(
    duration: float,
    trajectory_duration: float,
    timing: TimingParams,
    vision: VisionParams,
    log_period: float,
    faults: FaultParams,
    trajectory_field: str = "trajectory",
) -> list[str]:
    """What a run of these settings would need, checked against the limits above before
    anything runs: one line per limit exceeded, naming the field to change."""
    if not math.isfinite(trajectory_duration) or trajectory_duration > MAX_DURATION_S:
        return [
            f"{trajectory_field}: the reference lasts {trajectory_duration:.4g} s, above the "
            f"limit of {MAX_DURATION_S:g} s (24 h) of simulated time: shorten the moves or "
            "raise the trajectory's speed limits"
        ]
    if duration > MAX_DURATION_S:
        where = "timing.duration" if timing.duration is not None else trajectory_field
        return [
            f"{where}: the run lasts {duration:.4g} s, above the limit of {MAX_DURATION_S:g} s "
            "(24 h) of simulated time"
        ]
    out = []
    ts = timing.servo_period
    ticks = duration / ts
    if ticks > MAX_TICKS:
        out.append(
            f"timing.servo_period: the run needs {ticks:.3g} servo ticks ({duration:g} s / "
            f"{ts:g} s), above the limit of {MAX_TICKS:.0e}: shorten the run or lengthen "
            "timing.servo_period"
        )
    rows = duration / log_period + 1 if log_period > 0.0 else 0.0
    if rows > MAX_LOG_ROWS:
        out.append(
            f"output.log_period: the log would have {rows:.3g} rows ({duration:g} s / "
            f"{log_period:g} s), above the limit of {MAX_LOG_ROWS:.0e}: lengthen "
            "output.log_period (or 0: no log)"
        )
    fixes = duration / vision.period if vision.enabled else 0.0
    if fixes > MAX_FIXES:
        out.append(
            f"vision.period: the run would plan {fixes:.3g} fixes ({duration:g} s / "
            f"{vision.period:g} s), above the limit of {MAX_FIXES:.0e}: lengthen vision.period"
        )
    glitches = 4.0 * faults.glitch_rate * duration
    if glitches > MAX_GLITCHES:
        out.append(
            f"faults.glitch_rate: the run would draw about {glitches:.3g} encoder glitches, "
            f"above the limit of {MAX_GLITCHES:.0e}: lower faults.glitch_rate"
        )
    if out:
        return out
    chunk = min(duration, _CHUNK_S)
    log_bytes = rows * LOG_WIDTH * 8
    memory = (
        log_bytes
        + fixes * _FIX_BYTES
        + glitches * 24
        + chunk / timing.position_period * 6 * 8  # the chunk's reference and its rate
        + chunk / ts * 4 * 8 * 2  # the chunk's encoder and wheel-rate noise
    )
    if memory > MAX_MEMORY_BYTES:
        out.append(
            f"timing.duration: the run would hold about {memory / 2**30:.3g} GiB in memory "
            f"(log {log_bytes / 2**30:.3g} GiB), above the limit of "
            f"{MAX_MEMORY_BYTES / 2**30:g} GiB: shorten the run or lengthen output.log_period"
        )
    return out


@functools.lru_cache(maxsize=64)
def reference_beyond_limits(
    trajectory: Trajectory, position: PositionParams, timing: TimingParams
) -> tuple[str, ...]:
    """One line for each position-loop limit the reference's own speed exceeds (sampled at
    the position period): the loop would silently cap it and the vehicle would lag. Cached:
    a sweep builds many scenarios around one trajectory (all three are frozen)."""
    t = np.arange(0.0, trajectory.duration + timing.position_period, timing.position_period)
    _, r_dot = trajectory.sample(t)
    speed = float(np.max(np.hypot(r_dot[:, 0], r_dot[:, 1]))) if t.size else 0.0
    yaw = float(np.max(np.abs(r_dot[:, 2]))) if t.size else 0.0
    out = []
    if speed > position.speed_limit * (1 + 1e-9):
        out.append(
            f"position.speed_limit: the reference reaches {speed:.3g} m/s, above the limit "
            f"{position.speed_limit:g} m/s: the vehicle will lag (raise the limit or slow the "
            "reference)"
        )
    if yaw > position.yaw_rate_limit * (1 + 1e-9):
        out.append(
            f"position.yaw_rate_limit: the reference turns at {yaw:.3g} rad/s, above the limit "
            f"{position.yaw_rate_limit:g} rad/s: the vehicle will lag"
        )
    return tuple(out)


# --------------------------------------------------------------------------- scenario files


class ScenarioError(MecanumError):
    """A scenario that cannot be loaded: ``problems`` holds one line per problem found.

    ``str(error)`` is the problems joined by newlines; ``source`` names where the data came
    from (a file path, or ``"<dict>"``) when the problems are about its contents.
    """

    def __init__(self, problems: Sequence[str], source: str | None = None) -> None:
        self.problems = [str(p) for p in problems]
        self.source = source
        super().__init__("\n".join(self.problems))

    def __reduce__(self):  # keep problems intact through pickling (multiprocessing)
        return (type(self), (self.problems, self.source))


_Checker = Callable[[str, Any], Any]
"""A key's type check: (where, raw value) -> value as the constructor wants it, or raise."""


class _TypeProblem(Exception):
    """A value of the wrong type (internal: collected as a problem line)."""


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(where: str, value: object) -> float:
    if not _is_number(value):
        raise _TypeProblem(f"{where}: expected a number, got {_checks.show(value)}")
    try:
        return float(value)
    except OverflowError:  # an integer literal beyond the float range
        raise _TypeProblem(
            f"{where}: expected a finite number, got an integer of {len(str(value))} digits"
        ) from None


def _optional_number(where: str, value: object) -> float | None:
    return None if value is None else _number(where, value)


def _integer(where: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _TypeProblem(f"{where}: expected an integer, got {_checks.show(value)}")
    return int(value)


def _boolean(where: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _TypeProblem(f"{where}: expected true or false, got {_checks.show(value)}")
    return value


def _string(where: str, value: object) -> str:
    if not isinstance(value, str):
        raise _TypeProblem(f"{where}: expected a string, got {_checks.show(value)}")
    return value


def _number_list(where: str, value: object) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _TypeProblem(f"{where}: expected a list of numbers, got {_checks.show(value)}")
    return tuple(_number(f"{where}[{i}]", v) for i, v in enumerate(value))


def _integer_list(where: str, value: object) -> tuple[int, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _TypeProblem(f"{where}: expected a list of integers, got {_checks.show(value)}")
    return tuple(_integer(f"{where}[{i}]", v) for i, v in enumerate(value))


def _number_rows(where: str, value: object) -> tuple[tuple[float, ...], ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _TypeProblem(
            f"{where}: expected a list of rows of numbers, got {_checks.show(value)}"
        )
    return tuple(_number_list(f"{where}[{i}]", row) for i, row in enumerate(value))


def _table_list(where: str, value: object) -> list[dict[str, Any]]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _TypeProblem(f"{where}: expected a list of tables, got {_checks.show(value)}")
    for i, item in enumerate(value):
        if not isinstance(item, Mapping):
            raise _TypeProblem(f"{where}[{i}]: expected a table, got {_checks.show(item)}")
    return [dict(item) for item in value]


def _checker_for(tp: object) -> _Checker:
    """The checker of a dataclass field type (float, int, bool, str, tuple, float | None)."""
    if tp is bool:
        return _boolean
    if tp is int:
        return _integer
    if tp is float:
        return _number
    if tp is str:
        return _string
    origin, args = get_origin(tp), get_args(tp)
    if origin is tuple:
        return _number_list
    if origin in (Union, types.UnionType) and set(args) == {float, type(None)}:
        return _optional_number
    if origin in (Union, types.UnionType) and len(args) == 2 and type(None) in args:
        # an optional list (omitted: automatic; a file cannot spell None)
        inner = next(a for a in args if a is not type(None))
        if get_origin(inner) is tuple:
            return _number_list
    raise TypeError(f"no scenario-file type check for field type {tp!r}")


@dataclass(frozen=True)
class _Key:
    """One allowed key of a section: its type check and whether it must be given."""

    check: _Checker
    required: bool = False


def _dataclass_keys(cls: type) -> dict[str, _Key]:
    """The keys of a section mirroring a parameter dataclass: exactly its init fields."""
    hints = get_type_hints(cls)
    return {f.name: _Key(_checker_for(hints[f.name])) for f in fields(cls) if f.init}


_LIMIT_KEYS = _dataclass_keys(Limits)

TRAJECTORY_KINDS: dict[str, dict[str, _Key]] = {
    "benchmark": {**_LIMIT_KEYS},
    "step": {"target": _Key(_number_list, required=True), **_LIMIT_KEYS},
    "moves": {
        "moves": _Key(_table_list, required=True),
        "start": _Key(_number_list),
        **_LIMIT_KEYS,
    },
}
"""``[trajectory]`` kinds and the keys each accepts besides ``kind``."""

_VEC4 = _Key(_number_list, required=True)
SLIP_KINDS: dict[str, dict[str, _Key]] = {
    "none": {},
    "constant": {"values": _Key(_number_list)},
    "uneven": {},
    "varying": {},
    "table": {"table": _Key(_number_rows, required=True)},
    "sine": {
        "offset": _VEC4,
        "amplitude": _VEC4,
        "period": _VEC4,
        "phase": _Key(_number_list),
    },
    "step": {"time": _Key(_number, required=True), "before": _VEC4, "after": _VEC4},
    "random": {
        "mean": _VEC4,
        "sigma": _VEC4,
        "time_constant": _Key(_number, required=True),
        "seed": _Key(_integer),
        "low": _Key(_number),
        "high": _Key(_number),
        "sample_period": _Key(_number),
    },
}
"""``[slip]`` kinds and the keys each accepts besides ``kind``."""

SLIP_FIELD_KEYS: dict[str, _Key] = {
    "lateral": _Key(_number),
    "yaw": _Key(_number),
    "reverse": _Key(_number_list),
    "patch": _Key(_table_list),
}
"""``[slip]`` keys of every kind: the floor's field (body-frame losses, reverse slip,
patches)."""

PATCH_KEYS: dict[str, _Key] = {
    "slip": _Key(_number, required=True),
    "box": _Key(_number_list),
    "center": _Key(_number_list),
    "radius": _Key(_number),
    "wheels": _Key(_integer_list),
}
"""``[[slip.patch]]`` keys."""

ESTIMATOR_KEYS: dict[str, _Key] = {"kind": _Key(_string), "calibration": _Key(_string)}
"""``[estimator]`` keys. Options of individual estimators go here (one line each)."""

OUTPUT_KEYS: dict[str, _Key] = {"log_period": _Key(_number), "calibration": _Key(_string)}
"""``[output]`` keys."""

SECTIONS = (
    "name",
    "vehicle",
    "plant",
    "timing",
    "servo",
    "position",
    "trajectory",
    "slip",
    "encoder",
    "vision",
    "estimator",
    "rectification",
    "kalman",
    "wpilib",
    "faults",
    "output",
)
"""Top-level keys of a scenario file: ``name`` and the sections, in the documented order."""


_KEY_CHARS = 40
"""An unknown key or section is named in a message cut to about this many characters."""
_LIST_CHARS = 130
"""Longest list of valid keys spelled out in an unknown-key message (else the closest)."""


def _key_text(key: object) -> str:
    """A key as a message names it: as written, cut to about 40 characters."""
    text = str(key)
    if len(text) > _KEY_CHARS:
        text = f"{text[:_KEY_CHARS]}... ({len(text)} characters)"
    return text


def _unknown(
    what: str, key: object, valid: Sequence[str], where: str, limit: int = _LIST_CHARS
) -> str:
    """``unknown key (expected one of: a, b, c)``, or for a long list the closest names and
    where the full list is: one short line either way."""
    listed = ", ".join(valid)
    if len(listed) <= limit:
        return f"unknown {what} (expected one of: {listed})"
    close = difflib.get_close_matches(str(key)[:_KEY_CHARS], valid, n=3, cutoff=0.5)
    hint = f"; closest: {', '.join(close)}" if close else ""
    return f"unknown {what} (one of the {len(valid)} keys of {where} in docs/scenario.md{hint})"


class _Collector:
    """Problems found so far, one line each."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def add(self, message: str) -> None:
        for line in str(message).splitlines() or [""]:
            self.problems.append(line)

    def extend(self, messages: Iterable[str]) -> None:
        for message in messages:
            self.add(message)


def _read_keys(
    where: str,
    table: Mapping[str, Any],
    keys: Mapping[str, _Key],
    out: _Collector,
    *,
    skip: Iterable[str] = (),
    kind: str | None = None,
) -> tuple[dict[str, Any], dict[str, Any], set[str]]:
    """Check ``table`` against ``keys``: (raw values, checked values, keys that failed).

    Unknown keys, wrong types and missing required keys are reported to ``out`` (the failed
    set holds the unknown, mistyped and missing keys); keys in ``skip`` (e.g. ``kind``, read
    by the caller) are neither checked nor returned.
    """
    skip = set(skip)
    raw: dict[str, Any] = {}
    value: dict[str, Any] = {}
    failed: set[str] = set()
    expected = [*sorted(skip), *keys]
    for key, v in table.items():
        if key in skip:
            continue
        spec = keys.get(key)
        if spec is None:
            out.add(f"{where}.{_key_text(key)}: {_unknown('key', key, expected, f'[{where}]')}")
            failed.add(str(key))
            continue
        try:
            value[key] = spec.check(f"{where}.{key}", v)
        except _TypeProblem as exc:
            out.add(str(exc))
            failed.add(key)
            continue
        raw[key] = v
    for key, spec in keys.items():
        if spec.required and key not in table:
            when = f" (required when kind = {kind!r})" if kind is not None else ""
            out.add(f"{where}.{key}: missing key{when}")
            failed.add(key)
    return raw, value, failed


def _named_keys(section: str, message: str) -> set[str]:
    """Field names a constructor's message starts with: ``section.a/b[i]: ...`` -> {a, b}."""
    head, sep, _ = message.partition(":")
    if not sep or not head.startswith(section + "."):
        return set()
    return {re.sub(r"\[.*$", "", part) for part in head[len(section) + 1 :].split("/")}


def _construct(
    section: str,
    build: Callable[..., Any],
    raw: dict[str, Any],
    value: dict[str, Any],
    out: _Collector,
    rename: Callable[[str], str] = lambda m: m,
    failed: Iterable[str] = (),
) -> Any | None:
    """``build(**value)``, or None after reporting every problem its validation finds.

    The constructor stops at its first problem; the key its message names is then left out
    (its default takes over) and the rest tried again, so independent problems are all
    reported. A message that mentions a key already left out (or one in ``failed``: keys
    whose type was wrong) is a consequence of the default taking over and is not reported;
    its key is left out too.
    """
    trial = dict(raw)  # raw values: messages quote what the file says (-1, not -1.0)
    dropped = set(failed)
    bad = bool(dropped)
    while True:
        try:
            build(**trial)
        except MecanumError as exc:
            message = rename(str(exc))
            names = _named_keys(section, message) & trial.keys()
            if not any(re.search(rf"\b{re.escape(k)}\b", message) for k in dropped):
                out.add(message)
            bad = True
            if not names:
                return None
            for name in names:
                trial.pop(name)
            dropped |= names
            continue
        break
    return None if bad else build(**value)


def _section_table(name: str, data: Mapping[str, Any], out: _Collector) -> Mapping[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, Mapping):
        out.add(f"{name}: expected a table ([{name}]), got {_checks.show(table)}")
        return {}
    return table


def _kind(
    where: str,
    table: Mapping[str, Any],
    kinds: Iterable[str],
    out: _Collector,
    default: str | None = None,
) -> str | None:
    kinds = list(kinds)
    kind = table.get("kind", default)
    if kind is None:
        out.add(f"{where}.kind: missing key (expected one of: {', '.join(kinds)})")
        return None
    if kind not in kinds:
        out.add(f"{where}.kind: expected one of {', '.join(kinds)}, got {_checks.show(kind)}")
        return None
    return kind


def _trajectory_message(message: str) -> str:
    for prefix in ("Limits.", "Trajectory."):
        if message.startswith(prefix):
            return "trajectory." + message[len(prefix) :]
    if message.startswith("trajectory"):
        return message
    return "trajectory." + message


def _read_trajectory(data: Mapping[str, Any], out: _Collector) -> Trajectory | None:
    if "trajectory" not in data:
        out.add(
            "trajectory: missing section (expected [trajectory] with kind = "
            f"{' | '.join(repr(k) for k in TRAJECTORY_KINDS)})"
        )
        return None
    table = _section_table("trajectory", data, out)
    if not isinstance(data["trajectory"], Mapping):
        return None
    kind = _kind("trajectory", table, TRAJECTORY_KINDS, out)
    if kind is None:
        return None
    raw, value, failed = _read_keys(
        "trajectory", table, TRAJECTORY_KINDS[kind], out, skip=("kind",), kind=kind
    )
    lim_raw = {k: raw[k] for k in _LIMIT_KEYS if k in raw}
    lim_val = {k: value[k] for k in _LIMIT_KEYS if k in value}
    limits = _construct(
        "trajectory",
        Limits,
        lim_raw,
        lim_val,
        out,
        _trajectory_message,
        failed & _LIMIT_KEYS.keys(),
    )
    if failed & {"target", "moves", "start"}:
        return None
    try:  # with the default limits when the given ones are bad: report the moves' problems
        use = limits if limits is not None else DEFAULT_LIMITS
        if kind == "benchmark":
            traj = trajectory_module.benchmark(use)
        elif kind == "step":
            traj = trajectory_module.step(value["target"], use)
        else:
            start = value.get("start", (0.0, 0.0, 0.0))
            traj = trajectory_module.from_moves(value["moves"], use, start=start)
    except MecanumError as exc:
        out.add(_trajectory_message(str(exc)))
        return None
    if limits is None:
        return None
    if not traj.duration <= MAX_DURATION_S:  # the reference alone is too long to run
        out.extend(
            size_problems(
                0.0,
                traj.duration,
                TimingParams(),
                VisionParams(),
                0.0,
                FaultParams(),
                trajectory_field=TRAJECTORY_FIELD[kind],
            )
        )
        return None
    return traj


TRAJECTORY_FIELD = {
    "benchmark": "trajectory.v_max/a_max/omega_max/alpha_max",
    "step": "trajectory.target",
    "moves": "trajectory.moves",
}
"""The field a too-long reference of each kind is reported on."""


def _read_slip(
    data: Mapping[str, Any], duration: float, out: _Collector
) -> slip_module.SlipProfile | None:
    table = _section_table("slip", data, out)
    kind = _kind("slip", table, SLIP_KINDS, out, default="none")
    if kind is None:
        return None
    keys = {**SLIP_KINDS[kind], **SLIP_FIELD_KEYS}
    raw, v, failed = _read_keys("slip", table, keys, out, skip=("kind",), kind=kind)
    if failed & keys.keys():
        return None
    bad = False
    for key in ("period", "time_constant", "sample_period", "time"):
        r = RANGES.get(f"slip.{key}")
        if key not in v or r is None:
            continue
        values = v[key] if isinstance(v[key], tuple) else (v[key],)
        for i, x in enumerate(values):
            name = f"slip.{key}[{i}]" if isinstance(v[key], tuple) else f"slip.{key}"
            try:
                _checks.bounded(name, x, *r)
            except MecanumError as exc:
                out.add(str(exc))
                bad = True
    if kind == "random" and not bad:
        samples = duration / v.get("sample_period", 0.01)
        if samples > MAX_SLIP_SAMPLES:
            out.add(
                f"slip.sample_period: the profile would have {samples:.3g} samples "
                f"({duration:g} s / {v.get('sample_period', 0.01):g} s), above the limit of "
                f"{MAX_SLIP_SAMPLES:.0e}: lengthen slip.sample_period"
            )
            bad = True
    if bad:
        return None
    field_args = {k: v[k] for k in ("lateral", "yaw", "reverse") if k in v}
    patches = []
    for i, item in enumerate(v.get("patch", [])):
        where = f"slip.patch[{i}]"
        _, pv, pfailed = _read_keys(where, item, PATCH_KEYS, out)
        if pfailed:
            return None
        try:
            patches.append(slip_module.Patch(**pv))
        except MecanumError as exc:
            out.add(str(exc).replace("slip.patch", where, 1))
            return None
    try:
        profile = _read_slip_profile(kind, raw, v, duration)
        if field_args or patches:
            profile = replace(profile, **field_args, patches=tuple(patches))
        return profile
    except MecanumError as exc:
        out.add(str(exc))
        return None


def _read_slip_profile(
    kind: str, raw: Mapping[str, Any], v: Mapping[str, Any], duration: float
) -> slip_module.SlipProfile:
    """The time profile of a ``[slip]`` section (checked values ``v``) of ``kind``."""
    if kind in ("none", "uneven", "varying") or (kind == "constant" and "values" not in v):
        return slip_module.scenario(kind)
    if kind == "constant":
        return slip_module.constant(v["values"])
    if kind == "table":
        return slip_module.table(v["table"])
    if kind == "sine":
        return slip_module.sine(
            v["offset"], v["amplitude"], v["period"], v.get("phase", (0.0,) * 4)
        )
    if kind == "step":
        return slip_module.step(raw["time"], v["before"], v["after"])
    optional = {k: v[k] for k in ("low", "high", "sample_period") if k in v}
    return slip_module.random_ou(
        v["mean"],
        v["sigma"],
        raw["time_constant"],
        duration,
        v.get("seed", 0),
        **optional,
    )


def _check_period(name: str, period: float, base: float, base_name: str, out: _Collector) -> bool:
    try:
        _checks.multiple_of(name, period, base, base_name)
    except MecanumError as exc:
        out.add(str(exc))
        return False
    return True


def from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Scenario:
    """Validate scenario data (as parsed from TOML) and build the :class:`Scenario`.

    Every problem is collected (unknown sections and keys, wrong types, out-of-range values,
    inconsistent periods) and raised together as one :class:`ScenarioError`, one line each,
    naming the field (``section.key``). ``source`` names the data in the error.
    """
    out = _Collector()
    if not isinstance(data, Mapping):
        raise ScenarioError([f"expected a table of sections, got {_checks.show(data)}"], source)
    for key in data:
        if key not in SECTIONS:
            out.add(f"{_key_text(key)}: {_unknown('section', key, SECTIONS, 'a scenario', 200)}")

    name = "scenario"
    if "name" in data:
        try:
            name = _string("name", data["name"])
        except _TypeProblem as exc:
            out.add(str(exc))

    params: dict[str, Any] = {}
    plant_keys: set[str] = set()  # the [plant] keys given
    for section, cls in _PARAM_SECTIONS.items():
        table = _section_table(section, data, out)
        keys = _dataclass_keys(cls)
        raw, value, failed = _read_keys(section, table, keys, out)
        if section == "plant":
            plant_keys = set(raw)
        params[section] = _construct(section, cls, raw, value, out, failed=failed & keys.keys())
    plant_p = params["plant"]
    if plant_p is not None:
        for key in sorted(plant_keys - {"kind"} - set(plant_p.options)):
            warnings.warn(
                MecanumWarning(
                    f"plant.{key}: the {plant_p.kind} plant does not use it (it is ignored)"
                ),
                stacklevel=3,
            )

    traj = _read_trajectory(data, out)

    timing: TimingParams | None = params["timing"]
    if timing is not None and timing.duration is not None:
        duration = timing.duration
    elif traj is not None:
        duration = traj.duration + 5.0
    else:
        duration = 1.0  # unknown: only the slip's own checks matter, the scenario fails anyway
    if not duration <= MAX_DURATION_S:
        duration = 1.0  # reported with the run's size below
    slip = _read_slip(data, duration, out)

    est_table = _section_table("estimator", data, out)
    _, est, _ = _read_keys("estimator", est_table, ESTIMATOR_KEYS, out)
    estimator = est.get("kind", registry.DEFAULT)
    if "kind" in est and estimator not in ESTIMATORS:
        out.add(
            f"estimator.kind: expected one of {', '.join(ESTIMATORS)}, got "
            f"{_checks.show(estimator, 40)}"  # the list is long: the value is cut shorter
        )

    warm = None
    if "calibration" in est:
        try:
            warm = calibration_module.load(est["calibration"])
        except MecanumError as exc:
            out.add(f"estimator.calibration: {str(exc)[:160]}")

    out_table = _section_table("output", data, out)
    raw_out, out_value, _ = _read_keys("output", out_table, OUTPUT_KEYS, out)
    cal_out = out_value.get("calibration")
    why = calibration_out_problem(cal_out)
    if why is not None:
        out.add(why)
        cal_out = None
    log_period = out_value.get("log_period", 0.01)
    if "log_period" in raw_out:
        try:
            _checks.nonnegative("output.log_period", raw_out["log_period"])
            problems = log_period_problems(raw_out["log_period"])
        except MecanumError as exc:
            problems = [str(exc)]
        if problems:
            out.extend(problems)
            log_period = None

    if timing is not None:  # periods the simulator schedules on whole servo ticks
        ts = timing.servo_period
        vision: VisionParams | None = params["vision"]
        if vision is not None:
            _check_period("vision.period", vision.period, ts, "timing.servo_period", out)
            if vision.latency > 0.0:
                _check_period("vision.latency", vision.latency, ts, "timing.servo_period", out)
        if log_period:
            _check_period(
                "output.log_period",
                log_period,
                timing.position_period,
                "timing.position_period",
                out,
            )

    plant: PlantParams | None = params["plant"]
    if plant is not None and plant.kind != "kinematic" and slip is not None:
        if not slip.is_none:
            out.add(
                f"slip: expected kind = 'none' with plant.kind = {plant.kind!r} (its slip "
                "comes from friction), got a slip profile or field"
            )

    servo: ServoParams | None = params["servo"]
    position_p: PositionParams | None = params["position"]
    if servo is not None and params["vehicle"] is not None and timing is not None:
        designed = False
        try:  # a refused servo design is a problem of the file, not of the run
            design(params["vehicle"], servo, timing.servo_period)
            designed = True
        except MecanumError as exc:
            out.add(str(exc))
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            out.add(
                f"servo.design: no servo can be designed for this vehicle at timing.servo_period "
                f"= {timing.servo_period:g} s ({type(exc).__name__}: {_checks.show(str(exc))})"
            )
        if designed and position_p is not None:
            try:  # and so is a position loop the servo makes unstable
                position_gains(params["vehicle"], timing, servo, position_p)
            except MecanumError as exc:
                out.add(str(exc))

    vision_p: VisionParams | None = params["vision"]
    faults_p: FaultParams | None = params["faults"]
    if (
        timing is not None
        and traj is not None
        and vision_p is not None
        and faults_p is not None
        and log_period is not None
    ):
        out.extend(
            size_problems(
                timing.duration if timing.duration is not None else traj.duration + 5.0,
                traj.duration,
                timing,
                vision_p,
                log_period,
                faults_p,
                trajectory_field=TRAJECTORY_FIELD[data["trajectory"]["kind"]],
            )
        )

    faults: FaultParams | None = params["faults"]
    if faults is not None and faults.locked_wheel and plant is not None:
        if plant.kind == "kinematic":  # a locked wheel needs a plant with floor forces
            out.add(
                "faults.locked_wheel: expected plant.kind = 'traction' or 'mujoco' (a braked "
                "wheel slides "
                "on the floor; the kinematic plant has no wheel-floor forces)"
            )

    if out.problems:
        raise ScenarioError(out.problems, source)
    try:
        return Scenario(
            trajectory=traj,
            name=name,
            slip=slip,
            estimator=estimator,
            log_period=log_period,
            calibration=warm,
            calibration_out=cal_out,
            **params,
        )
    except MecanumError as exc:  # pragma: no cover - every check above comes first
        raise ScenarioError(str(exc).splitlines(), source) from exc


def loads(text: str, source: str = "<string>") -> Scenario:
    """Parse TOML text and build the scenario (:func:`from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{source}: invalid TOML: {exc}"]) from exc
    return from_dict(data, source)


MAX_FILE_BYTES = 16 << 20
"""The largest scenario file read (a table slip profile of 10^5 rows is about 5 MB)."""


def read(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The parsed TOML of a scenario file, unvalidated (ScenarioError if unreadable)."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):  # a directory, a device, a FIFO (would block)
            raise ScenarioError([f"{p}: not a scenario file (not a regular file)"])
        if st.st_size > MAX_FILE_BYTES:
            raise ScenarioError(
                [f"{p}: not a scenario file ({st.st_size} bytes, at most {MAX_FILE_BYTES})"]
            )
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as exc:
        raise ScenarioError([f"{p}: no such scenario file"]) from exc
    except OSError as exc:
        raise ScenarioError([f"{p}: cannot read: {exc.strerror or exc}"]) from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})"]) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{p}: invalid TOML: {exc}"]) from exc


def load(path: str | os.PathLike[str]) -> Scenario:
    """Read, validate and build a TOML scenario file (schema in ``docs/scenario.md``).

    A file without ``name`` is named after the file (its stem). Raises :class:`ScenarioError`:
    one line naming the file when it cannot be read or is not TOML, else one line per problem.
    """
    data = read(path)
    if "name" not in data:
        data = {"name": Path(path).stem, **data}
    return from_dict(data, str(path))


# --------------------------------------------------------------------------- TOML writer

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f"}
_ESCAPES["\r"] = "\\r"


def _toml_string(s: str) -> str:
    parts = []
    for ch in s:
        if ch in _ESCAPES:
            parts.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            parts.append(f"\\u{ord(ch):04x}")
        else:
            parts.append(ch)
    return '"' + "".join(parts) + '"'


def _toml_key(key: object) -> str:
    if not isinstance(key, str):
        raise TypeError(f"TOML keys are strings, got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value: object) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, np.ndarray):
        return _toml_value(value.tolist())
    if isinstance(value, Mapping):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{" + items + "}" if items else "{}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _is_table_list(value: object) -> bool:
    return (
        isinstance(value, (list, tuple))
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def _write_table(lines: list[str], path: tuple[str, ...], table: Mapping[str, Any]) -> None:
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    table_lists = [(k, v) for k, v in table.items() if _is_table_list(v)]
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_table_list(v):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in tables:
        header = ".".join(_toml_key(p) for p in (*path, k))
        lines.extend(["", f"[{header}]"])
        _write_table(lines, (*path, k), v)
    for k, items in table_lists:
        header = ".".join(_toml_key(p) for p in (*path, k))
        for item in items:
            lines.extend(["", f"[[{header}]]"])
            _write_table(lines, (*path, k), item)


def dumps(data: Mapping[str, Any]) -> str:
    """TOML text of a scenario dict: ``tomllib.loads(dumps(d)) == d``.

    Top-level scalars first, then one ``[section]`` per table and ``[[a.b]]`` per element of
    a list of tables (``trajectory.moves``); other lists inline; floats by ``repr`` (exact
    round trip). Tuples and numpy arrays are written as arrays (they read back as lists).
    """
    if not isinstance(data, Mapping):
        raise TypeError(f"expected a dict of sections, got {data!r}")
    lines: list[str] = []
    _write_table(lines, (), data)
    while lines and lines[0] == "":
        lines.pop(0)
    return "\n".join(lines) + "\n"
