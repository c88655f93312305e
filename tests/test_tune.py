"""``mecanum tune``: optima, refinement and the fitted law against hand-derived values, the
pipeline on a synthetic engine whose optimum is known, and one real end-to-end tune."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import pytest

from mecanum import cli, tune
from mecanum.errors import MecanumError
from mecanum.scenario import from_dict, read
from mecanum.sim import simulate

TF = "rectification.lowpass_time_constant"
TV = "vision.period"


def test_refine_finds_the_vertex_of_a_quadratic_in_log_space() -> None:
    # s(g) = (ln g - ln 3)^2: grid best 4 (0.083 < 0.164 at 2), exact vertex at 3
    grid = [1.0, 2.0, 4.0, 8.0]
    s = [(math.log(g) - math.log(3.0)) ** 2 for g in grid]
    g, refined, edge = tune.refine(grid, s)
    assert g == 4.0 and not edge
    assert refined == pytest.approx(3.0, rel=1e-9)


def test_refine_keeps_and_flags_an_optimum_at_the_edge() -> None:
    assert tune.refine([0.1, 1.0, 10.0], [1.0, 2.0, 3.0]) == (0.1, 0.1, True)
    assert tune.refine([0.1, 1.0, 10.0], [3.0, 2.0, 1.0]) == (10.0, 10.0, True)
    # unsorted grids are sorted first
    assert tune.refine([10.0, 0.1, 1.0], [3.0, 1.0, 2.0]) == (0.1, 0.1, True)
    assert tune.refine([2.0], [1.0]) == (2.0, 2.0, True)  # one value: no law through it


def test_fit_law_recovers_a_power_law_and_skips_edges() -> None:
    best = [tune.Best("both", t, t, 0.5 * t**0.7, 1.0, False) for t in (1.0, 2.0, 5.0, 10.0)] + [
        tune.Best("both", 20.0, 8.0, 8.0, 1.0, True)
    ]
    law = tune.fit_law("both", best)
    assert law.a == pytest.approx(0.5) and law.b == pytest.approx(0.7)
    assert law.r2 == pytest.approx(1.0) and law.points == 4
    assert law(4.0) == pytest.approx(0.5 * 4.0**0.7)


def test_fit_law_refuses_with_fewer_than_two_interior_optima() -> None:
    best = [tune.Best("s", 1.0, 0.1, 0.1, 1.0, True), tune.Best("s", 3.0, 0.1, 0.1, 1.0, True)]
    law = tune.fit_law("s", best)
    assert law.a is None and "edge" in law.reason
    with pytest.raises(MecanumError, match="no law"):
        law(2.0)


def _synthetic_engine(calls: list[int]):
    """Metric = 1 + (ln T_f - ln(0.4 T_v^0.6))^2 for a rectifier (exactly quadratic in
    log T_f, so the refined optimum is exact), 2 for the oracle: score = metric / 2."""

    def engine(runs, rep):
        calls.append(len(runs))
        out = []
        for d in (r.data for r in runs):
            tv = d["vision"]["period"]
            if d["estimator"]["kind"] == "oracle":
                out.append({"tracking_position_rms_m": 2.0})
                continue
            tf = d["rectification"]["lowpass_time_constant"]
            opt = 0.4 * tv**0.6
            out.append({"tracking_position_rms_m": 1.0 + (math.log(tf) - math.log(opt)) ** 2})
        return out

    return engine


def test_pipeline_on_a_synthetic_engine_recovers_its_law() -> None:
    grid = tuple(0.05 * 2**k for k in range(9))  # 0.05 .. 12.8
    spec = tune.TuneSpec(
        param=(TF, grid),
        over=(TV, (1.0, 2.0, 4.0, 8.0)),
        averaged=(("vision.seed", (0, 1)),),
        estimators=("both",),
    )
    files = [("a", {"estimator": {"kind": "both"}}), ("b", {})]
    calls: list[int] = []
    result = tune.tune(files, spec, engine=_synthetic_engine(calls))
    # 2 files x 4 outer x 2 seeds x (1 oracle + 9 inner)
    assert calls == [2 * 4 * 2 * 10]
    assert len(result.rows) == 2 * 4 * 2 * 9
    for b in result.best:
        assert not b.edge
        assert b.refined == pytest.approx(0.4 * b.outer**0.6, rel=1e-9)
        assert b.score == pytest.approx((1.0 + (math.log(b.grid / (0.4 * b.outer**0.6))) ** 2) / 2)
    (law,) = result.laws
    assert law.a == pytest.approx(0.4) and law.b == pytest.approx(0.6)


def test_spec_refuses_empty_non_positive_and_repeated_axes() -> None:
    with pytest.raises(MecanumError, match=r"--param .*at least one"):
        tune.TuneSpec(param=(TF, ()), over=(TV, (1.0,)))
    with pytest.raises(MecanumError, match=r"--over .*positive"):
        tune.TuneSpec(param=(TF, (1.0,)), over=(TV, (0.0, 1.0)))
    with pytest.raises(MecanumError, match="twice"):
        tune.TuneSpec(param=(TF, (1.0, 1.0)), over=(TV, (1.0,)))
    with pytest.raises(MecanumError, match="twice"):
        tune.TuneSpec(param=(TF, (1.0,)), over=(TF, (1.0,)))
    with pytest.raises(MecanumError, match="unknown estimator"):
        tune.TuneSpec(param=(TF, (1.0,)), over=(TV, (1.0,)), estimators=("kalmann",))


SHORT = """\
name = "short"

