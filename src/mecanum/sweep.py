"""The sweep engine: one scenario over a grid of parameter values, on ``dask.distributed``.

:func:`run_sweep` builds every row of the grid (the cartesian product of the axes, as
:func:`mecanum.batch.sweep_data`), validates all of them before anything runs (every
problem of every row in one :class:`~mecanum.scenario.ScenarioError`), warns about an axis
that changes nothing, runs the rows and returns one :class:`SweepRow` each, in grid order.
:func:`write_tables` writes them as ``sweep.parquet`` and ``sweep.csv``; :func:`sweep_to_dir`
is the whole ``mecanum sweep`` command (resume, run, publish).

**Where the rows run.** ``scheduler="tcp://host:8786"`` connects a ``distributed.Client`` to
an existing cluster (its workers need the same mecanum installation: results are keyed by
it). Without a scheduler the rows run on a local ``LocalCluster(processes=False)``:
``workers`` threads (default: the machine's cores) in this process. Threads, not worker
processes, because the compiled loop releases the GIL (``nogil``, see
:func:`mecanum.batch.simulate_many`), so threads use every core for the part of a run that
costs, while a process cluster pays for spawning each worker, importing numpy, numba and
mecanum there and loading the compiled kernels from the disk cache, and holds a copy of
all of it per worker. Measured on the 2-core development machine (shared with other jobs,
load ~4: noisy figures), wall time of a fresh process including dask's import and the
cluster's start, 8 runs of ``examples/benchmark_constant_both.toml`` with
``vision.seed=0:8``: serial 0.63 s, ``LocalCluster(processes=False)`` with 2 threads 1.1 s,
``LocalCluster(processes=True)`` with 2 single-threaded workers 7.5 s; the same 8 runs at
400 s each: 2.0 s, 1.3 s and 5.3 s (docs/sweep.md). The part of a run that holds the GIL
(preparing it: trajectory sampling, the servo design; ~1/3 of a short run) does not run in
parallel on threads; for rows whose estimator or plant runs in Python (``wpilib``,
``mujoco``: the GIL is held every tick) start a cluster of single-threaded worker processes
and give its address. Without ``dask`` installed (``pip install 'mecanum[sweep]'``) the
local default runs on a plain thread pool (same results); only ``scheduler`` needs
the extra.

**Exactly the serial results.** Every row is one :func:`mecanum.sim.simulate` of the row's
scenario (seeded), wherever it runs; only its log is not kept. Rows whose scenarios are
identical (see :func:`row_key`) run once.

**Resume.** Each finished row is saved at once as one small TOML file in the ``checkpoints``
directory (for the command: :func:`checkpoint_dir`, a hidden directory beside ``--out``),
named by its :func:`row_key`: a hash of the row's built scenario (its name left out) and of
the code and library versions that ran it. ``resume`` takes finished rows (the checkpoints
and a previously published ``sweep.parquet``, :func:`finished_rows`); a row whose key is
among them is not run again. The command removes the checkpoints once the sweep is published.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import logging
import os
import shutil
import threading
import tomllib
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from . import _checks
from .errors import MecanumError, MecanumWarning, SimulationDiverged
from .progress import Reporter, as_reporter, compiling_notice

EXTRA = "pip install 'mecanum[sweep]'"
"""What installs the sweep's optional dependencies (dask.distributed, pyarrow)."""
PARQUET_NAME = "sweep.parquet"
CSV_NAME = "sweep.csv"
TABLE_NAMES = (PARQUET_NAME, CSV_NAME)
WHEELS = ("fl", "fr", "rl", "rr")
"""Column suffixes of kappa (per wheel: front left, front right, rear left, rear right)."""
_META_KEY = b"mecanum.sweep"
_CONNECT_TIMEOUT_S = 10.0

Axes = Sequence[tuple[str, Sequence[Any]]] | Mapping[str, Sequence[Any]]

MAX_ROWS = _checks.MAX_RUNS
"""Most rows of one sweep (the product of the axes' lengths): a grid beyond it is refused
before anything is built."""


@dataclass(frozen=True)
class SweepRow:
    """One run of a sweep: where it sits in the grid, its scenario and what it gave."""

    index: int
    """Position in the grid (row-major over the axes, as :func:`mecanum.batch.sweep_data`)."""
    name: str
    """The row's scenario name: ``<base name>-<index>``."""
    values: dict[str, Any]
    """The axis values of the row, by key (``"vision.seed": 3``)."""
    metrics: dict[str, float]
    """Every metric of the run (:attr:`mecanum.sim.SimResult.metrics`)."""
    kappa: tuple[float, ...]
    """The final effective-radius factors, per wheel (FL, FR, RL, RR)."""
    counters: dict[str, int]
    """The estimator's counters (:attr:`mecanum.sim.SimResult.counters`)."""
    scenario: dict[str, Any]
    """The row's scenario data (what :func:`mecanum.scenario.from_dict` built it from)."""
    key: str
    """:func:`row_key` of the row's scenario: rows with equal keys give equal results."""


# --------------------------------------------------------------------------- axes


def check_axes(axes: Axes) -> list[tuple[str, list[Any]]]:
    """The axes as lists; a :class:`MecanumError` naming the ``--set`` axis for a key that is
    not ``section.field``, a key given twice, or an axis without values (an empty range)."""
    out: list[tuple[str, list[Any]]] = []
    seen: set[str] = set()
    items = axes.items() if isinstance(axes, Mapping) else axes
    rows = 1
    for item in items:
        if not (isinstance(item, tuple | list) and len(item) == 2):
            raise MecanumError(
                f"axes: expected (section.key, values) pairs, got {_checks.show(item)}"
            )
        key, values = item
        if not isinstance(key, str) or "." not in key or key.startswith(".") or key.endswith("."):
            raise MecanumError(f"--set {key!r}: expected section.key")
        if key in seen:
            raise MecanumError(f"--set {key}: given twice (one --set per key)")
        seen.add(key)
        vals = _checks.axis_values(f"--set {key}", values)
        if not vals:
            raise MecanumError(f"--set {key}: no values (an empty range or list)")
        rows *= len(vals)
        if rows > MAX_ROWS:
            raise MecanumError(
                f"--set {key}: the grid would have {rows:,} rows or more (at most {MAX_ROWS:,})"
            )
        out.append((key, vals))
    return out


