"""Tests of what the report's figures show (mecanum.report.figures through mecanum.reproduce):
the kappa panels plot the logged kappa, Fig. 6/8/9 share their axes, Fig. 13 and 15 name
their methods, no legend covers a curve, and the report's Fig. 13 story holds."""

from __future__ import annotations

import io
import itertools

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mecanum import reproduce
from mecanum.geometry import wrap_angle
from mecanum.progress import Reporter
from mecanum.report import figures
from mecanum.scenario import from_dict
from mecanum.sim import SimResult, simulate
from mecanum.slip import scenario as slip_scenario
from mecanum.trajectory import benchmark, benchmark_points

NEEDED = (
    *(n for n, _ in reproduce.step_experiments()),
    reproduce.benchmark_name("constant", "odometry"),
    reproduce.benchmark_name("constant", "both-paper"),
    reproduce.benchmark_name("varying", "odometry"),
    reproduce.benchmark_name("varying", "both"),
)


@pytest.fixture(scope="module")
def results() -> dict[str, SimResult]:
    """The runs the figures draw (the step responses and four benchmark runs, ~1 s)."""
    data = dict(reproduce.experiments())
    return {name: simulate(from_dict(data[name])) for name in NEEDED}


@pytest.fixture(scope="module")
def plots(results) -> dict[str, Figure]:
    """Every figure of the report by file name (with the optional panels)."""
    return {p.filename: p.render(results, False) for p in reproduce._plots()}


# ----------------------------------------------------------------------------- legends


def _dense(points: np.ndarray, step_px: float = 2.0) -> np.ndarray:
    """The polyline ``points`` (display coordinates) with a point at least every
    ``step_px`` pixels along every segment."""
    pts = points[np.all(np.isfinite(points), axis=1)]
    if len(pts) < 2:
        return pts
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_px)))
        f = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + f * (b - a))
    return np.vstack(out)


def _data_points(ax: Axes) -> np.ndarray:
    """Display coordinates of every drawn line and patch outline of ``ax`` inside its
    plotting area (what a legend must not cover)."""
    chunks = []
    for artist in [*ax.lines, *ax.patches]:
        if not artist.get_visible():
            continue
        if isinstance(artist, Line2D):
            verts = artist.get_transform().transform(artist.get_path().vertices)
            if artist.get_linestyle() in ("None", "none", "", " "):
                chunks.append(verts)  # markers only
                continue
        else:
            verts = artist.get_transform().transform(artist.get_path().vertices)
        chunks.append(_dense(verts))
    for coll in ax.collections:
        chunks.append(coll.get_offset_transform().transform(coll.get_offsets()))
    if not chunks:
        return np.zeros((0, 2))
    pts = np.vstack(chunks)
    box = ax.get_window_extent()
    inside = (
        (pts[:, 0] >= box.x0)
        & (pts[:, 0] <= box.x1)
        & (pts[:, 1] >= box.y0)
        & (pts[:, 1] <= box.y1)
    )
    return pts[inside]


def legend_problems(fig: Figure) -> list[str]:
    """Every legend of ``fig`` that covers a drawn point of any of its axes or leaves the
    canvas, as text (empty: every legend is clear)."""
    fig.canvas.draw()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    legends += list(fig.legends)
    canvas = fig.bbox
    problems = []
    points = {id(ax): (ax, _data_points(ax)) for ax in fig.axes}
    for leg in legends:
        box = leg.get_window_extent()
        if box.x0 < canvas.x0 - 1 or box.x1 > canvas.x1 + 1 or box.y0 < canvas.y0 - 1:
            problems.append(f"legend {box} leaves the canvas {canvas.bounds}")
        if box.y1 > canvas.y1 + 1:
            problems.append(f"legend {box} leaves the canvas {canvas.bounds}")
        for ax, pts in points.values():
            hit = (
                (pts[:, 0] >= box.x0)
                & (pts[:, 0] <= box.x1)
                & (pts[:, 1] >= box.y0)
                & (pts[:, 1] <= box.y1)
            )
            if hit.any():
                problems.append(
                    f"legend {[t.get_text() for t in leg.get_texts()][:2]} covers "
                    f"{int(hit.sum())} points of the axes {ax.get_ylabel()!r}"
                )
    return problems


def test_the_legend_check_finds_a_covering_legend() -> None:
    fig = figures._figure(4.0, 3.0)
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="diagonal")
    ax.legend(loc="center")
    assert legend_problems(fig)  # the diagonal runs under the legend
    ax.get_legend().remove()
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    assert legend_problems(fig) == []
    ax.get_legend().remove()
    fig.set_layout_engine("none")  # (constrained layout would refuse the next one)
    ax.legend(loc="upper left", bbox_to_anchor=(3.0, 1.0))  # off the canvas
    assert any("leaves the canvas" in p for p in legend_problems(fig))


