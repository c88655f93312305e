"""Reproduce the paper's experiments: step responses (Fig. 6, 8, 9), the benchmark
(Fig. 10-15) and a table of every estimator on every slip scenario.

:func:`run` simulates every experiment of :func:`experiments`, renders the figures and
writes ``report.md`` (figures, error tables, links to the scenario files), ``metrics.csv``
(every metric of every run, SI units) and ``scenarios/<name>.toml`` (the exact scenario of
each run) into an output directory. Everything is rendered into a temporary directory next
to it first and moved in at the end, so a failure leaves no partial output.

The experiments are plain data (scenario dictionaries in the TOML schema, SI units, radians):
:func:`step_experiments` and :func:`benchmark_matrix`, reusable by tests and comparisons.

With ``docs=DOCS_DIR`` the same run also writes the generated results page
``DOCS_DIR/results.md`` (:mod:`mecanum.report.results`: the benchmark's metrics tables, the
comparison's, the step responses' numbers, a header line naming the command, machine, date
and version) and copies the figures it and the README embed (:data:`DOCS_FIGURES`) into
``DOCS_DIR/img/``.

Command line: ``mecanum reproduce --out OUT_DIR [--docs DOCS_DIR] [--quick]``.
"""

from __future__ import annotations

import datetime
import math
import os
import platform
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, compare
from . import slip as slip_mod
from . import trajectory as traj_mod
from .compare import IDEAL_VISION
from .errors import MecanumError
from .estimation import registry
from .estimation.registry import BOTH, BOTH_PAPER, ODOMETRY, RECTIFIED, SYMPTOMATIC
from .output import (
    atomic_write_bytes,
    atomic_write_text,
    building,
    check_path_length,
    print_progress,
    probe_writable,
    write_text,
)
from .progress import Reporter, as_reporter, compiling_notice
from .report import figures, tables
from .report import results as results_page
from .scenario import Scenario, dumps, from_dict
from .sim import SimResult, simulate

ESTIMATORS = registry.names(paper=True)
"""Estimators of the benchmark matrix (rows of the report's main table)."""

SLIP_SCENARIOS = ("constant", "uneven", "varying")
"""Slip scenarios of the benchmark matrix (see :func:`mecanum.slip.scenario`)."""

PAPER_LOWPASS_S = 4.0
"""T_f (s) of every symptomatic row of the benchmark matrix: the paper's configuration (the
design reference's 4 s), not the estimators' tuned defaults (``mecanum compare`` runs those;
:data:`mecanum.estimation.registry.TUNED_LOWPASS`)."""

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
    every 3 s, default vehicle and controller, the paper's T_f = 4 s for the symptomatic
    rows (:data:`PAPER_LOWPASS_S`). Ordered by slip scenario, then estimator."""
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
            if registry.spec(est).lowpass_law is not None:
                data["rectification"] = {"lowpass_time_constant": PAPER_LOWPASS_S}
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
    caption: str | Callable[[dict[str, SimResult]], str]
    """The caption, or a function of the results giving it (captions that quote them)."""
    render: Callable[[dict[str, SimResult], bool], Any]
    detail: str = ""
    """Caption sentence for the optional panel (left out with ``quick``)."""

    def text(self, results: dict[str, SimResult], quick: bool) -> str:
        caption = self.caption if isinstance(self.caption, str) else self.caption(results)
        return caption if quick or not self.detail else f"{caption} {self.detail}"


STEP_FIGURES = (
    ("step_symptomatic_tf4", "symptomatic, $T_f$ = 4 s (Fig. 6)"),
    ("step_both_tf4", "both, $T_f$ = 4 s (Fig. 8)"),
    ("step_both_tf7", "both, $T_f$ = 7 s (Fig. 9)"),
)
"""The step responses of Fig. 6, 8 and 9 (experiment, legend label), drawn on shared axes."""

SETTLE_TOLERANCE_M = 0.01
"""The step figures' settling criterion: the vehicle stays within 10 mm of the target."""


