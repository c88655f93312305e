"""Named layouts: the one definition of every packed record the compiled core passes around.

The compiled kernels (numba, no reference counting) take numpy arrays, never Python objects.
Each block of state is therefore a *record*: a structured numpy array of shape (1,) whose
fields are named (``state[0].kappa``, ``counters[0].late_fixes``), or a small float64 array
indexed by an :class:`~enum.IntEnum` (``fix[Fix.T]``). numba reads an IntEnum member as a
compile-time constant, so a named index costs what a literal costs. Whoever adds a field adds
it here (or in the block's own ``*_DTYPE``) and every reader follows.

Blocks of state with a fixed size are structured records; what grows with a parameter (a
time-stamped history, a log, a fix plan) stays a plain array, so that a new history length
is new data, not a new compiled specialisation.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

import numpy as np

from ._jit import COMPILED

FieldSpec = tuple[str, object] | tuple[str, object, tuple[int, ...]]


def record_dtype(fields: Sequence[FieldSpec]) -> np.dtype:
    """A packed structured dtype from ``(name, type[, shape])`` triples."""
    return np.dtype([tuple(f) for f in fields])


def new_record(dtype: np.dtype) -> np.ndarray:
    """A zeroed record: a structured array of shape (1,); compiled code reads ``rec[0].field``,
    Python code ``rec[0]["field"]``. On the Python backend (:func:`mecanum._jit.backend`) it
    is a :class:`PyRecord`, whose elements have their fields as attributes, so the same
    kernels run as plain Python (numba's dispatcher types a plain array faster)."""
    rec = np.zeros(1, dtype=dtype)
    return rec if COMPILED else rec.view(PyRecord)


def new_records(dtype: np.dtype, n: int) -> np.ndarray:
    """``n`` zeroed records in one structured array of shape (n,) (a :class:`PyRecord` on
    the Python backend, as :func:`new_record`)."""
    rec = np.zeros(n, dtype=dtype)
    return rec if COMPILED else rec.view(PyRecord)


class PyRecord(np.ndarray):
    """A record array for the kernels on the Python backend: ``rec.field`` and
    ``rec["field"]`` are the field's array (a :class:`PyRecord` again where the field is a
    record), and ``rec[i]`` is an :class:`_Element` whose attributes read and write the
    fields of element i in place. Each is made once and kept (in the array's own
    ``__dict__``): :class:`numpy.recarray` and :class:`numpy.record` build a new view, in
    Python, on every attribute access, which dominated a Python tick."""

    def __getitem__(self, index):
        kind = type(index)
        if kind is int or kind is str:
            cache = self.__dict__.get("_parts")
            if cache is None:
                cache = self.__dict__["_parts"] = {}
            part = cache.get(index)
            if part is None:
                part = cache[index] = self._part(index)
            return part
        return super().__getitem__(index)

    def _part(self, index):
        if type(index) is str:
            field = super().__getitem__(index)
            return field if field.dtype.names else field.view(np.ndarray)
        if self.ndim != 1:
            return super().__getitem__(index)
        n = self.shape[0]
        if not -n <= index < n:
            raise IndexError(f"index {index} is out of bounds for a record of {n}")
        return _element_class(self.dtype)(self, index % n)

    def __getattr__(self, name: str):
        names = None if name.startswith("__") else self.dtype.names
        if names and name in names:
            return self[name]
        raise AttributeError(name)

    def __setitem__(self, index, value) -> None:
        if isinstance(value, _Element):
            value = value.void()
        super().__setitem__(index, value)


class _Element:
    """Element ``i`` of a :class:`PyRecord`: fields as attributes and by name, in place."""

    __slots__ = ("_base", "_i", "_views")

    def __init__(self, base: np.ndarray, i: int) -> None:
        plain = base.view(np.ndarray)
        self._base = plain
        self._i = i
        self._views = {}
        for name in base.dtype.names:
            field = plain[name]
            kind = _field_kind(base.dtype, name)
            if kind == "array":
                view = field[i]  # the field's array, in place
                self._views[name] = view.view(PyRecord) if view.dtype.names else view
            elif kind == "record":
                self._views[name] = field[i : i + 1].view(PyRecord)[0]  # a nested record
            else:
                self._views[name] = field[i : i + 1]  # a (1,) window on the scalar

    def void(self) -> np.void:
        """The element as a :class:`numpy.void` (for whole-record assignment)."""
        return self._base[self._i]

    @property
    def dtype(self) -> np.dtype:
        return self._base.dtype

    def __getitem__(self, name: str):
        kind = _field_kind(self._base.dtype, name)
        v = self._views[name]
        return v[0] if kind == "scalar" else v

    def __setitem__(self, name: str, value) -> None:
        kind = _field_kind(self._base.dtype, name)
        v = self._views[name]
        if kind == "scalar":
            v[0] = value
        elif kind == "record":
            v._base[v._i] = value.void() if isinstance(value, _Element) else value
        else:
            v[...] = value


def _field_kind(dtype: np.dtype, name: str) -> str:
    """``"array"`` (a field with a shape), ``"record"`` (a nested record) or ``"scalar"``."""
    sub = dtype.fields[name][0]
    if sub.shape:
        return "array"
    return "record" if sub.names else "scalar"


_ELEMENT_CLASSES: dict[np.dtype, type] = {}


def _element_class(dtype: np.dtype) -> type:
    """The :class:`_Element` subclass of ``dtype``, with one property per field."""
    cls = _ELEMENT_CLASSES.get(dtype)
    if cls is not None:
        return cls
    props = {}
    for name in dtype.names:
        kind = _field_kind(dtype, name)
        if kind == "scalar":

            def get_scalar(self, _n=name):
                return self._views[_n][0]

            def set_scalar(self, value, _n=name):
                self._views[_n][0] = value

            props[name] = property(get_scalar, set_scalar)
        else:

            def get_view(self, _n=name):
                return self._views[_n]

            def set_view(self, value, _n=name):
                self[_n] = value

            props[name] = property(get_view, set_view)
    cls = type("Element", (_Element,), {"__slots__": (), **props})
    _ELEMENT_CLASSES[dtype] = cls
    return cls


def record_dict(rec: np.ndarray) -> dict[str, object]:
    """The scalar fields of a record as Python numbers, array fields as lists."""
    r = rec[0]
    return {name: r[name].tolist() for name in rec.dtype.names}


class Preventive(IntEnum):
    """Mode of the preventive rectification (``rectification.preventive``)."""

    OFF = 0
    PAPER = 1
    PER_WHEEL = 2

    @property
    def label(self) -> str:
        """The name used in scenario files (``off``, ``paper``, ``per-wheel``)."""
        return self.name.lower().replace("_", "-")

    @classmethod
    def from_label(cls, label: str) -> Preventive:
        return cls[label.upper().replace("-", "_")]


class Fix(IntEnum):
    """The fix record (float64, length ``FIX_SIZE``): one absolute pose measurement."""

    ARRIVED = 0
    """1.0 when a fix arrived this tick, else 0.0."""
    T = 1
    """Capture time, s (controller clock)."""
    X = 2
    """World x, m."""
    Y = 3
    """World y, m."""
    THETA = 4
    """World heading, rad."""


FIX_SIZE = len(Fix)


def put_fix(rec: np.ndarray, capture_time: float, x: float, y: float, theta: float) -> None:
    """Fill the fix record ``rec`` (FIX_SIZE,) with an arrived fix of (x m, y m, theta rad)
    captured at ``capture_time`` s."""
    rec[Fix.ARRIVED] = 1.0
    rec[Fix.T] = capture_time
    rec[Fix.X] = x
    rec[Fix.Y] = y
    rec[Fix.THETA] = theta


COUNTERS_DTYPE = record_dtype(
    [
        ("fixes_used", np.int64),
        ("fixes_rejected", np.int64),
        ("kappa_updates", np.int64),
        ("skid_skips", np.int64),
        ("short_skips", np.int64),
        ("late_fixes", np.int64),
        ("reanchors", np.int64),
        ("refused_updates", np.int64),
        ("kappa_resets", np.int64),
        ("future_fixes", np.int64),
        ("rollbacks", np.int64),
        ("kappa_fallbacks", np.int64),
        ("kappa_mean_uses", np.int64),
        ("model_switches", np.int64),
    ]
)
"""Decisions of an estimator, the same record for every family: fixes used, fixes rejected
(by a consistency gate), kappa updates, updates skipped for a skid, for too short a travel,
fixes older than the estimator's history, re-anchors (a rejected fix accepted because it
agreed with the one rejected before it: the estimator, not the fixes, was lost), kappa
updates refused (the kappa in use fitted the next interval worse than the one before its
last update), changes detected (the kappa covariance inflated after an inconsistent
innovation), fixes stamped after the estimator's newest sample (by more than one sample
period: a clock error), and roll-backs (a fix refused by the estimate but consistent with it
had the previous used fix not been taken: that fix is undone, :mod:`~mecanum.estimation.doubt`),
and kappa fall-backs (intervals after which the preventive learner's kappa had predicted the
fixes worse, out of sample, than the nominal kappa, 1 or a calibration's, which is used
instead), kappa mean uses (intervals after which the learned factors' long-run mean had
predicted them best and is used instead), and model switches (the Kalman filter handing
out its nominal shadow instead of its slip-learning state, or back:
:mod:`~mecanum.estimation.kalman`)."""

METRICS_DTYPE = record_dtype(
    [
        ("tracking_pos_sq", np.float64),
        ("tracking_pos_max", np.float64),
        ("tracking_pos_final", np.float64),
        ("tracking_heading_sq", np.float64),
        ("tracking_heading_max", np.float64),
        ("tracking_heading_final", np.float64),
        ("estimation_pos_sq", np.float64),
        ("estimation_pos_max", np.float64),
        ("estimation_pos_final", np.float64),
        ("estimation_heading_sq", np.float64),
        ("estimation_heading_final", np.float64),
        ("samples", np.float64),
        ("jump_max", np.float64),
        ("prev_est", np.float64, (3,)),
        ("prev_true", np.float64, (3,)),
        ("fix_seen", np.bool_),  # a fix has arrived (for any estimator)
        ("after_fix_pos_sq", np.float64),  # tracking sums from the first arrival on
        ("after_fix_samples", np.float64),
    ]
)
"""Running figures of merit of a run: sums of squares (m², rad²), maxima and final values of
the tracking error (true - reference) and the estimation error (estimate - true) at every
position-loop sample; the largest estimate jump (m) between servo samples, with the previous
estimate and true pose it is measured from; the tracking sums from the first fix arrival on
(whatever the estimator does with it: the same window for every estimator; 0 when no fix
arrives)."""


# --------------------------------------------------------------------------- the log

LOG_POSE_COLUMNS = (
    ("t", "s"),
    ("x_ref", "m"),
    ("y_ref", "m"),
    ("theta_ref", "rad"),
    ("x_true", "m"),
    ("y_true", "m"),
    ("theta_true", "rad"),
    ("x_est", "m"),
    ("y_est", "m"),
    ("theta_est", "rad"),
)
"""The log's leading columns (name, unit): time, then reference, true and estimated pose
(world frame)."""


class Wheel(IntEnum):
    """Per-wheel columns of the log, in order within each wheel's group."""

    W = 0
    """Wheel rate, rad/s."""
    W_REF = 1
    """Wheel-rate reference, rad/s."""
    TAU = 2
    """Torque, N·m."""
    SLIP = 3
    """True slip rate over the step (dimensionless)."""
    KAPPA = 4
    """Effective-radius factor in use (dimensionless)."""


_WHEEL_COLUMNS = {
    Wheel.W: ("w{i}", "rad/s"),
    Wheel.W_REF: ("w{i}_ref", "rad/s"),
    Wheel.TAU: ("tau{i}", "N·m"),
    Wheel.SLIP: ("slip{i}", "1"),
    Wheel.KAPPA: ("kappa{i}", "1"),
}

LOG_CORRECTION_COLUMNS = (
    ("c_x", "m"),
    ("c_y", "m"),
    ("c_theta", "rad"),
)
"""The log's last columns (name, unit): the symptomatic correction c of the rectifier family
(estimate = odometry pose + c, world frame); 0 for estimators without one."""

LOG_ENCODER_COLUMNS = tuple((f"enc{i}", "rad") for i in range(1, 5))
"""The log's encoder columns (name, unit), after the correction: each wheel's encoder reading
as the controller was handed it at the sample (quantised, noisy, with the encoder faults;
before its step check), FL, FR, RL, RR."""

WHEEL_STRIDE = len(Wheel)
"""Columns per wheel group: wheel c's field f is column Log.WHEELS + WHEEL_STRIDE·c + f."""

_CORRECTION_START = len(LOG_POSE_COLUMNS) + 4 * WHEEL_STRIDE
_ENCODER_START = _CORRECTION_START + len(LOG_CORRECTION_COLUMNS)

Log = IntEnum(
    "Log",
    [(name.upper(), i) for i, (name, _) in enumerate(LOG_POSE_COLUMNS)]
    + [("WHEELS", len(LOG_POSE_COLUMNS))]
    + [(name.upper(), _CORRECTION_START + i) for i, (name, _) in enumerate(LOG_CORRECTION_COLUMNS)]
    + [("ENC", _ENCODER_START)],
)
"""Column index of each leading log column; ``Log.WHEELS`` is where wheel 1's group starts;
``Log.C_X`` .. ``Log.C_THETA`` the correction after the wheel groups; ``Log.ENC`` wheel 1's
encoder reading (wheel c's is ``Log.ENC + c``)."""
Log.__doc__ = (
    "Column indices of the log (leading columns; wheel groups from ``WHEELS``; then the "
    "correction ``C_X``, ``C_Y``, ``C_THETA``; then the encoder readings from ``ENC``)."
)

LOG_COLUMNS: list[str] = (
    [n for n, _ in LOG_POSE_COLUMNS]
    + [_WHEEL_COLUMNS[f][0].format(i=i) for i in range(1, 5) for f in Wheel]
    + [n for n, _ in LOG_CORRECTION_COLUMNS]
    + [n for n, _ in LOG_ENCODER_COLUMNS]
)
"""Columns of log.csv, in order (SI units, world frame; wheels FL, FR, RL, RR)."""

LOG_UNITS: dict[str, str] = (
    dict(LOG_POSE_COLUMNS)
    | {_WHEEL_COLUMNS[f][0].format(i=i): _WHEEL_COLUMNS[f][1] for i in range(1, 5) for f in Wheel}
    | dict(LOG_CORRECTION_COLUMNS)
    | dict(LOG_ENCODER_COLUMNS)
)
"""Unit of every log column ("1": dimensionless)."""

_WHEEL_NAMES = ("front-left", "front-right", "rear-left", "rear-right")
_POSE_MEANINGS = {
    "ref": "reference pose",
    "true": "true pose (the plant's)",
    "est": "estimated pose (what the position loop uses)",
}
_AXIS_MEANINGS = {
    "x": "{what}, world x",
    "y": "{what}, world y",
    "theta": "{what}, heading (counter-clockwise from world +x, continuous: not wrapped)",
}
_WHEEL_MEANINGS = {
    Wheel.W: "wheel {i} ({name}) rate (the plant's)",
    Wheel.W_REF: "wheel {i} ({name}) rate reference from the position loop",
    Wheel.TAU: "wheel {i} ({name}) torque commanded by the servo (before drive faults)",
    Wheel.SLIP: "wheel {i} ({name}) true slip rate s (contact speed = (1 - s) R_w rate)",
    Wheel.KAPPA: "wheel {i} ({name}) effective-radius factor kappa = 1 - beta in use",
}


def _pose_meaning(name: str) -> str:
    if name == "t":
        return "time since the start of the run"
    axis, _, kind = name.partition("_")
    return _AXIS_MEANINGS[axis].format(what=_POSE_MEANINGS[kind])


LOG_MEANINGS: dict[str, str] = (
    {n: _pose_meaning(n) for n, _ in LOG_POSE_COLUMNS}
    | {
        _WHEEL_COLUMNS[f][0].format(i=i): _WHEEL_MEANINGS[f].format(i=i, name=_WHEEL_NAMES[i - 1])
        for i in range(1, 5)
        for f in Wheel
    }
    | {
        f"c_{q}": f"symptomatic correction c, {q.replace('theta', 'heading')} (estimate = "
        "odometry + c; 0 for estimators without one)"
        for q in ("x", "y", "theta")
    }
    | {
        f"enc{i}": f"wheel {i} ({_WHEEL_NAMES[i - 1]}) encoder reading as the controller took it "
        "(quantised, noisy, with encoder faults; before its step check)"
        for i in range(1, 5)
    }
)
"""What every log column is (one line each; the unit is :data:`LOG_UNITS`)."""

LOG_WIDTH = len(LOG_COLUMNS)


def wheel_column(wheel: int, field: Wheel) -> int:
    """Log column of ``field`` of wheel ``wheel`` (0-based, FL, FR, RL, RR)."""
    return Log.WHEELS + WHEEL_STRIDE * wheel + field