def test_no_legend_covers_a_curve(plots, results) -> None:
    traj = benchmark()
    every = dict(plots)
    every["step_response"] = figures.step_response(results["step_both_tf4"], "step")
    every["locus (default)"] = figures.locus(traj, benchmark_points())
    every["slip (uneven)"] = figures.slip_rates(slip_scenario("uneven"), 20.0)
    assert len(every) == len(reproduce._plots()) + 3
    for name, fig in every.items():
        assert legend_problems(fig) == [], name
        assert fig.legends or any(ax.get_legend() for ax in fig.axes), name


# ----------------------------------------------------------------------------- panels


def _axes_by_label(fig: Figure, word: str) -> Axes:
    found = [ax for ax in fig.axes if word in ax.get_ylabel()]
    assert len(found) == 1, [ax.get_ylabel() for ax in fig.axes]
    return found[0]


def _solid(ax: Axes) -> list[Line2D]:
    return [ln for ln in ax.lines if ln.get_linestyle() == "-" and len(ln.get_xdata()) > 2]


def _dashed(ax: Axes) -> list[Line2D]:
    return [ln for ln in ax.lines if ln.get_linestyle() == "--" and len(ln.get_xdata()) > 2]


STEP_FILES = (
    "fig06_step_symptomatic_tf4.png",
    "fig08_step_both_tf4.png",
    "fig09_step_both_tf7.png",
)


def test_step_figures_plot_the_logged_kappa_on_shared_axes(plots, results) -> None:
    for filename, (name, _) in zip(STEP_FILES, reproduce.STEP_FIGURES, strict=True):
        fig = plots[filename]
        r = results[name]
        ax = _axes_by_label(fig, "kappa")
        (learned,) = _solid(ax)  # the four wheels agree: one line
        (truth,) = _dashed(ax)
        assert np.array_equal(learned.get_xdata(), r.column("t"))
        assert np.array_equal(learned.get_ydata(), r.column("kappa1"))
        assert np.array_equal(truth.get_ydata(), 1.0 - r.column("slip1"))
        gap = _axes_by_label(fig, "target")
        assert len(_solid(gap)) == len(reproduce.STEP_FIGURES)  # every run, shared axes
        bold = max(_solid(gap), key=lambda ln: ln.get_linewidth())
        assert np.allclose(bold.get_ydata(), 1e3 * (r.column("x_true") - r.column("x_ref")))
    # preventive rectification learned kappa = 1 - s at the first fix; symptomatic did not
    k6 = results["step_symptomatic_tf4"].column("kappa1")
    k8 = results["step_both_tf4"].column("kappa1")
    t = results["step_both_tf4"].column("t")
    assert np.all(k6 == 1.0)
    assert np.all(k8[t < 3.0] == 1.0) and np.allclose(k8[t > 3.05], 0.95, atol=1e-6)
    # identical axes limits in Fig. 6, 8 and 9, panel by panel
    limits = [[(ax.get_xlim(), ax.get_ylim()) for ax in plots[f].axes] for f in STEP_FILES]
    assert limits[0] == limits[1] == limits[2]
    assert len(limits[0]) == 4
    # ... and the same place on the page (legends of the same width), so they overlay
    for f in STEP_FILES:
        plots[f].canvas.draw()
    boxes = [[ax.get_window_extent().bounds for ax in plots[f].axes] for f in STEP_FILES]
    assert boxes[0] == boxes[1] == boxes[2]


def test_step_captions_quote_the_runs(results) -> None:
    text = {p.filename: p.text(results, True) for p in reproduce._plots()[:3]}
    t6 = reproduce.settle_time(results["step_symptomatic_tf4"])
    t8 = reproduce.settle_time(results["step_both_tf4"])
    t9 = reproduce.settle_time(results["step_both_tf7"])
    assert t8 < t6 < t9 < 30.0  # preventive shortens it a little; T_f = 7 s lengthens it
    assert f"{t8:.1f} s against {t6:.1f} s" in text["fig08_step_both_tf4.png"]
    assert f"{t9:.1f} s against {t8:.1f} s" in text["fig09_step_both_tf7.png"]
    x3 = results["step_both_tf4"].column("x_true")[300]  # t = 3 s: the first fix
    assert f"covered {100 * x3:.1f} % of the step" in text["fig08_step_both_tf4.png"]
    assert reproduce.settle_time(results["step_odometry"]) == np.inf


def test_fig13_puts_the_rectified_run_beside_odometry(plots, results) -> None:
    fig = plots["fig13_constant_slip.png"]
    left, right = fig.axes
    assert "odometry" in left.get_title() and "'both-paper'" in right.get_title()
    assert left.get_xlim() == right.get_xlim() and left.get_ylim() == right.get_ylim()
    odo = results[reproduce.benchmark_name("constant", "odometry")]
    assert f"final {1e3 * odo.metrics['tracking_position_final_m']:.1f} mm" in left.get_title()
    assert len(fig.legends) == 1