def settle_time(result: SimResult, tolerance: float = SETTLE_TOLERANCE_M) -> float:
    """The time (s) from which the true x stays within ``tolerance`` m of the reference
    (inf if it never does before the end of the run)."""
    t = result.column("t")
    gap = np.abs(result.column("x_true") - result.column("x_ref"))
    bad = np.nonzero(gap > tolerance)[0]
    if bad.size == 0:
        return float(t[0])
    if bad[-1] + 1 >= len(t):
        return math.inf
    return float(t[bad[-1] + 1])


def _at(result: SimResult, name: str, t: float) -> float:
    """Log column ``name`` at the last sample at or before ``t`` s."""
    times = result.column("t")
    return float(result.column(name)[max(int(np.searchsorted(times, t, side="right")) - 1, 0)])


def _first_fix(result: SimResult) -> float:
    f = np.asarray(result.fixes)
    return float(f[f[:, 1] > 0.5, 0][0]) if f.size else math.inf


def _seconds(t: float) -> str:
    return f"{t:.1f} s" if math.isfinite(t) else "never (within the run)"


def _step_caption(name: str) -> Callable[[dict[str, SimResult]], str]:
    def caption(results: dict[str, SimResult]) -> str:
        r = results[name]
        t_fix = _first_fix(r)
        x_fix = _at(r, "x_true", t_fix)
        target = float(r.column("x_ref")[-1])
        settle = {n: settle_time(results[n]) for n, _ in STEP_FIGURES}
        tol = f"{1e3 * SETTLE_TOLERANCE_M:g} mm"
        shared = (
            "Panels: x; the gap to the target of Fig. 6, 8 and 9 on the same axes (this "
            "figure's run bold); the factor kappa in use against the true 1 - s."
        )
        if name == "step_symptomatic_tf4":
            return (
                "Fig. 6 - step to x = 1 m under constant slip (5 % on every wheel), "
                "symptomatic rectification (T_f = 4 s): nothing is rectified before the first "
                f"fix at t = {t_fix:g} s; then the estimate is pulled towards each fix and the "
                f"vehicle follows, within {tol} of the target from "
                f"{_seconds(settle[name])}. kappa stays 1 (no preventive rectification). " + shared
            )
        kappa = _kappa_text(r)
        if name == "step_both_tf4":
            return (
                "Fig. 8 - the same step with symptomatic and preventive rectification (paper "
                f"mode: one kappa for all wheels), T_f = 4 s. kappa = {kappa} is learned at "
                f"the first fix (t = {t_fix:g} s), exactly 1 - s; but the vehicle has "
                f"by then covered {100 * x_fix / target:.1f} % of the step (x = {x_fix:.3f} m, "
                "nearly at rest), so the learned kappa acts only on the last "
                f"{1e3 * (target - x_fix):.0f} mm: within {tol} of the target from "
                f"{_seconds(settle[name])} against "
                f"{_seconds(settle['step_symptomatic_tf4'])} without it (Fig. 6). " + shared
            )
        return (
            "Fig. 9 - symptomatic and preventive rectification with the slower filter "
            f"T_f = 7 s (kappa = {kappa}, learned at t = {t_fix:g} s): within {tol} of the "
            f"target from {_seconds(settle[name])} against "
            f"{_seconds(settle['step_both_tf4'])} with T_f = 4 s (Fig. 8). " + shared
        )

    return caption


def _step_figure(name: str, title: str) -> Callable[[dict[str, SimResult], bool], Any]:
    def render(res: dict[str, SimResult], quick: bool) -> Any:
        runs = [(label, res[n]) for n, label in STEP_FIGURES]
        return figures.step_rectification(res[name], runs, title, detail=not quick)

    return render


def _fig13_caption(results: dict[str, SimResult]) -> str:
    odo = results[benchmark_name("constant", ODOMETRY)].metrics
    rect = results[benchmark_name("constant", BOTH_PAPER)].metrics
    return (
        "Fig. 13 - benchmark under constant slip (5 % on every wheel). Left: odometry "
        "only; the estimate follows the reference while the vehicle ends "
        f"{1e3 * odo['tracking_position_final_m']:.0f} mm off. Right: the paper's method "
        "(symptomatic + one kappa for all wheels, `both-paper`), whose error is the paper's "
        f'"slight error": RMS {1e3 * rect["tracking_position_rms_m"]:.1f} mm, final '
        f"{1e3 * rect['tracking_position_final_m']:.1f} mm. Why odometry is this far off: "
        "[below](#fig-13-why-odometry-alone-is-far-off)."
    )


