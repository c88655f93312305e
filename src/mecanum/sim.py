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

import importlib
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import _checks, calibration
from ._jit import njit, overload
from .calibration import Calibration
from .control.controller import ControllerRecord, controller_tick, make_controller
from .control.servo import ServoGains
from .errors import MecanumError, SimulationDiverged
from .estimation import registry
from .estimation.doubt import Doubt
from .estimation.family import Given, estimator_kappa, estimator_truth, make_estimator
from .estimation.rectification import Rectifier
from .faults import (
    FaultRecord,
    drive_torques,
    encoder_counts,
    hold_stuck,
    make_faults,
    read_encoders,
    read_rates,
)
from .geometry import wrap_angle
from .layout import (
    FIX_SIZE,
    LOG_COLUMNS,
    LOG_WIDTH,
    METRICS_DTYPE,
    WHEEL_STRIDE,
    Fix,
    Log,
    Wheel,
    new_record,
    record_dict,
    record_dtype,
)
from .output import (
    FIX_NAMES,
    FIXES_NAME,
    FIXES_UNITS_NAME,
    LOG_NAME,
    LOG_UNITS_NAME,
    METRICS_NAME,
    RUN_FILES,
    VERDICTS,
    building,
    check_finite_metrics,
    check_finite_rows,
    fixes_csv,
    fixes_units_csv,
    log_units_csv,
    metrics_json,
    write_text,
)
from .params import kalman_for_vision
from .plant import PlantRecord, make_plant, mirror_plant, plant_slip, plant_step
from .scenario import Scenario
from .sensors import plan_fixes
from .slip import SlipTable

__all__ = ["LOG_COLUMNS", "Prepared", "SimResult", "prepare", "run_prepared", "simulate"]

SENSOR_STATE_DTYPE = record_dtype(
    [
        ("next_capture", np.int64),  # index of the next planned fix to capture
        ("next_arrival", np.int64),  # index of the next planned fix to arrive
        ("theta_meas", np.float64, (4,)),  # encoder reading, rad
        ("rate", np.float64, (4,)),  # the drives' wheel rates, rad/s
        ("fix", np.float64, (FIX_SIZE,)),  # the Fix record of this tick
        ("arrived", np.int64),  # index of the planned fix in ``fix`` (when it arrived)
    ]
)
"""State of the simulated sensors."""


class FixRecord(IntEnum):
    """Columns of ``Sensors.fix_record`` (F, FIX_RECORD_WIDTH), one row per planned fix:
    the true pose at its capture (m, m, rad), then, once it arrived, the estimator's
    counters after it (fixes_used, fixes_rejected, reanchors, late_fixes, future_fixes,
    rollbacks)
    and its run of consecutive rejections after it (-1: an estimator without the doubt
    test). A fix's verdict is the difference to the previous arrived fix (:func:`fix_table`):
    counters change only when a fix is handed over."""

    X_TRUE = 0
    Y_TRUE = 1
    THETA_TRUE = 2
    USED = 3
    REJECTED = 4
    REANCHORS = 5
    LATE = 6
    FUTURE = 7
    REJECTION_RUN = 8
    ROLLBACKS = 9


FIX_RECORD_WIDTH = len(FixRecord)

_FIX_COUNTERS = {
    FixRecord.USED: "fixes_used",
    FixRecord.REJECTED: "fixes_rejected",
    FixRecord.REANCHORS: "reanchors",
    FixRecord.LATE: "late_fixes",
    FixRecord.FUTURE: "future_fixes",
    FixRecord.ROLLBACKS: "rollbacks",
}
"""The counters a fix's verdict is read from (:class:`FixRecord` column: counter name)."""

LOG_STATE_DTYPE = record_dtype(
    [
        ("next_row", np.int64),  # log row of the next sample (whole run)
        ("first_row", np.int64),  # log row held by rows[0] (the chunk being run)
    ]
)


class FixPlan(NamedTuple):
    """The planned fixes: capture and arrival ticks (int64), arrives (bool: not dropped),
    offset (F, 3) additive error (x m, y m, theta rad), the capture time each is stamped
    with (s), ``order`` (int64) the fixes by arrival (at most one a tick), and ``captured``
    (F, 3) the measured poses, filled at capture."""

    capture: np.ndarray
    arrive: np.ndarray
    ok: np.ndarray
    offset: np.ndarray
    stamp: np.ndarray
    order: np.ndarray
    captured: np.ndarray


