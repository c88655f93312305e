"""The digital velocity servo (eq. 26-28): design properties and closed-loop behaviour."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from mecanum import MecanumError, ServoParams, VehicleParams, slip
from mecanum.control import servo_design
from mecanum.control.servo import (
    R_TORQUE_BASE,
    VelocityServo,
    augmented,
    auto_r_torque,
    closed_loop,
    design,
)
from mecanum.dynamics import free_wheel_mass_matrix, mass_matrix
from mecanum.plant import KinematicSlipPlant

T_S = 1e-3


def test_placed_poles_are_the_closed_loop_eigenvalues():
    poles = (0.90, 0.95)
    g = design(VehicleParams(), ServoParams(design="poles", poles=poles), T_S)
    want = np.sort(np.array([poles[0]] * 4 + [poles[1]] * 4))
    got = np.sort(g.poles_locked.real)
    np.testing.assert_allclose(got, want, atol=1e-8)
    np.testing.assert_allclose(g.poles_locked.imag, 0.0, atol=1e-8)


def test_eight_distinct_poles_placed():
    poles = (0.80, 0.82, 0.84, 0.86, 0.90, 0.92, 0.94, 0.96)
    g = design(VehicleParams(), ServoParams(design="poles", poles=poles), T_S)
    np.testing.assert_allclose(np.sort(g.poles_locked.real), poles, atol=1e-8)


def test_scipy_dlqr_and_place_equal_python_controls() -> None:
    """Our SciPy LQ and pole placement against python-control's ``dlqr`` and ``place`` on
    the servo's augmented pair and on a random controllable pair, to 1e-9."""
    rng = np.random.default_rng(7)
    a_s, b_s = augmented(VehicleParams(), T_S)
    a_r = rng.normal(size=(5, 5)) * 0.3
    b_r = rng.normal(size=(5, 2))
    for a, b in ((a_s, b_s), (a_r, b_r)):
        n, m = b.shape
        q = np.diag(rng.uniform(0.5, 5.0, n))
        r = np.diag(rng.uniform(1e-4, 1e-2, m))
        want, _, _ = control.dlqr(a, b, q, r)
        got = servo_design.dlqr(a, b, q, r)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    poles = [0.80, 0.82, 0.84, 0.86, 0.90, 0.92, 0.94, 0.96]
    np.testing.assert_allclose(
        servo_design.place(a_s, b_s, poles), control.place(a_s, b_s, poles), rtol=1e-9, atol=1e-6
    )


def test_lq_gain_matches_dlqr_closed_loop():
    """The design against python-control's own LQ on an independently built model: the
    velocity subsystem theta_ddot = M^-1 (tau - D theta_dot) discretised by control.c2d, an
    integrator z[i+1] = z[i] + (ref - theta_dot[i]) appended, control.dlqr's gain and its
    closed-loop eigenvalues."""
    p = VehicleParams()
    sp = ServoParams()
    g = design(p, sp, T_S)
    m_inv = np.linalg.inv(mass_matrix(p))
    cont = control.ss(-p.viscous_friction * m_inv, m_inv, np.eye(4), np.zeros((4, 4)))
    disc = control.c2d(cont, T_S, method="zoh")
    a = np.block([[disc.A, np.zeros((4, 4))], [-np.eye(4), np.eye(4)]])
    b = np.vstack([disc.B, np.zeros((4, 4))])
    q = np.diag([sp.q_velocity] * 4 + [sp.q_integral] * 4)
    # the default torque weight of this vehicle at 1 ms is the base weight (the paper figures'
    # design, unchanged by the automatic weighting)
    assert auto_r_torque(p, sp, T_S) == R_TORQUE_BASE == 1e-4
    gain, _, eig = control.dlqr(a, b, q, R_TORQUE_BASE * np.eye(4))
    # u = -K x with x = [theta_dot; z]: h_rate = K[:, :4], k = -K[:, 4:]
    np.testing.assert_allclose(g.h_rate, gain[:, :4], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(g.k, -gain[:, 4:], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        np.sort_complex(g.poles_locked), np.sort_complex(eig), rtol=0, atol=1e-8
    )
    # h acts on x = [theta; theta_dot] with zeros on theta
    assert g.h.shape == (4, 8)
    np.testing.assert_array_equal(g.h[:, :4], 0.0)
    np.testing.assert_array_equal(g.h[:, 4:], g.h_rate)


def test_default_design_stable_on_locked_and_free_wheel_models():
    p = VehicleParams()
    g = design(p, ServoParams(), T_S)
    assert np.max(np.abs(g.poles_locked)) < 1.0
    assert np.max(np.abs(g.poles_free)) < 1.0
    af, bf = augmented(p, T_S, free_wheel_mass_matrix(p))
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(closed_loop(af, bf, g.h_rate, g.k))),
        np.sort_complex(g.poles_free),
        atol=1e-12,
    )


