"""Reference trajectories r(t) = [x_r, y_r, theta_r] and their rates r_dot(t).

Frames and units: world frame, x and y in the floor plane (m), heading theta (rad)
counter-clockwise from +x; time in s. Headings are continuous (never wrapped): a turn from
180 deg to 360 deg runs from pi to 2*pi.

A trajectory is a sequence of moves that follow each other without pause:

* :class:`PathMove` - a path of :class:`Line` and :class:`Arc` pieces travelled with one
  rest-to-rest trapezoid speed profile over the whole path length, heading either tangent to
  the path or held constant;
* :class:`RotateMove` - an in-place rotation with a rest-to-rest trapezoid in angle;
* :class:`Jump` - a zero-duration jump of the reference (used by :func:`step`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import array, bounded, finite, nonnegative, positive, show
from .errors import MecanumError
from .params import RANGES

Pose = tuple[float, float, float]
"""(x [m], y [m], theta [rad]) in the world frame."""

_JOIN_TOL = 1e-9  # m: largest gap allowed between consecutive pieces / moves

EXTENT = 1e6
"""Largest coordinate (m), heading or sweep (rad) of a pose or move, in absolute value."""


def _bounded_array(name: str, value: object, n: int, unit: str) -> np.ndarray:
    """A finite array of ``n`` values, each within +-EXTENT."""
    a = array(name, value, (n,))
    for i, v in enumerate(a):
        bounded(f"{name}[{i}]", float(v), -EXTENT, EXTENT, unit)
    return a


@dataclass(frozen=True)
class Limits:
    """Speed and acceleration limits of the reference (all > 0).

    v_max [m/s] and a_max [m/s^2] shape path moves; omega_max [rad/s] and
    alpha_max [rad/s^2] shape in-place rotations.
    """

    v_max: float = 0.4
    a_max: float = 0.2
    omega_max: float = 0.5
    alpha_max: float = 0.5

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "omega_max", "alpha_max"):
            lo, hi, unit = RANGES[f"trajectory.{name}"]
            value = bounded(f"Limits.{name}", getattr(self, name), lo, hi, unit)
            object.__setattr__(self, name, value)


DEFAULT_LIMITS = Limits()
"""The benchmark limits: 0.4 m/s, 0.2 m/s^2, 0.5 rad/s, 0.5 rad/s^2."""


# --------------------------------------------------------------------------- profile


def trapezoid(
    t: float | np.ndarray, distance: float, v_max: float, a_max: float
) -> tuple[Any, Any, float]:
    """Rest-to-rest trapezoid profile: ``(position, velocity, duration)`` at time(s) ``t``.

    Accelerates at ``a_max`` to ``v_max``, cruises, decelerates at ``a_max`` to rest after
    covering ``distance`` (>= 0). When ``distance`` is too short to reach ``v_max`` the profile
    is triangular (peak ``sqrt(distance * a_max)``). Before t = 0 it is at 0, after the
    duration at ``distance``, both with zero velocity. Units are whatever ``distance`` is in
    (m or rad) per s. ``t`` may be a float (floats returned) or an array (arrays of the same
    shape returned). Zero distance gives zero duration.
    """
    d = nonnegative("distance", distance)
    v = positive("v_max", v_max)
    a = positive("a_max", a_max)
    tt = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(tt)):
        raise MecanumError(f"t: expected finite times, got {t!r}")
    if v * v / a >= d:  # triangular: never reaches v_max
        t_acc = math.sqrt(d / a)
        v_peak = a * t_acc
        t_cruise = 0.0
    else:
        t_acc = v / a
        v_peak = v
        t_cruise = (d - v * t_acc) / v
    duration = 2.0 * t_acc + t_cruise
    tc = np.clip(tt, 0.0, duration)
    t_dec = t_acc + t_cruise  # start of deceleration
    acc, cruise = tc < t_acc, tc < t_dec
    pos = np.where(
        acc,
        0.5 * a * tc**2,
        np.where(
            cruise, 0.5 * v_peak * t_acc + v_peak * (tc - t_acc), d - 0.5 * a * (duration - tc) ** 2
        ),
    )
    vel = np.where(acc, a * tc, np.where(cruise, v_peak, a * (duration - tc)))
    if d == 0.0:
        pos, vel = np.zeros_like(tc), np.zeros_like(tc)
    if tt.ndim == 0:
        return float(pos), float(vel), duration
    return pos, vel, duration


# --------------------------------------------------------------------------- path pieces


@dataclass(frozen=True)
class Line:
    """Straight piece from ``start`` to ``end`` (world (x, y), m)."""

    start: tuple[float, float]
    end: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", tuple(array("Line.start", self.start, (2,)).tolist()))
        object.__setattr__(self, "end", tuple(array("Line.end", self.end, (2,)).tolist()))

    @property
    def length(self) -> float:
        """Length (m)."""
        return math.dist(self.start, self.end)

    @property
    def start_tangent(self) -> float:
        """Direction of travel (rad, in (-pi, pi]); 0 for a zero-length line."""
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])

    @property
    def turn(self) -> float:
        """Change of tangent direction along the piece (rad): 0."""
        return 0.0

    def _geometry(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy (N, 2) [m], tangent turn since start (N,) [rad], curvature (N,) [1/m]) at s."""
        p0, p1 = np.asarray(self.start), np.asarray(self.end)
        length = self.length
        frac = s / length if length > 0.0 else np.zeros_like(s)
        xy = p0 + frac[:, None] * (p1 - p0)
        zero = np.zeros_like(s)
        return xy, zero, zero


