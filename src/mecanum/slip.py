"""Wheel-floor slip profiles s_i(t), as data.

Slip acts between wheel and floor only (the design's "kinematic slip"): the contact speed of
wheel i is (1 - s_i(t))·R_w·theta_dot_i. s > 0 makes the vehicle fall short of what the
encoders say; every value must lie in (-1, 1).

Every profile is one :class:`SlipProfile`: a piecewise-linear table of breakpoints (held
constant before the first and after the last; two rows at the same time make a step) plus a
per-wheel sine term. Constant, table, sine, step and the seeded Ornstein-Uhlenbeck process
all compile to that one form, which the simulator core evaluates with :func:`slip_at`.

A profile also carries the floor's *field*: body-frame ``lateral`` and ``yaw`` losses (the
true twist is diag(1, 1 - lateral, 1 - yaw)·R_w·J^+·diag(1 - s)·theta_dot), a ``reverse``
slip per wheel for a wheel turning backwards, and :class:`Patch` regions where the wheels on
them take the patch's slip; :func:`floor_slip` evaluates it per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _checks
from ._jit import njit
from .errors import MecanumError


@dataclass(frozen=True)
class SlipProfile:
    """s(t) = table(t) + amplitude·sin(2·pi·t/period + phase), per wheel (FL, FR, RL, RR).

    ``times`` (K,) s non-decreasing; ``values`` (K, 4) dimensionless; ``amplitude``,
    ``period`` (s) and ``phase`` (rad) of shape (4,). A wheel with zero amplitude has no sine
    term (its period is ignored).
    """

    times: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    lateral: float = 0.0
    """Body-frame loss of the lateral speed (the true v_y is scaled by 1 - lateral)."""
    yaw: float = 0.0
    """Body-frame loss of the yaw rate (the true omega is scaled by 1 - yaw)."""
    reverse: np.ndarray | None = None
    """(4,) slip of each wheel while it turns backwards (None: the profile's value)."""
    patches: tuple[Patch, ...] = ()
    """Floor patches: a wheel whose contact point lies inside one takes its slip."""

    def __post_init__(self) -> None:
        t = _checks.array("slip.times", self.times, (None,))
        v = _checks.array("slip.values", self.values, (t.shape[0], 4))
        if t.shape[0] == 0:
            raise MecanumError("slip.times: expected at least one breakpoint, got none")
        if np.any(t[1:] < t[:-1]):
            raise MecanumError("slip.times: expected non-decreasing breakpoint times")
        amp = _checks.array("slip.amplitude", self.amplitude, (4,))
        per = _checks.array("slip.period", self.period, (4,))
        ph = _checks.array("slip.phase", self.phase, (4,))
        if np.any((amp != 0.0) & (per <= 0.0)):
            raise MecanumError("slip.period: expected a positive period for every sine term")
        with np.errstate(all="ignore"):
            peak = np.max(np.abs(v), axis=0) + np.abs(amp)
        if np.any(~(peak < 1.0)):
            i = int(np.argmax(peak))
            raise MecanumError(
                f"slip.values, slip.amplitude: expected |s| < 1 on every wheel, wheel {i + 1} "
                f"reaches {peak[i]:.3g}"
            )
        for name in ("lateral", "yaw"):
            _checks.in_range(f"slip.{name}", getattr(self, name), -1.0, 1.0, closed=False)
            object.__setattr__(self, name, float(getattr(self, name)))
        rev = None
        if self.reverse is not None:
            rev = _checks.array("slip.reverse", self.reverse, (4,))
            if np.any(np.abs(rev) >= 1.0):
                raise MecanumError(f"slip.reverse: expected |s| < 1, got {rev.tolist()}")
        patches = tuple(self.patches)
        for i, patch in enumerate(patches):
            if not isinstance(patch, Patch):
                raise MecanumError(f"slip.patch[{i}]: expected a Patch, got {patch!r}")
        object.__setattr__(self, "patches", patches)
        for name, arr in (
            ("times", t),
            ("values", v),
            ("amplitude", amp),
            ("period", per),
            ("phase", ph),
            ("reverse", rev),
        ):
            if arr is None:
                continue
            arr = np.ascontiguousarray(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def at(self, t: object) -> np.ndarray:
        """Slip rates at time(s) t (s): shape (4,) for a float, (N, 4) for an array."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((ts.shape[0], 4))
        for k in range(ts.shape[0]):
            slip_at(self.table, float(ts[k]), out[k])
        return out[0] if np.ndim(t) == 0 else out

    @property
    def is_none(self) -> bool:
        """No slip anywhere: zero profile, no field."""
        return (
            not np.any(self.values)
            and not np.any(self.amplitude)
            and self.lateral == 0.0
            and self.yaw == 0.0
            and (self.reverse is None or not np.any(self.reverse))
            and not self.patches
        )

    @property
    def body_scale(self) -> tuple[float, float, float]:
        """(1, 1 - lateral, 1 - yaw): the body-frame scale of the true twist."""
        return (1.0, 1.0 - self.lateral, 1.0 - self.yaw)

    @property
    def table(self) -> SlipTable:
        """The profile as the record the compiled core takes."""
        rev = np.full(4, np.nan) if self.reverse is None else np.array(self.reverse, float)
        n = len(self.patches)
        geom, wheels, slip = np.zeros((n, 5)), np.zeros((n, 4)), np.zeros(n)
        for k, p in enumerate(self.patches):
            geom[k], wheels[k], slip[k] = p.geometry_row(), p.wheel_mask(), p.slip
        return SlipTable(
            self.times,
            self.values,
            self.amplitude,
            self.period,
            self.phase,
            rev,
            geom,
            wheels,
            slip,
        )


@dataclass(frozen=True)
class Patch:
    """A region of the floor with its own slip: a ``box`` (xmin, ymin, xmax, ymax) m or a
    circle of ``radius`` m around ``center`` (x, y) m, world frame; ``wheels`` (1-based, FL
    FR RL RR) it applies to; ``slip`` in (-1, 1)."""

    slip: float
    box: tuple[float, float, float, float] | None = None
    center: tuple[float, float] | None = None
    radius: float | None = None
    wheels: tuple[int, ...] = (1, 2, 3, 4)

    def __post_init__(self) -> None:
        _checks.in_range("slip.patch.slip", self.slip, -1.0, 1.0, closed=False)
        if (self.box is None) == (self.center is None):
            raise MecanumError("slip.patch: expected either box or center and radius")
        if self.box is not None:
            b = _checks.array("slip.patch.box", self.box, (4,))
            if not (b[0] < b[2] and b[1] < b[3]):
                raise MecanumError(
                    f"slip.patch.box: expected [xmin, ymin, xmax, ymax] with xmin < xmax "
                    f"and ymin < ymax, got {b.tolist()}"
                )
            if self.radius is not None:
                raise MecanumError("slip.patch.radius: only with center, not with box")
            object.__setattr__(self, "box", tuple(float(x) for x in b))
        else:
            c = _checks.array("slip.patch.center", self.center, (2,))
            if self.radius is None:
                raise MecanumError("slip.patch.radius: missing (expected with center), m")
            _checks.positive("slip.patch.radius", self.radius)
            object.__setattr__(self, "center", tuple(float(x) for x in c))
        wheels = tuple(self.wheels)
        if not wheels or any(
            isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 1 <= w <= 4
            for w in wheels
        ):
            raise MecanumError(f"slip.patch.wheels: expected wheel numbers 1-4, got {wheels!r}")
        object.__setattr__(self, "wheels", tuple(int(w) for w in wheels))

    def geometry_row(self) -> np.ndarray:
        """[0, xmin, ymin, xmax, ymax] for a box, [1, cx, cy, radius, 0] for a circle."""
        if self.box is not None:
            return np.array([0.0, *self.box])
        return np.array([1.0, *self.center, float(self.radius), 0.0])

    def wheel_mask(self) -> np.ndarray:
        """(4,) 1.0 for each wheel the patch applies to."""
        m = np.zeros(4)
        m[[w - 1 for w in self.wheels]] = 1.0
        return m


class SlipTable(NamedTuple):
    """A :class:`SlipProfile`'s arrays, as the compiled core takes them: the time profile,
    ``reverse`` (4,) (NaN: the profile's value), the patches' ``patch_geom`` (P, 5) (see
    :meth:`Patch.geometry_row`), ``patch_wheels`` (P, 4) and ``patch_slip`` (P,)."""

    times: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    reverse: np.ndarray
    patch_geom: np.ndarray
    patch_wheels: np.ndarray
    patch_slip: np.ndarray


@njit
def slip_at(table, t, out):
    """Evaluate a slip table (:class:`SlipTable`) at time t (s) into ``out`` (4,)."""
    times, values, amplitude, period, phase = (
        table.times,
        table.values,
        table.amplitude,
        table.period,
        table.phase,
    )
    k = times.shape[0]
    # last breakpoint with times[j] <= t (binary search); a step is two rows at one time
    lo, hi = 0, k
    while lo < hi:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid + 1
        else:
            hi = mid
    j = lo - 1
    for i in range(4):
        if j < 0:
            s = values[0, i]
        elif j >= k - 1:
            s = values[k - 1, i]
        else:
            dt = times[j + 1] - times[j]
            w = (t - times[j]) / dt if dt > 0.0 else 1.0
            s = values[j, i] + w * (values[j + 1, i] - values[j, i])
        if amplitude[i] != 0.0:
            s += amplitude[i] * math.sin(2.0 * math.pi * t / period[i] + phase[i])
        out[i] = s


@njit
def floor_slip(table, t, pose, wheel_xy, q, q0, out):
    """The slip of each wheel over the step starting at t (s), into ``out`` (4,).

    The profile's value, replaced by ``reverse`` for a wheel turning backwards (its rate
    q[q0 + i] < 0 at the start of the step), replaced by the slip of the last patch that
    contains the wheel's contact point (world position of its body position wheel_xy[i]
    (4, 2) m at the vehicle ``pose`` (3,)) and applies to it.
    """
    slip_at(table, t, out)
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    geom = table.patch_geom
    for i in range(4):
        if q[q0 + i] < 0.0 and not math.isnan(table.reverse[i]):
            out[i] = table.reverse[i]
        if geom.shape[0] == 0:
            continue
        wx = pose[0] + c * wheel_xy[i, 0] - s * wheel_xy[i, 1]
        wy = pose[1] + s * wheel_xy[i, 0] + c * wheel_xy[i, 1]
        for k in range(geom.shape[0]):
            if table.patch_wheels[k, i] < 0.5:
                continue
            if geom[k, 0] < 0.5:
                inside = geom[k, 1] <= wx <= geom[k, 3] and geom[k, 2] <= wy <= geom[k, 4]
            else:
                dx = wx - geom[k, 1]
                dy = wy - geom[k, 2]
                inside = dx * dx + dy * dy <= geom[k, 3] * geom[k, 3]
            if inside:
                out[i] = table.patch_slip[k]


_ZERO4 = (0.0, 0.0, 0.0, 0.0)


def _four(name: str, value: object) -> np.ndarray:
    return _checks.array(name, value, (4,))


def _below_one(name: str, values: np.ndarray, what: str = "") -> None:
    """Refuse, naming ``name``, slip rates (rows of 4) whose magnitude reaches 1."""
    with np.errstate(all="ignore"):
        bad = ~(np.abs(values) < 1.0)
    if bad.any():
        row, wheel = (int(i) for i in np.argwhere(bad.reshape(-1, 4))[0])
        at = f" row {row + 1}" if values.ndim > 1 and values.shape[0] > 1 else ""
        x = float(values.reshape(-1, 4)[row, wheel])
        raise MecanumError(
            f"{name}: expected |s| < 1{what} on every wheel,{at} wheel {wheel + 1} is {x:.3g}"
        )


def none() -> SlipProfile:
    """No slip on any wheel."""
    return constant(_ZERO4)


def constant(values: object) -> SlipProfile:
    """Constant slip rates (4,) per wheel."""
    v = _four("slip.values", values)
    _below_one("slip.values", v)
    return SlipProfile(np.zeros(1), v[None, :], np.zeros(4), np.ones(4), np.zeros(4))


def table(rows: object) -> SlipProfile:
    """Piecewise-linear slip from rows (t, s1, s2, s3, s4); two rows at one t make a step."""
    r = _checks.array("slip.table", rows, (None, 5))
    if r.shape[0] == 0:
        raise MecanumError("slip.table: expected at least one row (t, s1, s2, s3, s4), got none")
    t = r[:, 0]
    back = np.flatnonzero(t[1:] < t[:-1])
    if back.size:
        k = int(back[0]) + 1
        raise MecanumError(
            f"slip.table: expected non-decreasing times (the first column), row {k + 1} at "
            f"{t[k]:.6g} s comes after row {k} at {t[k - 1]:.6g} s"
        )
    _below_one("slip.table", r[:, 1:])
    return SlipProfile(r[:, 0], r[:, 1:], np.zeros(4), np.ones(4), np.zeros(4))


def sine(offset: object, amplitude: object, period: object, phase: object = _ZERO4) -> SlipProfile:
    """s_i(t) = offset_i + amplitude_i·sin(2·pi·t/period_i + phase_i)."""
    off = _four("slip.offset", offset)
    per = _four("slip.period", period)
    if np.any(per <= 0.0):
        raise MecanumError(f"slip.period: expected positive periods (s), got {per.tolist()}")
    amp = _four("slip.amplitude", amplitude)
    with np.errstate(all="ignore"):
        peak = np.abs(off) + np.abs(amp)
    _below_one("slip.offset, slip.amplitude", peak, " (|offset| + |amplitude|)")
    return SlipProfile(
        np.zeros(1),
        off[None, :],
        amp,
        per,
        _four("slip.phase", phase),
    )


def step(time: float, before: object, after: object) -> SlipProfile:
    """Slip ``before`` (4,) until ``time`` s, ``after`` (4,) from then on."""
    t = _checks.nonnegative("slip.time", time)
    b, a = _four("slip.before", before), _four("slip.after", after)
    _below_one("slip.before", b)
    _below_one("slip.after", a)
    return SlipProfile(np.array([t, t]), np.vstack([b, a]), np.zeros(4), np.ones(4), np.zeros(4))


def random_ou(
    mean: object,
    sigma: object,
    time_constant: float,
    duration: float,
    seed: int,
    low: float = -0.2,
    high: float = 0.3,
    sample_period: float = 0.01,
) -> SlipProfile:
    """A seeded Ornstein-Uhlenbeck slip process per wheel, clipped to [low, high].

    ds = -(s - mean)/time_constant·dt + sigma·sqrt(2/time_constant)·dW, so ``sigma`` is the
    stationary standard deviation. Sampled exactly every ``sample_period`` s over
    ``duration`` s and interpolated linearly in between.
    """
    mu, sd = _four("slip.mean", mean), _four("slip.sigma", sigma)
    if np.any(sd < 0.0):
        raise MecanumError(f"slip.sigma: expected standard deviations >= 0, got {sd.tolist()}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise MecanumError(f"slip.seed: expected an integer >= 0, got {_checks.show(seed)}")
    tau = _checks.positive("slip.time_constant", time_constant)
    dur = _checks.positive("slip.duration", duration)
    dt = _checks.positive("slip.sample_period", sample_period)
    lo = _checks.in_range("slip.low", low, -1.0, 1.0, closed=False)
    hi = _checks.in_range("slip.high", high, -1.0, 1.0, closed=False)
    if not lo < hi:
        raise MecanumError(f"slip.low/high: expected low < high, got {lo}, {hi}")
    rng = np.random.default_rng(seed)
    n = math.ceil(dur / dt) + 1
    a = math.exp(-dt / tau)
    q = sd * math.sqrt(1.0 - a * a)
    s = np.empty((n, 4))
    s[0] = mu
    noise = rng.standard_normal((n - 1, 4))
    for k in range(1, n):
        s[k] = mu + a * (s[k - 1] - mu) + q * noise[k - 1]
    return table(np.column_stack([np.arange(n) * dt, np.clip(s, lo, hi)]))


SCENARIOS = ("none", "constant", "uneven", "varying")


def scenario(name: str) -> SlipProfile:
    """The named slip scenarios of the benchmark (the paper's Fig. 13 and Fig. 14).

    ``constant``: s = 0.05 on every wheel. ``uneven``: (0.05, 0.08, 0.03, 0.06).
    ``varying``: s1 0.02 ramping to 0.06 from 10 s to 20 s; s2 = 0.04 + 0.02·sin(2·pi·t/20 s);
    s3 0.03 stepping to 0.06 at 25 s; s4 0.04.
    """
    if name == "none":
        return none()
    if name == "constant":
        return constant((0.05, 0.05, 0.05, 0.05))
    if name == "uneven":
        return constant((0.05, 0.08, 0.03, 0.06))
    if name == "varying":
        rows = np.array(
            [
                [0.0, 0.02, 0.04, 0.03, 0.04],
                [10.0, 0.02, 0.04, 0.03, 0.04],
                [20.0, 0.06, 0.04, 0.03, 0.04],
                [25.0, 0.06, 0.04, 0.03, 0.04],
                [25.0, 0.06, 0.04, 0.06, 0.04],
            ]
        )
        return SlipProfile(
            rows[:, 0],
            rows[:, 1:],
            np.array([0.0, 0.02, 0.0, 0.0]),
            np.array([1.0, 20.0, 1.0, 1.0]),
            np.zeros(4),
        )
    raise MecanumError(f"slip.kind: expected one of {', '.join(SCENARIOS)}, got {name!r}")
