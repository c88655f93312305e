"""Run outputs: ``log.csv``, ``fixes.csv``, their column sidecars and ``metrics.json``,
written atomically.

- ``log.csv``: one row per log sample, header :data:`~mecanum.layout.LOG_COLUMNS` (the names
  alone, so readers that take columns by name keep working);
- ``fixes.csv``: one row per planned vision fix (:data:`FIX_COLUMNS`): capture, stamp and
  arrival times, the measured and the true pose at capture, and the estimator's verdict
  (:data:`VERDICTS`);
- ``log.units.csv`` and ``fixes.units.csv``: ``column,unit,meaning`` for every column of
  the file they are named after (unit ``1``: dimensionless; ``text``: a word);
- ``metrics.json``.

Every file is written to a temporary file in its own directory and moved into place with
:func:`os.replace`, so a reader (or a run interrupted by Ctrl-C) never sees a partial file:
either the old file, the complete new one, or none. A whole output directory is built in a
temporary sibling directory (:func:`building`) and published by one rename; a temporary
directory left by a killed run (its pid in its name, the process gone) is removed by the next
run that builds beside it.
"""

from __future__ import annotations

import csv
import ctypes
import ctypes.util
import errno
import io
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import MecanumError, SimulationDiverged
from .layout import LOG_COLUMNS, LOG_MEANINGS, LOG_UNITS

if TYPE_CHECKING:
    from .sim import SimResult

LOG_NAME = "log.csv"
LOG_UNITS_NAME = "log.units.csv"
FIXES_NAME = "fixes.csv"
FIXES_UNITS_NAME = "fixes.units.csv"
METRICS_NAME = "metrics.json"
RUN_FILES = (LOG_NAME, LOG_UNITS_NAME, FIXES_NAME, FIXES_UNITS_NAME, METRICS_NAME)
"""Every file of one run's output directory (``mecanum simulate``), in this order."""

VERDICTS = {
    "accepted": "used by the estimator",
    "rejected": "failed the estimator's consistency test (doubt gate) and was not used",
    "agreed": "failed the test but agreed with the rejected fix before it: used as a re-anchor",
    "forced": "used as a re-anchor after max_rejections rejections in a row",
    "rollback": "failed the test against the estimate but passed against the estimate without"
    " the used fix before it: that fix was undone (a stray one the gate let through) and this"
    " one used",
    "late": "older than the estimator's history when it arrived: not used",
    "future": "stamped after the estimator's newest sample (a clock error): not used",
    "unused": "the estimator uses no fixes (odometry, oracles)",
    "dropped": "never arrived (vision dropout)",
}
"""The verdict column of ``fixes.csv``: what the estimator did with each fix."""

FIX_COLUMNS = (
    ("k", "1", "number of the fix, 0 first, in capture order"),
    ("t_capture", "s", "time the pose was measured"),
    (
        "t_stamp",
        "s",
        "capture time the fix is stamped with (differs from t_capture only "
        "for a future-stamped fault)",
    ),
    (
        "t_arrival",
        "s",
        "time the fix reached the estimator (for a dropped fix: when it would have)",
    ),
    ("x_fix", "m", "measured pose, world x (true pose plus noise or outlier)"),
    ("y_fix", "m", "measured pose, world y"),
    ("theta_fix", "rad", "measured pose, heading (continuous)"),
    ("x_true", "m", "true pose at t_capture, world x"),
    ("y_true", "m", "true pose at t_capture, world y"),
    ("theta_true", "rad", "true pose at t_capture, heading (continuous)"),
    ("verdict", "text", "what the estimator did with it: " + ", ".join(VERDICTS)),
)
"""Columns of ``fixes.csv`` (name, unit, meaning); the verdicts are :data:`VERDICTS`."""

FIX_NAMES = [c[0] for c in FIX_COLUMNS]


def _file_mode() -> int:
    """Permissions of a newly created file under the current umask (0o666 & ~umask)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + :func:`os.replace`).

    The directory must exist. On any exception, KeyboardInterrupt included, the temporary
    file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode())
        os.replace(tmp, target)
    except OSError as exc:
        if exc.filename is None or os.fsdecode(exc.filename) == tmp:
            exc.filename = str(target)  # the file being written, not its temporary name
        _unlink_quietly(tmp)
        raise
    except BaseException:
        _unlink_quietly(tmp)
        raise
    return target


def _unlink_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def log_csv(result: SimResult) -> str:
    """The run's log as CSV: header ``LOG_COLUMNS``, one row per log sample (``%.9g``).

    SI units, world frame (see :data:`mecanum.layout.LOG_COLUMNS`; units and meanings in
    :func:`log_units_csv`). A run with logging off gives the header only.
    """
    log = np.asarray(result.log, dtype=float).reshape(-1, len(LOG_COLUMNS))
    buf = io.StringIO()
    buf.write(",".join(LOG_COLUMNS) + "\n")
    np.savetxt(buf, log, fmt="%.9g", delimiter=",", newline="\n")
    return buf.getvalue()


def units_csv(columns: Sequence[tuple[str, str, str]]) -> str:
    """A column sidecar: header ``column,unit,meaning``, one row per (name, unit, meaning)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["column", "unit", "meaning"])
    w.writerows(columns)
    return buf.getvalue()


