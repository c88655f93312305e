"""Soak: every estimator for hours of laps, error per window, memory, schedule exactness.

    python benchmarks/soak.py --hours 1                 # 10-minute windows, every estimator
    python benchmarks/soak.py --hours 0.02 --window 30 --estimators both,kalman --json

The run (built here as a scenario dict, the public way: ``scenario.from_dict`` then the
simulator's ``prepare`` / ``run_prepared`` with a log sink, so memory stays flat):

- laps of 60 s: a rounded rectangle (4 x 3 m, corner radius 1 m) with the heading along the
  path (four left turns), an in-place rotation back by one turn, a 1 m strafe right and
  back; 0.4 m/s, as many laps as the duration needs (``[trajectory] kind = "moves"``);
- random slip: a seeded Ornstein-Uhlenbeck process per wheel, mean 0.05, standard deviation
  0.025, time constant 10 s (issue 11's OU floor), over the whole run;
- realistic fixes every 3 s (``mecanum.compare.REALISTIC_VISION``): 10 mm and 0.5 deg noise,
  100 ms latency, 10 % dropouts, 2 % outliers of 0.5 m; encoders of 4096 counts/rev.

Printed per estimator: per window the tracking (true - reference) and estimation
(estimate - true) position RMS and maximum and the process RSS (``/proc/self/status``,
else ``resource.getrusage``); then the last-window RMS over the first (issue 11: <= 1.5x),
the whole-run RMS (checked against the simulator's own metrics), and the schedule:

- control ticks: every tick 0..N is logged every position period (0.01 s), each row at
  exactly k·T_p (``t`` = tick·T_s computed from the integer tick) and the simulator's
  position-loop sample count is N/n_pos + 1;
- encoder samples: N/n_enc. The compiled estimators push one row per encoder sample into
  their time-stamped history: after every 60 s chunk its newest stamp, its write index
  (modulo its length) and the consecutive stamps it holds are checked against the count
  expected from the period; a Python-level estimator (WPILib) is counted call by call;
- fixes: captured, arrived and delivered against the count the fix period and latency give,
  capture times exactly k·T_v; the estimator's used + rejected + late against the delivered.

Every count must match exactly; the script exits 1 if one does not. ``both``/``kalman``
(issue 11: <= 2x) is printed for the whole run and the last window.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

LAP_SPEED = 0.4
"""m/s: the reference's path speed (the benchmark's)."""


def lap_moves() -> list[dict[str, Any]]:
    """One lap from (0, 0, 0) back to (0, 0, 0): ``[trajectory] moves`` entries."""
    quarter = math.pi / 2.0
    return [
        {
            "kind": "path",
            "heading": "tangent",
            "pieces": [
                {"kind": "line", "to": [3.0, 0.0]},
                {"kind": "arc", "center": [3.0, 1.0], "sweep": quarter},
                {"kind": "line", "to": [4.0, 2.0]},
                {"kind": "arc", "center": [3.0, 2.0], "sweep": quarter},
                {"kind": "line", "to": [0.0, 3.0]},
                {"kind": "arc", "center": [0.0, 2.0], "sweep": quarter},
                {"kind": "line", "to": [-1.0, 1.0]},
                {"kind": "arc", "center": [0.0, 1.0], "sweep": quarter},
            ],
        },
        {"kind": "rotate", "to": 0.0},
        {"kind": "line", "to": [0.0, -1.0], "heading": 0.0},
        {"kind": "line", "to": [0.0, 0.0], "heading": 0.0},
    ]


def lap_duration() -> float:
    """Duration of one lap (s) with the default limits."""
    from mecanum import trajectory

    lap = lap_moves()
    # the path ends at heading 2*pi; the rotation is then to 0 (one turn back)
    return trajectory.from_moves(lap).duration


def soak_scenario(hours: float, estimator: str) -> dict[str, Any]:
    """The soak's scenario dict (TOML schema) for ``estimator``."""
    from mecanum import compare

    duration = round(hours * 3600.0, 3)
    laps = math.ceil(duration / lap_duration()) + 1
    return {
        "name": f"soak_{estimator}",
        "timing": {"duration": duration},
        "trajectory": {"kind": "moves", "v_max": LAP_SPEED, "moves": lap_moves() * laps},
        "slip": {
            "kind": "random",
            "mean": [0.05] * 4,
            "sigma": [0.025] * 4,
            "time_constant": 10.0,
            "seed": 0,
        },
        "encoder": {"counts_per_rev": 4096},
        "vision": dict(compare.REALISTIC_VISION),
        "estimator": {"kind": estimator},
        "output": {"log_period": 0.01},
    }


