"""Faults of the drives, the encoders and the fixes: each kernel against a hand computation,
the fix plan's timing faults, bursty dropouts' statistics, and closed-loop effects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum.faults import drive_torques, hold_stuck, make_faults, read_encoders
from mecanum.params import EncoderParams, FaultParams, TimingParams, VehicleParams, VisionParams
from mecanum.scenario import ScenarioError, from_dict
from mecanum.sensors import _bursty_arrivals, plan_fixes
from mecanum.sim import fix_plan, simulate

V, T = VehicleParams(), TimingParams()


def _faults(**kw):
    return make_faults(FaultParams(**kw), EncoderParams(), V, T, 10.0, np.random.default_rng(0))


def test_dead_wheel_torque_limits_and_lag() -> None:
    f = _faults(dead_wheel=2, dead_start=0.005, dead_end=0.008, torque_limits=(5, 40, 40, 40))
    cmd = np.array([10.0, 10.0, -50.0, 3.0])
    seen = []
    for i in range(10):
        drive_torques(f, i, cmd)
        seen.append(f.state[0]["tau"].copy())
    seen = np.array(seen)
    np.testing.assert_array_equal(seen[:, 0], 5.0)  # its own limit
    np.testing.assert_array_equal(seen[:, 2], -40.0)  # the vehicle's
    np.testing.assert_array_equal(seen[:, 1], [10, 10, 10, 10, 10, 0, 0, 0, 10, 10])
    lag = _faults(actuator_lag=0.01)
    alpha = 1.0 - math.exp(-T.servo_period / 0.01)
    for _ in range(25):
        drive_torques(lag, 0, np.full(4, 8.0))
    np.testing.assert_allclose(lag.state[0]["tau"], 8.0 * (1 - (1 - alpha) ** 25), rtol=1e-12)


def test_locked_wheel_window() -> None:
    f = _faults(locked_wheel=4, locked_start=0.002, locked_end=0.004)
    flags = []
    for i in range(6):
        drive_torques(f, i, np.zeros(4))
        flags.append(f.state[0]["locked"][3])
    assert flags == [0, 0, 1, 1, 0, 0]


def test_per_wheel_resolution_glitches_and_stuck_reading() -> None:
    f = _faults(
        counts_per_rev=(0, 1024, 4096, 256),
        glitch_rate=2.0,
        stuck_wheel=1,
        stuck_start=0.003,
        stuck_end=0.005,
    )
    q = np.array([0.1234567, 0.1234567, 0.1234567, 0.1234567, 0, 0, 0, 0])
    theta = np.zeros(4)
    read_encoders(f, 0, q, theta)
    for c, cpr in enumerate((0, 1024, 4096, 256)):
        want = q[c] if cpr == 0 else math.floor(q[c] / (2 * math.pi / cpr)) * 2 * math.pi / cpr
        assert theta[c] == want
    # glitches: the reading jumps by +-k counts at the planned ticks and keeps the offset
    assert f.glitch_tick.size > 0 and np.all(np.diff(f.glitch_tick) >= 0)
    last = int(f.glitch_tick[-1])
    read_encoders(f, last, q, theta)
    offset = np.zeros(4)
    for t, w, d in zip(f.glitch_tick, f.glitch_wheel, f.glitch_delta, strict=True):
        assert t <= last
        offset[w] += d
    np.testing.assert_allclose(f.state[0]["glitch_offset"], offset, rtol=0, atol=0)
    # one count each: wheel 1 is ideal (2*pi/4096 rad), the others their own resolution
    step = 2 * math.pi / np.array([4096, 1024, 4096, 256])
    counts = np.abs(f.glitch_delta) / step[f.glitch_wheel]
    np.testing.assert_allclose(counts, 1.0, rtol=1e-12)
    # stuck: wheel 1 holds the value read before its window
    g = _faults(stuck_wheel=1, stuck_start=0.003, stuck_end=0.005)
    out = []
    for i in range(7):
        theta[:] = float(i)
        hold_stuck(g, i, theta)
        out.append(theta[0])
    assert out == [0, 1, 2, 2, 2, 5, 6]


def test_jitter_makes_fixes_arrive_out_of_order_once_a_tick() -> None:
    vis = VisionParams(period=0.2)
    plan = plan_fixes(vis, 20.0, FaultParams(fix_latency_jitter=0.5, seed=3))
    fp = fix_plan(plan, 200, 0, 1e-3, 20_000)
    arrival = fp.arrive[fp.order]
    assert np.all(np.diff(arrival) >= 1)  # one a tick, in arrival order
    assert np.any(np.diff(fp.order) < 0)  # and some out of capture order
    assert np.all(fp.arrive >= fp.capture)
    np.testing.assert_allclose(fp.stamp, fp.capture * 1e-3)  # stamps are the capture times


def test_stale_and_future_stamped_fixes() -> None:
    vis = VisionParams(period=1.0)
    faults = FaultParams(stale_fraction=0.3, stale_delay=4.0, future_fraction=0.2, seed=1)
    plan = plan_fixes(vis, 200.0, faults)
    assert 0.2 < np.mean(plan.delay == 4.0) < 0.4
    assert set(np.unique(plan.stamp_offset)) == {0.0, 1.0}
    fp = fix_plan(plan, 1000, 0, 1e-3, 200_000)
    late = fp.arrive - fp.capture
    # on time or 4 s late; a fix whose tick a stale one already took waits one tick
    assert set(np.unique(late).tolist()) <= {0, 1, 4000, 4001}
    assert np.sum(late >= 4000) > 30


def test_bursty_dropouts_keep_the_loss_rate_and_have_the_burst_length() -> None:
    arrives = _bursty_arrivals(200_000, 0.2, 5.0, np.random.default_rng(4))
    lost = ~arrives
    assert lost.mean() == pytest.approx(0.2, abs=0.01)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    bursts = edges[1::2] - edges[::2]
    assert bursts.mean() == pytest.approx(5.0, rel=0.05)


def _scenario(**sections):
    base = {
        "timing": {"duration": 12.0},
        "trajectory": {"kind": "benchmark"},
        "vision": {"period": 1.0},
    }
    return from_dict({**base, **sections})


def test_a_stale_fix_is_counted_late_by_the_estimators() -> None:
    for est in ("both", "kalman"):
        r = simulate(
            _scenario(estimator={"kind": est}, faults={"stale_fraction": 0.5, "stale_delay": 3.0})
        )
        assert r.counters["late_fixes"] > 0, est
        assert r.counters["fixes_used"] > 0, est


def test_a_dead_wheel_costs_tracking_and_a_locked_wheel_needs_traction() -> None:
    ok = simulate(_scenario(estimator={"kind": "oracle"}))
    dead = simulate(_scenario(estimator={"kind": "oracle"}, faults={"dead_wheel": 1}))
    assert dead.metrics["tracking_position_rms_m"] > 2 * ok.metrics["tracking_position_rms_m"]
    with pytest.raises(ScenarioError) as err:
        _scenario(faults={"locked_wheel": 2})
    assert any(p.startswith("faults.locked_wheel") for p in err.value.problems)
    locked = simulate(
        _scenario(
            estimator={"kind": "oracle"},
            plant={"kind": "traction", "friction": 0.5},
            faults={"locked_wheel": 2, "locked_start": 2.0},
        )
    )
    w2 = locked.column("w2")
    t = locked.column("t")
    assert np.all(w2[t > 2.02] == 0.0) and np.any(w2[t < 2.0] != 0.0)


def test_rate_noise_reaches_the_servo_and_is_seeded() -> None:
    a = simulate(_scenario(faults={"rate_noise": 0.5, "seed": 2}))
    b = simulate(_scenario(faults={"rate_noise": 0.5, "seed": 2}))
    c = simulate(_scenario(faults={"rate_noise": 0.5, "seed": 3}))
    clean = simulate(_scenario())
    assert a.metrics == b.metrics
    assert a.metrics != c.metrics
    assert np.std(a.column("tau1") - clean.column("tau1")) > 0.1


@pytest.mark.parametrize(
    ("faults", "where"),
    [
        ({"dead_wheel": 5}, "faults.dead_wheel"),
        ({"dead_start": 3.0, "dead_end": 1.0}, "faults.dead_end"),
        ({"torque_limits": [1.0, 2.0]}, "faults.torque_limits"),
        ({"counts_per_rev": [1.5, 2, 3, 4]}, "faults.counts_per_rev"),
        ({"burst_length": 0.5}, "faults.burst_length"),
        ({"stale_fraction": 2.0}, "faults.stale_fraction"),
    ],
)
def test_bad_faults_are_refused_naming_the_field(faults: dict, where: str) -> None:
    with pytest.raises(ScenarioError) as err:
        _scenario(faults=faults)
    assert any(p.startswith(where) for p in err.value.problems), err.value.problems


def test_a_window_edge_past_any_run_means_no_end() -> None:
    """Found by the scenario fuzzer (case 3853 of seed 12): dead_end = 2**63 - 1 s overflowed
    the tick conversion; it is the same as inf."""
    from mecanum.scenario import from_dict
    from mecanum.sim import simulate

    def run(end):
        return simulate(
            from_dict(
                {
                    "trajectory": {"kind": "step", "target": [0.3, 0.0, 0.0]},
                    "timing": {"duration": 1.0},
                    "faults": {"dead_wheel": 2, "dead_start": 0.5, "dead_end": end},
                }
            )
        ).metrics

    assert run(9223372036854775807) == run(float("inf"))
