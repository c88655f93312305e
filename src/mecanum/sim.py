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
from dataclasses import dataclass

import numpy as np

from . import _checks
from ._jit import njit
from .control.controller import (
    EST_ENCODER,
    EST_ORACLE,
    ControllerState,
    controller_tick,
    make_controller,
)
from .control.servo import ServoGains
from .dynamics import discretize
from .errors import MecanumError
from .estimation.rectification import make_config, make_state
from .geometry import wrap_angle
from .kinematics import jacobian_pinv
from .plant import plant_step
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
def _metrics_sample(acc, r, pose, est):
    ex = pose[0] - r[0]
    ey = pose[1] - r[1]
    e = math.sqrt(ex * ex + ey * ey)
    eth = wrap_angle(pose[2] - r[2])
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


@njit
def run_loop(
    n_ticks,
    n_log,
    cc,
    cs,
    rcfg,
    rst,
    ad,
    bd,
    jp_r_plant,
    slip_times,
    slip_values,
    slip_amp,
    slip_period,
    slip_phase,
    ref_r,
    ref_rdot,
    counts_per_rev,
    enc_noise,
    enc_seed,
    fix_capture,
    fix_arrive,
    fix_ok,
    fix_offset,
    q,
    pose,
    log,
    acc,
    fix_log,
):
    """The closed loop over ticks 0..n_ticks (the last only senses, logs and scores).

    fix_capture / fix_arrive (F,) int64 ticks, fix_ok (F,) bool, fix_offset (F, 3): the
    planned fixes. fix_log (F, 4): [capture time, arrived (0/1), used (0/1), unused].
    """
    if enc_noise > 0.0:
        np.random.seed(enc_seed)  # noqa: NPY002 (numba: the in-kernel generator, seeded)
    theta_meas = np.empty(4)
    rate = np.empty(4)
    slip = np.zeros(4)
    fix_pose = np.empty(3)
    pending = np.empty(3)
    prev_est = np.empty(3)
    prev_pose = np.empty(3)
    n_fix = fix_capture.shape[0]
    kc = 0
    ka = 0
    n_pos = cc.n_pos
    row = 0
    for i in range(n_ticks + 1):
        t = i * cc.servo_period
        # sensors at t
        quantise(q[:4], counts_per_rev, theta_meas)
        if enc_noise > 0.0:
            for c in range(4):
                theta_meas[c] += enc_noise * np.random.normal()  # noqa: NPY002
        for c in range(4):
            rate[c] = q[4 + c]
        while kc < n_fix and fix_capture[kc] == i:
            for j in range(3):
                pending[j] = pose[j] + fix_offset[kc, j]
            kc += 1
        has_fix = False
        t_cap = 0.0
        while ka < n_fix and fix_arrive[ka] == i:
            fix_log[ka, 0] = fix_capture[ka] * cc.servo_period
            fix_log[ka, 1] = 1.0 if fix_ok[ka] else 0.0
            if fix_ok[ka]:
                has_fix = True
                t_cap = fix_capture[ka] * cc.servo_period
                for j in range(3):
                    fix_pose[j] = pending[j]
                fix_log[ka, 2] = 1.0
            ka += 1
        ip = i // n_pos
        controller_tick(
            cc,
            cs,
            rcfg,
            rst,
            i,
            theta_meas,
            rate,
            has_fix,
            t_cap,
            fix_pose,
            ref_r[ip],
            ref_rdot[ip],
            pose,
        )
        # scoring
        if i > 0:
            jx = (cs.est[0] - prev_est[0]) - (pose[0] - prev_pose[0])
            jy = (cs.est[1] - prev_est[1]) - (pose[1] - prev_pose[1])
            acc[M_JUMP_MAX] = max(acc[M_JUMP_MAX], math.sqrt(jx * jx + jy * jy))
        for j in range(3):
            prev_est[j] = cs.est[j]
            prev_pose[j] = pose[j]
        slip_at(slip_times, slip_values, slip_amp, slip_period, slip_phase, t, slip)
        if i % n_pos == 0:
            _metrics_sample(acc, ref_r[ip], pose, cs.est)
        if n_log > 0 and i % n_log == 0 and row < log.shape[0]:
            log[row, 0] = t
            for j in range(3):
                log[row, 1 + j] = ref_r[ip, j]
                log[row, 4 + j] = pose[j]
                log[row, 7 + j] = cs.est[j]
            for c in range(4):
                b = 10 + 5 * c
                log[row, b] = q[4 + c]
                log[row, b + 1] = cs.wheel_ref[c]
                log[row, b + 2] = cs.tau[c]
                log[row, b + 3] = slip[c]
                log[row, b + 4] = rst.kappa[c]
            row += 1
        if i < n_ticks:
            plant_step(ad, bd, jp_r_plant, q, pose, cs.tau, slip)