# --------------------------------------------------------------------------- measuring


def rss_mb() -> tuple[float, float]:
    """(current RSS, peak RSS) of this process, MB."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            fields = dict(line.split(":", 1) for line in fh if ":" in line)
        return int(fields["VmRSS"].split()[0]) / 1024.0, int(fields["VmHWM"].split()[0]) / 1024.0
    except (OSError, KeyError, ValueError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        return peak, peak


class CountingEstimator:
    """A Python-level estimator wrapped to count (and time-check) every encoder sample and
    fix the simulator hands it."""

    def __init__(self, inner: object, n_enc: int, ts: float) -> None:
        self._inner = inner
        self._n_enc, self._ts = n_enc, ts
        self.encoder_calls = 0
        self.encoder_off_schedule = 0
        self.fix_calls = 0

    def encoder(self, t, angles, true_heading):
        self.encoder_calls += 1
        if t != (self.encoder_calls * self._n_enc) * self._ts:
            self.encoder_off_schedule += 1
        return self._inner.encoder(t, angles, true_heading)

    def fix(self, capture_time, pose):
        self.fix_calls += 1
        return self._inner.fix(capture_time, pose)

    @property
    def estimate(self):
        return self._inner.estimate

    @property
    def kappa(self):
        return self._inner.kappa

    @property
    def counters(self):
        return self._inner.counters


class HistoryCheck:
    """Checks, after each chunk, that a compiled estimator's history ring received exactly
    one row per encoder sample (see the module docstring)."""

    def __init__(self, ring, n_enc: int, ts: float) -> None:
        self.ring, self.n_enc, self.ts = ring, n_enc, ts
        self.h = ring.t.shape[0]
        self.prev_idx = int(ring.idx[0])
        self.prev_tick = 0
        self.samples = 0
        self.problems: list[str] = []

    def check(self) -> None:
        ring = self.ring
        n = int(ring.idx[1])
        slots = [(int(ring.idx[0]) - n + m) % self.h for m in range(n)]
        ticks = np.rint(ring.t[slots] / self.ts).astype(np.int64)
        newest = int(ticks[-1])
        if not np.array_equal(ring.t[slots], ticks * self.ts):
            self.problems.append(f"stamps off the tick grid near tick {newest}")
        if np.any(np.diff(ticks) != self.n_enc):
            self.problems.append(f"stamps not every {self.n_enc} ticks before tick {newest}")
        new = (newest - self.prev_tick) // self.n_enc
        if (int(ring.idx[0]) - self.prev_idx) % self.h != new % self.h:
            self.problems.append(f"{new} samples expected before tick {newest}, pushes differ")
        self.samples += new
        self.prev_idx, self.prev_tick = int(ring.idx[0]), newest


def soak_one(hours: float, estimator: str, window_s: float, progress=print) -> dict[str, Any]:
    """Run the soak for one estimator; the per-window figures, totals and schedule counts."""
    from mecanum import layout, sim
    from mecanum.estimation import registry
    from mecanum.scenario import from_dict

    sc = from_dict(soak_scenario(hours, estimator), f"soak_{estimator}.toml")
    p = sim.prepare(sc, keep_log=False)
    rec = p.record
    sched = rec.controller.schedule[0]
    ts, n_pos, n_enc = float(sched["servo_period"]), int(sched["n_pos"]), int(sched["n_enc"])
    n_ticks, n_log = p.n_ticks, p.n_log
    n_vis = round(sc.vision.period / ts)
    n_lat = round(sc.vision.latency / ts)
    counting = None
    if p.python_estimator is not None:
        counting = CountingEstimator(p.python_estimator, n_enc, ts)
        p.python_estimator = counting
    ring = getattr(rec.controller.estimator, "ring", None)
    history = HistoryCheck(ring, n_enc, ts) if ring is not None else None

    cols = {c: layout.LOG_COLUMNS.index(c) for c in layout.LOG_COLUMNS[:10]}
    n_win = max(1, math.ceil(p.duration / window_s - 1e-9))
    acc = np.zeros((n_win, 5))  # samples, tracking sq, tracking max, estimation sq, max
    rss = [math.nan] * n_win
    state = {"rows": 0, "off_grid": 0, "win_done": 0}
    t_wall = time.perf_counter()

    def sink(rows: np.ndarray) -> None:
        k0 = state["rows"]
        t = rows[:, cols["t"]]
        expect = (np.arange(k0, k0 + rows.shape[0], dtype=np.int64) * n_log) * ts
        state["off_grid"] += int(np.count_nonzero(t != expect))
        state["rows"] += rows.shape[0]
        trk = np.hypot(
            rows[:, cols["x_true"]] - rows[:, cols["x_ref"]],
            rows[:, cols["y_true"]] - rows[:, cols["y_ref"]],
        )
        est = np.hypot(
            rows[:, cols["x_est"]] - rows[:, cols["x_true"]],
            rows[:, cols["y_est"]] - rows[:, cols["y_true"]],
        )
        w = np.minimum((t // window_s).astype(np.int64), n_win - 1)
        for j in np.unique(w):
            m = w == j
            acc[j, 0] += np.count_nonzero(m)
            acc[j, 1] += float(np.sum(trk[m] ** 2))
            acc[j, 2] = max(acc[j, 2], float(np.max(trk[m])))
            acc[j, 3] += float(np.sum(est[m] ** 2))
            acc[j, 4] = max(acc[j, 4], float(np.max(est[m])))
        if history is not None:
            history.check()
        t_end = float(t[-1]) if t.size else 0.0
        done = n_win if t_end >= p.duration - 1e-9 else min(n_win, int(t_end // window_s))
        while state["win_done"] < done:
            j = state["win_done"]
            rss[j] = rss_mb()[0]
            progress(_window_line(estimator, j, window_s, p.duration, acc[j], rss[j]))
            state["win_done"] += 1

    sim.run_prepared(p, log_sink=sink)
    wall = time.perf_counter() - t_wall
    res = p.result()
    windows = [
        {
            "start_s": j * window_s,
            "end_s": min((j + 1) * window_s, p.duration),
            "samples": int(acc[j, 0]),
            "tracking_rms_m": math.sqrt(acc[j, 1] / acc[j, 0]) if acc[j, 0] else math.nan,
            "tracking_max_m": float(acc[j, 2]),
            "estimation_rms_m": math.sqrt(acc[j, 3] / acc[j, 0]) if acc[j, 0] else math.nan,
            "estimation_max_m": float(acc[j, 4]),
            "rss_mb": rss[j],
        }
        for j in range(n_win)
    ]
    n_samples = acc[:, 0].sum()
    whole = {
        "tracking_rms_m": math.sqrt(acc[:, 1].sum() / n_samples),
        "estimation_rms_m": math.sqrt(acc[:, 3].sum() / n_samples),
        "metrics_tracking_rms_m": res.metrics["tracking_position_rms_m"],
        "metrics_estimation_rms_m": res.metrics["estimation_position_rms_m"],
    }

    # ------------------------------------------------------------------ the schedule
    ss = rec.sensors.state[0]
    n_fix_expected = (n_ticks - n_lat) // n_vis
    fix_log = res.fixes
    arrived = int(fix_log[:, 1].sum()) if fix_log.size else 0
    capture_exact = bool(
        np.array_equal(fix_log[:, 0], (np.arange(1, fix_log.shape[0] + 1) * n_vis) * ts)
    )
    c = res.counters
    spec = registry.spec(estimator)
    decided = c.get("fixes_used", 0) + c.get("fixes_rejected", 0) + c.get("late_fixes", 0)
    schedule: dict[str, Any] = {
        "servo_ticks_expected": round(p.duration / ts),
        "servo_ticks": n_ticks,
        "control_ticks_logged": state["rows"],
        "control_ticks_logged_expected": n_ticks // n_log + 1,
        "log_rows_off_grid": state["off_grid"],
        "position_samples": int(rec.metrics[0]["samples"]),
        "position_samples_expected": n_ticks // n_pos + 1,
        "encoder_samples_expected": n_ticks // n_enc,
        "fixes_expected": n_fix_expected,
        "fixes_captured": int(ss["next_capture"]),
        "fixes_arrival_slots": int(ss["next_arrival"]),
        "fix_capture_times_exact": capture_exact,
        "fixes_arrived": arrived,
        "fixes_arrived_planned": int(np.count_nonzero(rec.sensors.plan.ok)),
        "fixes_decided": int(decided) if spec.uses_fixes else None,
    }
    problems = []
    if counting is not None:
        schedule["encoder_samples"] = counting.encoder_calls
        schedule["encoder_off_schedule"] = counting.encoder_off_schedule
        schedule["fixes_delivered"] = counting.fix_calls
        if counting.encoder_off_schedule:
            problems.append(f"{counting.encoder_off_schedule} encoder samples off schedule")
        if counting.fix_calls != arrived:
            problems.append(f"fixes delivered {counting.fix_calls} != arrived {arrived}")
    elif history is not None:
        schedule["encoder_samples"] = history.samples
        schedule["encoder_history_problems"] = history.problems
        problems += history.problems
    else:
        schedule["encoder_samples"] = None  # the estimator reads no encoder (oracle)
    pairs = [
        ("servo_ticks", "servo_ticks_expected"),
        ("control_ticks_logged", "control_ticks_logged_expected"),
        ("position_samples", "position_samples_expected"),
        ("fixes_captured", "fixes_expected"),
        ("fixes_arrival_slots", "fixes_expected"),
        ("fixes_arrived", "fixes_arrived_planned"),
    ]
    if schedule["encoder_samples"] is not None:
        pairs.append(("encoder_samples", "encoder_samples_expected"))
    for got, want in pairs:
        if schedule[got] != schedule[want]:
            problems.append(f"{got} {schedule[got]} != {want} {schedule[want]}")
    if state["off_grid"]:
        problems.append(f"{state['off_grid']} log rows off the k·T_p grid")
    if not capture_exact:
        problems.append("fix capture times not exactly k·T_v")
    if spec.uses_fixes and decided != arrived:
        problems.append(f"fixes used+rejected+late {decided} != arrived {arrived}")
    rel = abs(whole["tracking_rms_m"] / whole["metrics_tracking_rms_m"] - 1.0)
    if not rel < 1e-9:
        problems.append(f"windowed tracking RMS differs from the metrics by {rel:.1e}")
    schedule["exact"] = not problems
    schedule["problems"] = problems
    rss_now, rss_peak = rss_mb()
    return {
        "estimator": estimator,
        "duration_s": p.duration,
        "window_s": window_s,
        "wall_s": wall,
        "windows": windows,
        "whole": whole,
        "schedule": schedule,
        "counters": c,
        "kappa": [float(k) for k in res.kappa],
        "rss_end_mb": rss_now,
        "rss_peak_mb": rss_peak,
    }


def _window_line(est: str, j: int, w: float, duration: float, a, rss: float) -> str:
    n = max(a[0], 1.0)
    return (
        f"  {est:<22} {j * w / 60:6.1f}-{min((j + 1) * w, duration) / 60:5.1f} min  "
        f"tracking RMS {1e3 * math.sqrt(a[1] / n):8.1f} mm  max {1e3 * a[2]:8.1f} mm  "
        f"estimation RMS {1e3 * math.sqrt(a[3] / n):8.1f} mm  max {1e3 * a[4]:8.1f} mm  "
        f"RSS {rss:6.1f} MB"
    )


def ratio(r: dict[str, Any], key: str) -> float:
    """Last window's RMS over the first's (``key``: tracking_rms_m / estimation_rms_m)."""
    w = r["windows"]
    return w[-1][key] / w[0][key] if w[0][key] > 0.0 else math.nan


def summary(results: Sequence[dict[str, Any]]) -> list[str]:
    """The closing table and the issue-11 ratios."""
    lines = [
        "",
        f"{'estimator':<22} {'track RMS first':>15} {'last':>8} {'last/first':>10}  "
        f"{'est RMS first':>13} {'last':>8} {'last/first':>10}  {'whole trk':>9}  "
        f"{'RSS end':>8}  {'wall':>7}  schedule",
    ]
    for r in results:
        w0, w1 = r["windows"][0], r["windows"][-1]
        s = r["schedule"]
        exact = "exact" if s["exact"] else "MISMATCH: " + "; ".join(s["problems"])
        enc = s["encoder_samples"]
        lines.append(
            f"{r['estimator']:<22} {1e3 * w0['tracking_rms_m']:12.1f} mm "
            f"{1e3 * w1['tracking_rms_m']:8.1f} "
            f"{ratio(r, 'tracking_rms_m'):9.2f}x  {1e3 * w0['estimation_rms_m']:10.1f} mm "
            f"{1e3 * w1['estimation_rms_m']:8.1f} {ratio(r, 'estimation_rms_m'):9.2f}x  "
            f"{1e3 * r['whole']['tracking_rms_m']:6.1f} mm  {r['rss_end_mb']:5.0f} MB  "
            f"{r['wall_s']:6.1f}s  {exact} (ticks {s['servo_ticks']}, position "
            f"{s['position_samples']}, encoder {'-' if enc is None else enc}, fixes "
            f"{s['fixes_captured']} captured / {s['fixes_arrived']} arrived)"
        )
    by = {r["estimator"]: r for r in results}
    if "both" in by and "kalman" in by:
        b, k = by["both"], by["kalman"]
        lines.append(
            "both/kalman tracking RMS: whole run "
            f"{b['whole']['tracking_rms_m'] / k['whole']['tracking_rms_m']:.2f}x, last window "
            f"{b['windows'][-1]['tracking_rms_m'] / k['windows'][-1]['tracking_rms_m']:.2f}x "
            "(issue 11 target: <= 2x)"
        )
    over = [r["estimator"] for r in results if not ratio(r, "tracking_rms_m") <= 1.5]
    lines.append(
        "last/first window tracking RMS above 1.5x (issue 11 target): "
        + (", ".join(over) if over else "none")
    )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    from mecanum.estimation import registry

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours (1)")
    ap.add_argument("--window", type=float, default=600.0, help="window length, s (600)")
    ap.add_argument("--estimators", help="comma-separated (default: those of mecanum compare)")
    ap.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = ap.parse_args(argv)
    if not (args.hours > 0.0 and math.isfinite(args.hours)):
        ap.error(f"--hours: expected a positive number, got {args.hours}")
    if not (args.window > 0.0 and math.isfinite(args.window)):
        ap.error(f"--window: expected a positive number of seconds, got {args.window}")
    names = (
        [e.strip() for e in args.estimators.split(",")]
        if args.estimators
        else list(registry.names(compared=True))
    )
    for n in names:
        registry.spec(n, "--estimators")
    skipped = [n for n in names if not registry.available(registry.spec(n))]
    for n in skipped:
        print(f"soak: skipping {n}: {registry.install_hint(registry.spec(n))}", flush=True)
    progress = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    progress(
        f"soak: {args.hours:g} h of laps ({lap_duration():.1f} s each), random slip, "
        f"realistic fixes, 4096 counts/rev; windows of {args.window:g} s"
    )
    results = []
    for n in names:
        if n in skipped:
            continue
        results.append(soak_one(args.hours, n, args.window, progress=progress))
        s = results[-1]["schedule"]
        progress(
            f"  {n}: schedule {'exact' if s['exact'] else 'MISMATCH ' + '; '.join(s['problems'])}"
            f", {results[-1]['wall_s']:.1f} s wall"
        )
    for line in summary(results):
        progress(line)
    if args.json:
        print(json.dumps({"results": results, "skipped": skipped}, default=float))
    return 0 if all(r["schedule"]["exact"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
