"""The vehicle install, as a robot builder makes it: ``pip install mecanum`` in a fresh venv.

One venv, two checks: with the plain install (numba where it has wheels) constructing and
ticking a Controller imports neither matplotlib nor python-control; then, numba
uninstalled (as on a roboRIO, where it has no wheels), the same code runs on the Python
backend and says so in ``mecanum --version``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CODE = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import mecanum
    from mecanum import VehicleParams
    from mecanum.control.controller import Controller
    out = {"backend": mecanum.backend()}
    ctl = Controller(VehicleParams(), estimator="both")
    for i in range(50):
        fix = (0.02, (0.0, 0.0, 0.0)) if i == 40 else None
        tau = ctl.tick(np.full(4, 1e-3 * i), np.ones(4), (0.1, 0.0, 0.0), (0, 0, 0), fix)
    out["both"] = tau.tolist()
    out["modules"] = sorted(
        m for m in ("matplotlib", "control", "numba") if m in sys.modules
    )
    print(json.dumps(out))
    """
)


def _site_packages_mb(env_dir: Path) -> float:
    total = 0
    for p in env_dir.joinpath("lib").rglob("*"):
        if p.is_file() and "site-packages" in p.parts:
            total += p.stat().st_size
    return total / 1e6


@pytest.mark.slow
def test_the_vehicle_install_is_lean_and_runs_without_numba(tmp_path: Path) -> None:
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / ("Scripts" if os.name == "nt" else "bin") / "python"
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, str(ROOT)], check=True, timeout=900, capture_output=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MECANUM_BACKEND")}
    env["NUMBA_DISABLE_JIT"] = "0"
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")  # this install's kernels, not the suite's

    def run() -> dict:
        done = subprocess.run(
            [str(py), "-c", CODE], env=env, capture_output=True, text=True, timeout=900
        )
        assert done.returncode == 0, done.stderr[-2000:]
        return json.loads(done.stdout.splitlines()[-1])

    plain = run()
    assert "matplotlib" not in plain["modules"] and "control" not in plain["modules"]
    installed = subprocess.run(
        [str(py), "-m", "pip", "list", "--format=json"], check=True, capture_output=True, text=True
    )
    names = {d["name"].lower() for d in json.loads(installed.stdout)}
    assert not {"matplotlib", "control"} & names
    print(f"vehicle install: {_site_packages_mb(env_dir):.0f} MB of site-packages, {sorted(names)}")

    subprocess.run(
        [str(py), "-m", "pip", "uninstall", "-y", "-q", "numba", "llvmlite"],
        check=False,
        capture_output=True,
    )
    bare = run()
    assert bare["backend"] == "python" and bare["modules"] == []
    assert bare["both"] == pytest.approx(plain["both"], rel=1e-9, abs=1e-9)
    version = subprocess.run(
        [str(env_dir / "bin" / "mecanum"), "--version"], capture_output=True, text=True, env=env
    )
    assert "python (numba not installed)" in version.stdout
    print(f"without numba: {_site_packages_mb(env_dir):.0f} MB of site-packages")
    assert sys.version_info >= (3, 11)
