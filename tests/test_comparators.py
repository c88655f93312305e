"""The comparators and the comparison: WPILib's estimator fed exactly like our odometry, every
estimator on every compare scenario, and the realistic-vision scenario."""

from __future__ import annotations

import copy
import importlib.util
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mecanum import compare
from mecanum import slip as slip_mod
from mecanum import trajectory as traj_mod
from mecanum.control.controller import Controller
from mecanum.errors import MecanumError
from mecanum.estimation.odometry import Odometry
from mecanum.estimation.wpilib import WpilibEstimator, WpilibParams
from mecanum.geometry import wrap_angle
from mecanum.params import TimingParams, VehicleParams
from mecanum.plant import KinematicSlipPlant
from mecanum.scenario import ESTIMATORS, from_dict
from mecanum.sensors import plan_fixes
from mecanum.sim import SimResult, simulate

needs_wpimath = pytest.mark.skipif(
    importlib.util.find_spec("wpimath") is None,
    reason="robotpy-wpimath is not installed (pip install 'mecanum[wpilib]')",
)
"""Only the tests that run WPILib's estimator need it; the rest of the module always runs."""

RECTIFYING = ("symptomatic", "preventive-paper", "preventive-per-wheel", "both", "wpilib", "kalman")
"""Estimators that use the fixes."""


# --------------------------------------------------------------------------- WPILib adapter