def _fig15_caption(results: dict[str, SimResult]) -> str:
    r = results[benchmark_name("varying", BOTH)]
    kappa, truth = figures.kappa_columns(r)
    after = r.column("t") >= _first_fix(r)
    err = np.abs(kappa[after] - truth[after])
    return (
        "Fig. 15 - benchmark under varying slip (Fig. 14) with symptomatic + per-wheel "
        "preventive rectification (`both`). Left: the paths. Right: the kappa_i it learned "
        "against the true 1 - s_i (after the first fix |kappa_i - (1 - s_i)| is "
        f"{float(err.mean()):.3f} on average, {float(err.max()):.3f} at most: the front/rear "
        "split is not observable on every move), and the heading error."
    )


def _plots() -> list[_Plot]:
    """The figures of the report, in order. ``render(results, quick)`` returns a Figure."""
    bench = traj_mod.benchmark()
    f = figures  # looked up at call time (tests replace functions of the module)
    return [
        _Plot(
            "fig06_step_symptomatic_tf4.png",
            _step_caption("step_symptomatic_tf4"),
            _step_figure(
                "step_symptomatic_tf4", "Fig. 6 - step, constant slip, symptomatic ($T_f$ = 4 s)"
            ),
            "Below: the estimation error (estimate - true) of the three runs.",
        ),
        _Plot(
            "fig08_step_both_tf4.png",
            _step_caption("step_both_tf4"),
            _step_figure(
                "step_both_tf4",
                "Fig. 8 - step, constant slip, symptomatic + preventive ($T_f$ = 4 s)",
            ),
            "Below: the estimation error (estimate - true) of the three runs.",
        ),
        _Plot(
            "fig09_step_both_tf7.png",
            _step_caption("step_both_tf7"),
            _step_figure(
                "step_both_tf7",
                "Fig. 9 - step, constant slip, symptomatic + preventive ($T_f$ = 7 s)",
            ),
            "Below: the estimation error (estimate - true) of the three runs.",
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
            _fig13_caption,
            lambda res, quick: f.path_comparison(
                res[benchmark_name("constant", ODOMETRY)],
                res[benchmark_name("constant", BOTH_PAPER)],
            ),
        ),
        _Plot(
            "fig14_slip_rates.png",
            "Fig. 14 - wheel slip rates of the varying scenario.",
            lambda res, quick: f.slip_rates(slip_mod.scenario("varying"), bench.duration + 5.0),
        ),
        _Plot(
            "fig15_varying_slip_rectified.png",
            _fig15_caption,
            lambda res, quick: f.rectified_paths(
                res[benchmark_name("varying", BOTH)],
                None if quick else res[benchmark_name("varying", ODOMETRY)],
            ),
            "Top right: the tracking error against odometry only (whose heading error is drawn "
            "too).",
        ),
    ]


# --------------------------------------------------------------------------- report


