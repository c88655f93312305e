"""Seeded command-line fuzzing (issue 39, item 7): every ``mecanum`` subcommand with mutated
options, in worker processes with a per-case timeout, each case ending in exit 0, a short
one-line refusal naming an option or field with nothing written, or a divergence. The cases
and the classification are those of ``benchmarks/fuzz_cli.py`` (which runs thousands)."""

from __future__ import annotations

import importlib.util
import os
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _fuzz():
    name = "fuzz_cli"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


F = _fuzz()
CHUNK = 100
"""Cases per test; three chunks (300 cases) so that pytest's workers share them."""
WARM = [argv for argv in F.WARM_UP if "compare" not in argv]  # compare: seconds, rare


@pytest.mark.parametrize("start", [0, CHUNK, 2 * CHUNK])
def test_every_fuzzed_invocation_gets_a_clear_answer(start: int) -> None:
    t0 = time.monotonic()
    counts, examples = F.run(
        CHUNK, seed=39, workers=1, timeout=120, progress=False, start=start, warm=WARM
    )
    found = {
        k: [(i, F.shown_argv(F.case(39, i)["argv"]), d[:400]) for i, d in examples[k][:5]]
        for k in F.BAD
        if counts.get(k)
    }
    assert sum(counts.values()) == CHUNK
    assert not found, f"{dict(counts)} in {time.monotonic() - t0:.0f} s: {found}"


# --------------------------------------------------------------------------- the fuzzer itself


def _run(tmp_path: Path, main, argv=("simulate", "x.toml")) -> tuple[str, str]:
    fix, run_dir = tmp_path / "fix", tmp_path / "run"
    F.make_fixtures(fix)
    try:
        return F.run_argv(list(argv), fix, run_dir, main)
    finally:
        F.unfreeze(fix)


def _say(code: int, *lines: str, out: str = ""):
    def main(argv):
        for line in lines:
            print(line, file=sys.stderr)
        if out:
            print(out)
        return code

    return main


def test_an_exception_out_of_main_is_a_traceback(tmp_path: Path) -> None:
    def main(argv):
        raise ValueError("boom")

    outcome, detail = _run(tmp_path, main)
    assert outcome == "traceback"
    assert "ValueError: boom" in detail


def test_a_printed_traceback_or_another_exit_code_is_a_traceback(tmp_path: Path) -> None:
    assert _run(tmp_path, _say(2, "Traceback (most recent call last):", "  x"))[0] == "traceback"
    assert _run(tmp_path, _say(1, "mecanum: error: --out: cannot write"))[0] == "traceback"
    assert _run(tmp_path, _say(3, "mecanum: error: no divergence named"))[0] == "traceback"


def test_a_long_line_in_a_refusal_is_caught(tmp_path: Path) -> None:
    outcome, detail = _run(tmp_path, _say(2, "mecanum: error: --out: " + "x" * 300))
    assert outcome == "long-line", detail
    assert _run(tmp_path, _say(2, "mecanum: error: --out: bad", out="y" * 201))[0] == "long-line"


def test_a_refusal_that_wrote_is_partial_output(tmp_path: Path) -> None:
    def main(argv):
        Path("out").mkdir()
        (Path("out") / "log.csv").write_text("t\n")
        print("mecanum: error: --out: refused after all", file=sys.stderr)
        return 2

    outcome, detail = _run(tmp_path, main)
    assert outcome == "partial-output", detail
    assert "$RUN/out" in detail


def test_a_refusal_that_touched_the_fixtures_is_partial_output(tmp_path: Path) -> None:
    fix = tmp_path / "fix"

    def main(argv):
        (fix / "tiny.toml").write_text("changed")
        print("mecanum: error: --out: refused", file=sys.stderr)
        return 2

    assert _run(tmp_path, main)[0] == "partial-output"
    assert "changed" not in (fix / "tiny.toml").read_text()  # the fixtures were rebuilt


def test_refusals_are_one_short_line_naming_an_option_or_field(tmp_path: Path) -> None:
    refused = [
        "mecanum: error: --out: /proc/x is not writable",
        "mecanum: error: x.toml: vision.period: expected > 0",
        "mecanum tune: error: the following arguments are required: --param",
        "mecanum: error: argument COMMAND: invalid choice: 'x'",
    ]
    for line in refused:
        assert _run(tmp_path, _say(2, line)) == ("refused", line), line
    usage = _say(2, "usage: mecanum [-h] [--version]", "    [-q] COMMAND", refused[2])
    assert _run(tmp_path, usage)[0] == "refused"  # argparse's usage block is not counted
    unclear = [
        _say(2, "mecanum: error: something went wrong"),
        _say(2, refused[0], refused[1]),
        _say(2),
        _say(2, "sweep [....] 0/3", refused[0]),
        _say(2, refused[0], out="kernel cache: /x"),
    ]
    for main in unclear:
        assert _run(tmp_path, main)[0] == "refused-unclear"


def test_ok_and_diverged(tmp_path: Path) -> None:
    assert _run(tmp_path, _say(0, "x" * 500)) == ("ok", "")  # long lines are fine on success
    line = "mecanum: error: x.toml: diverged at t = 1.5 s (the state turned non-finite)"
    assert _run(tmp_path, _say(3, line)) == ("diverged", line)


def _sleepy(argv):
    time.sleep(60)
    return 0


def _crash(argv):
    os._exit(7)


@pytest.mark.parametrize(("main", "outcome"), [(_sleepy, "hang"), (_crash, "traceback")])
def test_the_workers_catch_hangs_and_crashes(main, outcome) -> None:
    counts, examples = F.run(2, seed=0, workers=1, timeout=1.0, progress=False, warm=(), main=main)
    assert counts == {outcome: 2}, examples


def test_every_subcommand_of_the_parser_is_fuzzed() -> None:
    from mecanum import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    commands = {F.case(5, i)["command"] for i in range(300)}
    assert commands == set(sub.choices)
    assert F.case(5, 17) == F.case(5, 17)  # seeded
    argvs = [" ".join(F.case(5, i)["argv"]) for i in range(10000)]
    needles = ("0:99999999999999999999", "/proc/", "--relative-to", "--estimator ,")
    for needle in (*needles, "=1:1000001", "--bogus"):
        assert any(needle in a for a in argvs), needle
