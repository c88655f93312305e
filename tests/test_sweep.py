"""Sweeps on dask.distributed (issue 14, items 4 and 6): exactly the serial results on a
loopback cluster, the tables, --resume, the axis warnings and refusals, and the sweep
without the optional extra."""

from __future__ import annotations

import copy
import csv
import logging
import math
import sys
import tomllib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mecanum.sim
from mecanum import _jit, cli, sweep
from mecanum.errors import MecanumError, MecanumWarning
from mecanum.scenario import from_dict
from mecanum.sim import simulate

BASE: dict[str, Any] = {
    "name": "sw",
    "trajectory": {"kind": "step", "target": [0.3, 0.1, 0.2]},
    "timing": {"duration": 1.5},
    "slip": {"kind": "constant", "values": [0.05, 0.02, 0.05, 0.02]},
    "vision": {"period": 0.5, "noise_xy": 0.002},
    "estimator": {"kind": "both"},
}
AXES = [("rectification.lowpass_time_constant", [1.0, 4.0]), ("vision.seed", [0, 1])]
N_ROWS = 4


def _cell(values: dict[str, Any], index: int) -> dict[str, Any]:
    """The scenario data of one grid cell, written out here independently of the engine."""
    d = copy.deepcopy(BASE)
    for key, value in values.items():
        section, field = key.split(".")
        d.setdefault(section, {})[field] = value
    d["name"] = f"sw-{index}"
    return d


def _grid() -> list[dict[str, Any]]:
    return [
        {"rectification.lowpass_time_constant": t, "vision.seed": s}
        for t in (1.0, 4.0)
        for s in (0, 1)
    ]


def _serial() -> list[Any]:
    return [simulate(from_dict(_cell(v, i))) for i, v in enumerate(_grid())]


@pytest.fixture(scope="module")
def serial() -> list[Any]:
    return _serial()


def _assert_exact(rows: list[sweep.SweepRow], serial: list[Any]) -> None:
    assert [r.index for r in rows] == list(range(N_ROWS))
    assert [r.values for r in rows] == _grid()
    for r, ref in zip(rows, serial, strict=True):
        assert r.name == ref.scenario.name
        assert r.metrics == ref.metrics  # floats compared for equality: bit for bit
        assert r.kappa == tuple(float(k) for k in np.asarray(ref.kappa))
        assert r.counters == {k: int(v) for k, v in ref.counters.items()}
        assert r.scenario == _cell(r.values, r.index)
    # the grid really varies the runs (a test of equality on identical runs proves little)
    assert len({r.metrics["estimation_position_rms_m"] for r in rows}) == N_ROWS


def _write(tmp_path: Path, data: dict[str, Any] = BASE) -> Path:
    from mecanum.scenario import dumps

    path = tmp_path / "sw.toml"
    path.write_text(dumps(data))
    return path


