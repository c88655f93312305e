"""The multi-rate closed loop: plant, encoders, vision, controller (one compiled core).

Everything is scheduled on integer servo ticks i (t = i·T_s): the position loop every
``n_pos`` ticks, encoders every ``n_enc``, fix k captured at tick k·n_vis and arriving
``n_lat`` ticks later, the log every ``n_log`` ticks. Nothing accumulates floating-point time.

Metrics (design reference section 9) are accumulated inside the loop, so a run with logging
off needs memory independent of its duration: tracking error (true - reference) and
estimation error (estimate - true) at every position-loop sample, headings wrapped; the
estimate jump (|Δp_hat - Δp_true| between consecutive servo samples) at every servo tick.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _checks
from ._jit import njit
from .control.controller import (
    EST_ENCODER,
    EST_EXTERNAL,
    EST_KALMAN,
    EST_ORACLE,
    ControllerConfig,
    ControllerState,
    controller_tick,
    make_controller,
    make_estimators,
)
from .control.servo import ServoGains
from .errors import MecanumError
from .estimation.kalman import KalmanConfig, KalmanState
from .estimation.rectification import RectifierConfig, RectifierState
from .geometry import wrap_angle
from .plant import PlantArrays, plant_arrays, plant_step
from .scenario import Scenario
from .sensors import plan_fixes, quantise
from .slip import slip_at

LOG_COLUMNS = [
    "t",
    "x_ref",
    "y_ref",
    "theta_ref",
    "x_true",
    "y_true",
    "theta_true",
    "x_est",
    "y_est",
    "theta_est",
] + [
    f"{name}{i}{suffix}"
    for i in range(1, 5)
    for name, suffix in (("w", ""), ("w", "_ref"), ("tau", ""), ("slip", ""), ("kappa", ""))
]
"""Columns of log.csv: SI units, world frame; w = wheel rate rad/s, tau N·m."""

# metric accumulator layout
M_TRK_POS_SQ, M_TRK_POS_MAX, M_TRK_POS_FINAL = 0, 1, 2
M_TRK_TH_SQ, M_TRK_TH_FINAL = 3, 4
M_EST_POS_SQ, M_EST_POS_MAX, M_EST_POS_FINAL = 5, 6, 7
M_EST_TH_SQ, M_EST_TH_FINAL = 8, 9
M_COUNT, M_JUMP_MAX, M_TRK_TH_MAX = 10, 11, 12
N_METRICS = 13


@njit
def _metrics_sample(acc, r, ir, pose, est):
    ex = pose[0] - r[ir, 0]
    ey = pose[1] - r[ir, 1]
    e = math.sqrt(ex * ex + ey * ey)
    eth = wrap_angle(pose[2] - r[ir, 2])
    acc[M_TRK_POS_SQ] += e * e
    acc[M_TRK_POS_MAX] = max(acc[M_TRK_POS_MAX], e)
    acc[M_TRK_POS_FINAL] = e
    acc[M_TRK_TH_SQ] += eth * eth
    acc[M_TRK_TH_MAX] = max(acc[M_TRK_TH_MAX], abs(eth))
    acc[M_TRK_TH_FINAL] = eth
    dx = est[0] - pose[0]
    dy = est[1] - pose[1]
    d = math.sqrt(dx * dx + dy * dy)
    dth = wrap_angle(est[2] - pose[2])
    acc[M_EST_POS_SQ] += d * d
    acc[M_EST_POS_MAX] = max(acc[M_EST_POS_MAX], d)
    acc[M_EST_POS_FINAL] = d
    acc[M_EST_TH_SQ] += dth * dth
    acc[M_EST_TH_FINAL] = dth
    acc[M_COUNT] += 1.0


class SlipArrays(NamedTuple):
    """A SlipProfile as arrays (see mecanum.slip.slip_at)."""

    times: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray


class SensorPlan(NamedTuple):
    """Encoder settings and the planned fixes: capture/arrival ticks, arrival flag, error."""

    counts_per_rev: int
    enc_noise: float
    fix_capture: np.ndarray
    fix_arrive: np.ndarray
    fix_ok: np.ndarray
    fix_offset: np.ndarray


class LoopState(NamedTuple):
    """What the loop carries from tick to tick, and the latest sensor readings."""

    idx: np.ndarray  # int64 [next capture, next arrival, next log row, first row of the chunk]
    theta_meas: np.ndarray  # (4,) encoder reading, rad
    rate: np.ndarray  # (4,) wheel rates, rad/s
    slip: np.ndarray  # (4,) slip over the coming step
    fix: np.ndarray  # (5,) [has fix (0/1), capture time s, x, y, theta] arrived this tick
    pending: np.ndarray  # (3,) captured fix waiting for its arrival
    prev: np.ndarray  # (6,) previous estimate and true pose (jump metric)


class Outputs(NamedTuple):
    """Log rows, metric accumulator, and per planned fix [capture time s, arrived (0/1)]."""

    log: np.ndarray
    acc: np.ndarray
    fix_log: np.ndarray


@njit
def sense(i, cc, ls, plant, plan, out):
    """Sensors at tick i: encoders, the drives' rates, fix capture and arrival."""
    quantise(plant.q, plan.counts_per_rev, ls.theta_meas)
    if plan.enc_noise > 0.0:
        for c in range(4):
            ls.theta_meas[c] += plan.enc_noise * np.random.normal()  # noqa: NPY002
    for c in range(4):
        ls.rate[c] = plant.q[4 + c]
    n_fix = plan.fix_capture.shape[0]
    while ls.idx[0] < n_fix and plan.fix_capture[ls.idx[0]] == i:
        for j in range(3):
            ls.pending[j] = plant.pose[j] + plan.fix_offset[ls.idx[0], j]
        ls.idx[0] += 1
    ls.fix[0] = 0.0
    while ls.idx[1] < n_fix and plan.fix_arrive[ls.idx[1]] == i:
        k = ls.idx[1]
        out.fix_log[k, 0] = plan.fix_capture[k] * cc.servo_period
        if plan.fix_ok[k]:
            out.fix_log[k, 1] = 1.0
            ls.fix[0] = 1.0
            ls.fix[1] = plan.fix_capture[k] * cc.servo_period
            for j in range(3):
                ls.fix[2 + j] = ls.pending[j]
        ls.idx[1] += 1


