"""Seeded scenario fuzzing (issue 13, item 4): mutated scenario files through
``mecanum simulate`` (in-process), each ending in exit 0 with finite outputs, or exit 2/3
with short lines naming real fields. The cases and the classification are those of
``benchmarks/fuzz_scenarios.py`` (which runs thousands of them with a per-case timeout)."""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]


def _fuzz():
    name = "fuzz_scenarios"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


F = _fuzz()
GOOD = {"ok", "refused-with-field", "diverged"}
WORK = Path(tempfile.mkdtemp(prefix="mecanum-fuzz-test-"))


@pytest.fixture(scope="module", autouse=True)
def _warm():
    F.warm_up(WORK)  # compile the kernels once, outside the timed examples
    F.TICK_BUDGET, F.SLOW_TICK_BUDGET = 20_000, 2_000  # short runs: >= 300 cases in seconds


@settings(
    max_examples=320,
    derandomize=True,  # seeded: the same cases every CI run
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(index=st.integers(0, 2**31 - 1))
def test_every_mutated_scenario_gets_a_clear_answer(index: int) -> None:
    outcome, detail = F.run_one(F.case(13, index), WORK)
    assert outcome in GOOD, f"case {index}: {outcome}: {detail}"


def test_the_classifier_can_fail(tmp_path: Path) -> None:
    """The check is independent of the code under test: lines that name no real field, long
    lines, an output written on refusal, non-finite metrics are all caught."""
    out = tmp_path / "out"
    assert F.classify(2, "mecanum: error: f.toml: vehicle.mass: expected ...", out, None)[0] == (
        "refused-with-field"
    )
    assert F.classify(2, "mecanum: error: f.toml: vehicle.weight: expected ...", out, None)[0] == (
        "refused-without-field"
    )
    assert F.classify(2, "mecanum: error: something went wrong", out, None)[0] == (
        "refused-without-field"
    )
    assert F.classify(2, "mecanum: error: vehicle.mass: " + "x" * 400, out, None)[0] == (
        "refused-without-field"
    )
    assert F.classify(1, "", out, None)[0] == "traceback"
    assert F.classify(3, "mecanum: error: f.toml: diverged at t = 1 s (x)", out, None)[0] == (
        "diverged"
    )
    out.mkdir()
    (out / "metrics.json").write_text('{"a": NaN}')
    (out / "log.csv").write_text("t\n0\n")
    assert F.classify(0, "", out, None)[0] == "non-finite"
    (out / "metrics.json").write_text('{"a": 1.0}')
    assert F.classify(0, "", out, None)[0] == "ok"
    assert F.classify(2, "mecanum: error: f.toml: vehicle.mass: bad", out, None)[0] == (
        "refused-without-field"  # refused, yet an output exists
    )


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"output": {"log_period": 1e308}}, "output.log_period"),
        ({"vision": {"period": 1e308}}, "vision.period"),
        ({"servo": {"q_integral": 1e300}}, "servo.q_integral"),
        ({"trajectory": {"kind": "benchmark", "v_max": 1e-300}}, "trajectory.v_max"),
        ({"vehicle": {"yaw_inertia": 1e300}}, "vehicle.yaw_inertia"),
        ({"vehicle": {"wheel_inertia": 1e-300}}, "vehicle.wheel_inertia"),
        ({"timing": {"duration": 1e12}}, "timing.duration"),
        ({"output": {"log_period": 9223372036854775807}}, "output.log_period"),
        (
            {
                "trajectory": {
                    "kind": "moves",
                    "moves": [
                        {"kind": "arc", "center": [0, 1], "sweep": 1e6, "heading": "tangent"}
                    ],
                }
            },
            "trajectory.moves",
        ),
        ({"vision": {"noise_xy": 1e200}}, "vision.noise_xy"),
        ({"encoder": {"counts_per_rev": 2**63 - 1}}, "encoder.counts_per_rev"),
        ({"faults": {"counts_per_rev": [2**63 - 1] * 4}}, "faults.counts_per_rev[0]"),
        ({"vehicle": {"mass": "x" * 1_000_000}}, "vehicle.mass"),
        ({"timing": {"duration": 86400.0, "servo_period": 1e-5}}, "timing.servo_period"),
        ({"timing": {"duration": 86400.0}, "output": {"log_period": 0.001}}, "output.log_period"),
        ({"timing": {"duration": 86400.0}, "vision": {"period": 0.001}}, "vision.period"),
    ],
)
def test_the_inputs_that_crashed_are_refused_naming_the_field(
    patch: dict, field: str, tmp_path: Path
) -> None:
    base = {
        "timing": {"duration": 1.0},
        "trajectory": {"kind": "step", "target": [0.2, 0.0, 0.0]},
    }
    data = {k: dict(v) for k, v in base.items()}
    for section, table in patch.items():
        if section == "trajectory":
            data[section] = table
        else:
            data.setdefault(section, {}).update(table)
    outcome, detail = F.run_one(data, tmp_path)
    assert outcome == "refused-with-field", detail
    assert f": {field}: " in detail, detail
    assert len(detail) < 250


def test_a_section_without_keys_takes_the_defaults(tmp_path: Path) -> None:
    data = {
        "timing": {"duration": 0.2},
        "trajectory": {"kind": "step", "target": [0.1, 0.0, 0.0]},
        "vehicle": {},
        "kalman": {},
        "faults": {},
    }
    assert F.run_one(data, tmp_path) == ("ok", "")


def test_docs_give_every_range_and_limit() -> None:
    from mecanum import scenario
    from mecanum._checks import _num
    from mecanum.params import RANGES

    text = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")
    for name, (lo, hi, unit) in RANGES.items():
        assert f"| `{name}` | [{_num(lo)}, {_num(hi)}] | {unit} |" in text, name
    for name in ("MAX_TICKS", "MAX_LOG_ROWS", "MAX_FIXES", "MAX_GLITCHES", "MAX_SLIP_SAMPLES"):
        assert f"| {getattr(scenario, name):.0e} |".replace("e+0", "e") in text, name
    assert f"| {scenario.MAX_DURATION_S:g} s (24 h) |" in text
    assert f"| {scenario.MAX_MEMORY_BYTES // 2**30} GiB |" in text


def test_a_message_naming_two_fields_names_fields() -> None:
    """``slip.offset, slip.amplitude: ...`` (a refusal of two keys together) names fields;
    a list with a key the schema lacks does not."""
    assert F.names_field("slip.offset, slip.amplitude")
    assert F.names_field("vision.period")
    assert not F.names_field("slip.offset, slip.bogus")
    assert not F.names_field("bogus")
