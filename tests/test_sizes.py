"""Ranges and grids sized before they are built, every ``tune`` option checked before the
first run, and a stopped ``tune`` that exits at once (issue: bad input, second round)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mecanum import _checks, cli, tune
from mecanum.batch import parse_axis
from mecanum.errors import MecanumError

SRC = Path(__file__).resolve().parents[1] / "src"

SHORT = """\
name = "short"

[timing]
duration = 0.2

[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]

[estimator]
kind = "symptomatic"
"""


def _file(tmp_path: Path, text: str = SHORT) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def _refusal(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the command; it must exit 2 with one line of at most 200 characters."""
    t0 = time.monotonic()
    assert cli.main(argv) == cli.EXIT_USAGE
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert len(err[0]) <= 200, err[0]
    assert elapsed < 1.0, elapsed  # sized from the bounds, not by building the list
    return err[0]


@pytest.mark.parametrize(
    ("spec", "count"),
    [
        ("vision.seed=0:99999999999999999999", "1.0e+20"),  # was an OverflowError
        ("vision.seed=0:10000000000", "10,000,000,000"),  # was a MemoryError
        ("vision.seed=-5:1000000", "1,000,005"),  # one beyond the limit
    ],
)
def test_a_huge_range_is_refused_from_its_bounds(spec: str, count: str) -> None:
    with pytest.raises(MecanumError) as err:
        parse_axis(spec, "--over")
    msg = str(err.value)
    assert msg.startswith("--over vision.seed: the range") and f"has {count} values" in msg
    assert f"at most {_checks.MAX_RUNS:,}" in msg


def test_the_largest_range_allowed_is_built() -> None:
    key, values = parse_axis(f"vision.seed=7:{7 + _checks.MAX_RUNS}")
    assert key == "vision.seed" and len(values) == _checks.MAX_RUNS
    assert values[0] == 7 and values[-1] == 6 + _checks.MAX_RUNS


def test_range_messages_stay_short() -> None:
    digits = "9" * 5000  # beyond int()'s digit limit
    for spec in (f"vision.seed={digits}:1", f"vision.seed=0:{digits}", "a.b=[" + "1," * 9999):
        with pytest.raises(MecanumError) as err:
            parse_axis(spec)
        assert len(str(err.value)) <= 200 and str(err.value).startswith("--set ")


def test_sweep_refuses_a_huge_range_or_grid_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = str(_file(tmp_path))
    out = tmp_path / "out"
    line = _refusal(capsys, ["sweep", s, "--set", "vision.seed=0:100000000", "--out", str(out)])
    assert "--set vision.seed" in line and "100,000,000 values" in line
    grid = ["--set", "vision.seed=0:10000", "--set", "vision.period=1:1000"]
    line = _refusal(capsys, ["sweep", s, *grid, "--out", str(out)])
    assert "--set vision.period" in line and "9,990,000 rows" in line
    assert not out.exists()


def test_tune_run_count_is_the_plan_size() -> None:
    # hand count: per file 4 outer x 5 seeds x (3 inner x 2 estimators + 1 reference)
    spec = tune.TuneSpec(
        param=("rectification.lowpass_time_constant", (1.0, 2.0, 3.0)),
        over=("vision.period", (1.0, 2.0, 3.0, 4.0)),
        averaged=(("vision.seed", (0, 1, 2, 3, 4)),),
        estimators=("both", "symptomatic"),
    )
    assert tune.run_count(spec, [2, 2]) == 2 * 4 * 5 * (3 * 2 + 1) == 280
    files = [("a", {"name": "a"}), ("b", {"name": "b"})]
    assert len(tune.plan(files, spec)) == 280
    raw = tune.TuneSpec(param=spec.param, over=spec.over, relative_to=None)
    assert tune.run_count(raw, [1]) == 4 * 3


def test_tune_refuses_a_grid_beyond_the_limit_before_reading_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = str(tmp_path / "not-there.toml")  # never read: the size is refused first
    argv = ["tune", missing, "--param", "rectification.lowpass_time_constant=1:2000"]
    argv += ["--over", "vision.period=1:20", "--set", "vision.seed=0:100", "--out", "o"]
    line = _refusal(capsys, argv)
    # 19 outer x 100 seeds x (1999 inner + 1 reference) = 3,800,000
    assert line.startswith("mecanum: error: --param x --over x --set: 3,800,000 runs")


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--estimator", ","], "--estimator: expected one or more estimator names"),
        (["--estimator", "both,bogus"], "--estimator: unknown estimator 'bogus'"),
        (["--relative-to", "bogus"], "--relative-to: unknown estimator 'bogus'"),
        (["--metric", "bogus"], "--metric: unknown metric 'bogus'"),
        (["--param", "rectification.lowpass_time_constant=0:99999999999"], "--param "),
        (["--over", "vision.period=a:b"], "--over vision.period: expected integers"),
    ],
)
def test_every_tune_option_is_checked_before_the_first_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
    needle: str,
) -> None:
    import mecanum.sweep

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("a run started")

    monkeypatch.setattr(mecanum.sweep, "run_cells", never)
    argv = ["tune", str(_file(tmp_path)), "--param", "rectification.lowpass_time_constant=1,2"]
    argv += ["--over", "vision.period=1,2", "--out", str(tmp_path / "o"), *extra]
    line = _refusal(capsys, argv)
    assert needle in line, line
    assert not (tmp_path / "o").exists()


LONG_ROWS = """\
name = "long"

[timing]
duration = 20000.0

[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]

[estimator]
kind = "symptomatic"

[output]
log_period = 1.0
"""


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_stopped_tune_exits_within_a_second(
    tmp_path: Path, sig: signal.Signals, code: int
) -> None:
    """Rows of 20,000 simulated seconds (seconds each) keep the worker threads busy; the
    command must not wait for them (it did, for as long as the rows ran)."""
    scenario = _file(tmp_path, LONG_ROWS)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "mecanum", "tune", str(scenario), "--out", str(out)]
    argv += [
        "--param",
        "rectification.lowpass_time_constant=1,2,3,4",
        "--over",
        "vision.period=1,2",
    ]
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, env=env)
    lines: list[str] = []
    started = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for chunk in iter(lambda: proc.stderr.read(1), ""):
            lines.append(chunk)
            if "tune [" in "".join(lines[-200:]):
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    assert started.wait(300), "".join(lines)
    time.sleep(1.0)  # the rows are running
    assert proc.poll() is None, "".join(lines)
    proc.send_signal(sig)
    t0 = time.monotonic()
    rc = proc.wait(timeout=60)
    elapsed = time.monotonic() - t0
    reader.join(5)
    proc.stderr.close()
    assert rc == code, "".join(lines)
    assert elapsed < 1.0, elapsed
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