class _Counter:
    """Counts the simulations (the engine calls mecanum.sim.simulate per run)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.names: list[str] = []
        real = mecanum.sim.simulate

        def counting(scenario, log_sink=None):
            self.names.append(scenario.name)
            return real(scenario, log_sink=log_sink)

        monkeypatch.setattr(mecanum.sim, "simulate", counting)


# --------------------------------------------------------------------------- exactness


@pytest.mark.parametrize(
    "processes", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["threads", "processes"]
)
def test_a_loopback_cluster_gives_exactly_the_serial_results(
    processes: bool, serial: list[Any]
) -> None:
    from distributed import LocalCluster

    if processes and not _jit.cache_is_warm():
        pytest.skip("worker processes would compile the kernels first (~15 s each)")
    with LocalCluster(
        host="127.0.0.1",
        protocol="tcp",
        processes=processes,
        n_workers=2,
        threads_per_worker=1,
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},  # not 8787
        silence_logs=logging.ERROR,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        rows = sweep.run_sweep(BASE, AXES, source="sw.toml", scheduler=address)
    _assert_exact(rows, serial)


def test_the_local_default_gives_exactly_the_serial_results(serial: list[Any]) -> None:
    for workers in (1, 2):
        _assert_exact(sweep.run_sweep(BASE, AXES, source="sw.toml", workers=workers), serial)


def test_identical_rows_run_once(monkeypatch: pytest.MonkeyPatch) -> None:
    counter = _Counter(monkeypatch)
    with pytest.warns(MecanumWarning, match=r"--set vision\.seed: changes nothing"):
        rows = sweep.run_sweep(BASE, [("vision.seed", [3, 3, 3])], source="s", workers=1)
    assert len(rows) == 3 and len(counter.names) == 1
    assert rows[0].metrics == rows[1].metrics == rows[2].metrics
    assert [r.name for r in rows] == ["sw-0", "sw-1", "sw-2"]


def test_the_progress_bar_counts_the_runs() -> None:
    lines: list[str] = []
    sweep.run_sweep(BASE, AXES, source="s", workers=2, progress=lines.append)
    assert lines[-1].startswith("sweep [########################] 4/4"), lines


# --------------------------------------------------------------------------- tables


def test_the_tables_hold_every_metric_kappa_counter_and_scenario(
    tmp_path: Path, serial: list[Any]
) -> None:
    import pyarrow.parquet as pq

    rows = sweep.run_sweep(BASE, AXES, source="s")
    paths = sweep.write_tables(rows, AXES, tmp_path)
    assert list(paths) == ["sweep.parquet", "sweep.csv"]
    table = pq.read_table(tmp_path / "sweep.parquet").to_pylist()
    with open(tmp_path / "sweep.csv", newline="", encoding="utf-8") as f:
        text_rows = list(csv.DictReader(f))
    assert len(table) == len(text_rows) == N_ROWS
    for rec, text, ref in zip(table, text_rows, serial, strict=True):
        assert set(rec) == set(text)
        assert rec["scenario"] == text["scenario"] == ref.scenario.name
        assert rec["estimator"] == "both"
        for key, _ in AXES:
            assert rec[key] == getattr(ref.scenario, key.split(".")[0]).__getattribute__(
                key.split(".")[1]
            )
        for name, value in ref.metrics.items():
            assert rec[name] == value and float(text[name]) == value  # exact in both
        for wheel, k in zip(sweep.WHEELS, np.asarray(ref.kappa), strict=True):
            assert rec[f"kappa_{wheel}"] == float(k) == float(text[f"kappa_{wheel}"])
        for name, value in ref.counters.items():
            assert rec[f"counters.{name}"] == int(value) == int(text[f"counters.{name}"])
        assert rec["scenario_toml"] == text["scenario_toml"]
        again = simulate(from_dict(tomllib.loads(rec["scenario_toml"])))  # runs as it is
        assert again.metrics == ref.metrics
    assert sweep.read_table(tmp_path / "sweep.parquet") == rows  # read back whole


def test_list_and_mixed_axis_values_are_written_as_toml(tmp_path: Path) -> None:
    axes = [("slip.values", [[0.05, 0.05, 0.05, 0.05], [0.0, 0.1, 0.0, 0.1]])]
    rows = sweep.run_sweep(BASE, axes, source="s")
    sweep.write_tables(rows, axes, tmp_path)
    text = list(csv.DictReader((tmp_path / "sweep.csv").read_text().splitlines(True)))
    assert [t["slip.values"] for t in text] == ["[0.05, 0.05, 0.05, 0.05]", "[0.0, 0.1, 0.0, 0.1]"]
    assert [r.values for r in sweep.read_table(tmp_path / "sweep.parquet")] == [
        r.values for r in rows
    ]


def test_seeds_beyond_64_bits_are_written_as_toml(tmp_path: Path) -> None:
    """A seed may be any non-negative integer; a Parquet int64 column cannot hold 2**70
    (pyarrow raised OverflowError after every row had run)."""
    data = {**BASE, "vision": {"noise_xy": 0.01, "period": 0.02}}
    axes = [("vision.seed", [1, 2**70])]
    rows = sweep.run_sweep(data, axes, source="s")
    sweep.write_tables(rows, axes, tmp_path)
    text = list(csv.DictReader((tmp_path / "sweep.csv").read_text().splitlines(True)))
    assert [t["vision.seed"] for t in text] == ["1", str(2**70)]
    assert [r.values for r in sweep.read_table(tmp_path / "sweep.parquet")] == [
        {"vision.seed": 1},
        {"vision.seed": 2**70},
    ]


# --------------------------------------------------------------------------- command


def test_the_command_publishes_both_tables(tmp_path: Path, capsys) -> None:
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "vision.seed=0:2", "--out", str(out)]
    assert cli.main([*argv, "--workers", "2"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv", "sweep.parquet"]
    assert capsys.readouterr().out.startswith("2 runs: ")
    assert not sweep.checkpoint_dir(out).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "sw.toml"]


def test_workers_with_a_scheduler_and_an_unreachable_scheduler_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "vision.seed=0:2", "--out", str(out)]
    assert cli.main([*argv, "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mecanum: error: --workers: "), err
    monkeypatch.setattr(sweep, "_CONNECT_TIMEOUT_S", 1.0)
    assert cli.main([*argv, "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.splitlines()
    err = [e for e in err if e.startswith("mecanum: error")]
    assert len(err) == 1 and "--scheduler tcp://127.0.0.1:9: cannot connect" in err[0], err
    assert not out.exists()


# --------------------------------------------------------------------------- resume


def _interrupt_after(monkeypatch: pytest.MonkeyPatch, n: int) -> None:
    """Ctrl-C in the driver once ``n`` rows are saved (as a user's, between two rows)."""
    real = sweep.save_checkpoint

    def saving(row, directory):
        path = real(row, directory)
        if len(list(Path(directory).glob("*.toml"))) >= n:
            raise KeyboardInterrupt
        return path

    monkeypatch.setattr(sweep, "save_checkpoint", saving)


def test_resume_runs_only_the_missing_rows_and_equals_a_fresh_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    scenario = _write(tmp_path)
    fresh, out = tmp_path / "fresh", tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "rectification.lowpass_time_constant=1.0,4.0"]
    argv += ["--set", "vision.seed=0:2", "--workers", "1"]
    assert cli.main([*argv, "--out", str(fresh)]) == 0

    with monkeypatch.context() as m:
        _interrupt_after(m, 2)
        assert cli.main([*argv, "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--resume skips them" in err
    ckpt = sweep.checkpoint_dir(out)
    saved = sorted(p.stem for p in ckpt.glob("*.toml"))
    assert len(saved) == 2 and not out.exists()  # nothing published, the rows kept
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.sweep-resume", "fresh", "sw.toml"]

    counter = _Counter(monkeypatch)
    assert cli.main([*argv, "--out", str(out), "--resume"]) == 0
    assert len(counter.names) == N_ROWS - 2
    rows = sweep.read_table(out / "sweep.parquet")
    assert not {r.key for r in rows if r.name in counter.names} & set(saved)
    assert rows == sweep.read_table(fresh / "sweep.parquet")
    assert (out / "sweep.csv").read_text() == (fresh / "sweep.csv").read_text()
    assert not ckpt.exists()  # removed once published


def test_resume_reuses_a_published_table_and_only_identical_scenarios(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = _write(tmp_path)
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    assert cli.main(["sweep", str(scenario), "--set", "vision.seed=0:2", "--out", str(out)]) == 0
    counter = _Counter(monkeypatch)
    wider = ["sweep", str(scenario), "--set", "vision.seed=0:4"]
    assert cli.main([*wider, "--out", str(out), "--resume"]) == 0
    assert sorted(counter.names) == ["sw-2", "sw-3"]  # seeds 0 and 1 came from the table
    assert cli.main([*wider, "--out", str(fresh)]) == 0
    assert sweep.read_table(out / "sweep.parquet") == sweep.read_table(fresh / "sweep.parquet")

    # another scenario (a longer run): nothing is finished, every row runs
    counter.names.clear()
    changed = _write(tmp_path, {**BASE, "timing": {"duration": 1.6}})
    argv = ["sweep", str(changed), "--set", "vision.seed=0:4", "--out", str(out), "--resume"]
    assert cli.main(argv) == 0
    assert len(counter.names) == 4
    # without --resume everything runs again
    counter.names.clear()
    assert cli.main([*wider, "--out", str(out)]) == 0
    assert len(counter.names) == 4


def test_a_damaged_checkpoint_is_run_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    ckpt = tmp_path / "ckpt"
    first = sweep.run_sweep(BASE, AXES, source="s", checkpoints=ckpt)
    files = sorted(ckpt.glob("*.toml"))
    assert sorted(p.stem for p in files) == sorted(r.key for r in first)
    files[0].write_text(files[0].read_text()[:40])  # cut short (not what atomic writes leave)
    files[1].rename(ckpt / ("0" * 40 + ".toml"))  # a name that is not its key
    counter = _Counter(monkeypatch)
    again = sweep.run_sweep(BASE, AXES, source="s", resume=sweep.read_checkpoints(ckpt))
    assert len(counter.names) == 2 and again == first


def test_the_key_covers_the_whole_scenario_but_not_the_name() -> None:
    a = from_dict(_cell({"vision.seed": 1}, 0))
    b = from_dict(_cell({"vision.seed": 1}, 7))
    c = from_dict(_cell({"vision.seed": 2}, 0))
    d = from_dict(_cell({"vision.noise_xy": math.nextafter(0.002, 1.0)}, 0))
    assert sweep.row_key(a) == sweep.row_key(b)
    assert len({sweep.row_key(x) for x in (a, c, d)}) == 3


# --------------------------------------------------------------------------- axes


def _built(data: dict[str, Any], axes) -> list[Any]:
    return sweep.build(sweep.cells(data, axes), "s")


@pytest.mark.parametrize(
    ("estimator", "axes", "idle"),
    [
        ("kalman", [("rectification.lowpass_time_constant", [1.0, 2.0])], True),
        ("both", [("rectification.lowpass_time_constant", [1.0, 2.0])], False),
        ("odometry", [("rectification.lowpass_time_constant", [1.0, 2.0])], True),
        ("both", [("rectification.symptomatic", [True, False])], True),
        ("rectified", [("rectification.symptomatic", [True, False])], False),
        ("both", [("kalman.kappa_walk", [1e-4, 1e-3])], True),
        ("kalman", [("kalman.kappa_walk", [1e-4, 1e-3])], False),
        ("both", [("vision.seed", [4, 4])], True),
        ("both", [("vision.seed", [4])], False),  # one value: not an axis of change
        ("both", [("vision.seed", [0, 1]), ("timing.duration", [1.0, 1.0])], "timing"),
    ],
)
def test_an_axis_that_changes_nothing_is_found(estimator: str, axes, idle) -> None:
    data = {**BASE, "estimator": {"kind": estimator}}
    found = [k for k, _ in sweep.idle_axes(axes, _built(data, axes))]
    if idle is True:
        assert found == [axes[0][0]]
    elif idle is False:
        assert found == []
    else:
        assert found == ["timing.duration"]


def test_an_axis_idle_for_one_estimator_but_not_another_is_not_idle() -> None:
    axes = [
        ("estimator.kind", ["kalman", "both"]),
        ("rectification.lowpass_time_constant", [1.0, 2.0]),
    ]
    assert sweep.idle_axes(axes, _built(BASE, axes)) == []


def test_the_command_warns_once_per_idle_axis(tmp_path: Path, capsys) -> None:
    scenario = _write(tmp_path, {**BASE, "estimator": {"kind": "kalman"}})
    argv = ["sweep", str(scenario), "--set", "rectification.lowpass_time_constant=1,2"]
    assert cli.main([*argv, "--set", "vision.seed=0:2", "--out", str(tmp_path / "o")]) == 0
    warns = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln]
    assert warns == [
        "mecanum: warning: --set rectification.lowpass_time_constant: changes nothing (the "
        "kalman estimator does not use [rectification]); its rows are identical runs"
    ]


@pytest.mark.parametrize("spec", ["vision.seed=5:5", "vision.seed=5:3"])
def test_an_empty_range_exits_2_naming_the_axis(
    spec: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    counter = _Counter(monkeypatch)
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(scenario), "--set", spec, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mecanum: error: --set vision.seed: an empty range")
    assert not out.exists() and counter.names == []


def test_empty_and_repeated_axes_are_refused() -> None:
    with pytest.raises(MecanumError, match=r"^--set vision\.seed: no values"):
        sweep.run_sweep(BASE, [("vision.seed", [])], source="s")
    with pytest.raises(MecanumError, match=r"^--set vision\.seed: given twice"):
        sweep.run_sweep(BASE, [("vision.seed", [1]), ("vision.seed", [2])], source="s")


def test_every_problem_of_every_row_before_anything_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    counter = _Counter(monkeypatch)
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "vehicle.mass=-1,20,-2", "--set", "vision.seed=0:2"]
    assert cli.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4 and all("vehicle.mass: expected a positive number" in e for e in err)
    assert counter.names == [] and not out.exists()


# --------------------------------------------------------------------------- no extra


def _hide(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)


def test_without_dask_the_sweep_runs_on_threads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, serial: list[Any], capsys
) -> None:
    _hide(monkeypatch, "dask", "distributed")
    assert not sweep.dask_available()
    _assert_exact(sweep.run_sweep(BASE, AXES, source="s", workers=2), serial)
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "vision.seed=0:2", "--out", str(out)]
    assert cli.main([*argv, "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "mecanum: error: --scheduler needs dask.distributed: pip install 'mecanum[sweep]'\n"
    )
    assert not out.exists()
    assert cli.main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv", "sweep.parquet"]


def test_without_pyarrow_only_the_csv_is_written_with_a_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    _hide(monkeypatch, "dask", "distributed", "pyarrow", "pyarrow.parquet")
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(scenario), "--set", "vision.seed=0:2", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if "warning" in ln] == [
        "mecanum: warning: sweep.parquet not written: sweep.parquet needs pyarrow: "
        "pip install 'mecanum[sweep]'"
    ]
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MecanumWarning)
        assert sweep.finished_rows(out) == []  # the CSV is not read back: nothing to resume


