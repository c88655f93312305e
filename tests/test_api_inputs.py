"""Bad values given through the Python API (not a scenario file) are a MecanumError naming
the field, raised when the object is built: never a TypeError, AttributeError or
OverflowError from deep in a run, nor a wrong value taken silently."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mecanum import batch, sweep
from mecanum.errors import MecanumError
from mecanum.params import FaultParams, RectificationParams, ServoParams, VisionParams
from mecanum.scenario import Scenario
from mecanum.trajectory import step

BASE = Scenario(trajectory=step((0.1, 0.0, 0.0)), estimator="both")
DATA = {"timing": {"duration": 0.05}, "trajectory": {"kind": "step", "target": [0.1, 0, 0]}}


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: ServoParams(anti_windup="false"), "servo.anti_windup: expected true or false"),
        (lambda: RectificationParams(symptomatic=1), "rectification.symptomatic: expected true"),
        (lambda: VisionParams(period=10**400), "vision.period: expected a finite number"),
        (lambda: FaultParams(torque_limits=np.ones(4)), "faults.torque_limits: expected a list"),
        (lambda: dataclasses.replace(BASE, log_period="0.01"), "output.log_period: expected a"),
        (lambda: dataclasses.replace(BASE, slip=None), "slip: expected a SlipProfile, got None"),
        (lambda: dataclasses.replace(BASE, vision={}), "vision: expected a VisionParams"),
        (lambda: dataclasses.replace(BASE, trajectory=None), "trajectory: expected a Trajectory"),
        (lambda: dataclasses.replace(BASE, name=3), "name: expected a string"),
        (lambda: dataclasses.replace(BASE, estimator=None), "estimator.kind: expected one of"),
        (
            lambda: dataclasses.replace(BASE, calibration_out="../escaped.json"),
            "output.calibration: expected a file name",
        ),
        (
            lambda: dataclasses.replace(BASE, calibration_out="metrics.json"),
            "output.calibration: 'metrics.json' is a file of the run's output",
        ),
    ],
)
def test_a_bad_field_is_named_when_built(build, message: str) -> None:
    with pytest.raises(MecanumError) as exc:
        build()
    assert type(exc.value) is MecanumError
    assert str(exc.value).startswith(message), str(exc.value)


def test_numpy_booleans_and_a_plain_file_name_are_accepted() -> None:
    assert ServoParams(anti_windup=np.bool_(False)).anti_windup == np.False_
    assert dataclasses.replace(BASE, calibration_out="learned.json").calibration_out


def test_variants_want_lists_and_refuse_a_section_beside_its_field() -> None:
    with pytest.raises(MecanumError, match=r"vision__seed: expected a list of values, got 5"):
        batch.variants(BASE, vision__seed=5)
    with pytest.raises(MecanumError, match="expected a list of values, got 'paper'"):
        batch.variants(BASE, rectification__preventive="paper")  # not 'p', 'a', ...
    with pytest.raises(MecanumError, match="vision__seed and vision are both axes"):
        batch.variants(BASE, vision__seed=[1, 2], vision=[VisionParams()])
    seeds = [s.vision.seed for s in batch.variants(BASE, vision__seed=np.arange(3))]
    assert seeds == [0, 1, 2] and all(type(s) is int for s in seeds)


def test_run_sweep_takes_a_mapping_and_numpy_values() -> None:
    """A dict of axes, and an axis of np.arange (its int64 seeds were refused as "not an
    integer"): each row's scenario holds plain Python ints."""
    data = {**DATA, "vision": {"noise_xy": 0.01, "period": 0.02}}
    rows = sweep.run_sweep(data, {"vision.seed": np.arange(2)}, source="x", workers=1)
    assert [r.values["vision.seed"] for r in rows] == [0, 1]
    assert all(type(r.scenario["vision"]["seed"]) is int for r in rows)


@pytest.mark.parametrize(
    ("axes", "message"),
    [
        ([("vision.seed", 5)], "--set vision.seed: expected a list of values, got 5"),
        ([("vision.seed", "12")], "--set vision.seed: expected a list of values, got '12'"),
        ([("vision.seed",)], "axes: expected (section.key, values) pairs"),
        (
            [("vision.seed", range(1000)), ("encoder.seed", range(1001))],
            "--set encoder.seed: the grid would have 1,001,000 rows or more (at most 1,000,000)",
        ),
    ],
)
def test_run_sweep_names_a_bad_axis(axes, message: str) -> None:
    with pytest.raises(MecanumError) as exc:
        sweep.run_sweep(DATA, axes, source="x", workers=1)
    assert str(exc.value).startswith(message), str(exc.value)


def test_simulate_many_takes_any_iterable_of_scenarios() -> None:
    short = dataclasses.replace(BASE, timing=dataclasses.replace(BASE.timing, duration=0.05))
    results = batch.simulate_many((s for s in [short, short]), workers=1)
    assert len(results) == 2
    with pytest.raises(MecanumError, match=r"^scenarios\[1\]: expected a Scenario"):
        batch.simulate_many([short, "s.toml"], workers=1)
    with pytest.raises(MecanumError, match=r"^workers: expected an integer"):
        batch.simulate_many([short], workers="2")


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: batch.simulate_many(BASE), "scenarios: expected a list of Scenario (one: [s])"),
        (lambda: batch.simulate_many([BASE], progress=1), "progress: expected a callable"),
        (lambda: sweep.run_sweep(BASE, [("vision.seed", [1])], source="x"), "data: expected"),
        (lambda: sweep.run_sweep(None, [("vision.seed", [1])], source="x"), "data: expected"),
        (
            lambda: sweep.run_sweep(DATA, [("vision.seed", [1])], source="x", progress=1),
            "progress: expected a Reporter",
        ),
        (
            lambda: sweep.run_sweep(DATA, [("vision.seed", [1])], source="x", resume=123),
            "resume: expected an output directory or finished SweepRows, got 123",
        ),
        (
            lambda: sweep.run_sweep(DATA, [("vision.seed", [1])], source="x", resume=[{}]),
            "resume[0]: expected a SweepRow",
        ),
        (lambda: sweep.write_tables(None, [], "."), "rows: expected a list of SweepRow"),
        (lambda: sweep.write_tables([{}], [], "."), "rows[0]: expected a SweepRow"),
        (lambda: sweep.write_tables([], "vision.seed", "."), "axes: expected a list of axes"),
    ],
)
def test_a_bad_argument_of_the_batch_and_sweep_calls_is_named(call, message: str) -> None:
    """Each was a TypeError or AttributeError from inside (the audit's API fuzzer)."""
    with pytest.raises(MecanumError) as exc:
        call()
    assert str(exc.value).startswith(message), str(exc.value)


def test_simulate_names_what_is_no_scenario() -> None:
    from mecanum.sim import simulate

    for bad in ({"trajectory": {}}, None, "s.toml"):
        with pytest.raises(MecanumError, match=r"^scenario: expected a mecanum\.scenario\."):
            simulate(bad)


def test_write_tables_names_an_unknown_axis_and_a_file_in_the_way(tmp_path) -> None:
    data = {**DATA, "vision": {"noise_xy": 0.01, "period": 0.02}}
    rows = sweep.run_sweep(data, [("vision.seed", [1, 2])], source="x", workers=1)
    with pytest.raises(MecanumError, match=r"^axes: 'vision\.sede' is no axis of the rows"):
        sweep.write_tables(rows, ["vision.sede"], tmp_path)
    (tmp_path / "f").write_text("")
    with pytest.raises(MecanumError, match="is a file, expected a directory"):
        sweep.write_tables(rows, ["vision.seed"], tmp_path / "f")
    paths = sweep.write_tables(rows, ["vision.seed"], tmp_path / "new" / "dir")  # created
    assert all(p.is_file() for p in paths.values())