def cells(data: Mapping[str, Any], axes: Axes) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """``(values by key, scenario data)`` of every row, in grid order (see
    :func:`mecanum.batch.sweep_data`), after :func:`check_axes`."""
    from .batch import sweep_data

    return sweep_data(data, check_axes(axes))


def build(
    row_cells: Sequence[tuple[Mapping[str, Any], Mapping[str, Any]]], source: str
) -> list[Any]:
    """The :class:`~mecanum.scenario.Scenario` of every cell; every problem of every cell
    in one :class:`~mecanum.scenario.ScenarioError`, one line per distinct problem:
    ``<source>: <problem>`` when every row has it, else ``<source> {values}: <problem>``
    for up to :data:`SHOWN_ROWS` rows (``(and N more rows)`` after them)."""
    from .scenario import ScenarioError, from_dict

    where: dict[str, list[str]] = {}
    scenarios = []
    for values, d in row_cells:
        label = f" {dict(values)}" if values else ""  # a sweep without axes: the file alone
        try:
            scenarios.append(from_dict(d, f"{source}{label}"))
        except ScenarioError as exc:
            for line in exc.problems:
                where.setdefault(line, []).append(label)
    if where:
        lines = []
        for problem, labels in sorted(where.items()):
            if len(labels) == len(row_cells) and len(labels) > 1:
                lines.append(f"{source}: {problem} (every row)")
                continue
            lines += [f"{source}{label}: {problem}" for label in labels[:SHOWN_ROWS]]
            if len(labels) > SHOWN_ROWS:
                lines[-1] += f" (and {len(labels) - SHOWN_ROWS} more rows)"
        raise ScenarioError(lines)
    return scenarios


SHOWN_ROWS = 3
"""Rows named per problem when a scenario problem is in some rows of a sweep, not all."""


# --------------------------------------------------------------------------- identity


def _feed(h: Any, obj: Any) -> None:
    """Feed a canonical, exact encoding of ``obj`` into the hash ``h`` (dataclasses field by
    field, arrays by their bytes, floats by their hex form)."""
    if obj is None:
        h.update(b"N;")
    elif isinstance(obj, (bool, np.bool_)):
        h.update(b"B1;" if obj else b"B0;")
    elif isinstance(obj, (int, np.integer)):
        h.update(b"I%d;" % int(obj))
    elif isinstance(obj, (float, np.floating)):
        h.update(b"F" + float(obj).hex().encode() + b";")
    elif isinstance(obj, str):
        b = obj.encode("utf-8", "surrogatepass")
        h.update(b"S%d:" % len(b) + b)
    elif isinstance(obj, Enum):
        h.update(f"E{type(obj).__qualname__}.{obj.name};".encode())
    elif isinstance(obj, np.ndarray):
        h.update(f"A{obj.dtype.descr!r}{obj.shape!r}:".encode())
        if obj.dtype.hasobject:
            _feed(h, obj.tolist())
        else:
            h.update(np.ascontiguousarray(obj).tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        _feed_fields(h, obj, {})
    elif isinstance(obj, Mapping):
        h.update(b"M%d{" % len(obj))
        for k in sorted(obj, key=repr):
            _feed(h, k)
            _feed(h, obj[k])
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"L%d[" % len(obj))
        for v in obj:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(obj, (set, frozenset)):
        _feed(h, sorted(obj, key=repr))
    elif callable(obj) and hasattr(obj, "__qualname__"):
        h.update(f"C{getattr(obj, '__module__', '')}.{obj.__qualname__};".encode())
    elif hasattr(obj, "__dict__"):
        h.update(f"O{type(obj).__qualname__}".encode())
        _feed(h, vars(obj))
    else:
        h.update(f"R{obj!r};".encode())


def _feed_fields(h: Any, obj: Any, overrides: Mapping[str, Any]) -> None:
    h.update(f"D{type(obj).__module__}.{type(obj).__qualname__}(".encode())
    for f in dataclasses.fields(obj):
        h.update(f.name.encode() + b"=")
        _feed(h, overrides[f.name] if f.name in overrides else getattr(obj, f.name))
    h.update(b")")


@functools.lru_cache(maxsize=1)
def code_identity() -> str:
    """Hash of what computes a run: every source file of the package and the versions of
    Python and of the libraries a run goes through. A result saved under another identity
    is never reused."""
    import platform
    from importlib import metadata

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(platform.python_version().encode())
    for dist in ("numpy", "numba", "llvmlite", "scipy", "control", "robotpy-wpimath", "mujoco"):
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            version = "-"
        h.update(f"{dist}={version};".encode())
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def row_key(scenario: Any) -> str:
    """The identity of a run: a hash of the built :class:`~mecanum.scenario.Scenario` (every
    field but its name, exactly: arrays by their bytes, floats bit for bit) and of
    :func:`code_identity`. Two rows with the same key give the same results."""
    h = hashlib.sha256(code_identity().encode())
    _feed_fields(h, scenario, {"name": ""})
    return h.hexdigest()[:40]