@dataclass(frozen=True)
class Arc:
    """Circular piece: ``center`` (x, y) [m], ``radius`` [m] > 0, ``start_angle`` [rad] of the
    start point seen from the centre, ``sweep`` [rad] (positive = turning left / CCW)."""

    center: tuple[float, float]
    radius: float
    start_angle: float
    sweep: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", tuple(array("Arc.center", self.center, (2,)).tolist()))
        object.__setattr__(self, "radius", positive("Arc.radius", self.radius))
        object.__setattr__(self, "start_angle", finite("Arc.start_angle", self.start_angle))
        object.__setattr__(self, "sweep", finite("Arc.sweep", self.sweep))

    @property
    def _sign(self) -> float:
        return 1.0 if self.sweep >= 0.0 else -1.0

    @property
    def length(self) -> float:
        """Length (m)."""
        return self.radius * abs(self.sweep)

    @property
    def start(self) -> tuple[float, float]:
        """Start point (x, y) [m]."""
        c, r, a = self.center, self.radius, self.start_angle
        return (c[0] + r * math.cos(a), c[1] + r * math.sin(a))

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y) [m]."""
        c, r, a = self.center, self.radius, self.start_angle + self.sweep
        return (c[0] + r * math.cos(a), c[1] + r * math.sin(a))

    @property
    def start_tangent(self) -> float:
        """Direction of travel at the start (rad)."""
        return self.start_angle + self._sign * math.pi / 2.0

    @property
    def turn(self) -> float:
        """Change of tangent direction along the piece (rad): the sweep."""
        return self.sweep

    def _geometry(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy (N, 2) [m], tangent turn since start (N,) [rad], curvature (N,) [1/m]) at s."""
        turn = self._sign * s / self.radius
        phi = self.start_angle + turn
        xy = np.asarray(self.center) + self.radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        return xy, turn, np.full_like(s, self._sign / self.radius)


Piece = Line | Arc


def _nearest_branch(angle: float, near: float) -> float:
    """``angle`` shifted by a multiple of 2*pi to lie within pi of ``near``."""
    return angle + 2.0 * math.pi * round((near - angle) / (2.0 * math.pi))


# --------------------------------------------------------------------------- moves