class Sensors(NamedTuple):
    """Encoders and vision: ``noise`` (n, 4) rad holds the encoder noise of this chunk's
    encoder samples from number ``noise_first`` on (empty: no noise); ``fix_log`` (F, 2)
    [capture time s, arrived (0/1)] per planned fix; ``fix_record`` (F,
    :data:`FIX_RECORD_WIDTH`) what became of each (:class:`FixRecord`). (Quantisation:
    ``faults``.)"""

    plan: FixPlan
    noise: np.ndarray
    noise_first: int
    state: np.ndarray
    fix_log: np.ndarray
    fix_record: np.ndarray


class Reference(NamedTuple):
    """r and r_dot (N, 3) at position samples ``first``.. (this chunk's), world frame."""

    r: np.ndarray
    r_dot: np.ndarray
    first: int


class LogBuffer(NamedTuple):
    """Log rows (R, LOG_WIDTH) of this chunk, one every ``period`` ticks (0: off)."""

    rows: np.ndarray
    period: int
    state: np.ndarray


class SimRecord(NamedTuple):
    """Everything the compiled loop carries, block by block."""

    n_ticks: int
    plant: PlantRecord
    slip: SlipTable
    sensors: Sensors
    controller: ControllerRecord
    faults: FaultRecord
    reference: Reference
    metrics: np.ndarray
    log: LogBuffer


@njit
def _pose_error(a, b):
    """(|a - b| of the positions m, a - b of the headings wrapped rad), world poses (3,)."""
    dx = a[0] - b[0]
    dy = a[1] - b[1]
    return math.sqrt(dx * dx + dy * dy), wrap_angle(a[2] - b[2])


@njit
def _metrics_sample(m, r, pose, est):
    e, eth = _pose_error(pose, r)
    m.tracking_pos_sq += e * e
    m.tracking_pos_max = max(m.tracking_pos_max, e)
    m.tracking_pos_final = e
    m.tracking_heading_sq += eth * eth
    m.tracking_heading_max = max(m.tracking_heading_max, abs(eth))
    m.tracking_heading_final = eth
    d, dth = _pose_error(est, pose)
    m.estimation_pos_sq += d * d
    m.estimation_pos_max = max(m.estimation_pos_max, d)
    m.estimation_pos_final = d
    m.estimation_heading_sq += dth * dth
    m.estimation_heading_final = dth
    m.samples += 1.0
    if m.fix_seen:
        m.after_fix_pos_sq += e * e
        m.after_fix_samples += 1.0


def _correction(est):
    """The symptomatic correction c (3,) of a rectifier record as three floats (0 for the
    other families)."""
    if isinstance(est, Rectifier):
        c = est.state[0].corr
        return c[0], c[1], c[2]
    return 0.0, 0.0, 0.0


@overload(_correction)
def _ov_correction(est):
    if getattr(est, "instance_class", None) is Rectifier:

        def corr(est):
            c = est.state[0].corr
            return c[0], c[1], c[2]

        return corr
    return lambda est: (0.0, 0.0, 0.0)


def _rejection_run(est):
    """Consecutive rejected fixes of the estimator's doubt test (-1.0: it has none)."""
    if isinstance(est, Given):
        return -1.0
    return est.state[0].doubt[Doubt.REJECTED]


@overload(_rejection_run)
def _ov_rejection_run(est):
    if getattr(est, "instance_class", None) is Given:
        return lambda est: -1.0
    return lambda est: est.state[0].doubt[Doubt.REJECTED]


@njit
def _record_fix(rec, k, cnt, run):
    """The counters ``cnt`` (a COUNTERS_DTYPE element) and the rejection run after fix k
    into row k of ``rec`` (:class:`FixRecord`)."""
    rec[k, FixRecord.USED] = cnt.fixes_used
    rec[k, FixRecord.REJECTED] = cnt.fixes_rejected
    rec[k, FixRecord.REANCHORS] = cnt.reanchors
    rec[k, FixRecord.LATE] = cnt.late_fixes
    rec[k, FixRecord.FUTURE] = cnt.future_fixes
    rec[k, FixRecord.ROLLBACKS] = cnt.rollbacks
    rec[k, FixRecord.REJECTION_RUN] = run