def effective_overrides(scenario: Any) -> dict[str, Any]:
    """The scenario's parameters as its estimator runs them, where they differ from the
    sections as written: a section the estimator does not read (``[rectification]`` for a
    non-rectifier, ``[kalman]`` and ``[wpilib]`` for all but their own estimator) at its
    defaults; a rectifier's ``[rectification]`` with the preset's switches applied
    (:meth:`~mecanum.scenario.Scenario.effective_rectification`) and, without symptomatic
    rectification, the default low-pass time constant (the kernel reads it only then); the
    seed of a section that draws nothing at random (:data:`_SEED_DRAWS`) as 0. The name is
    left out."""
    from .estimation import registry
    from .params import RectificationParams

    spec = registry.spec(scenario.estimator)
    out: dict[str, Any] = {"name": ""}
    if spec.family is registry.Family.RECTIFIER:
        rect = scenario.effective_rectification()
        if not rect.symptomatic:
            default = RectificationParams().lowpass_time_constant
            rect = dataclasses.replace(rect, lowpass_time_constant=default)
        out["rectification"] = rect
    else:
        out["rectification"] = RectificationParams()
    for section in ("kalman", "wpilib"):
        if spec.params_section != section:
            out[section] = type(getattr(scenario, section))()
    for section, draws in _SEED_DRAWS.items():
        params = getattr(scenario, section)
        if not draws(params):  # nothing is drawn at random: the seed changes nothing
            out[section] = dataclasses.replace(out.get(section, params), seed=0)
    return out


_SEED_DRAWS: dict[str, Callable[[Any], bool]] = {
    "vision": lambda v: (
        v.enabled and (v.noise_xy > 0 or v.noise_heading > 0 or v.dropout > 0 or v.outliers > 0)
    ),
    "encoder": lambda e: e.noise_rad > 0,
    "faults": lambda f: (
        f.glitch_rate > 0
        or f.rate_noise > 0
        or f.fix_latency_jitter > 0
        or f.stale_fraction > 0
        or f.future_fraction > 0
        or f.burst_length > 1.0
    ),
}
"""Whether a section's seed draws anything: the vision fixes' noise, dropouts and outliers
(``sensors.plan_fixes``), the encoders' angle noise, the faults' glitches, rate noise and fix
timing. A seed that draws nothing is compared as 0."""


def _effective_digest(scenario: Any) -> bytes:
    h = hashlib.sha256()
    _feed_fields(h, scenario, effective_overrides(scenario))
    return h.digest()


def idle_axes(axes: Axes, scenarios: Sequence[Any]) -> list[tuple[str, str]]:
    """``(key, why)`` of every axis with more than one value along which the scenarios, as
    their estimators run them (:func:`effective_overrides`), never change: for every
    combination of the other axes, all its values build the same effective scenario."""
    axes = [(k, list(v)) for k, v in axes]
    if not scenarios:
        return []
    digests = [_effective_digest(sc) for sc in scenarios]
    grid = list(itertools.product(*(range(len(v)) for _, v in axes)))
    idle = []
    for a, (key, values) in enumerate(axes):
        if len(values) < 2:
            continue
        groups: dict[tuple[int, ...], bytes] = {}
        changes = False
        for pos, digest in zip(grid, digests, strict=True):
            other = pos[:a] + pos[a + 1 :]
            if groups.setdefault(other, digest) != digest:
                changes = True
                break
        if not changes:
            idle.append((key, _why_idle(key, values, scenarios)))
    return idle


def _why_idle(key: str, values: Sequence[Any], scenarios: Sequence[Any]) -> str:
    from .estimation import registry

    def digest(v: Any) -> bytes:
        h = hashlib.sha256()
        _feed(h, v)
        return h.digest()

    if len({digest(v) for v in values}) == 1:
        return "its values are all the same"
    section, field = key.split(".", 1)
    ests = sorted({sc.estimator for sc in scenarios})
    names = ", ".join(ests)
    specs = [registry.spec(e) for e in ests]
    if section == "rectification":
        if all(s.family is not registry.Family.RECTIFIER for s in specs):
            return f"the {names} estimator does not use [rectification]"
        if field in ("symptomatic", "preventive") and all(s.rectification for s in specs):
            return f"the {names} estimator sets {field} itself"
        if field == "lowpass_time_constant":
            return f"the {names} estimator runs without symptomatic rectification"
    if section in ("kalman", "wpilib") and all(s.params_section != section for s in specs):
        return f"the {names} estimator does not use [{section}]"
    if field == "seed" and section in _SEED_DRAWS:
        what = {
            "vision": "the fixes have no noise, dropouts or outliers",
            "encoder": "the encoders have no noise",
            "faults": "no fault draws anything at random",
        }[section]
        return f"{what}, so the seed draws nothing"
    return "every value builds the same scenario"


def warn_idle_axes(axes: Axes, scenarios: Sequence[Any]) -> list[str]:
    """One :class:`~mecanum.errors.MecanumWarning` per axis of :func:`idle_axes`; returns
    their keys."""
    found = idle_axes(axes, scenarios)
    for key, why in found:
        warnings.warn(
            MecanumWarning(f"--set {key}: changes nothing ({why}); its rows are identical runs"),
            stacklevel=3,
        )
    return [k for k, _ in found]


# --------------------------------------------------------------------------- running


def _discard(rows: np.ndarray) -> None:
    """The log sink of a sweep's runs: the rows are not kept."""


def run_one(scenario: Any) -> tuple[dict[str, float], tuple[float, ...], dict[str, int]]:
    """``(metrics, kappa, counters)`` of :func:`mecanum.sim.simulate` of ``scenario`` (the
    log is streamed away, not kept): the task a worker runs."""
    from . import sim

    res = sim.simulate(scenario, log_sink=_discard)
    kappa = tuple(float(k) for k in np.asarray(res.kappa, dtype=float).ravel())
    counters = {str(k): int(v) for k, v in res.counters.items()}
    return dict(res.metrics), kappa, counters


