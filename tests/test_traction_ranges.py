"""The traction plant over its documented ranges (params.RANGES: plant.friction 1e-3-10,
plant.cog_height 0-10 m, plant.creep_speed 1e-6-10 m/s): every low/middle/high corner runs
a short closed loop without diverging, and what it does is checked against physics that
does not come from the plant:

- no chassis accelerates faster than mu*g (each contact force is at most mu*N_i and the
  loads sum to m*g); at full torque on a slippery floor exactly mu*g/sqrt(2) forward;
- where the floor holds (mu*g well above the demanded acceleration, a small creep speed)
  the loop tracks as on the kinematic plant without slip, and each moving wheel creeps by
  no more than the friction law allows;
- the loads are the rigid chassis' statics (three wheels carry it when one lifts), and a
  vehicle tips over exactly past the acceleration g*L/h: the run stops then (the
  simulator's divergence, TractionPlant's error), and only then;
- the compiled kernels and the Python backend agree.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mecanum import cli, slip
from mecanum._jit import COMPILED
from mecanum.errors import MecanumError, SimulationDiverged
from mecanum.kinematics import jacobian
from mecanum.params import RANGES, VehicleParams
from mecanum.plant import KinematicSlipPlant
from mecanum.scenario import from_dict
from mecanum.sim import simulate
from mecanum.traction import GRAVITY, TractionPlant, substeps, traction_record, wheel_loads

V = VehicleParams()
T = 1e-3
DURATION = 3.0
"""Seconds of the benchmark each corner runs (it accelerates from rest and turns)."""

LOW_MID_HIGH = {
    # the ends of each documented range and its middle (geometric where the range is)
    "friction": (RANGES["plant.friction"][0], 0.1, RANGES["plant.friction"][1]),
    "cog_height": (RANGES["plant.cog_height"][0], 1.0, RANGES["plant.cog_height"][1]),
    "creep_speed": (RANGES["plant.creep_speed"][0], 3e-3, RANGES["plant.creep_speed"][1]),
}
CORNERS = list(itertools.product(*LOW_MID_HIGH.values()))
REPORTED = (1.0, 1.0, 1e-6)
"""The case that diverged at t = 0.01 s (the explicit chassis update, 1 ms servo)."""


def _run(plant: dict):
    return simulate(
        from_dict(
            {
                "trajectory": {"kind": "benchmark"},
                "estimator": {"kind": "oracle"},
                "timing": {"duration": DURATION},
                "plant": plant,
            }
        )
    )


@pytest.fixture(scope="module")
def ideal():
    """The same loop on the kinematic plant without slip (rigid rolling)."""
    return _run({"kind": "kinematic"})


def _body_acceleration(result) -> np.ndarray:
    """|a| (m/s²) of the true pose, second differences over the log period."""
    t, x, y = (result.column(c) for c in ("t", "x_true", "y_true"))
    dt = t[1] - t[0]
    ax = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt**2
    ay = (y[2:] - 2.0 * y[1:-1] + y[:-2]) / dt**2
    return np.hypot(ax, ay)


@pytest.mark.parametrize(
    ("friction", "cog_height", "creep_speed"),
    [*CORNERS, REPORTED],
    ids=lambda v: f"{v:g}",
)
def test_every_corner_of_the_ranges_runs_and_obeys_friction(
    ideal, friction: float, cog_height: float, creep_speed: float
) -> None:
    plant = {
        "kind": "traction",
        "friction": friction,
        "cog_height": cog_height,
        "creep_speed": creep_speed,
    }
    # none may stop: these 3 s accelerate the chassis by at most 0.3 m/s², below the
    # lowest tipping acceleration of the ranges (g*L/h forward, g*l/h sideways at 10 m),
    # and the friction limit bounds it by mu*g anyway
    r = _run(plant)
    log = np.column_stack([r.column(c) for c in ("x_true", "y_true", "theta_true")])
    assert np.all(np.isfinite(log))
    assert all(math.isfinite(v) for v in r.metrics.values() if isinstance(v, float))

    # no floor pushes harder than mu*g (1 % for the log's second differences)
    acc = _body_acceleration(r)
    assert acc.max() <= 1.01 * friction * GRAVITY + 1e-6

    # the vehicle lags, it never runs away: within the reference's reach of the start
    ref = np.column_stack([r.column("x_ref"), r.column("y_ref")])
    reach = np.max(np.hypot(ref[:, 0] - ref[0, 0], ref[:, 1] - ref[0, 1]))
    assert r.metrics["tracking_position_max_m"] <= reach + 0.01

    slips = np.array([r.column(f"slip{i}") for i in range(1, 5)])
    surface = np.array([r.column(f"w{i}") for i in range(1, 5)]) * V.wheel_radius
    moving = np.abs(surface) > 0.05
    assert np.all(np.isfinite(slips))
    holds = friction * GRAVITY / math.sqrt(2.0) > 2.0 * acc.max() and creep_speed <= 3e-3
    if holds:
        # tracks as on the rigid floor, up to the lag of the rollers' creep u: a wheel
        # creeps by u = eps*f/sqrt(1 - f²) along its roller (f = |F|/(mu*N) < 0.9 while it
        # holds), |s|*|R_w*rate| = sqrt(2)*|u|, and the position loop holds the lag it
        # causes within 0.2 s of creep (10 µm more: a tall vehicle's unloaded wheels work
        # nearer their limit)
        ref_rms = ideal.metrics["tracking_position_rms_m"]
        lag = abs(r.metrics["tracking_position_rms_m"] - ref_rms)
        assert lag <= 1e-5 + 0.2 * creep_speed
        # the creep bound needs every wheel below 0.9 of its limit, the least loaded too:
        # at the acceleration peak its load falls to (1 - cop) of m*g/4, cop = h*|a|/(g*l)
        # (at h = 10 m, mu = 0.1 the front wheels reach their limit and slide a little)
        cop = cog_height * acc.max() / (GRAVITY * min(V.half_wheelbase, V.half_track))
        if friction * GRAVITY / math.sqrt(2.0) * (1.0 - cop) > 2.0 * acc.max():
            creep = np.abs(slips * surface)[moving]
            assert creep.max() <= math.sqrt(2.0) * creep_speed * 0.9 / math.sqrt(1.0 - 0.81)
    elif friction * GRAVITY < 0.1:
        # a slippery floor: the wheels spin ahead of the chassis (0 < s < 1 while it
        # accelerates from rest); where the law grips (small creep) the chassis accelerates
        # at the friction limit mu*g/sqrt(2) forward
        assert np.all((slips[moving] > 0.0) & (slips[moving] <= 1.0))
        if creep_speed <= 3e-3:
            assert acc.max() == pytest.approx(friction * GRAVITY / math.sqrt(2.0), rel=0.02)


def _full_torque(plant: TractionPlant, n: int) -> float:
    """Forward acceleration (m/s²) over ``n`` steps of full forward torque from rest."""
    for _ in range(n):
        plant.step(np.full(4, V.torque_limit), T)
    return plant.body_velocity[0] / (n * T)


@pytest.mark.parametrize("creep_speed", [1e-6, 3e-3])
@pytest.mark.parametrize("friction", [1e-3, 0.3])
def test_a_slippery_floor_limits_the_acceleration_to_mu_g_over_sqrt2(
    friction: float, creep_speed: float
) -> None:
    p = TractionPlant(V, friction=friction, creep_speed=creep_speed)
    ax = _full_torque(p, 200)
    assert ax == pytest.approx(friction * GRAVITY / math.sqrt(2.0), rel=0.01)
    assert np.all(p.wheel_slip > 0.5)  # the wheels spin


@pytest.mark.parametrize("motion", ["translation", "rotation"])
def test_a_stiff_grippy_floor_moves_like_the_rigid_kinematic_plant(motion: str) -> None:
    """mu = 10, creep 1e-6 m/s: no torque within the limit spins a wheel, so wheels and
    chassis move as one rigid body: the kinematic plant's exact dynamics (tau = M*theta'' +
    D*theta'), no slip. The torques are J*b (no redundancy component, which the kinematic
    plant's wheels would take freely and a rigid floor forbids) with b a random force or
    a random yaw moment: that plant has no gyroscopic terms (m*omega x v), so the two
    motions are not mixed."""
    tr = TractionPlant(V, friction=10.0, creep_speed=1e-6)
    kin = KinematicSlipPlant(V, slip.none(), T)
    j = jacobian(V)
    rng = np.random.default_rng(3)
    axes = np.array([1.0, 1.0, 0.0]) if motion == "translation" else np.array([0.0, 0.0, 1.0])
    for k in range(600):
        if k % 50 == 0:
            tau = j @ (axes * rng.normal(size=3))
            tau *= rng.uniform(0.2, 1.0) * V.torque_limit / np.max(np.abs(tau))
        tr.step(tau, T)
        kin.step(tau, T)
    assert np.max(np.abs(kin.wheel_rates)) > 1.0  # it moved
    np.testing.assert_allclose(tr.wheel_rates, kin.wheel_rates, rtol=0, atol=2e-3)
    np.testing.assert_allclose(tr.pose, kin.pose, rtol=0, atol=1e-4)
    assert np.max(np.abs(tr.wheel_slip)) < 1e-5


def test_the_loads_are_the_rigid_chassis_statics_with_one_wheel_lifted() -> None:
    """Accelerating forward and sideways at once with the centre of gravity 1 m up: the
    symmetric distribution would load one wheel negatively, so three carry the vehicle:
    the sum and both moments (Σ N_i = m*g, Σ N_i*x_i = -m*h*a_x, Σ N_i*y_i = -m*h*a_y)
    solved with that wheel at zero, independently of the plant."""
    h = 1.0
    rec = traction_record(V, T, 1.0, h, 0.01)
    cfg = rec.cfg[0]
    xy = np.array(cfg["wheel_xy"])
    mg = V.mass * GRAVITY
    for ax, ay in [(1.5, 1.2), (-2.0, 0.5), (0.4, -2.0), (0.5, 0.5)]:
        loads = np.zeros(4)
        assert wheel_loads(cfg, np.array([ax, ay]), loads)
        a = np.vstack([np.ones(4), xy[:, 0], xy[:, 1]])
        b = np.array([mg, -V.mass * h * ax, -V.mass * h * ay])
        np.testing.assert_allclose(a @ loads, b, rtol=1e-12, atol=1e-9)
        assert np.all(loads >= 0.0)
        symmetric = np.linalg.lstsq(a, b, rcond=None)[0]  # min-norm: the rigid chassis
        if symmetric.min() >= 0.0:
            np.testing.assert_allclose(loads, symmetric, rtol=1e-12, atol=1e-9)
        else:
            k = int(np.argmin(symmetric))
            rest = [i for i in range(4) if i != k]
            three = np.linalg.solve(a[:, rest], b)
            assert loads[k] == 0.0
            np.testing.assert_allclose(loads[rest], three, rtol=1e-12, atol=1e-9)
    # past the tipping acceleration g*L/h no loads exist
    assert not wheel_loads(cfg, np.array([1.01 * GRAVITY * V.half_wheelbase / h, 0.0]), loads)


def test_the_vehicle_tips_exactly_past_g_l_over_h() -> None:
    """Full forward torque at mu = 1 accelerates at mu*g/sqrt(2) (the wheels spin), which
    moves the centre of pressure by h*a/g: within the wheelbase below h = sqrt(2)*L/mu
    (0.424 m), past it above. (Over 100 ms: later the rear wheels, carrying nearly twice
    their static load, grip again and the drive's torque, not friction, sets the pace.)"""
    h_tip = math.sqrt(2.0) * V.half_wheelbase / 1.0
    low = TractionPlant(V, friction=1.0, cog_height=0.95 * h_tip, creep_speed=1e-6)
    ax = _full_torque(low, 100)
    assert not low.tipped
    assert ax == pytest.approx(GRAVITY / math.sqrt(2.0), rel=0.01)
    front = 0.25 * V.mass * GRAVITY * (1.0 - 0.95)  # N_i = m*g*(1 - h*a_x/(g*L))/4
    np.testing.assert_allclose(
        low.loads,
        [front, front, 0.5 * V.mass * GRAVITY - front, 0.5 * V.mass * GRAVITY - front],
        rtol=2e-2,
    )
    high = TractionPlant(V, friction=1.0, cog_height=1.05 * h_tip, creep_speed=1e-6)
    with pytest.raises(MecanumError, match=r"^plant\.cog_height: the vehicle tipped over"):
        _full_torque(high, 300)
    assert high.tipped and np.all(np.isnan(high.pose))
    with pytest.raises(MecanumError, match="tipped over"):
        high.step(np.zeros(4), T)


def _step(cog_height: float):
    return simulate(
        from_dict(
            {
                "trajectory": {"kind": "step", "target": [0.5, 0.0, 0.0]},
                "estimator": {"kind": "oracle"},
                "timing": {"duration": 1.0},
                "plant": {"kind": "traction", "friction": 1.0, "cog_height": cog_height},
            }
        )
    )


def test_a_closed_loop_stops_where_its_acceleration_tips_the_vehicle() -> None:
    """A 0.5 m step at mu = 1 accelerates near the friction limit: with the centre of
    gravity at height h the run stops (the simulator's divergence) where that acceleration,
    measured on the same loop with h = 0, exceeds g*L/h, and runs where it stays below."""
    flat = _step(0.0)
    x = flat.column("x_true")
    peak = np.max(np.abs(np.diff(x, 2))) / (flat.column("t")[1] ** 2)
    assert peak > 0.5 * GRAVITY / math.sqrt(2.0)  # the step is hard
    for h in (0.25, 0.4, 0.6, 2.0):
        tips = peak > GRAVITY * V.half_wheelbase / h
        if tips:
            with pytest.raises(SimulationDiverged, match=r"^diverged at t = 0\.0\d* s"):
                _step(h)
        else:
            r = _step(h)
            assert r.metrics["tracking_position_rms_m"] == pytest.approx(
                flat.metrics["tracking_position_rms_m"], rel=0.01
            )


def test_the_sub_steps_are_few_and_bounded() -> None:
    """The implicit friction update needs no sub-steps for stability: at most one per
    250 µs, fewer on a soft floor."""
    assert substeps(V, 1.0, 0.01, T) == 4
    assert substeps(V, 10.0, 1e-6, T) == 4
    assert substeps(V, 1e-3, 0.01, T) == 1
    assert substeps(V, 1.0, 1e-6, 1.0) == 4000


def test_the_reported_case_runs_from_the_command_line(tmp_path: Path) -> None:
    scenario = tmp_path / "stiff.toml"
    scenario.write_text(
        'name = "stiff"\n[timing]\nduration = 0.5\n[trajectory]\nkind = "benchmark"\n'
        '[estimator]\nkind = "oracle"\n[plant]\nkind = "traction"\nfriction = 1.0\n'
        "cog_height = 1.0\ncreep_speed = 1e-6\n"
    )
    out = tmp_path / "out"
    assert cli.main(["-q", "simulate", str(scenario), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tracking_position_rms_m"] < 0.01


BACKEND_CODE = textwrap.dedent(
    """
    import json
    import numpy as np
    from mecanum.params import VehicleParams
    from mecanum.traction import TractionPlant
    out = []
    for mu, h, eps in [(0.1, 0.3, 1e-6), (1.0, 0.2, 3e-3), (1e-3, 0.0, 10.0)]:
        p = TractionPlant(VehicleParams(), friction=mu, cog_height=h, creep_speed=eps)
        for k in range(120):
            if k == 60:
                p.lock(2)
            s = 1.0 if (k // 20) % 2 == 0 else -0.7
            p.step(s * np.array([40.0, 25.0, -10.0, 35.0]), 1e-3)
        out.append(np.concatenate([p.wheel_angles, p.wheel_rates, p.pose, p.body_velocity,
                                   p.wheel_slip]).tolist())
    # tall vehicles turning and speeding up (the loads solved with the friction)
    for mu, h, eps in [(1.0, 5.0, 0.01), (1.5, 3.0, 1e-6)]:
        p = TractionPlant(VehicleParams(), friction=mu, cog_height=h, creep_speed=eps)
        for k in range(150):
            s = 1.0 if (k // 40) % 2 == 0 else -1.0
            p.step(s * np.array([-8.0, 8.0, -8.0, 8.0]) + 0.3 + 0.004 * k, 1e-3)
        out.append(np.concatenate([p.wheel_angles, p.wheel_rates, p.pose, p.body_velocity,
                                   p.wheel_slip, p.loads]).tolist())
    print(json.dumps(out))
    """
)


@pytest.mark.skipif(not COMPILED, reason="numba not available: only the Python backend runs")
def test_the_python_backend_computes_what_the_kernels_compute() -> None:
    def run(backend: str) -> list[np.ndarray]:
        env = {**os.environ, "MECANUM_BACKEND": backend}
        res = subprocess.run(
            [sys.executable, "-c", BACKEND_CODE],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            timeout=300,
        )
        return [np.array(row) for row in json.loads(res.stdout)]

    compiled, python = run("numba"), run("python")
    for c, p in zip(compiled, python, strict=True):
        assert np.all(np.isfinite(c))
        np.testing.assert_allclose(p, c, rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- tall vehicles
#
# The loads are solved together with the friction in each sub-step (the centre of pressure
# a fixed point of its own acceleration): nothing lags, so a tall vehicle on a grippy floor
# runs wherever physics lets it. The lagged scheme (loads from the previous sub-step's
# acceleration, a loop gain of up to mu*h*(1/L + 1/l)/sqrt(2)) stopped the benchmark's
# turn at h = 5 m, mu = 0.3 and 1 with a tip that statics rules out.

TALL = list(itertools.product((1.0, 3.0, 5.0), (0.3, 1.0, 1.5), (1e-6, 0.01)))
TALL_DURATION = 11.0
"""Seconds of the benchmark each tall vehicle runs: the line, then the arc of 1 m radius
from 6 s to 9.9 s, entered and left with a step of the yaw rate (0.4 rad/s: the yaw couple
that made the lagged loads oscillate)."""


def _benchmark_run(plant: dict, duration: float | None):
    timing = {} if duration is None else {"timing": {"duration": duration}}
    return simulate(
        from_dict(
            {
                "trajectory": {"kind": "benchmark"},
                "estimator": {"kind": "oracle"},
                "plant": plant,
                **timing,
            }
        )
    )


def _body_frame_acceleration(t, x, y, theta) -> np.ndarray:
    """(a_x, a_y) (n - 2, 2), m/s², in the body frame: second differences of the world
    position rotated by the heading (the body frame's v' - omega x v)."""
    dt = t[1] - t[0]
    ax = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt**2
    ay = (y[2:] - 2.0 * y[1:-1] + y[:-2]) / dt**2
    c, s = np.cos(theta[1:-1]), np.sin(theta[1:-1])
    return np.column_stack([c * ax + s * ay, -s * ax + c * ay])


def _tip_ratio(acc: np.ndarray, h: float) -> float:
    """The largest |centre of pressure| the body accelerations ``acc`` ask of a centre of
    gravity h high: max(h*|a_x|/(g*L), h*|a_y|/(g*l)); above 1 the vehicle tips."""
    return float(
        max(
            np.max(np.abs(acc[:, 0])) * h / (GRAVITY * V.half_wheelbase),
            np.max(np.abs(acc[:, 1])) * h / (GRAVITY * V.half_track),
        )
    )


@pytest.fixture(scope="module")
def benchmark_tip_accel() -> np.ndarray:
    """The benchmark reference's body-frame acceleration (1 ms second differences of the
    trajectory itself, not of any plant)."""
    from mecanum import trajectory

    t = np.arange(0.0, TALL_DURATION, 1e-3)
    r, _ = trajectory.benchmark().sample(t)
    return _body_frame_acceleration(t, r[:, 0], r[:, 1], r[:, 2])


@pytest.mark.parametrize(("cog_height", "friction", "creep_speed"), TALL, ids=lambda v: f"{v:g}")
def test_a_tall_vehicle_runs_the_benchmark_turn_without_a_spurious_tip(
    benchmark_tip_accel, cog_height: float, friction: float, creep_speed: float
) -> None:
    # statics, independently of the plant: the reference asks at most this much of the
    # centre of pressure (the loop's feedback adds little), so no run may tip
    need = _tip_ratio(benchmark_tip_accel, cog_height)
    assert need < 0.8
    plant = {
        "kind": "traction",
        "friction": friction,
        "cog_height": cog_height,
        "creep_speed": creep_speed,
    }
    r = _benchmark_run(plant, TALL_DURATION)  # SimulationDiverged (a tip) fails the test
    assert r.metrics["duration_s"] == pytest.approx(TALL_DURATION)
    cols = [r.column(c) for c in ("t", "x_true", "y_true", "theta_true")]
    assert all(np.all(np.isfinite(c)) for c in cols)
    # what the run did stays as far inside the wheels as the reference asks (within 10 %
    # of the wheelbase: the loop's corrections), and it tracks as a rigid floor allows
    assert _tip_ratio(_body_frame_acceleration(*cols), cog_height) <= need + 0.1
    assert r.metrics["tracking_position_max_m"] < 0.02


def _load_tolerance(friction: float, cog_height: float) -> float:
    """The load solve's documented tolerance on the centre of pressure (docs/plants.md):
    1e-6*(1 + 2*mu*h/min(L, l))."""
    return 1e-6 * (1.0 + 2.0 * friction * cog_height / min(V.half_wheelbase, V.half_track))


def _turn_torques(k: int, n: int, couple: float, drive: float) -> np.ndarray:
    """A yaw couple (N·m per wheel) reversed every ``n`` steps over a forward drive, N·m."""
    s = 1.0 if (k // n) % 2 == 0 else -1.0
    return s * couple * np.array([-1.0, 1.0, -1.0, 1.0]) + drive


@pytest.mark.parametrize(
    ("cog_height", "friction", "couple", "drive"),
    [(1.0, 1.0, 8.0, 1.0), (3.0, 0.3, 4.0, 0.3), (5.0, 0.3, 2.0, 0.2)],
)
def test_the_loads_are_the_statics_of_the_steps_own_acceleration(
    cog_height: float, friction: float, couple: float, drive: float
) -> None:
    """With one sub-step per period (250 µs), the step's acceleration is the backward-Euler
    difference of the twist, a = (V - V0)/T - omega0 x v0 (body frame); the loads must be
    that acceleration's statics: Σ N_i = m*g, Σ N_i*x_i = -m*h*a_x, Σ N_i*y_i = -m*h*a_y.
    The lagged scheme's loads missed by the change of a over one sub-step (2-6 % of m*g*L
    in these runs)."""
    period = 250e-6
    p = TractionPlant(V, friction=friction, cog_height=cog_height, period_s=period)
    assert p.substeps == 1
    xy = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * [V.half_wheelbase, V.half_track]
    mg = V.mass * GRAVITY
    worst = 0.0
    for k in range(800):
        v0 = p.body_velocity
        p.step(_turn_torques(k, 80, couple, drive), period)
        v1 = p.body_velocity
        ax = (v1[0] - v0[0]) / period - v0[2] * v0[1]
        ay = (v1[1] - v0[1]) / period + v0[2] * v0[0]
        n = p.loads
        assert np.all(n >= 0.0)
        assert n.sum() == pytest.approx(mg, rel=1e-12)
        worst = max(
            worst,
            abs(n @ xy[:, 0] + V.mass * cog_height * ax) / (mg * V.half_wheelbase),
            abs(n @ xy[:, 1] + V.mass * cog_height * ay) / (mg * V.half_track),
        )
    assert abs(p.body_velocity[2]) > 0.01  # it turned
    # the load solve's tolerance (the friction forces' 1e-6 of mu*N_i carried to the centre
    # of pressure), and round-off of the finite differences
    assert worst < _load_tolerance(friction, cog_height) + 1e-9


def test_a_tall_vehicles_loads_follow_the_turn_without_oscillating() -> None:
    """h = 5 m, mu = 1 (the lagged scheme's failure case) under the deployable controller
    through the benchmark's arc (5.5-11 s): the loads' total variation stays
    within a small multiple of that of the reference's statics (N_i from the reference's
    own body acceleration, computed here), where an oscillation from sub-step to sub-step
    would add about m*g per millisecond."""
    from mecanum import trajectory
    from mecanum.control.controller import Controller

    h = 5.0
    plant = TractionPlant(V, friction=1.0, cog_height=h, creep_speed=0.01)
    ctl = Controller(V, estimator="oracle")
    t = np.arange(0.0, TALL_DURATION, T)
    r, rd = trajectory.benchmark().sample(t)
    loads = np.empty((t.size, 4))
    for i in range(t.size):
        tau = ctl.tick(plant.wheel_angles, plant.wheel_rates, r[i], rd[i], pose=plant.pose)
        plant.step(tau, T)
        loads[i] = plant.loads
    turn = t >= 5.5
    seconds = t[turn][-1] - t[turn][0]
    tv = np.abs(np.diff(loads[turn], axis=0)).sum() / seconds  # N/s
    # the reference's statics: N_i = m*g*(1 + sgn(x_i)*xi + sgn(y_i)*eta)/4 (never a wheel
    # lifted here: |xi| + |eta| < 1 is checked)
    acc = _body_frame_acceleration(t, r[:, 0], r[:, 1], r[:, 2])[turn[1:-1]]
    xi = -h * acc[:, 0] / (GRAVITY * V.half_wheelbase)
    eta = -h * acc[:, 1] / (GRAVITY * V.half_track)
    assert np.max(np.abs(xi) + np.abs(eta)) < 1.0
    sx, sy = np.array([1, 1, -1, -1]), np.array([1, -1, 1, -1])
    ref = V.mass * GRAVITY * (1.0 + np.outer(xi, sx) + np.outer(eta, sy)) / 4.0
    tv_ref = np.abs(np.diff(ref, axis=0)).sum() / seconds
    assert tv_ref > 10.0  # the turn moves the loads
    print(f"loads' total variation {tv:.1f} N/s, the reference's statics {tv_ref:.1f} N/s")
    assert tv < 5.0 * tv_ref
    assert np.all(np.isfinite(loads)) and not plant.tipped
    assert plant.load_residual <= _load_tolerance(1.0, h)
