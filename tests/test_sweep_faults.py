"""Sweeps survive cluster faults (issue 39, item 6): a worker killed mid-sweep, a row whose
run fails, and a scheduler killed mid-sweep followed by ``--resume`` cost no row and
duplicate none; the published tables equal those of the serial sweep (``--workers 1``) row
for row.

The clusters are real: ``LocalCluster(processes=True)`` (worker processes under nannies,
which restart a killed one) and, for the scheduler, ``dask scheduler`` / ``dask worker``
subprocesses. Every port is picked by the OS; faults are injected from the driver when a
given number of rows has been saved (the engine calls ``sweep.save_checkpoint`` per row).
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

import mecanum.sim
from mecanum import cli, sweep
from mecanum.errors import MecanumError, SimulationDiverged
from mecanum.scenario import dumps

BASE: dict[str, Any] = {
    "name": "sw",
    "trajectory": {"kind": "step", "target": [0.3, 0.1, 0.2]},
    "timing": {"duration": 6.0},  # long enough that a worker holds rows when it is killed
    "slip": {"kind": "constant", "values": [0.05, 0.02, 0.05, 0.02]},
    "vision": {"period": 0.5, "noise_xy": 0.002},
    "estimator": {"kind": "both"},
}
N_ROWS = 8
SET = ["--set", f"vision.seed=0:{N_ROWS}"]
TIMEOUT_S = 120.0
"""Generous bound of every wait on a cluster (a loaded 2-core machine is slow to spawn)."""


def _argv(scenario: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", str(scenario), *SET, "--out", str(out), *extra]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "sw.toml"
    path.write_text(dumps(BASE))
    return path


@pytest.fixture(scope="module")
def serial(scenario: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The serial sweep's output directory (run first: it also fills the kernel cache the
    worker processes load)."""
    out = tmp_path_factory.mktemp("serial") / "out"
    assert cli.main(_argv(scenario, out, "--workers", "1")) == 0
    rows = sweep.read_table(out / sweep.PARQUET_NAME)
    assert len({r.metrics["estimation_position_rms_m"] for r in rows}) == N_ROWS  # rows vary
    return out


def _assert_same_tables(out: Path, serial: Path) -> None:
    """Row for row the serial sweep's tables: each grid row once, the same numbers."""
    rows = sweep.read_table(out / sweep.PARQUET_NAME)
    assert [r.index for r in rows] == list(range(N_ROWS))
    assert len({r.key for r in rows}) == N_ROWS
    assert rows == sweep.read_table(serial / sweep.PARQUET_NAME)
    assert (out / sweep.CSV_NAME).read_text() == (serial / sweep.CSV_NAME).read_text()
    assert not sweep.checkpoint_dir(out).exists()


def _saved(out: Path) -> list[str]:
    return sorted(p.stem for p in sweep.checkpoint_dir(out).glob("*.toml"))


def _after_saves(monkeypatch: pytest.MonkeyPatch, n: int, action) -> list[Any]:
    """Call ``action()`` once, in the driver, right after the ``n``-th row is saved; returns
    the list its result is appended to."""
    real = sweep.save_checkpoint
    calls: list[Any] = []

    def saving(row, directory):
        path = real(row, directory)
        if not calls and len(list(Path(directory).glob("*.toml"))) >= n:
            calls.append(action())
        return path

    monkeypatch.setattr(sweep, "save_checkpoint", saving)
    return calls


def _errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("mecanum: error: ")]


# --------------------------------------------------------------------------- workers


@pytest.fixture(scope="module")
def cluster(serial: Path) -> Iterator[Any]:
    """Two single-threaded worker processes, each under a nanny that restarts it if it dies;
    the scheduler in this process (so a test can read and set its state)."""
    from distributed import LocalCluster

    with LocalCluster(
        host="127.0.0.1",
        protocol="tcp",
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},
        silence_logs=logging.CRITICAL,  # the scheduler logs each lost worker and its keys
    ) as c:
        _same_code(c)
        yield c


def _same_code(where: Any) -> None:
    """Skip unless the cluster's workers run the code this process runs (the serial tables
    came from it): mecanum's sources edited while the tests run make them differ."""
    from distributed import Client

    with Client(where, set_as_default=False, timeout=TIMEOUT_S) as c:
        c.wait_for_workers(1, timeout=TIMEOUT_S)
        theirs = set(c.run(sweep.code_identity).values())
    if theirs != {sweep.code_identity()}:
        pytest.skip("mecanum's sources changed while the tests ran: the workers run other code")


