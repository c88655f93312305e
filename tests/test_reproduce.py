"""Tests of mecanum.reproduce (the paper's experiments) and mecanum.report (figures, tables)."""

from __future__ import annotations

import csv
import io
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from mecanum import reproduce
from mecanum.errors import MecanumError
from mecanum.report import figures, tables
from mecanum.scenario import from_dict
from mecanum.slip import scenario as slip_scenario
from mecanum.trajectory import benchmark, benchmark_points

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

FIGURES = (
    "fig06_step_symptomatic_tf4.png",
    "fig08_step_both_tf4.png",
    "fig09_step_both_tf7.png",
    "fig10_locus.png",
    "fig11_velocity_spec.png",
    "fig12_references.png",
    "fig13_constant_slip.png",
    "fig14_slip_rates.png",
    "fig15_varying_slip_rectified.png",
)


# ----------------------------------------------------------------------------- tables


def test_markdown_table_small() -> None:
    text = tables.markdown_table(["name", "value (mm)"], [["a", 1.0], ["b|c", -0.001]])
    assert text == (
        "| name | value (mm) |\n"
        "|:---|---:|\n"
        "| a | 1.00 |\n"
        "| b\\|c | 0.00 |\n"  # pipe escaped, -0.00 shown as 0.00
    )


def test_markdown_table_alignment_and_errors() -> None:
    text = tables.markdown_table(["x", "y"], [["1", "2"]], align=["c", "l"], decimals=3)
    assert text.splitlines()[1] == "|:---:|:---|"
    assert tables.markdown_table(["k"], [["two\nlines"]]).splitlines()[2] == "| two lines |"
    with pytest.raises(MecanumError, match=r"rows\[1\]: expected 2 cells"):
        tables.markdown_table(["a", "b"], [[1, 2], [3]])
    with pytest.raises(MecanumError, match="align"):
        tables.markdown_table(["a"], [[1]], align=["x"])
    with pytest.raises(MecanumError, match="header"):
        tables.markdown_table([], [])


def test_rows_to_csv_round_trips() -> None:
    rows = [["a, b", 0.1, 3], ['q"uote', 1e-12, True]]
    text = tables.rows_to_csv(["name", "value", "n"], rows)
    back = list(csv.reader(io.StringIO(text)))
    assert back[0] == ["name", "value", "n"]
    assert back[1] == ["a, b", "0.1", "3"]
    assert back[2][0] == 'q"uote' and float(back[2][1]) == 1e-12
    assert tables.rows_to_csv(["v"], [[1.23456]], decimals=2) == "v\n1.23\n"


def test_error_cells_units() -> None:
    metrics = {key: 0.0 for _, key, _ in tables.ERROR_COLUMNS}
    metrics["tracking_position_rms_m"] = 0.012345
    metrics["tracking_heading_rms_rad"] = np.pi / 180.0
    cells = tables.error_cells(metrics)
    assert cells[0] == "12.35"  # m -> mm
    assert cells[3] == "1.00"  # rad -> deg
    with pytest.raises(MecanumError, match="tracking_position_rms_m"):
        tables.error_cells({})


# ----------------------------------------------------------------------------- experiments


def test_experiment_lists_are_valid_scenarios() -> None:
    matrix = reproduce.benchmark_matrix()
    assert len(matrix) == len(reproduce.ESTIMATORS) * len(reproduce.SLIP_SCENARIOS) == 21
    steps = reproduce.step_experiments()
    names = [n for n, _ in reproduce.experiments()]
    assert len(set(names)) == len(names) == len(matrix) + len(steps)
    for name, data in reproduce.experiments():
        assert data["name"] == name
        text = reproduce.scenario_toml(data)
        assert tomllib.loads(text) == data  # the scenario file says exactly what ran
        sc = reproduce.scenario_from_toml(text, name)
        assert sc.name == name
        assert sc.vision.period == 3.0
    step = dict(steps)
    for name in ("step_symptomatic_tf4", "step_both_tf4", "step_both_tf7"):
        sc = from_dict(step[name])
        assert sc.duration == 30.0 and sc.position.speed_limit == 0.4
        assert np.allclose(sc.slip.at(7.0), 0.05)
    tf = {n: from_dict(step[n]).effective_rectification() for n in step}
    assert tf["step_symptomatic_tf4"].symptomatic and tf["step_symptomatic_tf4"].preventive == "off"
    assert tf["step_both_tf4"].preventive == "paper" and tf["step_both_tf4"].symptomatic
    assert tf["step_both_tf7"].lowpass_time_constant == 7.0


# ----------------------------------------------------------------------------- figures


def _labels(fig: Figure) -> list[str]:
    return [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]


