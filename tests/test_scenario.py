"""Scenario files: schema, validation (every problem reported), loading and the TOML writer."""

from __future__ import annotations

import math
import pickle
import re
import tomllib
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum import slip
from mecanum.errors import MecanumError
from mecanum.params import (
    EncoderParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
)
from mecanum.scenario import (
    ESTIMATORS,
    SECTIONS,
    SLIP_KINDS,
    Scenario,
    ScenarioError,
    dumps,
    from_dict,
    load,
    loads,
)
from mecanum.trajectory import Limits, benchmark

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))
DOCS = ROOT / "docs" / "scenario.md"
STEP = {"kind": "step", "target": [1.0, 0.0, 0.0]}


def problems_of(data: dict) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        from_dict(data)
    return info.value.problems


# --------------------------------------------------------------------------- examples


def test_there_are_examples() -> None:
    names = {p.stem for p in EXAMPLES}
    assert {
        "benchmark_noslip_oracle",
        "benchmark_constant_odometry",
        "step_constant_odometry",
        "step_symptomatic_tf4",
        "step_both_tf4",
        "step_both_tf7",
        "benchmark_varying_both",
        "benchmark_constant_oracle",
        "benchmark_constant_symptomatic",
        "benchmark_constant_preventive_paper",
        "benchmark_constant_preventive_per_wheel",
        "benchmark_constant_both",
        "benchmark_varying_realistic_both",
    } <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_loads(path: Path) -> None:
    sc = load(path)
    assert isinstance(sc, Scenario)
    assert sc.name == path.stem
    assert path.read_text().startswith("# "), "each example starts with what it reproduces"


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_dumps_round_trips_every_example(path: Path) -> None:
    data = tomllib.loads(path.read_text())
    text = dumps(data)
    assert tomllib.loads(text) == data
    assert from_dict(tomllib.loads(text)).name == load(path).name


def test_step_examples_follow_the_paper() -> None:
    tf4 = load(ROOT / "examples" / "step_both_tf4.toml")
    tf7 = load(ROOT / "examples" / "step_both_tf7.toml")
    for sc in (tf4, tf7):
        assert sc.estimator == "rectified"
        assert sc.duration == 30.0
        assert sc.position.speed_limit == 0.4
        assert sc.effective_rectification().symptomatic
        assert sc.effective_rectification().preventive == "paper"
        np.testing.assert_array_equal(sc.slip.at(3.0), [0.05] * 4)
        np.testing.assert_array_equal(sc.trajectory.sample(1.0)[0], [1.0, 0.0, 0.0])
    assert tf4.rectification.lowpass_time_constant == 4.0
    assert tf7.rectification.lowpass_time_constant == 7.0
    real = load(ROOT / "examples" / "benchmark_varying_realistic_both.toml")
    assert real.vision == VisionParams(
        latency=0.1,
        noise_xy=0.01,
        noise_heading=0.00873,
        dropout=0.1,
        outliers=0.02,
        outlier_size=0.5,
        seed=1,
    )


# --------------------------------------------------------------------------- defaults


def test_only_a_trajectory_gives_the_defaults() -> None:
    sc = from_dict({"trajectory": {"kind": "benchmark"}})
    assert sc.name == "scenario"
    assert sc.vehicle == VehicleParams()
    assert sc.timing == TimingParams()
    assert sc.servo == ServoParams()
    assert sc.position == PositionParams()
    assert sc.encoder == EncoderParams()
    assert sc.vision == VisionParams()
    assert sc.rectification == RectificationParams()
    assert sc.estimator == "odometry"
    assert sc.log_period == 0.01
    np.testing.assert_array_equal(sc.slip.values, slip.none().values)
    assert sc.trajectory.duration == pytest.approx(benchmark().duration, abs=1e-12)
    assert sc.duration == pytest.approx(benchmark().duration + 5.0, abs=1e-12)


def test_types_are_converted() -> None:
    sc = from_dict(
        {
            "trajectory": {"kind": "benchmark", "a_max": 1},
            "vehicle": {"mass": 80},
            "position": {"kp": [1, 2, 3]},
            "servo": {"design": "poles", "poles": [0.9, 0.8]},
            "timing": {"duration": 10},
        }
    )
    assert sc.vehicle.mass == 80.0 and type(sc.vehicle.mass) is float
    assert sc.position.kp == (1.0, 2.0, 3.0) and isinstance(sc.position.kp, tuple)
    assert sc.servo.poles == (0.9, 0.8) and isinstance(sc.servo.poles, tuple)
    assert sc.timing.duration == 10.0
    assert sc.trajectory.moves[0].limits == Limits(a_max=1.0)