@njit
def act(
    i,
    n_ticks,
    n_log,
    cc,
    cs,
    rcfg,
    rst,
    kcfg,
    kst,
    ls,
    plant,
    slip,
    ref_r,
    ref_rdot,
    ip0,
    outside_pose,
    out,
):
    """Controller, scoring, logging and the plant step of tick i.

    ref_r, ref_rdot hold the reference from position sample ip0 on; out.log the log rows from
    row ls.idx[3] on (the chunk being run)."""
    ip = i // cc.n_pos - ip0
    controller_tick(
        cc,
        cs,
        rcfg,
        rst,
        kcfg,
        kst,
        i,
        ls.theta_meas,
        ls.rate,
        ls.fix,
        ref_r,
        ref_rdot,
        ip,
        outside_pose,
    )
    pose = plant.pose
    acc = out.acc
    if i > 0:
        jx = (cs.est[0] - ls.prev[0]) - (pose[0] - ls.prev[3])
        jy = (cs.est[1] - ls.prev[1]) - (pose[1] - ls.prev[4])
        acc[M_JUMP_MAX] = max(acc[M_JUMP_MAX], math.sqrt(jx * jx + jy * jy))
    for j in range(3):
        ls.prev[j] = cs.est[j]
        ls.prev[3 + j] = pose[j]
    t = i * cc.servo_period
    slip_at(slip.times, slip.values, slip.amplitude, slip.period, slip.phase, t, ls.slip)
    if i % cc.n_pos == 0:
        _metrics_sample(acc, ref_r, ip, pose, cs.est)
    row = ls.idx[2] - ls.idx[3]
    if n_log > 0 and i % n_log == 0 and row < out.log.shape[0]:
        log = out.log
        log[row, 0] = t
        if kst is None:
            kappa, k0 = rst.kappa, 0
        else:
            kappa, k0 = kst.x, 3
        for j in range(3):
            log[row, 1 + j] = ref_r[ip, j]
            log[row, 4 + j] = pose[j]
            log[row, 7 + j] = cs.est[j]
        for c in range(4):
            b = 10 + 5 * c
            log[row, b] = plant.q[4 + c]
            log[row, b + 1] = cs.wheel_ref[c]
            log[row, b + 2] = cs.tau[c]
            log[row, b + 3] = ls.slip[c]
            log[row, b + 4] = kappa[k0 + c]
        ls.idx[2] += 1
    if i < n_ticks:
        plant_step(plant.ad, plant.bd, plant.jp_r, plant.q, pose, cs.tau, ls.slip)


