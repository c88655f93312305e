"""The Python backend computes what the compiled core computes.

Each run is a subprocess: one with numba importable (the compiled kernels), one where an
import hook makes ``import numba`` fail, as on a machine numba has no wheels for (the
roboRIO), and one with ``NUMBA_DISABLE_JIT=1``. Every compiled estimator's closed loop in
the simulator, and the deployable Controller tick by tick (torques, estimate, kappa), must
agree to 1e-9."""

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

BLOCK_NUMBA = textwrap.dedent(
    """
    import sys

    class _NoNumba:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("numba", "llvmlite"):
                raise ImportError(f"{name} is hidden for this test")
            return None

    sys.meta_path.insert(0, _NoNumba())
    """
)

CODE = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from mecanum import TimingParams, VehicleParams, backend, slip, trajectory
    from mecanum.control.controller import Controller
    from mecanum.estimation import registry
    from mecanum.scenario import Scenario
    from mecanum.sim import simulate
    out = {"backend": backend(), "numba_loaded": "numba" in sys.modules}
    for est in registry.names(compiled=True):
        sc = Scenario(trajectory=trajectory.benchmark(), slip=slip.scenario("varying"),
                      estimator=est, timing=TimingParams(duration=3.5))
        r = simulate(sc)
        out[est] = [r.metrics["tracking_position_rms_m"], r.metrics["estimation_position_rms_m"],
                    *r.kappa.tolist(), *r.final_pose.tolist()]
    for est in ("both", "kalman", "preventive-per-wheel"):
        ctl = Controller(VehicleParams(), estimator=est)
        rows = []
        for i in range(400):
            fix = (0.1, (0.004, -0.002, 0.001)) if i == 150 else None
            fix = (0.3, (0.009, 0.003, -0.002)) if i == 350 else fix
            angles = np.array([1.0, 1.1, 0.9, 1.05]) * 1e-3 * i
            tau = ctl.tick(angles, np.ones(4), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0), fix)
            rows.append(tau.tolist() + ctl.estimate.tolist() + ctl.kappa.tolist())
        out["controller-" + est] = [rows, ctl.counters["fixes_used"]]
    print(json.dumps(out))
    """
)


def run_backend(tmp_path: Path, mode: str, code: str, *, timeout: float = 900) -> dict:
    """Run ``code`` (which prints one JSON document as its last line) in a fresh Python:
    ``compiled``, ``disabled`` (NUMBA_DISABLE_JIT) or ``hidden`` (numba unimportable, by
    the :data:`BLOCK_NUMBA` import hook); ``tests/`` is importable."""
    env = dict(os.environ)
    paths = [str(ROOT / "src"), str(ROOT / "tests"), env.get("PYTHONPATH", "")]
    env.pop("MECANUM_BACKEND", None)
    env["NUMBA_DISABLE_JIT"] = "1" if mode == "disabled" else "0"
    if mode == "hidden":
        hook = tmp_path / "hide"
        hook.mkdir(exist_ok=True)
        (hook / "sitecustomize.py").write_text(BLOCK_NUMBA, encoding="utf-8")
        paths.insert(0, str(hook))
    env["PYTHONPATH"] = os.pathsep.join(paths)
    done = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _run(tmp_path: Path, mode: str) -> dict:
    return run_backend(tmp_path, mode, CODE)


@pytest.mark.slow
def test_python_backend_equals_the_compiled_one(tmp_path: Path) -> None:
    compiled = _run(tmp_path, "compiled")
    hidden = _run(tmp_path, "hidden")
    assert compiled["backend"] == "numba" and compiled["numba_loaded"]
    assert hidden["backend"] == "python" and not hidden["numba_loaded"]
    assert hidden.keys() == compiled.keys()
    for key in compiled:
        if key in ("backend", "numba_loaded"):
            continue
        if key.startswith("controller-"):
            rows_p, used_p = hidden[key]
            rows_c, used_c = compiled[key]
            np.testing.assert_allclose(rows_p, rows_c, rtol=1e-9, atol=1e-9, err_msg=key)
            assert used_p == used_c >= 1, key  # fixes were used, the same on both backends
            assert np.ptp(np.array(rows_c)[:, :4]) > 0.1  # the torques really moved
            continue
        np.testing.assert_allclose(hidden[key], compiled[key], rtol=1e-9, atol=1e-12, err_msg=key)
        assert compiled[key][0] > 1e-3  # the runs really moved and tracked with an error


@pytest.mark.slow
def test_disabled_jit_is_the_python_backend(tmp_path: Path) -> None:
    disabled = _run(tmp_path, "disabled")
    assert disabled["backend"] == "python" and disabled["numba_loaded"]
    hidden = _run(tmp_path, "hidden")
    for key in ("kalman", "both", "controller-kalman"):
        assert disabled[key] == hidden[key], key  # the same Python, to the bit
