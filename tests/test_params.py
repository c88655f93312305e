"""Tests of mecanum.params: defaults of the design reference and validation messages."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from mecanum.errors import MecanumError
from mecanum.params import (
    EncoderParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
)

VEHICLE_DEFAULTS = {
    "mass": 100.0,
    "yaw_inertia": 8.0,
    "wheel_inertia": 0.05,
    "wheel_radius": 0.10,
    "half_wheelbase": 0.30,
    "half_track": 0.25,
    "viscous_friction": 0.5,
    "torque_limit": 40.0,
    "wheel_speed_limit": 15.0,
}

BAD_POSITIVE = [0, 0.0, -1.0, -1e-300, math.nan, math.inf, -math.inf, "1.0", True, False, None]

# ----------------------------------------------------------------------------- vehicle


def test_vehicle_defaults_match_design_reference() -> None:
    p = VehicleParams()
    assert {f.name for f in fields(p)} == set(VEHICLE_DEFAULTS)
    for name, value in VEHICLE_DEFAULTS.items():
        assert getattr(p, name) == value, name
    assert p.lever == pytest.approx(0.55, abs=1e-15)


def test_vehicle_is_frozen() -> None:
    p = VehicleParams()
    with pytest.raises(AttributeError):
        p.mass = 3.0  # type: ignore[misc]


@pytest.mark.parametrize("field", sorted(VEHICLE_DEFAULTS))
@pytest.mark.parametrize("bad", BAD_POSITIVE, ids=repr)
def test_vehicle_rejects_bad_values_naming_field(field: str, bad: object) -> None:
    with pytest.raises(MecanumError, match=rf"^vehicle\.{field}:"):
        VehicleParams(**{field: bad})


def test_vehicle_accepts_ints_and_the_edges_of_its_ranges() -> None:
    p = VehicleParams(mass=50, wheel_radius=1e-3)
    assert p.mass == 50 and p.wheel_radius == 1e-3
    assert VehicleParams(mass=1e5).mass == 1e5


@pytest.mark.parametrize(
    ("field", "bad", "text"),
    [
        ("wheel_radius", 1e-6, "[0.001, 10] m"),
        ("mass", 1e300, "[0.001, 100000] kg"),
        ("yaw_inertia", 1e300, "[1e-06, 100000] kg·m²"),
        ("wheel_inertia", 1e-300, "[1e-08, 1000] kg·m²"),
    ],
)
def test_vehicle_refuses_values_outside_their_physical_range(
    field: str, bad: float, text: str
) -> None:
    with pytest.raises(MecanumError) as info:
        VehicleParams(**{field: bad})
    assert str(info.value) == f"vehicle.{field}: expected a value in {text}, got {bad!r}"


def test_mecanum_error_is_value_error() -> None:
    assert issubclass(MecanumError, ValueError)


# ----------------------------------------------------------------------------- timing


def test_timing_defaults_and_ticks() -> None:
    t = TimingParams()
    assert (t.servo_period, t.position_period, t.encoder_period) == (1e-3, 1e-2, 1e-3)
    assert t.duration is None
    assert t.position_ticks == 10 and t.encoder_ticks == 1
    t2 = TimingParams(servo_period=2e-4, position_period=5e-3, encoder_period=1e-3)
    assert (t2.position_ticks, t2.encoder_ticks) == (25, 5)


@pytest.mark.parametrize("bad_period", [1.5e-3, 2.5e-3, 5e-4, 1.0000001e-2])
def test_timing_rejects_non_multiple_position_period(bad_period: float) -> None:
    with pytest.raises(MecanumError, match=r"^timing\.position_period:.*integer multiple"):
        TimingParams(position_period=bad_period)


def test_timing_rejects_non_multiple_encoder_period() -> None:
    with pytest.raises(MecanumError, match=r"^timing\.encoder_period:.*integer multiple"):
        TimingParams(encoder_period=1.5e-3)


@pytest.mark.parametrize("field", ["servo_period", "position_period", "encoder_period", "duration"])
@pytest.mark.parametrize("bad", [0.0, -1e-3, math.nan, math.inf, "0.01", True], ids=repr)
def test_timing_rejects_bad_values_naming_field(field: str, bad: object) -> None:
    with pytest.raises(MecanumError, match=rf"^timing\.{field}:"):
        TimingParams(**{field: bad})


# ----------------------------------------------------------------------------- vision


def test_vision_defaults() -> None:
    v = VisionParams()
    assert v.enabled and v.period == 3.0 and v.latency == 0.0
    assert v.dropout == 0.0 and v.outliers == 0.0


@pytest.mark.parametrize("value", [0.0, 0.3, 1.0])
def test_vision_dropout_accepts_unit_interval(value: float) -> None:
    assert VisionParams(dropout=value).dropout == value
    assert VisionParams(outliers=value).outliers == value


@pytest.mark.parametrize("field", ["dropout", "outliers"])
@pytest.mark.parametrize("bad", [-1e-9, 1.0000001, 2.0, math.nan, "0.5"], ids=repr)
def test_vision_probabilities_out_of_range(field: str, bad: object) -> None:
    with pytest.raises(MecanumError, match=rf"^vision\.{field}:"):
        VisionParams(**{field: bad})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"period": 0.0}, "period"),
        ({"period": -1.0}, "period"),
        ({"latency": -0.1}, "latency"),
        ({"latency": 3.0}, "latency"),  # latency must be shorter than the period
        ({"period": 1.0, "latency": 1.5}, "latency"),
        ({"noise_xy": -0.1}, "noise_xy"),
        ({"noise_heading": math.inf}, "noise_heading"),
        ({"outlier_size": -0.5}, "outlier_size"),
        ({"outlier_heading": math.nan}, "outlier_heading"),
    ],
)
def test_vision_rejects_bad_values(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(MecanumError, match=rf"^vision\.{field}:"):
        VisionParams(**kwargs)


# ----------------------------------------------------------------------------- rectification


def test_rectification_defaults() -> None:
    r = RectificationParams()
    assert r.preventive == "off" and r.preventive_code == 0
    assert r.kappa_min < 1.0 < r.kappa_max


@pytest.mark.parametrize(("mode", "code"), [("off", 0), ("paper", 1), ("per-wheel", 2)])
def test_rectification_preventive_modes(mode: str, code: int) -> None:
    assert RectificationParams(preventive=mode).preventive_code == code


@pytest.mark.parametrize("mode", ["Paper", "per_wheel", "", "on", 1])
def test_rectification_rejects_unknown_mode(mode: object) -> None:
    with pytest.raises(MecanumError, match=r"^rectification\.preventive:"):
        RectificationParams(preventive=mode)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kmin", "kmax"), [(1.0, 1.2), (0.5, 1.0), (1.1, 1.2), (0.5, 0.9), (1.2, 0.5)]
)
def test_rectification_kappa_bounds_must_bracket_one(kmin: float, kmax: float) -> None:
    with pytest.raises(MecanumError, match=r"^rectification\.kappa_min/kappa_max:"):
        RectificationParams(kappa_min=kmin, kappa_max=kmax)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kappa_min": 0.0}, "kappa_min"),
        ({"kappa_min": -0.5}, "kappa_min"),
        ({"kappa_max": math.inf}, "kappa_max"),
        ({"smoothing": 0.0}, "smoothing"),
        ({"smoothing": 1.5}, "smoothing"),
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.01}, "forgetting"),
        ({"lowpass_time_constant": 0.0}, "lowpass_time_constant"),
        ({"symptomatic": 1}, "symptomatic"),
        ({"min_travel": -1.0}, "min_travel"),
        ({"skid_threshold": 0.0}, "skid_threshold"),
    ],
)
def test_rectification_rejects_bad_values(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(MecanumError, match=rf"^rectification\.{field}:"):
        RectificationParams(**kwargs)  # type: ignore[arg-type]


def test_rectification_accepts_edges() -> None:
    r = RectificationParams(smoothing=1.0, forgetting=1.0, kappa_min=0.99, kappa_max=1.01)
    assert r.smoothing == 1.0 and r.forgetting == 1.0


# ----------------------------------------------------------------------------- others


def test_encoder_params() -> None:
    assert EncoderParams().counts_per_rev == 0
    assert EncoderParams(counts_per_rev=1000).counts_per_rev == 1000
    for bad in (1.5, True, "1000"):
        with pytest.raises(MecanumError, match=r"^encoder\.counts_per_rev:"):
            EncoderParams(counts_per_rev=bad)  # type: ignore[arg-type]
    with pytest.raises(MecanumError, match=r"^encoder\.counts_per_rev:"):
        EncoderParams(counts_per_rev=-1)
    with pytest.raises(MecanumError, match=r"^encoder\.noise_rad:"):
        EncoderParams(noise_rad=-0.1)


def test_servo_and_position_params() -> None:
    with pytest.raises(MecanumError, match=r"^servo\.design:"):
        ServoParams(design="pid")
    with pytest.raises(MecanumError, match=r"^servo\.poles:"):
        ServoParams(design="poles", poles=(0.5, 0.5, 0.5))
    with pytest.raises(MecanumError, match=r"^servo\.poles\[1\]:"):
        ServoParams(design="poles", poles=(0.5, 1.0))
    assert ServoParams(design="poles", poles=(0.5, -0.5)).poles == (0.5, -0.5)
    with pytest.raises(MecanumError, match=r"^position\.kp:"):
        PositionParams(kp=(1.0, 1.0))  # type: ignore[arg-type]
    with pytest.raises(MecanumError, match=r"^position\.kp\[2\]:"):
        PositionParams(kp=(1.0, 1.0, -1.0))
    with pytest.raises(MecanumError, match=r"^position\.speed_limit:"):
        PositionParams(speed_limit=0.0)
