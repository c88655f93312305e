"""Reproduce the paper's experiments: step responses (Fig. 6, 8, 9), the benchmark
(Fig. 10-15) and a table of every estimator on every slip scenario.

:func:`run` simulates every experiment of :func:`experiments`, renders the figures and
writes ``report.md`` (figures, error tables, links to the scenario files), ``metrics.csv``
(every metric of every run, SI units) and ``scenarios/<name>.toml`` (the exact scenario of
each run) into an output directory. Everything is rendered into a temporary directory next
to it first and moved in at the end, so a failure leaves no partial output.

The experiments are plain data (scenario dictionaries in the TOML schema, SI units, radians):
:func:`step_experiments` and :func:`benchmark_matrix`, reusable by tests and comparisons.

Command line: ``mecanum reproduce --out OUT_DIR [--quick]``.
"""

from __future__ import annotations

import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import __version__, compare
from . import slip as slip_mod
from . import trajectory as traj_mod
from .compare import IDEAL_VISION
from .estimation import registry
from .estimation.registry import BOTH, ODOMETRY, RECTIFIED, SYMPTOMATIC
from .output import building, print_progress, write_text
from .report import figures, tables
from .scenario import Scenario, dumps, from_dict
from .sim import SimResult, simulate

ESTIMATORS = registry.names(paper=True)
"""Estimators of the benchmark matrix (rows of the report's main table)."""

SLIP_SCENARIOS = ("constant", "uneven", "varying")
"""Slip scenarios of the benchmark matrix (see :func:`mecanum.slip.scenario`)."""

STEP_TARGET = (1.0, 0.0, 0.0)
"""Target pose of the step experiments (x m, y m, theta rad)."""


# --------------------------------------------------------------------------- experiments


def _step(name: str, estimator: str, rectification: dict[str, Any]) -> tuple[str, dict]:
    data: dict[str, Any] = {
        "name": name,
        "timing": {"duration": 30.0},
        "position": {"speed_limit": 0.4},
        "trajectory": {"kind": "step", "target": list(STEP_TARGET)},
        "slip": {"kind": "constant", "values": [0.05, 0.05, 0.05, 0.05]},
        "vision": dict(IDEAL_VISION),
        "estimator": {"kind": estimator},
    }
    if rectification:
        data["rectification"] = dict(rectification)
    return name, data


def step_experiments() -> list[tuple[str, dict[str, Any]]]:
    """The step responses: reference step at t = 0 to (1 m, 0, 0), constant slip (0.05 on
    every wheel), ideal fixes every 3 s, speed limit 0.4 m/s, 30 s.

    ``step_odometry`` (baseline, encoders only), ``step_symptomatic_tf4`` (Fig. 6),
    ``step_both_tf4`` (Fig. 8: symptomatic + paper-mode preventive, T_f = 4 s) and
    ``step_both_tf7`` (Fig. 9: the same with T_f = 7 s). Returns (name, scenario dict) pairs.
    """
    return [
        _step("step_odometry", ODOMETRY, {}),
        _step("step_symptomatic_tf4", SYMPTOMATIC, {"lowpass_time_constant": 4.0}),
        _step(
            "step_both_tf4",
            RECTIFIED,
            {"symptomatic": True, "preventive": "paper", "lowpass_time_constant": 4.0},
        ),
        _step(
            "step_both_tf7",
            RECTIFIED,
            {"symptomatic": True, "preventive": "paper", "lowpass_time_constant": 7.0},
        ),
    ]


def benchmark_name(slip: str, estimator: str) -> str:
    """Experiment name of one cell of the benchmark matrix."""
    return f"benchmark_{slip}_{estimator}"


def benchmark_matrix() -> list[tuple[str, dict[str, Any]]]:
    """Every estimator of :data:`ESTIMATORS` on every slip scenario of
    :data:`SLIP_SCENARIOS`: benchmark trajectory (ending 5 s after move G), ideal fixes
    every 3 s, default vehicle and controller. Ordered by slip scenario, then estimator."""
    out = []
    for slip in SLIP_SCENARIOS:
        for est in ESTIMATORS:
            name = benchmark_name(slip, est)
            data = {
                "name": name,
                "trajectory": {"kind": "benchmark"},
                "slip": {"kind": slip},
                "vision": dict(IDEAL_VISION),
                "estimator": {"kind": est},
            }
            out.append((name, data))
    return out