@njit
def sense(i, sim):
    """Sensors at tick i: encoders (with their faults), the drives' rates, fix capture and
    arrival."""
    sen = sim.sensors
    ss = sen.state[0]
    q = sim.plant.state[0].q
    theta = ss.theta_meas
    read_encoders(sim.faults, i, q, theta)
    n_enc = sim.controller.schedule[0].n_enc
    if sen.noise.shape[0] > 0 and i > 0 and i % n_enc == 0:
        e = i // n_enc - sen.noise_first
        for c in range(4):
            theta[c] += sen.noise[e, c]
    hold_stuck(sim.faults, i, theta)
    read_rates(sim.faults, i, q, ss.rate)
    plan = sen.plan
    n_fix = plan.capture.shape[0]
    pose = sim.plant.state[0].pose
    while ss.next_capture < n_fix and plan.capture[ss.next_capture] == i:
        k = ss.next_capture
        for j in range(3):
            plan.captured[k, j] = pose[j] + plan.offset[k, j]
            sen.fix_record[k, FixRecord.X_TRUE + j] = pose[j]
        ss.next_capture += 1
    fix = ss.fix
    fix[Fix.ARRIVED] = 0.0
    ts = sim.controller.schedule[0].servo_period
    while ss.next_arrival < n_fix and plan.arrive[plan.order[ss.next_arrival]] == i:
        k = plan.order[ss.next_arrival]
        sen.fix_log[k, 0] = plan.capture[k] * ts
        if plan.ok[k]:
            sen.fix_log[k, 1] = 1.0
            ss.arrived = k
            fix[Fix.ARRIVED] = 1.0
            fix[Fix.T] = plan.stamp[k]
            fix[Fix.X] = plan.captured[k, 0]
            fix[Fix.Y] = plan.captured[k, 1]
            fix[Fix.THETA] = plan.captured[k, 2]
        ss.next_arrival += 1


@njit
def act(i, sim, given):
    """Controller, scoring, logging and the plant step of tick i; ``given`` (3,) is the pose
    handed to GIVEN estimators (the true pose for the oracle)."""
    ctl = sim.controller
    sched = ctl.schedule[0]
    ref = sim.reference
    ip = i // sched.n_pos - ref.first
    ss = sim.sensors.state[0]
    r_row = ref.r[ip]
    pst = sim.plant.state[0]
    estimator_truth(ctl.estimator, pst.slip)  # the slip of the last step (oracle-slip)
    controller_tick(ctl, i, ss.theta_meas, ss.rate, ss.fix, r_row, ref.r_dot[ip], given)
    cs = ctl.state[0]
    est = cs.est
    pose = pst.pose
    m = sim.metrics[0]
    if ss.fix[Fix.ARRIVED] > 0.5:
        m.fix_seen = True
        est_rec = ctl.estimator
        _record_fix(
            sim.sensors.fix_record, ss.arrived, est_rec.counters[0], _rejection_run(est_rec)
        )
    prev_est, prev_true = m.prev_est, m.prev_true
    if i > 0:
        jx = (est[0] - prev_est[0]) - (pose[0] - prev_true[0])
        jy = (est[1] - prev_est[1]) - (pose[1] - prev_true[1])
        m.jump_max = max(m.jump_max, math.sqrt(jx * jx + jy * jy))
    for j in range(3):
        prev_est[j] = est[j]
        prev_true[j] = pose[j]
    t = i * sched.servo_period
    slip = pst.slip
    plant_slip(sim.plant, sim.slip, t, slip)
    if i % sched.n_pos == 0:
        _metrics_sample(m, r_row, pose, est)
    lg = sim.log
    lst = lg.state[0]
    row = lst.next_row - lst.first_row
    if lg.period > 0 and i % lg.period == 0 and row < lg.rows.shape[0]:
        out = lg.rows[row]
        kappa, k0 = estimator_kappa(ctl.estimator)
        out[Log.T] = t
        for j in range(3):
            out[Log.X_REF + j] = r_row[j]
            out[Log.X_TRUE + j] = pose[j]
            out[Log.X_EST + j] = est[j]
        for c in range(4):
            b = Log.WHEELS + WHEEL_STRIDE * c
            out[b + Wheel.W] = pst.q[4 + c]
            out[b + Wheel.W_REF] = cs.wheel_ref[c]
            out[b + Wheel.TAU] = cs.tau[c]
            out[b + Wheel.SLIP] = slip[c]
            out[b + Wheel.KAPPA] = kappa[k0 + c]
        out[Log.C_X], out[Log.C_Y], out[Log.C_THETA] = _correction(ctl.estimator)
        for c in range(4):
            out[Log.ENC + c] = ss.theta_meas[c]
        lst.next_row += 1
    if i < sim.n_ticks:
        drive_torques(sim.faults, i, cs.tau)
        fst = sim.faults.state[0]
        plant_step(sim.plant, fst.tau, fst.locked)


@njit(inline=False)
def tick_once(i, sim, given):
    """:func:`sense` then :func:`act` of tick i: one call from a Python-level loop."""
    sense(i, sim)
    act(i, sim, given)