def test_aggressive_lq_unstable_on_free_wheel_model_is_refused():
    # very cheap torque: a gain tuned on M alone that a free (slipping) wheel cannot take
    with pytest.raises(
        MecanumError, match=r"^servo\.r_torque: raise it to at least ([0-9.e-]+) "
    ) as e:
        design(VehicleParams(), ServoParams(q_velocity=1.0, q_integral=1.0, r_torque=1e-9), T_S)
    assert "free-wheel" in str(e.value)
    # the value it asks for is enough (and 10 % less is not)
    need = float(str(e.value).split("at least ")[1].split()[0])
    design(VehicleParams(), ServoParams(q_velocity=1.0, q_integral=1.0, r_torque=need * 1.01), T_S)
    with pytest.raises(MecanumError):
        design(
            VehicleParams(), ServoParams(q_velocity=1.0, q_integral=1.0, r_torque=need / 1.3), T_S
        )


VEHICLES = {
    "default": VehicleParams(),
    "roller-model": VehicleParams(
        mass=107.92, yaw_inertia=7.39, wheel_inertia=0.00794, viscous_friction=0.02
    ),
    "frc": VehicleParams(
        mass=55.0,
        yaw_inertia=2.5,
        wheel_inertia=0.002,
        wheel_radius=0.0762,
        half_wheelbase=0.26,
        half_track=0.28,
        viscous_friction=0.01,
        torque_limit=10.0,
        wheel_speed_limit=60.0,
    ),
}


@pytest.mark.parametrize("period", [5e-4, 1e-3, 2e-3, 5e-3])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_the_default_design_fits_any_vehicle_and_period(name: str, period: float) -> None:
    """Accepted, stable on the locked and free-wheel models, and a 1 m step settles."""
    from mecanum.params import TimingParams

    v = VEHICLES[name]
    g = design(v, ServoParams(), period)
    assert np.max(np.abs(g.poles_locked)) < 1.0 and np.max(np.abs(g.poles_free)) < 1.0
    timing = TimingParams(servo_period=period, encoder_period=period, duration=12.0)
    assert _step_final_error(v, timing) < 2e-3


def _step_final_error(v: VehicleParams, timing) -> float:
    """Tracking error (m) at the end of a 1 m step in x with the oracle estimator."""
    from mecanum.scenario import Scenario
    from mecanum.sim import simulate
    from mecanum.trajectory import step

    res = simulate(
        Scenario(
            trajectory=step((1.0, 0.0, 0.0)),
            vehicle=v,
            timing=timing,
            estimator="oracle",
            log_period=0.0,
        )
    )
    return res.metrics["tracking_position_final_m"]


# vehicles whose servo the free-wheel stability caps at 5 ms (light wheels, a heavy chassis):
# with the position gains fixed at (3, 3, 3) a 1 m step oscillated for good (39-80 mm off
# after 12 s, the linearised cascade damped 0.01-0.04)
SLOW_SERVO = {
    "heavy-light-wheels": VehicleParams(
        mass=147.35,
        yaw_inertia=8.2162,
        wheel_inertia=0.00391,
        wheel_radius=0.1057,
        half_wheelbase=0.273,
        half_track=0.405,
        viscous_friction=0.0777,
        torque_limit=28.659,
        wheel_speed_limit=14.91,
    ),
    "heavy-short": VehicleParams(
        mass=217.767,
        yaw_inertia=15.7007,
        wheel_inertia=0.02,
        wheel_radius=0.1807,
        half_wheelbase=0.102,
        half_track=0.413,
        viscous_friction=0.0109,
        torque_limit=50.638,
        wheel_speed_limit=14.2,
    ),
}


@pytest.mark.parametrize("name", sorted(SLOW_SERVO))
def test_the_automatic_position_gains_fit_a_slow_servo(name: str) -> None:
    """The position gains come down with the servo's speed, and the 1 m step settles with
    little overshoot (simulated: the nonlinear loop, not the linear model that chose them)."""
    from mecanum.control.cascade import position_gains
    from mecanum.params import PositionParams, TimingParams

    v = SLOW_SERVO[name]
    timing = TimingParams(servo_period=5e-3, encoder_period=5e-3, duration=12.0)
    kp = position_gains(v, timing, ServoParams(), PositionParams())
    assert 0.3 < kp[0] < 3.0 and kp[0] == kp[1] == kp[2]
    assert _step_final_error(v, timing) < 2e-3


