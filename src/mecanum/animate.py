"""An animated GIF of one run: the vehicle driving its locus.

``mecanum animate SCENARIO.toml --out F.gif [--fps N] [--speedup X] [--max-frames N]``
simulates the scenario and draws, frame by frame (matplotlib.animation, written by its
:class:`~matplotlib.animation.PillowWriter`):

- the reference path (grey, dashed) and the driven locus up to now (true pose, blue; the
  estimate, orange dash-dot);
- the vehicle: its outline 2L x 2l at the true pose with a forward arrow, the four wheels
  (2 R_w long, numbered 1 front-left, 2 front-right, 3 rear-left, 4 rear-right as in
  :class:`~mecanum.params.VehicleParams`) with stripes along the axis of each wheel's
  contacting roller (the direction its Jacobian row (J[i, 0], J[i, 1]) pushes), and the
  estimated outline (orange, dashed);
- every vision fix from the moment it arrives, at the pose it measured: green when the
  estimator used it, red when it rejected it;
- in the title: time, tracking error and the kappa in use.

Frames are spaced ``speedup / fps`` seconds of simulated time; by default ``speedup`` is
chosen so that the run fits in :data:`MAX_FRAMES` frames (a few hundred: a GIF of about a
megabyte). The file is written whole (rendered aside, then moved into place): a bad input
or a failure leaves no file and an existing one as it was.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from PIL import Image

from . import _checks
from .errors import MecanumError, MecanumWarning
from .estimation import registry
from .kinematics import jacobian
from .output import atomic_write_bytes, check_path_length, check_writable_parent
from .progress import Reporter, as_reporter, compiling_notice
from .sim import SimResult, simulate

DEFAULT_FPS = 12.0
"""Frames per second of the GIF."""

MAX_FRAMES = 300
"""Most frames of a GIF by default (``--max-frames``)."""

FIGSIZE_IN = (6.0, 5.6)
DPI = 80
"""The frame size: 480 x 448 pixels."""

WHEEL_WIDTH_OF_RADIUS = 0.6
"""Drawn wheel width as a fraction of R_w (the vehicle parameters have no wheel width)."""

FIX_STYLES = {
    "used": {"marker": "o", "facecolors": "none", "edgecolors": "C2", "s": 24},
    "rejected": {"marker": "x", "color": "C3", "s": 28},
    "unused": {"marker": "o", "facecolors": "none", "edgecolors": "0.55", "s": 20},
}
"""Fix markers by what the estimator did with the fix: used it (accepted, or a re-anchor),
rejected it (its doubt gate, or too late / stamped in the future), or uses no fixes."""

_REJECTED = ("rejected", "late", "future")


# --------------------------------------------------------------------------- checks


def _positive(option: str, value: float | None, default: float) -> float:
    if value is None:
        return default
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise MecanumError(f"{option}: expected a positive number, got {value!r}")
    return v


MIN_SPEEDUP = 1e-3
"""Slowest animation: a thousandth of real time."""
MAX_SPEEDUP = 1e9
"""Fastest animation: a billion simulated seconds per second."""


def check_gif_path(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """The GIF's path, checked before anything runs: a ``.gif`` file name whose nearest
    existing ancestor is a directory we can write in, and not an existing directory."""
    text = os.fspath(path)
    if text == "":
        raise MecanumError(f"{option}: expected a file name ending in .gif, got an empty string")
    out = Path(os.path.abspath(text))
    if out.suffix.lower() != ".gif":
        raise MecanumError(f"{option}: {text}: expected a file name ending in .gif")
    check_path_length(out, option, text)  # a name of 200 bytes, a path of 3800 at most
    if out.is_dir():
        raise MecanumError(f"{option}: {text} is an existing directory, expected a .gif file")
    check_writable_parent(out, option, text)
    return out


def frame_times(
    duration: float,
    *,
    fps: float | None = None,
    speedup: float | None = None,
    max_frames: int | None = None,
) -> tuple[np.ndarray, float, float]:
    """The simulated times (s) of the frames of a ``duration`` s run, and the fps and
    speedup used: frames every ``speedup / fps`` s, the last at ``duration``.

    ``speedup`` None: the smallest speedup (at least 1, real time) that fits the run into
    ``max_frames`` (default :data:`MAX_FRAMES`) frames. A given speedup that needs more
    frames is refused, naming the options to change."""
    fps_v = _positive("--fps", fps, DEFAULT_FPS)
    if not 0.01 <= fps_v <= 100.0:  # a GIF's frame delay is a 16-bit count of 10 ms
        raise MecanumError(f"--fps: expected 0.01 to 100 frames per second, got {fps_v:g}")
    limit = MAX_FRAMES if max_frames is None else max_frames
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 2:
        raise MecanumError(f"--max-frames: expected an integer of at least 2, got {limit!r}")
    if speedup is None:
        speed = max(1.0, duration * fps_v / (limit - 1))
    else:
        speed = _positive("--speedup", speedup, 1.0)
        if not MIN_SPEEDUP <= speed <= MAX_SPEEDUP:
            raise MecanumError(
                f"--speedup: expected {MIN_SPEEDUP:g} to {MAX_SPEEDUP:g} (simulated seconds per "
                f"second of animation), got {speed:.6g}"
            )
    step = speed / fps_v
    n = math.ceil(duration / step - 1e-9) + 1
    if n > limit:
        need = duration * fps_v / (limit - 1)
        raise MecanumError(
            f"--speedup {speed:.6g} at --fps {fps_v:g} needs {_checks.short_int(n)} frames for "
            f"the {duration:g} s "
            f"run, above --max-frames {limit}: give --speedup {need:.3g} or more, fewer --fps "
            "or a larger --max-frames"
        )
    times = np.minimum(np.arange(n) * step, duration)
    return times, fps_v, speed


# --------------------------------------------------------------------------- the run


def _log_period(scenario, frame_step: float) -> float:
    """A log period fine enough for the frames (at most half a frame, at most 50 ms) and a
    multiple of the position-loop period."""
    tp = scenario.timing.position_period
    return tp * max(1, math.floor(min(0.5 * frame_step, 0.05) / tp + 1e-9))


def _fixes(result: SimResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arrival times s, measured positions (F, 2) m, kinds: a key of :data:`FIX_STYLES`)
    of the fixes that arrived within the run."""
    table = getattr(result, "fix_table", None)
    names = getattr(getattr(table, "dtype", None), "names", None) or ()
    if table is not None and {"t_arrival", "x_fix", "y_fix", "verdict"} <= set(names):
        verdict = np.array([str(v) for v in table["verdict"]])
        keep = (verdict != "dropped") & np.isfinite(np.asarray(table["x_fix"], dtype=float))
        keep &= np.asarray(table["t_arrival"], dtype=float) <= float(result.column("t")[-1])
        rows, verdict = table[keep], verdict[keep]
        kind = np.where(
            np.isin(verdict, _REJECTED), "rejected", np.where(verdict == "unused", "unused", "used")
        )
        xy = np.column_stack([rows["x_fix"], rows["y_fix"]]).astype(float)
        return np.asarray(rows["t_arrival"], dtype=float), xy, kind
    return _planned_fixes(result)