@njit(inline=False, nogil=True, nrt=False)
def run_loop(i0, i1, sim):
    """The closed loop over ticks i0..i1-1 of 0..n_ticks (the last only senses, logs and
    scores). All state lives in the records, so consecutive calls (chunks) continue the run;
    ``sim.reference`` and ``sim.log.rows`` hold this chunk's reference and log rows."""
    pose = sim.plant.state[0].pose
    for i in range(i0, i1):
        sense(i, sim)
        act(i, sim, pose)


@dataclass(frozen=True)
class SimResult:
    """What one run produced.

    ``log`` (N, len(LOG_COLUMNS)) sampled every log period (empty when logging is off);
    ``metrics`` the figures of merit (design reference section 9); ``fixes`` (F, 2):
    capture time s and arrived (0/1; whether the estimator used it is in ``counters``);
    ``kappa`` the final effective-radius factors;
    ``counters`` the estimator's decisions by name (:data:`~mecanum.layout.COUNTERS_DTYPE`);
    ``gains`` the servo design used; ``fix_table`` every planned fix with its verdict (a
    structured array with the fields of :data:`~mecanum.output.FIX_COLUMNS`, see
    :func:`fix_table`; None when not built by the simulator).
    """

    scenario: Scenario
    log: np.ndarray
    metrics: dict[str, float]
    fixes: np.ndarray
    kappa: np.ndarray
    counters: dict[str, int]
    gains: ServoGains
    final_pose: np.ndarray
    calibration: Calibration | None = None
    """What the estimator learned (None for one that learns no kappa): see
    :mod:`mecanum.calibration`."""
    fix_table: np.ndarray | None = None

    def column(self, name: str) -> np.ndarray:
        """One log column by its name (see LOG_COLUMNS)."""
        return self.log[:, LOG_COLUMNS.index(name)]


def _ticks(name: str, period_s: float, servo_s: float) -> int:
    return _checks.multiple_of(name, period_s, servo_s, "timing.servo_period")


@dataclass
class Prepared:
    """Everything one run needs, built from a scenario (see :func:`prepare`): the records
    the compiled loop takes, the schedule, and (for a Python-level estimator) its object."""

    scenario: Scenario
    spec: registry.EstimatorSpec
    n_ticks: int
    n_log: int
    duration: float
    gains: ServoGains
    record: SimRecord
    log: np.ndarray
    """(rows, LOG_WIDTH) the whole run's log when kept in memory (else no rows)."""
    noise_rng: np.random.Generator
    """Source of the encoder noise, drawn chunk by chunk (the same stream for every path)."""
    rate_noise_rng: np.random.Generator
    """Source of the wheel-rate noise (``faults.rate_noise``), drawn chunk by chunk."""
    python_estimator: object | None = None
    python_plant: object | None = None
    """A plant stepped in Python (MuJoCo), mirrored into ``record.plant`` every tick."""

    def reference(self, ip0: int, ip1: int) -> tuple[np.ndarray, np.ndarray]:
        """r and r_dot (each (ip1 - ip0, 3)) at position samples ip0..ip1-1."""
        t = np.arange(ip0, ip1) * self.scenario.timing.position_period
        r, rd = self.scenario.trajectory.sample(t)
        return np.ascontiguousarray(r, dtype=float), np.ascontiguousarray(rd, dtype=float)

    def result(self) -> SimResult:
        """The SimResult of the (finished) run; :class:`~mecanum.errors.SimulationDiverged`
        if its state turned non-finite (:func:`check_finite_run`)."""
        rec = self.record
        est = self.python_estimator
        if est is None:
            arr, k0 = estimator_kappa(rec.controller.estimator)
            kappa = np.array(arr[k0 : k0 + 4])
            counters = record_dict(rec.controller.estimator.counters)
        else:
            kappa = np.array(est.kappa, dtype=float)
            counters = {k: int(v) for k, v in est.counters.items()}
        metrics = metrics_from(rec.metrics, self.duration, self.n_ticks)
        final_pose = rec.plant.state[0]["pose"].copy()
        check_finite_run(self.log, metrics, final_pose, kappa, self.duration)
        return SimResult(
            scenario=self.scenario,
            log=self.log,
            metrics=metrics,
            fixes=rec.sensors.fix_log,
            kappa=kappa,
            counters=counters,
            gains=self.gains,
            final_pose=final_pose,
            calibration=(
                calibration.of_record(rec.controller.estimator, self.scenario.estimator)
                if est is None and self.scenario.learns_kappa
                else None
            ),
            fix_table=fix_table(rec.sensors, self.scenario.timing.servo_period, rec.controller),
        )


FIX_TABLE_DTYPE = np.dtype(
    [(name, np.int64 if name == "k" else np.float64) for name in FIX_NAMES[:-1]]
    + [("verdict", f"U{max(len(v) for v in VERDICTS)}")]
)
"""One row of :func:`fix_table` (the columns of ``fixes.csv``)."""