def log_units_csv() -> str:
    """``log.units.csv``: unit (:data:`~mecanum.layout.LOG_UNITS`) and meaning
    (:data:`~mecanum.layout.LOG_MEANINGS`) of every column of ``log.csv``, in order."""
    return units_csv([(c, LOG_UNITS[c], LOG_MEANINGS[c]) for c in LOG_COLUMNS])


def fixes_units_csv() -> str:
    """``fixes.units.csv``: unit and meaning of every column of ``fixes.csv``, in order."""
    return units_csv(FIX_COLUMNS)


def fixes_csv(result: SimResult) -> str:
    """The run's fixes as CSV: header :data:`FIX_COLUMNS`, one row per planned fix arriving
    within the run (numbers ``%.9g``; an empty table: the header only)."""
    table = getattr(result, "fix_table", None)
    buf = io.StringIO()
    buf.write(",".join(FIX_NAMES) + "\n")
    if table is None:
        return buf.getvalue()
    for row in table:
        cells = [str(int(row["k"]))]
        cells += [f"{float(row[name]):.9g}" for name in FIX_NAMES[1:-1]]
        cells.append(str(row["verdict"]))
        buf.write(",".join(cells) + "\n")
    return buf.getvalue()


def metrics_dict(result: SimResult) -> dict[str, object]:
    """The metrics.json content: ``result.metrics`` plus ``scenario`` (name), ``estimator``,
    ``kappa_final`` (4 effective-radius factors) and ``counters`` (rectifier events)."""
    data: dict[str, object] = dict(result.metrics)
    data["scenario"] = result.scenario.name
    data["estimator"] = result.scenario.estimator
    data["kappa_final"] = [float(k) for k in np.asarray(result.kappa).ravel()]
    data["counters"] = {str(k): int(v) for k, v in result.counters.items()}
    return data


def metrics_json(result: SimResult) -> str:
    """:func:`metrics_dict` as JSON text (sorted keys, indent 2, trailing newline): strict
    JSON, every number finite (a non-finite one raises :class:`SimulationDiverged`)."""
    data = metrics_dict(result)
    check_finite_metrics(data, float(data.get("duration_s", 0.0)))
    return json.dumps(data, sort_keys=True, indent=2, allow_nan=False) + "\n"


def check_finite_metrics(data: dict[str, object], duration: float) -> None:
    """Raise :class:`SimulationDiverged` naming the first non-finite number of ``data``
    (lists and dicts included): the run's state diverged at or before ``duration`` s."""
    for key in sorted(data):
        value = data[key]
        values = value.values() if isinstance(value, dict) else value
        if not isinstance(values, (list, tuple)) and not isinstance(value, dict):
            values = [value]
        for v in values:  # type: ignore[union-attr]
            if isinstance(v, float) and not math.isfinite(v):
                raise SimulationDiverged(None, f"metric {key}", t_max=duration)


def check_finite_rows(rows: np.ndarray) -> None:
    """Raise :class:`SimulationDiverged` at the time (column 0) of the first log row holding
    a non-finite value (a chunk of rows as the simulator streams them)."""
    bad = ~np.isfinite(rows)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise SimulationDiverged(float(rows[i, 0]), f"log column {LOG_COLUMNS[j]}")


