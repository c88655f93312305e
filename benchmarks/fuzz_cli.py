"""Command-line fuzzer: seeded invocations of every ``mecanum`` subcommand, outcomes counted.

    python benchmarks/fuzz_cli.py --n 10000 [--seed 0] [--workers 2] [--timeout 120] [--json]

The subcommands and their options are read from ``mecanum.cli.build_parser()`` (a new
subcommand is fuzzed without editing this file). Each case starts from a valid invocation
of one subcommand (tiny base scenarios of 0.2 s; ``--workers 1``; known good values for the
known options, a value of the option's type otherwise) and applies 0-3 seeded mutations:

- numbers: 0, -1, 1e-300, 1e308, inf, nan, 2^63, a 5000-digit string, hex, empty, ...;
- ranges and axes (``--set/--param/--over``): ``0:99999999999999999999``, ``0:10000000000``,
  ``5:3``, float, negative or non-numeric bounds, bogus keys, malformed TOML values;
- paths: ``--out`` under /proc or /sys, in a read-only directory (mode 0555, made immutable
  with ``chattr +i`` when running as root, for whom 0555 is writable), through a file, of
  5000 characters, with missing parents; scenario files that are missing, a directory,
  empty, not TOML, not UTF-8, or a 5000-character path (a newline or NUL in argv is
  impossible: not generated);
- unknown, duplicated, abbreviated, valueless and ``--opt=value`` options, dropped required
  options and positionals, values that look like options;
- empty lists (``--estimator ,``), bogus names (``--relative-to bogus``, ``--metric bogus``);
- valid-but-large grids that must be refused by size (a ``tune --param`` of 1e6 values, a
  ``sweep`` grid above its row limit). Grids that are accepted and merely long (100 to 1e6
  runs) are not generated: they are work, not bugs.

A case runs in-process (``mecanum.cli.main(argv)``) in a worker process (which first runs a
few valid invocations, compiling every kernel: not timed), in a fresh working directory;
the parent kills a worker whose case exceeds ``--timeout`` s (a hang). The work of a case
that legitimately runs is capped: every simulation is cut to ``CAP_S`` simulated seconds
(``CAP_REPRODUCE_S`` for ``reproduce``, whose figures need a vision fix) inside
``mecanum.sim.prepare``, after the scenario's own limits were checked at load.

Outcome classes (counts, then one example of every class but ``ok`` with its argv):

- ``ok``: exit 0;
- ``refused``: exit 2 with exactly one ``error:`` line on stderr (argparse's ``usage:``
  block and ``mecanum: warning:`` lines aside), at most 200 characters, naming an option
  (``--out``), a positional (``SCENARIO.toml``, the file given) or a scenario field
  (``vision.period``), nothing else printed and nothing written;
- ``refused-unclear``: exit 2 otherwise (no or several error lines, progress or stdout
  output before the refusal, a message naming no option or field);
- ``diverged``: exit 3 (``diverged at t = ...``), nothing written;
- ``traceback``: an exception out of ``main``, a traceback in the output, a crashed worker,
  or another exit code (1 included: a documented I/O error, yet ``--out`` is checked before
  anything runs);
- ``hang``: the per-case timeout;
- ``long-line``: exit 2 or 3 with a stdout/stderr line over 200 characters;
- ``partial-output``: exit 2 or 3 that left a file or directory behind (in the working
  directory, ``--out`` or the fixtures).

Target: 0 tracebacks, hangs, long lines and partial outputs (the exit code is 1 otherwise).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import io
import json
import os
import random
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

OUTCOMES = (
    "ok",
    "refused",
    "refused-unclear",
    "diverged",
    "traceback",
    "hang",
    "long-line",
    "partial-output",
)
BAD = ("traceback", "hang", "long-line", "partial-output")
MAX_LINE = 200
CAP_S = 1.0
CAP_REPRODUCE_S = 8.0
FIX = "$FIX"  # placeholder: the worker's fixtures directory (scenario files, odd paths)
RUN = "$RUN"  # placeholder: the worker's working directory (outputs go there)
MEMORY_HEADROOM = 6 * 2**30  # a worker may map this much beyond the warmed parent

# --------------------------------------------------------------------------- fixtures

_TINY = """name = "tiny"
[timing]
duration = 0.2
[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]
[vision]
period = 0.1
"""
_BOTH = """name = "both"
[timing]
duration = 0.2
[trajectory]
kind = "benchmark"
[slip]
kind = "constant"
[vision]
period = 0.1
[estimator]
kind = "both"
"""
_KALMAN = _BOTH.replace('"both"', '"kalman"')
_TRACTION = _TINY.replace('"tiny"', '"traction"') + '[plant]\nkind = "traction"\n'
_NONAME = _TINY.replace('name = "tiny"\n', "")
SCENARIOS = {  # valid base scenarios
    "tiny.toml": _TINY,
    "both.toml": _BOTH,
    "kalman.toml": _KALMAN,
    "traction.toml": _TRACTION,
    "noname.toml": _NONAME,
}
TUNABLE = ("both.toml", "kalman.toml")  # estimators whose lowpass time constant matters
BROKEN = {  # scenario files that must be refused
    "bad.toml": "[timing\nduration = ",
    "unknown.toml": _TINY + "[colour]\nred = 1\n",
    "badvalue.toml": _TINY.replace("duration = 0.2", "duration = -1.0"),
    "huge.toml": _TINY.replace("duration = 0.2", "duration = 1e308"),
    "empty.toml": "",
}


LOGS = ("drive.csv", "drive.wpilog", "nofix.csv")
"""Valid drive logs (``replay`` and ``calibrate``), written by :func:`make_fixtures`."""
BROKEN_LOGS = ("cut.wpilog", "nan.csv", "drive.txt")
"""Drive logs that must be refused: truncated, a NaN reading, an unknown suffix."""
_MAP = '[entries]\nwheel_positions = "/Drive/WheelPositions"\n[vehicle]\nwheel_radius = 0.1\n'


def _drive(fixes: bool):
    """A 3 s drive forward and sideways at 50 Hz, a fix every 0.5 s (or none)."""
    import numpy as np

    from mecanum.kinematics import jacobian
    from mecanum.logs import DriveLog
    from mecanum.params import VehicleParams

    v = VehicleParams()
    t = np.arange(1, 151) * 0.02
    twist = np.column_stack([0.3 + 0 * t, 0.1 * np.sin(t), 0.05 + 0 * t])
    rim = np.cumsum(twist @ (v.wheel_radius * jacobian(v)).T * 0.02 / v.wheel_radius, axis=0)
    pose = np.zeros((t.size, 3))
    pose[:, 2] = np.cumsum(twist[:, 2]) * 0.02
    pose[:, 0] = (
        np.cumsum(np.cos(pose[:, 2]) * twist[:, 0] - np.sin(pose[:, 2]) * twist[:, 1]) * 0.02
    )
    pose[:, 1] = (
        np.cumsum(np.sin(pose[:, 2]) * twist[:, 0] + np.cos(pose[:, 2]) * twist[:, 1]) * 0.02
    )
    k = np.arange(24, t.size, 25) if fixes else np.zeros(0, dtype=int)
    return DriveLog(
        t=t,
        wheel_positions=rim,
        fix_arrival=t[k] + 0.01,
        fix_capture=t[k],
        fix_pose=pose[k],
        fix_std=np.tile([0.01, 0.01, 0.01], (k.size, 1)),
        vehicle=v,
    )


def make_fixtures(fix: Path) -> None:
    """The scenario files, drive logs and odd paths of the cases, in ``fix`` (made anew)."""
    from mecanum.errors import MecanumError
    from mecanum.logs import csvlog, wpilog

    unfreeze(fix)
    shutil.rmtree(fix, ignore_errors=True)
    fix.mkdir(parents=True)
    for name, text in {**SCENARIOS, **BROKEN}.items():
        (fix / name).write_text(text, encoding="utf-8")
    drive = _drive(fixes=True)
    csvlog.write(fix / "drive.csv", drive)
    csvlog.write(fix / "nofix.csv", _drive(fixes=False))
    (fix / "drive.txt").write_text("t,fl\n")
    with contextlib.suppress(ImportError, MecanumError):  # without robotpy-wpiutil
        wpilog.write(fix / "drive.wpilog", drive)
        data = (fix / "drive.wpilog").read_bytes()
        (fix / "cut.wpilog").write_bytes(data[: len(data) // 2 + 3])
    text = (fix / "drive.csv").read_text().splitlines()
    text[5] = ",".join(["nan", *text[5].split(",")[1:]])
    (fix / "nan.csv").write_text("\n".join(text) + "\n")
    (fix / "map.toml").write_text(_MAP)
    (fix / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')
    (fix / "binary.toml").write_bytes(bytes(range(256)))
    (fix / "adir.toml").mkdir()
    (fix / "afile").write_text("not a directory\n")
    ro = fix / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    if os.geteuid() == 0:  # root writes through 0555: make it immutable too
        subprocess.run(["chattr", "+i", str(ro)], capture_output=True, check=False)


def unfreeze(fix: Path) -> None:
    """Undo :func:`make_fixtures`' read-only directory (so it can be removed)."""
    ro = fix / "readonly"
    if ro.exists():
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(ro)], capture_output=True, check=False)
        ro.chmod(0o755)