def fix_table(sensors: Sensors, servo_period: float, controller: ControllerRecord) -> np.ndarray:
    """Every planned fix of a finished run (those arriving within it), in capture order:
    times, measured and true pose, and the estimator's verdict (:data:`VERDICTS`).

    The verdict is read from the estimator's counters after each arrival, differenced over
    the arrivals in their order (they change only when a fix is handed over): a used fix is
    a re-anchor when ``reanchors`` rose with it, ``forced`` when the estimator's run of
    rejections before it had reached its ``max_rejections`` (the doubt test's own rule,
    :func:`mecanum.estimation.doubt.on_reject`), else ``agreed``; ``rollback`` when
    ``rollbacks`` rose with it (it undid the used fix before it).
    """
    plan, rec = sensors.plan, sensors.fix_record
    n = plan.capture.shape[0]
    out = np.zeros(n, dtype=FIX_TABLE_DTYPE)
    out["k"] = np.arange(n)
    out["t_capture"] = plan.capture * servo_period
    out["t_stamp"] = plan.stamp
    out["t_arrival"] = plan.arrive * servo_period
    for j, q in enumerate(("x", "y", "theta")):
        out[f"{q}_fix"] = plan.captured[:, j]
        out[f"{q}_true"] = rec[:, FixRecord.X_TRUE + j]
    cfg = getattr(controller.estimator, "cfg", None)
    names = cfg.dtype.names if cfg is not None else ()
    max_rej = int(cfg[0]["max_rejections"]) if "max_rejections" in names else 0
    out["verdict"] = "dropped"
    arrived = plan.order[plan.ok[plan.order]]  # in arrival order
    now = rec[arrived]
    before = np.zeros_like(now)  # the record before each: the previous arrival's
    before[1:] = now[:-1]
    d = now - before
    reanchor = d[:, FixRecord.REANCHORS] > 0
    forced = reanchor & (max_rej > 0) & (before[:, FixRecord.REJECTION_RUN] >= max_rej)
    out["verdict"][arrived] = np.select(
        [
            d[:, FixRecord.FUTURE] > 0,
            d[:, FixRecord.LATE] > 0,
            d[:, FixRecord.ROLLBACKS] > 0,
            forced,
            reanchor,
            d[:, FixRecord.USED] > 0,
            d[:, FixRecord.REJECTED] > 0,
        ],
        ["future", "late", "rollback", "forced", "agreed", "accepted", "rejected"],
        "unused",
    )
    return out


def _python_estimator(spec: registry.EstimatorSpec, scenario: Scenario) -> object:
    """The object of a Python-level estimator (its class named by the registry)."""
    module, _, name = (spec.factory or "").partition(":")
    cls = getattr(importlib.import_module(module), name)
    params = getattr(scenario, spec.params_section) if spec.params_section else None
    return cls(scenario.vehicle, params, scenario.timing.encoder_period)


def fix_plan(fixes, n_vis: int, n_lat: int, ts: float, n_ticks: int) -> FixPlan:
    """The fixes on the tick schedule: fix k captured at tick (k+1)·n_vis, arriving n_lat
    ticks (plus its planned delay) later; at most one arrives a tick (a later one in the same
    tick waits a tick: arrival order kept); only fixes arriving within the run are kept."""
    n = fixes.capture_times.shape[0]
    capture = np.arange(1, n + 1, dtype=np.int64) * n_vis
    delay = np.zeros(n) if fixes.delay is None else fixes.delay
    stamp_off = np.zeros(n) if fixes.stamp_offset is None else fixes.stamp_offset
    arrive = capture + n_lat + np.round(delay / ts).astype(np.int64)
    order = np.argsort(arrive, kind="stable")
    for m in range(1, n):  # one arrival a tick
        if arrive[order[m]] <= arrive[order[m - 1]]:
            arrive[order[m]] = arrive[order[m - 1]] + 1
    keep = arrive <= n_ticks
    index = np.flatnonzero(keep)
    renumber = np.full(n, -1, dtype=np.int64)
    renumber[index] = np.arange(index.size)
    kept_order = renumber[order[keep[order]]]
    return FixPlan(
        capture=capture[keep],
        arrive=arrive[keep],
        ok=fixes.arrives[keep].copy(),
        offset=np.ascontiguousarray(fixes.offset[keep]),
        stamp=capture[keep] * ts + stamp_off[keep],
        order=np.ascontiguousarray(kept_order),
        captured=np.zeros((index.size, 3)),
    )


