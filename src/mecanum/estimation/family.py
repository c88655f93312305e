"""Estimator families in the compiled core: one record type each, chosen at compile time.

The controller's tick calls four generic kernels on the estimator record it holds:

- :func:`estimator_encoder` ``(est, jp_r, t, theta)``: one encoder sample;
- :func:`estimator_fix` ``(est, jp_r, fix)``: an arrived fix (the :class:`~mecanum.layout.Fix`
  record); returns 0 used, 1 refused (gate), 2 not for this estimator, or late;
- :func:`estimator_estimate` ``(est, given, out)``: the pose estimate into ``out`` (3,);
  ``given`` (3,) is the pose handed in (used by the GIVEN family only);
- :func:`estimator_kappa` ``(est)``: (array, offset) of the factors kappa in use.

numba resolves each call by the record's Python type (:func:`numba.extending.overload`), so
every family compiles to its own specialisation of the whole loop and nothing is decided per
tick. On the Python backend (:func:`mecanum._jit.backend`) the same functions dispatch in
Python.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import is_array_type, njit, overload
from ..errors import MecanumError
from ..layout import COUNTERS_DTYPE, new_record, record_dtype
from .kalman import Kalman, kalman_encoder, kalman_estimate, kalman_fix, make_kalman
from .rectification import (
    Rectifier,
    make_rectifier,
    rectifier_encoder,
    rectifier_estimate,
    rectifier_fix,
)
from .registry import EstimatorSpec, Family, rectification_for
from .ring import Ring

GIVEN_STATE_DTYPE = record_dtype([("kappa", np.float64, (4,)), ("true_slip", np.bool_)])
"""State of the GIVEN family: the factors it hands the controller (ones, or 1 - s when
``true_slip``)."""


class Given(NamedTuple):
    """The GIVEN family's record: the estimate is the pose handed in each tick (the true pose
    for the oracle, an outside estimator's otherwise); kappa stays as set (ones)."""

    state: np.ndarray
    counters: np.ndarray


def make_given(true_slip: bool = False) -> Given:
    """A GIVEN record with kappa = 1 (``true_slip``: set to 1 - s by :func:`estimator_truth`)."""
    st = new_record(GIVEN_STATE_DTYPE)
    st[0]["kappa"] = 1.0
    st[0]["true_slip"] = bool(true_slip)
    return Given(st, new_record(COUNTERS_DTYPE))


EstimatorRecord = Given | Rectifier | Kalman


def make_estimator(
    estimator: EstimatorSpec,
    vehicle,
    timing,
    rectification,
    kalman,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    encoder_counts: tuple[int, ...] = (0, 0, 0, 0),
    encoder_noise: float = 0.0,
    vision_period: float | None = None,
    fix_noise: tuple[float, float] | None = None,
) -> EstimatorRecord:
    """The compiled record of ``estimator`` (a registry spec) for a vehicle and timing.

    ``rectification`` and ``kalman`` are the scenario's sections (the registry preset is
    applied here); ``history_s`` s of history are kept for late fixes; ``encoder_counts``
    (counts/rev per wheel, 0 ideal) and ``encoder_noise`` (rad) are the encoders the skid
    test allows for; ``vision_period`` (s) picks the default T_f from the estimator's tuned
    law when ``rectification.lowpass_time_constant`` is unset; ``fix_noise`` (m, rad) is the
    camera's noise the rectifier's kappa validation allows for
    (:func:`~mecanum.estimation.rectification.make_rectifier`).
    """
    fam = estimator.family
    if fam in (Family.GIVEN, Family.PYTHON):
        return make_given(estimator.true_slip)
    if fam is Family.RECTIFIER:
        return make_rectifier(
            rectification_for(estimator, rectification, vision_period),
            timing.encoder_period,
            history_s,
            initial_pose,
            initial_angles,
            encoder_counts,
            encoder_noise,
            fix_noise,
        )
    if fam is Family.KALMAN:
        return make_kalman(
            kalman,
            vehicle.wheel_radius,
            timing.encoder_period,
            history_s,
            initial_pose,
            initial_angles,
            encoder_counts,
            encoder_noise,
            vision_period,
        )
    raise MecanumError(f"estimator.kind: family {fam} has no compiled record")  # pragma: no cover


# ------------------------------------------------------------------ per-family kernels


@njit
def _given_encoder(est, jp_r, t, theta):
    pass


@njit
def _given_fix(est, jp_r, fix):
    return 2


@njit
def _given_estimate(est, given, out):
    for j in range(3):
        out[j] = given[j]


@njit
def _state_kappa(est):
    """kappa held in the family's state (GIVEN, RECTIFIER)."""
    return est.state[0].kappa, 0


@njit
def _rect_fix(est, jp_r, fix):
    return rectifier_fix(est, fix)


@njit
def _rect_estimate(est, given, out):
    rectifier_estimate(est, out)


@njit
def _kalman_estimate(est, given, out):
    kalman_estimate(est, out)


@njit
def _kalman_kappa(est):
    return est.state[0].kappa_out, 0


_KERNELS = {
    Given: (_given_encoder, _given_fix, _given_estimate, _state_kappa),
    Rectifier: (rectifier_encoder, _rect_fix, _rect_estimate, _state_kappa),
    Kalman: (kalman_encoder, kalman_fix, _kalman_estimate, _kalman_kappa),
}
"""The kernels (encoder, fix, estimate, kappa) of each family, by record type."""