@dataclass(frozen=True)
class PathMove:
    """Line/arc ``pieces`` travelled with one rest-to-rest trapezoid (``limits.v_max``,
    ``limits.a_max``) over the whole length.

    ``heading`` is ``"tangent"`` (heading = direction of travel, continuous; rate on an arc
    is speed / radius signed by the turn) or a constant heading in rad. In tangent mode the
    starting heading is taken on the 2*pi branch nearest ``heading_near`` (rad, normally the
    heading the vehicle arrives with); if the tangent differs from the arriving heading the
    reference heading jumps at the start of the move.
    """

    pieces: tuple[Piece, ...]
    heading: str | float = "tangent"
    limits: Limits = DEFAULT_LIMITS
    heading_near: float = 0.0
    _cum: np.ndarray = field(init=False, repr=False, compare=False)
    _theta0: tuple[float, ...] = field(init=False, repr=False, compare=False)
    duration: float = field(init=False, compare=False)
    """Duration of the move (s)."""

    def __post_init__(self) -> None:
        pieces = tuple(self.pieces)
        if not pieces:
            raise MecanumError("PathMove.pieces: expected at least one Line or Arc, got ()")
        for i, p in enumerate(pieces):
            if not isinstance(p, (Line, Arc)):
                raise MecanumError(f"PathMove.pieces[{i}]: expected a Line or an Arc, got {p!r}")
            if i and math.dist(pieces[i - 1].end, p.start) > _JOIN_TOL:
                raise MecanumError(
                    f"PathMove.pieces[{i}]: expected to start where piece {i - 1} ends "
                    f"{pieces[i - 1].end}, got start {p.start}"
                )
        if isinstance(self.heading, str):
            if self.heading != "tangent":
                raise MecanumError(
                    f"PathMove.heading: expected 'tangent' or a number (rad), got {self.heading!r}"
                )
            for i, p in enumerate(pieces):
                rate = self.limits.v_max / p.radius if isinstance(p, Arc) else 0.0
                if p.length > 0.0 and rate > self.limits.omega_max:
                    raise MecanumError(
                        f"PathMove.pieces[{i}].radius: expected v_max/radius <= omega_max "
                        f"({self.limits.omega_max} rad/s) for a tangent heading, got radius "
                        f"{p.radius} m (v_max/radius = {rate} rad/s)"
                    )
        else:
            object.__setattr__(self, "heading", finite("PathMove.heading", self.heading))
        running = finite("PathMove.heading_near", self.heading_near)
        theta0 = []
        for p in pieces:  # continuous tangent direction at each piece start
            start = running if p.length == 0.0 else _nearest_branch(p.start_tangent, running)
            theta0.append(start)
            running = start + (p.turn if p.length > 0.0 else 0.0)
        lengths = [p.length for p in pieces]
        object.__setattr__(self, "pieces", pieces)
        object.__setattr__(self, "_cum", np.concatenate([[0.0], np.cumsum(lengths)]))
        object.__setattr__(self, "_theta0", tuple(theta0))
        object.__setattr__(self, "duration", self._profile(0.0)[2])

    @property
    def length(self) -> float:
        """Total path length (m)."""
        return float(self._cum[-1])

    def _profile(self, tau: float | np.ndarray) -> tuple[Any, Any, float]:
        return trapezoid(tau, self.length, self.limits.v_max, self.limits.a_max)

    def _geometry(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy (N, 2), tangent direction (N,) [rad, continuous], curvature (N,)) at s [m]."""
        j = np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self.pieces) - 1)
        xy = np.empty((s.size, 2))
        psi = np.empty(s.size)
        kappa = np.empty(s.size)
        for i, p in enumerate(self.pieces):
            m = j == i
            if m.any():
                xy[m], turn, kappa[m] = p._geometry(s[m] - self._cum[i])
                psi[m] = self._theta0[i] + turn
        return xy, psi, kappa

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r (N, 3), r_dot (N, 3)) at move-local times ``tau`` (s, 1-D array)."""
        s, v, _ = self._profile(tau)
        xy, psi, kappa = self._geometry(s)
        r = np.empty((tau.size, 3))
        r_dot = np.empty((tau.size, 3))
        r[:, :2] = xy
        r_dot[:, 0] = v * np.cos(psi)
        r_dot[:, 1] = v * np.sin(psi)
        if self.heading == "tangent":
            r[:, 2] = psi
            r_dot[:, 2] = v * kappa
        else:
            r[:, 2] = self.heading
            r_dot[:, 2] = 0.0
        return r, r_dot

    @property
    def start_pose(self) -> Pose:
        """Pose at the start of the move."""
        return tuple(self.evaluate(np.zeros(1))[0][0].tolist())

    @property
    def end_pose(self) -> Pose:
        """Pose at the end of the move."""
        return tuple(self.evaluate(np.array([self.duration]))[0][0].tolist())


