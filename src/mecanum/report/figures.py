"""The paper's figures (Fig. 6, 8-15) as matplotlib figures, one pure function each.

Every function takes simulation results or trajectory objects and returns a new
:class:`matplotlib.figure.Figure` (rendered with the Agg canvas; no pyplot, no global state).
:func:`save_png` renders one to PNG bytes and writes them atomically. Axes are in SI units;
headings are shown in degrees and labelled "deg".
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..output import atomic_write_bytes
from ..params import VehicleParams
from ..sim import SimResult
from ..slip import SlipProfile
from ..trajectory import Trajectory

DPI = 120
"""Resolution of every PNG, dots per inch."""

MOVE_NAMES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
"""Labels of consecutive moves of a trajectory (the benchmark has A..G)."""

_REF = {"color": "0.45", "linestyle": "--", "linewidth": 1.2}
_TRUE = {"color": "C0", "linewidth": 1.6}
_EST = {"color": "C1", "linewidth": 1.2, "linestyle": "-."}


def _new(nrows: int = 1, *, height: float = 4.0, width: float = 7.0, sharex: bool = True):
    fig = Figure(figsize=(width, height), dpi=DPI, layout="tight")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.4)
    return fig, list(axes)


def _fix_times(result: SimResult) -> np.ndarray:
    """Capture times (s) of the fixes that arrived."""
    f = np.asarray(result.fixes)
    if f.size == 0:
        return np.zeros(0)
    return f[f[:, 1] > 0.5, 0]


def _mark_fixes(ax, times: np.ndarray, *, label: bool) -> None:
    for k, t in enumerate(times):
        ax.axvline(
            t,
            color="C2",
            linewidth=0.8,
            alpha=0.7,
            linestyle=":",
            label="vision fix" if (label and k == 0) else None,
        )


def _tracking_error(result: SimResult) -> np.ndarray:
    """|p_true - p_ref| (m) at every log sample."""
    return np.hypot(
        result.column("x_true") - result.column("x_ref"),
        result.column("y_true") - result.column("y_ref"),
    )


# --------------------------------------------------------------------------- step responses


def step_response(result: SimResult, title: str, *, axis: str = "x", detail: bool = True) -> Figure:
    """Fig. 6 / 8 / 9: one coordinate of a step response against time.

    Reference, true and estimated ``axis`` ("x" or "y", m); dotted vertical lines at the
    capture times of the fixes that arrived. ``detail`` adds a panel with the estimation
    error (estimate - true, mm).
    """
    t = result.column("t")
    fig, axes = _new(2 if detail else 1, height=5.5 if detail else 3.8)
    ax = axes[0]
    fixes = _fix_times(result)
    ax.plot(t, result.column(f"{axis}_ref"), label=f"reference ${axis}_r$", **_REF)
    ax.plot(t, result.column(f"{axis}_true"), label=f"true ${axis}$", **_TRUE)
    ax.plot(t, result.column(f"{axis}_est"), label=f"estimated $\\hat{{{axis}}}$", **_EST)
    _mark_fixes(ax, fixes, label=True)
    ax.set_ylabel(f"{axis} (m)")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize="small")
    if detail:
        err = result.column(f"{axis}_est") - result.column(f"{axis}_true")
        ax2 = axes[1]
        ax2.plot(t, 1e3 * err, color="C3", label=f"$\\hat{{{axis}}} - {axis}$")
        ax2.axhline(0.0, color="0.3", linewidth=0.6)
        _mark_fixes(ax2, fixes, label=False)
        ax2.set_ylabel("estimation error (mm)")
        ax2.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t[0], t[-1])
    return fig


# --------------------------------------------------------------------------- benchmark


def _outline(ax, pose: Sequence[float], length: float, width: float, color: str) -> None:
    """Vehicle rectangle ``length`` x ``width`` (m) at ``pose`` with a forward arrow."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    rot = np.array([[c, -s], [s, c]])
    corners = half @ rot.T + [x, y]
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=color, linewidth=1.0))
    a = 0.45 * length
    ax.arrow(
        x,
        y,
        a * c,
        a * s,
        width=0.008,
        head_width=0.07,
        head_length=0.07,
        length_includes_head=True,
        color=color,
    )