Outcome = tuple[dict[str, float], tuple[float, ...], dict[str, int]]


class _Failed(NamedTuple):
    """A row's failure as a value: the :class:`MecanumError` of its run (a diverged run, say;
    :func:`_run_row` returns it: raised in a dask worker, each would be logged there as a task
    failure with its traceback), or whatever else its task raised."""

    error: BaseException


def _run_row(scenario: Any) -> Outcome | _Failed:
    """:func:`run_one`, its :class:`MecanumError` returned (raised by
    :func:`_raise_failures` once every other row has ended)."""
    try:
        return run_one(scenario)
    except MecanumError as exc:
        return _Failed(exc)


Done = Callable[[str, Outcome], None]


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported here."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _local_workers(workers: int | None) -> int:
    w = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(w, bool) or not isinstance(w, int) or w < 1:
        raise MecanumError(f"--workers: expected an integer >= 1, got {workers!r}")
    return w


def check_backend(scheduler: str | None, workers: int | None) -> None:
    """Refuse, before anything runs, ``workers`` together with ``scheduler`` (a cluster has
    its own workers), a ``workers`` below 1, and ``scheduler`` without dask installed."""
    if scheduler is not None and workers is not None:
        raise MecanumError(
            "--workers: sets the threads of the local cluster; with --scheduler the "
            "cluster's own workers run the sweep"
        )
    if scheduler is None:
        _local_workers(workers)
    elif not dask_available():
        raise MecanumError(f"--scheduler needs dask.distributed: {EXTRA}")


Execute = Callable[[Sequence[tuple[str, Any]], Done], None]


@contextmanager
def backend(scheduler: str | None, workers: int | None) -> Iterator[Execute]:
    """Where the rows run, opened (a cluster connected or started) before the first one:
    yields ``execute(jobs, done)``, which runs ``(key, scenario)`` jobs and calls
    ``done(key, (metrics, kappa, counters))`` in this thread as each one ends."""
    check_backend(scheduler, workers)
    if not dask_available():
        w = _local_workers(workers)
        yield lambda jobs, done: _execute_threads(jobs, w, done)
        return
    from distributed import Client, LocalCluster

    with ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=1,
                    threads_per_worker=_local_workers(workers),
                    processes=False,
                    dashboard_address=None,
                    # no dashboard, and the scheduler's HTTP routes on a free port: on the
                    # default 8787 a second sweep at the same time (two test workers) got
                    # "Port 8787 is already in use" and a warning
                    scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},
                    silence_logs=logging.ERROR,
                )
            )
            client = stack.enter_context(Client(cluster, set_as_default=False))
        else:
            try:
                client = Client(scheduler, timeout=_CONNECT_TIMEOUT_S, set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                why = str(exc)[:160] or type(exc).__name__
                raise MecanumError(f"--scheduler {scheduler}: cannot connect ({why})") from exc
            stack.enter_context(client)
        try:
            yield lambda jobs, done: _execute_dask(client, scheduler, jobs, done)
        except BaseException as exc:
            if isinstance(exc, Exception):
                raise
            # Ctrl-C or SIGTERM: closing waits for the rows running in the local cluster's
            # threads (a compile can take a minute); close in the background instead
            closing = stack.pop_all()
            threading.Thread(target=closing.close, name="mecanum-close", daemon=True).start()
            raise


TASK_RETRIES = 0
"""dask's ``retries=`` for a row's task: how often a task that raised runs again. Never: a
run is seeded and deterministic, so it would raise again. A worker lost while it holds a row is
not counted here: the scheduler runs the row again on another worker, up to its
``distributed.scheduler.allowed-failures`` (dask's default 3) lost workers per row, and then
fails the row (see :func:`_execute_dask`)."""


def _named(exc: BaseException, name: str) -> BaseException:
    """A row's exception naming the row: a divergence as a :class:`SimulationDiverged` with
    ``run=name``, another :class:`MecanumError` with every line prefixed ``<name>: ``, any
    other exception itself (its traceback kept) with a note naming the row."""
    if isinstance(exc, SimulationDiverged):
        out: BaseException = SimulationDiverged(exc.t, exc.what, exc.t_max, run=name)
    elif isinstance(exc, MecanumError):
        lines = str(exc).splitlines() or [type(exc).__name__]
        out = MecanumError("\n".join(f"{name}: {ln}" for ln in lines))
    else:
        exc.add_note(f"(raised by the run of sweep row {name})")
        return exc
    out.__cause__ = exc
    return out


def _summary(exc: BaseException, name: str) -> list[str]:
    """The lines that report a failed row (its :func:`_named` exception) among others."""
    if isinstance(exc, MecanumError):
        return str(exc).splitlines()
    first = (str(exc).splitlines() or [""])[0][:160]
    return [f"{name}: {type(exc).__name__}" + (f": {first}" if first else "")]


def _raise_failures(failed: Sequence[tuple[int, str, BaseException]]) -> None:
    """Raise the failures of a sweep's rows, ``(job position, row name, named exception)``,
    once every other row has ended (and was saved): nothing when there are none. The first
    failed row in grid order decides the exception, so the exit code: a
    :class:`SimulationDiverged` (3), another :class:`MecanumError` (2, one line per line of
    each failed row) or any other exception (raised as it is, with its traceback). The
    other failed rows are named in its message (for an exception that is not a
    :class:`MecanumError`: in a note), up to :data:`SHOWN_ROWS` of them, then
    ``(and N more failed rows)``."""

    def rows(n: int) -> str:
        return f"{n} more failed row" + ("s" if n > 1 else "")

    if not failed:
        return
    ordered = sorted(failed, key=lambda f: f[0])
    _, _, first = ordered[0]
    rest = ordered[1:]
    if not rest:
        raise first
    others = [ln for _, name, exc in rest[:SHOWN_ROWS] for ln in _summary(exc, name)]
    more = f" (and {rows(len(rest) - SHOWN_ROWS)})" if len(rest) > SHOWN_ROWS else ""
    if isinstance(first, SimulationDiverged):  # one line: the command prints it as one
        first.args = (f"{first}; {rows(len(rest))}: " + "; ".join(others) + more,)
        raise first
    if isinstance(first, MecanumError):
        lines = [*str(first).splitlines(), *others]
        lines[-1] += more
        raise MecanumError("\n".join(lines)) from first
    first.add_note(f"{rows(len(rest))} of the sweep: " + "; ".join(others) + more)
    raise first


def _execute_threads(jobs: Sequence[tuple[str, Any]], workers: int, done: Done) -> None:
    """Run the jobs on a thread pool; the failures as :func:`_execute_dask`'s."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mecanum-sweep")
    failed: list[tuple[int, str, BaseException]] = []
    try:
        futures = {pool.submit(_run_row, sc): (i, key, sc) for i, (key, sc) in enumerate(jobs)}
        for f in as_completed(futures):
            i, key, sc = futures[f]
            exc = f.exception()
            out = _Failed(exc) if exc is not None else f.result()
            if isinstance(out, _Failed):
                failed.append((i, sc.name, _named(out.error, sc.name)))
            else:
                done(key, out)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    _raise_failures(failed)


def _dask_outcome(future: Any, where: str, name: str) -> Outcome | _Failed:
    """A finished dask future's outcome, or the row's failure (:class:`_Failed`); raises a
    :class:`MecanumError` for what is not the row's: the client lost the scheduler (the
    future was cancelled, or its result could not be fetched), or a worker cannot import
    mecanum (every row would fail so)."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    try:
        return future.result()
    except CancelledError as exc:
        reason = getattr(exc, "reason", None)
        if reason in (None, "scheduler-connection-lost"):
            why = "lost the connection to the scheduler"
        else:
            why = f"the task of {name} was cancelled ({reason})"
        raise MecanumError(f"{where}: {why}; the rows not finished did not run") from exc
    except Exception as exc:
        if future.status != "error":  # the task did not fail: its result could not be fetched
            detail = str(exc)[:160] or type(exc).__name__
            raise MecanumError(
                f"{where}: lost the connection to the scheduler ({detail}); the rows not "
                "finished did not run"
            ) from exc
        if isinstance(exc, KilledWorker):
            allowed = getattr(exc, "allowed_failures", None)
            if allowed is None:
                lost, limit = "its workers", "more often than the scheduler's allowed-failures"
            else:
                lost = "a worker" if allowed == 0 else f"{allowed + 1} workers"
                limit = f"the scheduler's distributed.scheduler.allowed-failures is {allowed}"
            return _Failed(
                MecanumError(
                    f"{lost} died while running it ({limit}): does the run crash its worker "
                    "or run out of memory?"
                )
            )
        if isinstance(exc, ImportError):
            raise MecanumError(
                f"a worker of {where} cannot import {getattr(exc, 'name', None) or exc}: "
                "every worker needs the same mecanum installation"
            ) from exc
        return _Failed(exc)