@pytest.fixture
def client(cluster: Any) -> Iterator[Any]:
    """A client of the cluster's own, for the test (the sweep connects one of its own); both
    workers up before and after the test."""
    from distributed import Client

    with Client(cluster, set_as_default=False, timeout=TIMEOUT_S) as c:
        c.wait_for_workers(2, timeout=TIMEOUT_S)
        yield c
        c.wait_for_workers(2, timeout=TIMEOUT_S)


def _die_while_running(client: Any, row: str, marker: Path) -> Any:
    """Make the worker that first runs ``row`` SIGKILL itself in the middle of the run, once
    the returned event is set (its nanny restarts it); the row's later attempts run as
    usual. ``marker`` is created by that first attempt and holds the killed process's id."""
    import uuid

    from distributed import Event

    name = f"mecanum-test-die-{uuid.uuid4().hex}"

    def install() -> None:
        from distributed import Event

        import mecanum.sim as sim

        real = getattr(sim, "_unpatched_simulate", sim.simulate)

        def dying(scenario, log_sink=None):
            if scenario.name == row:
                try:  # the first attempt only, whichever process makes it
                    fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    pass
                else:
                    os.write(fd, str(os.getpid()).encode())
                    os.close(fd)
                    Event(name).wait(TIMEOUT_S)
                    os.kill(os.getpid(), signal.SIGKILL)
            return real(scenario, log_sink=log_sink)

        sim._unpatched_simulate = real
        sim.simulate = dying

    client.run(install)
    return Event(name, client=client)


def test_a_worker_killed_mid_sweep_costs_no_row(
    scenario: Path, serial: Path, cluster: Any, client: Any, tmp_path: Path, monkeypatch
) -> None:
    """The worker running ``sw-5`` dies in the middle of it once two rows are saved: the
    sweep completes, its tables are the serial ones row for row."""
    out, marker = tmp_path / "out", tmp_path / "killed.pid"
    go = _die_while_running(client, "sw-5", marker)
    try:
        _after_saves(monkeypatch, 2, go.set)
        assert cli.main(_argv(scenario, out, "--scheduler", cluster.scheduler_address)) == 0
    finally:
        _restore_workers(client)
    _assert_same_tables(out, serial)
    client.wait_for_workers(2, timeout=TIMEOUT_S)  # its nanny restarted it
    assert int(marker.read_text()) not in client.run(os.getpid).values()


def test_a_row_that_loses_its_worker_too_often_fails_alone(
    scenario: Path, serial: Path, cluster: Any, client: Any, tmp_path: Path, monkeypatch, capsys
) -> None:
    """Beyond the scheduler's allowed-failures (here 0: the first loss) a row fails, saying
    why; every other row still runs and is saved; ``--resume`` runs the failed rows only."""
    out, marker = tmp_path / "out", tmp_path / "killed.pid"
    allowed = cluster.scheduler.allowed_failures
    cluster.scheduler.allowed_failures = 0
    go = _die_while_running(client, "sw-5", marker)
    try:
        with monkeypatch.context() as m:
            _after_saves(m, 2, go.set)
            code = cli.main(_argv(scenario, out, "--scheduler", cluster.scheduler_address))
    finally:
        cluster.scheduler.allowed_failures = allowed
        _restore_workers(client)
    err = capsys.readouterr().err
    assert code == 2 and marker.exists(), err
    lines = _errors(err)
    pattern = (
        r"mecanum: error: (sw-\d): a worker died while running it \(the scheduler's "
        r"distributed\.scheduler\.allowed-failures is 0\): does the run crash its worker or run "
        r"out of memory\?"
    )
    failed = [re.fullmatch(pattern, ln) for ln in lines]
    assert lines and all(failed), lines  # sw-5, and any row queued behind it on that worker
    names = [m.group(1) for m in failed if m]
    assert "sw-5" in names and len(set(names)) == len(names)
    # every row is either saved or reported: none lost, none twice
    assert len(_saved(out)) + len(names) == N_ROWS
    assert f"{N_ROWS - len(names)} finished rows saved in" in err and not out.exists()

    runs = _count_runs(monkeypatch)
    assert cli.main(_argv(scenario, out, "--workers", "2", "--resume")) == 0
    assert sorted(runs) == sorted(names)
    _assert_same_tables(out, serial)