def experiments() -> list[tuple[str, dict[str, Any]]]:
    """Every experiment :func:`run` simulates: the step responses, then the benchmark matrix."""
    return step_experiments() + benchmark_matrix()


# --------------------------------------------------------------------------- scenarios


def scenario_toml(data: dict[str, Any]) -> str:
    """The TOML text of a scenario dictionary (what ``scenarios/<name>.toml`` holds)."""
    return dumps(data)


def scenario_from_toml(text: str, source: str) -> Scenario:
    """The scenario a TOML text describes, read exactly as a scenario file would be."""
    return from_dict(tomllib.loads(text), source)


# --------------------------------------------------------------------------- figures


@dataclass(frozen=True)
class _Plot:
    filename: str
    caption: str
    render: Callable[[dict[str, SimResult], bool], Any]
    detail: str = ""
    """Caption sentence for the optional panel (left out with ``quick``)."""

    def text(self, quick: bool) -> str:
        return self.caption if quick or not self.detail else f"{self.caption} {self.detail}"


def _plots() -> list[_Plot]:
    """The figures of the report, in order. ``render(results, quick)`` returns a Figure."""
    bench = traj_mod.benchmark()
    f = figures  # looked up at call time (tests replace functions of the module)
    return [
        _Plot(
            "fig06_step_symptomatic_tf4.png",
            "Fig. 6 - step to x = 1 m under constant slip, symptomatic rectification "
            "(T_f = 4 s): the estimate is pulled towards each fix and the vehicle follows.",
            lambda res, quick: f.step_response(
                res["step_symptomatic_tf4"],
                "Fig. 6 - step, constant slip, symptomatic ($T_f$ = 4 s)",
                detail=not quick,
            ),
            "Below: the estimation error (estimate - true).",
        ),
        _Plot(
            "fig08_step_both_tf4.png",
            "Fig. 8 - the same step with symptomatic and preventive (paper mode) "
            "rectification, T_f = 4 s.",
            lambda res, quick: f.step_response(
                res["step_both_tf4"],
                "Fig. 8 - step, constant slip, symptomatic + preventive ($T_f$ = 4 s)",
                detail=not quick,
            ),
            "Below: the estimation error (estimate - true).",
        ),
        _Plot(
            "fig09_step_both_tf7.png",
            "Fig. 9 - symptomatic and preventive rectification with the slower filter T_f = 7 s.",
            lambda res, quick: f.step_response(
                res["step_both_tf7"],
                "Fig. 9 - step, constant slip, symptomatic + preventive ($T_f$ = 7 s)",
                detail=not quick,
            ),
            "Below: the estimation error (estimate - true).",
        ),
        _Plot(
            "fig10_locus.png",
            "Fig. 10 - the benchmark locus with the numbered poses 0-10 and the vehicle "
            "outline (0.6 m x 0.5 m) at each.",
            lambda res, quick: f.locus(bench, traj_mod.benchmark_points()),
        ),
        _Plot(
            "fig11_velocity_spec.png",
            "Fig. 11 - tangential speed and angular velocity specification of the benchmark "
            "(moves A-G).",
            lambda res, quick: f.velocity_spec(bench),
        ),
        _Plot(
            "fig12_references.png",
            "Fig. 12 - reference x_r, y_r and heading theta_r of the benchmark.",
            lambda res, quick: f.references(bench),
        ),
        _Plot(
            "fig13_constant_slip.png",
            "Fig. 13 - benchmark under constant slip with odometry only: the estimate follows "
            "the reference while the vehicle falls short.",
            lambda res, quick: f.path_comparison(res[benchmark_name("constant", ODOMETRY)]),
        ),
        _Plot(
            "fig14_slip_rates.png",
            "Fig. 14 - wheel slip rates of the varying scenario.",
            lambda res, quick: f.slip_rates(slip_mod.scenario("varying"), bench.duration + 5.0),
        ),
        _Plot(
            "fig15_varying_slip_rectified.png",
            "Fig. 15 - benchmark under varying slip with symptomatic + preventive "
            "(per-wheel) rectification.",
            lambda res, quick: f.rectified_paths(
                res[benchmark_name("varying", BOTH)],
                None if quick else res[benchmark_name("varying", ODOMETRY)],
            ),
            "Below: the tracking error against odometry only.",
        ),
    ]