def test_moves_trajectory() -> None:
    sc = from_dict(
        {
            "trajectory": {
                "kind": "moves",
                "start": [1.0, 0.0, 0.0],
                "moves": [
                    {"kind": "line", "to": [2.0, 0.0], "heading": "tangent"},
                    {"kind": "rotate", "to": math.pi / 2},
                ],
            }
        }
    )
    end, _ = sc.trajectory.sample(sc.trajectory.duration)
    np.testing.assert_allclose(end, [2.0, 0.0, math.pi / 2], atol=1e-12)


@pytest.mark.parametrize("kind", sorted(SLIP_KINDS))
def test_every_slip_kind_builds(kind: str) -> None:
    four = [0.01, 0.02, 0.03, 0.04]
    keys = {
        "constant": {"values": four},
        "table": {"table": [[0.0, *four], [5.0, 0.0, 0.0, 0.0, 0.0]]},
        "sine": {"offset": four, "amplitude": four, "period": [1, 2, 3, 4]},
        "step": {"time": 1.0, "before": four, "after": [0.0] * 4},
        "random": {"mean": four, "sigma": [0.01] * 4, "time_constant": 2.0, "seed": 3},
    }.get(kind, {})
    sc = from_dict(
        {"trajectory": STEP, "timing": {"duration": 4.0}, "slip": {"kind": kind, **keys}}
    )
    s = sc.slip.at(np.linspace(0.0, 4.0, 9))
    assert s.shape == (9, 4) and np.all(np.abs(s) < 1.0)
    if kind == "random":  # covers the scenario duration, seeded
        assert sc.slip.times[-1] >= 4.0
        again = from_dict(
            {"trajectory": STEP, "timing": {"duration": 4.0}, "slip": {"kind": kind, **keys}}
        )
        np.testing.assert_array_equal(sc.slip.values, again.slip.values)


def test_constant_slip_without_values_is_the_benchmark_one() -> None:
    sc = from_dict({"trajectory": STEP, "slip": {"kind": "constant"}})
    np.testing.assert_array_equal(sc.slip.at(1.0), slip.scenario("constant").at(1.0))


def test_every_estimator_name_is_accepted() -> None:
    for name in ESTIMATORS:
        assert from_dict({"trajectory": STEP, "estimator": {"kind": name}}).estimator == name


# --------------------------------------------------------------------------- problems


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"frobnicate": {}}, "frobnicate: unknown section"),
        ({"slip": {"kind": "constant", "valuez": [0.1] * 4}}, "slip.valuez: unknown key"),
        ({"vehicle": {"masss": 1.0}}, "vehicle.masss: unknown key"),
        ({"vehicle": {"mass": "heavy"}}, "vehicle.mass: expected a number"),
        ({"vehicle": {"mass": True}}, "vehicle.mass: expected a number"),
        ({"vehicle": {"mass": -1}}, "vehicle.mass: expected a positive number, got -1"),
        ({"slip": {"kind": "bumpy"}}, "slip.kind: expected one of"),
        ({"timing": {"position_period": 0.0015}}, "timing.position_period: expected an integer"),
        ({"encoder": {"counts_per_rev": 1.5}}, "encoder.counts_per_rev: expected an integer"),
        ({"rectification": {"symptomatic": 1}}, "rectification.symptomatic: expected true"),
        ({"estimator": {"kind": "magic"}}, "estimator.kind: expected one of"),
        ({"position": {"kp": 3.0}}, "position.kp: expected a list of numbers"),
        ({"servo": {"poles": [0.5, "x"]}}, "servo.poles[1]: expected a number"),
        ({"vision": {"period": 2.0005}}, "vision.period: expected an integer multiple"),
        ({"output": {"log_period": 0.015}}, "output.log_period: expected an integer multiple"),
        ({"output": {"log_period": -1}}, "output.log_period: expected a number >= 0"),
        ({"vehicle": 3}, "vehicle: expected a table"),
        ({"name": 7}, "name: expected a string"),
        ({"slip": {"kind": "step", "time": 1.0, "before": [0.0] * 4}}, "slip.after: missing"),
        ({"trajectory": {"kind": "step"}}, "trajectory.target: missing"),
        ({"trajectory": {"kind": "step", "target": [1, 0]}}, "trajectory.target: expected"),
        ({"trajectory": {"kind": "benchmark", "v_max": 0}}, "trajectory.v_max: expected a"),
        (
            {"trajectory": {"kind": "moves", "moves": [{"kind": "jump"}]}},
            "trajectory.moves[0].kind: expected one of",
        ),
        ({"trajectory": {"kind": "circle"}}, "trajectory.kind: expected one of"),
    ],
)
def test_one_problem_one_line_naming_the_field(data: dict, field: str) -> None:
    data = {"trajectory": STEP, **data}
    problems = problems_of(data)
    assert len(problems) == 1, problems
    assert problems[0].startswith(field), problems


