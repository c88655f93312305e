"""Tests of mecanum.slip: scenario values, table/step/sine profiles, the seeded OU process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum import slip
from mecanum.errors import MecanumError
from mecanum.slip import SlipProfile


def test_none_and_constant() -> None:
    np.testing.assert_array_equal(slip.none().at(12.3), np.zeros(4))
    p = slip.constant((0.01, 0.02, 0.03, -0.04))
    for t in (-1.0, 0.0, 5.0, 1e6):
        np.testing.assert_array_equal(p.at(t), [0.01, 0.02, 0.03, -0.04])


@pytest.mark.parametrize("t", [0.0, 7.5, 40.0])
def test_scenario_constant_and_uneven(t: float) -> None:
    np.testing.assert_allclose(slip.scenario("constant").at(t), [0.05] * 4, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        slip.scenario("uneven").at(t), [0.05, 0.08, 0.03, 0.06], rtol=0, atol=1e-15
    )
    np.testing.assert_array_equal(slip.scenario("none").at(t), np.zeros(4))


def test_scenario_varying() -> None:
    p = slip.scenario("varying")
    s = {t: p.at(t) for t in (0.0, 5.0, 10.0, 15.0, 20.0, 24.9, 25.0, 30.0)}
    # s1: 0.02, ramp 10 s -> 20 s to 0.06
    assert s[5.0][0] == pytest.approx(0.02, abs=1e-12)
    assert s[10.0][0] == pytest.approx(0.02, abs=1e-12)
    assert s[15.0][0] == pytest.approx(0.04, abs=1e-12)
    assert s[20.0][0] == pytest.approx(0.06, abs=1e-12)
    assert s[30.0][0] == pytest.approx(0.06, abs=1e-12)
    # s2 = 0.04 + 0.02 sin(2 pi t / 20)
    assert s[0.0][1] == pytest.approx(0.04, abs=1e-12)
    assert s[5.0][1] == pytest.approx(0.06, abs=1e-12)  # sine peak
    assert s[15.0][1] == pytest.approx(0.02, abs=1e-12)  # trough
    assert s[10.0][1] == pytest.approx(0.04, abs=1e-12)
    # s3: 0.03 stepping to 0.06 at 25 s
    assert s[24.9][2] == pytest.approx(0.03, abs=1e-12)
    assert s[25.0][2] == pytest.approx(0.06, abs=1e-12)
    assert s[30.0][2] == pytest.approx(0.06, abs=1e-12)
    assert p.at(math.nextafter(25.0, 0.0))[2] == pytest.approx(0.03, abs=1e-12)
    # s4 constant
    for v in s.values():
        assert v[3] == pytest.approx(0.04, abs=1e-12)


def test_scenario_unknown() -> None:
    with pytest.raises(MecanumError, match=r"^slip\.kind:"):
        slip.scenario("icy")


def test_table_interpolation_and_hold() -> None:
    p = slip.table(
        [
            [1.0, 0.0, 0.1, 0.2, -0.1],
            [3.0, 0.2, 0.1, 0.0, 0.1],
            [5.0, 0.2, 0.3, 0.0, 0.1],
        ]
    )
    np.testing.assert_allclose(p.at(0.0), [0.0, 0.1, 0.2, -0.1], atol=1e-15)  # held before
    np.testing.assert_allclose(p.at(1.0), [0.0, 0.1, 0.2, -0.1], atol=1e-15)
    np.testing.assert_allclose(p.at(2.0), [0.1, 0.1, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(p.at(2.5), [0.15, 0.1, 0.05, 0.05], atol=1e-15)
    np.testing.assert_allclose(p.at(3.0), [0.2, 0.1, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(p.at(4.0), [0.2, 0.2, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(p.at(9.0), [0.2, 0.3, 0.0, 0.1], atol=1e-15)  # held after
    batch = p.at(np.array([0.0, 2.0, 9.0]))
    assert batch.shape == (3, 4)
    np.testing.assert_allclose(batch[1], [0.1, 0.1, 0.1, 0.0], atol=1e-15)


def test_table_step_in_the_middle() -> None:
    p = slip.table(
        [
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [2.0, 0.1, 0.1, 0.1, 0.1],
            [2.0, 0.3, 0.3, 0.3, 0.3],
            [4.0, 0.5, 0.5, 0.5, 0.5],
        ]
    )
    np.testing.assert_allclose(p.at(1.0), [0.05] * 4, atol=1e-15)
    np.testing.assert_allclose(p.at(1.999999), [0.09999995] * 4, atol=1e-12)
    np.testing.assert_allclose(p.at(2.0), [0.3] * 4, atol=1e-15)
    np.testing.assert_allclose(p.at(3.0), [0.4] * 4, atol=1e-15)


def test_step() -> None:
    p = slip.step(2.0, (0.0, 0.01, 0.02, 0.03), (0.1, 0.11, 0.12, 0.13))
    np.testing.assert_allclose(p.at(0.0), [0.0, 0.01, 0.02, 0.03], atol=1e-15)
    np.testing.assert_allclose(p.at(1.999), [0.0, 0.01, 0.02, 0.03], atol=1e-15)
    np.testing.assert_allclose(p.at(2.0), [0.1, 0.11, 0.12, 0.13], atol=1e-15)
    np.testing.assert_allclose(p.at(100.0), [0.1, 0.11, 0.12, 0.13], atol=1e-15)
    with pytest.raises(MecanumError, match=r"^slip\.time:"):
        slip.step(-1.0, (0.0,) * 4, (0.1,) * 4)


def test_sine() -> None:
    p = slip.sine((0.1, 0.0, 0.05, 0.0), (0.05, 0.1, 0.0, 0.02), (4.0, 2.0, 1.0, 8.0))
    for t in (0.0, 0.3, 1.0, 2.7):
        want = [
            0.1 + 0.05 * math.sin(2 * math.pi * t / 4.0),
            0.1 * math.sin(2 * math.pi * t / 2.0),
            0.05,
            0.02 * math.sin(2 * math.pi * t / 8.0),
        ]
        np.testing.assert_allclose(p.at(t), want, rtol=0, atol=1e-15)
    ph = slip.sine((0.0,) * 4, (0.1,) * 4, (1.0,) * 4, (math.pi / 2,) * 4)
    np.testing.assert_allclose(ph.at(0.0), [0.1] * 4, atol=1e-15)
    with pytest.raises(MecanumError, match=r"^slip\.period:"):
        slip.sine((0.0,) * 4, (0.1,) * 4, (1.0, 0.0, 1.0, 1.0))


# ----------------------------------------------------------------------------- OU process


def test_random_ou_reproducible_and_seed_dependent() -> None:
    kw = {"mean": (0.05,) * 4, "sigma": (0.02,) * 4, "time_constant": 1.0, "duration": 10.0}
    a = slip.random_ou(seed=7, **kw)
    b = slip.random_ou(seed=7, **kw)
    c = slip.random_ou(seed=8, **kw)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.times, b.times)
    assert not np.array_equal(a.values, c.values)
    t = np.linspace(0.0, 10.0, 57)
    np.testing.assert_array_equal(a.at(t), b.at(t))
    # sampled every 10 ms over the duration, starting at the mean
    assert a.times[0] == 0.0 and a.times[-1] == pytest.approx(10.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(a.times), 0.01, rtol=1e-9)
    np.testing.assert_array_equal(a.values[0], [0.05] * 4)


def test_random_ou_stays_in_bounds() -> None:
    p = slip.random_ou((0.0, 0.1, -0.05, 0.2), (0.2,) * 4, 0.5, 50.0, seed=3, low=-0.1, high=0.25)
    assert p.values.min() >= -0.1 and p.values.max() <= 0.25
    # the bounds are actually reached (clipping, not a narrow process)
    assert p.values.min() == -0.1 and p.values.max() == 0.25
    ts = np.linspace(0.0, 50.0, 1001)
    s = p.at(ts)
    assert s.min() >= -0.1 - 1e-15 and s.max() <= 0.25 + 1e-15


def test_random_ou_stationary_statistics() -> None:
    mean = np.array([0.05, 0.0, 0.1, -0.02])
    sigma = np.array([0.01, 0.02, 0.005, 0.015])
    p = slip.random_ou(mean, sigma, 0.5, 500.0, seed=11, low=-0.5, high=0.5)
    v = p.values[500:]  # drop the first 5 s (start at the mean)
    np.testing.assert_allclose(v.mean(axis=0), mean, atol=0.2 * sigma.max())
    np.testing.assert_allclose(v.std(axis=0), sigma, rtol=0.2)
    # correlation time: lag-one autocorrelation of the samples = exp(-dt / tau)
    x = v[:, 1] - v[:, 1].mean()
    rho = (x[1:] @ x[:-1]) / (x @ x)
    assert rho == pytest.approx(math.exp(-0.01 / 0.5), abs=0.01)


def test_random_ou_rejects_bad_arguments() -> None:
    base = {"mean": (0.0,) * 4, "sigma": (0.01,) * 4, "time_constant": 1.0, "duration": 1.0}
    with pytest.raises(MecanumError, match=r"^slip\.low/high:"):
        slip.random_ou(seed=0, low=0.2, high=0.1, **base)
    with pytest.raises(MecanumError, match=r"^slip\.high:"):
        slip.random_ou(seed=0, high=1.0, **base)
    with pytest.raises(MecanumError, match=r"^slip\.time_constant:"):
        slip.random_ou(**{**base, "time_constant": 0.0}, seed=0)
    with pytest.raises(MecanumError, match=r"^slip\.duration:"):
        slip.random_ou(**{**base, "duration": -1.0}, seed=0)
    with pytest.raises(MecanumError, match=r"^slip\.mean:"):
        slip.random_ou(**{**base, "mean": (0.0,) * 3}, seed=0)


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "values",
    [(1.0, 0.0, 0.0, 0.0), (0.0, -1.0, 0.0, 0.0), (0.0, 0.0, 1.5, 0.0), (0.0, 0.0, 0.0, -2.0)],
)
def test_slip_magnitude_one_rejected(values: tuple[float, ...]) -> None:
    wheel = next(i for i, v in enumerate(values) if v != 0.0) + 1
    with pytest.raises(MecanumError, match=rf"^slip\.values: expected \|s\| < 1.*wheel {wheel} "):
        slip.constant(values)
    with pytest.raises(MecanumError, match=rf"^slip\.after: expected \|s\| < 1.*wheel {wheel} "):
        slip.step(1.0, (0.0,) * 4, values)
    profile = slip.constant((0.0,) * 4)  # assembled directly: the profile's own names
    with pytest.raises(MecanumError, match=rf"^slip\.values, slip\.amplitude: .*wheel {wheel} "):
        SlipProfile(
            profile.times, np.array([values]), profile.amplitude, profile.period, profile.phase
        )


def test_slip_sine_peak_rejected() -> None:
    with pytest.raises(MecanumError, match=r"^slip\.offset, slip\.amplitude: .* wheel 1 is 1$"):
        slip.sine((0.5, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (1.0,) * 4)
    with pytest.raises(MecanumError, match=r"^slip\.table: .* row 2 wheel 4 is 1$"):
        slip.table([[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.99, 0.0, 1.0]])


def test_slip_profile_validation() -> None:
    with pytest.raises(MecanumError, match=r"^slip\.table: expected non-decreasing times.*row 2"):
        slip.table([[1.0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0]])
    with pytest.raises(MecanumError, match=r"^slip\.times:.*non-decreasing"):
        SlipProfile(np.array([1.0, 0.5]), np.zeros((2, 4)), np.zeros(4), np.ones(4), np.zeros(4))
    with pytest.raises(MecanumError, match=r"^slip\.table:"):
        slip.table([[0.0, 0.0, 0.0, 0.0]])
    with pytest.raises(MecanumError, match=r"^slip\.values:"):
        slip.constant((0.0, math.nan, 0.0, 0.0))
    with pytest.raises(MecanumError, match=r"^slip\.times:"):
        SlipProfile(np.zeros(0), np.zeros((0, 4)), np.zeros(4), np.ones(4), np.zeros(4))
    with pytest.raises(MecanumError, match=r"^slip\.values:"):
        SlipProfile(np.zeros(2), np.zeros((1, 4)), np.zeros(4), np.ones(4), np.zeros(4))


def test_slip_profile_arrays_are_read_only() -> None:
    p = slip.constant((0.01, 0.02, 0.03, 0.04))
    with pytest.raises(ValueError, match="read-only"):
        p.values[0, 0] = 0.5


def test_random_ou_rejects_negative_sigma() -> None:
    with pytest.raises(MecanumError, match=r"^slip\.sigma:"):
        slip.random_ou((0.0,) * 4, (-0.01, 0.01, 0.01, 0.01), 1.0, 1.0, seed=0)