@dataclass(frozen=True)
class SimResult:
    """What one run produced.

    ``log`` (N, len(LOG_COLUMNS)) sampled every log period (empty when logging is off);
    ``metrics`` the figures of merit (design reference section 9); ``fixes`` (F, 3):
    capture time s, arrived, used; ``kappa`` the final effective-radius factors;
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


def simulate(scenario: Scenario) -> SimResult:
    """Run one scenario through the compiled closed loop."""
    sc = scenario
    if sc.estimator in ("kalman", "wpilib"):
        from .estimation.comparators import simulate_with  # issue: comparators

        return simulate_with(sc)
    timing = sc.timing
    ts = timing.servo_period
    duration = sc.duration
    n_ticks = math.ceil(duration / ts - 1e-9)  # whole servo ticks covering the duration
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
    est_kind = EST_ORACLE if sc.estimator == "oracle" else EST_ENCODER
    cc, cs, gains = make_controller(sc.vehicle, timing, sc.servo, sc.position, est_kind)
    rect = sc.effective_rectification()
    vis = sc.vision
    n_vis = _ticks("vision.period", vis.period, ts)
    n_lat = 0 if vis.latency == 0.0 else _ticks("vision.latency", vis.latency, ts)
    history_s = vis.latency + 0.5
    rcfg = make_config(rect, timing.encoder_period)
    rst = make_state(rect, timing.encoder_period, history_s)

    plan = plan_fixes(vis, duration)
    k = np.arange(1, plan.capture_times.shape[0] + 1, dtype=np.int64)
    fix_capture = k * n_vis
    fix_arrive = fix_capture + n_lat
    keep = fix_arrive <= n_ticks
    fix_capture, fix_arrive = fix_capture[keep], fix_arrive[keep]
    fix_ok = plan.arrives[keep].copy()
    fix_offset = np.ascontiguousarray(plan.offset[keep])

    n_ref = n_ticks // n_pos + 1
    t_ref = np.arange(n_ref) * timing.position_period
    ref_r, ref_rdot = sc.trajectory.sample(t_ref)
    ref_r = np.ascontiguousarray(ref_r, dtype=float)
    ref_rdot = np.ascontiguousarray(ref_rdot, dtype=float)

    model = discretize(sc.vehicle, ts)
    jp_r = sc.vehicle.wheel_radius * jacobian_pinv(sc.vehicle)
    q = np.zeros(8)
    pose = np.zeros(3)
    n_rows = (n_ticks // n_log + 1) if n_log else 0
    log = np.zeros((n_rows, len(LOG_COLUMNS)))
    acc = np.zeros(N_METRICS)
    fix_log = np.zeros((fix_capture.shape[0], 4))
    sp = sc.slip
    run_loop(
        n_ticks,
        n_log,
        cc,
        cs,
        rcfg,
        rst,
        np.ascontiguousarray(model.A),
        np.ascontiguousarray(model.B),
        jp_r,
        sp.times,
        sp.values,
        sp.amplitude,
        sp.period,
        sp.phase,
        ref_r,
        ref_rdot,
        sc.encoder.counts_per_rev,
        sc.encoder.noise_rad,
        sc.encoder.seed,
        fix_capture,
        fix_arrive,
        fix_ok,
        fix_offset,
        q,
        pose,
        log,
        acc,
        fix_log,
    )
    return SimResult(
        scenario=sc,
        log=log,
        metrics=metrics_from(acc, duration, n_ticks),
        fixes=fix_log[:, :3],
        kappa=rst.kappa.copy(),
        counters={
            "fixes_used": int(rst.counters[0]),
            "kappa_updates": int(rst.counters[1]),
            "skid_skips": int(rst.counters[2]),
            "short_skips": int(rst.counters[3]),
            "late_fixes": int(rst.counters[4]),
        },
        gains=gains,
        final_pose=pose.copy(),
    )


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


_ = ControllerState  # re-exported for users building their own loops