def write_run(result: SimResult, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write the files of one run (:data:`RUN_FILES`) into ``out_dir`` (created if needed).

    All are rendered before anything touches the disk, so a rendering failure writes
    nothing; each file is then written atomically. Returns the paths by file name.
    """
    files = {
        LOG_NAME: log_csv(result),
        LOG_UNITS_NAME: log_units_csv(),
        FIXES_NAME: fixes_csv(result),
        FIXES_UNITS_NAME: fixes_units_csv(),
        METRICS_NAME: metrics_json(result),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {name: atomic_write_text(out / name, text) for name, text in files.items()}


_TEMP_RE = re.compile(r"^\..+\.[a-z0-9_]{8}\.pid(?P<pid>[0-9]+)\.tmp$")
"""Name of a temporary output directory: ``.<name>.<8 random>.pid<pid>.tmp``."""
_LEGACY_RE = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
"""Name of a temporary directory of earlier versions (no pid): removed when a day old."""
LEGACY_AGE_S = 86400.0


_abort: list[BaseException] = []
"""The exception of a signal that asked the run to stop (see :func:`abort_with`)."""


def abort_with(exc: BaseException | None) -> None:
    """Record that a signal asked the run to stop with ``exc`` (None: clear). The signal
    handler also raises it, but code that swallows exceptions (a compiler callback) may eat
    it: :func:`building` raises it again before publishing, so a stopped run never
    publishes."""
    _abort.clear()
    if exc is not None:
        _abort.append(exc)


def raise_if_aborted() -> None:
    """Raise the exception recorded by :func:`abort_with`, if any."""
    if _abort:
        raise _abort[0]


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    except OverflowError:
        return False
    return True


def remove_stale(directory: str | os.PathLike[str], before: float | None = None) -> list[Path]:
    """Remove the temporary output directories in ``directory`` that killed runs left: named
    ``.<name>.<random>.pid<pid>.tmp``, last modified before ``before`` (default: now) and
    whose process is gone (plus those of earlier versions, without a pid, a day old).
    Returns the removed paths."""
    now = time.time() if before is None else before
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        legacy = m is None and _LEGACY_RE.match(entry.name) is not None
        if m is None and not legacy:
            continue
        try:
            if not entry.is_dir(follow_symlinks=False):
                continue
            mtime = entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if legacy:
            if mtime > now - LEGACY_AGE_S:
                continue
        elif mtime >= now or _pid_alive(int(m.group("pid"))):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(Path(entry.path))
    return removed


def check_out_dir(out_dir: str | os.PathLike[str], option: str = "--out") -> Path:
    """Check an output directory before anything runs; returns it as an absolute path.

    Refused (a :class:`MecanumError` naming ``option``): an empty path, an existing file, a
    path through a file, a directory that cannot be written in, the working directory or
    one of its parents. A symbolic link is followed: the run is written where it points
    (published onto the link itself, the link was replaced by the run's directory, or the
    publish failed)."""
    text = os.fspath(out_dir)
    if text == "":
        raise MecanumError(f"{option}: expected a directory path, got an empty string")
    out = Path(os.path.abspath(text))
    check_path_length(out, option, text)
    try:
        if out.is_symlink():
            out = Path(os.path.realpath(out))
    except OSError:  # a name the file system refuses: the checks below say what is wrong
        pass
    if out.exists() and not out.is_dir():
        raise MecanumError(f"{option}: {text} is an existing file, expected a directory")
    cwd = Path(os.path.abspath(os.getcwd()))
    if out == cwd or out in cwd.parents or out.parent == out:
        raise MecanumError(
            f"{option}: {text} is the working directory or one of its parents; expected a "
            "directory of its own"
        )
    check_writable_parent(out, option, text)
    return out


def check_path_length(path: Path, option: str, text: str) -> None:
    """Refuse a path with a name of more than 200 bytes or more than 3800 bytes in all: the
    temporary sibling adds ~40 bytes to the name (:func:`building`), and a name the file
    system refuses would fail only after the run."""
    if any(len(part.encode("utf-8", "replace")) > 200 for part in path.parts) or (
        len(os.fsencode(str(path))) > 3800
    ):
        raise MecanumError(
            f"{option}: {text[:60]}...: too long a path (a name of at most 200 bytes, a "
            "path of at most 3800)"
        )


def check_writable_parent(out: Path, option: str, text: str) -> None:
    """Refuse (naming ``option`` and the path as given, ``text``) an absolute output path
    whose nearest existing ancestor is a file, or a directory we cannot write in: what the
    operating system answers when a probe directory is created there and removed again
    (:func:`building` creates its temporary directory there; mode bits say nothing of a
    read-only or special file system, or of root)."""
    base = out.parent
    while not base.exists() and base.parent != base:
        base = base.parent
    shown = _short_path(text)
    if not base.is_dir():
        raise MecanumError(
            f"{option}: {shown}: {_short_path(str(base))} is a file, not a directory"
        )
    probe_writable(base, option, shown)
    if out.is_dir():  # replaced whole: its entries are listed, carried over and removed
        try:
            os.listdir(out)
            problem = _probe(out)
        except OSError as exc:
            problem = ("", exc.strerror or type(exc).__name__)
        if problem is not None:
            raise MecanumError(
                f"{option}: {shown}: cannot replace the existing directory ({problem[1]})"
            )


def probe_writable(base: Path, option: str, shown: str) -> None:
    """Refuse, naming ``option`` and ``shown`` (the path as given), a directory ``base``
    in which the operating system does not let us create and remove a directory."""
    problem = _probe(base)
    if problem is not None:
        what, why = problem
        raise MecanumError(f"{option}: {shown}: {what} {_short_path(str(base))} ({why})")


def _probe(directory: Path) -> tuple[str, str] | None:
    """Create a probe directory in ``directory`` and remove it: None when the operating
    system allowed both, else ``(what, reason)``: ``"cannot write in"`` or ``"cannot
    remove a probe in"``, and the system's reason."""
    try:
        probe = tempfile.mkdtemp(prefix=".mecanum-probe.", dir=directory)
    except OSError as exc:
        return "cannot write in", exc.strerror or type(exc).__name__
    try:
        os.rmdir(probe)
    except OSError as exc:  # created but not removable: say so, leave nothing we can remove
        return "cannot remove a probe in", exc.strerror or type(exc).__name__
    return None


def _short_path(text: str, limit: int = 70) -> str:
    """A path as given, cut in the middle beyond ``limit`` characters (messages stay short)."""
    return text if len(text) <= limit else f"{text[: limit // 2 - 2]}...{text[-(limit // 2 - 2) :]}"


@contextmanager
def building(out_dir: str | os.PathLike[str], option: str = "--out") -> Iterator[Path]:
    """Build an output directory whole: ``with building(out) as tmp:`` writes into ``tmp``, a
    temporary directory beside ``out`` (in its nearest existing ancestor), named
    ``.<name>.<random>.pid<pid>.tmp``; when the block succeeds ``tmp`` becomes ``out`` by one
    rename (:func:`publish`). On any exception, Ctrl-C included (and SIGTERM through the
    command line's handler), the temporary directory is removed and ``out`` is left as it
    was (no directory is created). Leftovers of killed runs beside it are removed first
    (:func:`remove_stale`); ``out`` is checked first (:func:`check_out_dir`)."""
    started = time.time()
    out = check_out_dir(out_dir, option)
    base = out.parent
    while not base.exists():
        base = base.parent
    remove_stale(base, started)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=f".pid{os.getpid()}.tmp", dir=base))
    try:
        # mkdtemp's 0700 would become the published directory's: take the mode of the
        # directory it replaces, else what mkdir gives (0777 less the umask)
        if out.is_dir():
            shutil.copymode(out, tmp)
        else:
            os.chmod(tmp, 0o777 & ~_umask())
        try:
            yield tmp
            raise_if_aborted()
            publish(tmp, out)
        except OSError as exc:
            raise _named_in(exc, tmp, out)  # noqa: B904 - the same exception, renamed
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _named_in(exc: OSError, tmp: Path, out: Path) -> OSError:
    """``exc`` naming the file as the user will see it: a path inside the temporary
    directory as the same path inside ``out`` (the writers name their files:
    :func:`write_text`, :func:`atomic_write_bytes`)."""
    if exc.filename is not None:
        text, base = os.fsdecode(exc.filename), str(tmp)
        if text == base or text.startswith(base + os.sep):
            exc.filename = str(out) + text[len(base) :]
    return exc


