"""Refusals that name the real key or option in one short line, ``--out`` checked by asking
the operating system, and an OS error that names its file (issue: bad input, second round)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from mecanum import _checks, cli

SRC = Path(__file__).resolve().parents[1] / "src"

BASE = """\
name = "m"

[timing]
duration = 0.3

[trajectory]
kind = "step"
target = [0.1, 0.0, 0.0]
"""


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 2) -> str:
    assert cli.main(argv) == code
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert len(lines[0]) <= 200, lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("slip", "needle"),
    [
        (  # decreasing times: was a numpy overflow warning and "slip.times"
            'kind = "table"\ntable = [[1e308, 0, 0, 0, 0], [-1e308, 0, 0, 0, 0]]',
            "slip.table: expected non-decreasing times (the first column), row 2 at -1e+308 s "
            "comes after row 1 at 1e+308 s",
        ),
        (
            'kind = "table"\ntable = [[0, 0, 0, 0, 0], [5, 0, 1.5, 0, 0]]',
            "slip.table: expected |s| < 1 on every wheel, row 2 wheel 2 is 1.5",
        ),
        (
            'kind = "sine"\noffset = [0.5, 0, 0, 0]\namplitude = [0.6, 0, 0, 0]\n'
            "period = [1, 1, 1, 1]",
            "slip.offset, slip.amplitude: expected |s| < 1 (|offset| + |amplitude|) on every "
            "wheel, wheel 1 is 1.1",
        ),
        (
            'kind = "step"\ntime = 1\nbefore = [0, 0, 0, 0]\nafter = [0, 0, 0, -1]',
            "slip.after: expected |s| < 1 on every wheel, wheel 4 is -1",
        ),
        (
            'kind = "constant"\nvalues = [0.1, 0.1, 1.0, 0.1]',
            "slip.values: expected |s| < 1 on every wheel, wheel 3 is 1",
        ),
    ],
)
def test_slip_refusals_name_the_key_of_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slip: str, needle: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(f"{BASE}\n[slip]\n{slip}\n")
    with _no_warnings():
        line = _one_line(capsys, ["simulate", str(path), "--out", str(tmp_path / "o")])
    assert line.startswith("mecanum: error: /") and line.endswith(f".toml: {needle}"), line
    assert not (tmp_path / "o").exists()


class _no_warnings:
    """Fail on any warning inside the block (an overflow warning was printed before)."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)


def test_model_period_errors_name_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_line(capsys, ["model", "--period", "0.5"])
    assert line.startswith("mecanum: error: --period: no torque weight keeps every servo pole")


@pytest.mark.parametrize(
    ("speedup", "needle"),
    [
        # 0.3 s at 12 frames/s, 1e-3 simulated s per s: 0.3 / (1e-3 / 12) + 1 frames
        ("1e-3", "--speedup 0.001 at --fps 12 needs 3,601 frames"),
        ("1e-300", "--speedup: expected 0.001 to 1e+09"),  # printed 300 digits of frames
        ("4.9e-324", "--speedup: expected 0.001 to 1e+09"),  # was a ZeroDivisionError
    ],
)
def test_speedup_refusals_print_bounded_numbers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], speedup: str, needle: str
) -> None:
    pytest.importorskip("matplotlib")
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    gif = tmp_path / "a.gif"
    line = _one_line(capsys, ["animate", str(path), "--out", str(gif), "--speedup", speedup])
    assert needle in line and not gif.exists()