# --------------------------------------------------------------------------- report


def _experiment_label(data: dict[str, Any]) -> str:
    """Progress label: "benchmark varying both", "step symptomatic, T_f = 4 s"."""
    if data["trajectory"]["kind"] == "benchmark":
        return f"benchmark {data['slip']['kind']} {data['estimator']['kind']}"
    return f"step {_step_description(data)}"


def _step_description(data: dict[str, Any]) -> str:
    est = data["estimator"]["kind"]
    rect = data.get("rectification", {})
    if est == RECTIFIED:
        parts = []
        if rect.get("symptomatic"):
            parts.append("symptomatic")
        if rect.get("preventive", "off") != "off":
            parts.append(f"preventive ({rect['preventive']})")
        est = " + ".join(parts) or "none"
    elif est == ODOMETRY:
        est = "none (odometry only)"
    tf = rect.get("lowpass_time_constant")
    return est + (f", T_f = {tf:g} s" if tf is not None else "")


def _link(name: str) -> str:
    return f"[{name}.toml](scenarios/{name}.toml)"


def render_report(
    results: dict[str, SimResult],
    plots: Sequence[tuple[str, str]],
    *,
    quick: bool,
    comparators: str | None = None,
) -> str:
    """The text of report.md: title, command, figures with captions, error tables, and the
    ``comparators`` section (markdown, see :func:`comparators_section`) when given."""
    cmd = "mecanum reproduce --out OUT_DIR" + (" --quick" if quick else "")
    lines = [
        "# Position rectification control: reproduction of the paper's experiments",
        "",
        f"Produced by `{cmd}` (mecanum {__version__}; equivalently "
        f"`mecanum.reproduce.run(out_dir, quick={quick})`). Every run is listed below with "
        "the scenario file that produced it (`scenarios/*.toml`, SI units, radians); "
        "`metrics.csv` holds every metric of every run in SI units.",
        "",
        "Vision fixes are exact (no latency, noise or dropout) and arrive every 3 s, the "
        "first at t = 3 s. Errors: tracking = true - reference, estimation = estimate - true; "
        "position errors are Euclidean norms, headings wrapped; RMS, max and final over the "
        "whole run (sampled every position-loop period).",
        "",
        "## Figures",
        "",
    ]
    for filename, caption in plots:
        lines += [f"![{caption}]({filename})", "", f"*{caption}*", ""]

    header = ["slip", "estimator", *(h for h, _, _ in tables.ERROR_COLUMNS), "scenario"]
    lines += [
        "## Benchmark: every estimator on every slip scenario",
        "",
        "Benchmark trajectory (moves A-G, then 5 s at rest), default vehicle and "
        "controller, ideal fixes every 3 s. `both` = symptomatic + per-wheel preventive.",
        "",
    ]
    rows = []
    for name, d in benchmark_matrix():
        rows.append(
            [
                d["slip"]["kind"],
                d["estimator"]["kind"],
                *tables.error_cells(results[name].metrics),
                _link(name),
            ]
        )
    lines.append(tables.markdown_table(header, rows))
    lines += [
        "## Step responses (Fig. 6, 8, 9)",
        "",
        "Step of the reference at t = 0 from (0, 0, 0) to (1 m, 0, 0); constant slip 0.05 on "
        "every wheel; speed limit 0.4 m/s; 30 s.",
        "",
    ]
    header2 = [
        "experiment",
        "rectification",
        "final x (mm)",
        "final kappa",
        *(h for h, _, _ in tables.ERROR_COLUMNS),
        "scenario",
    ]
    rows2 = []
    for name, d in step_experiments():
        r = results[name]
        rows2.append(
            [
                name,
                _step_description(d),
                tables.fmt(1e3 * float(r.final_pose[0])),
                _kappa_text(r),
                *tables.error_cells(r.metrics),
                _link(name),
            ]
        )
    lines.append(tables.markdown_table(header2, rows2))
    if comparators:
        lines += [comparators]
    return "\n".join(lines)


