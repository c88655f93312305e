"""The paper's figures (Fig. 6, 8-15) as matplotlib figures, one pure function each.

Every function takes simulation results or trajectory objects and returns a new
:class:`matplotlib.figure.Figure` (rendered with the Agg canvas; no pyplot, no global state).
:func:`save_png` renders one to PNG bytes and writes them atomically. Axes are in SI units;
headings are shown in degrees and labelled "deg". Every legend sits outside the axes it
describes (beside or below them), so it never covers a curve.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..estimation import registry
from ..geometry import wrap_angle
from ..output import atomic_write_bytes
from ..params import VehicleParams
from ..sim import SimResult
from ..slip import SlipProfile
from ..trajectory import Trajectory

DPI = 120
"""Resolution of every PNG, dots per inch."""

MOVE_NAMES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
"""Labels of consecutive moves of a trajectory (the benchmark has A..G)."""

WHEEL_NAMES = ("front-left", "front-right", "rear-left", "rear-right")
"""Wheels 1-4 (the log's order, WPILib's)."""

_REF = {"color": "0.45", "linestyle": "--", "linewidth": 1.2}
_TRUE = {"color": "C0", "linewidth": 1.6}
_EST = {"color": "C1", "linewidth": 1.2, "linestyle": "-."}
_RUN_COLORS = ("C3", "C4", "C5", "C6", "C8", "C9")
"""Colours of compared runs (none of them the reference's, true's, estimate's or fixes')."""


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _new(nrows: int = 1, *, height: float = 4.0, width: float = 7.0, sharex: bool = True):
    fig = _figure(width, height)
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.4)
    return fig, list(axes)


def _legend_beside(ax: Axes, **kw) -> None:
    """The legend of ``ax`` to the right of it, top-aligned (never over the data)."""
    ax.legend(
        loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="small", **kw
    )


def _legend_below(ax: Axes, ncols: int = 2, offset: float = -0.12) -> None:
    """The legend of ``ax`` under it (below the x label)."""
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, offset),
        borderaxespad=0.0,
        fontsize="small",
        ncols=ncols,
    )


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


def _heading_error_deg(result: SimResult) -> np.ndarray:
    """theta_true - theta_ref wrapped to (-180, 180] deg at every log sample."""
    return np.degrees(wrap_angle(result.column("theta_true") - result.column("theta_ref")))


def kappa_columns(result: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """(kappa, 1 - s), each (N, 4): the effective-radius factors in use and their true
    values 1 - s_i at every log sample (wheels 1-4)."""
    kappa = np.column_stack([result.column(f"kappa{i}") for i in range(1, 5)])
    truth = 1.0 - np.column_stack([result.column(f"slip{i}") for i in range(1, 5)])
    return kappa, truth


def method_name(result: SimResult) -> str:
    """What estimated the pose of a run, in words with its scenario name:
    "symptomatic (T_f = 4 s) + per-wheel preventive" and the name, quoted, in brackets."""
    sc = result.scenario
    spec = registry.spec(sc.estimator)
    if spec.family is registry.Family.RECTIFIER:
        rect = sc.effective_rectification()
        parts = []
        if rect.symptomatic:
            parts.append(f"symptomatic ($T_f$ = {rect.lowpass_time_constant:.3g} s)")
        if rect.preventive == "paper":
            parts.append("preventive, one $\\kappa$ for all wheels (paper)")
        elif rect.preventive == "per-wheel":
            parts.append("per-wheel preventive")
        text = " + ".join(parts) or "odometry only"
    else:
        text = spec.summary
    return f"{text} ('{sc.estimator}')"


def _limits(arrays: Iterable[np.ndarray], pad: float = 0.06, floor: float = 0.0):
    """(lo, hi) spanning every finite value of ``arrays`` plus ``pad`` of the span (at
    least ``floor`` wide)."""
    vals = np.concatenate([np.ravel(a)[np.isfinite(np.ravel(a))] for a in arrays])
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, floor)
    mid = 0.5 * (lo + hi)
    lo, hi = min(lo, mid - span / 2), max(hi, mid + span / 2)
    return lo - pad * span, hi + pad * span


# --------------------------------------------------------------------------- step responses


def _pose_panel(ax, result: SimResult, axis: str, fixes: np.ndarray) -> None:
    """Reference, true and estimated ``axis`` (m) of ``result`` against time, the fixes'
    capture times dotted (labelled)."""
    t = result.column("t")
    ax.plot(t, result.column(f"{axis}_ref"), label=f"reference ${axis}_r$", **_REF)
    ax.plot(t, result.column(f"{axis}_true"), label=f"true ${axis}$", **_TRUE)
    ax.plot(t, result.column(f"{axis}_est"), label=f"estimated $\\hat{{{axis}}}$", **_EST)
    _mark_fixes(ax, fixes, label=True)


def step_response(result: SimResult, title: str, *, axis: str = "x", detail: bool = True) -> Figure:
    """One coordinate of a step response against time.

    Reference, true and estimated ``axis`` ("x" or "y", m); dotted vertical lines at the
    capture times of the fixes that arrived. ``detail`` adds a panel with the estimation
    error (estimate - true, mm). (The report's Fig. 6, 8, 9 are :func:`step_rectification`.)
    """
    t = result.column("t")
    fig, axes = _new(2 if detail else 1, height=5.5 if detail else 3.8, width=8.0)
    ax = axes[0]
    fixes = _fix_times(result)
    _pose_panel(ax, result, axis, fixes)
    ax.set_ylabel(f"{axis} (m)")
    ax.set_title(title)
    _legend_beside(ax)
    if detail:
        err = result.column(f"{axis}_est") - result.column(f"{axis}_true")
        ax2 = axes[1]
        ax2.plot(t, 1e3 * err, color="C3", label=f"$\\hat{{{axis}}} - {axis}$")
        ax2.axhline(0.0, color="0.3", linewidth=0.6)
        _mark_fixes(ax2, fixes, label=False)
        ax2.set_ylabel("estimation error (mm)")
        _legend_beside(ax2)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t[0], t[-1])
    return fig


def step_rectification(
    result: SimResult,
    runs: Sequence[tuple[str, SimResult]],
    title: str,
    *,
    axis: str = "x",
    detail: bool = True,
) -> Figure:
    """Fig. 6 / 8 / 9: a step response with what rectified it, on axes shared by ``runs``.

    ``runs`` ((label, result) pairs, ``result`` among them) are the step responses to
    compare; every panel's limits come from all of them, so the figures of the same
    ``runs`` (Fig. 6, 8 and 9) have identical axes. Panels, against time (s):

    1. reference, true and estimated ``axis`` (m) of ``result``, the fixes dotted;
    2. the gap to the target, true ``axis`` - reference (mm), of every run (``result``
       bold), on the scale of the gaps after the first fix (before it every run is the same
       dead reckoning, shaded);
    3. the effective-radius factor kappa in use (one line when the four wheels agree)
       against the true 1 - s (dashed): what preventive rectification learned and when;
    4. with ``detail``: the estimation error (estimate - true, mm) of every run.
    """
    t = result.column("t")
    fixes = _fix_times(result)
    first_fix = float(fixes[0]) if fixes.size else float(t[-1])
    fig = _figure(8.5, 10.0 if detail else 8.0)
    ratios = [1.0, 1.0, 0.6, 0.8] if detail else [1.0, 1.0, 0.6]
    axes = list(fig.subplots(len(ratios), 1, sharex=True, height_ratios=ratios))
    for ax in axes:
        ax.grid(True, alpha=0.4)
    ax = axes[0]
    _pose_panel(ax, result, axis, fixes)
    ax.set_ylim(
        *_limits(
            [r.column(f"{axis}_{c}") for _, r in runs for c in ("ref", "true", "est")], pad=0.04
        )
    )
    ax.set_ylabel(f"{axis} (m)")
    ax.set_title(title)
    _legend_beside(ax)

    ax = axes[1]
    gaps = [
        gap[r.column("t") >= first_fix]
        for r, gap in _plot_runs(
            ax, runs, result, lambda r: r.column(f"{axis}_true") - r.column(f"{axis}_ref")
        )
    ]
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.axvspan(0.0, first_fix, color="0.85", alpha=0.5, label="before the first fix")
    _mark_fixes(ax, fixes, label=False)
    lo, hi = _limits([*gaps, np.zeros(1)], pad=0.08, floor=5.0)
    ax.set_ylim(lo, hi)
    ax.set_ylabel(f"true {axis} - target (mm)")
    _legend_beside(ax, title="bold: this figure's run", title_fontsize="small")

    ax = axes[2]
    kappa, truth = kappa_columns(result)
    _plot_kappa(ax, t, kappa, truth)
    _mark_fixes(ax, fixes, label=False)
    ax.set_ylim(*_limits([c for _, r in runs for c in kappa_columns(r)], floor=0.02))
    ax.set_ylabel("$\\kappa$ (-)")
    _legend_beside(ax)

    if detail:
        ax = axes[3]
        _plot_runs(ax, runs, result, lambda r: r.column(f"{axis}_est") - r.column(f"{axis}_true"))
        ax.axhline(0.0, color="0.3", linewidth=0.6)
        _mark_fixes(ax, fixes, label=False)
        ax.set_ylim(
            *_limits([1e3 * (r.column(f"{axis}_est") - r.column(f"{axis}_true")) for _, r in runs])
        )
        ax.set_ylabel(f"estimation error $\\hat{{{axis}}} - {axis}$ (mm)")
        _legend_beside(ax)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(0.0, max(float(r.column("t")[-1]) for _, r in runs))
    return fig


def _plot_runs(ax: Axes, runs, result: SimResult, quantity) -> list[tuple[SimResult, np.ndarray]]:
    """``quantity(run)`` (m) of every run in mm against time, this figure's run (``result``)
    bold; returns (run, values in mm)."""
    out = []
    for k, (label, r) in enumerate(runs):
        values = 1e3 * quantity(r)
        own = r is result
        ax.plot(
            r.column("t"),
            values,
            color=_RUN_COLORS[k % len(_RUN_COLORS)],
            linewidth=2.2 if own else 1.0,
            alpha=1.0 if own else 0.8,
            label=label,
        )
        out.append((r, values))
    return out


def _plot_kappa(ax: Axes, t: np.ndarray, kappa: np.ndarray, truth: np.ndarray) -> None:
    """kappa_i in use (solid) and the true 1 - s_i (dashed), one line each when the four
    wheels agree to 5e-4."""
    if float(np.ptp(kappa, axis=1).max()) < 5e-4:
        ax.plot(t, kappa[:, 0], color="C0", linewidth=1.6, label="$\\kappa$ in use (all wheels)")
    else:
        for i in range(4):
            ax.plot(t, kappa[:, i], color=f"C{i}", linewidth=1.4, label=f"$\\kappa_{i + 1}$")
    if float(np.ptp(truth, axis=1).max()) < 5e-4:
        ax.plot(t, truth[:, 0], color="k", linestyle="--", linewidth=1.0, label="true $1 - s$")
    else:
        for i in range(4):
            ax.plot(
                t,
                truth[:, i],
                color=f"C{i}",
                linestyle="--",
                linewidth=0.9,
                label=f"true $1 - s_{i + 1}$ ({WHEEL_NAMES[i]})",
            )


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
    fig, (ax,) = _new(1, height=6.6, width=6.0)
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
    fig.legend(loc="outside lower center", ncols=2, fontsize="small")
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
    fig, (ax1, ax2) = _new(2, height=5.5, width=8.0)
    ax1.plot(t, speed, color="C0", label="tangential speed $v$")
    ax1.set_ylabel("speed (m/s)")
    _legend_beside(ax1)
    ax2.plot(t, omega, color="C1", label="angular velocity $\\omega$")
    ax2.set_ylabel("angular velocity (rad/s)")
    ax2.set_xlabel("time (s)")
    _legend_beside(ax2)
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
    fig, (ax1, ax2) = _new(2, height=5.5, width=8.0)
    ax1.plot(t, r[:, 0], color="C0", label="$x_r$")
    ax1.plot(t, r[:, 1], color="C1", label="$y_r$")
    ax1.set_ylabel("position (m)")
    _legend_beside(ax1)
    ax2.plot(t, np.degrees(r[:, 2]), color="C2", label="$\\theta_r$")
    ax2.set_ylabel("heading (deg)")
    ax2.set_yticks(np.arange(0.0, 361.0, 90.0))
    ax2.set_xlabel("time (s)")
    _legend_beside(ax2)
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
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _square_limits(axes: Sequence[Axes], results: Sequence[SimResult], margin: float = 0.25):
    """The same x and y limits on every axis of ``axes``: a square around every reference,
    true and estimated position of ``results``, equal aspect."""
    xs = [r.column(f"x_{c}") for r in results for c in ("ref", "true", "est")]
    ys = [r.column(f"y_{c}") for r in results for c in ("ref", "true", "est")]
    x0, x1 = float(min(a.min() for a in xs)), float(max(a.max() for a in xs))
    y0, y1 = float(min(a.min() for a in ys)), float(max(a.max() for a in ys))
    half = 0.5 * max(x1 - x0, y1 - y0) + margin
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    for ax in axes:
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal", adjustable="box")


def _error_text(result: SimResult) -> str:
    m = result.metrics
    return (
        f"tracking error RMS {1e3 * m['tracking_position_rms_m']:.1f} mm, "
        f"max {1e3 * m['tracking_position_max_m']:.1f} mm, "
        f"final {1e3 * m['tracking_position_final_m']:.1f} mm"
    )


def path_comparison(
    result: SimResult,
    rectified: SimResult | None = None,
    *,
    title: str = "Fig. 13 - benchmark, constant slip",
) -> Figure:
    """Fig. 13: reference, true and estimated path (x-y, m) of ``result``; with
    ``rectified``, that run's beside it on the same axes (each panel titled with its
    method and tracking errors)."""
    runs = [result] if rectified is None else [result, rectified]
    fig = _figure(6.5 * len(runs), 6.6)
    axes = fig.subplots(1, len(runs), squeeze=False, sharex=True, sharey=True)[0]
    for ax, r in zip(axes, runs, strict=True):
        ax.grid(True, alpha=0.4)
        _paths(ax, r)
        ax.set_title(f"{method_name(r)}\n{_error_text(r)}", fontsize="medium")
    _square_limits(axes, runs)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize="small")
    fig.suptitle(title)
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
    fig, (ax,) = _new(1, height=3.8, width=8.5)
    for i in range(4):
        ax.plot(t, s[:, i], color=f"C{i}", label=f"$s_{i + 1}$ ({WHEEL_NAMES[i]})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("slip rate (-)")
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(0.0, max(0.08, 1.15 * float(s.max())))
    _legend_beside(ax)
    ax.set_title(title)
    return fig


def rectified_paths(
    result: SimResult,
    baseline: SimResult | None = None,
    *,
    title: str | None = None,
    label: str | None = None,
    baseline_label: str | None = None,
) -> Figure:
    """Fig. 15: one run on the benchmark, titled with its method (:func:`method_name`).

    Left: reference, true and estimated path (x-y, m). Right, against time (s): with a
    ``baseline`` run, the tracking position error (mm) of both; the effective-radius
    factors kappa_i the run learned against the true 1 - s_i; the heading tracking error
    theta - theta_r (deg) of the run (and of the baseline). Curves are labelled by their
    estimators unless ``label`` / ``baseline_label`` say. ``title`` defaults to "Fig. 15 -
    benchmark, varying slip: <method>".
    """
    if title is None:
        title = f"Fig. 15 - benchmark, varying slip: {method_name(result)}"
    rows = ["err", "kappa", "head"] if baseline is not None else ["kappa", "head"]
    fig = _figure(14.0, 7.6 if baseline is not None else 6.4)
    gs = fig.add_gridspec(len(rows), 2, width_ratios=[1.0, 1.35])
    axd = {"path": fig.add_subplot(gs[:, 0])}
    for k, key in enumerate(rows):
        axd[key] = fig.add_subplot(gs[k, 1], sharex=axd[rows[0]] if k else None)
    for ax in axd.values():
        ax.grid(True, alpha=0.4)
    ax = axd["path"]
    _paths(ax, result)
    _square_limits([ax], [result], margin=0.2)
    ax.set_title(_error_text(result), fontsize="small")
    _legend_below(ax, offset=-0.11)
    t = result.column("t")
    fixes = _fix_times(result)
    name = result.scenario.estimator if label is None else label
    runs = [(result, name, "C0")]
    if baseline is not None:
        base_name = baseline.scenario.estimator if baseline_label is None else baseline_label
        runs.insert(0, (baseline, base_name, "C3"))
        ax = axd["err"]
        for res, lab, color in runs:
            ax.plot(res.column("t"), 1e3 * _tracking_error(res), color=color, label=lab)
        _mark_fixes(ax, fixes, label=True)
        ax.set_ylabel("tracking error (mm)")
        ax.set_ylim(bottom=0.0)
        _legend_beside(ax)
    ax = axd["kappa"]
    kappa, truth = kappa_columns(result)
    _plot_kappa(ax, t, kappa, truth)
    _mark_fixes(ax, fixes, label=False)
    ax.set_ylabel("$\\kappa$ learned vs $1 - s$ (-)")
    _legend_beside(ax, ncols=2)
    ax = axd["head"]
    for res, lab, color in runs:
        ax.plot(res.column("t"), _heading_error_deg(res), color=color, label=lab)
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    _mark_fixes(ax, fixes, label=False)
    ax.set_ylabel("heading error $\\theta - \\theta_r$ (deg)")
    ax.set_xlabel("time (s)")
    _legend_beside(ax)
    axd[rows[0]].set_xlim(0.0, float(t[-1]))
    for key in rows[:-1]:
        axd[key].tick_params(labelbottom=False)
    fig.suptitle(title)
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