def locus(
    trajectory: Trajectory,
    points: np.ndarray,
    vehicle: VehicleParams | None = None,
    *,
    title: str = "Fig. 10 - benchmark locus",
) -> Figure:
    """Fig. 10: the reference path (x-y, equal aspect), the numbered poses ``points``
    ((K, 3): x m, y m, theta rad) and the vehicle outline (2L x 2l) with its forward arrow at
    each. Poses sharing a position get one label ("0, 9, 10")."""
    veh = vehicle if vehicle is not None else VehicleParams()
    length, width = 2.0 * veh.half_wheelbase, 2.0 * veh.half_track
    t = np.linspace(0.0, trajectory.duration, 2000)
    r, _ = trajectory.sample(t)
    fig, (ax,) = _new(1, height=6.0, width=6.5)
    ax.plot(r[:, 0], r[:, 1], color="C0", linewidth=1.6, label="reference path")
    pts = np.asarray(points, dtype=float)
    groups: dict[tuple[float, float], list[int]] = {}
    for k, p in enumerate(pts):
        groups.setdefault((round(p[0], 6), round(p[1], 6)), []).append(k)
    for p in pts:
        _outline(ax, p, length, width, "0.35")
    centre = pts[:, :2].mean(axis=0)
    for (x, y), ks in groups.items():
        away = np.array([x, y]) - centre
        n = float(np.hypot(*away))
        off = away / n if n > 0 else np.array([1.0, 0.0])
        ax.plot(x, y, "o", color="k", markersize=3)
        ax.annotate(
            ", ".join(str(k) for k in ks),
            (x, y),
            xytext=(x + 0.45 * off[0], y + 0.45 * off[1]),
            ha="center",
            va="center",
            fontsize=10,
            fontweight="bold",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.9},
        )
    ax.plot([], [], color="0.35", linewidth=1.0, label=f"vehicle {length:g} m x {width:g} m")
    ax.set_aspect("equal")
    lo = pts[:, :2].min(axis=0) - 0.8
    hi = pts[:, :2].max(axis=0) + 0.8
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize="small")
    return fig


