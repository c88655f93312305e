"""Noise-aware skid detection on the encoders' redundancy residual.

Four wheels measure three body velocities: the residual ρ = n·θ (n = [1, 1, -1, -1]/2, the
null direction of J^+; θ (4,) rad the encoder readings) stays constant under every rigid
motion, whatever the wheels' common slip. A wheel that skids relative to the others moves it.

The test is run over blocks of ``window`` encoder samples (every estimator that gates its
learning on skids calls :func:`skid_step` once per sample): with Δρ the change of ρ over the
block and m = Σ_i |Δθ_i| / 4 the mean wheel travel in it (rad), a block is a skid when

    |Δρ| > threshold·m + bound

where ``threshold`` (dimensionless) allows the small per-wheel slip differences of a normal
floor and ``bound`` (rad) is what the sensor alone can produce (:func:`noise_bound`): a
quantised angle is off by less than one count q_i = 2π/counts_i, so the quantisation moves Δρ
by less than Σ_i |n_i|·q_i = Σ_i q_i / 2 (a hard bound: no false alarm from quantisation); the
additive Gaussian angle noise σ of the two readings that bound the block gives Δρ a standard
deviation of √2·σ, covered by z·√2·σ with z the two-sided normal quantile of the false-alarm
probability per block. On a slip-free run the expected number of false alarms is therefore at
most ``false_alarm`` times the number of blocks, at any resolution and sample period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist

from .. import _checks
from .._jit import njit
from ..kinematics import NULL_DIRECTION


def noise_bound(counts_per_rev: Sequence[int], noise_rad: float, false_alarm: float) -> float:
    """The largest |Δρ| (rad) the encoders alone produce over one block, but with
    probability ``false_alarm``: Σ_i (2π/counts_i)/2 (0 for an ideal encoder, counts 0) plus
    z·√2·``noise_rad`` with z the two-sided normal quantile of ``false_alarm``."""
    fa = _checks.in_range("skid_false_alarm", false_alarm, 0.0, 1.0, closed=False)
    sigma = _checks.nonnegative("encoder.noise_rad", noise_rad)
    quant = 0.0
    for c in counts_per_rev:
        if int(c) > 0:
            quant += 0.5 * 2.0 * math.pi / int(c)
    z = NormalDist().inv_cdf(1.0 - 0.5 * fa)
    return quant + z * math.sqrt(2.0) * sigma


def window_samples(window_s: float, encoder_period_s: float) -> int:
    """Encoder samples per test block (>= 1)."""
    return max(1, round(window_s / encoder_period_s))


def configure(cfg, params, encoder_period_s, encoder_counts, encoder_noise) -> None:
    """Set the skid-test fields of an estimator's config record ``cfg`` (``skid_threshold``,
    ``skid_window`` samples, ``skid_bound`` rad) from ``params`` (its ``skid_*`` fields) and
    the encoders (counts/rev per wheel, noise rad)."""
    window = window_samples(params.skid_window, encoder_period_s)
    cfg["skid_threshold"] = params.skid_threshold
    cfg["skid_window"] = window
    cfg["skid_bound"] = (
        noise_bound(encoder_counts, encoder_noise, params.skid_false_alarm)
        + params.skid_floor * window * encoder_period_s
    )


@njit
def skid_step(acc, dtheta, threshold, bound, window):
    """Add one encoder increment dtheta (4,) rad to the block accumulator ``acc`` (3,):
    [Δρ rad, mean travel rad, samples]. Returns True when this sample closes a block that was
    a skid (see the module docstring); the accumulator then restarts."""
    for c in range(4):
        acc[0] += NULL_DIRECTION[c] * dtheta[c]
        acc[1] += 0.25 * abs(dtheta[c])
    acc[2] += 1.0
    if acc[2] < window:
        return False
    skid = abs(acc[0]) > threshold * acc[1] + bound
    acc[0] = 0.0
    acc[1] = 0.0
    acc[2] = 0.0
    return skid