def drift_model(trajectory: traj_mod.Trajectory, slip: float, samples: int = 200_001) -> dict:
    """Where odometry alone takes the vehicle under the same slip ``slip`` on every wheel,
    from the reference alone: the estimate keeps to the reference, and the vehicle makes
    (1 - s) of every displacement and rotation the odometry reports, so it drives
    p(t) = (1 - s) * integral of Rot(-s * theta_r) dp_r.

    Returns the final and largest distance (m) to the reference of that path (``full``)
    and of its two parts alone: ``length`` (every displacement (1 - s) long, no heading
    error) and ``heading`` (full length, the heading error -s * theta_r), each a
    (final, max) pair; and ``heading_error`` (rad) at every move boundary."""
    t = np.linspace(0.0, trajectory.duration, samples)
    r, _ = trajectory.sample(t)
    dp = np.diff(r[:, :2], axis=0)
    th = 0.5 * (r[1:, 2] + r[:-1, 2])

    def drive(scale: float, turn: float) -> tuple[float, float]:
        c, s = np.cos(-turn * th), np.sin(-turn * th)
        inc = scale * np.column_stack([c * dp[:, 0] - s * dp[:, 1], s * dp[:, 0] + c * dp[:, 1]])
        p = np.vstack([r[:1, :2], r[:1, :2] + np.cumsum(inc, axis=0)])
        e = np.hypot(*(p - r[:, :2]).T)
        return float(e[-1]), float(e.max())

    bounds = np.asarray(trajectory.move_boundaries)
    ref_heading = trajectory.sample(bounds)[0][:, 2]
    return {
        "full": drive(1.0 - slip, slip),
        "length": drive(1.0 - slip, 0.0),
        "heading": drive(1.0, slip),
        "heading_error": -slip * ref_heading,
    }


def odometry_story(results: dict[str, SimResult]) -> str:
    """The report's section on Fig. 13: why odometry alone ends far from where the paper's
    "slight error" would put it, with the numbers of this run (markdown)."""
    odo = results[benchmark_name("constant", ODOMETRY)]
    rect = results[benchmark_name("constant", BOTH_PAPER)]
    s = float(np.mean(odo.scenario.slip.at(1.0)))
    bench = odo.scenario.trajectory
    model = drift_model(bench, s)
    bounds = np.asarray(bench.move_boundaries)
    m, mr = odo.metrics, rect.metrics
    t = odo.column("t")
    head = np.degrees(odo.column("theta_true") - odo.column("theta_ref"))
    back_leg = (t >= bounds[2]) & (t <= bounds[6])
    after_b = float(np.median(head[back_leg]))  # moves C-F: the heading stays put
    err_est = np.hypot(
        odo.column("x_est") - odo.column("x_ref"), odo.column("y_est") - odo.column("y_ref")
    )
    ref, _ = bench.sample(np.linspace(bounds[2], bounds[6], 20_001))
    back = float(np.hypot(*np.diff(ref[:, :2], axis=0).T).sum())
    far = float(np.hypot(*bench.sample(np.linspace(0, bench.duration, 2001))[0][:, :2].T).max())
    rect_err = _tracking_norm(rect)
    t_max = float(rect.column("t")[int(np.argmax(rect_err))])
    t_fix = _first_fix(rect)
    mm = 1e3
    return "\n".join(
        [
            "## Fig. 13: why odometry alone is far off",
            "",
            f'The paper says of its Fig. 13 (constant slip) that "there is a slight '
            'positioning error during the motion". Odometry alone ends '
            f"**{mm * m['tracking_position_final_m']:.0f} mm** from the target here (RMS "
            f"{mm * m['tracking_position_rms_m']:.0f} mm), and that is no defect of the "
            "simulation:",
            "",
            f"- With kappa = 1 and {100 * s:g} % slip on every wheel, the vehicle makes "
            f"{100 * (1 - s):g} % of every displacement *and of every rotation* the odometry "
            "reports, while the estimate keeps to the reference (within "
            f"{mm * float(err_est.max()):.1f} mm of it throughout).",
            f"- The lengths alone would do no harm at the end: the benchmark is a closed loop, "
            f"and {100 * (1 - s):g} % of a closed loop is closed (final "
            f"{mm * model['length'][0]:.0f} mm; at most {mm * model['length'][1]:.0f} mm on the "
            f"way, {100 * s:g} % of the {far:.2f} m to the far corner).",
            "- The rotations do the damage: the 90 deg arc of move A and the 90 deg turn B leave "
            f"the true heading {abs(after_b):.1f} deg behind the estimate (measured, median "
            "over moves C-F; "
            f"{100 * s:g} % of 180 deg), so the whole way back (moves C-F, {back:.2f} m) is "
            f"driven turned by that angle: the heading error alone ends "
            f"{mm * model['heading'][0]:.0f} mm off.",
            f"- Both together, computed from the reference alone: "
            f"{mm * model['full'][0]:.1f} mm; simulated: "
            f"{mm * m['tracking_position_final_m']:.1f} mm. The explanation is complete.",
            "",
            f"So the encoders alone cannot show a slight error on this benchmark at "
            f"{100 * s:g} % slip. The paper's text does not say which system its Fig. 13 shows; "
            'its "slight error" is what its own rectified system makes (right panel, '
            f"`both-paper`): RMS {mm * mr['tracking_position_rms_m']:.1f} mm, final "
            f"{mm * mr['tracking_position_final_m']:.1f} mm, at most "
            f"{mm * mr['tracking_position_max_m']:.1f} mm at t = {t_max:.1f} s"
            + (
                f", the end of the dead reckoning before the first fix (t = {t_fix:g} s)."
                if abs(t_max - t_fix) <= 0.5
                else "."
            ),
            "",
        ]
    )