def _count_runs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The names of the rows simulated in this process from now on."""
    names: list[str] = []
    real = mecanum.sim.simulate

    def counting(scenario, log_sink=None):
        names.append(scenario.name)
        return real(scenario, log_sink=log_sink)

    monkeypatch.setattr(mecanum.sim, "simulate", counting)
    return names


# --------------------------------------------------------------------------- failing rows


def _fail_rows_on_workers(client: Any, attempts: Path) -> None:
    """Make ``mecanum.sim.simulate`` on every worker of ``client`` raise for two rows (a
    :class:`MecanumError` for ``sw-1``, a ``RuntimeError``, as a bug would, for ``sw-4``),
    deterministically, and append every row's name to ``attempts`` as it starts."""

    def install() -> None:
        import mecanum.sim as sim

        real = getattr(sim, "_unpatched_simulate", sim.simulate)

        def failing(scenario, log_sink=None):
            with open(attempts, "a", encoding="utf-8") as f:
                f.write(scenario.name + "\n")
            if scenario.name == "sw-1":
                raise MecanumError("slip.values: no such slip\nsecond line")
            if scenario.name == "sw-4":
                raise RuntimeError("a bug")
            return real(scenario, log_sink=log_sink)

        sim._unpatched_simulate = real
        sim.simulate = failing

    client.run(install)


def _restore_workers(client: Any) -> None:
    def uninstall() -> None:
        import mecanum.sim as sim

        if hasattr(sim, "_unpatched_simulate"):
            sim.simulate = sim._unpatched_simulate
            del sim._unpatched_simulate

    client.run(uninstall)


def test_a_failing_row_is_reported_once_and_costs_no_other_row(
    scenario: Path, serial: Path, cluster: Any, client: Any, tmp_path: Path, capsys
) -> None:
    """A run that raises is not retried (a seeded run raises again): its row is named with
    its error; every other row runs to its end and is saved; exit 2 (the first failed row's
    error decides: a MecanumError); after the cause is gone, ``--resume`` runs the failed
    rows only and the tables equal the serial ones."""
    out, attempts = tmp_path / "out", tmp_path / "attempts.txt"
    _fail_rows_on_workers(client, attempts)
    try:
        code = cli.main(_argv(scenario, out, "--scheduler", cluster.scheduler_address))
    finally:
        _restore_workers(client)
    err = capsys.readouterr().err
    assert code == 2, err
    expected = [
        "mecanum: error: sw-1: slip.values: no such slip",
        "mecanum: error: sw-1: second line",
        "mecanum: error: sw-4: RuntimeError: a bug",
    ]
    assert _errors(err) == expected
    tried = attempts.read_text().split()
    assert sorted(tried) == sorted(f"sw-{i}" for i in range(N_ROWS))  # each row once
    assert len(_saved(out)) == N_ROWS - 2 and not out.exists()
    assert f"{N_ROWS - 2} finished rows saved in" in err

    resume = _argv(scenario, out, "--scheduler", cluster.scheduler_address, "--resume")
    _fail_rows_on_workers(client, attempts)  # the cause is still there: the same report
    try:
        assert cli.main(resume) == 2
    finally:
        _restore_workers(client)
    assert _errors(capsys.readouterr().err) == expected
    assert sorted(attempts.read_text().split()[N_ROWS:]) == ["sw-1", "sw-4"]

    assert cli.main(resume) == 0
    _assert_same_tables(out, serial)