[timing]
duration = 3.0

[trajectory]
kind = "step"
target = [0.3, 0.0, 0.0]

[slip]
kind = "constant"

[vision]
period = 1.0

[estimator]
kind = "symptomatic"
"""


def test_tune_end_to_end_matches_independent_simulations(tmp_path, capsys) -> None:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    code = cli.main(
        [
            "-q",
            "tune",
            str(path),
            "--param",
            f"{TF}=0.1,1,4",
            "--over",
            f"{TV}=0.5,1",
            "--out",
            str(out),
            "--workers",
            "1",
        ]
    )
    assert code == 0, capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert {"tune.csv", "scores.csv", "best.csv", "law.json", "tune.md", "law.png"} <= names
    assert "heatmap_symptomatic.png" in names
    with open(out / "tune.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 3
    # one cell, recomputed independently from the file
    data = read(path)
    data["vision"]["period"] = 1.0
    data["rectification"] = {"lowpass_time_constant": 4.0}
    mine = simulate(from_dict(data)).metrics["tracking_position_rms_m"]
    data["estimator"] = {"kind": "oracle"}
    oracle = simulate(from_dict(data)).metrics["tracking_position_rms_m"]
    (row,) = [r for r in rows if float(r[TV]) == 1.0 and float(r[TF]) == 4.0]
    assert float(row["tracking_position_rms_m"]) == mine
    assert float(row["score"]) == pytest.approx(mine / oracle, rel=1e-12)
    doc = json.loads((out / "law.json").read_text())
    assert doc["param"] == TF and doc["over"] == TV and "symptomatic" in doc["laws"]
    # the report names the command as given, global options included
    assert (
        f"Produced by `mecanum -q tune {path} --param {TF}=0.1,1,4" in (out / "tune.md").read_text()
    )


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--param", f"{TF}=", "--over", f"{TV}=1"], "--param"),
        (["--param", f"{TF}=-1,1", "--over", f"{TV}=1"], "positive"),
        (["--param", f"{TF}=1,2", "--over", f"{TV}=1", "--metric", "speed"], "--metric"),
        (["--param", f"{TF}=1,2", "--over", f"{TV}=1", "--estimator", "nope"], "estimator"),
    ],
)
def test_tune_bad_input_exits_2_without_output(tmp_path, capsys, extra, needle) -> None:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    code = cli.main(["tune", str(path), *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and "Traceback" not in err
    assert not out.exists()


def test_default_lowpass_is_the_tuned_law_at_the_vision_period() -> None:
    from mecanum.estimation import registry
    from mecanum.params import RectificationParams

    both = registry.spec(registry.BOTH)
    assert registry.default_lowpass(both, 3.0) == pytest.approx(0.03)
    assert registry.default_lowpass(both, 10.0) == pytest.approx(0.03)
    # a power law (none is tuned now; ``both`` had 0.567·T_v^0.146)
    law = replace(both, lowpass_law=(0.5, 0.2))
    assert registry.default_lowpass(law, 3.0) == pytest.approx(0.5 * 3.0**0.2)
    sym = registry.spec(registry.SYMPTOMATIC)
    assert registry.default_lowpass(sym, 7.0) == pytest.approx(0.03)
    assert registry.default_lowpass(registry.spec(registry.RECTIFIED), 3.0) == 4.0
    unset = RectificationParams()
    assert unset.lowpass_time_constant is None
    got = registry.rectification_for(law, unset, 6.0).lowpass_time_constant
    assert got == pytest.approx(0.5 * 6.0**0.2)
    given = RectificationParams(lowpass_time_constant=2.5)
    assert registry.rectification_for(law, given, 6.0).lowpass_time_constant == 2.5


def test_a_scenario_without_tf_runs_the_law_of_its_vision_period() -> None:
    base = {
        "name": "law",
        "timing": {"duration": 3.0},
        "trajectory": {"kind": "step", "target": [0.3, 0.0, 0.0]},
        "slip": {"kind": "constant"},
        "vision": {"period": 1.0},
        "estimator": {"kind": "both"},
    }
    sc = from_dict(base)
    assert sc.effective_rectification().lowpass_time_constant == pytest.approx(0.03)
    explicit = dict(base, rectification={"lowpass_time_constant": 0.03})
    # the run with T_f unset is the run with the tuned T_f written out
    a = simulate(sc).metrics
    b = simulate(from_dict({**explicit, "rectification": {"lowpass_time_constant": 0.03}}))
    assert a == b.metrics


def test_the_documented_law_is_the_one_the_estimators_use() -> None:
    from pathlib import Path

    from mecanum.estimation import registry

    doc = json.loads(
        (Path(__file__).resolve().parents[1] / "docs" / "tune" / "law.json").read_text()
    )
    assert doc["param"] == TF and doc["over"] == TV and doc["relative_to"] == "oracle"
    for name in (registry.SYMPTOMATIC, registry.BOTH_PAPER, registry.BOTH):
        fitted = doc["laws"][name]
        assert fitted["a"] is None  # no law: the grid's shortest T_f wins (nearly) everywhere
        edge = [o["grid"] for o in fitted["optima"] if o["edge"]]
        assert len(edge) >= len(fitted["optima"]) - 1
        assert registry.TUNED_LOWPASS[name] == (min(edge), 0.0)


def test_tune_refuses_workers_with_a_scheduler(tmp_path, capsys) -> None:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    args = ["tune", str(path), "--param", f"{TF}=1,2", "--over", f"{TV}=1", "--out", str(out)]
    code = cli.main([*args, "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "--workers" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_scenario_problem_names_at_most_three_runs(tmp_path, capsys) -> None:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    args = ["tune", str(path), "--out", str(tmp_path / "o"), "--over", f"{TV}=1,2"]
    assert cli.main([*args, "--param", "rectification.lowpas=1,2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()  # 4 runs set it (not the oracle's)
    assert len(err) == 3 and all("rectification.lowpas: unknown key" in e for e in err)
    assert err[-1].endswith("(and 1 more rows)")
    assert cli.main([*args, "--param", f"{TF}=1,2e9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("rectification.lowpass_time_constant" in e for e in err)
    assert all("'file': 'short'" in e and "2000000000.0" in e for e in err)


def test_the_controller_takes_its_tf_from_the_law_at_its_vision_period() -> None:
    from mecanum.control.controller import Controller
    from mecanum.params import RectificationParams, TimingParams, VehicleParams

    v, timing = VehicleParams(), TimingParams()
    for period in (1.0, 10.0):
        ctl = Controller(v, estimator="both", vision_period=period)
        tf = 0.03  # the tuned T_f, at every vision period
        alpha = float(ctl.record.estimator.cfg[0]["alpha"])
        assert alpha == pytest.approx(-math.expm1(-timing.encoder_period / tf), rel=1e-12)
    given = Controller(
        v,
        estimator="both",
        vision_period=10.0,
        rectification=RectificationParams(lowpass_time_constant=4.0),
    )
    alpha = float(given.record.estimator.cfg[0]["alpha"])
    assert alpha == pytest.approx(-math.expm1(-timing.encoder_period / 4.0), rel=1e-12)
    with pytest.raises(MecanumError, match="vision_period"):
        Controller(v, estimator="both", vision_period=0.0)
