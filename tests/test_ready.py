"""Ready once constructed: no tick, update, fix, reset or property read compiles.

Every compiled entry point's specialisations are counted after construction and again
after a drive with fixes, resets and property reads: none may be added (a new one is a
compile inside the robot loop: seconds on a fresh install)."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum import VehicleParams, _jit
from mecanum.control import controller as ctl_module
from mecanum.estimation import bank, family

pytestmark = pytest.mark.skipif(not _jit.COMPILED, reason="the Python backend compiles nothing")


def _dispatchers(*modules) -> dict[str, object]:
    out = {}
    for mod in modules:
        for name, f in vars(mod).items():
            if hasattr(f, "signatures") and hasattr(f, "py_func"):
                out[f"{mod.__name__}.{name}"] = f
    return out


def _counts(ds) -> dict[str, int]:
    return {k: len(f.signatures) for k, f in ds.items()}


@pytest.mark.parametrize("estimator", ["both", "kalman", "oracle-slip"])
def test_a_constructed_controller_never_compiles(estimator: str) -> None:
    ds = _dispatchers(ctl_module, family)
    c = ctl_module.Controller(VehicleParams(), estimator=estimator)
    before = _counts(ds)
    kw = {"pose": np.zeros(3)} if estimator.startswith("oracle") else {}
    if estimator == "oracle-slip":
        kw["slip"] = np.full(4, 0.05)
    for i in range(300):
        fix = (0.1 * (i // 100), (0.001, 0.0, 0.0)) if i % 100 == 50 else None
        # readings as a user's code gives them: lists, float32, a strided view
        angles = [1e-3 * i] * 4 if i % 3 == 0 else np.full(8, 1e-3 * i, np.float32)[::2]
        c.tick(angles, np.ones(4), (0.1, 0.0, 0.0), np.zeros(3), fix, **kw)
        _ = c.kappa, c.estimate, c.counters
    assert _counts(ds) == before


def test_a_constructed_drop_in_never_compiles() -> None:
    pytest.importorskip("wpimath")
    from wpimath.geometry import Pose2d, Rotation2d
    from wpimath.kinematics import MecanumDriveWheelPositions

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator
    from test_dropin import KIN as kin

    ds = _dispatchers(bank)
    est = SlipAwareMecanumDrivePoseEstimator(
        kin, Rotation2d(0), MecanumDriveWheelPositions(), Pose2d()
    )
    before = _counts(ds)
    for i in range(1, 200):
        w = MecanumDriveWheelPositions()
        w.frontLeft = w.frontRight = w.rearLeft = w.rearRight = 0.01 * i
        est.updateWithTime(0.02 * i if i % 2 else int(i) * 0.02, Rotation2d(0.0), w)
        if i % 10 == 0:
            est.addVisionMeasurement(Pose2d(0.0095 * i, 0.0, Rotation2d(0.0)), 0.02 * i - 0.05)
        if i % 50 == 0:
            est.addVisionMeasurement(Pose2d(0.01 * i, 0, Rotation2d(0)), 0.02 * i, (0.1, 0.2, 0.3))
            est.sampleAt(0.02 * i - 0.1)
            est.resetPose(est.getEstimatedPosition())
        _ = est.kappa, est.counters, est.model
    assert _counts(ds) == before
