"""Input checks shared by every public entry point (one helper, one message style)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .errors import MecanumError

SHOWN_CHARS = 80
"""A value quoted in a message is cut to about this many characters."""


MAX_RUNS = 1_000_000
"""Most runs one command may plan: rows of a sweep, runs of a tune, values of one axis.
Refused from the sizes before anything is built."""


def short_int(n: int) -> str:
    """An integer in at most about 24 characters: ``123,456`` or ``1.0e+20`` (a message
    never prints a 20-digit number whole)."""
    if abs(n) < 10**15:
        return f"{n:,}"
    try:
        return f"{float(n):.1e}"
    except OverflowError:  # beyond a float
        return "more than 1e308" if n > 0 else "less than -1e308"


def show(value: object, limit: int = 0) -> str:
    """``repr(value)`` cut to about ``limit`` (default :data:`SHOWN_CHARS`) characters (a
    message never echoes a whole huge value): ``'xxxx...' (1000000 characters)``."""
    limit = limit or SHOWN_CHARS
    try:
        text = repr(value)
    except Exception:  # pragma: no cover - a repr that fails
        text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[: max(limit - 20, 8)]}... ({len(text)} characters)"


def _num(x: float) -> str:
    """A range limit as short as it stays exact: 0.001, 1e+09, 2147483648."""
    text = f"{x:g}"
    if float(text) != x:
        text = str(int(x)) if float(x).is_integer() else repr(float(x))
    return text


def bounded(name: str, value: object, lo: float, hi: float, unit: str = "") -> float:
    """Return ``value`` as a finite float in the physical range [lo, hi], or raise naming
    ``name`` (a sign error first: ``expected a positive number`` when ``lo > 0``, ``expected
    a number >= 0`` when ``lo == 0``, as :func:`positive` and :func:`nonnegative`)."""
    v = finite(name, value)
    if lo > 0.0 and v <= 0.0:
        raise MecanumError(f"{name}: expected a positive number, got {show(value)}")
    if lo == 0.0 and v < 0.0:
        raise MecanumError(f"{name}: expected a number >= 0, got {show(value)}")
    if not lo <= v <= hi:
        u = f" {unit}" if unit else ""
        raise MecanumError(
            f"{name}: expected a value in [{_num(lo)}, {_num(hi)}]{u}, got {show(value)}"
        )
    return v


def integer(name: str, value: object, lo: int, hi: int) -> int:
    """Return ``value`` as an int in [lo, hi] (booleans are not integers), or raise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise MecanumError(f"{name}: expected an integer, got {show(value)}")
    v = int(value)
    if not lo <= v <= hi:
        raise MecanumError(f"{name}: expected an integer in [{lo}, {hi}], got {show(value)}")
    return v


def positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0, or raise naming ``name``."""
    v = finite(name, value)
    if v <= 0.0:
        raise MecanumError(f"{name}: expected a positive number, got {show(value)}")
    return v


def nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a finite float >= 0, or raise naming ``name``."""
    v = finite(name, value)
    if v < 0.0:
        raise MecanumError(f"{name}: expected a number >= 0, got {show(value)}")
    return v


def finite(name: str, value: object) -> float:
    """Return ``value`` as a finite float, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise MecanumError(f"{name}: expected a number, got {show(value)}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range (10**400)
        v = math.inf
    if not math.isfinite(v):
        raise MecanumError(f"{name}: expected a finite number, got {show(value)}")
    return v


def in_range(name: str, value: object, lo: float, hi: float, *, closed: bool = True) -> float:
    """Return ``value`` as a float in [lo, hi] (or (lo, hi) when ``closed`` is False)."""
    v = finite(name, value)
    ok = (lo <= v <= hi) if closed else (lo < v < hi)
    if not ok:
        br = ("[", "]") if closed else ("(", ")")
        raise MecanumError(
            f"{name}: expected a value in {br[0]}{lo}, {hi}{br[1]}, got {show(value)}"
        )
    return v


def numbers(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 array, or a :class:`MecanumError` naming ``name`` for what is
    not numbers: strings (numpy turned "1" into 1.0), booleans, complex numbers (their
    imaginary part was dropped with a warning), objects, integers beyond the float range.
    Non-finite values pass (the caller decides). Cheap: it runs on every controller tick."""
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf":
            raise TypeError
        return a.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError):
        raise MecanumError(f"{name}: expected numbers, got {show(value)}") from None


