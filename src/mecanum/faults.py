"""Faults of the drives and the encoders in the compiled loop (``[faults]``).

The fixes' faults (latency jitter, out-of-order arrival, stale and future-stamped fixes,
bursty dropouts) are part of the fix plan (:func:`mecanum.sensors.plan_fixes`); this module
holds what acts every tick:

- actuators, between the controller's torque command and the plant: a dead wheel (no
  torque), a per-wheel torque limit, a first-order lag τ_a[k+1] = τ_a[k] + α·(τ_cmd − τ_a[k])
  with α = 1 − exp(−T_s/T_lag), and a locked (braked) wheel, handed to the plant;
- encoders, between the plant and the controller: per-wheel counts per revolution, glitches
  (a jump of k counts at a seeded Poisson rate, kept from then on: a missed or extra count
  burst), a stuck reading (held at its last value), and noise on the drives' wheel rates.

Windows are whole servo ticks [start, end) (``end = inf``: to the end of the run).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._jit import njit
from .layout import new_record, record_dtype
from .params import EncoderParams, FaultParams, TimingParams, VehicleParams
from .sensors import quantise_angle

NO_WINDOW = np.iinfo(np.int64).max
"""End tick of a window that lasts to the end of the run."""

IDEAL_COUNT_RAD = 2.0 * math.pi / 4096
"""One glitch count on an ideal (unquantised) encoder, rad."""

FAULT_CONFIG_DTYPE = record_dtype(
    [
        ("dead", np.int64, (4, 2)),  # per wheel [start, end) ticks; (0, 0): never
        ("locked", np.int64, (4, 2)),
        ("stuck", np.int64, (4, 2)),
        ("torque_limit", np.float64, (4,)),  # N·m
        ("lag_alpha", np.float64),  # 1 - exp(-T_s / T_lag); 1: no lag
        ("counts_per_rev", np.int64, (4,)),  # 0: ideal
    ]
)
"""Constant numbers of the faults."""

FAULT_STATE_DTYPE = record_dtype(
    [
        ("tau", np.float64, (4,)),  # torque the drives apply, N·m
        ("locked", np.float64, (4,)),  # 1.0 while wheel i is braked
        ("glitch_offset", np.float64, (4,)),  # rad added to each reading by the glitches
        ("held", np.float64, (4,)),  # last reading before a stuck window, rad
        ("next_glitch", np.int64),
    ]
)
"""State of the faults."""


class FaultRecord(NamedTuple):
    """The faults as the compiled loop takes them: ``cfg``, ``state``, the glitch schedule
    (``glitch_tick`` int64 (G,), ``glitch_wheel`` int64 (G,), ``glitch_delta`` (G,) rad) and
    ``rate_noise`` (n, 4) rad/s for this chunk's ticks from ``rate_noise_first`` on (empty:
    none)."""

    cfg: np.ndarray
    state: np.ndarray
    glitch_tick: np.ndarray
    glitch_wheel: np.ndarray
    glitch_delta: np.ndarray
    rate_noise: np.ndarray
    rate_noise_first: int


def _ticks(t: float, ts: float) -> int:
    """A window edge t (s) in servo ticks; beyond any run (inf, or a tick count past
    NO_WINDOW) it is NO_WINDOW."""
    n = t / ts
    return NO_WINDOW if math.isinf(n) or n >= NO_WINDOW else round(n)


def encoder_counts(faults: FaultParams, encoder: EncoderParams) -> tuple[int, ...]:
    """Each wheel's encoder resolution, counts/rev (0: ideal): the faults' per-wheel
    ``counts_per_rev`` where given, else the ``[encoder]`` section's for all four."""
    return tuple(int(v) for v in (faults.counts_per_rev or (encoder.counts_per_rev,) * 4))


