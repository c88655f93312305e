"""Shared hypothesis strategies for the model tests."""

from __future__ import annotations

from hypothesis import strategies as st

from mecanum.params import VehicleParams


def _pos(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


vehicle_params = st.builds(
    VehicleParams,
    mass=_pos(1.0, 500.0),
    yaw_inertia=_pos(0.1, 50.0),
    wheel_inertia=_pos(1e-3, 0.5),
    wheel_radius=_pos(0.02, 0.5),
    half_wheelbase=_pos(0.05, 1.0),
    half_track=_pos(0.05, 1.0),
    viscous_friction=_pos(0.01, 5.0),
)
"""Valid vehicles over a wide but physical range."""

twists = st.lists(_pos(-5.0, 5.0), min_size=3, max_size=3)
"""Body twists [v_x, v_y, omega_z] (m/s, m/s, rad/s)."""
