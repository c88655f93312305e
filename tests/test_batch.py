"""Batches of scenarios: same results as one at a time, sweeps, the sweep command."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mecanum import MecanumError, TimingParams, cli, slip, trajectory
from mecanum.batch import parse_axis, simulate_many, sweep_data, variants
from mecanum.scenario import Scenario
from mecanum.sim import simulate

BASE = Scenario(
    trajectory=trajectory.step((0.5, 0.2, 0.3)),
    estimator="both",
    slip=slip.scenario("uneven"),
    timing=TimingParams(duration=7.0),
    name="base",
)


def test_batch_on_threads_equals_one_at_a_time():
    scs = variants(BASE, slip=[slip.constant((s, s, s, s)) for s in (0.0, 0.03, 0.06, 0.09)])
    batch = simulate_many(scs, workers=2)
    for sc, r in zip(scs, batch, strict=True):
        one = simulate(sc)
        assert r.scenario.name == sc.name
        assert r.metrics == one.metrics
        assert (r.log == one.log).all()


def test_variants_are_the_cartesian_product_and_named():
    scs = variants(BASE, vision__seed=range(3), rectification__lowpass_time_constant=[2.0, 4.0])
    assert len(scs) == 6
    assert [s.name for s in scs] == [f"base-{k}" for k in range(6)]
    assert {(s.vision.seed, s.rectification.lowpass_time_constant) for s in scs} == {
        (a, b) for a in range(3) for b in (2.0, 4.0)
    }
    with pytest.raises(MecanumError, match="no field"):
        variants(BASE, vision__sead=[1])


def test_parse_axis():
    assert parse_axis("vision.seed=0:3") == ("vision.seed", [0, 1, 2])
    assert parse_axis("rectification.lowpass_time_constant=2, 4.5") == (
        "rectification.lowpass_time_constant",
        [2, 4.5],
    )
    assert parse_axis('rectification.preventive="off","paper"')[1] == ["off", "paper"]
    assert parse_axis("slip.values=[0.1, 0.1, 0.1, 0.1],[0, 0, 0, 0]")[1][1] == [0, 0, 0, 0]
    bad_specs = ("seed=1", "vision.seed", "vision.seed=", "vision.seed=a:b", "x.y=nope")
    for bad in (*bad_specs, "vision.seed=5:5", "vision.seed=5:3"):
        with pytest.raises(MecanumError):
            parse_axis(bad)


def test_sweep_data_sets_each_value():
    cells = sweep_data({"name": "n", "vision": {"period": 3.0}}, [("vision.seed", [1, 2])])
    assert [v for v, _ in cells] == [{"vision.seed": 1}, {"vision.seed": 2}]
    assert cells[1][1] == {"name": "n-1", "vision": {"period": 3.0, "seed": 2}}


SWEEP = """
name = "sw"
[trajectory]
kind = "step"
target = [0.5, 0.0, 0.0]
[timing]
duration = 5.0
[slip]
kind = "constant"
values = [0.05, 0.05, 0.05, 0.05]
[estimator]
kind = "rectified"
[rectification]
symptomatic = true
"""


def test_sweep_command_writes_one_row_per_run(tmp_path: Path):
    sc = tmp_path / "sw.toml"
    sc.write_text(SWEEP)
    out = tmp_path / "out"
    argv = [
        "sweep",
        str(sc),
        "--set",
        "rectification.lowpass_time_constant=1,4",
        "--set",
        'rectification.preventive="off","paper"',
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    rows = list(csv.DictReader((out / "sweep.csv").read_text().splitlines()))
    assert [r["scenario"] for r in rows] == ["sw-0", "sw-1", "sw-2", "sw-3"]
    assert [r["rectification.preventive"] for r in rows] == ["off", "paper", "off", "paper"]
    assert all(float(r["tracking_position_rms_m"]) > 0 for r in rows)
    # --shard is gone: a Dask scheduler (--scheduler) is the one way to split a sweep
    assert cli.main([*argv, "--shard", "1/2"]) == 2


def test_sweep_with_a_bad_value_exits_2_and_writes_nothing(tmp_path: Path, capsys):
    sc = tmp_path / "sw.toml"
    sc.write_text(SWEEP)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(sc), "--set", "vehicle.mass=100,-1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "vehicle.mass: expected a positive number, got -1" in err
    assert not out.exists()
