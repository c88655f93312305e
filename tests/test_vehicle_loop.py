"""examples/vehicle_loop.py keeps working: the deployable Controller wired to every plant
with a camera stub (the example a user copies onto a robot)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "vehicle_loop.py"


def _example():
    spec = importlib.util.spec_from_file_location("vehicle_loop", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("plant", ["kinematic", "traction", "mujoco"])
def test_the_vehicle_loop_runs_on_every_plant(plant: str) -> None:
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    out = _example().run(plant, "kalman", 1.0, 7.0, 3.0, 0.1, 0.005)
    assert math.isfinite(out["tracking_rms_m"]) and out["tracking_rms_m"] < 0.05
    assert out["fixes_used"] == 2 and out["bad_samples"] == 0


def test_the_camera_stub_delivers_late_fixes_of_the_capture_time() -> None:
    cam = _example().CameraStub(period=1.0, latency=0.25, sigma=0.0)
    import numpy as np

    got = [(round(t, 3), cam.sense(t, np.array([t, 0.0, 0.0]))) for t in np.arange(0, 2.6, 0.05)]
    fixes = [(t, f) for t, f in got if f is not None]
    assert [t for t, _ in fixes] == [1.25, 2.25]
    assert [f[0] for _, f in fixes] == pytest.approx([1.0, 2.0])
    assert fixes[0][1][1][0] == pytest.approx(1.0)  # the pose at capture, not at arrival
