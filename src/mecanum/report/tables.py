"""Tables from rows: GitHub-flavoured markdown and CSV text (pure functions, no I/O).

A table is a header (column names) and rows of cells; a cell is any object, rendered with
``str`` (floats through :func:`fmt`). :func:`error_cells` turns a :class:`~mecanum.sim.SimResult`
metrics dict (SI units) into the report's columns (mm and deg, 2 decimals).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence

from ..errors import MecanumError

ERROR_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("tracking RMS (mm)", "tracking_position_rms_m", 1e3),
    ("tracking max (mm)", "tracking_position_max_m", 1e3),
    ("tracking final (mm)", "tracking_position_final_m", 1e3),
    ("tracking heading RMS (deg)", "tracking_heading_rms_rad", 180.0 / math.pi),
    ("estimation RMS (mm)", "estimation_position_rms_m", 1e3),
    ("estimation max (mm)", "estimation_position_max_m", 1e3),
    ("estimation final (mm)", "estimation_position_final_m", 1e3),
    ("estimation heading RMS (deg)", "estimation_heading_rms_rad", 180.0 / math.pi),
)
"""(column header, metrics key in SI units, factor to the header's unit) of the error table."""


def fmt(value: object, decimals: int = 2) -> str:
    """A cell as text: floats with ``decimals`` decimals (``-0.00`` shown as ``0.00``)."""
    if isinstance(value, bool) or not isinstance(value, float):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    text = f"{value:.{decimals}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def error_cells(metrics: Mapping[str, float], decimals: int = 2) -> list[str]:
    """The :data:`ERROR_COLUMNS` cells of one run's metrics (mm and deg, formatted)."""
    cells = []
    for _, key, scale in ERROR_COLUMNS:
        if key not in metrics:
            raise MecanumError(f"metrics: expected key {key!r}, got keys {sorted(metrics)}")
        cells.append(fmt(float(metrics[key]) * scale, decimals))
    return cells


def _check(header: Sequence[object], rows: Sequence[Sequence[object]]) -> None:
    if not header:
        raise MecanumError("header: expected at least one column, got none")
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise MecanumError(
                f"rows[{i}]: expected {len(header)} cells (one per column), got {len(row)}"
            )


def _md_cell(value: object, decimals: int) -> str:
    text = fmt(value, decimals)
    return " ".join(text.replace("|", "\\|").split())  # one line, pipes escaped


def markdown_table(
    header: Sequence[object],
    rows: Sequence[Sequence[object]],
    *,
    align: Sequence[str] | None = None,
    decimals: int = 2,
) -> str:
    """A GitHub-flavoured markdown table, newline-terminated.

    ``align`` holds one of ``"l"``, ``"r"``, ``"c"`` per column (default: right for columns
    whose cells are all numbers, left otherwise). Pipes in cells are escaped and line breaks
    folded, so every row stays one table line.
    """
    _check(header, rows)
    n = len(header)
    if align is None:
        align = ["r" if rows and all(_numeric(r[j]) for r in rows) else "l" for j in range(n)]
    if len(align) != n or any(a not in ("l", "r", "c") for a in align):
        raise MecanumError(f"align: expected {n} of 'l', 'r', 'c', got {list(align)!r}")
    rule = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = [
        "| " + " | ".join(_md_cell(h, decimals) for h in header) + " |",
        "|" + "|".join(rule[a] for a in align) + "|",
    ]
    lines += ["| " + " | ".join(_md_cell(c, decimals) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _numeric(value: object) -> bool:
    """True for a number or a string that reads as one."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if not isinstance(value, str):
        return False
    try:
        float(value)
    except ValueError:
        return False
    return True


def rows_to_csv(
    header: Sequence[object], rows: Sequence[Sequence[object]], *, decimals: int | None = None
) -> str:
    """CSV text (RFC 4180 quoting, ``\\n`` line ends) of a header and rows.

    Floats are written with ``repr`` (round-trips exactly) unless ``decimals`` is given.
    """
    _check(header, rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([str(h) for h in header])
    for row in rows:
        w.writerow(
            [
                (repr(c) if decimals is None else fmt(c, decimals))
                if isinstance(c, float)
                else str(c)
                for c in row
            ]
        )
    return buf.getvalue()
