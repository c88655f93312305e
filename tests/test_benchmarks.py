"""Smoke test of the benchmark script: it runs and reports every documented figure.

No timing is asserted here (speed is measured by benchmarks/bench_sim.py, not by tests).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KEYS = (
    "realtime_factor_single",
    "batch_steps_per_s",
    "tick_median_us",
    "tick_p99_us",
    "peak_rss_mb_1h",
    "speedup_vs_forced_response",
    "wpilib_update_us",
    "estimator_update_us",
)


@pytest.mark.slow
def test_bench_sim_quick_json():
    """The benchmark runs and reports every figure (the compile measurement, a minute of
    compiling from an empty cache, is left to the benchmark itself)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    script = str(ROOT / "benchmarks" / "bench_sim.py")
    out = subprocess.run(
        [sys.executable, script, "--quick", "--json", "--no-compile"],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
        check=True,
    )
    data = json.loads(out.stdout)
    for key in KEYS:
        assert key in data, key
        assert isinstance(data[key], float), key
        assert math.isfinite(data[key]) and data[key] > 0.0, (key, data[key])
    # the linear closed loop and the simulator agree (an exactness check, not a timing)
    assert data["max_diff_vs_forced_response_m"] < 1e-6


def _bench_dropin(*args: str) -> str:
    """stdout of ``benchmarks/bench_dropin.py`` with ``args`` (the package from src/)."""
    path = os.pathsep.join([str(ROOT / "src"), str(ROOT / "benchmarks")])
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_dropin.py"), *args],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": path},
        timeout=900,
        check=True,
    ).stdout


@pytest.mark.slow
def test_bench_dropin_quick_at_a_robot_loop_with_outliers():
    """The drop-in benchmark runs at a 20 ms loop with a 2 Hz camera and 5 % outliers, and
    prints its rows: the drop-in ahead of best-tuned WPILib on both (a smoke test with a
    floor: each ratio above 1)."""
    pytest.importorskip("wpimath")
    out = _bench_dropin("--quick", "--loop", "0.02", "--fix-period", "0.5", "--outliers", "0.05")
    table, _, limits = out.partition("fix-limit comparators")
    rows = [line.split() for line in table.splitlines() if line.startswith("varying-")]
    assert [r[0] for r in rows] == ["varying-ideal", "varying-noisy"]
    for r in rows:
        assert float(r[-2]) > 1.0  # WPILib / ours after the first fix
    # the comparators told the true slip: a row per kind of fix, every figure a number
    rows = [line.split() for line in limits.splitlines() if line.startswith("varying-")]
    assert [r[0] for r in rows] == ["varying-ideal", "varying-noisy"]
    for r in rows:
        assert all(math.isfinite(float(x.removesuffix("mm"))) for x in r[1:] if x != "exact")
    assert "robot loop 20 ms, a fix every 0.5 s" in out and "outliers 5 %" in out


@pytest.mark.slow
def test_bench_dropin_same_arguments_is_never_worse_than_wpilib():
    """--same-args --quick: the drop-in and WPILib's estimator built with the same
    arguments (WPILib's defaults and a sweep), on varying slip with exact and 10 mm fixes:
    every worst ratio ours / WPILib is at most 1 (to rounding)."""
    pytest.importorskip("wpimath")
    out = _bench_dropin("--same-args", "--quick")
    rows = [line.split() for line in out.splitlines() if line.startswith("varying ")]
    assert [r[1] for r in rows] == ["exact", "10mm"]
    for r in rows:
        whole, after = float(r[2]), float(r[3])
        assert 0.0 < whole <= 1.0 + 1e-9 and 0.0 < after <= 1.0 + 1e-9, r


@pytest.mark.slow
def test_bench_dropin_timing_reports_both_backends(tmp_path):
    """--timing on a short drive: both estimators, both backends, every figure a positive
    number (what they are is the benchmark's to print, not a test's to assert)."""
    pytest.importorskip("wpimath")
    dest = tmp_path / "t.json"
    _bench_dropin("--timing", "--minutes", "0.1", "--json", str(dest))
    data = json.loads(dest.read_text())
    assert set(data) == {"compiled", "python"}
    for backend in data.values():
        assert set(backend) == {"WPILib", "ours"}
        for figures in backend.values():
            assert all(math.isfinite(v) and v >= 0.0 for v in figures.values())
            assert figures["update_median_us"] > 0.0 and figures["fix_median_us"] > 0.0