def _tracking_norm(result: SimResult) -> np.ndarray:
    return np.hypot(
        result.column("x_true") - result.column("x_ref"),
        result.column("y_true") - result.column("y_ref"),
    )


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
    story = (benchmark_name("constant", ODOMETRY), benchmark_name("constant", BOTH_PAPER))
    if all(n in results for n in story):
        lines += [odometry_story(results)]

    header = ["slip", "estimator", *(h for h, _, _ in tables.ERROR_COLUMNS), "scenario"]
    lines += [
        "## Benchmark: every estimator on every slip scenario",
        "",
        "Benchmark trajectory (moves A-G, then 5 s at rest), default vehicle and "
        "controller, ideal fixes every 3 s. `both` = symptomatic + per-wheel preventive, "
        "`both-paper` = symptomatic + the paper's one beta. The paper's configuration: "
        f"T_f = {PAPER_LOWPASS_S:g} s for every symptomatic row; the estimators' tuned "
        "defaults run in the comparison below.",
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
        "benchmark runs above but for the symptomatic estimators, which run their tuned T_f "
        "here; `varying-realistic` has noisy (10 mm, 0.5 deg), late "
        "(100 ms), dropped (10 %) and outlying (2 %, 0.5 m) fixes. Ratio = tracking RMS / "
        "the oracle's on the same scenario.",
        "",
        compare.tuning_paragraph(),
        "",
        compare.compare_table(rows),
    ]
    lines += compare.skipped_lines(compare.not_installed(rows))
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


# --------------------------------------------------------------------------- docs


DOCS_FIGURES = (
    "fig06_step_symptomatic_tf4.png",
    "fig08_step_both_tf4.png",
    "fig09_step_both_tf7.png",
    "fig13_constant_slip.png",
    "fig15_varying_slip_rectified.png",
)
"""The figures ``--docs`` copies into ``DOCS_DIR/img/``: those the results page embeds,
:data:`LEAD_FIGURE` (the README's) among them."""

LEAD_FIGURE = "fig15_varying_slip_rectified.png"
"""The README's lead image (``docs/img/<this>``)."""

STEP_DOCS_FIGURES = DOCS_FIGURES[:3]
"""The figures of the results page's step-response section; the others follow the benchmark's."""


