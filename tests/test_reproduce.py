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
from mecanum.report import results as results_page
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
    docs = tmp_path / "docs"
    report_path = reproduce.run(out, quick=True, progress=lines.append, docs=docs)
    assert report_path == out / "report.md"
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
    assert sorted(p.name for p in tmp_path.iterdir()) == ["docs", "out"]  # temp dir gone
    # --docs: the results page and the figures it and the README embed, from the same runs
    assert sorted(p.name for p in docs.iterdir()) == ["img", "results.md"]
    assert sorted(p.name for p in (docs / "img").iterdir()) == sorted(reproduce.DOCS_FIGURES)
    for name in reproduce.DOCS_FIGURES:
        assert (docs / "img" / name).read_bytes() == (out / name).read_bytes()
    page = (docs / "results.md").read_text(encoding="utf-8")
    assert page.splitlines()[2].startswith(
        f"Generated by `mecanum reproduce --out {out} --docs {docs} --quick` on "
    )
    for name in reproduce.DOCS_FIGURES:
        assert f"](img/{name})" in page
    for r in rows:
        if r["experiment"].startswith("benchmark_"):
            slip, est = r["experiment"].removeprefix("benchmark_").split("_", 1)
            rms = results_page.mm(float(r["tracking_position_rms_m"]))
            final = results_page.mm(float(r["tracking_position_final_m"]))
            line = [ln for ln in page.splitlines() if ln.startswith(f"| {slip} | {est} | ")]
            assert len(line) == 1 and f"| {rms} |" in line[0] and f"| {final} |" in line[0]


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


# ----------------------------------------------------------------------------- results page


def _fabricated_page_data() -> results_page.ResultsData:
    """Results with distinct numbers in every cell (SI units), and the expected cells."""
    paper, cmp = [], []
    for i, scen in enumerate(("constant", "uneven")):
        for j, est in enumerate(("oracle", "odometry", "both")):
            rms = 0.001 * (1 + i) * (1 + 10 * j) + 0.00001 * j
            paper.append(
                {
                    "scenario": scen,
                    "estimator": est,
                    "tracking_position_rms_m": rms,
                    "tracking_position_max_m": 3.21 * rms,
                    "tracking_position_final_m": 0.5 * rms,
                    "ratio_to_oracle": rms / (0.001 * (1 + i)),
                }
            )
            cmp.append(
                {
                    **paper[-1],
                    "scenario": f"{scen}-ideal",
                    "fixes_used": 17 + j,
                    "fixes_rejected": j,
                }
            )
    steps = [
        results_page.StepRow(
            "step_a",
            "symptomatic, T_f = 4 s",
            3.0,
            0.94321,
            10.27,
            0.99987,
            (1.0, 1.0, 1.0, 1.0),
            0.123456,
            0.4,
            0.00012,
        ),
        results_page.StepRow(
            "step_b",
            "none",
            3.0,
            0.5,
            float("inf"),
            0.95,
            (0.95, 0.951, 0.96, 0.97),
            0.2,
            0.3,
            0.05,
        ),
    ]
    return results_page.ResultsData(
        header="Generated by `mecanum reproduce --out o --docs d` on 2000-01-01.",
        setup="The setup.",
        paper_rows=paper,
        paper_note="Paper note.",
        compare_rows=cmp,
        compare_note="Compare note.",
        no_fix_estimators=("oracle", "odometry"),
        settle_tolerance_m=0.01,
        steps=steps,
        step_figures=[results_page.Figure("fig06.png", "Fig. 6 - the step")],
        figures=[results_page.Figure("fig15.png", "Fig. 15 caption")],
        story="## Fig. 13: a story\n\nText.\n",
    )