def _planned_fixes(result: SimResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fixes from the seeded plan (for a result without a fix table): the true pose at
    capture (interpolated from the log) plus the planned error, arriving after the latency;
    all drawn as used (or unused, for an estimator that uses no fixes)."""
    from .sensors import plan_fixes

    sc = result.scenario
    log = np.asarray(result.fixes)
    if log.size == 0:
        return np.zeros(0), np.zeros((0, 2)), np.zeros(0, dtype="<U8")
    capture = log[log[:, 1] > 0.5, 0]
    plan = plan_fixes(sc.vision, sc.duration, sc.faults)
    idx = np.searchsorted(plan.capture_times, capture - 1e-9)
    idx = np.clip(idx, 0, max(len(plan.capture_times) - 1, 0))
    t = result.column("t")
    xy = np.column_stack(
        [
            np.interp(capture, t, result.column("x_true")),
            np.interp(capture, t, result.column("y_true")),
        ]
    )
    if len(plan.offset):
        xy += plan.offset[idx, :2]
    delay = plan.delay[idx] if plan.delay is not None and len(plan.delay) else 0.0
    arrival = capture + sc.vision.latency + delay
    kind = "used" if registry.spec(sc.estimator).uses_fixes else "unused"
    return arrival, xy, np.full(len(capture), kind)


def simulate_for_animation(scenario, frame_step: float) -> SimResult:
    """Run ``scenario`` with a log fine enough for frames ``frame_step`` s apart (the rest
    of the scenario unchanged)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MecanumWarning)  # said once when it was loaded
        sc = dataclasses.replace(scenario, log_period=_log_period(scenario, frame_step))
    return simulate(sc)