@pytest.mark.parametrize("dask", [True, False], ids=["local-cluster", "no-dask"])
def test_a_failing_row_on_threads_costs_no_other_row(
    dask: bool, scenario: Path, serial: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    """The local default (dask's threads, or a thread pool without dask) keeps the same
    policy; a bug's exception is raised as it is (a traceback) when its row is the first
    failed one, naming the other failed rows in a note."""
    if not dask:
        for name in ("dask", "distributed"):
            monkeypatch.setitem(sys.modules, name, None)
        assert not sweep.dask_available()
    real = mecanum.sim.simulate
    tried: list[str] = []

    def failing(scenario, log_sink=None):
        tried.append(scenario.name)
        if scenario.name == "sw-2":
            raise RuntimeError("a bug")
        if scenario.name == "sw-5":
            raise MecanumError("slip.values: no such slip")
        return real(scenario, log_sink=log_sink)

    out = tmp_path / "out"
    with monkeypatch.context() as m:
        m.setattr(mecanum.sim, "simulate", failing)
        with pytest.raises(RuntimeError, match="a bug") as info:
            cli.main(_argv(scenario, out, "--workers", "2"))
    assert sorted(tried) == sorted(f"sw-{i}" for i in range(N_ROWS))
    assert info.value.__notes__ == [
        "(raised by the run of sweep row sw-2)",
        "1 more failed row of the sweep: sw-5: slip.values: no such slip",
    ]
    assert len(_saved(out)) == N_ROWS - 2
    runs = _count_runs(monkeypatch)
    assert cli.main(_argv(scenario, out, "--workers", "2", "--resume")) == 0
    assert sorted(runs) == ["sw-2", "sw-5"]
    _assert_same_tables(out, serial)
    capsys.readouterr()


# --------------------------------------------------------------------------- the scheduler


def _dask(*args: str, log: Path) -> subprocess.Popen:
    """``dask ARGS`` as a subprocess of this test (its output into ``log``)."""
    exe = Path(sys.executable).with_name("dask")
    with open(log, "wb") as f:
        return subprocess.Popen([str(exe), *args], stdout=f, stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=TIMEOUT_S)


def _address(scheduler_file: Path, proc: subprocess.Popen) -> str:
    """The address a ``dask scheduler --scheduler-file`` subprocess writes once it listens
    (polled: a file appearing is no event to wait on)."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, "dask scheduler exited"
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            time.sleep(0.05)
    raise AssertionError("dask scheduler did not start")


def test_a_scheduler_killed_mid_sweep_then_resume_gives_the_serial_tables(
    scenario: Path, serial: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    from distributed import LocalCluster

    sched_file = tmp_path / "scheduler.json"
    sched = _dask(
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        "--no-dashboard",
        "--scheduler-file",
        str(sched_file),
        log=tmp_path / "scheduler.log",
    )
    worker = None
    try:
        address = _address(sched_file, sched)
        worker = _dask(
            "worker",
            address,
            "--nthreads",
            "1",
            "--no-nanny",
            "--no-dashboard",
            "--death-timeout",
            "30",
            log=tmp_path / "worker.log",
        )
        _same_code(address)

        def kill_scheduler() -> int:
            sched.kill()
            return sched.wait(timeout=TIMEOUT_S)

        out = tmp_path / "out"
        monkeypatch.setattr(sweep, "_CONNECT_TIMEOUT_S", 2.0)  # the client's reconnection
        with monkeypatch.context() as m:
            killed = _after_saves(m, 2, kill_scheduler)
            code = cli.main(_argv(scenario, out, "--scheduler", address))
        err = capsys.readouterr().err
        assert killed and code == 2, err
        lost = re.escape(f"mecanum: error: --scheduler {address}: lost the connection to the")
        lines = _errors(err)
        assert len(lines) == 1 and re.fullmatch(
            lost + r" scheduler( \(.*\))?; the rows not finished did not run", lines[0]
        ), lines
        saved = _saved(out)
        assert 2 <= len(saved) < N_ROWS and not out.exists()
        assert f"{len(saved)} finished rows saved in" in err
    finally:
        for proc in (worker, sched):
            if proc is not None:
                _stop(proc)

    # a fresh scheduler (with a worker thread in this process: the runs can be counted)
    runs = _count_runs(monkeypatch)
    with LocalCluster(
        host="127.0.0.1",
        protocol="tcp",
        processes=False,
        n_workers=1,
        threads_per_worker=2,
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},
        silence_logs=logging.ERROR,
    ) as fresh:
        argv = _argv(scenario, out, "--scheduler", fresh.scheduler_address, "--resume")
        assert cli.main(argv) == 0
    assert len(runs) == N_ROWS - len(saved) and len(set(runs)) == len(runs)
    _assert_same_tables(out, serial)


def test_several_failed_rows_are_reported_together(
    scenario: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    """Diverged rows exit 3 in one line naming the others; other errors exit 2 with a line
    per line of up to four failed rows, then how many more."""
    real = mecanum.sim.simulate
    fail: dict[str, BaseException] = {}

    def failing(scenario, log_sink=None):
        if scenario.name in fail:
            raise fail[scenario.name]
        return real(scenario, log_sink=log_sink)

    monkeypatch.setattr(mecanum.sim, "simulate", failing)
    fail.update(
        {
            "sw-3": SimulationDiverged(1.5, "the pose", run=None),
            "sw-6": SimulationDiverged(0.5, "kappa", run=None),
        }
    )
    out = tmp_path / "out"
    assert cli.main(_argv(scenario, out, "--workers", "2")) == 3
    (line,) = _errors(capsys.readouterr().err)  # a long temporary path is cut to fit 200
    assert line.startswith("mecanum: error: /") and len(line) <= 200
    assert line.endswith(
        "sw.toml: sw-3: diverged at t = 1.5 s (the pose became non-finite);"
        " 1 more failed row: sw-6: diverged at t = 0.5 s (kappa became non-finite)"
    )
    fail.clear()
    fail.update({f"sw-{i}": MecanumError(f"problem {i}") for i in (1, 2, 4, 5, 7)})
    fail["sw-2"] = RuntimeError("a bug")
    out = tmp_path / "out2"
    assert cli.main(_argv(scenario, out, "--workers", "2")) == 2
    assert _errors(capsys.readouterr().err) == [
        "mecanum: error: sw-1: problem 1",
        "mecanum: error: sw-2: RuntimeError: a bug",
        "mecanum: error: sw-4: problem 4",
        "mecanum: error: sw-5: problem 5 (and 1 more failed row)",
    ]
    assert len(_saved(out)) == N_ROWS - 5