def test_the_default_vehicle_keeps_the_papers_position_gains() -> None:
    from mecanum.control.cascade import position_gains
    from mecanum.params import PositionParams, TimingParams

    for t in (5e-4, 1e-3, 2e-3):
        timing = TimingParams(servo_period=t, encoder_period=t)
        assert position_gains(VehicleParams(), timing, ServoParams(), PositionParams()) == (
            3.0,
            3.0,
            3.0,
        )


def test_a_position_loop_the_servo_makes_unstable_is_refused_when_the_file_loads() -> None:
    """Explicit gains the slow servo cannot carry: refused at load, naming position.kp and
    the largest stable gains, which are then accepted (and 10 % more are not)."""
    import dataclasses

    from mecanum.scenario import ScenarioError, from_dict

    v = dataclasses.asdict(SLOW_SERVO["heavy-light-wheels"])
    data = {
        "trajectory": {"kind": "step", "target": [1.0, 0.0, 0.0]},
        "vehicle": v,
        "timing": {"servo_period": 5e-3, "encoder_period": 5e-3},
        "position": {"kp": [8.0, 8.0, 8.0]},
    }
    with pytest.raises(ScenarioError, match=r"position\.kp: the position loop .* is unstable"):
        from_dict(data)
    try:
        from_dict(data)
    except ScenarioError as e:
        msg = str(e)
    limit = float(msg.split("at most [")[1].split(",")[0])
    assert 1.0 < limit < 8.0
    from_dict({**data, "position": {"kp": [limit * 0.99] * 3}})
    with pytest.raises(ScenarioError):
        from_dict({**data, "position": {"kp": [limit * 1.1] * 3}})


def test_a_light_fast_vehicle_is_designed_at_half_a_millisecond() -> None:
    """Stable with a 1.5 s time constant at 0.5 ms (|z| 0.99874): refused while the margin
    was a fixed |z| < 0.999 (0.5 s there), accepted with the margin a time constant."""
    v = VehicleParams(
        mass=18.997,
        yaw_inertia=1.6258,
        wheel_inertia=0.000245,
        wheel_radius=0.1861,
        half_wheelbase=0.243,
        half_track=0.393,
        viscous_friction=0.0221,
        torque_limit=6.88,
        wheel_speed_limit=8.84,
    )
    g = design(v, ServoParams(), 5e-4)
    assert g.spectral_radius < math.exp(-5e-4 / 1.0)


def test_unstable_pole_request_is_refused_at_construction():
    with pytest.raises(MecanumError, match=r"servo\.poles\[0\]"):
        ServoParams(design="poles", poles=(1.2, 0.9))


def _step(torque_limit: float, anti_windup: bool, ref: float = 10.0, n: int = 6000):
    p = VehicleParams(torque_limit=torque_limit)
    g = design(p, ServoParams(), T_S)
    plant = KinematicSlipPlant(p, slip.none(), T_S)
    servo = VelocityServo(g, p.torque_limit, anti_windup)
    r = np.full(4, ref)
    peak = 0.0
    saturated = 0
    for _ in range(n):
        tau = servo.step(plant.wheel_rates, r)
        saturated += bool(np.any(np.abs(tau) >= p.torque_limit - 1e-12))
        assert np.all(np.abs(tau) <= p.torque_limit + 1e-12)
        plant.step(tau, T_S)
        peak = max(peak, float(plant.wheel_rates.max()))
    return plant.wheel_rates, (peak - ref) / ref, saturated


def test_wheel_speed_step_settles_with_zero_steady_state_error():
    rates, overshoot, _ = _step(torque_limit=40.0, anti_windup=True)
    np.testing.assert_allclose(rates, 10.0, atol=1e-9)
    assert overshoot < 0.01


def test_anti_windup_bounds_overshoot_under_saturation():
    _, over_aw, sat_aw = _step(torque_limit=8.0, anti_windup=True)
    _, over_raw, sat_raw = _step(torque_limit=8.0, anti_windup=False)
    assert sat_aw > 100  # the limit is really active
    assert over_aw < 0.01  # conditional integration: no wind-up overshoot
    assert over_raw > 0.2  # without it the integrator winds up (measured: ~41 %)
    assert sat_raw > sat_aw