def test_trajectory_figures_are_pure_and_labelled(tmp_path: Path) -> None:
    traj = benchmark()
    made = [
        figures.locus(traj, benchmark_points()),
        figures.velocity_spec(traj),
        figures.references(traj),
        figures.slip_rates(slip_scenario("varying"), traj.duration + 5.0),
    ]
    for fig in made:
        assert isinstance(fig, Figure)
        assert fig.axes[0].get_title().startswith("Fig. 1")
        assert all(re.search(r"\((m|mm|s|m/s|rad/s|deg|-)\)$", lab) for lab in _labels(fig) if lab)
    locus_ax = made[0].axes[0]
    assert locus_ax.get_aspect() == 1.0
    outlines = [p for p in locus_ax.patches if type(p) is Polygon]
    assert len(outlines) == len(benchmark_points())  # one outline per pose
    assert [t.get_text() for t in made[1].axes[0].texts] == list("ABCDEFG")
    path = figures.save_png(made[0], tmp_path / "locus.png")
    assert path.read_bytes().startswith(PNG_SIGNATURE)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


# ----------------------------------------------------------------------------- run


@pytest.mark.slow
def test_run_writes_every_figure_and_the_report(tmp_path: Path) -> None:
    out = tmp_path / "out"
    lines: list[str] = []
    assert reproduce.run(out, quick=True, progress=lines.append) == out / "report.md"
    exps = reproduce.experiments()
    lines = [ln for ln in lines if not ln.startswith("compiling kernels (first run only")]
    # three bars, each a line at its start, at most one every 10 s, and one at its end
    bars = [re.match(r"(\w+) \[[#.]{24}\] (\d+)/(\d+)  ", ln) for ln in lines]
    assert all(bars), lines
    names = [b.group(1) for b in bars]
    assert names == sorted(names, key=["reproduce", "figures", "compare"].index), names
    totals = {b.group(1): int(b.group(3)) for b in bars}
    assert totals["reproduce"] == len(exps) and totals["figures"] == len(FIGURES)
    for name, total in totals.items():
        assert bars[len(names) - 1 - names[::-1].index(name)].group(2) == str(total), name
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) > 10_000, name
    report = (out / "report.md").read_text(encoding="utf-8")
    for name in FIGURES:
        assert f"]({name})" in report
    assert "## Fig. 13: why odometry alone is far off" in report
    assert "(#fig-13-why-odometry-alone-is-far-off)" in report
    for slip in reproduce.SLIP_SCENARIOS:
        for est in reproduce.ESTIMATORS:
            row = [ln for ln in report.splitlines() if ln.startswith(f"| {slip} | {est} |")]
            assert len(row) == 1, (slip, est)
            cells = [c.strip() for c in row[0].strip("|").split("|")]
            assert all(re.fullmatch(r"\d+\.\d\d", c) for c in cells[2:-1]), row
            assert f"(scenarios/{reproduce.benchmark_name(slip, est)}.toml)" in cells[-1]
    links = re.findall(r"\]\((scenarios/[^)]+\.toml)\)", report)
    assert len(set(links)) == len(exps)
    for link in links:
        assert (out / link).is_file()
    for name, data in exps:
        assert tomllib.loads((out / "scenarios" / f"{name}.toml").read_text()) == data
    rows = list(csv.DictReader(io.StringIO((out / "metrics.csv").read_text())))
    assert [r["experiment"] for r in rows] == [n for n, _ in exps]
    # the rectifiers beat odometry on every slip scenario (a physical sanity check)
    by = {r["experiment"]: r for r in rows}
    for slip in reproduce.SLIP_SCENARIOS:
        odo = float(by[reproduce.benchmark_name(slip, "odometry")]["tracking_position_rms_m"])
        both = float(by[reproduce.benchmark_name(slip, "both")]["tracking_position_rms_m"])
        assert both < 0.5 * odo
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # temp dir gone


@pytest.mark.parametrize("existing", [False, True])
def test_failed_run_leaves_no_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, existing: bool
) -> None:
    out = tmp_path / "out"
    if existing:
        out.mkdir()
        (out / "keep.txt").write_text("mine")

    def boom(*args: object, **kwargs: object) -> Figure:
        raise RuntimeError("figure failed")

    # few experiments (fast); the first three figures render, the fourth fails
    monkeypatch.setattr(reproduce, "experiments", reproduce.step_experiments)
    monkeypatch.setattr(figures, "locus", boom)
    lines: list[str] = []
    with pytest.raises(RuntimeError, match="figure failed"):
        reproduce.run(out, progress=lines.append)
    n = len(reproduce.step_experiments())
    assert any(ln.startswith(f"reproduce [{'#' * 24}] {n}/{n}") for ln in lines), lines
    assert re.match(r"figures \[[#.]{24}\] 3/9 ", lines[-1]), lines  # it failed midway
    if existing:
        assert [p.name for p in out.iterdir()] == ["keep.txt"]
    else:
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["out"] if existing else [])
