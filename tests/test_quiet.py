"""``--quiet``: no progress lines or bars on stderr; errors, warnings and the result lines
on stdout stay."""

from __future__ import annotations

import os
import subprocess
import sys
import types
import warnings
from pathlib import Path

import pytest

from mecanum import _jit, cli
from mecanum.errors import MecanumWarning
from mecanum.progress import Reporter, as_reporter

ROOT = Path(__file__).resolve().parents[1]

SHORT = """\
name = "quiet_step"

[timing]
duration = 0.5

[trajectory]
kind = "step"
target = [0.05, 0.0, 0.0]

[estimator]
kind = "both"
"""


def _fake_reproduce(monkeypatch: pytest.MonkeyPatch, seen: list) -> None:
    def run(out_dir, *, quick: bool = False, progress=None) -> Path:
        seen.append(progress)
        rep = as_reporter(progress)
        rep.say("reproduce working")
        with rep.bar(3, "figures") as bar:
            for _ in range(3):
                bar.step()
        warnings.warn("a warning the user must see", MecanumWarning, stacklevel=1)
        return Path(out_dir) / "report.md"

    mod = types.ModuleType("mecanum.reproduce")
    mod.run = run  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "mecanum.reproduce", mod)


@pytest.mark.parametrize(
    "args",
    [
        ["--quiet", "reproduce", "--out", "{out}"],
        ["-q", "reproduce", "--out", "{out}"],
        ["reproduce", "--out", "{out}", "--quiet"],
    ],
)
def test_quiet_silences_lines_and_bars_not_warnings_or_results(
    args, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list = []
    _fake_reproduce(monkeypatch, seen)
    out = str(tmp_path / "r")
    assert cli.main([a.format(out=out) for a in args]) == 0
    cap = capsys.readouterr()
    assert isinstance(seen[0], Reporter) and seen[0].quiet
    assert "working" not in cap.err and "figures" not in cap.err
    assert cap.err == "mecanum: warning: a warning the user must see\n"
    assert cap.out == f"report: {Path(out) / 'report.md'}\n"


def test_without_quiet_the_progress_is_shown(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list = []
    _fake_reproduce(monkeypatch, seen)
    assert cli.main(["reproduce", "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert isinstance(seen[0], Reporter) and not seen[0].quiet
    assert "reproduce working" in err and "figures [" in err and "3/3" in err
    assert "mecanum: warning: a warning the user must see" in err


def test_quiet_simulate_has_an_empty_stderr(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The compiling notice is progress: shown on a cold cache, silenced by --quiet."""
    monkeypatch.setattr(_jit, "cache_is_warm", lambda: False)
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    assert cli.main(["simulate", str(scenario), "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    assert "compiling kernels" in cap.err and "quiet_step" in cap.out
    assert cli.main(["--quiet", "simulate", str(scenario), "--out", str(tmp_path / "b")]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "quiet_step" in cap.out and "wrote" in cap.out


def test_quiet_keeps_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace('kind = "both"', 'kind = "nonsense"'))
    assert cli.main(["--quiet", "simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mecanum: error: ") and "estimator" in err


def test_quiet_short_command_in_a_process_writes_nothing_on_stderr(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "mecanum",
            "--quiet",
            "simulate",
            str(scenario),
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0 and res.stderr == ""
    assert "quiet_step" in res.stdout and (tmp_path / "run" / "fixes.csv").exists()