def _umask() -> int:
    """The process's file mode creation mask (read from /proc where it is there: setting
    and restoring it is a race with other threads creating files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _link_tree(src: Path, dst: Path) -> None:
    """Recreate ``src`` at ``dst`` with hard links (copies where links fail)."""
    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
    elif src.is_dir():
        dst.mkdir()
        for child in src.iterdir():
            _link_tree(child, dst / child.name)
        shutil.copystat(src, dst)
    else:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def publish(tmp: str | os.PathLike[str], out: str | os.PathLike[str]) -> None:
    """Make the directory ``tmp`` the directory ``out`` by one rename (the last step of
    :func:`building`): onto a missing or empty ``out`` directly; onto a non-empty one, the
    entries of ``out`` the new tree does not have are carried into it first (hard links),
    then the two are swapped atomically (renameat2 where the system has it, else ``out`` is
    moved aside and ``tmp`` renamed) and the old tree is left at ``tmp`` to be removed. A
    reader sees the old directory or the new one, never a mix of files of both runs."""
    tmp, out = Path(tmp), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.rename(tmp, out)
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    for entry in sorted(out.iterdir()):
        if not (tmp / entry.name).exists() and not (tmp / entry.name).is_symlink():
            _link_tree(entry, tmp / entry.name)
    if _exchange(tmp, out):
        return
    aside = out.parent / f".{out.name}.{os.urandom(4).hex()}.pid{os.getpid()}.tmp"
    os.rename(out, aside)
    os.rename(tmp, out)
    shutil.rmtree(aside, ignore_errors=True)


def write_text(path: Path, text: str) -> None:
    """UTF-8 text with \\n newlines (a file inside a directory being built); an OS error
    names the file."""
    try:
        path.write_text(text, encoding="utf-8", newline="\n")
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(path)
        raise


def print_progress(line: str) -> None:
    """Progress line to standard error (the default ``progress`` of long commands)."""
    print(line, file=sys.stderr, flush=True)