def test_fit_line_cuts_the_longest_word_first() -> None:
    path = "/data/" + "d" * 400 + "/run.toml"
    line = cli.fit_line(f"{path}: vision.period: expected a positive number, got -1")
    assert len(line) == 200 and line.endswith(": vision.period: expected a positive number, got -1")
    assert line.startswith("/data/ddd") and "...ddd" in line
    assert cli.fit_line("x" * 10) == "x" * 10
    many = " ".join(["abcdefgh"] * 40)  # no long word nor part: the middle is cut
    cut = cli.fit_line(many)
    assert len(cut) == 200 and cut == many[:98] + "..." + many[-99:]
    row = "tune {'file': 'short', 'estimator': 'symptomatic', 'vision.period': 2.0, 'a.b': 1.0}"
    line = f"{row}: a.b: unknown key (one of the 27 keys of [a] in docs/scenario.md) " + "x " * 40
    cut = cli.fit_line(line + "(and 1 more rows)")  # the row's values are cut, not the end
    assert len(cut) <= 200 and cut.endswith("(and 1 more rows)") and ": a.b: unknown key" in cut


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "---out", "x" * 5000],  # argparse echoed unknown arguments whole
        ["animate", "s.toml", "--out", "a.gif", "--max-frames", "9" * 5000],
        ["model", "/tmp/" + "s" * 5000 + ".toml"],  # the file name as the error's prefix
    ],
)
def test_usage_errors_and_long_paths_fit_one_line(
    capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if "error:" in ln]
    assert len(errors) == 1 and len(errors[0]) <= 200, errors
    assert all(len(ln) <= 200 for ln in err)


def test_an_existing_out_directory_that_cannot_be_replaced_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An existing --out whose entries cannot be replaced (an immutable directory: even root
    is refused) is refused up front, not after the run."""
    import tempfile

    import mecanum.sim

    out = tmp_path / "run"
    out.mkdir()
    real = tempfile.mkdtemp

    def refuse_inside(*args: object, dir: object = None, **kwargs: object) -> str:
        if dir is not None and Path(str(dir)) == out:
            raise PermissionError(1, "Operation not permitted")
        return real(*args, dir=dir, **kwargs)

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    path = tmp_path / "s.toml"
    path.write_text(BASE)
    monkeypatch.setattr(tempfile, "mkdtemp", refuse_inside)
    monkeypatch.setattr(mecanum.sim, "simulate", never)
    line = _one_line(capsys, ["simulate", str(path), "--out", str(out)])
    assert line.startswith("mecanum: error: --out: /") and line.endswith(
        "/run: cannot replace the existing directory (Operation not permitted)"
    ), line


def test_a_sweep_without_axes_names_the_file_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(BASE + "\n[colour]\nred = 1\n")
    line = _one_line(capsys, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert line.startswith(f"mecanum: error: {path}: colour: unknown section"), line


@pytest.mark.parametrize("parent", ["/proc", "/sys"])
def test_out_on_a_special_file_system_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], parent: str
) -> None:
    if not Path(parent).is_dir():
        pytest.skip(f"no {parent} here")
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    out = f"{parent}/mecanum-x"
    line = _one_line(capsys, ["simulate", str(path), "--out", out])
    assert line.startswith(f"mecanum: error: --out: {out}: cannot write in {parent} (")


def test_out_probe_asks_the_os(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The mode bits say yes, the file system says no (a read-only mount): refused up front,
    naming --out, and nothing ran."""
    import tempfile

    import mecanum.sim

    def refuse(*args: object, **kwargs: object) -> str:
        raise OSError(30, "Read-only file system")

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    path = tmp_path / "s.toml"
    path.write_text(BASE)
    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    monkeypatch.setattr(mecanum.sim, "simulate", never)
    out = tmp_path / "ro" / "run"
    line = _one_line(capsys, ["simulate", str(path), "--out", str(out)])
    assert line.startswith("mecanum: error: --out: /") and "/run: cannot write in /" in line
    assert line.endswith(" (Read-only file system)"), line
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".mecanum-probe")]


