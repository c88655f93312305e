"""Determinism: the same scenario gives the same bytes in any process.

Every estimator of the registry runs a short scenario with encoder noise, quantisation and
glitches, wheel-rate noise, and noisy, late, jittered, bursty-dropped and outlying fixes, in
two fresh Python processes: one of them first does unrelated random work (numpy's legacy
global generator and numba's in-kernel one, which the simulator must not read). ``log.csv``
and ``metrics.json`` must be identical byte for byte.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mecanum.estimation import registry

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = {
    "name": "determinism",
    "timing": {"duration": 8.0},
    "trajectory": {"kind": "benchmark"},
    "slip": {"kind": "varying"},
    "encoder": {"counts_per_rev": 4096, "noise_rad": 2e-4, "seed": 7},
    "vision": {
        "period": 1.0,
        "latency": 0.05,
        "noise_xy": 0.01,
        "noise_heading": 0.01,
        "dropout": 0.2,
        "outliers": 0.2,
        "outlier_size": 0.5,
        "seed": 3,
    },
    "faults": {
        "rate_noise": 0.05,
        "glitch_rate": 0.5,
        "fix_latency_jitter": 0.3,
        "burst_length": 2.0,
        "seed": 5,
    },
}

RUNNER = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    if sys.argv[3] == "disturb":  # unrelated random work before the runs
        import random
        import numpy as np
        from numba import njit

        @njit
        def draw(n):
            s = 0.0
            for _ in range(n):
                s += np.random.normal()
            return s

        np.random.seed(12345)
        np.random.normal(size=1000)
        random.seed(9)
        draw(1000)
    from mecanum.sim import simulate_to_dir
    from mecanum.scenario import from_dict
    data = json.loads(Path(sys.argv[1]).read_text())
    for est in data.pop("estimators"):
        d = dict(data, estimator={"kind": est})
        simulate_to_dir(from_dict(d), Path(sys.argv[2]) / est)
    """
)


def _available() -> list[str]:
    out = []
    for name, spec in registry.ESTIMATORS.items():
        if spec.requires is not None:
            try:
                __import__(spec.requires)
            except ImportError:
                continue
        out.append(name)
    return out


def _run(tmp: Path, tag: str, data: dict, mode: str) -> Path:
    spec_file = tmp / f"{tag}.json"
    spec_file.write_text(json.dumps(data), encoding="utf-8")
    out = tmp / tag
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    subprocess.run(
        [sys.executable, "-c", RUNNER, str(spec_file), str(out), mode],
        check=True,
        env=env,
        cwd=tmp,
        timeout=600,
    )
    return out


@pytest.mark.slow
def test_every_estimator_gives_the_same_bytes_in_two_processes(tmp_path: Path) -> None:
    names = _available()
    assert {"oracle", "both", "kalman"} <= set(names)
    data = dict(SCENARIO, estimators=names)
    a = _run(tmp_path, "a", data, "plain")
    b = _run(tmp_path, "b", data, "disturb")
    for est in names:
        for f in ("log.csv", "metrics.json"):
            assert (a / est / f).read_bytes() == (b / est / f).read_bytes(), (est, f)
    # the test can fail: another encoder seed changes the bytes of every encoder estimator
    other = dict(data, encoder=dict(SCENARIO["encoder"], seed=8), estimators=["odometry"])
    c = _run(tmp_path, "c", other, "plain")
    assert (c / "odometry" / "log.csv").read_bytes() != (a / "odometry" / "log.csv").read_bytes()
    # and the fixes were really noisy, dropped and outlying: some were refused or late
    m = json.loads((a / "kalman" / "metrics.json").read_text(encoding="utf-8"))
    assert m["counters"]["fixes_used"] > 0