@njit(inline=False, nogil=True, nrt=False)
def run_loop(
    i0,
    i1,
    n_ticks,
    n_log,
    enc_seed,
    cc,
    cs,
    rcfg,
    rst,
    kcfg,
    kst,
    ls,
    plant,
    slip,
    plan,
    ref_r,
    ref_rdot,
    ip0,
    out,
):
    """The closed loop over ticks i0..i1-1 of 0..n_ticks (the last only senses, logs and
    scores). Runs in chunks: all state lives in the arrays, so consecutive calls continue
    the run; ref_r/ref_rdot start at position sample ip0, out.log at log row ls.idx[3]."""
    if i0 == 0 and plan.enc_noise > 0.0:
        np.random.seed(enc_seed)  # noqa: NPY002 (numba's in-kernel generator, seeded)
    for i in range(i0, i1):
        sense(i, cc, ls, plant, plan, out)
        act(
            i,
            n_ticks,
            n_log,
            cc,
            cs,
            rcfg,
            rst,
            kcfg,
            kst,
            ls,
            plant,
            slip,
            ref_r,
            ref_rdot,
            ip0,
            plant.pose,
            out,
        )


@dataclass(frozen=True)
class SimResult:
    """What one run produced.

    ``log`` (N, len(LOG_COLUMNS)) sampled every log period (empty when logging is off);
    ``metrics`` the figures of merit (design reference section 9); ``fixes`` (F, 2):
    capture time s and arrived (0/1; whether the estimator used it is in ``counters``);
    ``kappa`` the final effective-radius factors;
    ``counters`` of the rectifier; ``gains`` the servo design used.
    """

    scenario: Scenario
    log: np.ndarray
    metrics: dict[str, float]
    fixes: np.ndarray
    kappa: np.ndarray
    counters: dict[str, int]
    gains: ServoGains
    final_pose: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """One log column by its name (see LOG_COLUMNS)."""
        return self.log[:, LOG_COLUMNS.index(name)]


def _ticks(name: str, period_s: float, servo_s: float) -> int:
    return _checks.multiple_of(name, period_s, servo_s, "timing.servo_period")


@dataclass
class Prepared:
    """Everything one run needs, as arrays the compiled loop takes (see :func:`prepare`)."""

    scenario: Scenario
    n_ticks: int
    n_log: int
    duration: float
    cc: ControllerConfig
    cs: ControllerState
    gains: ServoGains
    rcfg: RectifierConfig
    rst: RectifierState
    kcfg: KalmanConfig | None
    kst: KalmanState | None
    ls: LoopState
    plant: PlantArrays
    slip: SlipArrays
    plan: SensorPlan
    out: Outputs

    @property
    def state_args(self) -> tuple:
        """(cc, cs, rcfg, rst, kcfg, kst, ls, plant, slip): the state the kernels take."""
        return (
            self.cc,
            self.cs,
            self.rcfg,
            self.rst,
            self.kcfg,
            self.kst,
            self.ls,
            self.plant,
            self.slip,
        )

    def reference(self, ip0: int, ip1: int) -> tuple[np.ndarray, np.ndarray]:
        """r and r_dot (each (ip1 - ip0, 3)) at position samples ip0..ip1-1."""
        t = np.arange(ip0, ip1) * self.scenario.timing.position_period
        r, rd = self.scenario.trajectory.sample(t)
        return np.ascontiguousarray(r, dtype=float), np.ascontiguousarray(rd, dtype=float)

    def result(self) -> SimResult:
        """The SimResult of the (finished) run."""
        kal = self.kst is not None
        counters = {
            "fixes_used": int(self.kst.counters[0] if kal else self.rst.counters[0]),
            "fixes_rejected": int(self.kst.counters[1]) if kal else 0,
            "kappa_updates": int(self.kst.counters[0] if kal else self.rst.counters[1]),
            "skid_skips": int(self.kst.counters[3] if kal else self.rst.counters[2]),
            "short_skips": 0 if kal else int(self.rst.counters[3]),
            "late_fixes": int(self.kst.counters[2] if kal else self.rst.counters[4]),
        }
        return SimResult(
            scenario=self.scenario,
            log=self.out.log,
            metrics=metrics_from(self.out.acc, self.duration, self.n_ticks),
            fixes=self.out.fix_log,
            kappa=(self.kst.x[3:] if kal else self.rst.kappa).copy(),
            counters=counters,
            gains=self.gains,
            final_pose=self.plant.pose.copy(),
        )


