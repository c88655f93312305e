"""The fault matrix: what every fault costs every estimator, on every plant.

    python benchmarks/fault_matrix.py                  # docs/faults.md + docs/faults.csv
    python benchmarks/fault_matrix.py --quick          # kinematic plant, 1 seed, sweep ends
    python benchmarks/fault_matrix.py --plants kinematic,traction,mujoco --jobs 2
    python benchmarks/fault_matrix.py --estimators both,kalman --md out.md --csv out.csv

Each run is the benchmark (moves A-G, then 5 s at rest) with exact fixes every 3 s, the rows
``*-ideal`` / ``ideal@<plant>`` of ``mecanum compare``: on the kinematic plant under the
``varying`` slip (paper Fig. 14), on the physics plants on a mu = 0.3 floor with no slip
profile. One fault (a ``[faults]`` setting, or a ``[vision]`` sweep level) is added to that
fault-free run, everything else unchanged, and the run is scored as ``mecanum compare``
scores it: tracking error (true - reference) and estimation error (estimate - true), RMS and
maximum, each also divided by the same estimator's fault-free value on the same plant.

Faults that draw random numbers (glitches, rate noise, fix jitter, stale / future fixes,
dropouts, outliers) run over ``--seeds`` seeds (``vision.seed`` = ``faults.seed`` = 0..N-1):
RMS values are pooled (root of the mean square over the seeds), maxima are the largest.
The MuJoCo plant (slow: about 15x real time) runs the drive and encoder faults only, with one
seed (the fix faults and vision sweeps act on the estimators alone: the two compiled plants
show them).

Every estimator of ``mecanum compare`` runs with its defaults (``rectified`` is left out:
it is ``[rectification]`` as written, i.e. one of the presets); an estimator whose extra is
not installed is skipped and named. Runs go to ``--jobs`` worker processes.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import os
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]

# --------------------------------------------------------------------------- the cases

WINDOW = (10.0, 20.0)
"""Window of the dead and locked wheel (s): moves A-B of the benchmark."""

STUCK_WINDOW = (20.0, 30.0)
"""Window of the stuck encoder (s)."""


@dataclasses.dataclass(frozen=True)
class Case:
    """One fault: its name, what it does, the scenario sections it sets, and whether it
    draws random numbers (then it runs over the seeds)."""

    name: str
    group: str
    """``drive``, ``encoder``, ``fix`` or the name of a sweep (``dropout`` ...)."""
    what: str
    patch: dict[str, dict[str, Any]]
    random: bool = False
    level: float | None = None
    """The swept value (sweeps only)."""
    plants: tuple[str, ...] | None = None
    """Plants it applies to (None: all)."""
    note: str = ""


FAULT_FREE = Case("fault-free", "none", "the benchmark as it is: no fault", {})

FAULT_CASES: tuple[Case, ...] = (
    Case(
        "dead wheel",
        "drive",
        "front-left drive gives no torque from 10 to 20 s (the wheel turns only as the "
        "chassis drags it)",
        {"faults": {"dead_wheel": 1, "dead_start": WINDOW[0], "dead_end": WINDOW[1]}},
    ),
    Case(
        "locked wheel",
        "drive",
        "front-left wheel braked from 10 to 20 s (rate held at zero: it slides)",
        {"faults": {"locked_wheel": 1, "locked_start": WINDOW[0], "locked_end": WINDOW[1]}},
        plants=("traction", "mujoco"),
        note="needs floor forces: not on the kinematic plant",
    ),
    Case(
        "weak drive",
        "drive",
        "rear-right drive limited to 2 N·m (the others 40 N·m) for the whole run",
        {"faults": {"torque_limits": [40.0, 40.0, 40.0, 2.0]}},
    ),
    Case(
        "actuator lag",
        "drive",
        "first-order lag of 0.2 s between every torque command and the torque",
        {"faults": {"actuator_lag": 0.2}},
    ),
    Case(
        "coarse encoders",
        "encoder",
        "256 counts/rev on every wheel (the fault-free run has ideal angles)",
        {"faults": {"counts_per_rev": [256, 256, 256, 256]}},
    ),
    Case(
        "encoder glitches",
        "encoder",
        "per wheel, 0.2 glitches/s of ±50 counts of 2π/4096 rad (7.7 mm of wheel surface), "
        "kept from then on",
        {"faults": {"glitch_rate": 0.2, "glitch_counts": 50}},
        random=True,
    ),
    Case(
        "stuck encoder",
        "encoder",
        "front-right encoder reading frozen from 20 to 30 s (the drive keeps running)",
        {
            "faults": {
                "stuck_wheel": 2,
                "stuck_start": STUCK_WINDOW[0],
                "stuck_end": STUCK_WINDOW[1],
            }
        },
    ),
    Case(
        "rate noise",
        "encoder",
        "Gaussian noise of 1 rad/s on the drives' wheel-rate measurement (the servo's input)",
        {"faults": {"rate_noise": 1.0}},
        random=True,
    ),
    Case(
        "fix jitter",
        "fix",
        "each fix delayed by U[0, 4 s] more: out of order, and mostly older than the "
        "estimators' 0.5 s history",
        {"faults": {"fix_latency_jitter": 4.0}},
        random=True,
    ),
    Case(
        "stale fixes",
        "fix",
        "30 % of the fixes arrive 5 s late (stamped with their capture time)",
        {"faults": {"stale_fraction": 0.3, "stale_delay": 5.0}},
        random=True,
    ),
    Case(
        "future-stamped fixes",
        "fix",
        "30 % of the fixes stamped 1 s after their capture (a clock error)",
        {"faults": {"future_fraction": 0.3, "future_offset": 1.0}},
        random=True,
    ),
    Case(
        "bursty dropouts",
        "fix",
        "30 % of the fixes lost in bursts of 4 on average (Gilbert-Elliott); compare with "
        "the independent 30 % of the dropout sweep",
        {"vision": {"dropout": 0.3}, "faults": {"burst_length": 4.0}},
        random=True,
    ),
)
"""Every fault of ``[faults]`` (docs/scenario.md), one case each."""

SWEEPS: dict[str, tuple[str, tuple[float, ...]]] = {
    "dropout": ("fraction of the fixes that never arrive", (0.1, 0.3, 0.5, 0.7, 0.9)),
    "outliers": (
        "fraction of the fixes displaced by 1 m in a random direction",
        (0.02, 0.05, 0.1, 0.2),
    ),
    "latency": ("delay between a fix's capture and its arrival, s", (0.1, 0.5, 1.0, 2.0)),
}
"""The vision sweeps: (what, levels); level 0 is the fault-free run."""


def _sweep_case(sweep: str, level: float) -> Case:
    vision: dict[str, Any] = {sweep: level}
    if sweep == "outliers":
        vision["outlier_size"] = 1.0
    label = f"{100 * level:g} %" if sweep != "latency" else f"{level:g} s"
    return Case(
        f"{sweep} {label}",
        sweep,
        f"{SWEEPS[sweep][0]}: {label}",
        {"vision": vision},
        random=sweep != "latency",
        level=level,
    )


def sweep_cases(levels_per_sweep: int | None = None) -> list[Case]:
    """The sweep levels as cases (all, or the last ``levels_per_sweep`` of each)."""
    out = []
    for sweep, (_, levels) in SWEEPS.items():
        chosen = levels if levels_per_sweep is None else levels[-levels_per_sweep:]
        out += [_sweep_case(sweep, lv) for lv in chosen]
    return out


COVERED_ELSEWHERE = {
    "seed",
    "dead_start",
    "dead_end",
    "locked_start",
    "locked_end",
    "stuck_start",
    "stuck_end",
    "glitch_counts",
    "stale_delay",
    "future_offset",
}
"""FaultParams fields that are not faults of their own (windows, sizes, the seed)."""


def uncovered_faults() -> list[str]:
    """FaultParams fields that no case sets (empty when every fault kind is covered)."""
    from mecanum.params import FaultParams

    touched = {k for c in FAULT_CASES for k in c.patch.get("faults", {})}
    return [
        f.name
        for f in dataclasses.fields(FaultParams)
        if f.name not in touched and f.name not in COVERED_ELSEWHERE
    ]


# --------------------------------------------------------------------------- scenarios


def base_scenario(plant: str) -> dict[str, Any]:
    """The fault-free run on ``plant``: exactly the scenario of ``mecanum compare``'s
    ``varying-ideal`` (kinematic) or ``ideal@<plant>`` row, without a log."""
    from mecanum import compare

    wanted = "varying-ideal" if plant == "kinematic" else f"ideal@{plant}"
    for name, data in compare.compare_scenarios((plant,)):
        if name == wanted:
            out = copy.deepcopy(data)
            out["output"] = {"log_period": 0.0}
            return out
    raise SystemExit(f"fault_matrix: no {wanted!r} scenario in mecanum.compare")


def case_scenario(plant: str, case: Case, estimator: str, seed: int) -> dict[str, Any]:
    """The scenario dict of one run."""
    data = base_scenario(plant)
    for section, values in case.patch.items():
        data.setdefault(section, {}).update(copy.deepcopy(values))
    if case.random:
        data.setdefault("vision", {})["seed"] = seed
        data.setdefault("faults", {})["seed"] = seed
    data["name"] = f"{plant}_{case.name.replace(' ', '-')}_{estimator}_s{seed}"
    data["estimator"] = {"kind": estimator}
    return data


@dataclasses.dataclass(frozen=True)
class Task:
    plant: str
    case: str
    estimator: str
    seed: int
    data: dict[str, Any]


def run_task(task: Task) -> dict[str, Any]:
    """Simulate one run; its metrics (SI), counters and wall time, or the error."""
    from mecanum.scenario import from_dict
    from mecanum.sim import simulate

    t0 = time.perf_counter()
    out: dict[str, Any] = {"plant": task.plant, "case": task.case, "estimator": task.estimator}
    out["seed"] = task.seed
    try:
        res = simulate(from_dict(task.data, f"{task.data['name']}.toml"))
    except Exception as exc:  # a run that fails is a result of the matrix, not a crash
        out["error"] = f"{type(exc).__name__}: {str(exc)[:200]}"
        out["wall_s"] = time.perf_counter() - t0
        return out
    m = res.metrics
    for key in METRIC_KEYS:
        out[key] = float(m[key])
    for key in COUNTER_KEYS:
        out[key] = int(res.counters.get(key, 0))
    out["wall_s"] = time.perf_counter() - t0
    return out


METRIC_KEYS = (
    "tracking_position_rms_m",
    "tracking_position_max_m",
    "estimation_position_rms_m",
    "estimation_position_max_m",
)
COUNTER_KEYS = ("fixes_used", "fixes_rejected", "late_fixes")

# --------------------------------------------------------------------------- the matrix


def estimators(wanted: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """(estimators to run, estimators skipped because their extra is missing)."""
    from mecanum.estimation import registry

    names = list(registry.names(compared=True)) if not wanted else list(wanted)
    for n in names:
        registry.spec(n, "--estimators")
    run = [n for n in names if registry.available(registry.spec(n))]
    return run, [n for n in names if n not in run]


MUJOCO_GROUPS = ("drive", "encoder")
"""Fault groups run on the MuJoCo plant (the fix faults and the vision sweeps act on the
estimators alone: they run on the two compiled plants)."""


def plant_cases(plant: str, quick: bool) -> tuple[list[Case], int | None]:
    """(cases, sweep levels per sweep: None = all) of one plant."""
    if plant == "mujoco":  # slow: the faults where the physics matters
        cases = [FAULT_FREE, *(c for c in FAULT_CASES if c.group in MUJOCO_GROUPS)]
        levels = 0
    else:
        levels = 1 if quick else None
        cases = [FAULT_FREE, *FAULT_CASES, *sweep_cases(levels)]
    return [c for c in cases if c.plants is None or plant in c.plants], levels


def build_tasks(plants: Sequence[str], ests: Sequence[str], seeds: int, quick: bool) -> list[Task]:
    tasks = []
    for plant in plants:
        cases, _ = plant_cases(plant, quick)
        n_seeds = 1 if plant == "mujoco" else seeds
        for case in cases:
            for est in ests:
                for seed in range(n_seeds if case.random else 1):
                    tasks.append(
                        Task(plant, case.name, est, seed, case_scenario(plant, case, est, seed))
                    )
    return tasks


def _cost(t: Task) -> float:
    """A rough cost, to start the slow runs first."""
    c = 1.0
    if t.plant == "mujoco":
        c *= 100.0
    elif t.plant == "traction":
        c *= 2.0
    if t.estimator == "wpilib":
        c *= 100.0
    return c


def run_all(tasks: Sequence[Task], jobs: int, progress=print) -> list[dict[str, Any]]:
    """Every task, on ``jobs`` processes (1: in this process); results in task order."""
    order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i]))
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    t0 = time.perf_counter()
    if jobs <= 1:
        for k, i in enumerate(order, 1):
            results[i] = run_task(tasks[i])
            _report(progress, k, len(tasks), results[i], t0)
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(run_task, tasks[i]): i for i in order}
            from concurrent.futures import as_completed

            for k, fut in enumerate(as_completed(futures), 1):
                i = futures[fut]
                results[i] = fut.result()
                _report(progress, k, len(tasks), results[i], t0)
    return [r for r in results if r is not None]


def _report(progress, k: int, n: int, r: dict[str, Any], t0: float) -> None:
    if k % 25 == 0 or k == n or r.get("error"):
        extra = f" ERROR {r['error']}" if r.get("error") else ""
        progress(
            f"[{k}/{n}] {r['plant']} {r['case']} {r['estimator']} s{r['seed']} "
            f"{r['wall_s']:.2f} s (elapsed {time.perf_counter() - t0:.0f} s){extra}"
        )


def pool(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (plant, case, estimator): RMS pooled over seeds (root mean square),
    maxima the largest, counters the mean; ``ratio`` columns against the fault-free row of
    the same plant and estimator."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault((r["plant"], r["case"], r["estimator"]), []).append(r)
    rows = []
    for (plant, case, est), rs in groups.items():
        ok = [r for r in rs if "error" not in r]
        row: dict[str, Any] = {"plant": plant, "fault": case, "estimator": est}
        row["seeds"] = len(rs)
        row["error"] = next((r["error"] for r in rs if "error" in r), "")
        for key in METRIC_KEYS:
            vals = [r[key] for r in ok]
            if not vals:
                row[key] = math.nan
            elif key.endswith("_rms_m"):
                row[key] = math.sqrt(sum(v * v for v in vals) / len(vals))
            else:
                row[key] = max(vals)
        for key in COUNTER_KEYS:
            row[key] = sum(r[key] for r in ok) / len(ok) if ok else math.nan
        rows.append(row)
    base = {(r["plant"], r["estimator"]): r for r in rows if r["fault"] == FAULT_FREE.name}
    for row in rows:
        b = base.get((row["plant"], row["estimator"]))
        for key in METRIC_KEYS:
            ref = b[key] if b else math.nan
            row[_ratio(key)] = row[key] / ref if ref > 0.0 else math.nan
    return rows


def _ratio(key: str) -> str:
    return key.removesuffix("_m") + "_ratio"


CSV_COLUMNS = (
    "plant",
    "group",
    "fault",
    "level",
    "estimator",
    "seeds",
    *METRIC_KEYS,
    *(_ratio(k) for k in METRIC_KEYS),
    *COUNTER_KEYS,
    "error",
)


def all_cases() -> dict[str, Case]:
    return {c.name: c for c in (FAULT_FREE, *FAULT_CASES, *sweep_cases())}


def to_csv(rows: Sequence[dict[str, Any]]) -> str:
    from mecanum.report import tables

    cases = all_cases()
    body = []
    for r in rows:
        c = cases[r["fault"]]
        full = {**r, "group": c.group, "level": "" if c.level is None else c.level}
        body.append([full[k] for k in CSV_COLUMNS])
    return tables.rows_to_csv(CSV_COLUMNS, body)


# --------------------------------------------------------------------------- markdown


def _mm(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    mm = 1e3 * x
    return f"{mm:,.0f}" if mm >= 100.0 else (f"{mm:.1f}" if mm >= 1.0 else f"{mm:.2f}")


def _x(ratio: float) -> str:
    if not math.isfinite(ratio):
        return "-"
    if ratio >= 100.0:
        return f"{ratio:,.0f}x"
    return f"{ratio:.1f}x" if ratio >= 10.0 else f"{ratio:.2f}x"


def _cell(row: dict[str, Any] | None, key: str) -> str:
    if row is None:
        return ""
    if row["error"] and not math.isfinite(row[key]):
        return "failed"
    value = _mm(row[key])
    ratio = row[_ratio(key)]
    if row["fault"] == FAULT_FREE.name or not math.isfinite(ratio):
        return value
    return f"{value} ({_x(ratio)})"


def _index(rows):
    return {(r["plant"], r["fault"], r["estimator"]): r for r in rows}


def fix_users(ests: Sequence[str]) -> list[str]:
    from mecanum.estimation import registry

    return [e for e in ests if registry.spec(e).uses_fixes]


def headline(rows, plants, ests) -> list[str]:
    """A few generated lines: the costliest faults, the outlier target of issue 11 and the
    estimators that hold on every fault (tracking RMS ratios)."""
    idx = _index(rows)
    users = fix_users(ests)
    lines = []
    for plant in plants:
        faults = [r for r in rows if r["plant"] == plant and r["fault"] != FAULT_FREE.name]
        by_fault: dict[str, list[float]] = {}
        for r in faults:
            if r["estimator"] in users and math.isfinite(r["tracking_position_rms_ratio"]):
                by_fault.setdefault(r["fault"], []).append(r["tracking_position_rms_ratio"])
        if not by_fault:
            continue
        med = {f: statistics.median(v) for f, v in by_fault.items()}
        worst = sorted(med, key=lambda f: -med[f])[:3]
        lines.append(
            f"- **{plant}**: costliest faults (median tracking-RMS ratio over the fix-using "
            "estimators): " + ", ".join(f"{f} {_x(med[f])}" for f in worst) + "."
        )
        top_outl = (
            max(
                (
                    c
                    for c in sweep_cases()
                    if c.group == "outliers" and (plant, c.name, users[0]) in idx
                ),
                key=lambda c: c.level or 0.0,
                default=None,
            )
            if users
            else None
        )
        if top_outl is not None:
            parts = []
            for e in users:
                r = idx.get((plant, top_outl.name, e))
                if r is not None:
                    parts.append(f"`{e}` {_x(r['tracking_position_rms_ratio'])}")
            lines.append(
                f"  {top_outl.name} of 1 m (issue 11 target: every fix user <= 2x its clean "
                "RMS): " + ", ".join(parts) + "."
            )
        holds = []
        for e in users:
            ratios = [r["tracking_position_rms_ratio"] for r in faults if r["estimator"] == e]
            if ratios and all(math.isfinite(v) and v <= 2.0 for v in ratios):
                holds.append(f"`{e}`")
        lines.append(
            "  Within 2x of its fault-free tracking RMS on every fault: "
            + (", ".join(holds) if holds else "no fix-using estimator")
            + "."
        )
    return lines


def markdown(rows, plants, ests, skipped, seeds, quick: bool, wall_s: float) -> str:
    from mecanum import __version__
    from mecanum.compare import skipped_lines

    idx = _index(rows)
    cmd = "python benchmarks/fault_matrix.py" + (" --quick" if quick else "")
    cmd += f" --plants {','.join(plants)}"
    lines = [
        "# The fault matrix: what each fault costs each estimator",
        "",
        f"Produced by `{cmd}` (mecanum {__version__}, {len(rows)} rows, "
        f"{wall_s:.0f} s wall); the same numbers in SI units: [faults.csv](faults.csv). "
        "Rerun it after changing an estimator: the numbers are the code's, not tuned here.",
        "",
        "**Setup.** The benchmark (moves A-G, 48.9 s of motion and 5 s at rest) with exact "
        "fixes every 3 s, exactly `mecanum compare`'s fault-free rows: the kinematic plant "
        "under the `varying` slip (paper Fig. 14), the physics plants on a μ = 0.3 floor "
        "with no slip profile. Each fault is added alone to that run. Tracking = true − "
        "reference, estimation = estimate − true (position, sampled every 10 ms); "
        "`(1.5x)` = the value over the same estimator's fault-free value on the same "
        "plant. Random faults ran over "
        f"{seeds} seed(s) (RMS pooled, maximum the largest)"
        + (
            "; MuJoCo (about 15x real time): one seed, the drive and encoder faults only."
            if "mujoco" in plants
            else "."
        )
        + " Every estimator uses its defaults.",
        "",
    ]
    lines += skipped_lines(skipped)
    lines += ["## Headline", "", *headline(rows, plants, ests), ""]
    lines += _summary(rows, plants, ests, idx)
    lines += ["## Each fault", ""]
    cases = all_cases()
    for name in [FAULT_FREE.name] + [c.name for c in FAULT_CASES]:
        case = cases[name]
        present = [p for p in plants if any((p, name, e) in idx for e in ests)]
        lines += [f"### {name}", "", f"{case.what[0].upper()}{case.what[1:]}."]
        if case.note:
            lines[-1] += f" ({case.note}.)"
        if not present:
            lines += ["", "Not run here.", ""]
            continue
        lines += ["", *_fault_table(idx, name, present, ests), ""]
    lines += ["## Vision sweeps", ""]
    for sweep, (what, _) in SWEEPS.items():
        lines += [f"### {sweep}", "", f"{what[0].upper()}{what[1:]} (0: the fault-free run).", ""]
        for plant in plants:
            lv = [c for c in sweep_cases() if c.group == sweep and (plant, c.name, ests[0]) in idx]
            if not lv:
                continue
            lines += [f"**{plant}**: tracking RMS mm (ratio) / estimation RMS mm", ""]
            lines += [*_sweep_table(idx, plant, lv, ests), ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def _summary(rows, plants, ests, idx) -> list[str]:
    out = []
    for key, what in (
        ("tracking_position_rms_m", "tracking"),
        ("estimation_position_rms_m", "estimation"),
    ):
        out += _summary_of(key, what, plants, ests, idx)
    return out


def _summary_of(key, what, plants, ests, idx) -> list[str]:
    from mecanum.report import tables

    out = [f"## Summary: {what} RMS over the fault-free run", ""]
    names = [FAULT_FREE.name] + [c.name for c in FAULT_CASES] + [c.name for c in sweep_cases()]
    for plant in plants:
        body = []
        for name in names:
            if not any((plant, name, e) in idx for e in ests):
                continue
            cells = [name]
            for e in ests:
                r = idx.get((plant, name, e))
                if r is None:
                    cells.append("")
                elif name == FAULT_FREE.name:
                    cells.append(f"{_mm(r[key])} mm")
                elif r["error"] and not math.isfinite(r[key]):
                    cells.append("failed")
                else:
                    cells.append(_x(r[_ratio(key)]))
            body.append(cells)
        out += [
            f"**{plant}** (first row: the fault-free {what} RMS)",
            "",
            tables.markdown_table(["fault", *ests], body, align=["l"] + ["r"] * len(ests)),
        ]
    return out


def _fault_table(idx, name, plants, ests) -> list[str]:
    from mecanum.report import tables

    header = ["estimator"]
    for p in plants:
        header += [
            f"{p}: tracking RMS mm",
            "tracking max mm",
            "estimation RMS mm",
            "estimation max mm",
            "fixes used / rejected / late",
        ]
    users = fix_users(ests)
    body = []
    for e in ests:
        cells = [f"`{e}`"]
        for p in plants:
            r = idx.get((p, name, e))
            for key in METRIC_KEYS:
                cells.append(_cell(r, key))
            if r is None or not math.isfinite(r["fixes_used"]):
                cells.append("")
            elif e not in users:
                cells.append("-")
            else:
                cells.append(
                    f"{r['fixes_used']:.3g} / {r['fixes_rejected']:.3g} / {r['late_fixes']:.3g}"
                )
        body.append(cells)
    return [tables.markdown_table(header, body, align=["l"] + ["r"] * (len(header) - 1))]


def _sweep_table(idx, plant, levels, ests) -> list[str]:
    from mecanum.report import tables

    header = ["estimator", "0 (fault-free)"] + [c.name.split(" ", 1)[1] for c in levels]
    body = []
    for e in ests:
        base = idx.get((plant, FAULT_FREE.name, e))
        cells = [f"`{e}`", _pair(base)]
        for c in levels:
            cells.append(_pair(idx.get((plant, c.name, e))))
        body.append(cells)
    return [tables.markdown_table(header, body, align=["l"] + ["r"] * (len(header) - 1))]


def _pair(r) -> str:
    if r is None:
        return ""
    return f"{_cell(r, 'tracking_position_rms_m')} / {_mm(r['estimation_position_rms_m'])}"


# --------------------------------------------------------------------------- main


def _has_mujoco() -> bool:
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def main(argv: Sequence[str] | None = None) -> int:
    from mecanum.params import PLANT_KINDS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", help="comma-separated (default: kinematic,traction[,mujoco])")
    ap.add_argument("--estimators", help="comma-separated (default: those of mecanum compare)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds of the random faults (3)")
    ap.add_argument("--quick", action="store_true", help="kinematic, 1 seed, sweep ends only")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--md", default=str(ROOT / "docs" / "faults.md"))
    ap.add_argument("--csv", default=str(ROOT / "docs" / "faults.csv"))
    args = ap.parse_args(argv)

    if args.plants:
        plants = [p.strip() for p in args.plants.split(",") if p.strip()]
    elif args.quick:
        plants = ["kinematic"]
    else:
        plants = ["kinematic", "traction"]
        if _has_mujoco():
            plants.append("mujoco")
        else:
            print("fault_matrix: mujoco not installed: its plant is left out", flush=True)
    for p in plants:
        if p not in PLANT_KINDS:
            ap.error(f"--plants: expected some of {', '.join(PLANT_KINDS)}, got {p!r}")
    if "mujoco" in plants and not _has_mujoco():
        ap.error("--plants mujoco: needs pip install 'mecanum[mujoco]'")
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 3)
    wanted = [e.strip() for e in args.estimators.split(",")] if args.estimators else None
    ests, skipped = estimators(wanted)
    for e in skipped:
        print(f"fault_matrix: skipping {e}: its extra is not installed", flush=True)
    missing = uncovered_faults()
    if missing:
        print(f"fault_matrix: faults without a case: {', '.join(missing)}", flush=True)

    tasks = build_tasks(plants, ests, seeds, args.quick)
    print(f"fault_matrix: {len(tasks)} runs on {args.jobs} process(es)", flush=True)
    t0 = time.perf_counter()
    results = run_all(tasks, args.jobs, progress=lambda s: print(s, flush=True))
    wall = time.perf_counter() - t0
    rows = pool(results)
    md = markdown(rows, plants, ests, skipped, seeds, args.quick, wall)
    for path, text in ((args.md, md), (args.csv, to_csv(rows))):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(f"{path}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    print("\n".join(headline(rows, plants, ests)))
    print(f"fault_matrix: wrote {args.md} and {args.csv} ({wall:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