def _execute_dask(
    client: Any, scheduler: str | None, jobs: Sequence[tuple[str, Any]], done: Done
) -> None:
    """Run the jobs on ``client``'s cluster, ``done`` called in this thread for each finished
    row as its result arrives.

    Faults: a worker lost (dead, or its connection) while it runs or holds rows costs
    nothing: the scheduler runs them again elsewhere (up to ``allowed-failures`` lost workers
    per row; then the row fails with its count) and the client fetches each row once. A row
    whose run fails (its :class:`MecanumError`, or any exception its task raised; it is not
    run again, :data:`TASK_RETRIES`) fails alone: every other row still runs to its end and
    is handed to ``done``, then :func:`_raise_failures` raises. A lost connection to the
    scheduler (its restart, say) ends the sweep at once with a :class:`MecanumError`: the
    rows handed to ``done`` before are kept, the others did not run. Ctrl-C cancels every
    task and re-raises."""
    from distributed import as_completed

    where = f"--scheduler {scheduler}" if scheduler else "the local cluster"
    tag = uuid.uuid4().hex[:8]
    futures = {
        client.submit(
            _run_row,
            sc,
            key=f"mecanum-row-{key[:16]}-{tag}",
            pure=False,
            retries=TASK_RETRIES,
        ): (i, key, sc)
        for i, (key, sc) in enumerate(jobs)
    }
    failed: list[tuple[int, str, BaseException]] = []
    try:
        for f in as_completed(list(futures), loop=client.loop):
            i, key, sc = futures[f]
            out = _dask_outcome(f, where, sc.name)
            if isinstance(out, _Failed):
                failed.append((i, sc.name, _named(out.error, sc.name)))
            else:
                done(key, out)
    except BaseException:
        if client.status == "running":  # else the client has dropped the futures itself
            client.cancel(list(futures))
        raise
    _raise_failures(failed)


def _as_finished(resume: Any) -> dict[str, SweepRow]:
    if resume is None or resume is False:
        return {}
    if isinstance(resume, (str, os.PathLike)):
        resume = finished_rows(resume)
    if isinstance(resume, Mapping):
        resume = resume.values()
    if isinstance(resume, bool) or not isinstance(resume, Iterable):
        raise MecanumError(
            "resume: expected an output directory or finished SweepRows, got "
            f"{_checks.show(resume)}"
        )
    return {r.key: r for r in _check_rows("resume", resume)}