ESTIMATOR_KINDS = {
    "oracle": EST_ORACLE,
    "odometry": EST_ENCODER,
    "rectified": EST_ENCODER,
    "symptomatic": EST_ENCODER,
    "preventive-paper": EST_ENCODER,
    "preventive-per-wheel": EST_ENCODER,
    "both": EST_ENCODER,
    "kalman": EST_KALMAN,
    "wpilib": EST_EXTERNAL,
}


def prepare(scenario: Scenario, keep_log: bool = True) -> Prepared:
    """Validate the scenario's timing and build every array of the run.

    ``keep_log=False``: no in-memory log (the rows go to a sink, see :func:`run_prepared`).
    """
    sc = scenario
    timing = sc.timing
    ts = timing.servo_period
    n_ticks = math.ceil(sc.duration / ts - 1e-9)  # whole servo ticks covering the duration
    duration = n_ticks * ts
    n_pos = timing.position_ticks
    n_log = 0
    if sc.log_period > 0.0:
        n_log = _ticks("output.log_period", sc.log_period, ts)
        if n_log % n_pos:
            raise MecanumError(
                "output.log_period: expected a multiple of timing.position_period "
                f"({timing.position_period} s), got {sc.log_period} s"
            )
    est_kind = ESTIMATOR_KINDS[sc.estimator]
    cc, cs, gains = make_controller(sc.vehicle, timing, sc.servo, sc.position, est_kind)
    vis = sc.vision
    n_vis = _ticks("vision.period", vis.period, ts)
    n_lat = 0 if vis.latency == 0.0 else _ticks("vision.latency", vis.latency, ts)
    rcfg, rst, kcfg, kst = make_estimators(
        est_kind,
        sc.vehicle,
        timing,
        sc.effective_rectification(),
        sc.kalman,
        vis.latency + 0.5,
    )
    fixes = plan_fixes(vis, duration)
    fix_capture = np.arange(1, fixes.capture_times.shape[0] + 1, dtype=np.int64) * n_vis
    fix_arrive = fix_capture + n_lat
    keep = fix_arrive <= n_ticks
    plan = SensorPlan(
        counts_per_rev=int(sc.encoder.counts_per_rev),
        enc_noise=float(sc.encoder.noise_rad),
        fix_capture=fix_capture[keep],
        fix_arrive=fix_arrive[keep],
        fix_ok=fixes.arrives[keep].copy(),
        fix_offset=np.ascontiguousarray(fixes.offset[keep]),
    )
    plant = plant_arrays(sc.vehicle, ts)
    sp = sc.slip
    n_rows = (n_ticks // n_log + 1) if n_log else 0
    if not keep_log:
        n_rows = 0
    out = Outputs(
        np.zeros((n_rows, len(LOG_COLUMNS))),
        np.zeros(N_METRICS),
        np.zeros((plan.fix_capture.shape[0], 2)),
    )
    ls = LoopState(
        np.zeros(4, dtype=np.int64),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(5),
        np.zeros(3),
        np.zeros(6),
    )
    return Prepared(
        scenario=sc,
        n_ticks=n_ticks,
        n_log=n_log,
        duration=duration,
        cc=cc,
        cs=cs,
        gains=gains,
        rcfg=rcfg,
        rst=rst,
        kcfg=kcfg,
        kst=kst,
        ls=ls,
        plant=plant,
        slip=SlipArrays(sp.times, sp.values, sp.amplitude, sp.period, sp.phase),
        plan=plan,
        out=out,
    )


def simulate(scenario: Scenario, log_sink: Callable[[np.ndarray], None] | None = None) -> SimResult:
    """Run one scenario through the compiled closed loop.

    With ``log_sink``, log rows are handed over chunk by chunk instead of kept (the result's
    log is then empty): constant memory for runs of any length.
    """
    if scenario.estimator == "wpilib":
        from .estimation.wpilib import simulate_wpilib

        return simulate_wpilib(scenario)
    p = prepare(scenario, keep_log=log_sink is None)
    run_prepared(p, log_sink)
    return p.result()


CHUNK_S = 60.0
"""Simulated seconds per chunk of the loop: the reference is sampled a chunk at a time, so a
run's memory does not grow with its duration (except for the log it keeps)."""


def run_prepared(p: Prepared, log_sink: Callable[[np.ndarray], None] | None = None) -> None:
    """Run a prepared scenario's loop in place, chunk by chunk (the loop releases the GIL:
    threads run scenarios in parallel).

    ``log_sink(rows)`` receives each chunk's log rows (k, len(LOG_COLUMNS)) as they are
    produced (then prepare with ``keep_log=False``); otherwise they fill ``p.out.log``.
    """
    n_pos = p.cc.n_pos
    chunk = n_pos * max(1, round(CHUNK_S / p.scenario.timing.position_period))
    out = p.out
    i0 = 0
    while i0 <= p.n_ticks:
        i1 = min(i0 + chunk, p.n_ticks + 1)
        ip0, ip1 = i0 // n_pos, (i1 - 1) // n_pos + 1
        ref_r, ref_rdot = p.reference(ip0, ip1)
        row0 = int(p.ls.idx[2])
        p.ls.idx[3] = row0
        if p.n_log and log_sink is not None:
            rows = (i1 - 1) // p.n_log - (i0 - 1) // p.n_log  # multiples of n_log in [i0, i1)
            buf = Outputs(np.zeros((rows, len(LOG_COLUMNS))), out.acc, out.fix_log)
        else:
            buf = Outputs(out.log[row0:], out.acc, out.fix_log)
        run_loop(
            i0,
            i1,
            p.n_ticks,
            p.n_log,
            p.scenario.encoder.seed,
            *p.state_args,
            p.plan,
            ref_r,
            ref_rdot,
            ip0,
            buf,
        )
        if p.n_log and log_sink is not None:
            log_sink(buf.log)
        i0 = i1


def metrics_from(acc: np.ndarray, duration: float, n_ticks: int) -> dict[str, float]:
    """The metrics.json dictionary from the loop's accumulator."""
    n = max(acc[M_COUNT], 1.0)
    return {
        "tracking_position_rms_m": float(math.sqrt(acc[M_TRK_POS_SQ] / n)),
        "tracking_position_max_m": float(acc[M_TRK_POS_MAX]),
        "tracking_position_final_m": float(acc[M_TRK_POS_FINAL]),
        "tracking_heading_rms_rad": float(math.sqrt(acc[M_TRK_TH_SQ] / n)),
        "tracking_heading_max_rad": float(acc[M_TRK_TH_MAX]),
        "tracking_heading_final_rad": float(acc[M_TRK_TH_FINAL]),
        "estimation_position_rms_m": float(math.sqrt(acc[M_EST_POS_SQ] / n)),
        "estimation_position_max_m": float(acc[M_EST_POS_MAX]),
        "estimation_position_final_m": float(acc[M_EST_POS_FINAL]),
        "estimation_heading_rms_rad": float(math.sqrt(acc[M_EST_TH_SQ] / n)),
        "estimation_heading_final_rad": float(acc[M_EST_TH_FINAL]),
        "max_estimate_jump_m": float(acc[M_JUMP_MAX]),
        "duration_s": float(duration),
        "servo_steps": int(n_ticks),
    }
