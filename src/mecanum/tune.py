"""Tune one parameter against another: ``mecanum tune``, and the laws it fits.

The paper ends on "good time constant values of the low-pass filters depend heavily on the
vision-sampling period". :func:`tune` turns such a remark into a result: for every value of
an *outer* parameter (``vision.period`` = 1, 2, 3, 6, 10 s) it runs every value of an
*inner* parameter (``rectification.lowpass_time_constant``) on one or more scenario files,
scores each cell by a stated metric, picks the best inner value per outer value, and fits a
law ``inner = a * outer ** b`` through those optima.

The procedure is the one :mod:`mecanum.compare` uses to choose WPILib's standard
deviations, so every estimator is tuned the same way:

- **score** of a cell = the mean, over the scenario files and the ``--set`` axes (seeds,
  say), of the metric (default: tracking position RMS), each divided by the same run of the
  ``relative_to`` estimator (default: the oracle) when one is given;
- **best** inner value = the grid value with the lowest score; when it has a neighbour on
  both sides it is refined by the vertex of the parabola through the three scores over
  log(inner) (clipped to the neighbours); at an edge of the grid it is kept and flagged
  ("edge": the optimum may lie beyond the grid);
- **law**: least squares of log(best) on log(outer) over the refined optima that are not at
  an edge (``a``, ``b``, and R² of the fit in log space); with fewer than two such points no
  law is fitted, and the report says so.

Every run is an ordinary simulation (:func:`mecanum.sim.simulate` results, seeded): the
cells run on the sweep engine (:mod:`mecanum.sweep`: a ``dask.distributed`` cluster given
by its address, else this machine's cores), identical runs once.

Outputs (published whole, see :mod:`mecanum.output`): ``tune.csv`` (every run: estimator,
outer, inner, scenario, the ``--set`` values, the metric and the reference's),
``scores.csv`` (score per cell), ``best.csv`` (the optimum per outer value), ``law.json``,
``tune.md`` (the command, the tables, the law), ``heatmap_<estimator>.png`` and ``law.png``.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, _checks
from .errors import MecanumError
from .estimation import registry
from .output import building, write_text
from .progress import Reporter, as_reporter
from .report import tables

DEFAULT_METRIC = "tracking_position_rms_m"
"""The score of a run unless ``--metric`` says otherwise: tracking position RMS (m)."""


@dataclass(frozen=True)
class TuneSpec:
    """What to tune: ``param`` (the inner axis) for every value of ``over`` (the outer axis).

    ``param`` and ``over`` are ``(section.key, values)``; ``averaged`` are further axes the
    score is averaged over (seeds, slip kinds); ``estimators`` override the files'
    ``[estimator] kind`` (each tuned on its own; empty = the files' own); ``metric`` is a
    metric name of ``metrics.json``; ``relative_to`` names the reference estimator whose run
    of the same scenario divides the metric (None: the raw metric).
    """

    param: tuple[str, tuple[Any, ...]]
    over: tuple[str, tuple[Any, ...]]
    averaged: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    estimators: tuple[str, ...] = ()
    metric: str = DEFAULT_METRIC
    relative_to: str | None = registry.ORACLE

    def __post_init__(self) -> None:
        for option, (key, values) in (("--param", self.param), ("--over", self.over)):
            _check_axis(option, key, values, numeric=True)
        for key, values in self.averaged:
            _check_axis("--set", key, values, numeric=False)
        keys = [self.param[0], self.over[0], *(k for k, _ in self.averaged)]
        if len(set(keys)) != len(keys):
            raise MecanumError(f"tune: an axis is given twice ({', '.join(keys)})")
        named = [("--estimator", e) for e in self.estimators]
        if self.relative_to:
            named.append(("--relative-to", self.relative_to))
        for option, name in named:
            if name not in registry.names():
                raise MecanumError(
                    f"{option}: unknown estimator {str(name)[:40]!r} "
                    f"(one of {', '.join(registry.names())})"
                )
        from .sim import METRIC_NAMES

        if self.metric not in METRIC_NAMES:
            raise MecanumError(
                f"--metric: unknown metric {str(self.metric)[:40]!r} (a key of metrics.json: "
                "tracking_position_rms_m, estimation_position_rms_m, ...; see mecanum.sim."
                "METRIC_NAMES)"
            )


def _check_axis(option: str, key: str, values: Sequence[Any], *, numeric: bool) -> None:
    if not values:
        raise MecanumError(f"{option} {key}: expected at least one value, got none")
    if len(set(map(repr, values))) != len(values):
        raise MecanumError(f"{option} {key}: a value is given twice")
    if numeric:
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise MecanumError(f"{option} {key}: expected finite numbers, got {v!r}")
            if v <= 0:
                raise MecanumError(
                    f"{option} {key}: expected positive values (the law is fitted in log "
                    f"space), got {v!r}"
                )


@dataclass(frozen=True)
class Run:
    """One simulation of the tune: which cell, which file and averaged values; the metric."""

    estimator: str
    outer: float
    inner: float | None  # None: the reference run of (outer, scenario, averaged)
    scenario: str
    averaged: tuple[Any, ...]
    data: Mapping[str, Any] = field(repr=False, compare=False)


@dataclass(frozen=True)
class Best:
    """The optimum of one estimator at one outer value."""

    estimator: str
    outer: float
    grid: float  # the grid value with the lowest score
    refined: float  # the parabola vertex in log(inner), or ``grid`` at an edge
    score: float
    edge: bool  # the lowest score is at an end of the grid


@dataclass(frozen=True)
class Law:
    """``inner = a * outer ** b`` fitted through the interior optima (None: not fitted)."""

    estimator: str
    a: float | None
    b: float | None
    r2: float | None
    points: int
    reason: str = ""

    def __call__(self, outer: float) -> float:
        if self.a is None or self.b is None:
            raise MecanumError(f"tune: no law for {self.estimator}: {self.reason}")
        return self.a * float(outer) ** self.b


def _set(data: dict[str, Any], key: str, value: Any) -> None:
    section, name = key.split(".", 1)
    table = data.setdefault(section, {})
    if not isinstance(table, dict):
        raise MecanumError(f"tune: {key}: {section} is not a section of the scenario")
    table[name] = value


def _run(
    spec: TuneSpec,
    name: str,
    base: Mapping[str, Any],
    estimator: str,
    outer: Any,
    combo: tuple[Any, ...],
    inner: Any | None,
) -> Run:
    d = copy.deepcopy(dict(base))
    d["estimator"] = {**dict(d.get("estimator") or {}), "kind": estimator}
    _set(d, spec.over[0], outer)
    for (key, _), value in zip(spec.averaged, combo, strict=True):
        _set(d, key, value)
    if inner is not None:
        _set(d, spec.param[0], inner)
    d["name"] = name
    return Run(estimator, float(outer), None if inner is None else float(inner), "", combo, d)


def _kind_of(name: str, data: Mapping[str, Any]) -> str:
    table = data.get("estimator")
    kind = table.get("kind") if isinstance(table, Mapping) else None
    if not isinstance(kind, str) or not kind:
        raise MecanumError(f"tune: {name} has no [estimator] kind; give --estimator NAME")
    return kind


def run_count(spec: TuneSpec, estimators_per_file: Sequence[int]) -> int:
    """How many runs :func:`plan` makes: per file, every outer value x combination of the
    averaged axes x (its estimators x inner values, plus the reference run if any)."""
    per_cell = math.prod(len(v) for _, v in spec.averaged) * len(spec.over[1])
    ref = 1 if spec.relative_to else 0
    return sum(per_cell * (n * len(spec.param[1]) + ref) for n in estimators_per_file)


def check_size(spec: TuneSpec, estimators_per_file: Sequence[int]) -> None:
    """Refuse a tune of more than :data:`mecanum._checks.MAX_RUNS` runs (:func:`run_count`),
    naming the options, before anything is built."""
    total = run_count(spec, estimators_per_file)
    if total > _checks.MAX_RUNS:
        axes = " x ".join(f"{len(v)} {k}" for k, v in (spec.param, spec.over, *spec.averaged))
        raise MecanumError(
            f"--param x --over x --set: {_checks.short_int(total)} runs "
            f"({_checks.show(axes, 100)[1:-1]}, {len(estimators_per_file)} file(s); at most "
            f"{_checks.MAX_RUNS:,})"
        )


def plan(files: Sequence[tuple[str, Mapping[str, Any]]], spec: TuneSpec) -> list[Run]:
    """Every run of the tune, in a stable order: for each file, outer value and combination
    of the averaged axes, the reference run (if any), then each estimator's run per inner
    value. ``files`` are ``(name, scenario data)``; runs are named ``<file>-<index>``."""
    estimators = [spec.estimators or (_kind_of(f, b),) for f, b in files]
    check_size(spec, [len(e) for e in estimators])
    runs: list[Run] = []
    for (fname, base), ests in zip(files, estimators, strict=True):
        combos = list(itertools.product(*(v for _, v in spec.averaged)))
        for outer, combo in itertools.product(spec.over[1], combos):
            todo: list[tuple[str, Any]] = []
            if spec.relative_to:
                todo.append((spec.relative_to, None))
            todo += [(est, inner) for est in ests for inner in spec.param[1]]
            for est, inner in todo:
                r = _run(spec, f"{fname}-{len(runs)}", base, est, outer, combo, inner)
                runs.append(replace(r, scenario=fname))
    return runs


Engine = Callable[[Sequence["Run"], Reporter], list[Mapping[str, float]]]
"""Runs the tune's runs (their ``data``) and returns each run's metrics, in order."""


def run_label(run: Run, spec: TuneSpec) -> dict[str, Any]:
    """What names one run in a message: its file, estimator and axis values."""
    out: dict[str, Any] = {"file": run.scenario, "estimator": run.estimator}
    out[spec.over[0]] = run.outer
    if run.inner is not None:
        out[spec.param[0]] = run.inner
    out.update(zip((k for k, _ in spec.averaged), run.averaged, strict=True))
    return out


def sweep_engine(
    scheduler: str | None = None, workers: int | None = None, spec: TuneSpec | None = None
) -> Engine:
    """Runs on the sweep engine (:func:`mecanum.sweep.run_cells`): ``scheduler`` a
    ``dask.distributed`` cluster's address, else the local default (threads); runs whose
    scenarios are identical (a seed an ideal-fix file does not use) run once. With ``spec``,
    a scenario problem names the runs that have it by file and axis values."""
    from . import sweep

    sweep.check_backend(scheduler, workers)

    def engine(runs: Sequence[Run], rep: Reporter) -> list[Mapping[str, float]]:
        cells = [
            (run_label(r, spec) if spec is not None else {"run": r.data["name"]}, r.data)
            for r in runs
        ]
        rows = sweep.run_cells(
            cells,
            source="tune",
            scheduler=scheduler,
            workers=workers,
            progress=rep,
            label="tune",
        )
        return [r.metrics for r in rows]

    return engine


def measure(
    runs: Sequence[Run], spec: TuneSpec, metrics: Sequence[Mapping[str, float]]
) -> list[dict[str, Any]]:
    """One row per run that is not a reference: the metric, the reference's, and the ratio."""
    if metrics and spec.metric not in metrics[0]:  # TuneSpec checked the name: a bug
        raise AssertionError(f"metric {spec.metric!r} missing from a run's metrics")
    ref: dict[tuple[Any, ...], float] = {}
    for r, m in zip(runs, metrics, strict=True):
        if r.inner is None:
            ref[r.outer, r.scenario, r.averaged] = float(m[spec.metric])
    rows = []
    for r, m in zip(runs, metrics, strict=True):
        if r.inner is None:
            continue
        value = float(m[spec.metric])
        row: dict[str, Any] = {
            "estimator": r.estimator,
            "outer": r.outer,
            "inner": r.inner,
            "scenario": r.scenario,
            "averaged": r.averaged,
            "metric": value,
        }
        if spec.relative_to:
            reference = ref[r.outer, r.scenario, r.averaged]
            row["reference"] = reference
            row["score"] = value / reference if reference > 0 else math.inf
        else:
            row["score"] = value
        rows.append(row)
    return rows


def scores(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, float, float], float]:
    """Mean score per (estimator, outer, inner) over the files and averaged axes."""
    acc: dict[tuple[str, float, float], list[float]] = {}
    for r in rows:
        acc.setdefault((r["estimator"], r["outer"], r["inner"]), []).append(float(r["score"]))
    return {k: float(np.mean(v)) for k, v in acc.items()}


