"""The ``mecanum`` command line (subprocess and in-process) and the run outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from mecanum import cli, output

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

SHORT = """\
name = "short_step"

[timing]
duration = 2.0

[trajectory]
kind = "step"
target = [0.2, 0.0, 0.0]

[slip]
kind = "constant"

[vision]
period = 1.0

[estimator]
kind = "both"
"""

BAD = """\
name = "bad"
colour = "red"

[vehicle]
mass = -1
wheel_radius = "big"

[timing]
position_period = 0.0015

[trajectory]
kind = "step"
target = [0.2, 0.0, 0.0]

[slip]
kind = "constant"
valuez = [0.1, 0.1, 0.1, 0.1]
"""
BAD_PROBLEMS = 5

METRIC_KEYS = {
    "tracking_position_rms_m",
    "tracking_position_max_m",
    "tracking_position_final_m",
    "tracking_heading_rms_rad",
    "tracking_heading_final_rad",
    "estimation_position_rms_m",
    "estimation_position_max_m",
    "estimation_position_final_m",
    "estimation_heading_rms_rad",
    "duration_s",
    "servo_steps",
}


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, "-m", "mecanum", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=300,
        check=False,
    )


# --------------------------------------------------------------------------- subprocess


def test_simulate_writes_log_and_metrics(tmp_path: Path) -> None:
    from mecanum.sim import LOG_COLUMNS

    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "run"
    res = run_cli("simulate", str(scenario), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "short_step" in res.stdout and "mm" in res.stdout and "deg" in res.stdout

    lines = (out / "log.csv").read_text().splitlines()
    assert lines[0] == ",".join(LOG_COLUMNS)
    rows = np.loadtxt(out / "log.csv", delimiter=",", skiprows=1)
    assert rows.shape == (201, len(LOG_COLUMNS))  # 2 s every 10 ms, both ends
    np.testing.assert_allclose(rows[:, 0], np.arange(201) * 0.01, atol=1e-9)

    metrics = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= metrics.keys()
    assert metrics["scenario"] == "short_step" and metrics["estimator"] == "both"
    assert len(metrics["kappa_final"]) == 4 and isinstance(metrics["counters"], dict)
    assert metrics["servo_steps"] == 2000 and metrics["duration_s"] == 2.0
    assert all(np.isfinite(metrics[k]) for k in METRIC_KEYS)
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_bad_scenario_exits_2_one_line_per_problem(tmp_path: Path) -> None:
    scenario = tmp_path / "bad.toml"
    scenario.write_text(BAD)
    out = tmp_path / "run"
    res = run_cli("simulate", str(scenario), "--out", str(out))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == BAD_PROBLEMS, res.stderr
    assert all(ln.startswith("mecanum: error: ") for ln in lines)
    for field in ("colour", "vehicle.mass", "vehicle.wheel_radius", "timing.position_period"):
        assert any(field in ln for ln in lines), field
    assert any("slip.valuez: unknown key" in ln for ln in lines)
    assert not (out / "log.csv").exists() and not (out / "metrics.json").exists()
    assert res.stdout == ""


def test_missing_and_invalid_files_exit_2(tmp_path: Path) -> None:
    res = run_cli("simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1 and "nope.toml" in res.stderr
    bad = tmp_path / "syntax.toml"
    bad.write_text("[trajectory\n")
    res = run_cli("simulate", str(bad), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "invalid TOML" in res.stderr and "line 1" in res.stderr
    assert not (tmp_path / "o").exists()


def test_model_prints_and_exits_0() -> None:
    res = run_cli("model")
    assert res.returncode == 0, res.stderr
    for label in ("J (4x3)", "J+", "M (4x4", "A_d", "B_d", "h (4x8)", "k (4x4)"):
        assert label in res.stdout, label
    assert "locked" in res.stdout and "free wheels" in res.stdout
    assert res.stdout.count("largest |pole|") == 2


# --------------------------------------------------------------------------- in process


def test_model_period_and_bad_period(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["model", "--period", "0.0005"]) == 0
    assert "T_s = 0.0005 s" in capsys.readouterr().out
    assert cli.main(["model", "--period", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mecanum: error: --period: expected a positive number")


def test_usage_errors_return_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert cli.main(["frobnicate"]) == 2
    assert cli.main(["--help"]) == 0
    capsys.readouterr()


def test_reproduce_missing_module_exits_2(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "mecanum.reproduce", None)  # import raises ImportError
    assert cli.main(["reproduce", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mecanum: error: the 'reproduce' command is not available")
    assert err.count("\n") == 1


def test_reproduce_and_compare_call_run(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    calls: list[tuple] = []

    def fake(name: str):
        def run(out_dir, *, quick: bool = False, progress=print) -> Path:
            progress(f"{name} working")
            calls.append((name, Path(out_dir), quick))
            return Path(out_dir) / "report.md"

        mod = types.ModuleType(f"mecanum.{name}")
        mod.run = run  # type: ignore[attr-defined]
        return mod

    monkeypatch.setitem(sys.modules, "mecanum.reproduce", fake("reproduce"))
    monkeypatch.setitem(sys.modules, "mecanum.compare", fake("compare"))
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quick"]) == 0
    assert cli.main(["compare", "--out", str(tmp_path)]) == 0
    assert calls == [("reproduce", tmp_path, True), ("compare", tmp_path, False)]
    cap = capsys.readouterr()
    assert "reproduce working" in cap.err and "compare working" in cap.err
    assert str(tmp_path / "report.md") in cap.out


def test_interrupt_exits_130_and_writes_nothing(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import mecanum.sim

    def interrupted(scenario, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(mecanum.sim, "simulate", interrupted)
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "run"
    assert cli.main(["simulate", str(scenario), "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_output_through_a_file_exits_2_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert cli.main(["simulate", str(scenario), "--out", str(blocker / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mecanum: error: --out: ") and "Traceback" not in err
    assert "is a file, not a directory" in err


# --------------------------------------------------------------------------- output


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    output.atomic_write_text(target, "one\n")
    output.atomic_write_text(target, "two\n")
    assert target.read_text() == "two\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, OSError])
def test_atomic_write_failure_keeps_old_file(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, exc: type[BaseException]
) -> None:
    target = tmp_path / "a.txt"
    target.write_text("old\n")

    def fail(src, dst):
        raise exc

    monkeypatch.setattr(output.os, "replace", fail)
    with pytest.raises(exc):
        output.atomic_write_bytes(target, b"new\n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_write_run_renders_before_writing(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    def broken(result):
        raise RuntimeError("render failed")

    monkeypatch.setattr(output, "metrics_json", broken)
    monkeypatch.setattr(output, "log_csv", lambda result: "t\n")
    with pytest.raises(RuntimeError):
        output.write_run(object(), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_model_period_out_of_range(capsys: pytest.CaptureFixture[str]) -> None:
    """--period has the range timing.servo_period has (1e9 s printed -inf+nanj poles)."""
    assert cli.main(["model", "--period", "1e9"]) == 2
    assert capsys.readouterr().err.startswith("mecanum: error: --period: expected a value in")


STEP = '[trajectory]\nkind = "step"\ntarget = [0.1, 0.0, 0.0]\n[timing]\nduration = 0.2\n'


@pytest.mark.parametrize("name", ["/tmp/abs", "../../escape", "", ".", "x" * 300])
def test_a_scenario_name_that_is_no_file_name_needs_out(tmp_path: Path, name: str) -> None:
    """Without --out the run goes to out/<name>: a name that would leave out/ (or be out/
    itself, or be too long) is refused before anything runs, naming --out."""
    f = tmp_path / "s.toml"
    f.write_text(f"name = {json.dumps(name)}\n" + STEP)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    res = run_cli("simulate", str(f), "-q", cwd=cwd)
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("mecanum: error: --out (default out/<scenario name>)")
    assert list(tmp_path.rglob("metrics.json")) == [] and not (cwd / "out").exists()


def test_too_long_an_out_is_refused_before_the_run(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(STEP)
    assert cli.main(["simulate", str(f), "--out", str(tmp_path / ("y" * 300)), "-q"]) == 2


@pytest.mark.parametrize("name", ["metrics.json", "log.csv", "FIXES.CSV"])
def test_a_calibration_output_named_as_a_run_file_is_refused(tmp_path: Path, name: str) -> None:
    from mecanum.scenario import ScenarioError, load

    f = tmp_path / "s.toml"
    f.write_text(STEP + f'[estimator]\nkind = "kalman"\n[output]\ncalibration = "{name}"\n')
    with pytest.raises(ScenarioError, match=r"output\.calibration: .* is a file of the run"):
        load(f)


def test_calibration_inputs_that_are_no_files(tmp_path: Path) -> None:
    """An empty name, a device (read without end) and a FIFO (would block) are refused with
    a clear line, without reading them."""
    from mecanum.scenario import ScenarioError, load

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for path, why in (
        ("", "expected a calibration file name"),
        ("/dev/zero", "regular file"),
        (str(fifo), "regular file"),
    ):
        f = tmp_path / "s.toml"
        f.write_text(STEP + f'[estimator]\nkind = "kalman"\ncalibration = "{path}"\n')
        with pytest.raises(ScenarioError, match=f"estimator.calibration: .*{why}"):
            load(f)


def test_a_scenario_that_is_no_regular_file_or_a_huge_number(tmp_path: Path) -> None:
    """A FIFO (read would block), a device (read without end) and an integer literal beyond
    the float range: one line each, exit 2."""
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    for path in (str(fifo), "/dev/zero"):
        assert cli.main(["simulate", path, "--out", str(tmp_path / "o"), "-q"]) == 2
    big = tmp_path / "big.toml"
    big.write_text(STEP + "[vehicle]\nmass = 1" + "0" * 400 + "\n")
    from mecanum.scenario import ScenarioError, load

    with pytest.raises(ScenarioError, match=r"vehicle\.mass: expected a finite number"):
        load(big)


def test_compare_with_no_plant_and_animate_at_a_tiny_fps(tmp_path: Path) -> None:
    assert cli.main(["compare", "--plant", ",", "--out", str(tmp_path / "c"), "-q"]) == 2
    f = tmp_path / "s.toml"
    f.write_text(STEP)
    assert cli.main(["animate", str(f), "--out", str(tmp_path / "a.gif"), "--fps", "0.001"]) == 2
    assert not (tmp_path / "c").exists() and not (tmp_path / "a.gif").exists()