# --------------------------------------------------------------------------- drawing


PALETTE_COLORS = 96
"""Colours of the GIF's one palette (the figure's few colours and their anti-aliasing)."""


def _palette(canvas) -> Image.Image:
    """A palette image of :data:`PALETTE_COLORS` colours for what ``canvas`` shows."""
    rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba()).convert("RGB")
    return rgb.quantize(colors=PALETTE_COLORS, method=Image.Quantize.MEDIANCUT)


class _PaletteWriter(PillowWriter):
    """matplotlib's :class:`~matplotlib.animation.PillowWriter`, taking each frame from the
    canvas as drawn (by blitting: no full redraw) and keeping it as a palette image of one
    shared palette (a quarter of the memory of RGB, and Pillow then stores only what
    changed from frame to frame)."""

    def __init__(self, *, fps: float, palette: Image.Image) -> None:
        super().__init__(fps=fps)
        self._palette = palette

    def grab_frame(self, **savefig_kwargs) -> None:
        canvas = self.fig.canvas
        rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())
        frame = rgb.convert("RGB").quantize(palette=self._palette, dither=Image.Dither.NONE)
        self._frames.append(frame)


def _rot(th: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s], [s, c]])


class _Vehicle:
    """The outline, wheels, roller stripes, numbers and forward arrow, in the body frame;
    :meth:`place` puts them at a world pose."""

    def __init__(self, ax, vehicle, *, color: str, dashed: bool = False, wheels: bool = True):
        L, l, R = vehicle.half_wheelbase, vehicle.half_track, vehicle.wheel_radius
        self.body = np.array([[L, l], [-L, l], [-L, -l], [L, -l]], dtype=float)
        self.outline = Polygon(
            self.body,
            closed=True,
            fill=not dashed,
            facecolor=(0.12, 0.47, 0.71, 0.12),
            edgecolor=color,
            linewidth=1.2,
            linestyle="--" if dashed else "-",
            zorder=4,
        )
        ax.add_patch(self.outline)
        self.arrow_body = np.array([[0.0, 0.0], [0.9 * L, 0.0]])
        (self.arrow,) = ax.plot([], [], color=color, linewidth=1.6, zorder=5)
        self.wheels: list[tuple[np.ndarray, Polygon]] = []
        self.stripes: list[tuple[np.ndarray, Any]] = []
        self.labels: list[tuple[np.ndarray, Any]] = []
        if not wheels:
            return
        J = jacobian(vehicle)
        w = WHEEL_WIDTH_OF_RADIUS * R
        centres = np.array([[L, l], [L, -l], [-L, l], [-L, -l]], dtype=float)
        for i, c in enumerate(centres):
            rect = c + np.array([[R, w / 2], [-R, w / 2], [-R, -w / 2], [R, -w / 2]])
            patch = Polygon(rect, closed=True, facecolor="0.25", edgecolor="k", zorder=5)
            ax.add_patch(patch)
            self.wheels.append((rect, patch))
            axis = np.array([J[i, 0], J[i, 1]], dtype=float)
            axis /= np.hypot(*axis)
            half = 0.5 * w / abs(axis[1]) * axis  # corner to corner across the wheel's width
            for dx in (-0.6 * R, 0.0, 0.6 * R):
                mid = c + np.array([dx, 0.0])
                seg = np.array([mid - half, mid + half])
                (line,) = ax.plot([], [], color="0.85", linewidth=1.0, zorder=6)
                self.stripes.append((seg, line))
            inward = c * np.array([0.55, 0.55])
            text = ax.text(0, 0, str(i + 1), fontsize=7, ha="center", va="center", zorder=6)
            self.labels.append((inward, text))

    def artists(self) -> list[Any]:
        """Everything :meth:`place` moves."""
        return [
            self.outline,
            self.arrow,
            *(p for _, p in self.wheels),
            *(ln for _, ln in self.stripes),
            *(t for _, t in self.labels),
        ]

    def place(self, x: float, y: float, th: float) -> None:
        rot = _rot(th)
        p = np.array([x, y])
        self.outline.set_xy(self.body @ rot.T + p)
        a = self.arrow_body @ rot.T + p
        self.arrow.set_data(a[:, 0], a[:, 1])
        for rect, patch in self.wheels:
            patch.set_xy(rect @ rot.T + p)
        for seg, line in self.stripes:
            s = seg @ rot.T + p
            line.set_data(s[:, 0], s[:, 1])
        for pos, text in self.labels:
            text.set_position(tuple(pos @ rot.T + p))


