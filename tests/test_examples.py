"""Every example scenario runs through the simulator and gives finite metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mecanum.estimation import registry
from mecanum.scenario import load
from mecanum.sim import simulate

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(path: Path) -> None:
    sc = load(path)
    spec = registry.spec(sc.estimator)
    if spec.requires is not None:  # an estimator behind an extra (WPILib)
        pytest.importorskip(spec.requires)
    result = simulate(sc)
    assert result.metrics["duration_s"] == pytest.approx(sc.duration, abs=sc.timing.servo_period)
    for key, value in result.metrics.items():
        assert math.isfinite(value), key
    assert np.all(np.isfinite(result.log))
    assert np.all(np.isfinite(result.kappa))
    # a run that ends at rest is on target when its estimator sees the true pose
    if sc.estimator == "oracle":
        assert result.metrics["tracking_position_final_m"] < 1e-3
