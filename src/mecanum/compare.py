"""Compare every estimator with honest comparators on the benchmark: ``mecanum compare``.

One closed-loop run per (scenario, estimator) of :func:`comparison_matrix`: the benchmark
trajectory under the ``constant``, ``uneven`` and ``varying`` slip scenarios with ideal fixes
every 3 s (``constant-ideal`` ...), and ``varying-realistic``: varying slip with noisy, late,
dropped and outlying fixes (:data:`REALISTIC_VISION`). Every estimator runs with its default
settings on every scenario: nothing is tuned per scenario.

:func:`run` writes into an output directory ``compare.csv`` (SI units, one row per run,
columns :data:`COLUMNS`), ``compare.md`` (the table in mm, ratio to the oracle, and a
paragraph per scenario generated from the numbers) and ``scenarios/<scenario>_<estimator>.toml``
(the exact scenario of each row); with ``sweep_wpilib`` also ``wpilib_sweep.csv`` and
``wpilib_sweep.md``: WPILib's standard deviations over :data:`SWEEP_STATE_STD` x
:data:`SWEEP_VISION_STD` on the same scenarios, ranked by the mean tracking-RMS ratio to the
oracle. Everything is rendered into a temporary directory beside the output directory and
moved in at the end, so a failure leaves no partial output.

Command line: ``mecanum compare --out DIR [--sweep-wpilib]``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from . import __version__
from .errors import MecanumError
from .estimation import registry
from .output import building, print_progress, write_text
from .params import PLANT_KINDS, WpilibParams
from .progress import Reporter, as_reporter, compiling_notice
from .report import tables
from .scenario import dumps, from_dict
from .sim import SimResult, simulate

ESTIMATORS = registry.names(compared=True)
"""Estimators of the comparison, in table order (the oracle first: the ratios' reference)."""

NO_FIX_ESTIMATORS = registry.names(uses_fixes=False)
"""Estimators that receive the fixes but do not use them."""

IDEAL_VISION: dict[str, Any] = {
    "period": 3.0,
    "latency": 0.0,
    "noise_xy": 0.0,
    "noise_heading": 0.0,
    "dropout": 0.0,
    "outliers": 0.0,
    "seed": 0,
}
"""The ``[vision]`` of the benchmark experiments: an exact fix of the true pose every 3 s."""

IDEAL_SLIPS = ("constant", "uneven", "varying")
"""Slip scenarios run with ideal fixes (scenario names ``<slip>-ideal``)."""

REALISTIC_VISION: dict[str, Any] = {
    "period": 3.0,
    "latency": 0.1,
    "noise_xy": 0.01,
    "noise_heading": math.radians(0.5),
    "dropout": 0.1,
    "outliers": 0.02,
    "outlier_size": 0.5,
    "outlier_heading": 0.0,
    "seed": 1,
}
"""``[vision]`` of ``varying-realistic``: 10 mm / 0.5 deg noise, 100 ms latency, 10 % of the
fixes dropped, 2 % outliers displaced by 0.5 m, seed 1."""

COLUMNS = (
    "scenario",
    "estimator",
    "tracking_position_rms_m",
    "tracking_position_max_m",
    "tracking_position_final_m",
    "estimation_position_rms_m",
    "estimation_heading_rms_rad",
    "max_estimate_jump_m",
    "ratio_to_oracle",
    "fixes_used",
    "fixes_rejected",
)
"""Columns of compare.csv (SI units); ``ratio_to_oracle`` = tracking RMS / the oracle's on
the same scenario."""

SWEEP_STATE_STD = (0.01, 0.03, 0.1, 0.3)
"""WPILib state standard deviations of the sweep (the same for x m, y m and heading rad)."""

SWEEP_VISION_STD = (0.003, 0.01, 0.03, 0.1, 0.3, 0.9)
"""WPILib vision standard deviations of the sweep (the same for x m, y m and heading rad)."""

Progress = Callable[[str], None]


# --------------------------------------------------------------------------- scenarios


PLANTS = PLANT_KINDS
"""Plants the comparison can run on (``--plant``)."""

PHYSICS_FRICTION = 0.3
"""Floor friction of the physics plants' rows: a slippery floor, where slip emerges."""


def _physics_scenarios(plant: str) -> list[tuple[str, dict[str, Any]]]:
    """The rows of a physics plant (``traction``, ``mujoco``): the benchmark with no slip
    profile (slip comes from friction mu = 0.3), ideal and realistic fixes; named
    ``<vision>@<plant>``."""
    return [
        (
            f"{name}@{plant}",
            {
                "trajectory": {"kind": "benchmark"},
                "plant": {"kind": plant, "friction": PHYSICS_FRICTION},
                "vision": dict(vision),
            },
        )
        for name, vision in (("ideal", IDEAL_VISION), ("realistic", REALISTIC_VISION))
    ]


def compare_scenarios(plants: Sequence[str] = ("kinematic",)) -> list[tuple[str, dict[str, Any]]]:
    """(scenario name, scenario dict without ``name`` and ``[estimator]``), in table order:
    for the kinematic plant the slip scenarios, for each physics plant its rows."""
    out: list[tuple[str, dict[str, Any]]] = []
    for plant in plants:
        if plant not in PLANTS:
            raise MecanumError(
                f"--plant: expected some of {', '.join(PLANTS)}, got {str(plant)[:80]!r}"
            )
        if plant == "kinematic":
            out += _kinematic_scenarios()
        else:
            out += _physics_scenarios(plant)
    return out


def _kinematic_scenarios() -> list[tuple[str, dict[str, Any]]]:
    out: list[tuple[str, dict[str, Any]]] = []
    for slip in IDEAL_SLIPS:
        out.append(
            (
                f"{slip}-ideal",
                {
                    "trajectory": {"kind": "benchmark"},
                    "slip": {"kind": slip},
                    "vision": dict(IDEAL_VISION),
                },
            )
        )
    out.append(
        (
            "varying-realistic",
            {
                "trajectory": {"kind": "benchmark"},
                "slip": {"kind": "varying"},
                "vision": dict(REALISTIC_VISION),
            },
        )
    )
    return out


SCENARIOS = tuple(name for name, _ in compare_scenarios())
"""Scenario names of the comparison, in table order."""


def cell_name(scenario: str, estimator: str) -> str:
    """Name of one run (its scenario file is ``scenarios/<name>.toml``)."""
    return f"{scenario}_{estimator}"


def comparison_matrix(
    plants: Sequence[str] = ("kinematic",),
) -> list[tuple[str, str, dict[str, Any]]]:
    """Every (scenario name, estimator, scenario dict) of the comparison on ``plants``,
    ordered by scenario, then estimator (:data:`ESTIMATORS`). The dicts are in the TOML
    schema and carry no estimator settings: every estimator runs with its defaults."""
    out = []
    for scen, base in compare_scenarios(plants):
        for est in ESTIMATORS:
            data = {"name": cell_name(scen, est), **copy.deepcopy(base)}
            data["estimator"] = {"kind": est}
            out.append((scen, est, data))
    return out


def scenario_key(data: Mapping[str, Any]) -> str:
    """What identifies a run: the scenario's TOML without its ``name`` (two dicts with the
    same key describe the same simulation)."""
    return dumps({k: v for k, v in data.items() if k != "name"})


# --------------------------------------------------------------------------- running


def _silent(_: str) -> None:
    pass


def run_matrix(
    matrix: Sequence[tuple[str, str, dict[str, Any]]] | None = None,
    *,
    progress: Reporter | Progress | None = _silent,
    reuse: Mapping[str, SimResult] | None = None,
    label: str = "compare",
) -> dict[tuple[str, str], SimResult]:
    """Simulate every cell of ``matrix`` (default :func:`comparison_matrix`).

    ``reuse`` maps :func:`scenario_key` of a scenario already simulated to its result: such
    cells are not run again. ``progress`` (a :class:`~mecanum.progress.Reporter`, a
    ``progress(line)`` callable or None) shows a bar named ``label`` over the cells to
    simulate, each step noted "scenario estimator seconds s". Estimators whose extra is not
    installed are skipped (one line each, before the bar; their cells are absent). Returns
    the results by (scenario, estimator).
    """
    reporter = as_reporter(progress)
    cells = comparison_matrix() if matrix is None else list(matrix)
    reuse = reuse or {}
    missing = sorted(
        {e for _, e, _ in cells if not registry.available(registry.spec(e))},
        key=ESTIMATORS.index,
    )
    for est in missing:
        reporter.say(f"skipping {est}: not installed ({registry.install_hint(registry.spec(est))})")
    cells = [c for c in cells if c[1] not in missing]
    todo = [c for c in cells if scenario_key(c[2]) not in reuse]
    results: dict[tuple[str, str], SimResult] = {}
    with reporter.bar(len(todo), label) as bar:
        for scen, est, data in cells:
            key = scenario_key(data)
            if key in reuse:
                results[scen, est] = reuse[key]
                continue
            sc = from_dict(data, f"scenarios/{data['name']}.toml")
            t0 = time.perf_counter()
            results[scen, est] = simulate(sc)
            bar.step(note=f"{scen} {est} {time.perf_counter() - t0:.2f} s")
    return results


def compare_rows(results: Mapping[tuple[str, str], SimResult]) -> list[dict[str, Any]]:
    """One dict per run (keys :data:`COLUMNS`, SI units), in the order of ``results``.

    ``ratio_to_oracle`` is NaN for a scenario without an oracle run."""
    rows = []
    for (scen, est), r in results.items():
        m = r.metrics
        oracle = results.get((scen, registry.ORACLE))
        ref = oracle.metrics["tracking_position_rms_m"] if oracle is not None else math.nan
        ratio = m["tracking_position_rms_m"] / ref if ref > 0.0 else math.nan
        row: dict[str, Any] = {"scenario": scen, "estimator": est}
        for col in COLUMNS[2:8]:
            row[col] = float(m[col])
        row["ratio_to_oracle"] = float(ratio)
        row["fixes_used"] = int(r.counters.get("fixes_used", 0))
        row["fixes_rejected"] = int(r.counters.get("fixes_rejected", 0))
        rows.append(row)
    return rows


def compare_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """compare.csv: header :data:`COLUMNS`, SI units, floats round-tripping exactly."""
    return tables.rows_to_csv(COLUMNS, [[r[c] for c in COLUMNS] for r in rows])


# --------------------------------------------------------------------------- markdown

_MD_HEADER = (
    "scenario",
    "estimator",
    "tracking RMS (mm)",
    "tracking max (mm)",
    "tracking final (mm)",
    "estimation RMS (mm)",
    "estimation heading RMS (deg)",
    "max estimate jump (mm)",
    "ratio to oracle",
    "fixes used",
    "fixes rejected",
)


def compare_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The comparison as a markdown table: mm, deg, the ratio to the oracle, fix counters
    (``-`` for the estimators that ignore fixes)."""
    body = []
    for r in rows:
        ignores = r["estimator"] in NO_FIX_ESTIMATORS
        body.append(
            [
                r["scenario"],
                r["estimator"],
                1e3 * r["tracking_position_rms_m"],
                1e3 * r["tracking_position_max_m"],
                1e3 * r["tracking_position_final_m"],
                1e3 * r["estimation_position_rms_m"],
                math.degrees(r["estimation_heading_rms_rad"]),
                1e3 * r["max_estimate_jump_m"],
                r["ratio_to_oracle"],
                "-" if ignores else str(r["fixes_used"]),
                "-" if ignores else str(r["fixes_rejected"]),
            ]
        )
    align = ["l", "l"] + ["r"] * (len(_MD_HEADER) - 2)
    return tables.markdown_table(_MD_HEADER, body, align=align)


def _mm(x: float) -> str:
    mm = 1e3 * x
    return f"{mm:.1f} mm" if abs(mm) >= 1.0 else f"{mm:.2f} mm"


def _x(ratio: float) -> str:
    return f"{ratio:.2f}x" if ratio < 10.0 else f"{ratio:.0f}x"


def scenario_summary(scenario: str, rows: Sequence[Mapping[str, Any]]) -> str:
    """A paragraph on one scenario, generated from its rows: who tracks best, the ranking
    of the fix-using estimators, odometry, estimate jumps and rejected fixes."""
    mine = {r["estimator"]: r for r in rows if r["scenario"] == scenario}
    parts = [f"**{scenario}**:"]
    oracle = mine.get(registry.ORACLE)
    users = sorted(
        (r for e, r in mine.items() if e not in NO_FIX_ESTIMATORS),
        key=lambda r: r["tracking_position_rms_m"],
    )
    if oracle is not None:
        parts.append(
            f"the oracle (true pose) tracks to {_mm(oracle['tracking_position_rms_m'])} RMS."
        )
    if users:
        best = users[0]
        parts.append(
            f"Best of the vision-using estimators: `{best['estimator']}`, "
            f"{_mm(best['tracking_position_rms_m'])} RMS ({_x(best['ratio_to_oracle'])} "
            f"the oracle), final error {_mm(best['tracking_position_final_m'])}."
        )
        if len(users) > 1:
            order = ", ".join(
                f"`{r['estimator']}` {_mm(r['tracking_position_rms_m'])}" for r in users[1:]
            )
            parts.append(f"Then, by tracking RMS: {order}.")
    odo = mine.get(registry.ODOMETRY)
    if odo is not None:
        parts.append(
            f"Odometry alone: {_mm(odo['tracking_position_rms_m'])} RMS, "
            f"{_mm(odo['tracking_position_final_m'])} at the end."
        )
        worse = [
            r["estimator"]
            for r in users
            if r["tracking_position_rms_m"] >= odo["tracking_position_rms_m"]
        ]
        if worse:
            parts.append("Not better than odometry: " + ", ".join(f"`{e}`" for e in worse) + ".")
        else:
            parts.append("Every vision-using estimator beats odometry.")
    if users:
        jump = max(users, key=lambda r: r["max_estimate_jump_m"])
        calm = min(users, key=lambda r: r["max_estimate_jump_m"])
        parts.append(
            f"Largest estimate jump: `{jump['estimator']}` {_mm(jump['max_estimate_jump_m'])}; "
            f"smallest: `{calm['estimator']}` {_mm(calm['max_estimate_jump_m'])}."
        )
    rejected = [r for r in users if r["fixes_rejected"] > 0]
    if rejected:
        parts.append(
            "Fixes rejected: "
            + ", ".join(f"`{r['estimator']}` {r['fixes_rejected']}" for r in rejected)
            + "."
        )
    return " ".join(parts)


def not_installed(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The estimators of :data:`ESTIMATORS` absent from ``rows`` because their extra is not
    installed here, in table order."""
    ran = {r["estimator"] for r in rows}
    return [e for e in ESTIMATORS if e not in ran and not registry.available(registry.spec(e))]


def skipped_lines(skipped: Sequence[str]) -> list[str]:
    """Markdown lines naming the estimators a report skipped because their extra is not
    installed, with the install command of each (none: no lines)."""
    if not skipped:
        return []
    return [
        "Skipped, not installed here: "
        + ", ".join(f"`{e}` ({registry.install_hint(registry.spec(e))})" for e in skipped)
        + ".",
        "",
    ]


def tuning_paragraph(vision_period: float = IDEAL_VISION["period"]) -> str:
    """How the defaults of the tuned estimators were chosen (one paragraph): WPILib's
    standard deviations by :func:`run_sweep`, every symptomatic T_f by ``mecanum tune``,
    both by the lowest mean tracking-RMS ratio to the oracle."""
    wp = WpilibParams()
    tfs = ", ".join(
        f"`{name}` {registry.default_lowpass(registry.spec(name), vision_period):.3g} s"
        for name in registry.TUNED_LOWPASS
    )
    laws = "; ".join(
        f"`{name}` {a:g} x T_v^{b:g}" if b else f"`{name}` {a:g} s at every T_v"
        for name, (a, b) in registry.TUNED_LOWPASS.items()
    )
    return (
        "Tuned defaults, one procedure for all: the setting with the lowest mean tracking-RMS "
        "ratio to the oracle over these scenarios. WPILib: state std "
        f"{wp.state_std[0]:g}, vision std {wp.vision_std[0]:g} (`--sweep-wpilib`). The "
        f"symptomatic low-pass T_f at T_v = {vision_period:g} s: {tfs} (`mecanum tune` over "
        f"T_v = 1-10 s, with the traction floor and three seeds: {laws}; docs/tune/tune.md)."
    )


def compare_markdown(rows: Sequence[Mapping[str, Any]], *, heading_level: int = 1) -> str:
    """compare.md: title, command, what was run, the table and one paragraph per scenario."""
    h = "#" * heading_level
    scen_names = list(dict.fromkeys(r["scenario"] for r in rows))
    vis = REALISTIC_VISION
    lines = [
        f"{h} Estimator comparison on the benchmark",
        "",
        f"Produced by `mecanum compare --out DIR` (mecanum {__version__}; equivalently "
        "`mecanum.compare.run(out_dir)`). `compare.csv` holds the same numbers in SI units; "
        "`scenarios/<scenario>_<estimator>.toml` is the exact scenario of each row.",
        "",
        "Benchmark trajectory (moves A-G, then 5 s at rest), default vehicle and controller. "
        "`*-ideal`: exact fixes every 3 s. `varying-realistic`: varying slip, fixes every "
        f"{vis['period']:g} s with {1e3 * vis['noise_xy']:g} mm / "
        f"{math.degrees(vis['noise_heading']):g} deg noise, {1e3 * vis['latency']:g} ms "
        f"latency, {100 * vis['dropout']:g} % dropped, {100 * vis['outliers']:g} % outliers "
        f"of {vis['outlier_size']:g} m (seed {vis['seed']}). Every estimator uses its default "
        "settings on every scenario. Tracking = true - reference, estimation = estimate - "
        "true (Euclidean, sampled every position-loop period); jump = largest change of "
        "(estimate - true) between servo samples; ratio = tracking RMS / the oracle's.",
        "",
        tuning_paragraph(),
        "",
        compare_table(rows),
    ]
    lines += skipped_lines(not_installed(rows))
    for scen in scen_names:
        lines += [scenario_summary(scen, rows), ""]
    return "\n".join(lines).rstrip("\n") + "\n"


# --------------------------------------------------------------------------- WPILib sweep


def sweep_settings() -> list[tuple[float, float]]:
    """(state std, vision std) pairs of the WPILib sweep, state-major."""
    return [(s, v) for s in SWEEP_STATE_STD for v in SWEEP_VISION_STD]


def sweep_matrix(state_std: float, vision_std: float) -> list[tuple[str, str, dict[str, Any]]]:
    """The wpilib cells of :func:`comparison_matrix` with ``[wpilib]`` set to one setting."""
    out = []
    for scen, est, data in comparison_matrix():
        if est != registry.WPILIB:
            continue
        d = copy.deepcopy(data)
        d["name"] = f"{cell_name(scen, est)}_s{state_std:g}_v{vision_std:g}"
        d[registry.WPILIB] = {"state_std": [state_std] * 3, "vision_std": [vision_std] * 3}
        out.append((scen, est, d))
    return out


def run_sweep(
    oracle: Mapping[str, float],
    *,
    progress: Reporter | Progress | None = _silent,
    settings: Iterable[tuple[float, float]] | None = None,
) -> list[dict[str, Any]]:
    """Run WPILib on every compare scenario for each setting (default :func:`sweep_settings`).

    ``oracle`` maps each scenario name to the oracle's tracking RMS (m). Returns one dict
    per setting: ``state_std``, ``vision_std``, ``<scenario>`` (tracking RMS ratio to the
    oracle) per scenario and ``mean_ratio``, in the order run. ``progress`` shows a
    "wpilib sweep" bar over the settings (as :func:`run_matrix`).
    """
    settings = list(sweep_settings() if settings is None else settings)
    reporter = as_reporter(progress)
    rows = []
    with reporter.bar(len(settings), "wpilib sweep") as bar:
        for s, v in settings:
            t0 = time.perf_counter()
            res = run_matrix(sweep_matrix(s, v))
            row: dict[str, Any] = {"state_std": s, "vision_std": v}
            ratios = []
            for scen in SCENARIOS:
                ratio = res[scen, registry.WPILIB].metrics["tracking_position_rms_m"] / oracle[scen]
                row[scen] = ratio
                ratios.append(ratio)
            row["mean_ratio"] = sum(ratios) / len(ratios)
            rows.append(row)
            bar.step(
                note=f"state_std {s:g} vision_std {v:g}: mean ratio {row['mean_ratio']:.3f} "
                f"{time.perf_counter() - t0:.2f} s"
            )
    return rows


def best_setting(rows: Sequence[Mapping[str, Any]]) -> Mapping[str, Any]:
    """The sweep row with the lowest mean ratio (the first on a tie)."""
    return min(rows, key=lambda r: r["mean_ratio"])


def sweep_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """wpilib_sweep.csv: state_std, vision_std, one ratio column per scenario, mean_ratio."""
    header = ["state_std", "vision_std", *SCENARIOS, "mean_ratio"]
    return tables.rows_to_csv(header, [[r[c] for c in header] for r in rows])


def sweep_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The sweep as a markdown table (ratios to the oracle, 2 decimals; best row in bold)."""
    best = best_setting(rows)
    header = ["state std", "vision std", *SCENARIOS, "mean ratio"]
    body = []
    for r in rows:
        cells = [f"{r['state_std']:g}", f"{r['vision_std']:g}"]
        cells += [tables.fmt(float(r[s])) for s in SCENARIOS]
        cells.append(tables.fmt(float(r["mean_ratio"])))
        if r is best:
            cells = [f"**{c}**" for c in cells]
        body.append(cells)
    return tables.markdown_table(header, body, align=["r"] * len(header))


def sweep_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """wpilib_sweep.md: the command, the table and the best setting."""
    best = best_setting(rows)
    return "\n".join(
        [
            "# WPILib MecanumDrivePoseEstimator: standard-deviation sweep",
            "",
            "Produced by `mecanum compare --out DIR --sweep-wpilib` (mecanum "
            f"{__version__}). Each setting gives WPILib the same standard deviation for x (m), "
            "y (m) and heading (rad): `state_std` for its odometry, `vision_std` for the "
            "fixes (the `[wpilib]` section of the scenario files). Cells: tracking RMS / the "
            "oracle's on the same scenario (`compare.csv`); mean over the scenarios.",
            "",
            sweep_table(rows),
            f"Best (lowest mean ratio): state_std = {best['state_std']:g}, vision_std = "
            f"{best['vision_std']:g}, mean ratio {best['mean_ratio']:.3f}.",
            "",
        ]
    )


# --------------------------------------------------------------------------- run


def write_outputs(
    directory: Path,
    results: Mapping[tuple[str, str], SimResult],
    matrix: Sequence[tuple[str, str, dict[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Write compare.csv, compare.md and scenarios/*.toml of ``results`` into ``directory``
    (plain writes: the caller makes them atomic). Returns the rows."""
    cells = comparison_matrix() if matrix is None else matrix
    scen_dir = directory / "scenarios"
    scen_dir.mkdir(parents=True, exist_ok=True)
    for scen, est, data in cells:
        if (scen, est) in results:
            write_text(scen_dir / f"{data['name']}.toml", dumps(data))
    rows = compare_rows(results)
    write_text(directory / "compare.csv", compare_csv(rows))
    write_text(directory / "compare.md", compare_markdown(rows))
    return rows


def run(
    out_dir: str | Path,
    *,
    progress: Reporter | Progress | None = print_progress,
    sweep_wpilib: bool = False,
    plants: Sequence[str] = ("kinematic",),
) -> Path:
    """Run the comparison and write it into ``out_dir``; returns the path of compare.md.

    Writes ``compare.csv``, ``compare.md`` and ``scenarios/*.toml`` (and with
    ``sweep_wpilib`` ``wpilib_sweep.csv`` / ``.md``); ``plants`` adds the rows of the
    physics plants (:func:`compare_scenarios`). ``progress`` (a
    :class:`~mecanum.progress.Reporter`, a ``progress(line)`` callable or None) hears
    "compiling kernels (first run only ...)" before the first run when the kernels are not
    cached yet, then a "compare" bar over the runs (and a "wpilib sweep" bar).
    Output appears only when everything succeeded (temporary directory, moved in at the
    end); on failure ``out_dir`` is left as it was.
    """
    out = Path(out_dir)
    matrix = comparison_matrix(plants)
    wp = registry.spec(registry.WPILIB)
    if sweep_wpilib and not registry.available(wp):
        raise MecanumError(f"--sweep-wpilib: needs robotpy-wpimath ({registry.install_hint(wp)})")
    if sweep_wpilib and "kinematic" not in plants:  # its ratios are to that plant's oracle
        raise MecanumError(
            "--sweep-wpilib: WPILib's sweep runs on the kinematic plant, scored against its "
            "oracle: --plant must include kinematic"
        )
    reporter = as_reporter(progress)
    with building(out) as tmp:
        compiling_notice(reporter)
        results = run_matrix(matrix, progress=reporter)
        rows = write_outputs(tmp, results, matrix)
        if sweep_wpilib:
            oracle = {
                r["scenario"]: r["tracking_position_rms_m"]
                for r in rows
                if r["estimator"] == registry.ORACLE
            }
            sweep = run_sweep(oracle, progress=reporter)
            write_text(tmp / "wpilib_sweep.csv", sweep_csv(sweep))
            write_text(tmp / "wpilib_sweep.md", sweep_markdown(sweep))
            best = best_setting(sweep)
            reporter.say(
                f"best wpilib setting: state_std {best['state_std']:g}, vision_std "
                f"{best['vision_std']:g} (mean ratio to oracle {best['mean_ratio']:.3f})"
            )
    return out / "compare.md"
