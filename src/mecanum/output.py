"""Run outputs: ``log.csv`` and ``metrics.json``, written atomically.

Every file is written to a temporary file in its own directory and moved into place with
:func:`os.replace`, so a reader (or a run interrupted by Ctrl-C) never sees a partial file:
either the old file, the complete new one, or none.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .layout import LOG_COLUMNS

if TYPE_CHECKING:
    from .sim import SimResult

LOG_NAME = "log.csv"
METRICS_NAME = "metrics.json"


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
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def log_csv(result: SimResult) -> str:
    """The run's log as CSV: header ``LOG_COLUMNS``, one row per log sample (``%.9g``).

    SI units, world frame (see :data:`mecanum.layout.LOG_COLUMNS`). A run with logging off
    gives the header only.
    """
    log = np.asarray(result.log, dtype=float).reshape(-1, len(LOG_COLUMNS))
    buf = io.StringIO()
    buf.write(",".join(LOG_COLUMNS) + "\n")
    np.savetxt(buf, log, fmt="%.9g", delimiter=",", newline="\n")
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
    """:func:`metrics_dict` as JSON text (sorted keys, indent 2, trailing newline)."""
    return json.dumps(metrics_dict(result), sort_keys=True, indent=2) + "\n"


def write_run(result: SimResult, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``log.csv`` and ``metrics.json`` of one run into ``out_dir`` (created if needed).

    Both are rendered before anything touches the disk, so a rendering failure writes
    nothing; each file is then written atomically. Returns the paths by file name.
    """
    files = {LOG_NAME: log_csv(result), METRICS_NAME: metrics_json(result)}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {name: atomic_write_text(out / name, text) for name, text in files.items()}


@contextmanager
def building(out_dir: str | os.PathLike[str]) -> Iterator[Path]:
    """Build an output directory whole: ``with building(out) as tmp:`` writes into ``tmp``, a
    temporary directory beside ``out`` (in its nearest existing ancestor); when the block
    succeeds every file is moved into ``out`` (created with its parents), one
    :func:`os.replace` each. On any exception, Ctrl-C included, the temporary directory is
    removed and ``out`` is left as it was (no directory is created)."""
    out = Path(out_dir)
    base = out.absolute().parent
    while not base.exists():
        base = base.parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=base))
    try:
        yield tmp
        install_tree(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_text(path: Path, text: str) -> None:
    """UTF-8 text with \\n newlines (a file inside a directory being built)."""
    path.write_text(text, encoding="utf-8", newline="\n")


def install_tree(tmp: str | os.PathLike[str], out: str | os.PathLike[str]) -> None:
    """Move every file of the directory ``tmp`` into ``out`` (same relative paths), one
    :func:`os.replace` each: the last step of :func:`building`."""
    tmp, out = Path(tmp), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for src in sorted(p for p in tmp.rglob("*") if p.is_file()):
        dst = out / src.relative_to(tmp)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)


def print_progress(line: str) -> None:
    """Progress line to standard error (the default ``progress`` of long commands)."""
    print(line, file=sys.stderr, flush=True)
