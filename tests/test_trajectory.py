"""Tests of mecanum.trajectory: trapezoid profile, benchmark run, step and from_moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.errors import MecanumError
from mecanum.trajectory import (
    Arc,
    Limits,
    Line,
    PathMove,
    RotateMove,
    Trajectory,
    benchmark,
    benchmark_points,
    from_moves,
    step,
    trapezoid,
)

LIM = Limits()


def trapezoid_duration(d: float, v: float, a: float) -> float:
    """Closed-form rest-to-rest duration (reference formula for the tests)."""
    if d * a <= v * v:
        return 2.0 * math.sqrt(d / a)
    return d / v + v / a


# ----------------------------------------------------------------------------- trapezoid


def test_trapezoid_hand_values() -> None:
    pos, vel, dur = trapezoid(1.0, 1.0, 0.4, 0.2)
    assert dur == pytest.approx(4.5, abs=1e-12)
    assert pos == pytest.approx(0.1, abs=1e-12)  # 0.5 * 0.2 * 1^2
    assert vel == pytest.approx(0.2, abs=1e-12)
    pos_end, vel_end, _ = trapezoid(dur, 1.0, 0.4, 0.2)
    assert pos_end == 1.0 and vel_end == 0.0
    assert trapezoid(2.25, 1.0, 0.4, 0.2)[0] == pytest.approx(0.5, abs=1e-12)  # symmetric


def test_trapezoid_triangular() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    pos, vel, dur = trapezoid(t, 0.2, 0.4, 0.2)
    assert dur == pytest.approx(2.0 * math.sqrt(0.2 / 0.2), abs=1e-12)
    assert vel.max() == pytest.approx(0.2, abs=1e-12)  # peak at t = 1 s
    assert pos[-1] == 0.2 and vel[-1] == 0.0


def test_trapezoid_zero_distance_and_outside() -> None:
    assert trapezoid(3.0, 0.0, 0.4, 0.2) == (0.0, 0.0, 0.0)
    pos, vel, _ = trapezoid(np.array([-1.0, 100.0]), 1.0, 0.4, 0.2)
    np.testing.assert_array_equal(pos, [0.0, 1.0])
    np.testing.assert_array_equal(vel, [0.0, 0.0])


@pytest.mark.parametrize(
    ("args", "name"),
    [((1.0, -1.0, 0.4, 0.2), "distance"), ((1.0, 1.0, 0.0, 0.2), "v_max"),
     ((1.0, 1.0, 0.4, math.inf), "a_max"), ((math.nan, 1.0, 0.4, 0.2), "t")],
)  # fmt: skip
def test_trapezoid_rejects_bad_input(args: tuple[float, ...], name: str) -> None:
    with pytest.raises(MecanumError, match=name):
        trapezoid(*args)


@settings(max_examples=200, deadline=None)
@given(
    d=st.floats(0.0, 20.0),
    v=st.floats(0.01, 5.0),
    a=st.floats(0.01, 5.0),
)
def test_trapezoid_properties(d: float, v: float, a: float) -> None:
    dur = trapezoid(0.0, d, v, a)[2]
    assert dur == pytest.approx(trapezoid_duration(d, v, a), rel=1e-12, abs=1e-12)
    t = np.linspace(-1.0, dur + 1.0, 801)
    pos, vel, _ = trapezoid(t, d, v, a)
    assert np.all(np.diff(pos) >= -1e-12 * max(1.0, d))
    assert np.all(vel <= v * (1 + 1e-12)) and np.all(vel >= 0.0)
    end_pos, end_vel, _ = trapezoid(dur, d, v, a)
    assert end_pos == d and end_vel == 0.0


def test_limits_validated() -> None:
    assert Limits() == Limits(0.4, 0.2, 0.5, 0.5)
    with pytest.raises(MecanumError, match="omega_max"):
        Limits(omega_max=-1.0)


# ----------------------------------------------------------------------------- benchmark


@pytest.fixture(scope="module")
def bench() -> Trajectory:
    return benchmark()


def expected_durations() -> list[float]:
    v, a, w, al = LIM.v_max, LIM.a_max, LIM.omega_max, LIM.alpha_max
    return [
        trapezoid_duration(2.0 + math.pi / 2 + 2.0, v, a),  # A
        trapezoid_duration(math.pi / 2, w, al),  # B
        trapezoid_duration(1.0, v, a),  # C
        trapezoid_duration(math.sqrt(2.0), v, a),  # D
        trapezoid_duration(2.0, v, a),  # E
        trapezoid_duration(1.0, v, a),  # F
        trapezoid_duration(math.pi, w, al),  # G
    ]


def test_benchmark_durations(bench: Trajectory) -> None:
    want = expected_durations()
    np.testing.assert_allclose(np.diff(bench.move_boundaries), want, atol=1e-12)
    np.testing.assert_allclose(want, [15.93, 4.14, 4.5, 5.54, 7.0, 4.5, 7.28], atol=0.006)
    assert bench.duration == pytest.approx(sum(want), abs=1e-12)
    assert bench.duration == pytest.approx(48.9, abs=0.1)


def test_benchmark_waypoints_reached(bench: Trajectory) -> None:
    pts = benchmark_points()
    assert pts.shape == (11, 3)
    boundary_points = pts[[0, 4, 5, 6, 7, 8, 9, 10]]
    np.testing.assert_allclose(bench.waypoints, boundary_points, atol=1e-12)
    r, r_dot = bench.sample(bench.move_boundaries)
    np.testing.assert_allclose(r, boundary_points, atol=1e-12)
    np.testing.assert_allclose(r_dot, 0.0, atol=1e-12)  # rest to rest
    # end of each move (just before the next starts) is the same pose
    r_before, _ = bench.sample(bench.move_boundaries[1:] - 1e-9)
    np.testing.assert_allclose(r_before, boundary_points[1:], atol=1e-8)


def time_at_arc_length(s: float) -> float:
    """Time at path length s (m) inside move A, cruise phase (0.4 m <= s <= 5.17 m)."""
    t_acc = LIM.v_max / LIM.a_max
    return t_acc + (s - 0.5 * LIM.v_max * t_acc) / LIM.v_max


def test_benchmark_points_inside_move_a(bench: Trajectory) -> None:
    pts = benchmark_points()
    times = [time_at_arc_length(s) for s in (1.0, 2.0, 2.0 + math.pi / 2)]
    r, _ = bench.sample(np.array(times))
    np.testing.assert_allclose(r, pts[1:4], atol=1e-12)


def test_benchmark_heading_and_arc_rate(bench: Trajectory) -> None:
    t = np.linspace(-1.0, bench.duration + 1.0, 20001)
    r, _ = bench.sample(t)
    assert np.all(np.abs(np.diff(r[:, 2])) < 0.01)  # continuous, never wrapped
    assert np.all(np.diff(r[:, 2]) >= 0.0)  # only ever turns left here
    assert r[-1, 2] == 2.0 * math.pi
    # middle of the arc: heading 45 deg, at (2 + sin 45, 1 - cos 45)
    r_mid, rd_mid = bench.sample(time_at_arc_length(2.0 + math.pi / 4))
    np.testing.assert_allclose(r_mid, [2 + math.sqrt(0.5), 1 - math.sqrt(0.5), math.pi / 4])
    # on the arc the heading rate is speed / 1 m, elsewhere in move A it is zero
    t_arc = np.linspace(time_at_arc_length(2.0 + 1e-6), time_at_arc_length(2 + math.pi / 2 - 1e-6))
    speed, omega = bench.path_speed(t_arc)
    np.testing.assert_allclose(omega, speed / 1.0, atol=1e-12)
    np.testing.assert_allclose(speed, LIM.v_max, atol=1e-12)
    np.testing.assert_allclose(rd_mid, [0.4 * math.sqrt(0.5), 0.4 * math.sqrt(0.5), 0.4])
    t_line = np.linspace(0.0, time_at_arc_length(2.0) - 1e-6)
    assert np.all(bench.path_speed(t_line)[1] == 0.0)


def test_rate_matches_finite_differences(bench: Trajectory) -> None:
    rng = np.random.default_rng(1)
    t = rng.uniform(0.0, bench.duration, 4000)
    kinks = np.concatenate(
        [bench.move_boundaries, [time_at_arc_length(2.0), time_at_arc_length(2 + math.pi / 2)]]
    )
    t = t[np.min(np.abs(t[:, None] - kinks[None, :]), axis=1) > 1e-4]
    h = 1e-6
    r_plus, _ = bench.sample(t + h)
    r_minus, _ = bench.sample(t - h)
    _, r_dot = bench.sample(t)
    np.testing.assert_allclose((r_plus - r_minus) / (2 * h), r_dot, atol=1e-5)


def test_speed_limits(bench: Trajectory) -> None:
    t = np.linspace(0.0, bench.duration, 50001)
    speed, omega = bench.path_speed(t)
    assert speed.max() <= LIM.v_max * (1 + 1e-12)
    assert np.abs(omega).max() <= LIM.omega_max * (1 + 1e-12)
    assert speed.max() == pytest.approx(LIM.v_max) and np.abs(omega).max() == pytest.approx(0.5)


def test_vectorised_equals_scalar(bench: Trajectory) -> None:
    t = np.concatenate(
        [[-5.0, 0.0, bench.duration, 60.0], bench.move_boundaries, np.linspace(0, 49, 97)]
    )
    r, r_dot = bench.sample(t)
    assert r.shape == r_dot.shape == (t.size, 3)
    speed, omega = bench.path_speed(t)
    for i, ti in enumerate(t):
        ri, rdi = bench.sample(float(ti))
        assert ri.shape == rdi.shape == (3,)
        np.testing.assert_array_equal(ri, r[i])
        np.testing.assert_array_equal(rdi, r_dot[i])
        assert bench.path_speed(float(ti)) == (speed[i], omega[i])


def test_before_start_and_after_end(bench: Trajectory) -> None:
    r, r_dot = bench.sample(np.array([-3.0, -1e-9]))
    np.testing.assert_array_equal(r, 0.0)
    np.testing.assert_array_equal(r_dot, 0.0)
    r, r_dot = bench.sample(np.array([bench.duration, bench.duration + 100.0]))
    np.testing.assert_array_equal(r, [[0.0, 0.0, 2 * math.pi]] * 2)
    np.testing.assert_array_equal(r_dot, 0.0)


def test_sample_rejects_bad_times(bench: Trajectory) -> None:
    with pytest.raises(MecanumError, match="t"):
        bench.sample(np.zeros((2, 2)))
    with pytest.raises(MecanumError, match="t"):
        bench.sample(math.nan)


# ----------------------------------------------------------------------------- moves


def test_tangent_arc_too_tight_rejected() -> None:
    arc = Arc((0.0, 1.0), 0.5, -math.pi / 2, 1.0)  # v_max / R = 0.8 > 0.5 rad/s
    with pytest.raises(MecanumError, match="radius"):
        PathMove((arc,), "tangent", LIM)
    PathMove((arc,), 0.0, LIM)  # constant heading: fine


def test_pieces_must_join() -> None:
    with pytest.raises(MecanumError, match=r"pieces\[1\]"):
        PathMove((Line((0, 0), (1, 0)), Line((2, 0), (3, 0))), "tangent", LIM)


def test_clockwise_arc_tangent_heading() -> None:
    arc = Arc((0.0, -2.0), 2.0, math.pi / 2, -math.pi / 2)  # from (0,0) right turn to (2,-2)
    traj = Trajectory((PathMove((arc,), "tangent", LIM),))
    r_end = traj.waypoints[-1]
    np.testing.assert_allclose(r_end, [2.0, -2.0, -math.pi / 2], atol=1e-12)
    t = np.linspace(0.1, traj.duration - 0.1, 50)
    speed, omega = traj.path_speed(t)
    np.testing.assert_allclose(omega, -speed / 2.0, atol=1e-12)


def test_rotation_either_direction() -> None:
    down = Trajectory((RotateMove((1.0, 2.0), 2 * math.pi, math.pi, LIM),))
    r, r_dot = down.sample(np.linspace(0, down.duration, 101))
    assert np.all(np.diff(r[:, 2]) <= 0.0) and np.all(r_dot[:, 2] <= 0.0)
    assert r[-1, 2] == math.pi
    np.testing.assert_array_equal(r[:, :2], [[1.0, 2.0]] * 101)


def test_zero_length_moves_take_no_time() -> None:
    traj = from_moves([{"kind": "line", "to": [0, 0], "heading": 0.0}, {"kind": "rotate", "to": 0}])
    assert traj.duration == 0.0


# ----------------------------------------------------------------------------- step


def test_step() -> None:
    target = (1.0, -0.5, 2.0)
    traj = step(target)
    assert traj.duration == 0.0
    t = np.array([0.0, 1e-9, 0.5, 10.0, 1e6])
    r, r_dot = traj.sample(t)
    np.testing.assert_array_equal(r, [target] * t.size)
    np.testing.assert_array_equal(r_dot, 0.0)
    r0, rd0 = traj.sample(0.0)
    np.testing.assert_array_equal(r0, target)
    np.testing.assert_array_equal(rd0, 0.0)
    np.testing.assert_array_equal(traj.sample(-1.0)[0], 0.0)
    with pytest.raises(MecanumError, match="target"):
        step((1.0, 2.0))


# ----------------------------------------------------------------------------- from_moves


def test_from_moves_line_and_rotate() -> None:
    traj = from_moves(
        [{"kind": "line", "to": [1.0, 0.0], "heading": 0.0}, {"kind": "rotate", "to": math.pi}],
        LIM,
    )
    assert len(traj.moves) == 2
    np.testing.assert_allclose(np.diff(traj.move_boundaries), [4.5, expected_durations()[6]])
    np.testing.assert_allclose(traj.waypoints, [[0, 0, 0], [1, 0, 0], [1, 0, math.pi]])
    direct = Trajectory(
        (
            PathMove((Line((0.0, 0.0), (1.0, 0.0)),), 0.0, LIM),
            RotateMove((1.0, 0.0), 0.0, math.pi, LIM),
        )
    )
    t = np.linspace(-1, 15, 333)
    np.testing.assert_array_equal(traj.sample(t)[0], direct.sample(t)[0])
    np.testing.assert_array_equal(traj.sample(t)[1], direct.sample(t)[1])


def test_from_moves_arc_and_start() -> None:
    traj = from_moves(
        [{"kind": "arc", "center": [1.0, 1.0], "sweep": math.pi, "heading": "tangent"}],
        start=(1.0, 0.0, 0.0),
    )
    np.testing.assert_allclose(traj.waypoints, [[1, 0, 0], [1, 2, math.pi]], atol=1e-12)


@pytest.mark.parametrize(
    ("moves", "pattern"),
    [
        ([{"kind": "line", "to": [1, 0], "heading": 0.0, "speed": 1}], r"moves\[0\].*'speed'"),
        ([{"kind": "rotate", "to": 1.0}, {"kind": "jump"}], r"moves\[1\]\.kind.*'jump'"),
        ([{"kind": "line", "to": [1, 0]}], r"moves\[0\].*'heading'"),
        ([{"kind": "line", "to": [1, 0], "heading": "sideways"}], r"moves\[0\]\.heading"),
        (
            [{"kind": "path", "heading": 0.0, "pieces": [{"kind": "line", "to": [1, 0], "v": 2}]}],
            r"moves\[0\]\.pieces\[0\].*'v'",
        ),
        ([{"kind": "arc", "center": [0, 0], "sweep": 1.0, "heading": 0.0}], r"moves\[0\]\.center"),
        ([], "moves"),
    ],
)
def test_from_moves_rejects(moves: list[dict], pattern: str) -> None:
    with pytest.raises(MecanumError, match=pattern):
        from_moves(moves, LIM)


def test_benchmark_scales_with_limits() -> None:
    fast = benchmark(Limits(v_max=0.8, a_max=0.8, omega_max=1.0, alpha_max=2.0))
    assert fast.duration == pytest.approx(benchmark().duration / 2, rel=1e-12)