def test_fig15_names_its_method_and_shows_kappa_and_heading(plots, results) -> None:
    fig = plots["fig15_varying_slip_rectified.png"]
    r = results[reproduce.benchmark_name("varying", "both")]
    title = fig.get_suptitle()
    assert "per-wheel preventive" in title and "symptomatic" in title and "'both'" in title
    ax = _axes_by_label(fig, "kappa")
    kappa, truth = figures.kappa_columns(r)
    assert np.array_equal(np.column_stack([ln.get_ydata() for ln in _solid(ax)]), kappa)
    assert np.array_equal(np.column_stack([ln.get_ydata() for ln in _dashed(ax)]), truth)
    assert np.array_equal(kappa[:, 2], r.column("kappa3"))  # the log's own column
    assert not np.allclose(truth[:, 0], truth[:, 1])  # varying: four different truths
    head = _axes_by_label(fig, "heading error")
    mine = [ln for ln in _solid(head) if ln.get_label() == "both"]
    expect = np.degrees(wrap_angle(r.column("theta_true") - r.column("theta_ref")))
    assert len(mine) == 1 and np.allclose(mine[0].get_ydata(), expect)
    assert any(ln.get_label() == "odometry" for ln in _solid(head))
    quick = reproduce._plots()[-1].render(results, True)
    assert "per-wheel preventive" in quick.get_suptitle()
    assert len(quick.axes) == 3  # path, kappa, heading (no odometry panel)


def test_method_names() -> None:
    data = dict(reproduce.benchmark_matrix())
    names, tf = {}, {}
    for est in ("odometry", "both", "both-paper", "symptomatic", "oracle"):
        sc = from_dict(data[reproduce.benchmark_name("constant", est)])
        names[est] = figures.method_name(_Stub(sc))
        tf[est] = f"{sc.effective_rectification().lowpass_time_constant:.3g}"
    assert names["odometry"] == "odometry only ('odometry')"
    assert names["both"] == f"symptomatic ($T_f$ = {tf['both']} s) + per-wheel preventive ('both')"
    assert "one $\\kappa$ for all wheels (paper)" in names["both-paper"]
    assert names["symptomatic"] == f"symptomatic ($T_f$ = {tf['symptomatic']} s) ('symptomatic')"
    assert names["oracle"].startswith("the true pose") and names["oracle"].endswith("('oracle')")


class _Stub:
    def __init__(self, scenario) -> None:
        self.scenario = scenario


# ----------------------------------------------------------------------------- report


def test_the_fig13_story_explains_the_odometry_error(results) -> None:
    odo = results[reproduce.benchmark_name("constant", "odometry")]
    model = reproduce.drift_model(benchmark(), 0.05)
    final = odo.metrics["tracking_position_final_m"]
    assert final > 0.4  # far from a "slight error"
    assert model["full"][0] == pytest.approx(final, abs=2e-3)  # the model is the whole story
    assert model["length"][0] < 1e-6  # a closed loop scaled by 0.95 is closed
    assert model["length"][1] == pytest.approx(0.05 * np.hypot(3.0, 3.0), rel=1e-3)
    assert model["heading"][0] > 0.9 * final
    story = reproduce.odometry_story(results)
    assert f"**{1e3 * final:.0f} mm**" in story
    assert "9.0 deg" in story
    rect = results[reproduce.benchmark_name("constant", "both-paper")].metrics
    assert f"RMS {1e3 * rect['tracking_position_rms_m']:.1f} mm" in story


def test_run_reports_a_bar_and_the_compiling_notice(tmp_path, monkeypatch) -> None:
    """reproduce.run with a Reporter: the notice on a cold cache, then the bars."""
    from mecanum import _jit

    monkeypatch.setattr(reproduce, "experiments", reproduce.step_experiments)
    every_plot = reproduce._plots
    monkeypatch.setattr(reproduce, "_plots", lambda: every_plot()[:3])
    monkeypatch.setattr(reproduce, "_comparison", lambda *a, **k: [])
    monkeypatch.setattr(reproduce, "comparators_section", lambda rows: "")
    monkeypatch.setattr(reproduce, "render_report", lambda *a, **k: "(the step runs only)")
    monkeypatch.setattr(_jit, "cache_is_warm", lambda: False)
    stream = io.StringIO()
    reproduce.run(tmp_path / "out", quick=True, progress=Reporter(stream=stream))
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("compiling kernels (first run only")
    n = len(reproduce.step_experiments())
    assert any(ln.startswith(f"reproduce [{'#' * 24}] {n}/{n}") for ln in lines), lines
    assert any(ln.startswith(f"figures [{'#' * 24}] 3/3") for ln in lines), lines
    assert sorted(p.name for p in (tmp_path / "out").iterdir())[:3] == list(STEP_FILES)
    # a warm cache says nothing about compiling; a plain callable gets the bars as lines
    monkeypatch.setattr(_jit, "cache_is_warm", lambda: True)
    got: list[str] = []
    reproduce.run(tmp_path / "out2", quick=True, progress=got.append)
    assert not any("compiling" in ln for ln in got)
    assert got[0].startswith("reproduce [")
    assert any(ln.startswith(f"reproduce [{'#' * 24}] {n}/{n}") for ln in got), got