def prepare(scenario: Scenario, keep_log: bool = True) -> Prepared:
    """Validate the scenario's timing and build every record of the run.

    ``keep_log=False``: no in-memory log (the rows go to a sink, see :func:`run_prepared`).
    """
    if not isinstance(scenario, Scenario):
        raise MecanumError(
            "scenario: expected a mecanum.scenario.Scenario (mecanum.scenario.load or "
            f"from_dict builds one), got {_checks.show(scenario, 60)}"
        )
    sc = scenario
    spec = registry.spec(sc.estimator)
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
    vis = sc.vision
    n_vis = _ticks("vision.period", vis.period, ts)
    n_lat = 0 if vis.latency == 0.0 else _ticks("vision.latency", vis.latency, ts)
    python_est = _python_estimator(spec, sc) if not spec.compiled else None
    est = make_estimator(
        spec,
        sc.vehicle,
        timing,
        sc.rectification,
        kalman_for_vision(sc.kalman, vis),
        vis.latency + sc.faults.fix_latency_jitter + 0.5,
        encoder_counts=encoder_counts(sc.faults, sc.encoder),
        encoder_noise=sc.encoder.noise_rad,
        vision_period=vis.period,
        fix_noise=(vis.noise_xy, vis.noise_heading),
    )
    if sc.calibration is not None:  # the warm start
        calibration.apply(est, sc.calibration)
    ctl, gains = make_controller(
        sc.vehicle,
        timing,
        sc.servo,
        sc.position,
        est,
        encoder_counts=encoder_counts(sc.faults, sc.encoder),
        encoder_noise=sc.encoder.noise_rad,
    )
    plan = fix_plan(plan_fixes(vis, duration, sc.faults), n_vis, n_lat, ts, n_ticks)
    sensors = Sensors(
        plan=plan,
        noise=np.zeros((0, 4)),
        noise_first=0,
        state=new_record(SENSOR_STATE_DTYPE),
        fix_log=np.zeros((plan.capture.shape[0], 2)),
        fix_record=np.zeros((plan.capture.shape[0], FIX_RECORD_WIDTH)),
    )
    plant_rec, python_plant = make_plant(sc.plant.kind, sc.vehicle, ts, sc.slip, **sc.plant.options)
    n_rows = (n_ticks // n_log + 1) if (n_log and keep_log) else 0
    log = np.zeros((n_rows, LOG_WIDTH))
    record = SimRecord(
        n_ticks=n_ticks,
        plant=plant_rec,
        slip=sc.slip.table,
        sensors=sensors,
        controller=ctl,
        faults=make_faults(
            sc.faults,
            sc.encoder,
            sc.vehicle,
            timing,
            duration,
            np.random.default_rng([sc.faults.seed, 0]),
        ),
        reference=Reference(np.zeros((0, 3)), np.zeros((0, 3)), 0),
        metrics=new_record(METRICS_DTYPE),
        log=LogBuffer(log, n_log, new_record(LOG_STATE_DTYPE)),
    )
    return Prepared(
        scenario=sc,
        spec=spec,
        n_ticks=n_ticks,
        n_log=n_log,
        duration=duration,
        gains=gains,
        record=record,
        log=log,
        noise_rng=np.random.default_rng(sc.encoder.seed),
        rate_noise_rng=np.random.default_rng([sc.faults.seed, 1]),
        python_estimator=python_est,
        python_plant=python_plant,
    )


def simulate(scenario: Scenario, log_sink: Callable[[np.ndarray], None] | None = None) -> SimResult:
    """Run one scenario through the closed loop (compiled, or fed tick by tick to a
    Python-level estimator).

    With ``log_sink``, log rows are handed over chunk by chunk instead of kept (the result's
    log is then empty): constant memory for runs of any length.

    Raises :class:`~mecanum.errors.SimulationDiverged` when the run's state turned
    non-finite (a vehicle the plant cannot carry, say the traction plant's weight transfer
    with the centre of gravity 2 m high): at the first logged row holding a NaN or an
    infinity where the log is kept, else naming the first non-finite metric, final pose or
    kappa. No result with NaN metrics is returned.
    """
    p = prepare(scenario, keep_log=log_sink is None)
    run_prepared(p, log_sink)
    return p.result()


def check_finite_run(
    log: np.ndarray, metrics: dict[str, float], final_pose: np.ndarray, kappa: np.ndarray, t: float
) -> None:
    """Raise :class:`~mecanum.errors.SimulationDiverged` if any number of a run that lasted
    ``t`` s (its log rows, metrics, final pose, kappa) is non-finite."""
    if log.size:
        check_finite_rows(log)
    check_finite_metrics(metrics, t)
    for what, v in (("the final pose", final_pose), ("kappa", kappa)):
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise SimulationDiverged(None, what, t_max=t)


CHUNK_S = 60.0
"""Simulated seconds per chunk of the loop: the reference (and the encoder noise) is drawn a
chunk at a time, so a run's memory does not grow with its duration (except for the log it
keeps)."""


def _chunks(p: Prepared, stream_log: bool) -> Iterator[tuple[int, int, SimRecord]]:
    """(i0, i1, record) for each chunk of ticks [i0, i1): the record holds that chunk's
    reference, encoder noise and log rows."""
    rec = p.record
    n_pos = rec.controller.schedule[0]["n_pos"]
    n_enc = int(rec.controller.schedule[0]["n_enc"])
    chunk = n_pos * max(1, round(CHUNK_S / p.scenario.timing.position_period))
    sigma = float(p.scenario.encoder.noise_rad)
    rate_sigma = float(p.scenario.faults.rate_noise)
    log_state = rec.log.state[0]
    i0 = 0
    while i0 <= p.n_ticks:
        i1 = min(i0 + chunk, p.n_ticks + 1)
        ip0, ip1 = i0 // n_pos, (i1 - 1) // n_pos + 1
        r, rd = p.reference(ip0, ip1)
        e0 = max(1, -(-i0 // n_enc))  # encoder samples e·n_enc in [i0, i1), e >= 1
        e1 = (i1 - 1) // n_enc
        noise = np.zeros((0, 4))
        if sigma > 0.0 and e1 >= e0:
            noise = sigma * p.noise_rng.standard_normal((e1 - e0 + 1, 4))
        rate_noise = np.zeros((0, 4))
        if rate_sigma > 0.0:
            rate_noise = rate_sigma * p.rate_noise_rng.standard_normal((i1 - i0, 4))
        row0 = int(log_state["next_row"])
        log_state["first_row"] = row0
        if p.n_log and stream_log:
            n_rows = (i1 - 1) // p.n_log - (i0 - 1) // p.n_log  # multiples of n_log in [i0, i1)
            rows = np.zeros((n_rows, LOG_WIDTH))
        else:
            rows = p.log[row0:]
        yield (
            i0,
            i1,
            rec._replace(
                reference=Reference(r, rd, ip0),
                sensors=rec.sensors._replace(noise=noise, noise_first=e0),
                faults=rec.faults._replace(rate_noise=rate_noise, rate_noise_first=i0),
                log=rec.log._replace(rows=rows),
            ),
        )
        i0 = i1


def _run_python(i0: int, i1: int, sim: SimRecord, est: object, plant: object) -> None:
    """Ticks i0..i1-1 with a Python-level estimator and/or plant: the compiled sense and act
    kernels per tick, the estimator fed between them, the plant stepped after them (~20x
    slower than the compiled loop with an estimator, the plant's own cost with a plant)."""
    sched = sim.controller.schedule[0]
    n_enc, ts = int(sched["n_enc"]), float(sched["servo_period"])
    ss = sim.sensors.state[0]
    theta, fix = ss["theta_meas"], ss["fix"]
    pose = sim.plant.state[0]["pose"]
    fst = sim.faults.state[0]
    tau, locked = fst["tau"], fst["locked"]
    given = pose
    if est is not None:
        kappa = sim.controller.estimator.state[0]["kappa"]
        given = np.zeros(3)
    for i in range(i0, i1):
        if est is None:
            tick_once(i, sim, given)
        else:
            sense(i, sim)
            if i > 0 and i % n_enc == 0:
                est.encoder(i * ts, theta, float(pose[2]))
            if fix[Fix.ARRIVED] > 0.5:
                est.fix(float(fix[Fix.T]), fix[Fix.X : Fix.THETA + 1])
            given[:] = est.estimate
            kappa[:] = est.kappa
            act(i, sim, given)
            if fix[Fix.ARRIVED] > 0.5:  # the fix's verdict from the object's own counters
                cnt = est.counters
                row = sim.sensors.fix_record[int(ss["arrived"])]
                for col, name in _FIX_COUNTERS.items():
                    row[col] = cnt.get(name, 0)
                row[FixRecord.REJECTION_RUN] = -1.0
        if plant is not None and i < sim.n_ticks:
            plant.apply(tau, locked)
            mirror_plant(plant, sim.plant)


def run_prepared(p: Prepared, log_sink: Callable[[np.ndarray], None] | None = None) -> None:
    """Run a prepared scenario's loop in place, chunk by chunk (the compiled loop releases
    the GIL: threads run scenarios in parallel).

    ``log_sink(rows)`` receives each chunk's log rows (k, LOG_WIDTH) as they are produced
    (then prepare with ``keep_log=False``); otherwise they fill ``p.log``.
    """
    est, plant = p.python_estimator, p.python_plant
    for i0, i1, sim in _chunks(p, log_sink is not None):
        if est is None and plant is None:
            run_loop(i0, i1, sim)
        else:
            _run_python(i0, i1, sim, est, plant)
        if p.n_log and log_sink is not None:
            log_sink(sim.log.rows)


def metrics_from(acc: np.ndarray, duration: float, n_ticks: int) -> dict[str, float]:
    """The metrics.json dictionary from the loop's accumulator (:data:`METRICS_DTYPE`)."""
    m = acc[0]
    n = max(float(m["samples"]), 1.0)
    return {
        "tracking_position_rms_m": float(math.sqrt(m["tracking_pos_sq"] / n)),
        "tracking_position_max_m": float(m["tracking_pos_max"]),
        "tracking_position_final_m": float(m["tracking_pos_final"]),
        "tracking_heading_rms_rad": float(math.sqrt(m["tracking_heading_sq"] / n)),
        "tracking_heading_max_rad": float(m["tracking_heading_max"]),
        "tracking_heading_final_rad": float(m["tracking_heading_final"]),
        "estimation_position_rms_m": float(math.sqrt(m["estimation_pos_sq"] / n)),
        "estimation_position_max_m": float(m["estimation_pos_max"]),
        "estimation_position_final_m": float(m["estimation_pos_final"]),
        "estimation_heading_rms_rad": float(math.sqrt(m["estimation_heading_sq"] / n)),
        "estimation_heading_final_rad": float(m["estimation_heading_final"]),
        "tracking_position_rms_after_first_fix_m": float(
            math.sqrt(m["after_fix_pos_sq"] / max(float(m["after_fix_samples"]), 1.0))
        ),
        "max_estimate_jump_m": float(m["jump_max"]),
        "duration_s": float(duration),
        "servo_steps": int(n_ticks),
    }


METRIC_NAMES: tuple[str, ...] = tuple(metrics_from(new_record(METRICS_DTYPE), 1.0, 1))
"""The keys of :attr:`SimResult.metrics` (and of ``metrics.json``), in order."""


def simulate_to_dir(
    scenario: Scenario,
    out_dir: str | os.PathLike[str],
    extra: Callable[[Path, SimResult, np.ndarray], list[str]] | None = None,
) -> tuple[SimResult, dict[str, Path]]:
    """Run ``scenario`` and write ``log.csv``, ``fixes.csv``, their sidecars
    ``log.units.csv`` and ``fixes.units.csv``, and ``metrics.json`` (:data:`RUN_FILES`; and,
    with ``[output] calibration``, the learned kappa under that name) into ``out_dir``,
    streaming the log to disk chunk by chunk (memory independent of the run's length).

    ``extra(tmp, result, log)`` writes more files into the directory being built from the
    run's log rows (N, LOG_WIDTH), which are then also kept in memory, and returns their
    names (``mecanum simulate --wpilog``).

    The files are built with :func:`building`: they appear only after the run succeeded; an
    error or Ctrl-C leaves no file and no directory behind.
    """
    out = Path(out_dir)
    kept: list[np.ndarray] = []
    extra_names: list[str] = []
    with building(out) as tmp:
        log_path = tmp / LOG_NAME
        try:
            with open(log_path, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(",".join(LOG_COLUMNS) + "\n")

                def sink(rows: np.ndarray) -> None:
                    check_finite_rows(rows)  # a diverged run stops here, writing nothing
                    np.savetxt(fh, rows, fmt="%.9g", delimiter=",", newline="\n")
                    if extra is not None:
                        kept.append(rows.copy())

                result = simulate(scenario, log_sink=sink)
        except OSError as exc:  # a full disk, a file-size limit: name the file
            if exc.filename is None:
                exc.filename = str(log_path)
            raise
        write_text(tmp / LOG_UNITS_NAME, log_units_csv())
        write_text(tmp / FIXES_NAME, fixes_csv(result))
        write_text(tmp / FIXES_UNITS_NAME, fixes_units_csv())
        write_text(tmp / METRICS_NAME, metrics_json(result))
        if scenario.calibration_out is not None and result.calibration is not None:
            write_text(tmp / scenario.calibration_out, result.calibration.to_json())
        if extra is not None:
            rows = np.concatenate(kept) if kept else np.zeros((0, LOG_WIDTH))
            extra_names = list(extra(tmp, result, rows))
    names = list(RUN_FILES) + extra_names
    if scenario.calibration_out is not None:
        names.append(scenario.calibration_out)
    return result, {name: out / name for name in names}