def refine(grid: Sequence[float], score: Sequence[float]) -> tuple[float, float, bool]:
    """(grid optimum, refined optimum, at an edge) of scores over a positive grid.

    Interior optimum: the vertex of the parabola through the three points (log g, s) around
    the lowest score, clipped to the neighbours' interval. Ties go to the smaller value. A
    one-value grid's optimum is at its edge (it says nothing of where the best lies: fitted,
    a law through such optima was that value times the outer value to the power 0)."""
    g = np.asarray(grid, float)
    s = np.asarray(score, float)
    order = np.argsort(g)
    g, s = g[order], s[order]
    i = int(np.argmin(s))
    if i == 0 or i == len(g) - 1 or not np.all(np.isfinite(s[i - 1 : i + 2])):
        return float(g[i]), float(g[i]), True
    x = np.log(g[i - 1 : i + 2])
    y = s[i - 1 : i + 2]
    c2, c1, _ = np.polyfit(x, y, 2)
    if c2 <= 0:
        return float(g[i]), float(g[i]), False
    vertex = float(np.clip(-c1 / (2 * c2), x[0], x[2]))
    return float(g[i]), float(math.exp(vertex)), False


def best_per_outer(table: Mapping[tuple[str, float, float], float]) -> list[Best]:
    """The optimum of every (estimator, outer value)."""
    out = []
    cells: dict[tuple[str, float], dict[float, float]] = {}
    for (est, outer, inner), s in table.items():
        cells.setdefault((est, outer), {})[inner] = s
    for (est, outer), by_inner in cells.items():
        grid = sorted(by_inner)
        g, refined, edge = refine(grid, [by_inner[v] for v in grid])
        out.append(Best(est, outer, g, refined, by_inner[g], edge))
    return out