def _check_rows(where: str, rows: Any) -> list[SweepRow]:
    """``rows`` as a list of :class:`SweepRow`, or a MecanumError naming ``where``."""
    if isinstance(rows, str | bytes | Mapping) or not isinstance(rows, Iterable):
        raise MecanumError(f"{where}: expected a list of SweepRow, got {_checks.show(rows)}")
    rows = list(rows)
    for i, r in enumerate(rows):
        if not isinstance(r, SweepRow):
            raise MecanumError(f"{where}[{i}]: expected a SweepRow, got {_checks.show(r, 60)}")
    return rows


def run_cells(
    row_cells: Sequence[tuple[Mapping[str, Any], Mapping[str, Any]]],
    *,
    source: str,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
    resume: Any = None,
    checkpoints: str | os.PathLike[str] | None = None,
    scenarios: Sequence[Any] | None = None,
    label: str = "sweep",
) -> list[SweepRow]:
    """Run given ``(values, scenario data)`` cells (any list, not only a grid; see
    :func:`run_sweep` for the arguments). ``scenarios``: the cells' built scenarios, if
    already built (else :func:`build` builds them, raising every problem at once);
    ``label``: the progress bar's."""
    row_cells = [(dict(v), dict(d)) for v, d in row_cells]
    if scenarios is None:
        scenarios = build(row_cells, source)
    keys = [row_key(sc) for sc in scenarios]
    finished = _as_finished(resume)
    wanted = set(keys)
    outcomes: dict[str, Outcome] = {
        k: (dict(r.metrics), tuple(r.kappa), dict(r.counters))
        for k, r in finished.items()
        if k in wanted
    }
    jobs: dict[str, Any] = {}
    for k, sc in zip(keys, scenarios, strict=True):
        if k not in outcomes and k not in jobs:
            jobs[k] = sc
    rep = as_reporter(progress)
    if outcomes:
        reused = sum(k in outcomes for k in keys)
        rep.say(f"resume: {reused} of {len(keys)} rows finished before, {len(jobs)} to run")
    ckpt = Path(checkpoints) if checkpoints is not None else None
    by_key = {k: i for i, k in reversed(list(enumerate(keys)))}

    def row(i: int, outcome: Outcome) -> SweepRow:
        values, data = row_cells[i]
        metrics, kappa, counters = outcome
        return SweepRow(
            index=i,
            name=str(data.get("name", scenarios[i].name)),
            values=dict(values),
            metrics=dict(metrics),
            kappa=tuple(kappa),
            counters=dict(counters),
            scenario=data,
            key=keys[i],
        )

    if jobs:
        with backend(scheduler, workers) as execute:
            if scheduler is None:
                compiling_notice(rep)
            with rep.bar(len(jobs), label) as bar:

                def done(key: str, outcome: Outcome) -> None:
                    outcomes[key] = outcome
                    r = row(by_key[key], outcome)
                    if ckpt is not None:
                        save_checkpoint(r, ckpt)
                    bar.step(note=r.name)

                execute(list(jobs.items()), done)
    return [row(i, outcomes[k]) for i, k in enumerate(keys)]


def run_sweep(
    data: Mapping[str, Any],
    axes: Axes,
    *,
    source: str,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
    resume: Any = None,
    checkpoints: str | os.PathLike[str] | None = None,
) -> list[SweepRow]:
    """Run ``data`` (scenario data, as :func:`mecanum.scenario.read` gives it) for every
    combination of ``axes`` (``[(key, values)]``, as :func:`mecanum.batch.parse_axis`, or a
    mapping ``{key: values}``; numpy values are taken as the Python numbers they hold; at
    most :data:`MAX_ROWS` rows); one :class:`SweepRow` per combination, in grid order.

    Before anything runs: the axes are checked (:func:`check_axes`: an empty range is
    refused), every row is built and validated (all problems of all rows in one
    :class:`~mecanum.scenario.ScenarioError`, one line per distinct problem, see
    :func:`build`), and an
    axis that changes nothing gets a :class:`~mecanum.errors.MecanumWarning`
    (:func:`warn_idle_axes`).

    ``scheduler``: the address of a ``dask.distributed`` scheduler to run on; None: a local
    cluster of ``workers`` threads (default: the machine's cores; see the module docstring).
    ``progress``: a :class:`~mecanum.progress.Reporter`, a callable(str) or None (quiet);
    a bar over the runs. ``resume``: finished rows to reuse (an iterable of
    :class:`SweepRow`, or an output directory: its :func:`finished_rows`); a row whose
    :func:`row_key` is among theirs is not run again. ``checkpoints``: a directory where each
    row is saved as it finishes (:func:`save_checkpoint`; created when the first one
    finishes), None: not saved.
    """
    if not isinstance(data, Mapping):
        raise MecanumError(
            "data: expected scenario data (a mapping, as mecanum.scenario.read gives), got "
            f"{_checks.show(data, 60)}"
        )
    axes = check_axes(axes)
    check_backend(scheduler, workers)
    row_cells = cells(data, axes)
    scenarios = build(row_cells, source)
    warn_idle_axes(axes, scenarios)
    return run_cells(
        row_cells,
        source=source,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        resume=resume,
        checkpoints=checkpoints,
        scenarios=scenarios,
    )


# --------------------------------------------------------------------------- checkpoints


def checkpoint_dir(out: str | os.PathLike[str]) -> Path:
    """Where a sweep into ``out`` saves its finished rows: ``.<name>.sweep-resume`` beside
    ``out`` (outside it, because ``out`` is published whole by one rename)."""
    o = Path(os.path.abspath(os.fspath(out)))
    return o.parent / f".{o.name}.sweep-resume"