def _mark_moves(axes, bounds: np.ndarray) -> None:
    for ax in axes:
        for b in bounds:
            ax.axvline(b, color="0.5", linewidth=0.7, linestyle=":")
    top = axes[0]
    for i in range(len(bounds) - 1):
        mid = 0.5 * (bounds[i] + bounds[i + 1])
        top.annotate(
            MOVE_NAMES[i % len(MOVE_NAMES)],
            (mid, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontweight="bold",
        )


def velocity_spec(
    trajectory: Trajectory,
    *,
    title: str = "Fig. 11 - velocity specifications of the benchmark",
) -> Figure:
    """Fig. 11: tangential speed (m/s) and angular velocity (rad/s) of the reference against
    time, move boundaries dotted and the moves labelled A, B, ..."""
    bounds = trajectory.move_boundaries
    t = np.linspace(0.0, trajectory.duration + 2.0, 4000)
    speed, omega = trajectory.path_speed(t)
    fig, (ax1, ax2) = _new(2, height=5.5)
    ax1.plot(t, speed, color="C0", label="tangential speed $v$")
    ax1.set_ylabel("speed (m/s)")
    ax1.legend(loc="upper right", fontsize="small")
    ax2.plot(t, omega, color="C1", label="angular velocity $\\omega$")
    ax2.set_ylabel("angular velocity (rad/s)")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper right", fontsize="small")
    ax2.set_xlim(t[0], t[-1])
    _mark_moves([ax1, ax2], bounds)
    ax1.set_title(title, pad=16)
    return fig


def references(
    trajectory: Trajectory,
    *,
    title: str = "Fig. 12 - reference positions and heading of the benchmark",
) -> Figure:
    """Fig. 12: x_r, y_r (m) and theta_r (deg, continuous) of the reference against time."""
    t = np.linspace(0.0, trajectory.duration + 2.0, 4000)
    r, _ = trajectory.sample(t)
    fig, (ax1, ax2) = _new(2, height=5.5)
    ax1.plot(t, r[:, 0], color="C0", label="$x_r$")
    ax1.plot(t, r[:, 1], color="C1", label="$y_r$")
    ax1.set_ylabel("position (m)")
    ax1.legend(loc="upper right", fontsize="small")
    ax2.plot(t, np.degrees(r[:, 2]), color="C2", label="$\\theta_r$")
    ax2.set_ylabel("heading (deg)")
    ax2.set_yticks(np.arange(0.0, 361.0, 90.0))
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper left", fontsize="small")
    ax2.set_xlim(t[0], t[-1])
    _mark_moves([ax1, ax2], trajectory.move_boundaries)
    ax1.set_title(title, pad=16)
    return fig


def _paths(ax, result: SimResult, *, estimate: bool = True) -> None:
    ax.plot(result.column("x_ref"), result.column("y_ref"), label="reference", **_REF)
    ax.plot(result.column("x_true"), result.column("y_true"), label="true", **_TRUE)
    if estimate:
        ax.plot(result.column("x_est"), result.column("y_est"), label="estimated", **_EST)
    ax.plot(
        result.column("x_true")[-1],
        result.column("y_true")[-1],
        "o",
        color="C0",
        ms=4,
        label="true final position",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="center", fontsize="small")


def path_comparison(
    result: SimResult,
    *,
    title: str = "Fig. 13 - benchmark, constant slip, odometry only",
) -> Figure:
    """Fig. 13: reference, true and estimated path (x-y, m) of one run."""
    fig, (ax,) = _new(1, height=5.5, width=6.0)
    _paths(ax, result)
    ax.set_title(title)
    return fig


def slip_rates(
    profile: SlipProfile,
    duration: float,
    *,
    title: str = "Fig. 14 - slip rates of the varying scenario",
) -> Figure:
    """Fig. 14: the four wheel slip rates s_i(t) (dimensionless) over [0, ``duration``] s."""
    t = np.linspace(0.0, duration, 3000)
    s = profile.at(t)
    fig, (ax,) = _new(1, height=3.8)
    names = ("front-left", "front-right", "rear-left", "rear-right")
    for i in range(4):
        ax.plot(t, s[:, i], color=f"C{i}", label=f"$s_{i + 1}$ ({names[i]})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("slip rate (-)")
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(0.0, max(0.08, 1.15 * float(s.max())))
    ax.legend(loc="lower right", fontsize="small", ncols=2)
    ax.set_title(title)
    return fig


def rectified_paths(
    result: SimResult,
    baseline: SimResult | None = None,
    *,
    title: str = "Fig. 15 - benchmark, varying slip, symptomatic + preventive",
    label: str | None = None,
    baseline_label: str | None = None,
) -> Figure:
    """Fig. 15: reference, true and estimated path (x-y, m) of ``result``; with a
    ``baseline`` run, a second panel of the tracking position error (mm) against time of
    both runs (labelled by their estimators unless ``label`` / ``baseline_label`` say)."""
    if baseline is None:
        fig, (ax,) = _new(1, height=5.5, width=6.0)
    else:
        fig, (ax, ax2) = _new(2, height=9.0, width=6.5, sharex=False)
    _paths(ax, result)
    ax.set_title(title)
    if baseline is not None:
        for res, name, color in ((baseline, baseline_label, "C3"), (result, label, "C0")):
            name = res.scenario.estimator if name is None else name
            ax2.plot(res.column("t"), 1e3 * _tracking_error(res), color=color, label=name)
        _mark_fixes(ax2, _fix_times(result), label=True)
        ax2.set_xlabel("time (s)")
        ax2.set_ylabel("tracking position error (mm)")
        ax2.set_xlim(0.0, float(result.column("t")[-1]))
        ax2.set_ylim(bottom=0.0)
        ax2.legend(loc="upper left", fontsize="small")
    return fig


# --------------------------------------------------------------------------- output


def png_bytes(fig: Figure) -> bytes:
    """The figure rendered as PNG (Agg, :data:`DPI`)."""
    buf = io.BytesIO()
    FigureCanvasAgg(fig).print_png(buf)  # uses fig.dpi
    return buf.getvalue()


def save_png(fig: Figure, path: str | Path) -> Path:
    """Render ``fig`` to PNG and write it to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, png_bytes(fig))
