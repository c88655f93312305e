"""The kernels as plain Python (NUMBA_DISABLE_JIT=1) compute what the compiled core computes:
the function forms checked against each other, for every compiled family and the packed
deployable tick."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

CODE = textwrap.dedent(
    """
    import json
    import numpy as np
    from mecanum import TimingParams, VehicleParams, slip, trajectory
    from mecanum.control.controller import Controller
    from mecanum.scenario import Scenario
    from mecanum.sim import simulate
    out = {}
    for est in ("oracle", "both", "preventive-paper", "kalman"):
        sc = Scenario(trajectory=trajectory.benchmark(), slip=slip.scenario("varying"),
                      estimator=est, timing=TimingParams(duration=3.5))
        r = simulate(sc)
        out[est] = [r.metrics["tracking_position_rms_m"], r.metrics["estimation_position_rms_m"],
                    *r.kappa.tolist(), *r.final_pose.tolist()]
    ctl = Controller(VehicleParams(), estimator="kalman")
    taus = []
    for i in range(200):
        fix = (0.1, (0.0, 0.0, 0.0)) if i == 150 else None
        angles = np.full(4, 1e-3 * i)
        taus.append(ctl.tick(angles, np.ones(4), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0), fix).tolist())
    out["controller"] = [taus, ctl.estimate.tolist(), ctl.counters["fixes_used"]]
    print(json.dumps(out))
    """
)


def _run(disable_jit: bool) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env["NUMBA_DISABLE_JIT"] = "1" if disable_jit else "0"
    done = subprocess.run(
        [sys.executable, "-c", CODE],
        check=True,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return json.loads(done.stdout)


@pytest.mark.slow
def test_plain_python_kernels_equal_the_compiled_ones() -> None:
    plain, compiled = _run(True), _run(False)
    assert plain.keys() == compiled.keys()
    for key in plain:
        if key == "controller":
            continue
        np.testing.assert_allclose(plain[key], compiled[key], rtol=1e-12, atol=1e-15)
        assert compiled[key][0] > 1e-3  # the runs really moved and tracked with an error
    taus_p, est_p, used_p = plain["controller"]
    taus_c, est_c, used_c = compiled["controller"]
    np.testing.assert_allclose(taus_p, taus_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(est_p, est_c, rtol=1e-12, atol=1e-15)
    assert used_p == used_c == 1
    assert np.ptp(np.array(taus_c)) > 0.1
