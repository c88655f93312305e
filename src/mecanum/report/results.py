"""The generated results page (``docs/results.md``): markdown from plain data, no I/O.

:func:`mecanum.reproduce.results_data` gathers the numbers of one ``mecanum reproduce`` run
into a :class:`ResultsData`; :func:`render` turns it into the page. Everything on the page
that is measured comes from that data, formatted as the page's legend states:

- positions in mm with one decimal (:func:`mm`), ratios to the oracle with two decimals
  and an ``x`` (:func:`ratio`), times in s with one decimal (:func:`seconds`), kappa with
  three decimals;
- a benchmark row is a mapping with ``scenario``, ``estimator``,
  ``tracking_position_rms_m``, ``tracking_position_max_m``, ``tracking_position_final_m``
  and ``ratio_to_oracle`` (SI units; the rows of :func:`mecanum.compare.compare_rows` have
  these keys, plus ``fixes_used`` and ``fixes_rejected``, shown when present).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import MecanumError
from .tables import markdown_table

Row = Mapping[str, Any]


@dataclass(frozen=True)
class StepRow:
    """The numbers of one step-response run (SI units; kappa dimensionless)."""

    name: str
    rectification: str
    first_fix_s: float
    x_at_first_fix_m: float
    settle_s: float
    """From when the vehicle stays within the settling tolerance of the target (inf: never)."""
    final_x_m: float
    kappa: tuple[float, ...]
    rms_m: float
    max_m: float
    final_m: float


@dataclass(frozen=True)
class Figure:
    """One embedded figure: its file name (under the page's ``img/``) and its caption (the
    image's alternative text is the caption up to its first " - ")."""

    filename: str
    caption: str


@dataclass(frozen=True)
class ResultsData:
    """Everything the page shows. ``header`` is the one line saying how, where and when it
    was produced; the text fields are markdown generated from the same run."""

    header: str
    setup: str
    paper_rows: Sequence[Row]
    paper_note: str
    compare_rows: Sequence[Row]
    compare_note: str
    no_fix_estimators: Sequence[str]
    """Estimators that ignore the fixes: not bolded, no fix counters."""
    settle_tolerance_m: float
    steps: Sequence[StepRow]
    step_figures: Sequence[Figure]
    figures: Sequence[Figure]
    story: str = ""
    """The Fig. 13 section (markdown, with its own ``##`` heading), or empty."""
    skipped: Sequence[str] = field(default_factory=tuple)
    """Lines on estimators that were not installed (their cells are absent)."""


def mm(value_m: float) -> str:
    """A length in m as mm with one decimal (``-0.0`` shown as ``0.0``)."""
    text = f"{1e3 * value_m:.1f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def ratio(value: float) -> str:
    """A ratio with two decimals and ``x`` (``-`` when undefined)."""
    return f"{value:.2f}x" if math.isfinite(value) else "-"


def seconds(value_s: float) -> str:
    """A time in s with one decimal; ``never`` for inf."""
    return f"{value_s:.1f}" if math.isfinite(value_s) else "never"


def kappa_text(kappa: Sequence[float]) -> str:
    """Final kappa: one value with three decimals when the four agree to 5e-4, else four."""
    k = [float(v) for v in kappa]
    if max(k) - min(k) < 5e-4:
        return f"{k[0]:.3f}"
    return ", ".join(f"{v:.3f}" for v in k)


def _ordered(rows: Sequence[Row], key: str) -> list[str]:
    return list(dict.fromkeys(str(r[key]) for r in rows))


def pivot_table(rows: Sequence[Row], no_fix: Sequence[str]) -> str:
    """Scenarios down, estimators across; a cell is "RMS (ratio)", the lowest RMS of a row
    among the estimators that use fixes in bold. A missing cell is ``-``."""
    scenarios, estimators = _ordered(rows, "scenario"), _ordered(rows, "estimator")
    cell = {(str(r["scenario"]), str(r["estimator"])): r for r in rows}
    body = []
    for scen in scenarios:
        users = [cell[scen, e] for e in estimators if e not in no_fix and (scen, e) in cell]
        best = min(users, key=lambda r: r["tracking_position_rms_m"]) if users else None
        line: list[object] = [scen]
        for est in estimators:
            r = cell.get((scen, est))
            if r is None:
                line.append("-")
                continue
            value = mm(r["tracking_position_rms_m"])
            if r is best:
                value = f"**{value}**"
            line.append(f"{value} ({ratio(r['ratio_to_oracle'])})")
        body.append(line)
    return markdown_table(["scenario", *estimators], body, align=["l"] + ["r"] * len(estimators))


def long_table(rows: Sequence[Row], no_fix: Sequence[str]) -> str:
    """One line per run: tracking RMS, max, final (mm), the ratio to the oracle and, when
    the rows carry them, the fixes used and rejected (``-`` for the estimators that ignore
    fixes)."""
    counters = bool(rows) and all("fixes_used" in r for r in rows)
    header = ["scenario", "estimator", "RMS (mm)", "max (mm)", "final (mm)", "ratio to oracle"]
    if counters:
        header += ["fixes used", "fixes rejected"]
    body = []
    for r in rows:
        line: list[object] = [
            r["scenario"],
            r["estimator"],
            mm(r["tracking_position_rms_m"]),
            mm(r["tracking_position_max_m"]),
            mm(r["tracking_position_final_m"]),
            ratio(r["ratio_to_oracle"]),
        ]
        if counters:
            ignores = r["estimator"] in no_fix
            line += ["-", "-"] if ignores else [str(r["fixes_used"]), str(r["fixes_rejected"])]
        body.append(line)
    return markdown_table(header, body, align=["l", "l"] + ["r"] * (len(header) - 2))


def step_table(steps: Sequence[StepRow], tolerance_m: float) -> str:
    """The step responses: first fix, x then, settling time, final x and kappa, tracking
    errors."""
    header = [
        "experiment",
        "rectification",
        "first fix (s)",
        "x at first fix (mm)",
        f"within {1e3 * tolerance_m:g} mm from (s)",
        "final x (mm)",
        "final kappa",
        "RMS (mm)",
        "max (mm)",
        "final (mm)",
    ]
    body = [
        [
            s.name,
            s.rectification,
            seconds(s.first_fix_s),
            mm(s.x_at_first_fix_m),
            seconds(s.settle_s),
            mm(s.final_x_m),
            kappa_text(s.kappa),
            mm(s.rms_m),
            mm(s.max_m),
            mm(s.final_m),
        ]
        for s in steps
    ]
    return markdown_table(header, body, align=["l", "l"] + ["r"] * (len(header) - 2))


def _figure_lines(figs: Sequence[Figure]) -> list[str]:
    lines: list[str] = []
    for f in figs:
        if "/" in f.filename or "\\" in f.filename:
            raise MecanumError(f"figure: expected a file name, got {f.filename!r}")
        alt = f.caption.split(" - ", 1)[0]  # "Fig. 6"; the caption follows the image
        lines += [f"![{alt}](img/{f.filename})", "", f"*{f.caption}*", ""]
    return lines


LEGEND = (
    "Tracking error = true pose - reference (position: Euclidean norm), RMS, max and final "
    "over the whole run, sampled every position-loop period. Positions in mm to 0.1 mm; "
    "ratio = tracking RMS / the oracle's on the same scenario, to 0.01; times in s to 0.1 s. "
    "Bold: the lowest tracking RMS of the row among the estimators that use the fixes."
)
"""The page's statement of what its numbers are and how they are formatted."""


def render(data: ResultsData) -> str:
    """The page's markdown, newline-terminated."""
    no_fix = list(data.no_fix_estimators)
    lines = [
        "# Results",
        "",
        data.header,
        "",
        "This page is generated: do not edit it by hand, run the command above. The figures "
        "under `img/` are written by the same run.",
        "",
        data.setup,
        "",
        LEGEND,
        "",
        "## The benchmark in the paper's configuration",
        "",
        data.paper_note,
        "",
        "Tracking RMS (mm) and its ratio to the oracle:",
        "",
        pivot_table(data.paper_rows, no_fix),
        long_table(data.paper_rows, no_fix),
        "## Every estimator with its defaults (`mecanum compare`)",
        "",
        data.compare_note,
        "",
        "Tracking RMS (mm) and its ratio to the oracle:",
        "",
        pivot_table(data.compare_rows, no_fix),
        long_table(data.compare_rows, no_fix),
    ]
    if data.skipped:
        lines += [*data.skipped, ""]
    lines += [
        "## Step responses (Fig. 6, 8, 9)",
        "",
        step_table(data.steps, data.settle_tolerance_m),
        *_figure_lines(data.step_figures),
        "## Benchmark figures (Fig. 13, 15)",
        "",
        *_figure_lines(data.figures),
    ]
    if data.story:
        lines += [data.story.rstrip("\n"), ""]
    return "\n".join(lines).rstrip("\n") + "\n"
