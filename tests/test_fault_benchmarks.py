"""Smoke tests of benchmarks/fault_matrix.py and benchmarks/soak.py at tiny sizes.

Each script runs as a user runs it (a subprocess); the tests check the structure of what it
writes and properties that would fail if the scripts or the simulator were wrong: the
fault-free row is exactly ``mecanum compare``'s run, vision faults cannot touch odometry,
every fault kind of ``[faults]`` has a case, 1 m outliers cost or are rejected, and the soak's
tick, encoder and fix counts are exactly those the periods give.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OPENBLAS_NUM_THREADS": "1"}
ESTIMATORS = ("oracle", "odometry", "both", "kalman")


def _module(name: str):
    """The benchmark script ``name`` imported as a module (once)."""
    key = f"_bench_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod  # dataclasses look their module up while it executes
        spec.loader.exec_module(mod)
    return sys.modules[key]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, env=ENV, timeout=900
    )


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    md, csv_path = out / "faults.md", out / "faults.csv"
    proc = _run(
        [
            str(BENCH / "fault_matrix.py"),
            "--quick",
            "--jobs",
            "1",
            "--estimators",
            ",".join(ESTIMATORS),
            "--md",
            str(md),
            "--csv",
            str(csv_path),
        ]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text(encoding="utf-8"))))
    return md.read_text(encoding="utf-8"), rows, proc.stdout


@pytest.mark.slow
def test_fault_matrix_structure(matrix):
    fm = _module("fault_matrix")
    assert fm.uncovered_faults() == []  # every fault kind of [faults] has a case
    md, rows, stdout = matrix
    by = {(r["fault"], r["estimator"]): r for r in rows}
    cases, _ = fm.plant_cases("kinematic", quick=True)
    assert "locked wheel" not in {c.name for c in cases}  # needs floor forces
    assert {r["plant"] for r in rows} == {"kinematic"}
    assert set(by) == {(c.name, e) for c in cases for e in ESTIMATORS}
    for e in ESTIMATORS:
        assert float(by["fault-free", e]["tracking_position_rms_ratio"]) == 1.0
    for c in cases:
        assert f"### {c.name}" in md or c.group in fm.SWEEPS
        assert c.name in md
    assert "## Headline" in md and "## Summary: tracking RMS" in md
    assert "outliers 20 %" in stdout  # the headline is printed too


@pytest.mark.slow
def test_fault_free_row_is_the_compare_run(matrix):
    from mecanum import compare
    from mecanum.scenario import from_dict
    from mecanum.sim import simulate

    _, rows, _ = matrix
    by = {(r["fault"], r["estimator"]): r for r in rows}
    base = dict(compare.compare_scenarios(("kinematic",)))["varying-ideal"]
    for est in ("both", "kalman"):
        res = simulate(from_dict({**base, "estimator": {"kind": est}}))
        row = by["fault-free", est]
        for key in ("tracking_position_rms_m", "estimation_position_max_m"):
            assert float(row[key]) == res.metrics[key], (est, key)


@pytest.mark.slow
def test_vision_faults_leave_odometry_alone_and_outliers_cost(matrix):
    fm = _module("fault_matrix")
    _, rows, _ = matrix
    by = {(r["fault"], r["estimator"]): r for r in rows}
    vision = [c.name for c in fm.FAULT_CASES if c.group == "fix"]
    vision += [c.name for c in fm.sweep_cases(1)]
    for name in vision:  # odometry reads no fix: bit-identical to its fault-free run
        assert float(by[name, "odometry"]["tracking_position_rms_ratio"]) == 1.0, name
    for est in ("both", "kalman"):  # 20 % of the fixes 1 m off: it costs, or they are doubted
        row = by["outliers 20 %", est]
        assert (
            float(row["estimation_position_rms_ratio"]) > 1.0 or float(row["fixes_rejected"]) > 0.0
        ), est
    # a stuck encoder misleads every encoder-based estimator
    for est in ("odometry", "both", "kalman"):
        assert float(by["stuck encoder", est]["estimation_position_rms_ratio"]) > 1.5, est


@pytest.mark.slow
def test_soak_counts_are_exact():
    proc = _run(
        [
            str(BENCH / "soak.py"),
            "--hours",
            "0.02",
            "--window",
            "30",
            "--estimators",
            "oracle,both,kalman",
            "--json",
        ]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(proc.stdout)
    results = {r["estimator"]: r for r in data["results"]}
    assert set(results) == {"oracle", "both", "kalman"}
    ticks = 72_000  # 0.02 h at 1 ms
    for est, r in results.items():
        s = r["schedule"]
        assert s["exact"], (est, s["problems"])
        assert s["servo_ticks"] == ticks
        assert s["position_samples"] == ticks // 10 + 1
        assert s["encoder_samples"] == (None if est == "oracle" else ticks)
        assert s["fixes_captured"] == (ticks - 100) // 3000  # 3 s period, 100 ms latency
        assert 0 < s["fixes_arrived"] < s["fixes_captured"] + 1
        windows = r["windows"]
        assert [w["start_s"] for w in windows] == [0.0, 30.0, 60.0]
        assert sum(w["samples"] for w in windows) == ticks // 10 + 1
        assert all(math.isfinite(w["rss_mb"]) and w["rss_mb"] > 0.0 for w in windows)
        whole = r["whole"]
        assert math.isclose(whole["tracking_rms_m"], whole["metrics_tracking_rms_m"], rel_tol=1e-9)
        if est != "oracle":
            assert s["fixes_decided"] == s["fixes_arrived"]
    assert "both/kalman tracking RMS" in proc.stderr
    assert "last/first" in proc.stderr