@dataclass(frozen=True)
class RotateMove:
    """In-place rotation at ``point`` (x, y) [m] from ``theta_start`` to ``theta_end`` (rad,
    continuous, either direction) with a rest-to-rest trapezoid in angle
    (``limits.omega_max``, ``limits.alpha_max``)."""

    point: tuple[float, float]
    theta_start: float
    theta_end: float
    limits: Limits = DEFAULT_LIMITS
    duration: float = field(init=False, compare=False)
    """Duration of the move (s)."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "point", tuple(array("RotateMove.point", self.point, (2,)).tolist())
        )
        object.__setattr__(self, "theta_start", finite("RotateMove.theta_start", self.theta_start))
        object.__setattr__(self, "theta_end", finite("RotateMove.theta_end", self.theta_end))
        object.__setattr__(self, "duration", self._profile(0.0)[2])

    def _profile(self, tau: float | np.ndarray) -> tuple[Any, Any, float]:
        angle = abs(self.theta_end - self.theta_start)
        return trapezoid(tau, angle, self.limits.omega_max, self.limits.alpha_max)

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r (N, 3), r_dot (N, 3)) at move-local times ``tau`` (s, 1-D array)."""
        s, w, _ = self._profile(tau)
        sign = 1.0 if self.theta_end >= self.theta_start else -1.0
        r = np.empty((tau.size, 3))
        r[:, :2] = self.point
        r[:, 2] = self.theta_start + sign * s
        if self.duration > 0.0:  # land exactly on theta_end
            r[tau >= self.duration, 2] = self.theta_end
        r_dot = np.zeros((tau.size, 3))
        r_dot[:, 2] = sign * w
        return r, r_dot

    @property
    def start_pose(self) -> Pose:
        """Pose at the start of the move."""
        return (*self.point, self.theta_start)

    @property
    def end_pose(self) -> Pose:
        """Pose at the end of the move."""
        return (*self.point, self.theta_end)


@dataclass(frozen=True)
class Jump:
    """Zero-duration jump of the reference from pose ``start`` to pose ``end``."""

    start: Pose
    end: Pose
    duration: float = field(init=False, default=0.0, compare=False)
    """Duration of the move (s): 0."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", tuple(array("Jump.start", self.start, (3,)).tolist()))
        object.__setattr__(self, "end", tuple(array("Jump.end", self.end, (3,)).tolist()))

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r (N, 3), r_dot (N, 3)): the end pose at rest (the move has no interior)."""
        return np.tile(self.end, (tau.size, 1)), np.zeros((tau.size, 3))

    @property
    def start_pose(self) -> Pose:
        """Pose before the jump."""
        return self.start

    @property
    def end_pose(self) -> Pose:
        """Pose after the jump."""
        return self.end


Move = PathMove | RotateMove | Jump


# --------------------------------------------------------------------------- trajectory