def _row_toml(r: SweepRow) -> str:
    from .scenario import dumps

    return dumps(
        {
            "key": r.key,
            "index": r.index,
            "name": r.name,
            "kappa": list(r.kappa),
            "metrics": r.metrics,
            "counters": r.counters,
            "values": r.values,
            "scenario": r.scenario,
        }
    )


def save_checkpoint(r: SweepRow, directory: str | os.PathLike[str]) -> Path:
    """Save one finished row as ``<key>.toml`` in ``directory`` (created if needed), written
    atomically: an interrupted sweep leaves whole files only."""
    from .output import atomic_write_text

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(d / f"{r.key}.toml", _row_toml(r))


def _row_from_mapping(m: Mapping[str, Any]) -> SweepRow:
    kappa = tuple(float(k) for k in m["kappa"])
    metrics = dict(m["metrics"])
    counters = {str(k): int(v) for k, v in m["counters"].items()}
    if not all(isinstance(v, (int, float)) for v in metrics.values()):
        raise ValueError("metrics: expected numbers")
    return SweepRow(
        index=int(m["index"]),
        name=str(m["name"]),
        values=dict(m["values"]),
        metrics=metrics,
        kappa=kappa,
        counters=counters,
        scenario=dict(m["scenario"]),
        key=str(m["key"]),
    )


def read_checkpoints(directory: str | os.PathLike[str]) -> list[SweepRow]:
    """The rows saved in a checkpoint directory (a file that cannot be read as one, or
    whose name is not its key, is ignored: that row runs again)."""
    d = Path(directory)
    rows = []
    for p in sorted(d.glob("*.toml")) if d.is_dir() else []:
        try:
            r = _row_from_mapping(tomllib.loads(p.read_text(encoding="utf-8")))
        except (OSError, ValueError, KeyError, TypeError, AttributeError, tomllib.TOMLDecodeError):
            continue
        if r.key == p.stem:
            rows.append(r)
    return rows


def finished_rows(out: str | os.PathLike[str]) -> list[SweepRow]:
    """Every row a sweep into ``out`` can reuse: its checkpoints (:func:`checkpoint_dir`) and
    the rows of a published ``out/sweep.parquet`` (when pyarrow is installed)."""
    rows = read_checkpoints(checkpoint_dir(out))
    table = Path(out) / PARQUET_NAME
    if table.is_file():
        try:
            rows += read_table(table)
        except ImportError:
            pass
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise MecanumError(f"--resume: {table}: not a sweep table ({str(exc)[:120]})") from exc
    return rows


def clear_checkpoints(out: str | os.PathLike[str]) -> None:
    """Remove the checkpoints of a sweep into ``out`` (after it was published)."""
    shutil.rmtree(checkpoint_dir(out), ignore_errors=True)


# --------------------------------------------------------------------------- tables


def _axis_kind(values: Sequence[Any]) -> str:
    """How an axis column holds its values: ``bool``, ``int``, ``float``, ``str`` (one
    scalar type; ints among floats as floats) or ``toml`` (the TOML literal of each; also
    integers beyond 64 bits, which a Parquet column cannot hold: a seed may be any size)."""
    types = {type(v) for v in values}
    if types == {bool}:
        return "bool"
    wide = any(type(v) is int and not -(2**63) <= v < 2**63 for v in values)
    if types == {int} and not wide:
        return "int"
    if types and types <= {int, float} and not wide:
        return "float"
    if types == {str}:
        return "str"
    return "toml"


def _inline(value: Any) -> str:
    from .scenario import _toml_value

    return _toml_value(value)


def _axis_value(kind: str, value: Any) -> Any:
    if kind == "toml":
        return _inline(value)
    if kind == "float":
        return float(value)
    return value


def _columns(rows: Sequence[SweepRow], keys: Sequence[str]) -> tuple[dict[str, Any], dict]:
    """The table's columns (name -> list of cells) and the metadata that reads them back."""
    metric_names: list[str] = []
    counter_names: list[str] = []
    for r in rows:
        metric_names += [m for m in r.metrics if m not in metric_names]
        counter_names += [c for c in r.counters if c not in counter_names]
    n_kappa = max((len(r.kappa) for r in rows), default=len(WHEELS))
    kappa_names = [
        f"kappa_{WHEELS[i]}" if n_kappa == len(WHEELS) else f"kappa_{i}" for i in range(n_kappa)
    ]
    kinds = {k: _axis_kind([r.values.get(k) for r in rows]) for k in keys}
    from .scenario import dumps

    cols: dict[str, list[Any]] = {
        "index": [r.index for r in rows],
        "scenario": [r.name for r in rows],
        "estimator": [_estimator(r.scenario) for r in rows],
    }
    for k in keys:
        cols[k] = [_axis_value(kinds[k], r.values.get(k)) for r in rows]
    for m in metric_names:
        cols[m] = [r.metrics.get(m) for r in rows]
    for i, name in enumerate(kappa_names):
        cols[name] = [r.kappa[i] if i < len(r.kappa) else None for r in rows]
    for c in counter_names:
        cols[f"counters.{c}"] = [r.counters.get(c) for r in rows]
    cols["row_key"] = [r.key for r in rows]
    cols["scenario_toml"] = [dumps(r.scenario) for r in rows]
    meta = {
        "version": 1,
        "axes": {k: kinds[k] for k in keys},
        "metrics": metric_names,
        "kappa": kappa_names,
        "counters": counter_names,
    }
    return cols, meta


def _estimator(data: Mapping[str, Any]) -> str:
    from .estimation import registry

    table = data.get("estimator")
    kind = table.get("kind") if isinstance(table, Mapping) else None
    return str(kind) if kind is not None else registry.DEFAULT


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def tables_csv(rows: Sequence[SweepRow], axes: Axes | Sequence[str]) -> str:
    """``sweep.csv``: one row per run (columns as :func:`write_tables`); floats exactly
    (``repr``), booleans ``true``/``false``, a missing counter empty."""
    cols, _ = _columns(rows, _keys(axes))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    for i in range(len(rows)):
        w.writerow([_csv_cell(c[i]) for c in cols.values()])
    return buf.getvalue()