def test_a_failing_row_names_itself_and_keeps_the_finished_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    real = mecanum.sim.simulate

    def failing(scenario, log_sink=None):
        if scenario.name == "sw-3":
            raise MecanumError("timing.servo_period: boom\nsecond line")
        return real(scenario, log_sink=log_sink)

    monkeypatch.setattr(mecanum.sim, "simulate", failing)
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(scenario), "--set", "vision.seed=0:4", "--workers", "1"]
    assert cli.main([*argv, "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mecanum:")]
    assert err == [
        "mecanum: error: sw-3: timing.servo_period: boom",
        "mecanum: error: sw-3: second line",
    ]
    assert not out.exists() and len(list(sweep.checkpoint_dir(out).glob("*.toml"))) == 3


def test_the_command_line_imports_no_dask() -> None:
    import subprocess

    heavy = "{'distributed', 'dask', 'pyarrow', 'mecanum.sweep'}"
    code = f"import sys, mecanum.cli; print(sorted({heavy} & set(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("sections", "axis", "idle"),
    [
        ({"vision": {"period": 0.5}}, "vision.seed", True),  # exact fixes: nothing drawn
        ({"vision": {"period": 0.5, "dropout": 0.2}}, "vision.seed", False),
        ({"vision": {"period": 0.5, "outliers": 0.2}}, "vision.seed", False),
        ({"vision": {"period": 0.5, "noise_heading": 0.01}}, "vision.seed", False),
        ({"encoder": {}}, "encoder.seed", True),
        ({"encoder": {"noise_rad": 1e-4}}, "encoder.seed", False),
        ({"faults": {}}, "faults.seed", True),
        ({"faults": {"glitch_rate": 0.5}}, "faults.seed", False),
        ({"faults": {"fix_latency_jitter": 0.05}}, "faults.seed", False),
    ],
)
def test_a_seed_that_draws_nothing_changes_nothing(sections, axis, idle) -> None:
    data = {**BASE, **sections}
    axes = [(axis, [0, 1, 2])]
    found = sweep.idle_axes(axes, _built(data, axes))
    assert [k for k, _ in found] == ([axis] if idle else [])
    if idle:
        assert "seed draws nothing" in found[0][1]
    if idle:  # and it really is so: the runs are identical
        section = axis.split(".")[0]
        a, b = (
            simulate(from_dict({**data, section: {**data.get(section, {}), "seed": s}}))
            for s in (0, 1)
        )
        assert a.metrics == b.metrics


def test_a_problem_of_every_row_is_one_line(tmp_path: Path, capsys) -> None:
    scenario = _write(tmp_path, BASE)
    argv = ["sweep", str(scenario), "--set", "rectification.lowpas=1,2", "--set", "vision.seed=0:3"]
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("(every row)") and "rectification.lowpas" in err[0]
    argv = ["sweep", str(scenario), "--set", "vision.period=0.5,1e9,2e9,3e9,4e9"]
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4  # four distinct problems (the value is in each line), one each
    assert not (tmp_path / "o").exists()