@dataclass(frozen=True)
class Trajectory:
    """Moves travelled one after the other without pause, starting at t = 0 s.

    Before t = 0 the reference is the start pose at rest; after :attr:`duration` it holds the
    final pose at rest. Consecutive moves must join in position (heading may jump).
    """

    moves: tuple[Move, ...]

    def __post_init__(self) -> None:
        moves = tuple(self.moves)
        if not moves:
            raise MecanumError("Trajectory.moves: expected at least one move, got ()")
        for i, mv in enumerate(moves):
            if not isinstance(mv, (PathMove, RotateMove, Jump)):
                raise MecanumError(
                    f"Trajectory.moves[{i}]: expected a PathMove, RotateMove or Jump, got {mv!r}"
                )
            if i and math.dist(moves[i - 1].end_pose[:2], mv.start_pose[:2]) > _JOIN_TOL:
                raise MecanumError(
                    f"Trajectory.moves[{i}]: expected to start where move {i - 1} ends "
                    f"{moves[i - 1].end_pose[:2]}, got start {mv.start_pose[:2]}"
                )
        object.__setattr__(self, "moves", moves)

    @property
    def move_boundaries(self) -> np.ndarray:
        """Start time of each move and the end time, shape (M + 1,) [s]."""
        return np.concatenate([[0.0], np.cumsum([mv.duration for mv in self.moves])])

    @property
    def duration(self) -> float:
        """End time of the last move (s)."""
        return float(self.move_boundaries[-1])

    @property
    def waypoints(self) -> np.ndarray:
        """Pose at each move boundary (start of each move, then the final pose), (M + 1, 3)."""
        poses = [mv.start_pose for mv in self.moves] + [self.moves[-1].end_pose]
        return np.array(poses, dtype=float)

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference ``(r, r_dot)`` at time(s) ``t`` [s].

        ``r`` = [x, y, theta] (m, m, rad), ``r_dot`` its time derivative (m/s, m/s, rad/s).
        A float ``t`` gives arrays of shape (3,); a 1-D array of N times gives (N, 3).
        """
        scalar = np.ndim(t) == 0
        ts = np.array([finite("t", t)]) if scalar else array("t", t, (None,))
        bounds = self.move_boundaries
        start, end = self.moves[0].start_pose, self.moves[-1].end_pose
        r = np.tile(np.asarray(end, dtype=float), (ts.size, 1))
        r[ts < 0.0] = start
        r_dot = np.zeros((ts.size, 3))
        k = np.searchsorted(bounds, ts, side="right") - 1
        active = (ts >= 0.0) & (ts < bounds[-1])
        for i, mv in enumerate(self.moves):
            m = active & (k == i)
            if m.any():
                r[m], r_dot[m] = mv.evaluate(ts[m] - bounds[i])
        if scalar:
            return r[0], r_dot[0]
        return r, r_dot

    def path_speed(self, t: float | np.ndarray) -> tuple[Any, Any]:
        """(tangential speed [m/s] >= 0, angular velocity [rad/s]) at time(s) ``t`` [s].

        Floats for a float ``t``, arrays of shape (N,) for a 1-D array.
        """
        _, r_dot = self.sample(t)
        speed = np.hypot(r_dot[..., 0], r_dot[..., 1])
        omega = r_dot[..., 2]
        if np.ndim(t) == 0:
            return float(speed), float(omega)
        return speed, omega


# --------------------------------------------------------------------------- builders

_PIECE_KEYS = {"line": {"kind", "to"}, "arc": {"kind", "center", "sweep"}}
_MOVE_KEYS = {
    "line": {"kind", "to", "heading"},
    "arc": {"kind", "center", "sweep", "heading"},
    "rotate": {"kind", "to"},
    "path": {"kind", "pieces", "heading"},
}


def _check_keys(where: str, spec: object, table: Mapping[str, set[str]]) -> str:
    """Return the kind of ``spec`` after checking it has exactly the keys of its kind."""
    if not isinstance(spec, Mapping):
        raise MecanumError(f"{where}: expected a table (dict), got {show(spec)}")
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in table:
        raise MecanumError(f"{where}.kind: expected one of {sorted(table)}, got {show(kind)}")
    allowed = table[kind]
    for key in spec:
        if key not in allowed:
            raise MecanumError(
                f"{where}: unknown key {show(key)} for kind {kind!r}; "
                f"expected keys {sorted(allowed)}"
            )
    for key in sorted(allowed - set(spec)):
        raise MecanumError(f"{where}: missing key {key!r} for kind {kind!r}")
    return kind


def _piece(where: str, kind: str, spec: Mapping[str, Any], at: tuple[float, float]) -> Piece:
    """Build a Line or Arc starting at point ``at``."""
    if kind == "line":
        return Line(at, tuple(_bounded_array(f"{where}.to", spec["to"], 2, "m").tolist()))
    center = _bounded_array(f"{where}.center", spec["center"], 2, "m")
    radius = math.dist(at, center)
    if radius <= 0.0:
        raise MecanumError(
            f"{where}.center: expected a point away from {at}, got {center.tolist()}"
        )
    start_angle = math.atan2(at[1] - center[1], at[0] - center[0])
    sweep = bounded(f"{where}.sweep", spec["sweep"], -EXTENT, EXTENT, "rad")
    return Arc(tuple(center.tolist()), radius, start_angle, sweep)


def _nonempty_list(where: str, value: object) -> Sequence[Any]:
    """Return ``value`` if it is a non-empty list of tables, or raise naming ``where``."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence) or not value:
        raise MecanumError(f"{where}: expected a non-empty list of tables, got {show(value)}")
    return value


def _heading(where: str, value: object) -> str | float:
    if isinstance(value, str):
        if value != "tangent":
            raise MecanumError(f"{where}: expected 'tangent' or a number (rad), got {show(value)}")
        return value
    return bounded(where, value, -EXTENT, EXTENT, "rad")