def render(
    result: SimResult,
    times: np.ndarray,
    fps: float,
    path: str | os.PathLike[str],
    *,
    progress: Reporter | Callable[[str], None] | None = None,
    title: str | None = None,
) -> None:
    """Write the GIF of ``result`` with one frame at each of ``times`` (s) to ``path``
    (plain write: :func:`run` makes it whole)."""
    sc = result.scenario
    veh = sc.vehicle
    t = result.column("t")
    x_ref, y_ref = result.column("x_ref"), result.column("y_ref")
    x, y, th = result.column("x_true"), result.column("y_true"), result.column("theta_true")
    xe, ye, the = result.column("x_est"), result.column("y_est"), result.column("theta_est")
    kappa = np.column_stack([result.column(f"kappa{i}") for i in range(1, 5)])
    f_t, f_xy, f_kind = _fixes(result)
    ref_t = np.linspace(0.0, float(t[-1]), 2000)
    ref, _ = sc.trajectory.sample(ref_t)

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.grid(True, alpha=0.35)
    reach = math.hypot(veh.half_wheelbase + veh.wheel_radius, veh.half_track) + 0.1
    xs = np.concatenate([ref[:, 0], x, xe, f_xy[:, 0]])
    ys = np.concatenate([ref[:, 1], y, ye, f_xy[:, 1]])
    half = 0.5 * max(np.ptp(xs), np.ptp(ys)) + reach
    cx, cy = 0.5 * (xs.min() + xs.max()), 0.5 * (ys.min() + ys.max())
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.plot(ref[:, 0], ref[:, 1], color="0.5", linestyle="--", linewidth=1.0, label="reference")
    (true_line,) = ax.plot([], [], color="C0", linewidth=1.6, label="true locus")
    (est_line,) = ax.plot([], [], color="C1", linewidth=1.0, linestyle="-.", label="estimate")
    fix_pts = {}
    for kind, style in FIX_STYLES.items():
        label = f"fix, {kind}" if np.any(f_kind == kind) else None
        fix_pts[kind] = ax.scatter(np.zeros(0), np.zeros(0), zorder=7, label=label, **style)
    estimated = _Vehicle(ax, veh, color="C1", dashed=True, wheels=False)
    vehicle = _Vehicle(ax, veh, color="C0")
    fig.legend(loc="outside lower center", ncols=4, fontsize="small")
    name = title if title is not None else f"{sc.name} ({sc.estimator})"
    heading = ax.set_title(name, fontsize="small")

    def frame(k: int):
        now = float(times[k])
        i = int(np.searchsorted(t, now, side="right"))
        j = max(i - 1, 0)
        true_line.set_data(
            np.append(x[:i], np.interp(now, t, x)), np.append(y[:i], np.interp(now, t, y))
        )
        est_line.set_data(xe[:i], ye[:i])
        vehicle.place(np.interp(now, t, x), np.interp(now, t, y), np.interp(now, t, th))
        estimated.place(np.interp(now, t, xe), np.interp(now, t, ye), np.interp(now, t, the))
        seen = f_t <= now + 1e-9
        for kind, pts in fix_pts.items():
            pts.set_offsets(f_xy[seen & (f_kind == kind)].reshape(-1, 2))
        err = 1e3 * math.hypot(x[j] - x_ref[j], y[j] - y_ref[j])
        k_text = " ".join(f"{v:.3f}" for v in kappa[j])
        heading.set_text(f"{name}\nt = {now:5.1f} s   error {err:6.1f} mm   kappa {k_text}")
        return []

    frame(len(times) - 1)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # freeze the layout: the title changes, the axes must not

    # blitting: the static drawing (axes, ticks, reference, legend) is rendered once; each
    # frame restores it and draws only what moves
    moving = [
        true_line,
        est_line,
        *fix_pts.values(),
        *estimated.artists(),
        *vehicle.artists(),
        heading,
    ]
    for artist in moving:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    def draw(k: int) -> None:
        frame(k)
        canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)

    draw(len(times) - 1)  # the last frame holds every colour the run will show
    writer = _PaletteWriter(fps=fps, palette=_palette(canvas))
    reporter = as_reporter(progress)
    with reporter.bar(len(times), "animate") as bar, writer.saving(fig, os.fspath(path), DPI):
        for k in range(len(times)):
            draw(k)
            writer.grab_frame()
            bar.step()


