"""Tests of mecanum.sensors: encoder quantisation and noise, the vision fix plan and Vision."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum.errors import MecanumError
from mecanum.params import EncoderParams, VisionParams
from mecanum.sensors import Encoders, Fix, Vision, plan_fixes, quantise

# ----------------------------------------------------------------------------- encoders


def test_quantise_floors_to_counts() -> None:
    q = 2.0 * math.pi / 1000
    theta = np.array([0.0123, -0.0123, 10.0, q * 3])
    out = np.empty(4)
    quantise(theta, 1000, out)
    assert out[0] == math.floor(0.0123 / q) * q
    assert out[0] == pytest.approx(q, abs=1e-15)  # 0.0123 rad is 1.96 counts
    assert out[1] == pytest.approx(-2 * q, abs=1e-15)  # floor goes towards -inf
    assert out[2] == math.floor(10.0 / q) * q
    assert 0.0 <= 10.0 - out[2] < q
    assert out[3] == pytest.approx(3 * q, abs=1e-15)


def test_quantise_zero_is_ideal() -> None:
    theta = np.array([0.0123, -7.1, 1e6, math.pi])
    out = np.empty(4)
    quantise(theta, 0, out)
    np.testing.assert_array_equal(out, theta)


def test_encoders_ideal_and_quantised() -> None:
    theta = [0.0123, 1.0, -2.0, 3.0]
    np.testing.assert_array_equal(Encoders(EncoderParams()).measure(theta), theta)
    q = 2.0 * math.pi / 1000
    got = Encoders(EncoderParams(counts_per_rev=1000)).measure(theta)
    np.testing.assert_array_equal(got, [math.floor(t / q) * q for t in theta])


def test_encoders_noise_reproducible_by_seed() -> None:
    theta = np.array([1.0, 2.0, 3.0, 4.0])
    a = Encoders(EncoderParams(noise_rad=0.01, seed=4))
    b = Encoders(EncoderParams(noise_rad=0.01, seed=4))
    c = Encoders(EncoderParams(noise_rad=0.01, seed=5))
    ra = np.array([a.measure(theta) for _ in range(200)])
    rb = np.array([b.measure(theta) for _ in range(200)])
    rc = np.array([c.measure(theta) for _ in range(200)])
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(ra, rc)
    err = ra - theta
    assert np.std(err) == pytest.approx(0.01, rel=0.15)
    assert abs(np.mean(err)) < 0.003
    # successive samples draw fresh noise
    assert not np.array_equal(ra[0], ra[1])


def test_encoders_shared_generator() -> None:
    rng1, rng2 = np.random.default_rng(9), np.random.default_rng(9)
    e1 = Encoders(EncoderParams(noise_rad=0.1, seed=0), rng=rng1)
    e2 = Encoders(EncoderParams(noise_rad=0.1, seed=123), rng=rng2)
    np.testing.assert_array_equal(e1.measure(np.zeros(4)), e2.measure(np.zeros(4)))


def test_encoders_reject_bad_angles() -> None:
    enc = Encoders(EncoderParams())
    with pytest.raises(MecanumError, match=r"^wheel_angles:"):
        enc.measure([0.0, 0.0, 0.0])
    with pytest.raises(MecanumError, match=r"^wheel_angles:"):
        enc.measure([0.0, math.nan, 0.0, 0.0])


# ----------------------------------------------------------------------------- fix plan


@pytest.mark.parametrize(
    ("period", "duration", "n"),
    [(3.0, 10.0, 3), (3.0, 9.0, 3), (3.0, 2.9, 0), (0.1, 1.0, 10), (2.5, 40.0, 16)],
)
def test_plan_fix_count_and_times(period: float, duration: float, n: int) -> None:
    plan = plan_fixes(VisionParams(period=period), duration)
    assert plan.capture_times.shape == (n,)
    assert plan.arrives.shape == (n,) and plan.outlier.shape == (n,)
    assert plan.offset.shape == (n, 3)
    assert n == math.floor(duration / period + 1e-9)
    if n:
        assert plan.capture_times[0] == period
        np.testing.assert_allclose(plan.capture_times, period * np.arange(1, n + 1), rtol=1e-15)


def test_plan_disabled_has_no_fixes() -> None:
    plan = plan_fixes(VisionParams(enabled=False), 100.0)
    assert plan.capture_times.shape == (0,) and plan.offset.shape == (0, 3)


def test_plan_dropout_extremes() -> None:
    assert not plan_fixes(VisionParams(period=1.0, dropout=1.0), 100.0).arrives.any()
    assert plan_fixes(VisionParams(period=1.0, dropout=0.0), 100.0).arrives.all()
    frac = plan_fixes(VisionParams(period=0.01, dropout=0.3, seed=2), 100.0).arrives.mean()
    assert frac == pytest.approx(0.7, abs=0.03)


def test_plan_ideal_has_zero_offset() -> None:
    plan = plan_fixes(VisionParams(period=1.0), 50.0)
    np.testing.assert_array_equal(plan.offset, np.zeros((50, 3)))
    assert not plan.outlier.any()


def test_plan_outliers_displace_by_exactly_outlier_size() -> None:
    plan = plan_fixes(
        VisionParams(period=1.0, outliers=1.0, outlier_size=0.7, outlier_heading=0.2, seed=3),
        50.0,
    )
    assert plan.outlier.all()
    np.testing.assert_allclose(np.hypot(plan.offset[:, 0], plan.offset[:, 1]), 0.7, rtol=1e-14)
    np.testing.assert_allclose(np.abs(plan.offset[:, 2]), 0.2, rtol=0, atol=0)
    # random directions and signs
    assert np.ptp(np.arctan2(plan.offset[:, 1], plan.offset[:, 0])) > 3.0
    assert (plan.offset[:, 2] > 0).any() and (plan.offset[:, 2] < 0).any()


def test_plan_partial_outliers_and_noise() -> None:
    plan = plan_fixes(
        VisionParams(period=0.01, outliers=0.2, noise_xy=0.01, noise_heading=0.002, seed=8),
        100.0,
    )
    assert plan.outlier.mean() == pytest.approx(0.2, abs=0.03)
    clean = plan.offset[~plan.outlier]
    assert np.std(clean[:, :2]) == pytest.approx(0.01, rel=0.1)
    assert np.std(clean[:, 2]) == pytest.approx(0.002, rel=0.1)


def test_plan_reproducible() -> None:
    vp = VisionParams(period=0.5, noise_xy=0.02, dropout=0.3, outliers=0.1, seed=6)
    a, b = plan_fixes(vp, 30.0), plan_fixes(vp, 30.0)
    c = plan_fixes(VisionParams(period=0.5, noise_xy=0.02, dropout=0.3, outliers=0.1), 30.0)
    np.testing.assert_array_equal(a.offset, b.offset)
    np.testing.assert_array_equal(a.arrives, b.arrives)
    assert not np.array_equal(a.offset, c.offset)


def test_plan_rejects_bad_duration() -> None:
    with pytest.raises(MecanumError, match=r"^duration:"):
        plan_fixes(VisionParams(), 0.0)


# ----------------------------------------------------------------------------- Vision


def test_vision_latency() -> None:
    vis = Vision(VisionParams(period=1.0, latency=0.25), 3.0)
    assert vis.poll(0.5) is None
    vis.capture(0, [1.0, 2.0, 0.3])  # captured at t = 1 s
    assert vis.poll(1.0) is None
    assert vis.poll(1.2) is None
    fix = vis.poll(1.25)
    assert isinstance(fix, Fix)
    assert fix.capture_time == 1.0
    np.testing.assert_array_equal(fix.pose, [1.0, 2.0, 0.3])
    assert vis.poll(1.3) is None  # delivered once, never repeated
    vis.capture(1, [4.0, 5.0, 0.6])
    assert vis.poll(2.2) is None
    fix2 = vis.poll(2.3)
    assert fix2 is not None and fix2.capture_time == 2.0
    np.testing.assert_array_equal(fix2.pose, [4.0, 5.0, 0.6])


def test_vision_zero_latency_arrives_immediately() -> None:
    vis = Vision(VisionParams(period=1.0), 2.0)
    vis.capture(0, [0.1, 0.2, 0.3])
    fix = vis.poll(1.0)
    assert fix is not None and fix.capture_time == 1.0


def test_vision_dropped_fix_is_none_not_stale() -> None:
    vis = Vision(VisionParams(period=1.0, dropout=1.0), 5.0)
    for k in range(5):
        vis.capture(k, [float(k), 0.0, 0.0])
        assert vis.poll(k + 1.0) is None
        assert vis.poll(k + 1.5) is None


def test_vision_mixed_dropouts_deliver_only_arrivals() -> None:
    vp = VisionParams(period=1.0, dropout=0.5, seed=1)
    vis = Vision(vp, 40.0)
    arrives = vis.plan.arrives
    assert arrives.any() and not arrives.all()
    for k in range(40):
        vis.capture(k, [float(k), 0.0, 0.0])
        fix = vis.poll(k + 1.0)
        if arrives[k]:
            assert fix is not None and fix.pose[0] == float(k)
            assert fix.capture_time == float(k + 1)
        else:
            assert fix is None


def test_vision_adds_plan_offset() -> None:
    vp = VisionParams(period=1.0, noise_xy=0.05, noise_heading=0.01, seed=2)
    vis = Vision(vp, 3.0)
    true = np.array([1.0, -1.0, 0.5])
    vis.capture(1, true)
    fix = vis.poll(2.0)
    assert fix is not None
    np.testing.assert_allclose(fix.pose, true + vis.plan.offset[1], rtol=0, atol=1e-15)
    assert not np.array_equal(fix.pose, true)