def fit_law(estimator: str, best: Sequence[Best]) -> Law:
    """Least squares of log(refined optimum) on log(outer) over the interior optima."""
    pts = [(b.outer, b.refined) for b in best if b.estimator == estimator and not b.edge]
    if len(pts) < 2:
        edges = sum(1 for b in best if b.estimator == estimator and b.edge)
        return Law(
            estimator,
            None,
            None,
            None,
            len(pts),
            f"{len(pts)} interior optimum(s), {edges} at the grid's edge: extend the grid",
        )
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    if np.ptp(x) == 0:
        return Law(estimator, None, None, None, len(pts), "a single outer value")
    b, loga = np.polyfit(x, y, 1)
    pred = loga + b * x
    ss_res = float(np.sum((y - pred) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = (1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0) if len(pts) > 2 else None
    return Law(estimator, float(math.exp(loga)), float(b), r2, len(pts))


@dataclass(frozen=True)
class TuneResult:
    """Everything :func:`tune` measured."""

    spec: TuneSpec
    rows: list[dict[str, Any]]
    scores: dict[tuple[str, float, float], float]
    best: list[Best]
    laws: list[Law]


def tune(
    files: Sequence[tuple[str, Mapping[str, Any]]],
    spec: TuneSpec,
    *,
    engine: Engine | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
) -> TuneResult:
    """Run the tune (see the module docstring); ``files`` are ``(name, scenario data)``."""
    rep = as_reporter(progress)
    runs = plan(files, spec)
    run_engine = sweep_engine(spec=spec) if engine is None else engine
    metrics = run_engine(runs, rep)  # the sweep engine says when it compiles
    rows = measure(runs, spec, metrics)
    table = scores(rows)
    best = best_per_outer(table)
    ests = list(dict.fromkeys(r["estimator"] for r in rows))
    return TuneResult(spec, rows, table, best, [fit_law(e, best) for e in ests])


# --------------------------------------------------------------------------- outputs


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def tune_csv(result: TuneResult) -> str:
    """Every run: estimator, outer, inner, scenario, averaged values, metric, reference,
    score."""
    spec = result.spec
    akeys = [k for k, _ in spec.averaged]
    header = ["estimator", spec.over[0], spec.param[0], "scenario", *akeys, spec.metric]
    if spec.relative_to:
        header += [f"{spec.relative_to}_{spec.metric}", "score"]
    body = []
    for r in result.rows:
        line = [r["estimator"], r["outer"], r["inner"], r["scenario"], *r["averaged"]]
        line.append(r["metric"])
        if spec.relative_to:
            line += [r["reference"], r["score"]]
        body.append(line)
    return tables.rows_to_csv(header, body)


def scores_csv(result: TuneResult) -> str:
    """The score per cell: estimator, outer, inner, score."""
    spec = result.spec
    header = ["estimator", spec.over[0], spec.param[0], "score"]
    body = [[e, o, i, s] for (e, o, i), s in sorted(result.scores.items())]
    return tables.rows_to_csv(header, body)


def best_csv(result: TuneResult) -> str:
    """The optimum per estimator and outer value."""
    spec = result.spec
    header = ["estimator", spec.over[0], f"best_{spec.param[0]}", "refined", "score", "edge"]
    body = [
        [b.estimator, b.outer, b.grid, b.refined, b.score, str(b.edge).lower()]
        for b in sorted(result.best, key=lambda b: (b.estimator, b.outer))
    ]
    return tables.rows_to_csv(header, body)


def law_json(result: TuneResult) -> str:
    """The fitted laws, the optima they came from, and the procedure, as JSON."""
    spec = result.spec
    doc = {
        "form": f"{spec.param[0]} = a * {spec.over[0]} ** b",
        "param": spec.param[0],
        "over": spec.over[0],
        "metric": spec.metric,
        "relative_to": spec.relative_to,
        "averaged": [k for k, _ in spec.averaged],
        "laws": {
            law.estimator: {
                "a": law.a,
                "b": law.b,
                "r2": law.r2,
                "points": law.points,
                **({"reason": law.reason} if law.reason else {}),
                "optima": [
                    {"over": b.outer, "grid": b.grid, "refined": b.refined, "edge": b.edge}
                    for b in sorted(result.best, key=lambda b: b.outer)
                    if b.estimator == law.estimator
                ],
            }
            for law in result.laws
        },
    }
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def law_text(law: Law, spec: TuneSpec) -> str:
    """One sentence: the law of ``law.estimator``, or why there is none."""
    if law.a is None:
        return f"`{law.estimator}`: no law fitted ({law.reason})."
    fit = f"R² {law.r2:.3f} in log space" if law.r2 is not None else "a line through two"
    return (
        f"`{law.estimator}`: {spec.param[0]} = {law.a:.3g} x {spec.over[0]}^{law.b:.3g} "
        f"({fit}, {law.points} interior optima)."
    )


def tune_markdown(result: TuneResult, command: str, files: Sequence[str]) -> str:
    """tune.md: the command, the procedure, the score tables, the optima and the laws."""
    spec = result.spec
    pkey, pvalues = spec.param
    okey, ovalues = spec.over
    what = spec.metric + (f" / {spec.relative_to}'s" if spec.relative_to else "")
    lines = [
        f"# Tuning {pkey} against {okey}",
        "",
        f"Produced by `{command}` (mecanum {__version__}) on "
        + ", ".join(f"`{f}`" for f in files)
        + ".",
        "",
        f"Score of a cell: the mean of {what} over the scenario files"
        + (" and " + ", ".join(f"`{k}`" for k, _ in spec.averaged) if spec.averaged else "")
        + " (lower is better). Best value: the grid value with the lowest score, refined by "
        "the vertex of a parabola over log(value) through it and its neighbours; an optimum at "
        "the grid's edge is kept, flagged, and left out of the law. Law: least squares of "
        f"log(best) on log({okey}).",
        "",
    ]
    for est in dict.fromkeys(b.estimator for b in result.best):
        lines += [f"## `{est}`", ""]
        header = [f"{pkey} \\ {okey}", *(f"{o:g}" for o in ovalues)]
        best = {b.outer: b for b in result.best if b.estimator == est}
        body = []
        for inner in pvalues:
            cells = []
            for o in ovalues:
                s = result.scores[est, float(o), float(inner)]
                cell = _fmt(s)
                cells.append(f"**{cell}**" if best[float(o)].grid == float(inner) else cell)
            body.append([f"{inner:g}", *cells])
        lines.append(tables.markdown_table(header, body, align=["r"] * len(header)))
        lines += [
            "",
            tables.markdown_table(
                [okey, "best (grid)", "best (refined)", "score", "at edge"],
                [
                    [
                        f"{o:g}",
                        f"{best[float(o)].grid:g}",
                        _fmt(best[float(o)].refined),
                        _fmt(best[float(o)].score),
                        "yes" if best[float(o)].edge else "",
                    ]
                    for o in ovalues
                ],
                align=["r"] * 5,
            ),
            "",
            law_text(next(law for law in result.laws if law.estimator == est), spec),
            "",
        ]
    return "\n".join(lines)


def _figure(width: float = 6.4, height: float = 4.4):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .report.figures import DPI

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots()


def figures(result: TuneResult, directory: Path) -> list[Path]:
    """heatmap_<estimator>.png (log10 score over the grid, the optimum of every column
    circled) and law.png (the optima and the fitted laws against the outer parameter,
    log-log; optima at the grid's edge as crosses)."""
    from .report.figures import png_bytes

    spec = result.spec
    pkey, pvalues = spec.param
    okey, ovalues = spec.over
    paths = []
    ests = list(dict.fromkeys(b.estimator for b in result.best))
    what = spec.metric + (f" / {spec.relative_to}" if spec.relative_to else "")
    for est in ests:
        z = np.array([[result.scores[est, float(o), float(i)] for o in ovalues] for i in pvalues])
        fig, ax = _figure()
        im = ax.imshow(np.log10(z), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(ovalues)), [f"{o:g}" for o in ovalues])
        ax.set_yticks(range(len(pvalues)), [f"{p:g}" for p in pvalues])
        grid = [float(p) for p in pvalues]
        for j, o in enumerate(ovalues):
            b = next(b for b in result.best if b.estimator == est and b.outer == float(o))
            ax.plot(j, grid.index(b.grid), marker="o", mfc="none", mec="red", ms=16, mew=1.5)
            for k in range(len(pvalues)):
                ax.text(j, k, _fmt(z[k, j]), ha="center", va="center", fontsize=7, color="w")
        ax.set_xlabel(okey)
        ax.set_ylabel(pkey)
        ax.set_title(f"{est}: score = mean {what} (circled: best per column)", fontsize=9)
        fig.colorbar(im, ax=ax, label="log10 score")
        p = directory / f"heatmap_{est}.png"
        p.write_bytes(png_bytes(fig))
        paths.append(p)
    fig, ax = _figure(width=8.0)
    xs = np.geomspace(min(ovalues), max(ovalues), 50)
    for est in ests:
        pts = sorted((b for b in result.best if b.estimator == est), key=lambda b: b.outer)
        inner = [b for b in pts if not b.edge]
        edge = [b for b in pts if b.edge]
        color = None
        if inner:
            color = ax.plot(
                [b.outer for b in inner], [b.refined for b in inner], "o", label=f"{est} optimum"
            )[0].get_color()
        if edge:
            color = ax.plot(
                [b.outer for b in edge],
                [b.refined for b in edge],
                "x",
                color=color,
                label=f"{est} optimum at the grid's edge",
            )[0].get_color()
        law = next(law for law in result.laws if law.estimator == est)
        if law.a is not None:
            ax.plot(
                xs,
                [law(x) for x in xs],
                "-",
                color=color,
                label=f"{est}: {law.a:.3g} x {okey}^{law.b:.3g}",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.grid(True, which="major", alpha=0.4)
    ax.set_xlabel(okey)
    ax.set_ylabel(f"best {pkey}")
    ax.set_title(f"best {pkey} against {okey}", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    p = directory / "law.png"
    p.write_bytes(png_bytes(fig))
    paths.append(p)
    return paths


def write_outputs(result: TuneResult, directory: Path, command: str, files: Sequence[str]) -> Path:
    """Write every output of the tune into ``directory``; returns tune.md's path."""
    write_text(directory / "tune.csv", tune_csv(result))
    write_text(directory / "scores.csv", scores_csv(result))
    write_text(directory / "best.csv", best_csv(result))
    write_text(directory / "law.json", law_json(result))
    write_text(directory / "tune.md", tune_markdown(result, command, files))
    figures(result, directory)
    return directory / "tune.md"


def run(
    paths: Sequence[str | Path],
    spec: TuneSpec,
    out_dir: str | Path,
    *,
    command: str = "mecanum tune",
    engine: Engine | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
) -> Path:
    """Read the scenario files, tune, and publish the outputs in ``out_dir`` whole; returns
    the path of tune.md."""
    from .scenario import read

    try:  # the figures come last: refuse before the runs, not after
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise MecanumError(
            "tune: writes its heatmaps with matplotlib: pip install 'mecanum[plots]'"
        ) from exc
    files = [(Path(p).stem, read(p)) for p in paths]
    if len({name for name, _ in files}) != len(files):
        raise MecanumError("tune: two scenario files have the same name")
    out = Path(out_dir)
    result = tune(files, spec, engine=engine, progress=progress)
    with building(out) as tmp:
        write_outputs(result, tmp, command, [str(p) for p in paths])
    rep = as_reporter(progress)
    for law in result.laws:
        rep.say(law_text(law, spec))
    return out / "tune.md"