def make_faults(
    faults: FaultParams,
    encoder: EncoderParams,
    vehicle: VehicleParams,
    timing: TimingParams,
    duration_s: float,
    rng: np.random.Generator,
) -> FaultRecord:
    """The fault record of a run of ``duration_s`` s; the glitch schedule drawn from ``rng``."""
    ts = timing.servo_period
    cfg = new_record(FAULT_CONFIG_DTYPE)
    c = cfg[0]
    for name in ("dead", "locked", "stuck"):
        wheel = getattr(faults, f"{name}_wheel")
        if wheel:
            c[name][wheel - 1] = (
                _ticks(getattr(faults, f"{name}_start"), ts),
                _ticks(getattr(faults, f"{name}_end"), ts),
            )
    c["torque_limit"] = faults.torque_limits or (vehicle.torque_limit,) * 4
    lag = faults.actuator_lag
    c["lag_alpha"] = -math.expm1(-ts / lag) if lag > 0.0 else 1.0
    c["counts_per_rev"] = encoder_counts(faults, encoder)
    ticks, wheels, deltas = [], [], []
    if faults.glitch_rate > 0.0:
        for w in range(4):
            n = rng.poisson(faults.glitch_rate * duration_s)
            t = np.sort(rng.uniform(0.0, duration_s, n))
            cpr_w = c["counts_per_rev"][w]
            step = 2.0 * math.pi / cpr_w if cpr_w else IDEAL_COUNT_RAD
            sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
            ticks += list(np.maximum(1, np.round(t / ts)).astype(np.int64))
            wheels += [w] * n
            deltas += list(sign * faults.glitch_counts * step)
    order = np.argsort(np.array(ticks, dtype=np.int64), kind="stable")
    return FaultRecord(
        cfg=cfg,
        state=new_record(FAULT_STATE_DTYPE),
        glitch_tick=np.array(ticks, dtype=np.int64)[order],
        glitch_wheel=np.array(wheels, dtype=np.int64)[order],
        glitch_delta=np.array(deltas, dtype=np.float64)[order],
        rate_noise=np.zeros((0, 4)),
        rate_noise_first=0,
    )


@njit
def _inside(window, c, i):
    return window[c, 0] <= i < window[c, 1]


@njit
def drive_torques(faults, i, command):
    """The torques the drives apply at tick i for the controller's ``command`` (4,) N·m, into
    ``faults.state[0].tau``; the braked wheels into ``faults.state[0].locked``."""
    cfg = faults.cfg[0]
    st = faults.state[0]
    tau, alpha = st.tau, cfg.lag_alpha
    for c in range(4):
        u = command[c]
        if _inside(cfg.dead, c, i):
            u = 0.0
        lim = cfg.torque_limit[c]
        u = min(max(u, -lim), lim)
        if alpha >= 1.0:
            tau[c] = u
        else:
            tau[c] += alpha * (u - tau[c])
        st.locked[c] = 1.0 if _inside(cfg.locked, c, i) else 0.0


@njit
def read_encoders(faults, i, q, theta):
    """The encoder reading at tick i of the wheel angles q[0:4] rad into ``theta`` (4,):
    quantised per wheel, glitch offsets added, stuck wheels held."""
    cfg = faults.cfg[0]
    st = faults.state[0]
    n_g = faults.glitch_tick.shape[0]
    while st.next_glitch < n_g and faults.glitch_tick[st.next_glitch] <= i:
        k = st.next_glitch
        st.glitch_offset[faults.glitch_wheel[k]] += faults.glitch_delta[k]
        st.next_glitch += 1
    for c in range(4):
        theta[c] = quantise_angle(q[c], cfg.counts_per_rev[c]) + st.glitch_offset[c]


@njit
def hold_stuck(faults, i, theta):
    """Freeze the readings of stuck wheels (after any noise): theta[c] keeps the last value
    read before the window."""
    cfg = faults.cfg[0]
    st = faults.state[0]
    for c in range(4):
        if _inside(cfg.stuck, c, i):
            theta[c] = st.held[c]
        else:
            st.held[c] = theta[c]


@njit
def read_rates(faults, i, q, rate):
    """The drives' wheel-rate measurement at tick i (q[4:8] rad/s plus the rate noise)."""
    noise = faults.rate_noise
    if noise.shape[0] > 0:
        k = i - faults.rate_noise_first
        for c in range(4):
            rate[c] = q[4 + c] + noise[k, c]
    else:
        for c in range(4):
            rate[c] = q[4 + c]