TRUE_KAPPA_MIN = 0.5
TRUE_KAPPA_MAX = 1.2
"""oracle-slip hands the controller 1 - s clipped to the estimators' default kappa range: a
wheel that spins freely (s -> 1) would otherwise be commanded an unbounded rate."""


@njit
def _given_truth(est, slip):
    st = est.state[0]
    if st.true_slip:
        for c in range(4):
            st.kappa[c] = min(max(1.0 - slip[c], TRUE_KAPPA_MIN), TRUE_KAPPA_MAX)


@njit
def _no_truth(est, slip):
    pass


_TRUTH = {Given: _given_truth, Rectifier: _no_truth, Kalman: _no_truth}
"""What each family does with the true slip: only a GIVEN record with ``true_slip`` uses it."""


def _kernels(est) -> tuple:
    try:
        return _KERNELS[type(est)]
    except KeyError:
        raise MecanumError(f"estimator: not a compiled estimator record: {type(est)}") from None


def _typed_kernels(est):
    cls = getattr(est, "instance_class", None)
    return _KERNELS.get(cls)


# ------------------------------------------------------------------ generic kernels
#
# The overloads are not IR-inlined (``inline="always"``): with numba 0.68, writes through
# array views built inside compiled code (the packed controller's ring) were lost when they
# passed through IR-inlined overloads (tests/test_controller.py catches it). LLVM still
# inlines these one-line forwards; the loop is as fast either way (bench_sim.py).


def estimator_encoder(est, jp_r, t, theta):
    """One encoder sample at t (s): angles theta (4,) rad; jp_r (3, 4) = R_w·J^+."""
    _kernels(est)[0](est, jp_r, t, theta)


def estimator_fix(est, jp_r, fix):
    """An arrived fix (the Fix record): 0 used, 1 refused by a gate, 2 unused or late."""
    return _kernels(est)[1](est, jp_r, fix)


def estimator_estimate(est, given, out):
    """The pose estimate into out (3,), world (m, m, rad); ``given`` (3,) the pose handed in."""
    _kernels(est)[2](est, given, out)


def estimator_kappa(est):
    """(array, offset): the factors in use are array[offset : offset + 4]."""
    return _kernels(est)[3](est)


def estimator_truth(est, slip):
    """Hand the true slip s (4,) to the estimator (the simulator's comparators): a GIVEN
    record with ``true_slip`` sets kappa = 1 - s; every other estimator ignores it."""
    _kernels(est)
    _TRUTH[type(est)](est, slip)


@overload(estimator_truth)
def _ov_truth(est, slip):
    cls = getattr(est, "instance_class", None)
    if cls in _TRUTH:
        f = _TRUTH[cls]
        return lambda est, slip: f(est, slip)


@overload(estimator_encoder)
def _ov_encoder(est, jp_r, t, theta):
    k = _typed_kernels(est)
    if k is not None:
        f = k[0]
        return lambda est, jp_r, t, theta: f(est, jp_r, t, theta)


@overload(estimator_fix)
def _ov_fix(est, jp_r, fix):
    k = _typed_kernels(est)
    if k is not None:
        f = k[1]
        return lambda est, jp_r, fix: f(est, jp_r, fix)


@overload(estimator_estimate)
def _ov_estimate(est, given, out):
    k = _typed_kernels(est)
    if k is not None:
        f = k[2]
        return lambda est, given, out: f(est, given, out)


@overload(estimator_kappa)
def _ov_kappa(est):
    k = _typed_kernels(est)
    if k is not None:
        f = k[3]
        return lambda est: f(est)


# ------------------------------------------------------------------ packed records

BLOB_PREFIX = {Given: "given", Rectifier: "rectifier", Kalman: "kalman"}
"""Field-name prefix of each family's parts inside a packed record (see
:func:`mecanum.control.controller.pack`): ``<prefix>_state``, ``<prefix>_ring_t``, ..."""


def estimator_from_blob(blob):
    """The estimator record whose parts live in the packed record ``blob`` (a (1,)
    structured array): views, not copies."""
    for cls, prefix in BLOB_PREFIX.items():
        if f"{prefix}_state" in blob.dtype.names:
            parts = {}
            for name in cls._fields:
                if name == "ring":
                    parts[name] = Ring(*(blob[f"{prefix}_ring_{f}"][0] for f in Ring._fields))
                else:
                    parts[name] = blob[f"{prefix}_{name}"]
            return cls(**parts)
    raise MecanumError("estimator: a packed record without an estimator")


@overload(estimator_from_blob)
def _ov_from_blob(blob):
    if not is_array_type(blob):
        return None
    names = blob.dtype.fields
    if "given_state" in names:
        return lambda blob: Given(blob.given_state, blob.given_counters)
    if "rectifier_state" in names:
        return lambda blob: Rectifier(
            blob.rectifier_cfg,
            blob.rectifier_state,
            blob.rectifier_counters,
            Ring(blob.rectifier_ring_t[0], blob.rectifier_ring_v[0], blob.rectifier_ring_idx[0]),
        )
    if "kalman_state" in names:
        return lambda blob: Kalman(
            blob.kalman_cfg,
            blob.kalman_state,
            blob.kalman_counters,
            Ring(blob.kalman_ring_t[0], blob.kalman_ring_v[0], blob.kalman_ring_idx[0]),
        )
    return None
