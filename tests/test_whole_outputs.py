"""Whole outputs (issue 13, item 3) and the run's end states: ``--out`` checked before
anything runs, one rename publishes the directory, signals and killed runs leave nothing
behind, a diverged run exits 3 and writes nothing, metrics.json is strict JSON."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mecanum import cli, output
from mecanum.errors import SimulationDiverged
from mecanum.layout import LOG_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

SHORT = """\
name = "short"

[timing]
duration = 0.5

[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]
"""

LONG = """\
name = "long"

[timing]
duration = 20000.0

[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]

[output]
log_period = 0.01
"""
"""A run of several seconds (most of it writing log rows): long enough to signal."""


def _scenario(tmp_path: Path, text: str = SHORT) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def _must_not_run(monkeypatch: pytest.MonkeyPatch) -> None:
    import mecanum.sim

    def fail(*args, **kwargs):
        raise AssertionError("the simulation ran")

    monkeypatch.setattr(mecanum.sim, "simulate", fail)


def _temps(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


# --------------------------------------------------------------------------- --out


@pytest.mark.parametrize("kind", ["empty", "file", "through-file", "cwd"])
def test_bad_out_exits_2_at_once_naming_out(
    kind: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    scenario = _scenario(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.chdir(tmp_path)
    out = {"empty": "", "file": str(blocker), "through-file": str(blocker / "run"), "cwd": "."}
    _must_not_run(monkeypatch)
    assert cli.main(["simulate", str(scenario), "--out", out[kind]]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mecanum: error: --out: "), err
    assert ".tmp" not in err[0]  # never the temporary path
    assert blocker.read_text() == "not a directory"
    assert _temps(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_parent_exits_2_naming_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = _scenario(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    _must_not_run(monkeypatch)
    try:
        assert cli.main(["simulate", str(scenario), "--out", str(locked / "run")]) == 2
    finally:
        locked.chmod(0o700)
    err = capsys.readouterr().err
    assert err.startswith("mecanum: error: --out: ") and "permission denied" in err


def test_check_out_dir_accepts_new_and_existing_directories(tmp_path: Path) -> None:
    assert output.check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert output.check_out_dir(tmp_path) == tmp_path
    assert not (tmp_path / "a").exists()  # checking creates nothing


# --------------------------------------------------------------------------- one rename


def _count_renames(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, ...]]:
    calls: list[tuple[str, ...]] = []
    real_rename, real_replace, real_exchange = os.rename, os.replace, output._exchange

    def rename(a, b):
        calls.append(("rename", str(a), str(b)))
        return real_rename(a, b)

    def replace(a, b):
        calls.append(("replace", str(a), str(b)))
        return real_replace(a, b)

    def exchange(a, b):
        calls.append(("exchange", str(a), str(b)))
        return real_exchange(a, b)

    monkeypatch.setattr(output.os, "rename", rename)
    monkeypatch.setattr(output.os, "replace", replace)
    monkeypatch.setattr(output, "_exchange", exchange)
    return calls


def test_a_new_output_directory_is_published_by_one_rename(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = _scenario(tmp_path)
    out = tmp_path / "deep" / "run"
    calls = _count_renames(monkeypatch)
    assert cli.main(["simulate", str(scenario), "--out", str(out)]) == 0
    assert len(calls) == 1 and calls[0][0] == "rename" and calls[0][2] == str(out), calls
    assert sorted(p.name for p in out.iterdir()) == sorted(output.RUN_FILES)
    assert _temps(out.parent) == [] and _temps(tmp_path) == []


def test_an_existing_output_is_swapped_whole_keeping_other_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = _scenario(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "deep.txt").write_text("also mine")
    calls = _count_renames(monkeypatch)
    assert cli.main(["simulate", str(scenario), "--out", str(out)]) == 0
    assert [c[0] for c in calls] == ["rename", "exchange"], calls  # the first fails: not empty
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "short"
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "sub" / "deep.txt").read_text() == "also mine"
    assert _temps(tmp_path) == []


def test_publish_without_exchange_moves_the_old_tree_aside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    out = tmp_path / "run"
    out.mkdir()
    (out / "a.txt").write_text("old")
    (out / "keep.txt").write_text("mine")
    with output.building(out) as tmp:
        (tmp / "a.txt").write_text("new")
    assert (out / "a.txt").read_text() == "new" and (out / "keep.txt").read_text() == "mine"
    assert _temps(tmp_path) == []


# --------------------------------------------------------------------------- leftovers


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_leftovers_of_killed_runs_are_removed_by_the_next_run(tmp_path: Path) -> None:
    scenario = _scenario(tmp_path)
    dead = tmp_path / f".run.abcdefgh.pid{_dead_pid()}.tmp"
    live = tmp_path / f".run.ijklmnop.pid{os.getpid()}.tmp"  # a run still going
    legacy_old = tmp_path / ".run.qrstuvwx.tmp"
    legacy_new = tmp_path / ".run.yz012345.tmp"
    other = tmp_path / ".run.notmine"
    for d in (dead, live, legacy_old, legacy_new, other):
        d.mkdir()
        (d / "log.csv").write_text("partial")
    old = time.time() - 2 * output.LEGACY_AGE_S
    for d in (dead, legacy_old):
        os.utime(d, (old, old))
    assert cli.main(["simulate", str(scenario), "--out", str(tmp_path / "run")]) == 0
    assert not dead.exists() and not legacy_old.exists()
    assert live.exists() and legacy_new.exists() and other.exists()


def _start(scenario: Path, out: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.Popen(
        [sys.executable, "-m", "mecanum", "simulate", str(scenario), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_temp(directory: Path, proc: subprocess.Popen[str]) -> Path:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        temps = [p for p in directory.iterdir() if p.name.endswith(".tmp")]
        if temps and (temps[0] / "log.csv").exists():
            time.sleep(0.3)  # well inside the run
            return temps[0]
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError("the run never started writing")


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_remove_the_temporary_directory(
    tmp_path: Path, sig: signal.Signals, code: int
) -> None:
    scenario = _scenario(tmp_path, LONG)
    out = tmp_path / "run"
    proc = _start(scenario, out)
    temp = _wait_for_temp(tmp_path, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert not temp.exists() and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.slow
def test_after_sigkill_the_next_run_removes_the_leftover(tmp_path: Path) -> None:
    scenario = _scenario(tmp_path, LONG)
    out = tmp_path / "run"
    proc = _start(scenario, out)
    temp = _wait_for_temp(tmp_path, proc)
    proc.kill()
    proc.communicate(timeout=60)
    assert temp.exists() and not out.exists()  # what a SIGKILL leaves
    (tmp_path / "short").mkdir()
    short = _scenario(tmp_path / "short", SHORT)
    assert cli.main(["simulate", str(short), "--out", str(out)]) == 0
    assert not temp.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "s.toml", "short"]


# --------------------------------------------------------------------------- divergence


def test_a_diverged_run_exits_3_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import mecanum.sim

    def diverging(scenario, log_sink=None):
        rows = np.zeros((5, len(LOG_COLUMNS)))
        rows[:, 0] = [0.0, 0.01, 0.02, 0.03, 0.04]
        log_sink(rows[:3])
        rows[3, 2] = math.nan  # a pose column turns NaN at t = 0.03 s
        log_sink(rows[3:])
        raise AssertionError("the run went on after diverging")

    monkeypatch.setattr(mecanum.sim, "simulate", diverging)
    scenario = _scenario(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["simulate", str(scenario), "--out", str(out)]) == 3
    err = capsys.readouterr().err.splitlines()
    err = [ln for ln in err if not ln.startswith("compiling kernels")]  # an empty cache's notice
    assert len(err) == 1
    assert err[0] == (
        f"mecanum: error: {scenario}: diverged at t = 0.03 s "
        f"(log column {LOG_COLUMNS[2]} became non-finite)"
    )
    assert not out.exists() and _temps(tmp_path) == []


TIPPING = """\
name = "tip"
[timing]
duration = 1.0
[plant]
kind = "traction"
cog_height = 2.0
[trajectory]
kind = "step"
target = [0.5, 0.0, 0.0]
[estimator]
kind = "%s"
"""
"""The traction plant with the centre of gravity 2 m up on a 0.5 m wheelbase: the weight
transfer of the first acceleration lifts wheels off the floor (a negative normal load), and
the state is NaN from t = 0.02 s."""


@pytest.mark.parametrize("est", ["oracle", "both", "kalman"])
def test_simulate_raises_where_the_state_turns_non_finite(est: str) -> None:
    """The library call raises, at the first logged row holding a NaN (it returned NaN
    metrics; the Kalman filter's calibration refused its NaN covariance instead)."""
    from mecanum.scenario import loads
    from mecanum.sim import simulate

    with pytest.raises(SimulationDiverged, match=r"^diverged at t = 0\.0[1-9]\d* s \(log column"):
        simulate(loads(TIPPING % est))


def test_a_sweep_with_a_diverged_row_exits_3_naming_it_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = _scenario(tmp_path, TIPPING % "oracle")
    out = tmp_path / "sweep"
    argv = ["-q", "sweep", str(scenario), "--set", "vision.period=1,2", "--out", str(out)]
    assert cli.main(argv) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert err[0].startswith(f"mecanum: error: {scenario}: tip-")
    assert "diverged at t <= 1 s" in err[0]
    assert not out.exists()


def test_metrics_json_is_strict_and_refuses_non_finite_numbers() -> None:
    from types import SimpleNamespace

    result = SimpleNamespace(
        metrics={"tracking_position_rms_m": math.nan, "duration_s": 2.0},
        scenario=SimpleNamespace(name="x", estimator="odometry"),
        kappa=np.ones(4),
        counters={},
    )
    with pytest.raises(SimulationDiverged, match=r"^diverged at t <= 2 s \(metric tracking_"):
        output.metrics_json(result)
    result.metrics["tracking_position_rms_m"] = 0.5
    result.kappa = np.array([1.0, math.inf, 1.0, 1.0])
    with pytest.raises(SimulationDiverged, match="kappa_final"):
        output.metrics_json(result)
    result.kappa = np.ones(4)
    assert json.loads(output.metrics_json(result))["tracking_position_rms_m"] == 0.5


def test_diverged_is_a_mecanum_error_that_pickles() -> None:
    import pickle

    exc = pickle.loads(pickle.dumps(SimulationDiverged(1.5, "x")))
    assert (
        isinstance(exc, SimulationDiverged)
        and str(exc) == "diverged at t = 1.5 s (x became non-finite)"
    )


# --------------------------------------------------------------------------- where it lands


def test_an_output_path_that_is_a_symlink_is_written_where_it_points(tmp_path: Path) -> None:
    """The publish rename replaced the link itself (or failed); now the run's files land in
    the link's target and the link stays."""
    scenario = _scenario(tmp_path)
    target = tmp_path / "target"
    target.mkdir()
    (target / "old.txt").write_text("kept")
    link = tmp_path / "link"
    link.symlink_to(target)
    assert cli.main(["-q", "simulate", str(scenario), "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "metrics.json").is_file() and (target / "old.txt").read_text() == "kept"


def test_a_new_output_directory_has_the_mode_mkdir_gives(tmp_path: Path) -> None:
    """The temporary directory it is built in is created 0700; the published one had that
    mode, unreadable by the group a lab shares results with. Now 0777 less the umask, and
    an existing directory keeps its own mode."""
    scenario = _scenario(tmp_path)
    old = os.umask(0o027)
    try:
        assert cli.main(["-q", "simulate", str(scenario), "--out", str(tmp_path / "new")]) == 0
        (tmp_path / "given").mkdir()
        (tmp_path / "given").chmod(0o711)
        assert cli.main(["-q", "simulate", str(scenario), "--out", str(tmp_path / "given")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "new").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "given").stat().st_mode & 0o777 == 0o711