def _table(text: str, first_header: str) -> list[list[str]]:
    """The body cells of the markdown table whose header starts with ``first_header``."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {first_header} |"))
    body = []
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        body.append([c.strip() for c in ln.strip("|").split("|")])
    return body


def test_results_page_shows_exactly_the_given_numbers() -> None:
    data = _fabricated_page_data()
    page = results_page.render(data)
    assert page.splitlines()[2] == data.header  # the header line right under the title
    # the long tables: mm to 0.1 mm, ratios to 0.01 with "x", fix counters for fix users
    tables_ = [t for t in re.split(r"\n(?=## )", page) if "| scenario | estimator |" in t]
    assert len(tables_) == 2
    for rows, section in ((data.paper_rows, tables_[0]), (data.compare_rows, tables_[1])):
        expected = []
        for r in rows:
            cells = [r["scenario"], r["estimator"]]
            cells += [
                f"{1e3 * r[k]:.1f}"
                for k in (
                    "tracking_position_rms_m",
                    "tracking_position_max_m",
                    "tracking_position_final_m",
                )
            ]
            cells.append(f"{r['ratio_to_oracle']:.2f}x")
            if "fixes_used" in r:
                fix_user = r["estimator"] == "both"
                cells += (
                    [str(r["fixes_used"]), str(r["fixes_rejected"])] if fix_user else ["-", "-"]
                )
            expected.append(cells)
        assert _table(section, "scenario | estimator") == expected
        # the pivot: "RMS (ratio)", the best fix user in bold
        pivot = _table(section, "scenario | oracle")
        scen = list(dict.fromkeys(r["scenario"] for r in rows))
        assert [p[0] for p in pivot] == scen
        for p in pivot:
            mine = [r for r in rows if r["scenario"] == p[0]]
            want = [
                f"{1e3 * r['tracking_position_rms_m']:.1f} ({r['ratio_to_oracle']:.2f}x)"
                for r in mine
            ]
            want[2] = "**{}** {}".format(*want[2].split())  # both: the best fix user
            assert p[1:] == want
    steps = _table(page, "experiment")
    assert steps == [
        [
            "step_a",
            "symptomatic, T_f = 4 s",
            "3.0",
            "943.2",
            "10.3",
            "999.9",
            "1.000",
            "123.5",
            "400.0",
            "0.1",
        ],
        [
            "step_b",
            "none",
            "3.0",
            "500.0",
            "never",
            "950.0",
            "0.950, 0.951, 0.960, 0.970",
            "200.0",
            "300.0",
            "50.0",
        ],
    ]
    assert "within 10 mm from (s)" in page
    # no other table: every number in a table is one checked above
    assert sum(ln.startswith("|:---") for ln in page.splitlines()) == 5
    assert (
        "![Fig. 6](img/fig06.png)\n\n*Fig. 6 - the step*" in page
        and "![Fig. 15 caption](img/fig15.png)" in page
    )
    assert page.index("img/fig06.png") < page.index("## Benchmark figures") < page.index("fig15")
    assert "## Fig. 13: a story" in page and page.endswith("Text.\n")


def test_results_page_refuses_a_figure_path() -> None:
    data = _fabricated_page_data()
    bad = results_page.ResultsData(
        **{**data.__dict__, "figures": [results_page.Figure("../x.png", "c")]}
    )
    with pytest.raises(MecanumError, match="expected a file name"):
        results_page.render(bad)


def test_the_reproduce_command_passes_docs(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from mecanum import cli

    seen: dict[str, object] = {}

    def fake_run(out, **kw):
        seen.update(out=out, **kw)
        return Path(out) / "report.md"

    monkeypatch.setattr(reproduce, "run", fake_run)
    out, docs = str(tmp_path / "out"), str(tmp_path / "docs")
    assert cli.main(["-q", "reproduce", "--out", out, "--docs", docs, "--quick"]) == 0
    assert seen["out"] == out and seen["docs"] == docs and seen["quick"] is True
    seen.clear()
    assert cli.main(["-q", "reproduce", "--out", out]) == 0
    assert seen["out"] == out and "docs" not in seen  # run's own default


def test_docs_dir_is_checked_before_anything_runs(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(MecanumError, match=r"--docs: .* is an existing file"):
        reproduce.run(tmp_path / "out", docs=tmp_path / "file", progress=None)
    with pytest.raises(MecanumError, match="--docs: expected a directory path"):
        reproduce.check_docs_dir("")
    assert reproduce.check_docs_dir(tmp_path / "new" / "docs") == tmp_path / "new" / "docs"
    assert not (tmp_path / "out").exists() and not (tmp_path / "new").exists()
    assert reproduce.LEAD_FIGURE in reproduce.DOCS_FIGURES
    assert set(reproduce.DOCS_FIGURES) <= set(FIGURES)