def array(name: str, value: object, shape: Sequence[int | None]) -> np.ndarray:
    """Return ``value`` as a finite float64 array of exactly ``shape`` (None = any length
    on that axis); :func:`trailing` accepts leading batch axes."""
    a = numbers(name, value)
    if a.ndim != len(shape) or any(
        s is not None and s != n for s, n in zip(shape, a.shape, strict=False)
    ):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape)
        want += ",)" if len(shape) == 1 else ")"
        raise MecanumError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MecanumError(f"{name}: expected finite values, got {show(a.tolist())}")
    return a


def trailing(name: str, value: object, n: int) -> np.ndarray:
    """Return ``value`` as a finite float64 array whose last axis has length ``n``.

    Any number of leading (batch) axes is accepted.
    """
    a = numbers(name, value)
    if a.ndim == 0 or a.shape[-1] != n:
        raise MecanumError(f"{name}: expected a last axis of length {n}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MecanumError(f"{name}: expected finite values")
    return a


def multiple_of(name: str, period_s: float, base_s: float, base_name: str) -> int:
    """Return period_s / base_s as an int >= 1, or raise if it is not an integer multiple."""
    ratio = period_s / base_s
    if not math.isfinite(ratio):
        raise MecanumError(
            f"{name}: expected an integer multiple of {base_name} ({base_s} s), got {period_s} s"
        )
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise MecanumError(
            f"{name}: expected an integer multiple of {base_name} ({base_s} s), got {period_s} s"
        )
    return int(n)


def kappa_bounds(section: str, kappa_min: object, kappa_max: object) -> None:
    """The range an effective-radius factor is kept in: 0 < kappa_min < 1 < kappa_max."""
    lo = positive(f"{section}.kappa_min", kappa_min)
    hi = positive(f"{section}.kappa_max", kappa_max)
    if not lo < 1.0 < hi:
        raise MecanumError(
            f"{section}.kappa_min/kappa_max: expected kappa_min < 1 < kappa_max, got {lo}, {hi}"
        )
    bounded(f"{section}.kappa_min", lo, 0.01, 1.0)
    bounded(f"{section}.kappa_max", hi, 1.0, 100.0)


POSE_BOUND = 1e6
"""|x|, |y| of a pose from outside (a fix, a given or reset pose) above this (m: a thousand
kilometres) are out of range (a re-anchor onto 1e200 m made the Kalman filter NaN for good)."""

HEADING_BOUND = 1e9
"""|theta| of such a pose above this (rad) is out of range, as for wheel angles."""


def pose_in_range(p) -> bool:
    """Whether the pose p (3,) (m, m, rad) is finite and within :data:`POSE_BOUND` and
    :data:`HEADING_BOUND` (NaN fails every comparison)."""
    return bool(abs(p[0]) <= POSE_BOUND and abs(p[1]) <= POSE_BOUND and abs(p[2]) <= HEADING_BOUND)


def plain_value(value: object) -> object:
    """``value`` with numpy scalars and arrays as the Python numbers and lists a scenario
    file gives (``np.arange(3)`` as an axis: its int64 seeds were refused as "not an
    integer")."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return type(value)(plain_value(v) for v in value)
    return value


def axis_values(where: str, values: object) -> list[object]:
    """An axis's values as a list (numpy values made plain), or a :class:`MecanumError`
    naming ``where`` for a string or a single value (a string's characters are no values)."""
    if isinstance(values, str | bytes | Mapping) or not isinstance(values, Iterable):
        raise MecanumError(
            f"{where}: expected a list of values, got {show(values)}"
            + (f" (for one value: [{values!r}])" if not isinstance(values, Mapping) else "")
        )
    return [plain_value(v) for v in values]