def comparators_section(rows: Sequence[dict[str, Any]]) -> str:
    """The "Comparators" section of report.md: the table of :mod:`mecanum.compare` (rows of
    :func:`mecanum.compare.compare_rows`) and its per-scenario summaries."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = [
        "## Comparators",
        "",
        "Every estimator, the WPILib `MecanumDrivePoseEstimator` and the multi-rate Kalman "
        "filter against the oracle (true pose) on the benchmark, each with its default "
        "settings: the table of `mecanum compare` (its full output, with the scenario "
        "files, is in [compare/compare.md](compare/compare.md)). `*-ideal` rows are the "
        "benchmark runs above; `varying-realistic` has noisy (10 mm, 0.5 deg), late "
        "(100 ms), dropped (10 %) and outlying (2 %, 0.5 m) fixes. Ratio = tracking RMS / "
        "the oracle's on the same scenario.",
        "",
        compare.compare_table(rows),
    ]
    for scen in scenarios:
        lines += [compare.scenario_summary(scen, rows), ""]
    return "\n".join(lines)


def _kappa_text(result: SimResult) -> str:
    """The final effective-radius factors: one value when all four agree."""
    k = [float(v) for v in result.kappa]
    if max(k) - min(k) < 5e-4:
        return f"{k[0]:.3f}"
    return ", ".join(f"{v:.3f}" for v in k)


def metrics_csv(results: dict[str, SimResult]) -> str:
    """Every metric of every run (SI units) and the final kappa_1..4, one row per experiment."""
    keys: list[str] = []
    for r in results.values():
        keys += [k for k in r.metrics if k not in keys]
    header = ["experiment", *keys, "kappa1", "kappa2", "kappa3", "kappa4"]
    rows = [
        [name, *(r.metrics.get(k, "") for k in keys), *(float(v) for v in r.kappa)]
        for name, r in results.items()
    ]
    return tables.rows_to_csv(header, rows)


# --------------------------------------------------------------------------- run


def _comparison(
    results: dict[str, SimResult],
    exps: Sequence[tuple[str, dict[str, Any]]],
    directory: Path,
    progress: Callable[[str], None],
) -> list[dict[str, Any]]:
    """Run :mod:`mecanum.compare` reusing the benchmark results already simulated (only the
    cells not among them run, each reported as "compare [k/n] ..."), write its output into
    ``directory``; its rows."""
    reuse = {compare.scenario_key(d): results[name] for name, d in exps if name in results}
    cmp_results = compare.run_matrix(reuse=reuse, progress=lambda line: progress(f"compare {line}"))
    return compare.write_outputs(directory, cmp_results)


def run(
    out_dir: str | Path,
    *,
    quick: bool = False,
    progress: Callable[[str], None] = print_progress,
) -> Path:
    """Run every experiment of :func:`experiments` and write the report into ``out_dir``.

    Writes ``report.md``, ``metrics.csv``, ``scenarios/<name>.toml`` per experiment, the
    figures ``fig06_step_symptomatic_tf4.png`` ... ``fig15_varying_slip_rectified.png`` and
    ``compare/`` (the output of :mod:`mecanum.compare`, whose table report.md includes; the
    comparison reuses the benchmark runs and simulates only its other cells, after the
    figures and without progress lines).
    Calls ``progress`` once per experiment ("[k/n] <experiment> ... <seconds> s").
    ``quick`` leaves out the optional second panels of the figures (every file is still
    written). Output appears only when everything succeeded: it is rendered into a temporary
    directory beside ``out_dir`` and moved in at the end; on failure that directory is
    removed and ``out_dir`` is left as it was. Returns the path of ``report.md``.
    """
    out = Path(out_dir)
    with building(out) as tmp:
        scen_dir = tmp / "scenarios"
        scen_dir.mkdir()
        exps = experiments()
        results: dict[str, SimResult] = {}
        for k, (name, d) in enumerate(exps, start=1):
            text = scenario_toml(d)
            write_text(scen_dir / f"{name}.toml", text)
            sc = scenario_from_toml(text, f"scenarios/{name}.toml")
            t0 = time.perf_counter()
            results[name] = simulate(sc)
            dt = time.perf_counter() - t0
            progress(f"[{k}/{len(exps)}] {_experiment_label(d)} ... {dt:.2f} s")
        captions = []
        for p in _plots():
            figures.save_png(p.render(results, quick), tmp / p.filename)
            captions.append((p.filename, p.text(quick)))
        rows = _comparison(results, exps, tmp / "compare", progress)
        write_text(
            tmp / "report.md",
            render_report(results, captions, quick=quick, comparators=comparators_section(rows)),
        )
        write_text(tmp / "metrics.csv", metrics_csv(results))
    return out / "report.md"