# --------------------------------------------------------------------------- run


def run(
    scenario_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    fps: float | None = None,
    speedup: float | None = None,
    max_frames: int | None = None,
    progress: Reporter | Callable[[str], None] | None = None,
) -> tuple[Path, str]:
    """Simulate the scenario file ``scenario_path`` and write its GIF to ``out``.

    Every input is checked before anything runs (a :class:`MecanumError` naming the option
    or the scenario field). ``progress`` hears the compiling notice (cold cache only) and an
    "animate" bar over the frames. The GIF is rendered in a temporary directory and written
    into place whole at the end. Returns the path and a one-line summary ("240 frames,
    12 fps, 2.25x real time, 480 x 448 px, 1.2 MB")."""
    from .scenario import load

    path = check_gif_path(out)
    scenario = load(scenario_path)
    times, fps_v, speed = frame_times(
        scenario.duration, fps=fps, speedup=speedup, max_frames=max_frames
    )
    compiling_notice(progress)
    result = simulate_for_animation(scenario, speed / fps_v)
    with tempfile.TemporaryDirectory(prefix="mecanum-animate-") as tmp:
        gif = Path(tmp) / "animation.gif"
        render(result, times, fps_v, gif, progress=progress)
        data = gif.read_bytes()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data)
    w, h = (round(v * DPI) for v in FIGSIZE_IN)
    summary = (
        f"{len(times)} frames, {fps_v:g} fps, {speed:.3g}x real time, {w} x {h} px, "
        f"{len(data) / 1e6:.2f} MB"
    )
    return path, summary