def from_moves(
    moves: Sequence[Mapping[str, Any]],
    limits: Limits = DEFAULT_LIMITS,
    start: Pose = (0.0, 0.0, 0.0),
) -> Trajectory:
    """Build a :class:`Trajectory` from plain data (e.g. a TOML scenario file).

    Each move is a dict, starting where the previous one ends (first from ``start``,
    (x [m], y [m], theta [rad])):

    * ``{"kind": "line", "to": [x, y], "heading": "tangent" | rad}``
    * ``{"kind": "arc", "center": [x, y], "sweep": rad (+ = left), "heading": ...}`` - the
      radius is the distance from the current point to the centre;
    * ``{"kind": "rotate", "to": rad}`` - continuous target heading;
    * ``{"kind": "path", "pieces": [line/arc dicts without "heading"], "heading": ...}`` -
      several pieces under one trapezoid.

    Unknown kinds, unknown or missing keys raise :class:`MecanumError` naming ``moves[i]``.
    """
    if not isinstance(limits, Limits):
        raise MecanumError(f"limits: expected a Limits, got {limits!r}")
    pose = tuple(_bounded_array("start", start, 3, "m, m, rad").tolist())
    moves = _nonempty_list("moves", moves)
    built: list[Move] = []
    for i, spec in enumerate(moves):
        where = f"moves[{i}]"
        kind = _check_keys(where, spec, _MOVE_KEYS)
        mv: Move
        if kind == "rotate":
            to = bounded(f"{where}.to", spec["to"], -EXTENT, EXTENT, "rad")
            mv = RotateMove(pose[:2], pose[2], to, limits)
        else:
            if kind == "path":
                specs = _nonempty_list(f"{where}.pieces", spec["pieces"])
                sub = [(f"{where}.pieces[{j}]", p) for j, p in enumerate(specs)]
                kinds = [_check_keys(w, p, _PIECE_KEYS) for w, p in sub]
            else:
                sub, kinds = [(where, spec)], [kind]
            pieces: list[Piece] = []
            at = pose[:2]
            for (w, p), k in zip(sub, kinds, strict=True):
                pieces.append(_piece(w, k, p, at))
                at = pieces[-1].end
            heading = _heading(f"{where}.heading", spec["heading"])
            try:
                mv = PathMove(tuple(pieces), heading, limits, heading_near=pose[2])
            except MecanumError as exc:
                raise MecanumError(f"{where}: {exc}") from exc
        built.append(mv)
        pose = mv.end_pose
    return Trajectory(tuple(built))


def benchmark_points() -> np.ndarray:
    """The 11 numbered poses 0..10 of the benchmark, shape (11, 3): (x [m], y [m], theta [rad]).

    Points 1, 2, 3 lie inside move A, with the tangent heading there: (1, 0) on the first line
    (0), (2, 0) the start of the arc (0) and (3, 1) its end (pi/2).
    """
    deg = math.radians
    return np.array(
        [
            (0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0),
            (2.0, 0.0, 0.0),
            (3.0, 1.0, deg(90.0)),
            (3.0, 3.0, deg(90.0)),
            (3.0, 3.0, deg(180.0)),
            (3.0, 2.0, deg(180.0)),
            (2.0, 1.0, deg(180.0)),
            (0.0, 1.0, deg(180.0)),
            (0.0, 0.0, deg(180.0)),
            (0.0, 0.0, deg(360.0)),
        ]
    )


def benchmark(limits: Limits = DEFAULT_LIMITS) -> Trajectory:
    """The benchmark run (moves A..G, about 48.9 s with the default limits).

    A: (0,0) -> (2,0) line, arc of radius 1 m left 90 deg about (2,1), line (3,1) -> (3,3),
    tangent heading 0 -> 90 deg, one trapezoid; B: rotate 90 -> 180 deg at (3,3); C..F: lines
    (3,3) -> (3,2) -> (2,1) -> (0,1) -> (0,0) at constant heading 180 deg, one trapezoid each;
    G: rotate 180 -> 360 deg counter-clockwise at (0,0).
    """
    pi = math.pi
    return from_moves(
        [
            {
                "kind": "path",
                "heading": "tangent",
                "pieces": [
                    {"kind": "line", "to": [2.0, 0.0]},
                    {"kind": "arc", "center": [2.0, 1.0], "sweep": pi / 2},
                    {"kind": "line", "to": [3.0, 3.0]},
                ],
            },
            {"kind": "rotate", "to": pi},
            {"kind": "line", "to": [3.0, 2.0], "heading": pi},
            {"kind": "line", "to": [2.0, 1.0], "heading": pi},
            {"kind": "line", "to": [0.0, 1.0], "heading": pi},
            {"kind": "line", "to": [0.0, 0.0], "heading": pi},
            {"kind": "rotate", "to": 2.0 * pi},
        ],
        limits,
        start=(0.0, 0.0, 0.0),
    )


def step(target: Sequence[float], limits: Limits | None = None) -> Trajectory:
    """Reference jumping at t = 0 from (0, 0, 0) to ``target`` (x [m], y [m], theta [rad]).

    r(t) = target and r_dot = 0 for t >= 0 (the start pose before); duration 0. ``limits`` is
    accepted for a uniform call signature and not used: the position loop's own saturation
    shapes the response.
    """
    if limits is not None and not isinstance(limits, Limits):
        raise MecanumError(f"limits: expected a Limits or None, got {limits!r}")
    end = tuple(_bounded_array("target", target, 3, "m, m, rad").tolist())
    return Trajectory((Jump((0.0, 0.0, 0.0), end),))
