"""The outer position loop (Fig. 4): feedforward, proportional correction, limits."""

from __future__ import annotations

import math

import numpy as np

from mecanum import PositionParams, VehicleParams
from mecanum.control.position import PositionController
from mecanum.kinematics import forward, inverse


def test_feedforward_only_when_on_reference():
    v = VehicleParams()
    pc = PositionController(v, PositionParams())
    est = np.array([1.0, 2.0, math.pi / 2])
    ref = pc.step(est, (0.1, 0.0, 0.0), est)  # world +x while facing +y: strafe right
    np.testing.assert_allclose(ref, inverse(v, (0.0, -0.1, 0.0)), atol=1e-12)


def test_heading_error_is_wrapped():
    v = VehicleParams()
    pc = PositionController(v, PositionParams(kp=(0.0, 0.0, 1.0)))
    # reference 179 deg, estimate -179 deg: error +... wraps to -2 deg, turn clockwise
    ref = pc.step((0, 0, math.radians(179)), (0, 0, 0), (0, 0, math.radians(-179)))
    twist = forward(v, ref)
    np.testing.assert_allclose(twist, (0.0, 0.0, math.radians(-2.0)), atol=1e-12)


def test_speed_limit_and_wheel_desaturation_keep_direction():
    v = VehicleParams()
    pc = PositionController(v, PositionParams(kp=(3, 3, 3), speed_limit=0.4))
    ref = pc.step((10.0, 10.0, 0.0), (0, 0, 0), (0, 0, 0))
    twist = forward(v, ref)
    assert math.isclose(math.hypot(twist[0], twist[1]), 0.4, rel_tol=1e-12)
    assert math.isclose(twist[0], twist[1], rel_tol=1e-12)
    fast = PositionController(v, PositionParams(kp=(3, 3, 3), speed_limit=10.0))
    ref = fast.step((10.0, 10.0, 0.0), (0, 0, 0), (0, 0, 0))
    assert math.isclose(np.max(np.abs(ref)), v.wheel_speed_limit, rel_tol=1e-12)
    tw = forward(v, ref)
    assert math.isclose(tw[0], tw[1], rel_tol=1e-12)


def test_kappa_divides_wheel_references():
    v = VehicleParams()
    pc = PositionController(v, PositionParams())
    kappa = np.array([0.9, 0.95, 1.0, 1.1])
    a = pc.step((0, 0, 0), (0.2, 0.1, 0.3), (0, 0, 0))
    b = pc.step((0, 0, 0), (0.2, 0.1, 0.3), (0, 0, 0), kappa)
    np.testing.assert_allclose(b, a / kappa, atol=1e-12)