def snapshot(*dirs: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``dirs`` with its size and mtime (what a case may have written)."""
    out: dict[str, tuple[int, int]] = {}
    for d in dirs:
        for root, subdirs, files in os.walk(d):
            for name in subdirs + files:
                p = os.path.join(root, name)
                try:
                    st = os.lstat(p)
                except OSError:
                    continue
                out[p] = (st.st_size, st.st_mtime_ns) if name in files else (0, 0)
    return out


# --------------------------------------------------------------------------- the parser


@dataclasses.dataclass(frozen=True)
class Opt:
    """One argparse action of a subcommand."""

    strings: tuple[str, ...]  # option strings; () for a positional
    dest: str
    nargs: Any
    kind: str  # "flag" (no value), "value", "append", "positional"
    type: Any
    required: bool
    metavar: str | None


@functools.cache
def subcommands() -> dict[str, list[Opt]]:
    """Every subcommand of ``mecanum`` with its actions, from the argparse parser."""
    from mecanum import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out: dict[str, list[Opt]] = {}
    for name, p in sub.choices.items():
        opts = []
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
                continue
            if not a.option_strings:
                kind = "positional"
            elif a.nargs == 0:
                kind = "flag"
            elif isinstance(a, argparse._AppendAction):
                kind = "append"
            else:
                kind = "value"
            metavar = a.metavar if isinstance(a.metavar, str) else None
            opts.append(
                Opt(tuple(a.option_strings), a.dest, a.nargs, kind, a.type, a.required, metavar)
            )
        out[name] = opts
    return out


def known_names() -> tuple[set[str], set[str]]:
    """(every option string of the CLI, every positional metavar and dest)."""
    strings = {"-h", "--help", "--version", "-q", "--quiet"}
    positional = {"COMMAND", "command"}
    for opts in subcommands().values():
        for o in opts:
            strings.update(o.strings)
            if o.kind == "positional":
                positional.add(o.dest)
                if o.metavar:
                    positional.add(o.metavar)
    return strings, positional


# --------------------------------------------------------------------------- values

LONG_DIGITS = "9" * 5000
NUMBERS = [
    "0",
    "-1",
    "1e-300",
    "1e308",
    "-1e308",
    "1e309",
    "inf",
    "-inf",
    "nan",
    "NaN",
    str(2**63),
    str(-(2**63) - 1),
    LONG_DIGITS,
    "0x10",
    "",
    " ",
    "-0",
    "4.9e-324",
    "1_000",
    "\u0661\u0662",  # Arabic-Indic digits: int() and float() take them
    "0.5",
    "1",
    "2",
    "100",
]
RANGES = [
    "0:99999999999999999999",
    "0:10000000000",
    "5:3",
    "5:5",
    "-5:-1",
    "-99999999999999999999:0",
    "0.5:2",
    "1e3:1e4",
    "a:b",
    ":",
    "0:",
    ":5",
    "0:1:2",
    "0x0:0x3",
    f"0:{LONG_DIGITS}",
    "0:1000001",
    "1:1000002",
    " 0 : 2 ",
    "0:2",
]
AXIS_VALUES = [
    ",",
    "",
    " ",
    "1,,2",
    "[",
    "[1,2",
    '"x',
    "'a'",
    "{a = 1}",
    "true,false",
    "nan,inf",
    "1e308,1e-300",
    "-1,0",
    "[0.1, 0.1, 0.1, 0.1]",
    '"paper","off"',
    "x" * 5000,
    "=",
    "1=2",
]
AXIS_KEYS = [
    "vision.seed",
    "vision.period",
    "vision.noise_xy",
    "timing.duration",
    "timing.servo_period",
    "rectification.lowpass_time_constant",
    "estimator.kind",
    "slip.kind",
    "plant.kind",
    "output.log_period",
    "name.x",
    "bogus.key",
    "vision.bogus",
    "vision",
    ".seed",
    "vision.",
    "timing.duration.x",
    "x" * 5000 + ".key",
    "",
]
STRINGS = ["", " ", "-", "--", "--out", "-q", "x" * 5000, "\t", "\u00e9", "bogus", "none"]
UNKNOWN = ["--bogus", "--bogus=1", "-x", "---out", "--", "-", "--out-dir", "-qq", "--Quiet"]

EXTRA_AXES = {"sweep": "--set", "tune": "--param"}


def _estimators() -> list[str]:
    from mecanum.estimation import registry

    return list(registry.names())


def _metrics() -> list[str]:
    return [
        "tracking_position_rms_m",
        "tracking_position_final_m",
        "estimation_position_rms_m",
        "duration_s",
        "servo_steps",
    ]


def good_value(cmd: str, opt: Opt, rng: random.Random) -> str:
    """A valid value of an option (by its dest; else one of its type)."""
    d = opt.dest
    if d == "out":
        return f"{RUN}/out"
    if d == "gif":
        return f"{RUN}/anim.gif"
    if d == "cal_out":
        return f"{RUN}/cal.json"
    if d == "map":
        return f"{FIX}/map.toml"
    if d == "vehicle":
        return f"{FIX}/tiny.toml"
    table: dict[str, list[str]] = {
        "period": ["0.001", "0.002", "0.01"],
        "param": ["rectification.lowpass_time_constant=0.5,2"],
        "over": ["vision.period=0.1,0.2"],
        "estimator": ["both", "symptomatic", "both,symptomatic"],
        "metric": _metrics()[:2],
        "relative_to": ["oracle", "none"],
        "plant": ["kinematic", "kinematic,traction"],
        "workers": ["1", "2"],
        "scheduler": ["tcp://127.0.0.1:1"],
        "fps": ["12", "5"],
        "speedup": ["1", "2"],
        "max_frames": ["20", "300"],
    }
    if d == "set":
        if cmd == "tune":
            return rng.choice(["vision.seed=0:2", "vision.noise_xy=0,0.01"])
        return rng.choice(
            ["vision.seed=0:2", "vision.noise_xy=0,0.01", "rectification.lowpass_time_constant=1,3"]
        )
    if d in table:
        return rng.choice(table[d])
    if opt.type is int:
        return rng.choice(["1", "2"])
    if opt.type is float:
        return rng.choice(["0.5", "1.0"])
    return rng.choice(["x", "1"])


def scenario_path(cmd: str, rng: random.Random) -> str:
    if cmd in LOG_COMMANDS:
        return f"{FIX}/{rng.choice(LOGS)}"
    names = TUNABLE if cmd == "tune" else tuple(SCENARIOS)
    return f"{FIX}/{rng.choice(names)}"


FILE_OUT_DESTS = ("gif", "cal_out")
"""Options naming an output file (the others name a directory)."""
OUT_DESTS = ("out", *FILE_OUT_DESTS)


def bad_path(rng: random.Random, is_file: bool) -> str:
    """An output path that must be refused (or that is odd but writable)."""
    return rng.choice(
        [
            "/proc/mecanum-fuzz",
            "/proc/self/status",
            "/sys/mecanum-fuzz",
            "/sys/kernel",
            f"{FIX}/readonly/out",
            f"{FIX}/readonly",
            f"{FIX}/afile",
            f"{FIX}/afile/out",
            f"{RUN}/" + "d" * 5000,
            f"{RUN}/" + "d/" * 2500 + ("a.gif" if is_file else "out"),
            f"{RUN}/no/such/parent/" + ("a.gif" if is_file else "out"),
            "",
            ".",
            "..",
            "/",
            "/dev/null",
            "/dev/full",
            RUN,
            f"{FIX}",
            f"{RUN}/out.gif" if not is_file else f"{RUN}/dir/",
            "-",
        ]
    )


LOG_COMMANDS = ("replay", "calibrate")
"""Commands whose positional is a drive log, not a scenario file."""


def bad_scenario(rng: random.Random, cmd: str = "") -> str:
    """An input file that must be refused: a scenario file, or for ``replay`` and
    ``calibrate`` a drive log (a scenario file among them)."""
    logs = [f"{FIX}/tiny.toml"] if cmd in LOG_COMMANDS else []
    return rng.choice(
        [
            *logs,
            *(f"{FIX}/{name}" for name in BROKEN_LOGS),
            f"{FIX}/missing.toml",
            f"{FIX}/adir.toml",
            f"{FIX}/afile",
            "/dev/null",
            "/proc/self/status",
            f"{FIX}/" + "s" * 5000 + ".toml",
            "",
            "-",
            *(f"{FIX}/{name}" for name in BROKEN),
            f"{FIX}/latin1.toml",
            f"{FIX}/binary.toml",
        ]
    )


# --------------------------------------------------------------------------- cases


@dataclasses.dataclass
class Item:
    """One argument group of an invocation: an option with its values, or a positional."""

    opt: Opt | None  # None: a raw token group (unknown options, stray words)
    words: list[str]
    flag: str = ""  # the option string used (or "" for a positional / raw)
    equals: bool = False  # --opt=value

    def argv(self) -> list[str]:
        if self.opt is None or self.opt.kind == "positional":
            return list(self.words)
        if self.equals and len(self.words) == 1:
            return [f"{self.flag}={self.words[0]}"]
        return [self.flag, *self.words]


HEAVY = {"reproduce": 0.97, "compare": 0.85, "precompile": 0.6}
"""Commands whose valid run takes seconds to minutes: the share of their cases that get at
least one mutation that usually breaks them (they are still run as they come out)."""


def base_items(cmd: str, opts: Sequence[Opt], rng: random.Random) -> list[Item]:
    """A valid invocation of ``cmd`` as items."""
    items: list[Item] = []
    for o in opts:
        if o.kind == "positional":
            n = {None: 1, "?": rng.choice([0, 1]), "*": rng.choice([0, 1]), "+": 1}.get(o.nargs, 1)
            if isinstance(o.nargs, int):
                n = o.nargs
            for _ in range(n):
                items.append(Item(o, [scenario_path(cmd, rng)]))
            continue
        flag = rng.choice([s for s in o.strings if s.startswith("--")] or list(o.strings))
        if o.kind == "flag":
            if o.dest in ("quiet",):
                if rng.random() < 0.5:
                    items.append(Item(o, [], flag))
            elif o.dest in ("sweep_wpilib", "simulator", "resume"):
                if rng.random() < 0.05:
                    items.append(Item(o, [], flag))
            elif rng.random() < 0.3:
                items.append(Item(o, [], flag))
            continue
        if o.dest == "scheduler":
            continue  # valid default: local threads
        if o.required or o.dest in ("workers",) or rng.random() < 0.4:
            items.append(Item(o, [good_value(cmd, o, rng)], flag))
    return items


def _pick(rng: random.Random, items: list[Item], pred: Callable[[Item], bool]) -> Item | None:
    chosen = [it for it in items if pred(it)]
    return rng.choice(chosen) if chosen else None


def _valued(it: Item) -> bool:
    return it.opt is not None and it.opt.kind in ("value", "append")


def _axis(it: Item) -> bool:
    return _valued(it) and it.opt is not None and it.opt.dest in ("set", "param", "over")


MUTATIONS = [
    ("number", 14),
    ("range", 12),
    ("axis", 8),
    ("path", 12),
    ("scenario", 8),
    ("unknown", 6),
    ("duplicate", 5),
    ("missing_value", 5),
    ("drop", 6),
    ("empty_list", 5),
    ("bogus_name", 7),
    ("large", 5),
    ("string", 5),
    ("global", 3),
    ("flag_value", 2),
    ("abbrev", 2),
    ("equals", 3),
    ("shuffle", 2),
]
BREAKING = {"range", "axis", "path", "scenario", "unknown", "drop", "empty_list", "bogus_name"}


def mutate(rng: random.Random, cmd: str, opts: Sequence[Opt], items: list[Item], op: str) -> str:
    """Apply mutation ``op`` to ``items`` in place; returns the op applied (it may fall back
    to ``unknown`` where ``op`` does not apply)."""
    by_dest = {o.dest: o for o in opts}

    def add(dest: str, value: str) -> None:
        o = by_dest[dest]
        items.append(Item(o, [value], rng.choice(o.strings)))

    if op == "number":
        it = _pick(rng, items, lambda i: _valued(i) and i.opt.dest not in OUT_DESTS)
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        num = rng.choice(NUMBERS)
        if _axis(it):
            key = (it.words or [""])[0].partition("=")[0] or rng.choice(AXIS_KEYS)
            it.words = [f"{key}={rng.choice([num, f'{num},1', f'1,{num}'])}"]
        else:
            it.words = [num]
        return op
    if op in ("range", "axis", "large"):
        it = _pick(rng, items, _axis)
        if it is None:
            axes = [d for d in ("set", "param", "over") if d in by_dest]
            if not axes:
                return mutate(rng, cmd, opts, items, "number")
            add(rng.choice(axes), "vision.seed=0:2")
            it = items[-1]
        key = (it.words or ["vision.seed"])[0].partition("=")[0]
        if op == "range":
            key = key if rng.random() < 0.7 else rng.choice(AXIS_KEYS)
            it.words = [f"{key}={rng.choice(RANGES)}"]
        elif op == "axis":
            r = rng.random()
            if r < 0.4:
                values = (it.words or [""])[0].partition("=")[2]
                it.words = [f"{rng.choice(AXIS_KEYS)}={values or '1'}"]
            elif r < 0.9:
                it.words = [f"{key}={rng.choice(AXIS_VALUES)}"]
            else:
                it.words = [rng.choice(["=", "vision.seed", "vision.seed=", "=1", "x"])]
        else:  # large: a grid that must be refused by its size
            r = rng.random()
            if r < 0.3:
                it.words = [f"{key}=1:1000001"]
            elif r < 0.5:
                it.words = [f"{key}=" + ",".join(["1"] * 1_000_001)]
            elif r < 0.75 and "set" in by_dest:
                add("set", "vision.seed=0:1001")
                add("set", "vision.noise_xy=" + ",".join(["0.01"] * 1000))
            else:
                it.words = [f"{key}=1:1001"]
                if "set" in by_dest:
                    add("set", "vision.seed=0:1001")
                if "over" in by_dest:
                    add("over", "vision.period=" + ",".join(["0.1"] * 1001))
        return op
    if op == "path":
        it = _pick(rng, items, lambda i: i.opt is not None and i.opt.dest in OUT_DESTS)
        if it is None:
            present = [d for d in OUT_DESTS if d in by_dest]
            if present:
                d = present[0]
                add(d, bad_path(rng, d in FILE_OUT_DESTS))
                return op
            return mutate(rng, cmd, opts, items, "scenario")
        it.words = [bad_path(rng, it.opt is not None and it.opt.dest in FILE_OUT_DESTS)]
        return op
    if op == "scenario":
        it = _pick(rng, items, lambda i: i.opt is not None and i.opt.kind == "positional")
        if it is None:
            pos = [o for o in opts if o.kind == "positional"]
            if not pos:
                return mutate(rng, cmd, opts, items, "unknown")
            items.insert(0, Item(pos[0], [bad_scenario(rng, cmd)]))
            return op
        if rng.random() < 0.2 and it.opt is not None and it.opt.nargs in ("*", "+"):
            items.append(Item(it.opt, [bad_scenario(rng, cmd)]))  # a second file, broken
        else:
            it.words = [bad_scenario(rng, cmd)]
        return op
    if op == "unknown":
        word = rng.choice(UNKNOWN)
        group = [word] if rng.random() < 0.6 else [word, rng.choice(NUMBERS + STRINGS)]
        items.insert(rng.randrange(len(items) + 1), Item(None, group))
        return op
    if op == "duplicate":
        it = _pick(rng, items, lambda i: i.opt is not None and i.opt.kind != "positional")
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        assert it.opt is not None
        other = Item(it.opt, [good_value(cmd, it.opt, rng)] if it.words else [], it.flag)
        items.insert(rng.randrange(len(items) + 1), other)
        return op
    if op == "missing_value":
        it = _pick(rng, items, _valued)
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        it.words = []
        it.equals = rng.random() < 0.3  # "--out=" (an empty value), else a bare "--out"
        if it.equals:
            it.words = [""]
        items.remove(it)
        items.insert(rng.choice([len(items), 0, rng.randrange(len(items) + 1)]), it)
        return op
    if op == "drop":
        if not items:
            return mutate(rng, cmd, opts, items, "unknown")
        required = [
            i for i in items if i.opt is not None and (i.opt.required or i.opt.kind == "positional")
        ]
        items.remove(rng.choice(required or items))
        return op
    if op == "empty_list":
        lists = [d for d in ("estimator", "plant") if d in by_dest]
        if not lists:
            return mutate(rng, cmd, opts, items, "number")
        d = rng.choice(lists)
        value = rng.choice([",", "", " , ", ",,", " "])
        it = _pick(rng, items, lambda i: i.opt is not None and i.opt.dest == d)
        if it is None:
            add(d, value)
        else:
            it.words = [value]
        return op
    if op == "bogus_name":
        names = [
            d for d in ("relative_to", "metric", "estimator", "plant", "scheduler") if d in by_dest
        ]
        if not names:
            return mutate(rng, cmd, opts, items, "string")
        d = rng.choice(names)
        value = rng.choice(
            ["bogus", "x" * 5000, "oracle,bogus", "both,both", "wpilib", "mujoco", "ORACLE"]
            + (["none", "", "odometry"] if d == "relative_to" else [])
            + (["kinematic,mujoco", "traction,traction"] if d == "plant" else [])
            + (["tcp://", "bogus://x", "tcp://256.0.0.1:99999"] if d == "scheduler" else [])
            + (["servo_steps", "kappa", "duration_s"] if d == "metric" else [])
        )
        it = _pick(rng, items, lambda i: i.opt is not None and i.opt.dest == d)
        if it is None:
            add(d, value)
        else:
            it.words = [value]
        return op
    if op == "string":
        it = _pick(rng, items, lambda i: bool(i.words))
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        it.words = [rng.choice(STRINGS)]
        return op
    if op == "global":
        word = rng.choice(["-q", "--quiet", "-q", "--version", "-h", "--help"])
        if rng.random() < 0.5:
            items.insert(rng.randrange(len(items) + 1), Item(None, [word]))
        else:
            items.insert(0, Item(None, ["<global>", word]))
        return op
    if op == "flag_value":
        flags = [o for o in opts if o.kind == "flag"]
        if not flags:
            return mutate(rng, cmd, opts, items, "unknown")
        o = rng.choice(flags)
        items.append(Item(o, [rng.choice(["1", "true", ""])], o.strings[-1], equals=True))
        return op
    if op == "abbrev":
        it = _pick(rng, items, lambda i: i.flag.startswith("--") and len(i.flag) > 4)
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        it.flag = it.flag[: rng.randrange(3, len(it.flag))]
        return op
    if op == "equals":
        it = _pick(rng, items, lambda i: _valued(i) and len(i.words) == 1)
        if it is None:
            return mutate(rng, cmd, opts, items, "unknown")
        it.equals = True
        return op
    rng.shuffle(items)  # shuffle
    return op


def grid_size(items: Sequence[Item]) -> int:
    """About how many runs the axes of an invocation ask for (their sizes multiplied)."""
    size = 1
    for it in items:
        if not (_axis(it) and it.words):
            continue
        values = it.words[0].partition("=")[2].strip()
        lo, sep, hi = values.partition(":")
        if sep and not values.startswith(("[", '"')):
            try:
                size *= max(0, int(hi) - int(lo))
            except ValueError:
                pass
        else:
            size *= values.count(",") + 1
    return size


def case(seed: int, index: int) -> dict[str, Any]:
    """Case ``index`` of run ``seed``: ``{"argv", "command", "mutations"}``."""
    rng = random.Random(seed * 1_000_003 + index)
    subs = subcommands()
    cmd = rng.choice(sorted(subs))
    opts = subs[cmd]
    items = base_items(cmd, opts, rng)
    k = rng.choice([0, 1, 1, 1, 2, 2, 3])
    names = [m for m, _ in MUTATIONS]
    weights = [w for _, w in MUTATIONS]
    applied = []
    if cmd in HEAVY and rng.random() < HEAVY[cmd]:
        applied.append(mutate(rng, cmd, opts, items, rng.choice(sorted(BREAKING))))
        k = max(0, k - 1)
    for _ in range(k):
        applied.append(mutate(rng, cmd, opts, items, rng.choices(names, weights)[0]))
    if 200 < grid_size(items) <= 1_000_000 and "set" in {o.dest for o in opts}:
        # accepted and long (minutes of work, not a bug): made a grid over the limit
        set_opt = next(o for o in opts if o.dest == "set")
        wide = "vision.noise_xy=" + ",".join(["0.01"] * 1000)
        items += [Item(set_opt, [wide], "--set"), Item(set_opt, [wide], "--set")]
        applied.append("over-limit")
    head: list[str] = []
    words: list[str] = []
    for it in items:
        group = it.argv()
        if group[:1] == ["<global>"]:
            head += group[1:]
        else:
            words += group
    return {"argv": [*head, cmd, *words], "command": cmd, "mutations": applied}


# --------------------------------------------------------------------------- classify

_NAMES: tuple[set[str], set[str]] | None = None


def names_something(body: str, argv: Sequence[str]) -> bool:
    """Whether an error message names an option, a positional or a scenario field."""
    global _NAMES
    if _NAMES is None:
        _NAMES = known_names()
    strings, positional = _NAMES
    words = set(argv)
    if body.startswith("unrecognized arguments: "):  # argparse names what it was given
        return True
    for tok in re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", body):
        if tok in strings or tok in words or any(w.startswith(tok + "=") for w in words):
            return True
    if any(p in re.findall(r"[\w.]+", body) for p in positional):
        return True
    for w in argv:  # a file given on the command line, named
        if len(w) >= 3 and not w.startswith("-") and "=" not in w and body.startswith(w[:40]):
            return True
    fs = _fuzz_scenarios()
    for head in re.findall(r"\b[a-z_]+(?:\.[a-z_]+)+", body):
        if fs.names_field(head):
            return True
    return False


def _fuzz_scenarios():
    name = "fuzz_scenarios"
    if name not in sys.modules:
        import importlib.util

        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


_ERROR = re.compile(r"^mecanum(?: [\w-]+)?: error: ")


def classify(
    rc: int | None,
    out: str,
    err: str,
    raised: str | None,
    wrote: Sequence[str],
    argv: Sequence[str],
) -> tuple[str, str]:
    """(outcome, detail) of one invocation: its exit code, stdout, stderr, the traceback of an
    exception that escaped ``main`` (or None) and the paths it left behind."""
    if raised is not None:
        return "traceback", raised
    if "Traceback (most recent call last)" in err or "Traceback (most recent call last)" in out:
        return "traceback", f"exit {rc}, traceback printed: {err[-1500:]}"
    if rc == 0:
        return "ok", ""
    lines = out.splitlines() + err.splitlines()
    if rc in (2, 3):
        if wrote:
            shown = ", ".join(sorted(wrote)[:4])
            return "partial-output", f"exit {rc}, left {len(wrote)} paths: {shown[:400]}"
        long = [ln for ln in lines if len(ln) > MAX_LINE]
        if long:
            return "long-line", f"exit {rc}, a line of {len(long[0])} characters: {long[0][:300]}"
    if rc == 3:
        diverged = [ln for ln in err.splitlines() if "diverged at t" in ln]
        if diverged:
            return "diverged", diverged[0]
        return "traceback", f"exit 3 without 'diverged at t': {err[-500:]}"
    if rc != 2:
        return "traceback", f"exit {rc}: {err[-1000:]}"
    errors, other, in_usage = [], [], False
    for ln in err.splitlines():
        if ln.startswith("usage: "):
            in_usage = True
            continue
        if in_usage and ln.startswith(" "):
            continue
        in_usage = False
        if ln.startswith("mecanum: warning: "):
            continue
        (errors if _ERROR.match(ln) else other).append(ln)
    if len(errors) != 1:
        return "refused-unclear", f"{len(errors)} error lines: {err[-600:]}"
    if other or out.strip():
        extra = (other + out.splitlines())[:3]
        return "refused-unclear", f"output besides the error: {extra!r:.300} / {errors[0]}"
    body = _ERROR.sub("", errors[0])
    if not names_something(body, argv):
        return "refused-unclear", f"names no option or field: {errors[0]}"
    return "refused", errors[0]


# --------------------------------------------------------------------------- one run

_CAP = [CAP_S]


def install_cap() -> None:
    """Cut every simulation to ``_CAP[0]`` s of simulated time (``mecanum.sim.prepare``,
    after the scenario loaded and was checked)."""
    from mecanum import batch, sim

    real = getattr(sim.prepare, "__wrapped__", sim.prepare)

    def prepare(scenario, keep_log=True):
        cap = _CAP[0]
        sc = scenario
        if getattr(sc, "duration", 0.0) > cap:
            sc = dataclasses.replace(sc, timing=dataclasses.replace(sc.timing, duration=cap))
        return real(sc, keep_log)

    prepare.__wrapped__ = real  # type: ignore[attr-defined]
    sim.prepare = prepare
    if getattr(batch, "prepare", None) is not None:
        batch.prepare = prepare


def resolve(argv: Sequence[str], fix: Path, run: Path) -> list[str]:
    return [w.replace(FIX, str(fix)).replace(RUN, str(run)) for w in argv]


def run_argv(
    argv: Sequence[str],
    fix: Path,
    run_dir: Path,
    main: Callable[[list[str]], int] | None = None,
) -> tuple[str, str]:
    """Run one invocation in-process in ``run_dir`` (made empty first), classify it."""
    if main is None:
        from mecanum.cli import main as cli_main

        main = cli_main
    for p in list(run_dir.iterdir()) if run_dir.exists() else []:
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)
    words = resolve(argv, fix, run_dir)
    cmd = next((w for w in argv if not w.startswith("-")), "")
    _CAP[0] = CAP_REPRODUCE_S if cmd == "reproduce" else CAP_S
    before = snapshot(fix, run_dir)
    cwd = os.getcwd()
    out, err, raised, rc = io.StringIO(), io.StringIO(), None, None
    try:
        os.chdir(run_dir)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                rc = main(words)
    except BaseException as exc:  # everything that escapes main counts
        raised = "".join(traceback.format_exception(exc))[-2000:]
    finally:
        os.chdir(cwd)
    after = snapshot(fix, run_dir)
    wrote = [p for p, v in after.items() if before.get(p) != v]
    wrote += [p for p in before if p not in after]  # a fixture removed
    if any(p.startswith(str(fix)) for p in wrote):
        make_fixtures(fix)
    text = (out.getvalue(), err.getvalue())
    short = [t.replace(str(run_dir), RUN).replace(str(fix), FIX) for t in text]
    rel = [p.replace(str(run_dir), RUN).replace(str(fix), FIX) for p in wrote]
    return classify(rc, short[0], short[1], raised, rel, argv)


# --------------------------------------------------------------------------- the driver

WARM_UP = [["simulate", f"{FIX}/{name}", "--out", f"{RUN}/w-{name}"] for name in SCENARIOS] + [
    *(
        ["sweep", f"{FIX}/{name}", "--set", "vision.noise_xy=0,0.01", "--out", f"{RUN}/s-{name}"]
        for name in SCENARIOS  # a sweep's rows stream their logs: other kernels to compile
    ),
    ["model", f"{FIX}/tiny.toml", "--json"],
    [
        "sweep",
        f"{FIX}/tiny.toml",
        "--set",
        "vision.noise_xy=0,0.01",
        "--out",
        f"{RUN}/s",
        "--workers",
        "1",
    ],
    [
        "tune",
        f"{FIX}/both.toml",
        "--param",
        "rectification.lowpass_time_constant=0.5,2",
        "--over",
        "vision.period=0.1,0.2",
        "--out",
        f"{RUN}/t",
        "--workers",
        "1",
    ],
    ["animate", f"{FIX}/tiny.toml", "--out", f"{RUN}/a.gif", "--max-frames", "5"],
    ["-q", "precompile", "--simulator"],
    ["-q", "compare", "--out", f"{RUN}/c"],
    ["-q", "compare", "--out", f"{RUN}/c2", "--plant", "traction"],
    ["-q", "replay", f"{FIX}/drive.csv", "--out", f"{RUN}/r"],
    ["-q", "calibrate", f"{FIX}/drive.csv", "--out", f"{RUN}/cal.json"],
]
"""Valid invocations every worker runs once when it starts (compiles, or loads from the
cache, every kernel: not timed as a case; ``compare --plant traction`` compiles every
estimator's loop on the traction plant: minutes on an empty cache, which a case would
otherwise be timed out on). ``reproduce`` is left out (20 s); the figures' imports are
warmed by ``tune`` and ``animate``."""


def warm_up(
    fix: Path,
    run_dir: Path,
    say: Callable[[str], None] | None = None,
    warm: Sequence[Sequence[str]] = WARM_UP,
) -> None:
    install_cap()
    for argv in warm:
        t0 = time.monotonic()
        outcome, detail = run_argv(argv, fix, run_dir)
        if say is not None:
            took = time.monotonic() - t0
            say(f"warm-up {' '.join(argv[:2])}: {outcome} ({took:.1f} s) {detail[:200]}")


def _worker(
    conn, seed: int, fix: Path, run_dir: Path, main: Callable | None, warm: Sequence
) -> None:
    sys.stdin = open(os.devnull)  # a case reading stdin reads nothing
    with contextlib.suppress(ValueError, OSError):
        used = _vsize()
        limit = used + MEMORY_HEADROOM
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    make_fixtures(fix)
    warm_up(fix, run_dir, None, warm)  # here, not in the parent: a fork after threads hangs
    conn.send("ready")
    while True:
        index = conn.recv()
        if index is None:
            return
        c = case(seed, index)
        try:
            result = run_argv(c["argv"], fix, run_dir, main)
        except BaseException as exc:  # the harness itself (snapshot of an odd tree, ...)
            result = ("traceback", "harness: " + "".join(traceback.format_exception(exc))[-800:])
        conn.send(result)


def _vsize() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def run(
    n: int,
    seed: int,
    workers: int,
    timeout: float,
    progress: bool = True,
    start: int = 0,
    warm: Sequence[Sequence[str]] = WARM_UP,
    main: Callable[[list[str]], int] | None = None,
) -> tuple[Counter[str], dict[str, list[tuple[int, str]]]]:
    """Run cases ``start .. start + n - 1``; returns (outcome counts, {outcome: [(index,
    detail), ...]}: up to 50 examples of each class). ``warm``: the invocations a worker
    runs when it starts; ``main``: what the workers call instead of
    ``mecanum.cli.main`` (the tests' fakes)."""
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:  # the spawned workers import this module by name
        sys.path.insert(0, here)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    os.environ.setdefault("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "2s")
    os.environ.setdefault("MPLBACKEND", "Agg")
    root = Path(tempfile.mkdtemp(prefix="mecanum-fuzz-cli-"))
    counts: Counter[str] = Counter()
    examples: dict[str, list[tuple[int, str]]] = {}
    import _pool  # beside this file (on sys.path above)

    slots: list[_pool.Slot] = []
    say = (lambda line: print(line, file=sys.stderr, flush=True)) if progress else None
    t_begin = time.monotonic()
    try:
        slots = [
            _pool.Slot(_worker, (seed, root / f"fix{k}", root / f"run{k}", main, warm))
            for k in range(max(1, workers))
        ]
        if say is not None:
            say(f"{len(slots)} workers ready ({time.monotonic() - t_begin:.0f} s of warm-up)")
        todo = list(range(start, start + n))
        done = 0
        t_start = time.monotonic()

        def record(index: int, outcome: str, detail: str) -> None:
            nonlocal done
            counts[outcome] += 1
            if len(examples.setdefault(outcome, [])) < 50:
                examples[outcome].append((index, detail))
            done += 1
            if say is not None and outcome in BAD and len(examples[outcome]) <= 5:
                argv = shown_argv(case(seed, index)["argv"])
                say(f"{outcome} (case {index}): {argv[:400]}\n    {detail[:300]!r}")
            if say is not None and done % 250 == 0:
                rate = done / (time.monotonic() - t_start)
                say(f"[{done}/{n}] {dict(counts)} ({rate:.2f} cases/s)")

        _pool.run_cases(slots, todo, timeout, record)
    finally:
        for s in slots:
            s.close()
        for fix in root.glob("fix*"):
            unfreeze(fix)
        shutil.rmtree(root, ignore_errors=True)
    return counts, examples


def shown_argv(argv: Sequence[str]) -> str:
    """An argv as a shell line, long words cut (``'ddd...' (5000 characters)``)."""
    import shlex

    def cut(w: str) -> str:
        if len(w) <= 80:
            return shlex.quote(w)
        return shlex.quote(w[:40]) + f"...({len(w)} chars)"

    return " ".join(cut(w) for w in ["mecanum", *argv])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000, help="number of cases")
    parser.add_argument("--seed", type=int, default=0, help="seed of the cases")
    parser.add_argument("--start", type=int, default=0, help="index of the first case")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--timeout", type=float, default=120.0, help="per-case timeout, s")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--all", action="store_true", help="every example kept, not one")
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    counts, examples = run(args.n, args.seed, args.workers, args.timeout, start=args.start)
    elapsed = time.monotonic() - t0
    keep = None if args.all else 1
    shown = {
        k: [
            {"case": i, "argv": shown_argv(case(args.seed, i)["argv"]), "detail": d}
            for i, d in examples.get(k, [])[:keep]
        ]
        for k in OUTCOMES
        if k != "ok" and k in examples
    }
    if args.json:
        doc = {
            "n": args.n,
            "seed": args.seed,
            "seconds": round(elapsed, 1),
            "counts": {k: counts.get(k, 0) for k in OUTCOMES},
            "examples": shown,
        }
        print(json.dumps(doc, indent=1))
    else:
        print(f"{args.n} cases, seed {args.seed}, {args.workers} workers, {elapsed:.0f} s")
        for k in OUTCOMES:
            print(f"  {k:16s} {counts.get(k, 0)}")
        for k, exs in shown.items():
            for ex in exs:
                print(f"example {k} (case {ex['case']}): {ex['argv']}")
                print("    " + ex["detail"][:800].replace("\n", "\n    "))
    return 1 if any(counts.get(k, 0) for k in BAD) else 0


if __name__ == "__main__":
    sys.exit(main())