def _keys(axes: Axes | Sequence[str]) -> list[str]:
    if isinstance(axes, str | bytes) or not isinstance(axes, Iterable):
        raise MecanumError(
            f"axes: expected a list of axes or of their keys, got {_checks.show(axes)}"
        )
    if isinstance(axes, Mapping):
        return [str(k) for k in axes]
    return [a if isinstance(a, str) else a[0] for a in axes]


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError(f"sweep.parquet needs pyarrow: {EXTRA}") from exc
    return pa, pq


def write_tables(
    rows: Sequence[SweepRow], axes: Axes | Sequence[str], directory: str | os.PathLike[str]
) -> dict[str, Path]:
    """Write ``sweep.parquet`` and ``sweep.csv`` into ``directory`` (a directory being built:
    see :func:`mecanum.output.building`); returns the paths by file name.

    One row per run, in grid order: ``index``, ``scenario`` (the row's name), ``estimator``,
    one column per axis (its value; a list or a mix of types as its TOML literal), every
    metric, ``kappa_fl`` ... ``kappa_rr``, ``counters.<name>`` for every counter,
    ``row_key`` (:func:`row_key`) and ``scenario_toml`` (the row's whole scenario as TOML:
    ``mecanum simulate`` runs it as it is). Without pyarrow only ``sweep.csv`` is written,
    with a :class:`~mecanum.errors.MecanumWarning` naming the extra."""
    rows = _check_rows("rows", rows)
    keys = _keys(axes)
    for k in keys:
        missing = [r.name for r in rows if k not in r.values]
        if missing:
            raise MecanumError(f"axes: {k!r} is no axis of the rows (not in {missing[0]})")
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise MecanumError(f"directory: {d} is a file, expected a directory")
    d.mkdir(parents=True, exist_ok=True)
    paths = {}
    try:
        pa, pq = _pyarrow()
    except ImportError as exc:
        warnings.warn(MecanumWarning(f"{PARQUET_NAME} not written: {exc}"), stacklevel=2)
    else:
        cols, meta = _columns(rows, keys)
        table = pa.table({name: pa.array(c) for name, c in cols.items()})
        table = table.replace_schema_metadata({_META_KEY: json.dumps(meta).encode()})
        pq.write_table(table, d / PARQUET_NAME)
        paths[PARQUET_NAME] = d / PARQUET_NAME
    from .output import write_text

    write_text(d / CSV_NAME, tables_csv(rows, keys))
    paths[CSV_NAME] = d / CSV_NAME
    return dict(sorted(paths.items(), key=lambda kv: TABLE_NAMES.index(kv[0])))


def read_table(path: str | os.PathLike[str]) -> list[SweepRow]:
    """The rows of a ``sweep.parquet`` written by :func:`write_tables` (needs pyarrow)."""
    _, pq = _pyarrow()
    table = pq.read_table(path)
    meta = json.loads((table.schema.metadata or {})[_META_KEY])
    rows = []
    for rec in table.to_pylist():
        values = {}
        for k, kind in meta["axes"].items():
            v = rec[k]
            values[k] = tomllib.loads(f"v = {v}")["v"] if kind == "toml" else v
        rows.append(
            SweepRow(
                index=int(rec["index"]),
                name=str(rec["scenario"]),
                values=values,
                metrics={m: rec[m] for m in meta["metrics"] if rec[m] is not None},
                kappa=tuple(float(rec[k]) for k in meta["kappa"] if rec[k] is not None),
                counters={
                    c: int(rec[f"counters.{c}"])
                    for c in meta["counters"]
                    if rec[f"counters.{c}"] is not None
                },
                scenario=tomllib.loads(rec["scenario_toml"]),
                key=str(rec["row_key"]),
            )
        )
    return rows


# --------------------------------------------------------------------------- the command


def _saved(directory: Path) -> set[str]:
    return {p.name for p in directory.glob("*.toml")} if directory.is_dir() else set()


def sweep_to_dir(
    data: Mapping[str, Any],
    axes: Axes,
    out: str | os.PathLike[str],
    *,
    source: str,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
    resume: bool = False,
) -> tuple[list[SweepRow], dict[str, Path]]:
    """``mecanum sweep``: :func:`run_sweep` into the output directory ``out``, published
    whole (:func:`mecanum.output.building`) with :func:`write_tables`.

    Each row is saved as it finishes in :func:`checkpoint_dir` ``(out)``; with ``resume``,
    the rows found there and in a published ``out/sweep.parquet`` (:func:`finished_rows`)
    are not run again. The checkpoints are removed once the tables are published; an
    interrupted or failed sweep keeps them (and says so)."""
    from .output import building, check_out_dir

    target = check_out_dir(out, "--out")
    rep = as_reporter(progress)
    done = finished_rows(target) if resume else None
    ckpt = checkpoint_dir(target)
    before = _saved(ckpt)
    try:
        rows = run_sweep(
            data,
            axes,
            source=source,
            scheduler=scheduler,
            workers=workers,
            progress=rep,
            resume=done,
            checkpoints=ckpt,
        )
    except BaseException:
        saved = _saved(ckpt)
        if saved - before:  # rows of this run among them
            rep.say(f"{len(saved)} finished rows saved in {ckpt}: --resume skips them")
        raise
    with building(target, "--out") as tmp:
        names = write_tables(rows, axes, tmp)
    clear_checkpoints(target)
    return rows, {name: target / name for name in names}