def test_missing_trajectory() -> None:
    assert problems_of({}) == [
        "trajectory: missing section (expected [trajectory] with kind = "
        "'benchmark' | 'step' | 'moves')"
    ]


def test_unknown_key_lists_the_expected_keys() -> None:
    (line,) = problems_of({"trajectory": STEP, "slip": {"kind": "constant", "valuez": 1}})
    assert line == (
        "slip.valuez: unknown key (expected one of: kind, values, lateral, yaw, reverse, patch)"
    )
    (line,) = problems_of({"trajectory": STEP, "vehicle": {"weight": 1}})
    expected = ", ".join(f.name for f in fields(VehicleParams))
    assert line == f"vehicle.weight: unknown key (expected one of: {expected})"


def test_all_problems_are_reported() -> None:
    data = {
        "name": "broken",
        "colour": "red",  # 1
        "vehicle": {"mass": -1, "yaw_inertia": 0, "wheel_radius": "big", "wheels": 4},  # 2-5
        "timing": {"position_period": 0.0015},  # 6
        "vision": {"period": -3, "dropout": 2.0},  # 7-8
        "rectification": {"kappa_min": 1.5, "preventive": "maybe"},  # 9-10
        "trajectory": {"kind": "step", "target": [1.0, 0.0, 0.0], "v_max": -1},  # 11
        "slip": {"kind": "constant", "valuez": [0.1] * 4},  # 12
        "estimator": {"kind": "magic"},  # 13
    }
    problems = problems_of(data)
    assert len(problems) == 13, "\n".join(problems)
    for field in (
        "colour",
        "vehicle.mass",
        "vehicle.yaw_inertia",
        "vehicle.wheel_radius",
        "vehicle.wheels",
        "timing.position_period",
        "vision.period",
        "vision.dropout",
        "rectification.kappa_min",
        "rectification.preventive",
        "trajectory.v_max",
        "slip.valuez",
        "estimator.kind",
    ):
        assert sum(p.startswith(field) for p in problems) == 1, (field, problems)


def test_consequences_of_a_bad_value_are_not_reported() -> None:
    # period -1 is the problem; latency 3.5 would only clash with the default period
    problems = problems_of({"trajectory": STEP, "vision": {"period": -1, "latency": 3.5}})
    assert problems == ["vision.period: expected a positive number, got -1"]
    problems = problems_of({"trajectory": STEP, "servo": {"design": "poles", "poles": ["a"]}})
    assert problems == ["servo.poles[0]: expected a number, got 'a'"]


def test_scenario_error() -> None:
    err = ScenarioError(["a.b: bad", "c.d: worse"], "f.toml")
    assert str(err) == "a.b: bad\nc.d: worse"
    assert isinstance(err, MecanumError) and isinstance(err, ValueError)
    back = pickle.loads(pickle.dumps(err))
    assert back.problems == err.problems and back.source == "f.toml"


def test_error_source_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text('[trajectory]\nkind = "step"\ntarget = [1.0, 0.0, 0.0]\n[vehicle]\nmass = -1\n')
    with pytest.raises(ScenarioError) as info:
        load(p)
    assert info.value.source == str(p)
    assert info.value.problems == ["vehicle.mass: expected a positive number, got -1"]


# --------------------------------------------------------------------------- load


def test_load_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError) as info:
        load(p)
    assert len(info.value.problems) == 1
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def test_load_bad_toml_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[trajectory]\nkind = step\ntarget = [1.0, 0.0, 0.0]\n")
    with pytest.raises(ScenarioError) as info:
        load(p)
    (line,) = info.value.problems
    assert str(p) in line and "invalid TOML" in line
    assert re.search(r"line 2\b", line)


def test_load_not_utf8(tmp_path: Path) -> None:
    p = tmp_path / "latin.toml"
    p.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError) as info:
        load(p)
    assert len(info.value.problems) == 1 and str(p) in str(info.value)


def test_loads() -> None:
    sc = loads('name = "x"\n[trajectory]\nkind = "benchmark"\n')
    assert sc.name == "x"
    with pytest.raises(ScenarioError, match="<string>: invalid TOML"):
        loads("[trajectory\n")


def test_name_defaults_to_file_stem(tmp_path: Path) -> None:
    p = tmp_path / "my_run.toml"
    p.write_text('[trajectory]\nkind = "benchmark"\n')
    assert load(p).name == "my_run"


# --------------------------------------------------------------------------- dumps