def test_a_long_out_path_is_shortened_in_messages(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if not Path("/proc").is_dir():
        pytest.skip("no /proc here")
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    out = "/proc/" + "d" * 150 + "/x"
    line = _one_line(capsys, ["simulate", str(path), "--out", out])
    assert line.startswith("mecanum: error: --out: /proc/ddd") and "...ddd" in line


def _limit_file_size() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="no file-size limit here")
def test_a_full_disk_names_the_file(tmp_path: Path) -> None:
    """``ulimit -f``: the write of log.csv fails (EFBIG); the message names log.csv in --out
    (not the temporary directory) and nothing is published."""
    path = tmp_path / "s.toml"
    path.write_text(BASE.replace("duration = 0.3", "duration = 5.0"))
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.run(
        [sys.executable, "-m", "mecanum", "simulate", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=_limit_file_size,
        timeout=600,
    )
    assert proc.returncode == cli.EXIT_IO, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last == f"mecanum: error: {out}/log.csv: File too large", proc.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_short_int_bounds_its_digits() -> None:
    assert _checks.short_int(999_999) == "999,999"
    assert _checks.short_int(10**20) == "1.0e+20"
    assert _checks.short_int(10**400) == "more than 1e308"
    assert len(_checks.short_int(-(10**400))) <= 24


@pytest.mark.parametrize("docs", ["x" * 5000, "/proc/mecanum-docs"])
def test_reproduce_docs_directory_is_checked_before_the_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    docs: str,
) -> None:
    """A name the file system refuses (it ran the whole benchmark, then exited 1 with "File
    name too long") or a directory the OS does not let us write in: refused up front."""
    if docs.startswith("/proc") and not Path("/proc").is_dir():
        pytest.skip("no /proc here")
    pytest.importorskip("matplotlib")
    import mecanum.sim

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(mecanum.sim, "simulate", never)
    monkeypatch.chdir(tmp_path)
    line = _one_line(capsys, ["reproduce", "--out", str(tmp_path / "r"), "--docs", docs])
    assert line.startswith("mecanum: error: --docs: ")
    assert not (tmp_path / "r").exists()


def test_precompile_refuses_a_bad_scenario_before_compiling(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It printed its cache and every Controller it compiled before the refusal."""
    assert cli.main(["precompile", str(tmp_path / "missing.toml")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().endswith("missing.toml: no such scenario file")
    assert len(captured.err.strip().splitlines()) == 1


def test_a_gif_path_too_long_in_all_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Short names, a path of 5000 characters: it ran, then exited 1 (File name too long)."""
    pytest.importorskip("matplotlib")
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    gif = str(tmp_path) + "/d" * 2500 + "/a.gif"
    line = _one_line(capsys, ["animate", str(path), "--out", gif])
    assert line.startswith("mecanum: error: --out: ") and "too long a path" in line


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "s.toml", "--out=--"],  # argparse handed over [] for "--": a TypeError
        ["animate", "s.toml", "--out=--"],
        ["sweep", "s.toml", "--set=--", "--out", "o"],
        ["tune", "s.toml", "--param", "a.b=1", "--over", "c.d=1", "--set=--", "--out", "o"],
    ],
)
def test_an_option_given_the_double_dash_is_a_usage_error(
    capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith("expected one value, got '--'"), err
    assert "Traceback" not in "\n".join(err)


def test_a_wpilib_sweep_without_the_kinematic_plant_is_refused_up_front(tmp_path, capsys) -> None:
    """``compare --sweep-wpilib`` scores WPILib's settings against the kinematic plant's
    oracle: with ``--plant`` leaving that plant out it was a KeyError traceback after every
    run (fuzz_cli seed 23, case 6810); now one line naming both options, nothing run."""
    pytest.importorskip("wpimath")
    from mecanum import cli

    out = tmp_path / "cmp"
    argv = ["compare", "--out", str(out), "--sweep-wpilib", "--plant", "traction,traction"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sweep-wpilib" in err[0] and "--plant" in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("command", ["replay", "calibrate"])
def test_a_bad_mapping_file_names_the_map_option(tmp_path, capsys, command) -> None:
    """A ``--map`` that cannot be read or is not a mapping file: one line naming ``--map``
    (it named only the path given, ``-0: cannot be read``; fuzz_cli seed 29, case 34)."""
    out = ["--out", str(tmp_path / ("o" if command == "replay" else "c.json"))]
    log = tmp_path / "d.csv"
    log.write_text("t\n")
    assert cli.main([command, str(log), *out, "--map", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mecanum: error: --map: "), err