def _benchmark_encoder_samples() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive the benchmark closed loop (varying slip, odometry estimator, no fixes) through
    the deployable Controller and the kinematic-slip plant; record every encoder sample.

    Returns (times (n,), wheel angles (n, 4), the controller's estimate after each sample).
    """
    vehicle, timing = VehicleParams(), TimingParams()
    traj = traj_mod.benchmark()
    ctrl = Controller(vehicle, timing)  # rectification all off: plain odometry
    plant = KinematicSlipPlant(vehicle, slip_mod.scenario("varying"), timing.servo_period)
    ts = timing.servo_period
    n_ticks = math.ceil((traj.duration + 5.0) / ts - 1e-9)
    n_pos = timing.position_ticks
    ref_r, ref_rdot = traj.sample(np.arange(n_ticks // n_pos + 1) * timing.position_period)
    times, angles, est = [], [], []
    for i in range(n_ticks + 1):
        theta = plant.wheel_angles
        tau = ctrl.tick(theta, plant.wheel_rates, ref_r[i // n_pos], ref_rdot[i // n_pos])
        if i > 0:  # the controller's encoder samples (tick 0 only sets the start)
            times.append(i * ts)
            angles.append(theta)
            est.append(ctrl.estimate)
        plant.step(tau, ts)
    return np.array(times), np.array(angles), np.array(est)


@needs_wpimath
@pytest.mark.slow
def test_wpilib_without_fixes_reproduces_our_odometry() -> None:
    """Same encoder samples, same heading source: WPILib's pose = our odometry to 1e-9.

    Proves the adapter's wheel order (FL, FR, RL, RR), units (metres) and signs."""
    vehicle = VehicleParams()
    times, angles, ctrl_est = _benchmark_encoder_samples()
    assert times.size > 50_000
    odo = Odometry(vehicle, sample_period_s=1e-3)
    wp = WpilibEstimator(vehicle, WpilibParams(), sample_period_s=1e-3)
    ours = np.empty((times.size, 3))
    theirs = np.empty((times.size, 3))
    for k, (t, theta) in enumerate(zip(times, angles, strict=True)):
        ours[k] = odo.update(t, theta)
        wp.encoder(t, theta)
        theirs[k] = wp.estimate
    # the drive is not trivial: metres of travel, sideways motion and turns
    assert np.ptp(ours[:, 0]) > 1.0 and np.ptp(ours[:, 1]) > 1.0 and np.ptp(ours[:, 2]) > 2.0
    np.testing.assert_allclose(ours, ctrl_est, rtol=0, atol=1e-12)  # = the closed loop's
    pos = np.max(np.hypot(*(theirs[:, :2] - ours[:, :2]).T))
    head = np.max(np.abs(wrap_angle(theirs[:, 2] - ours[:, 2])))
    assert pos <= 1e-9, pos
    assert head <= 1e-9, head
    assert wp.fixes == 0 and wp.late_fixes == 0


# --------------------------------------------------------------------------- every estimator


@pytest.fixture(scope="module")
def all_runs() -> dict[tuple[str, str], SimResult]:
    """Every estimator of mecanum.scenario.ESTIMATORS on every compare scenario."""
    matrix = []
    for scen, base in compare.compare_scenarios():
        for est in ESTIMATORS:
            data = {"name": compare.cell_name(scen, est), **copy.deepcopy(base)}
            data["estimator"] = {"kind": est}
            matrix.append((scen, est, data))
    return compare.run_matrix(matrix)


@needs_wpimath
@pytest.mark.slow
def test_every_estimator_runs_on_every_compare_scenario(all_runs) -> None:
    assert {s for s, _ in all_runs} == set(compare.SCENARIOS)
    assert {e for _, e in all_runs} == set(ESTIMATORS)
    for (scen, est), r in all_runs.items():
        for key, value in r.metrics.items():
            assert math.isfinite(value), (scen, est, key)
        assert np.all(np.isfinite(r.log)), (scen, est)
        assert np.all(np.isfinite(r.kappa)), (scen, est)
        assert all(v >= 0 for v in r.counters.values()), (scen, est)
    rows = compare.compare_rows({k: v for k, v in all_runs.items() if k[1] != "rectified"})
    for row in rows:
        assert math.isfinite(row["ratio_to_oracle"]) and row["ratio_to_oracle"] > 0.0


@needs_wpimath
@pytest.mark.slow
def test_realistic_scenario_no_estimator_diverges(all_runs) -> None:
    scen = "varying-realistic"
    odo = all_runs[scen, "odometry"].metrics
    for est in RECTIFYING:
        m = all_runs[scen, est].metrics
        assert m["tracking_position_rms_m"] < odo["tracking_position_rms_m"], est
        assert m["tracking_position_max_m"] < 0.5, est
        assert all_runs[scen, est].counters["fixes_used"] > 0, est


def _arrived_outliers(data: dict) -> int:
    """Outlier fixes that reach the estimator: outlier, not dropped, arriving in the run."""
    sc = from_dict(data)
    plan = plan_fixes(sc.vision, sc.duration)
    in_time = plan.capture_times + sc.vision.latency <= sc.duration + 1e-9
    return int(np.sum(plan.outlier & plan.arrives & in_time))


def _variant(vision: dict, estimator: str = "kalman") -> dict:
    data = copy.deepcopy(dict(compare.compare_scenarios())["varying-realistic"])
    data["vision"].update(vision)
    data["estimator"] = {"kind": estimator}
    return data


@needs_wpimath
@pytest.mark.slow
def test_kalman_on_realistic_fixes(all_runs) -> None:
    scen = "varying-realistic"
    kal = all_runs[scen, "kalman"]
    # every outlier that arrived was rejected (this seed draws none: checked below with more)
    assert kal.counters["fixes_rejected"] >= _arrived_outliers(_variant({}))
    # latency, dropouts and outliers cost little beyond the fix noise itself ...
    noise_only = simulate(from_dict(_variant({"latency": 0.0, "dropout": 0.0, "outliers": 0.0})))
    rms = kal.metrics["tracking_position_rms_m"]
    assert rms <= 2.0 * noise_only.metrics["tracking_position_rms_m"]
    # ... whereas the 10 mm / 0.5 deg fix noise does cost (measured: 3.6x the ideal-fix RMS,
    # of which the noise-only run already has 3.4x), so the honest reference is the
    # noise-only run above, not the ideal fixes
    ideal = all_runs["varying-ideal", "kalman"].metrics["tracking_position_rms_m"]
    assert noise_only.metrics["tracking_position_rms_m"] > ideal


@pytest.mark.slow
def test_kalman_rejects_outliers_when_there_are_many() -> None:
    """The compare scenario's seed draws no outlier; 30 % outliers of 0.5 m exercise the gate."""
    data = _variant({"outliers": 0.3})
    n_out = _arrived_outliers(data)
    assert n_out >= 3
    r = simulate(from_dict(data))
    assert r.counters["fixes_rejected"] >= n_out
    clean = simulate(from_dict(_variant({})))
    assert r.metrics["tracking_position_rms_m"] <= 2.0 * clean.metrics["tracking_position_rms_m"]
    assert r.metrics["tracking_position_max_m"] < 0.2


# --------------------------------------------------------------------------- compare output


def test_comparison_matrix_is_data() -> None:
    matrix = compare.comparison_matrix()
    assert len(matrix) == len(compare.SCENARIOS) * len(compare.ESTIMATORS)
    names = [d["name"] for _, _, d in matrix]
    assert len(set(names)) == len(names)
    for scen, est, data in matrix:
        sc = from_dict(data)
        assert sc.estimator == est and sc.trajectory.duration > 40.0
        assert "kalman" not in data and "wpilib" not in data  # defaults, never tuned
        assert "rectification" not in data
        if scen.endswith("-ideal"):
            assert sc.vision.noise_xy == 0.0 and sc.vision.latency == 0.0
    real = from_dict(next(d for s, _, d in matrix if s == "varying-realistic"))
    v = real.vision
    assert (v.noise_xy, v.latency, v.dropout, v.outliers, v.outlier_size, v.seed) == (
        0.01,
        0.1,
        0.1,
        0.02,
        0.5,
        1,
    )
    assert v.noise_heading == pytest.approx(0.008727, abs=1e-6)


def test_ideal_cells_are_the_reproduce_benchmark_cells() -> None:
    """reproduce can hand its benchmark results to the comparison (same simulation), except
    the symptomatic rows: reproduce runs the paper's T_f = 4 s, the comparison the tuned
    defaults."""
    from mecanum import reproduce
    from mecanum.estimation import registry

    bench = {compare.scenario_key(d) for _, d in reproduce.benchmark_matrix()}
    ideal = [(s, e, d) for s, e, d in compare.comparison_matrix() if s.endswith("-ideal")]
    shared = [e for _, e, d in ideal if compare.scenario_key(d) in bench]
    untuned = [e for e in reproduce.ESTIMATORS if registry.spec(e).lowpass_law is None]
    assert set(untuned) == {"oracle", "odometry", "preventive-paper", "preventive-per-wheel"}
    assert sorted(shared) == sorted(untuned * 3)


def _fake_result(rms: float, counters: dict | None = None) -> SimpleNamespace:
    """What compare reads of a SimResult: metrics and counters."""
    return SimpleNamespace(
        metrics={c: rms for c in compare.COLUMNS[2:8]},
        counters=counters or {"fixes_used": 3, "fixes_rejected": 1},
    )


def test_rows_ratio_and_markdown_are_generated_from_the_numbers() -> None:
    results = {
        ("s", "oracle"): _fake_result(0.002),
        ("s", "odometry"): _fake_result(0.3),
        ("s", "kalman"): _fake_result(0.004),
        ("s", "wpilib"): _fake_result(0.5),
    }
    rows = compare.compare_rows(results)
    assert [r["ratio_to_oracle"] for r in rows] == pytest.approx([1.0, 150.0, 2.0, 250.0])
    text = compare.compare_markdown(rows)
    assert "| s | kalman | 4.00 |" in text
    assert "| s | oracle |" in text and "| - | - |" in text  # no fix counters for the oracle
    para = text.split("**s**:", 1)[1]
    assert "`kalman`, 4.0 mm RMS (2.00x the oracle)" in para
    assert "Not better than odometry: `wpilib`." in para
    assert "Fixes rejected: `kalman` 1, `wpilib` 1." in para
    csv_text = compare.compare_csv(rows)
    assert csv_text.splitlines()[0] == ",".join(compare.COLUMNS)
    assert len(csv_text.splitlines()) == 1 + len(rows)


def test_sweep_settings_and_best() -> None:
    settings = compare.sweep_settings()
    assert len(settings) == 24 and (0.1, 0.01) in settings
    rows = [
        {"state_std": s, "vision_std": v, **dict.fromkeys(compare.SCENARIOS, 1.0 + s + v)}
        for s, v in settings
    ]
    for r in rows:
        r["mean_ratio"] = 1.0 + r["state_std"] + r["vision_std"]
    best = compare.best_setting(rows)
    assert (best["state_std"], best["vision_std"]) == (0.01, 0.003)
    assert "state_std = 0.01, vision_std = 0.003" in compare.sweep_markdown(rows)
    assert compare.sweep_csv(rows).splitlines()[0].startswith("state_std,vision_std,")
    data = compare.sweep_matrix(0.3, 0.9)
    assert len(data) == len(compare.SCENARIOS)
    for _, est, d in data:
        sc = from_dict(d)
        assert est == "wpilib" and sc.wpilib.state_std == (0.3,) * 3
        assert sc.wpilib.vision_std == (0.9,) * 3


def test_run_writes_atomically_and_reuses(tmp_path, monkeypatch) -> None:
    """compare.run on a stubbed simulator: files, a progress bar over the runs, no temp dir."""
    import mecanum.compare as cmp

    calls = []

    def fake_simulate(sc):
        calls.append(sc.name)
        rms = 0.001 if sc.estimator == "oracle" else 0.01
        return _fake_result(rms, {"fixes_used": 1, "fixes_rejected": 0})

    monkeypatch.setattr(cmp, "simulate", fake_simulate)
    lines: list[str] = []
    out = tmp_path / "cmp"
    assert cmp.run(out, progress=lines.append) == out / "compare.md"
    n = len(cmp.comparison_matrix())
    assert len(calls) == n
    lines = [ln for ln in lines if not ln.startswith("compiling kernels (first run only")]
    assert lines[0].startswith(f"compare [{'.' * 24}] 0/{n}  ")
    assert lines[-1].startswith(f"compare [{'#' * 24}] {n}/{n}  ")
    assert (out / "compare.csv").read_text().count("\n") == n + 1
    assert len(list((out / "scenarios").glob("*.toml"))) == n
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp"]
    # a reused cell is not simulated again
    calls.clear()
    first = cmp.comparison_matrix()[0]
    res = cmp.run_matrix([first], reuse={cmp.scenario_key(first[2]): "kept"})
    assert calls == [] and res[first[0], first[1]] == "kept"


def test_plants_add_their_rows_and_unknown_plants_are_refused() -> None:
    kin = compare.comparison_matrix()
    both = compare.comparison_matrix(("kinematic", "traction"))
    assert both[: len(kin)] == kin  # the default comparison is unchanged
    extra = both[len(kin) :]
    assert {s for s, _, _ in extra} == {"ideal@traction", "realistic@traction"}
    for _, est, data in extra:
        sc = from_dict(data)
        assert sc.plant.kind == "traction" and sc.plant.friction == compare.PHYSICS_FRICTION
        assert sc.slip.is_none and sc.estimator == est
    with pytest.raises(MecanumError, match="--plant"):
        compare.comparison_matrix(("kinematic", "wet"))


def test_without_wpimath_the_comparison_skips_wpilib_and_says_so(tmp_path, monkeypatch) -> None:
    """compare.run with WPILib hidden: every other cell runs, compare.md names what is missing."""
    import sys

    import mecanum.compare as cmp

    monkeypatch.setitem(sys.modules, "wpimath", None)
    calls = []

    def fake_simulate(sc):
        calls.append(sc.estimator)
        return _fake_result(0.001 if sc.estimator == "oracle" else 0.01)

    monkeypatch.setattr(cmp, "simulate", fake_simulate)
    lines: list[str] = []
    cmp.run(tmp_path / "cmp", progress=lines.append)
    assert "wpilib" not in calls and "kalman" in calls
    lines = [ln for ln in lines if not ln.startswith("compiling kernels (first run only")]
    assert lines[0].startswith("skipping wpilib: not installed (pip install 'mecanum[wpilib]')")
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "Skipped, not installed here: `wpilib` (pip install 'mecanum[wpilib]')." in md
    assert (tmp_path / "cmp" / "compare.csv").read_text().count(",wpilib,") == 0
    with pytest.raises(MecanumError, match="--sweep-wpilib"):
        cmp.run(tmp_path / "cmp2", progress=lines.append, sweep_wpilib=True)
    assert not (tmp_path / "cmp2").exists()


def test_without_wpimath_the_reproduce_report_says_what_it_skipped(monkeypatch) -> None:
    """report.md's comparators section names the missing extra, and how each tuned default
    was chosen."""
    import sys

    from mecanum import reproduce

    monkeypatch.setitem(sys.modules, "wpimath", None)
    rows = compare.compare_rows(
        {
            ("constant-ideal", "oracle"): _fake_result(0.001),
            ("constant-ideal", "kalman"): _fake_result(0.002),
        }
    )
    text = reproduce.comparators_section(rows)
    assert "Skipped, not installed here: `wpilib` (pip install 'mecanum[wpilib]')." in text
    assert "Tuned defaults, one procedure for all" in text
    monkeypatch.delitem(sys.modules, "wpimath")
    if importlib.util.find_spec("wpimath") is not None:
        assert "Skipped" not in reproduce.comparators_section(rows)