def test_dumps_layout() -> None:
    data = {
        "trajectory": {
            "kind": "moves",
            "start": [0.0, 0.0, 0.0],
            "moves": [
                {"kind": "line", "to": [1.0, 0.0], "heading": "tangent"},
                {
                    "kind": "path",
                    "heading": 0.5,
                    "pieces": [
                        {"kind": "line", "to": [2.0, 0.0]},
                        {"kind": "arc", "center": [2.0, 1.0], "sweep": math.pi / 2},
                    ],
                },
            ],
        },
        "name": 'a "quoted"\nname',
        "slip": {"kind": "table", "table": [[0.0, 0.1, 0.1, 0.1, 0.1], [1, 0, 0, 0, 0]]},
        "vision": {"enabled": False, "seed": 3},
        "servo": {"poles": []},
        "x": {"y": {"z": 1e-300, "w": -0.0}},
        "special": {"inf": math.inf, "ninf": -math.inf},
    }
    text = dumps(data)
    assert text.startswith("name = ")  # top-level scalars first
    assert "[[trajectory.moves]]" in text
    assert "[[trajectory.moves.pieces]]" in text
    assert tomllib.loads(text) == data
    sc = from_dict({k: v for k, v in tomllib.loads(text).items() if k == "trajectory"})
    assert sc.trajectory.duration > 0.0


def test_dumps_nan() -> None:
    back = tomllib.loads(dumps({"a": {"b": math.nan}}))
    assert math.isnan(back["a"]["b"])


def test_dumps_numpy_and_tuples() -> None:
    data = {"position": {"kp": (np.float64(1.5), 2, 3.0)}, "encoder": {"seed": np.int64(4)}}
    assert tomllib.loads(dumps(data)) == {"position": {"kp": [1.5, 2, 3.0]}, "encoder": {"seed": 4}}


def test_dumps_rejects_what_toml_cannot_hold() -> None:
    with pytest.raises(TypeError):
        dumps({"a": {"b": None}})
    with pytest.raises(TypeError):
        dumps({"a": {1: 2}})


_keys = st.text(st.characters(codec="utf-8"), min_size=1, max_size=8)
_scalars = (
    st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False)
    | st.text(st.characters(codec="utf-8"), max_size=12)
)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_keys, inner, max_size=3),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(_keys, _values, max_size=5))
def test_dumps_round_trips_any_toml_data(data: dict) -> None:
    assert tomllib.loads(dumps(data)) == data


# --------------------------------------------------------------------------- docs


def _toml_default(value: object) -> str:
    return dumps({"v": value}).removeprefix("v = ").strip()


def test_docs_list_every_key_with_its_default() -> None:
    text = DOCS.read_text()
    sections = {
        "vehicle": VehicleParams,
        "timing": TimingParams,
        "servo": ServoParams,
        "position": PositionParams,
        "encoder": EncoderParams,
        "vision": VisionParams,
        "rectification": RectificationParams,
        "trajectory": Limits,
    }
    for name in SECTIONS[1:]:
        assert f"## `[{name}]`" in text, name
    for name, cls in sections.items():
        body = text.split(f"## `[{name}]`", 1)[1].split("\n## ", 1)[0]
        for f in fields(cls):
            rows = [ln for ln in body.splitlines() if ln.startswith(f"| `{f.name}` |")]
            assert len(rows) == 1, (name, f.name)
            if f.default is not MISSING and f.default is not None:
                assert f"`{_toml_default(f.default)}`" in rows[0], (name, f.name, f.default)
    for estimator in ESTIMATORS:
        assert f'`"{estimator}"`' in text, estimator
    for kind in SLIP_KINDS:
        assert f'`"{kind}"`' in text, kind
    assert "code **2**" in text


def test_docs_moves_example_loads() -> None:
    text = DOCS.read_text()
    block = next(b for b in text.split("```toml")[1:] if "[[trajectory.moves]]" in b)
    toml = "[trajectory]\nkind = 'moves'\n" + block.split("```")[0].replace("\n  ", "\n")
    sc = from_dict(tomllib.loads(toml))
    assert len(sc.trajectory.moves) == 4


@pytest.mark.parametrize(
    ("plant", "ignored"),
    [
        ({"friction": 0.3}, ["friction"]),
        (
            {"kind": "kinematic", "cog_height": 0.2, "creep_speed": 0.02},
            ["cog_height", "creep_speed"],
        ),
        ({"kind": "mujoco", "friction": 0.3, "cog_height": 0.2}, ["cog_height"]),
        ({"kind": "traction", "friction": 0.3, "cog_height": 0.2}, []),
    ],
)
def test_a_plant_key_its_kind_does_not_use_is_a_warning(plant, ignored) -> None:
    """``friction = 0.3`` on the default (kinematic) plant changed nothing, silently."""
    import warnings

    from mecanum.errors import MecanumWarning
    from mecanum.scenario import from_dict

    data = {"trajectory": {"kind": "step", "target": [0.1, 0, 0]}, "plant": plant}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from_dict(data)
    got = [str(w.message) for w in caught if issubclass(w.category, MecanumWarning)]
    kind = plant.get("kind", "kinematic")
    assert got == [f"plant.{k}: the {kind} plant does not use it (it is ignored)" for k in ignored]
