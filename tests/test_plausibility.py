"""Sensor plausibility from physics: a wheel reading that moved more than the wheel can in
the time since the last accepted one is a bad sample, held and counted, in the Controller,
the simulator's controller and the robotpy drop-in (one kernel:
:func:`mecanum.sensors.check_step`).

Issue 39: a one-tick 1e5 rad jump (below the 1e9 rad magnitude bound) was 10 km of travel;
the rectified estimator was still 2.2 km off 7 s later with a true fix every second, the
odometry 10 km off for good."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mecanum import slip, trajectory
from mecanum.control.controller import Controller
from mecanum.errors import MecanumError
from mecanum.params import EncoderParams, VehicleParams
from mecanum.plant import KinematicSlipPlant
from mecanum.sensors import (
    IDEAL_COUNTS_PER_REV,
    REZERO_SAMPLES,
    STEP_CHECK_DTYPE,
    STEP_MARGIN,
    STEP_SLACK_COUNTS,
    STEP_SLACK_SIGMAS,
    check_step,
    configure_step_check,
    step_slack,
)

V = VehicleParams()
T = 1e-3
GLITCH_TICK = 1505  # not a position-loop tick (every 10th): the torques there are the servo's
ESTIMATORS = ["rectified", "symptomatic", "both", "kalman", "odometry"]

# the bound at 1 kHz with ideal encoders, by hand: 10 x 15 rad/s x 1 ms + 4 counts of 2π/4096
BOUND_1KHZ = 10.0 * 15.0 * 1e-3 + 4 * 2.0 * math.pi / 4096  # 0.156136 rad


def _loop(estimator: str, glitch: dict[int, tuple[int, float]], n: int = 3000, **kw):
    """The benchmark drive through Controller + plant (constant slip) at 1 kHz, a true fix
    every second; ``glitch`` maps a tick to (wheel, offset rad) added to that tick's reading
    only. Returns torques (n, 4), estimates (n, 3), true poses (n, 3) and the Controller."""
    ctl = Controller(V, estimator=estimator, **kw)
    plant = KinematicSlipPlant(V, slip.scenario("constant"), T)
    r, rd = trajectory.benchmark().sample(np.arange(n) * T)
    taus, ests, poses = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        theta = plant.wheel_angles.copy()
        if i in glitch:
            wheel, offset = glitch[i]
            theta[wheel] += offset
        fix = (i * T, plant.pose.copy()) if i and i % 1000 == 0 else None
        tau = ctl.tick(theta, plant.wheel_rates, r[i].copy(), rd[i].copy(), fix=fix)
        taus[i], ests[i], poses[i] = tau, ctl.estimate, plant.pose
        plant.step(tau, T)
    return taus, ests, poses, ctl


@pytest.fixture(scope="module")
def clean():
    return {est: _loop(est, {}) for est in ESTIMATORS}


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_the_reported_one_tick_jump_is_held_and_counted(clean, estimator: str) -> None:
    """1e5 rad on wheel 2 for one tick at 1 kHz: one bad sample; the torques are the clean
    run's at every tick and the estimate is, except at the glitch tick itself (the held
    sample: one tick of travel behind), so no fix has anything to recover from."""
    taus0, ests0, _, ref = clean[estimator]
    taus, ests, _, ctl = _loop(estimator, {GLITCH_TICK: (1, 1e5)})
    assert ctl.counters["bad_samples"] == 1
    assert ref.counters["bad_samples"] == 0
    np.testing.assert_allclose(taus, taus0, rtol=0, atol=1e-6)
    others = np.arange(len(ests)) != GLITCH_TICK
    np.testing.assert_allclose(ests[others], ests0[others], rtol=0, atol=1e-9)
    # at the glitch tick the estimate lags by one tick of travel (< 1 mm at these speeds)
    assert np.max(np.abs(ests[GLITCH_TICK] - ests0[GLITCH_TICK])) < 1e-3


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_the_reported_jump_that_stays_is_re_zeroed(clean, estimator: str) -> None:
    """All four readings 1e5 rad ahead from one tick on (10 km of travel, as reported):
    held for REZERO_SAMPLES ticks (each wheel counted), then re-zeroed; the estimation
    error from then on is the clean run's to within the one tick of motion the jump tick
    hid (the wheel-speed limit's 1.5 mm at most)."""
    _, ests0, poses0, _ = clean[estimator]
    stays = {i: (slice(None), 1e5) for i in range(GLITCH_TICK, len(ests0))}
    _, ests, poses, ctl = _loop(estimator, stays)
    assert ctl.counters["bad_samples"] == 4 * REZERO_SAMPLES
    after = GLITCH_TICK + REZERO_SAMPLES + 1
    e0 = np.hypot(*(ests0[after:, :2] - poses0[after:, :2]).T)
    e = np.hypot(*(ests[after:, :2] - poses[after:, :2]).T)
    assert np.max(np.abs(e - e0)) < V.wheel_speed_limit * V.wheel_radius * T


def test_the_step_bound_is_the_speed_limit_times_the_period() -> None:
    """From rest at 1 kHz: a step just below 10·ω_max·T_s + 4 counts is taken, just above it
    is held (and counted); the next tick, back where it was, is taken again."""
    assert math.isclose(BOUND_1KHZ, STEP_MARGIN * V.wheel_speed_limit * T + 4 * math.tau / 4096)
    z3 = np.zeros(3)
    for step, refused in ((BOUND_1KHZ - 1e-4, False), (BOUND_1KHZ + 1e-4, True)):
        ctl = Controller(V, estimator="odometry")
        for _ in range(3):  # ticks 0-2: the first encoder sample is taken as it comes
            ctl.tick(np.zeros(4), np.zeros(4), z3, z3)
        ctl.tick(np.array([step, 0.0, 0.0, 0.0]), np.zeros(4), z3, z3)
        assert ctl.counters["bad_samples"] == int(refused)
        moved = np.max(np.abs(ctl.estimate)) > 0
        assert moved != refused
        ctl.tick(np.zeros(4), np.zeros(4), z3, z3)  # back at zero: plausible either way
        assert ctl.counters["bad_samples"] == int(refused)


def test_the_slack_follows_the_encoder() -> None:
    """The slack is 4 counts plus 8 noise sigmas of the encoder the Controller is told of:
    with 64 counts/rev a one-count step (0.098 rad) is not a jump, ever."""
    np.testing.assert_allclose(
        step_slack((0, 64, 1024, 0), 0.01),
        STEP_SLACK_COUNTS * math.tau / np.array([IDEAL_COUNTS_PER_REV, 64, 1024, 4096])
        + STEP_SLACK_SIGMAS * 0.01,
    )
    z3 = np.zeros(3)
    count = math.tau / 16  # 0.39 rad: beyond 0.15 rad + 4 ideal counts
    for cpr, refused in ((0, True), (16, False)):
        ctl = Controller(V, estimator="odometry", encoder=EncoderParams(counts_per_rev=cpr))
        ctl.tick(np.zeros(4), np.zeros(4), z3, z3)
        ctl.tick(np.zeros(4), np.zeros(4), z3, z3)
        ctl.tick(np.array([count, 0.0, 0.0, 0.0]), np.zeros(4), z3, z3)
        assert ctl.counters["bad_samples"] == int(refused)


def test_a_persistent_jump_is_re_zeroed_after_rezero_samples() -> None:
    """An encoder that jumps by 50 rad and reads consistently from there (a re-zero or a
    wrap): held for REZERO_SAMPLES samples (counted), then re-zeroed: the jump is not
    travel, the motion read since it is."""
    z3 = np.zeros(3)
    ctl = Controller(V, estimator="odometry")
    clean = Controller(V, estimator="odometry")
    rate = 5.0  # rad/s on every wheel: straight ahead
    for i in range(40):
        theta = np.full(4, rate * i * T)
        jumped = theta + (np.array([50.0, 0, 0, 0]) if i >= 10 else 0.0)
        ctl.tick(jumped, np.full(4, rate), z3, z3)
        clean.tick(theta, np.full(4, rate), z3, z3)
        if i == 10 + REZERO_SAMPLES - 1:  # the last held sample
            assert ctl.counters["bad_samples"] == REZERO_SAMPLES
    assert ctl.counters["bad_samples"] == REZERO_SAMPLES
    assert ctl.record.state[0]["encoders"]["rezeros"] == 1
    # the one jump sample's own motion is lost: 1 ms of wheel 1 at 5 rad/s
    np.testing.assert_allclose(ctl.estimate, clean.estimate, atol=V.wheel_radius * rate * T)
    assert abs(ctl.estimate[0] - clean.estimate[0]) > 0  # it was not a perfect hold


def test_a_persistent_jump_raises_first_when_max_bad_ticks_is_smaller() -> None:
    z3 = np.zeros(3)
    ctl = Controller(V, estimator="odometry", max_bad_ticks=5)
    ctl.tick(np.zeros(4), np.zeros(4), z3, z3)
    ctl.tick(np.zeros(4), np.zeros(4), z3, z3)
    for _ in range(4):
        ctl.tick(np.full(4, 100.0), np.zeros(4), z3, z3)
    with pytest.raises(MecanumError, match=r"^wheel_angles: 5 tick\(s\) in a row .*implausible"):
        ctl.tick(np.full(4, 100.0), np.zeros(4), z3, z3)
    strict = Controller(V, estimator="odometry", on_bad_input="raise")
    strict.tick(np.zeros(4), np.zeros(4), z3, z3)
    strict.tick(np.zeros(4), np.zeros(4), z3, z3)
    with pytest.raises(MecanumError, match=r"^wheel_angles: 1 tick"):
        strict.tick(np.array([0.0, 1e5, 0.0, 0.0]), np.zeros(4), z3, z3)


def test_a_missing_reading_holds_the_sample_without_counting_twice() -> None:
    """NaN is the guard's (counted once); the step check holds the sample without a bound
    for the missing tick, so the next reading, two ticks of motion on, is taken."""
    z3 = np.zeros(3)
    ctl = Controller(V, estimator="odometry")
    for i in range(5):
        ctl.tick(np.full(4, 0.1 * i), np.zeros(4), z3, z3)  # 0.1 rad a tick: plausible
    ctl.tick([np.nan, 0.5, 0.5, 0.5], np.zeros(4), z3, z3)
    ctl.tick(np.full(4, 0.6), np.zeros(4), z3, z3)  # 0.2 rad since the last accepted
    assert ctl.counters["bad_samples"] == 1


def test_the_kernel_by_hand() -> None:
    """check_step on its own (rate bound 10 /s, slack 0.5): the first sample as it comes,
    the bound rate·Δt + slack, the hold with Δt growing, the re-zero of a consistent jump."""
    from mecanum.layout import new_record

    rec = new_record(STEP_CHECK_DTYPE)
    configure_step_check(rec[0], 10.0, 0.5, 1e9, np.zeros(4))
    p = rec[0]
    out = np.empty(4)

    def step(t, x0):
        n = check_step(p, t, np.array([x0, 0.0, 0.0, 0.0]), out)
        return n, float(out[0])

    assert step(0.0, 1e6) == (0, 1e6)  # the first: as it comes
    assert step(0.1, 1e6 + 1.49) == (0, 1e6 + 1.49)  # 1.49 <= 10 x 0.1 + 0.5
    assert step(0.2, 1e6 + 3.0) == (1, 1e6 + 1.49)  # 1.51 > 1.5: held
    # back: 0.2 from the last accepted in 0.2 s, 1.31 from the held one in 0.1 s
    assert step(0.3, 1e6 + 1.69) == (0, 1e6 + 1.69)
    # a jump of 1.81, then 0.1 a sample: from the second on within the growing bound to
    # ref too (1.91 <= 10 x 0.2 + 0.5), but 1 /s along the run against 9.55 /s to ref
    for k in range(REZERO_SAMPLES):
        assert step(0.4 + 0.1 * k, 1e6 + 3.5 + 0.1 * k) == (1, 1e6 + 1.69)
    assert p["run"][0] == REZERO_SAMPLES and p["refused"] == 1 + REZERO_SAMPLES
    n, x = step(0.4 + 0.1 * REZERO_SAMPLES, 1e6 + 3.5 + 0.1 * REZERO_SAMPLES)
    assert n == 0 and p["rezeros"] == 1
    assert math.isclose(x, 1e6 + 1.69 + 0.1 * REZERO_SAMPLES)  # the jump dropped, the rest kept
    assert step(5.0, math.nan) == (0, x)  # missing: held, not counted here
    assert p["refused"] == 1 + REZERO_SAMPLES


def test_the_simulator_runs_the_same_check() -> None:
    """The simulated loop runs controller_tick: an encoder fault that jumps a reading by
    more than the bound (10 000 counts, 15 rad) is held and then re-zeroed, so the odometry
    ends where the fault-free run does; the fault matrix's 50-count glitches (0.077 rad)
    are below the bound and taken as before."""
    from mecanum.scenario import from_dict
    from mecanum.sim import prepare, run_prepared

    def error(faults):
        """The odometry's final error (x, y) and the readings refused."""
        sc = from_dict(
            {
                "timing": {"duration": 2.0},
                "trajectory": {"kind": "benchmark"},
                "vision": {"enabled": False},
                "estimator": {"kind": "odometry"},
                "faults": faults,
            }
        )
        p = prepare(sc)
        run_prepared(p)
        ctl = p.record.controller.state[0]
        pose = p.record.plant.state[0]["pose"]
        return ctl["est"][:2] - pose[:2], int(ctl["encoders"]["refused"])

    e0, refused0 = error({})
    big, refused = error({"glitch_rate": 1.0, "glitch_counts": 10_000, "seed": 3})
    small, refused_small = error({"glitch_rate": 1.0, "glitch_counts": 50, "seed": 3})
    assert refused0 == 0 and refused_small == 0
    assert refused >= REZERO_SAMPLES
    assert np.max(np.abs(big - e0)) < 0.01  # a lost sample of one wheel per glitch
    assert np.max(np.abs(small - e0)) > 1e-4  # small glitches are travel, as before


# ------------------------------------------------------------------ the drop-in

wpimath = pytest.importorskip("wpimath")


def _dropin(**kw):
    from wpimath.geometry import Pose2d, Rotation2d

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator
    from test_dropin import KIN, _wp

    return SlipAwareMecanumDrivePoseEstimator(KIN, Rotation2d(0.0), _wp(0.0), Pose2d(), **kw)


def _drive(est, dt: float, seconds: float, glitch=None, rezero=None):
    """Ahead at 1 m/s turning at 0.1 rad/s (the wheels and the gyro agree), exact fixes of
    the true pose every second; ``glitch`` maps an update index to (wheel, offset m) for that
    update only; ``rezero`` (index, reset): the encoders read 0 after update index - 1,
    ``resetPosition`` called then when ``reset``. Returns the estimates (n, 3)."""
    from wpimath.geometry import Pose2d, Rotation2d
    from wpimath.kinematics import ChassisSpeeds, MecanumDriveWheelPositions

    from test_dropin import KIN

    s = KIN.toWheelSpeeds(ChassisSpeeds(1.0, 0.0, 0.1))
    speeds = np.array([s.frontLeft, s.frontRight, s.rearLeft, s.rearRight])
    poses = []
    base = np.zeros(4)
    n = round(seconds / dt)
    for i in range(1, n + 1):
        t = i * dt
        if rezero and i == rezero[0]:
            base = speeds * (i - 1) * dt  # what the wheels read at the last update
            if rezero[1]:
                est.resetPosition(
                    Rotation2d(0.1 * (i - 1) * dt),
                    MecanumDriveWheelPositions(),
                    est.getEstimatedPosition(),
                )
        d = speeds * t - base
        if glitch and i in glitch:
            d[glitch[i][0]] += glitch[i][1]
        w = MecanumDriveWheelPositions()
        w.frontLeft, w.frontRight, w.rearLeft, w.rearRight = (float(v) for v in d)
        p = est.updateWithTime(t, Rotation2d(0.1 * t), w)
        poses.append((p.X(), p.Y(), p.rotation().radians()))
        if i % round(1.0 / dt) == 0:
            x, y = 10.0 * math.sin(0.1 * t), 10.0 * (1.0 - math.cos(0.1 * t))
            est.addVisionMeasurement(Pose2d(x, y, Rotation2d(0.1 * t)), t)
    return np.array(poses)


@pytest.mark.parametrize("dt", [1e-3, 0.02])
def test_the_drop_in_holds_a_one_update_jump(dt: float) -> None:
    """1e5 m on one wheel for one update (a fix every second): that update is dropped and
    counted; the estimate is the clean run's at every other update."""
    n_glitch = round(0.505 / dt)
    clean = _drive(_dropin(), dt, 3.0)
    est = _dropin()
    poses = _drive(est, dt, 3.0, glitch={n_glitch: (1, 1e5)})
    assert est.counters["bad_samples"] == 1
    others = np.arange(len(poses)) != n_glitch - 1
    np.testing.assert_allclose(poses[others], clean[others], rtol=0, atol=1e-6)


def test_the_drop_in_bound_is_its_max_wheel_speed_times_the_step() -> None:
    """At 20 ms and max_wheel_speed 4 m/s: 10 x 4 x 0.02 + 0.01 = 0.81 m."""
    from wpimath.geometry import Rotation2d

    from mecanum.wpilib import STEP_SLACK_M
    from test_dropin import _wp

    bound = STEP_MARGIN * 4.0 * 0.02 + STEP_SLACK_M
    assert math.isclose(bound, 0.81)
    for step, refused in ((bound - 1e-3, False), (bound + 1e-3, True)):
        est = _dropin(max_wheel_speed=4.0)
        est.updateWithTime(0.02, Rotation2d(0.0), _wp(0.0))
        est.updateWithTime(0.04, Rotation2d(0.0), _wp(step))
        assert est.counters["bad_samples"] == int(refused)
        assert (est.getEstimatedPosition().X() > 0.5) != refused
    with pytest.raises(MecanumError, match=r"^max_wheel_speed"):
        _dropin(max_wheel_speed=0.0)


@pytest.mark.parametrize("reset", [True, False])
def test_a_re_zeroed_encoder_in_the_drop_in(reset: bool) -> None:
    """Encoders re-zeroed at 1.5 s (20 ms loop, max_wheel_speed 4 m/s: a bound of 0.81 m)
    with resetPosition, the WPILib way: taken as before, nothing counted; without it (the
    readings drop by 1.48 m and go on from there): held for REZERO_SAMPLES updates and
    re-zeroed, the jump not travel."""
    dt = 0.02
    clean = _drive(_dropin(max_wheel_speed=4.0), dt, 3.0)
    est = _dropin(max_wheel_speed=4.0)
    poses = _drive(est, dt, 3.0, rezero=(76, reset))
    if reset:
        assert est.counters["bad_samples"] == 0
        assert np.hypot(*(poses[-1, :2] - clean[-1, :2])) < 1e-3
    else:
        assert est.counters["bad_samples"] == REZERO_SAMPLES
        # the jump update's own 20 mm of travel is all that is lost (and fixes follow)
        assert np.hypot(*(poses[-1, :2] - clean[-1, :2])) < 0.02


# ------------------------------------------------------------------ the Python backend

CODE = """
import json
import numpy as np
from mecanum import backend
from mecanum.control.controller import Controller
from mecanum.params import VehicleParams
out = {"backend": backend()}
for glitch in (False, True):
    ctl = Controller(VehicleParams(), estimator="kalman")
    rows = []
    for i in range(300):
        theta = np.full(4, 5e-3 * i)
        if glitch and i == 155:
            theta[2] += 1e5
        fix = (0.2, (0.1, 0.0, 0.0)) if i == 250 else None  # 5 rad/s x 0.1 m x 0.2 s
        tau = ctl.tick(theta, np.full(4, 5.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0), fix)
        rows.append(tau.tolist() + ctl.estimate.tolist())
    out[str(glitch)] = [rows, ctl.counters["bad_samples"]]
print(json.dumps(out))
"""


def test_both_backends_hold_the_jump(tmp_path: Path) -> None:
    """The same check on the Python backend (numba hidden by an import hook, as
    tests/test_pure_python.py does) and compiled: counted once, the torques as without it."""
    from test_pure_python import run_backend

    results = {mode: run_backend(tmp_path, mode, CODE) for mode in ("compiled", "hidden")}
    assert results["hidden"]["backend"] == "python"
    for res in results.values():
        clean, glitched = (np.array(res[k][0]) for k in ("False", "True"))
        assert res["False"][1] == 0 and res["True"][1] == 1
        np.testing.assert_allclose(glitched[:, :4], clean[:, :4], rtol=0, atol=1e-6)
        np.testing.assert_allclose(glitched[160:, 4:], clean[160:, 4:], rtol=0, atol=1e-9)
    a, b = (np.array(results[m]["True"][0]) for m in ("compiled", "hidden"))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
