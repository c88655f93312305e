"""The robotpy example (examples/robotpy) passes its own tests: ``python -m robotpy test``
(pyfrc's standard tests of every mode, and the example's: the drop-in's estimate within
0.16 m of the simulated truth over the autonomous routine where WPILib's estimator is not,
and the .wpilog it writes)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "robotpy"

MISSING = [m for m in ("wpilib", "pyfrc", "hal") if importlib.util.find_spec(m) is None]


@pytest.mark.slow
@pytest.mark.skipif(bool(MISSING), reason=f"robotpy is not installed ({', '.join(MISSING)})")
def test_robotpy_test_passes(tmp_path: Path) -> None:
    # a copy, so the run writes its logs and caches there, not into the source tree
    robot = tmp_path / "robotpy"
    shutil.copytree(EXAMPLE, robot, ignore=shutil.ignore_patterns("logs", "__pycache__"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("MECANUM_SIM")}
    env.pop("MECANUM_ROBOT_LOG", None)
    run = subprocess.run(
        [sys.executable, "-m", "robotpy", "test", "--", "-q", "-p", "no:cacheprovider"],
        cwd=robot,
        env=env,
        capture_output=True,
        text=True,
        timeout=1500,
    )
    tail = (run.stdout + run.stderr)[-3000:]
    assert run.returncode == 0, tail  # pytest's 5 when it collected nothing
    assert " passed" in run.stdout and "failed" not in run.stdout, tail