def _cpu_model() -> str:
    """The processor's model name from /proc/cpuinfo ('' where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return platform.processor()


def machine_line() -> str:
    """This machine as one phrase: architecture, cores, processor, OS, Python and the kernels'
    backend (with numba's version when it compiles them)."""
    from . import backend

    kind = backend()
    if kind == "numba":
        import numba

        kind = f"numba {numba.__version__}"
    cpu = _cpu_model()
    parts = [
        platform.machine() or "unknown architecture",
        f"{os.cpu_count() or '?'} cores" + (f" ({cpu})" if cpu else ""),
        f"{platform.system()} {platform.release()}".strip(),
        f"Python {platform.python_version()}",
        f"kernels: {kind}",
    ]
    return ", ".join(parts)


def docs_command(
    out_dir: str | os.PathLike[str], docs_dir: str | os.PathLike[str], quick: bool
) -> str:
    """The command line that writes the results page, with the paths as given."""
    cmd = f"mecanum reproduce --out {os.fspath(out_dir)} --docs {os.fspath(docs_dir)}"
    return cmd + (" --quick" if quick else "")


def docs_header(command: str, elapsed_s: float, date: str | None = None) -> str:
    """The results page's header line: the command, the date (UTC), mecanum's version, the
    machine and the run's wall time."""
    day = date or datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
    return (
        f"Generated by `{command}` on {day} (UTC) with mecanum {__version__} on "
        f"{machine_line()}; the run, figures and comparison included, took "
        f"{elapsed_s:.0f} s."
    )


def _vision_text(v: dict[str, Any]) -> str:
    return (
        f"fixes every {v['period']:g} s with {1e3 * v['noise_xy']:g} mm and "
        f"{math.degrees(v['noise_heading']):g} deg of noise, {1e3 * v['latency']:g} ms "
        f"latency, {100 * v['dropout']:g} % dropped and {100 * v['outliers']:g} % outliers "
        f"of {v['outlier_size']:g} m (seed {v['seed']})"
    )


def _setup_text(results: dict[str, SimResult]) -> str:
    sc = results[benchmark_name(SLIP_SCENARIOS[0], ODOMETRY)].scenario
    parts = []
    for name in SLIP_SCENARIOS:
        profile = slip_mod.scenario(name)
        at = np.array([profile.at(t) for t in np.linspace(0.0, sc.duration, 101)])
        if np.all(at == at[0]):
            parts.append(f"`{name}` ({'/'.join(f'{100 * v:g}' for v in at[0])} % on wheels 1-4)")
        else:
            parts.append(f"`{name}` (per wheel, changing with time: Fig. 14)")
    slips = ", ".join(parts)
    return (
        f"The benchmark: moves A-G of the design reference ({sc.trajectory.duration:.1f} s "
        f"of motion, {sc.duration - sc.trajectory.duration:g} s at rest), the default vehicle "
        f"and controller, servo every {1e3 * sc.timing.servo_period:g} ms, position loop "
        f"every {1e3 * sc.timing.position_period:g} ms, exact fixes of the true pose every "
        f"{sc.vision.period:g} s (the first at t = {sc.vision.period:g} s). Slip scenarios: "
        f"{slips}. `both` = symptomatic + per-wheel "
        "preventive rectification, `both-paper` = symptomatic + the paper's one factor for "
        "all wheels; `oracle` runs on the true pose, `oracle-slip` on the true pose and the "
        "true slip, `odometry` on the encoders alone. The scenario file of every run is in "
        "the output directory's `scenarios/` (and `compare/scenarios/`)."
    )


def _paper_rows(results: dict[str, SimResult]) -> list[dict[str, Any]]:
    rows = []
    for slip in SLIP_SCENARIOS:
        oracle = results[benchmark_name(slip, registry.ORACLE)].metrics["tracking_position_rms_m"]
        for est in ESTIMATORS:
            m = results[benchmark_name(slip, est)].metrics
            rms = float(m["tracking_position_rms_m"])
            rows.append(
                {
                    "scenario": slip,
                    "estimator": est,
                    "tracking_position_rms_m": rms,
                    "tracking_position_max_m": float(m["tracking_position_max_m"]),
                    "tracking_position_final_m": float(m["tracking_position_final_m"]),
                    "ratio_to_oracle": rms / oracle if oracle > 0.0 else math.nan,
                }
            )
    return rows


def _step_rows(results: dict[str, SimResult]) -> list[results_page.StepRow]:
    out = []
    for name, d in step_experiments():
        r = results[name]
        t_fix = _first_fix(r)
        m = r.metrics
        out.append(
            results_page.StepRow(
                name=name,
                rectification=_step_description(d),
                first_fix_s=t_fix,
                x_at_first_fix_m=_at(r, "x_true", t_fix) if math.isfinite(t_fix) else math.nan,
                settle_s=settle_time(r),
                final_x_m=float(r.final_pose[0]),
                kappa=tuple(float(v) for v in r.kappa),
                rms_m=float(m["tracking_position_rms_m"]),
                max_m=float(m["tracking_position_max_m"]),
                final_m=float(m["tracking_position_final_m"]),
            )
        )
    return out


def results_data(
    results: dict[str, SimResult],
    rows: Sequence[dict[str, Any]],
    captions: dict[str, str],
    header: str,
) -> results_page.ResultsData:
    """The results page's data from one run: ``results`` by experiment name (every
    experiment of :func:`experiments`), the comparison's ``rows``
    (:func:`mecanum.compare.compare_rows`), the figures' ``captions`` by file name (those of
    :data:`DOCS_FIGURES` are embedded) and the ``header`` line (:func:`docs_header`)."""
    figs = [results_page.Figure(f, captions[f]) for f in DOCS_FIGURES]
    story = (benchmark_name("constant", ODOMETRY), benchmark_name("constant", BOTH_PAPER))
    return results_page.ResultsData(
        header=header,
        setup=_setup_text(results),
        paper_rows=_paper_rows(results),
        paper_note=(
            "Every estimator of the paper on every slip scenario, T_f = "
            f"{PAPER_LOWPASS_S:g} s for every symptomatic row (the design reference's value, "
            "not the tuned defaults): the runs of `report.md`'s benchmark table."
        ),
        compare_rows=list(rows),
        compare_note=(
            "The comparison `report.md` includes: the oracles, odometry, the paper's "
            "estimators, WPILib's `MecanumDrivePoseEstimator` and the Kalman filter, each "
            "with its defaults (the symptomatic estimators with their tuned T_f; "
            "[comparators.md](comparators.md)). `*-ideal`: the fixes above; "
            f"`varying-realistic`: `varying` slip with {_vision_text(compare.REALISTIC_VISION)}."
        ),
        no_fix_estimators=list(compare.NO_FIX_ESTIMATORS),
        settle_tolerance_m=SETTLE_TOLERANCE_M,
        steps=_step_rows(results),
        step_figures=[f for f in figs if f.filename in STEP_DOCS_FIGURES],
        figures=[f for f in figs if f.filename not in STEP_DOCS_FIGURES],
        story=odometry_story(results) if all(n in results for n in story) else "",
        skipped=compare.skipped_lines(compare.not_installed(rows)),
    )


def check_docs_dir(docs_dir: str | os.PathLike[str], option: str = "--docs") -> Path:
    """The docs directory, checked before anything runs: it may exist (its other files are
    left alone) or be created; refused (a :class:`MecanumError` naming ``option``): an
    empty path, an existing file, a directory (or ``img/``) that cannot be written in."""
    text = os.fspath(docs_dir)
    if text == "":
        raise MecanumError(f"{option}: expected a directory path, got an empty string")
    path = Path(os.path.abspath(text))
    check_path_length(path / "img", option, text)
    if path.exists() and not path.is_dir():
        raise MecanumError(f"{option}: {text} is an existing file, expected a directory")
    img = path / "img"
    if img.exists() and not img.is_dir():
        raise MecanumError(f"{option}: {text}/img is an existing file, expected a directory")
    base = next((p for p in (img, path, *path.parents) if p.exists()), None)
    if base is None or not base.is_dir():
        raise MecanumError(f"{option}: cannot write in {base if base else text}")
    probe_writable(base, option, text)  # what the OS says, not the mode bits
    return path


def write_docs(docs_dir: Path, figure_dir: Path, page: str) -> list[Path]:
    """Copy :data:`DOCS_FIGURES` from ``figure_dir`` into ``docs_dir/img/`` and write
    ``docs_dir/results.md``, each file atomically (the directory's other files are left
    alone). Returns the paths written, the page last."""
    img = docs_dir / "img"
    img.mkdir(parents=True, exist_ok=True)
    written = [atomic_write_bytes(img / f, (figure_dir / f).read_bytes()) for f in DOCS_FIGURES]
    written.append(atomic_write_text(docs_dir / "results.md", page))
    return written


# --------------------------------------------------------------------------- run


def _comparison(
    results: dict[str, SimResult],
    exps: Sequence[tuple[str, dict[str, Any]]],
    directory: Path,
    progress: Reporter,
) -> list[dict[str, Any]]:
    """Run :mod:`mecanum.compare` reusing the benchmark results already simulated (only the
    cells not among them run, under a "compare" progress bar), write its output into
    ``directory``; its rows."""
    reuse = {compare.scenario_key(d): results[name] for name, d in exps if name in results}
    cmp_results = compare.run_matrix(reuse=reuse, progress=progress, label="compare")
    return compare.write_outputs(directory, cmp_results)


def run(
    out_dir: str | Path,
    *,
    quick: bool = False,
    progress: Reporter | Callable[[str], None] | None = print_progress,
    docs: str | os.PathLike[str] | None = None,
) -> Path:
    """Run every experiment of :func:`experiments` and write the report into ``out_dir``.

    Writes ``report.md``, ``metrics.csv``, ``scenarios/<name>.toml`` per experiment, the
    figures ``fig06_step_symptomatic_tf4.png`` ... ``fig15_varying_slip_rectified.png`` and
    ``compare/`` (the output of :mod:`mecanum.compare`, whose table report.md includes; the
    comparison reuses the benchmark runs and simulates only its other cells, after the
    figures).

    ``progress`` (a :class:`~mecanum.progress.Reporter`, a ``progress(line)`` callable or
    None for silence) hears "compiling kernels (first run only ...)" before the first
    simulation when the compiled kernels are not cached yet, then three bars: "reproduce"
    over the experiments (each step noted "<experiment> <seconds> s"), "figures" over the
    figures and "compare" over the comparison's own runs. On a terminal a bar redraws
    itself; through a callable it is a line at its start, at most one every 10 s, and one at
    its end.
    ``quick`` leaves out the optional second panels of the figures (every file is still
    written). Output appears only when everything succeeded: it is rendered into a temporary
    directory beside ``out_dir`` and moved in at the end; on failure that directory is
    removed and ``out_dir`` is left as it was. Returns the path of ``report.md``.

    ``docs`` (a directory, checked before anything runs: :func:`check_docs_dir`): after
    ``out_dir`` is published, also write ``docs/results.md`` (:func:`results_data`, rendered
    by :func:`mecanum.report.results.render`, its header naming :func:`docs_command`) and
    copy :data:`DOCS_FIGURES` into ``docs/img/`` (:func:`write_docs`), from the same runs.
    """
    started = time.perf_counter()
    out = Path(out_dir)
    docs_dir = None if docs is None else check_docs_dir(docs)
    reporter = as_reporter(progress)
    page = ""
    with building(out) as tmp:
        scen_dir = tmp / "scenarios"
        scen_dir.mkdir()
        exps = experiments()
        results: dict[str, SimResult] = {}
        compiling_notice(reporter)
        with reporter.bar(len(exps), "reproduce") as bar:
            for name, d in exps:
                text = scenario_toml(d)
                write_text(scen_dir / f"{name}.toml", text)
                sc = scenario_from_toml(text, f"scenarios/{name}.toml")
                t0 = time.perf_counter()
                results[name] = simulate(sc)
                dt = time.perf_counter() - t0
                bar.step(note=f"{_experiment_label(d)} {dt:.2f} s")
        captions = []
        plots = _plots()
        with reporter.bar(len(plots), "figures") as bar:
            for p in plots:
                figures.save_png(p.render(results, quick), tmp / p.filename)
                captions.append((p.filename, p.text(results, quick)))
                bar.step(note=p.filename)
        rows = _comparison(results, exps, tmp / "compare", reporter)
        write_text(
            tmp / "report.md",
            render_report(results, captions, quick=quick, comparators=comparators_section(rows)),
        )
        write_text(tmp / "metrics.csv", metrics_csv(results))
        if docs is not None:
            header = docs_header(docs_command(out_dir, docs, quick), time.perf_counter() - started)
            page = results_page.render(results_data(results, rows, dict(captions), header))
    if docs_dir is not None:
        write_docs(docs_dir, out, page)
    return out / "report.md"
