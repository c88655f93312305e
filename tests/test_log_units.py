"""The run's outputs beyond the metrics: log.csv with its unit sidecar, fixes.csv (every fix,
the estimator's verdict) with its sidecar, and the symptomatic correction in the log."""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mecanum import cli, output
from mecanum.layout import LOG_COLUMNS
from mecanum.scenario import from_dict
from mecanum.sim import simulate

UNITS = {"s", "m", "rad", "rad/s", "N·m", "1", "text"}

SHORT = """\
name = "units"

[timing]
duration = 4.0

[trajectory]
kind = "step"
target = [0.3, 0.0, 0.0]

[slip]
kind = "constant"

[vision]
period = 1.0
latency = 0.05
dropout = 0.3
seed = 2

[estimator]
kind = "both"
"""


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("units")
    (tmp / "s.toml").write_text(SHORT)
    assert cli.main(["simulate", str(tmp / "s.toml"), "--out", str(tmp / "run")]) == 0
    return tmp / "run"


def test_every_column_has_a_unit_and_every_unit_a_column(run_dir: Path) -> None:
    for data, sidecar in (("log.csv", "log.units.csv"), ("fixes.csv", "fixes.units.csv")):
        header = (run_dir / data).read_text(encoding="utf-8").splitlines()[0].split(",")
        units = _rows((run_dir / sidecar).read_text(encoding="utf-8"))
        assert [u["column"] for u in units] == header, data  # the same names, in order
        assert len(set(header)) == len(header)
        for u in units:
            assert u["unit"] in UNITS, u
            assert len(u["meaning"]) > 10, u
    log_units = {u["column"]: u["unit"] for u in _rows((run_dir / "log.units.csv").read_text())}
    assert log_units["t"] == "s" and log_units["tau2"] == "N·m" and log_units["w4_ref"] == "rad/s"
    assert log_units["c_theta"] == "rad" and log_units["slip1"] == "1"


def test_log_csv_header_is_still_the_plain_names(run_dir: Path) -> None:
    lines = (run_dir / "log.csv").read_text().splitlines()
    assert lines[0] == ",".join(LOG_COLUMNS)
    rows = np.loadtxt(run_dir / "log.csv", delimiter=",", skiprows=1)
    assert rows.shape == (401, len(LOG_COLUMNS))


def test_fixes_csv_times_poses_and_verdicts(run_dir: Path) -> None:
    fixes = _rows((run_dir / "fixes.csv").read_text(encoding="utf-8"))
    log = np.loadtxt(run_dir / "log.csv", delimiter=",", skiprows=1)
    col = {c: i for i, c in enumerate(LOG_COLUMNS)}
    # fixes every 1 s from t = 1 s, arriving 50 ms later; the last (captured at 4 s)
    # would arrive after the run and is not planned
    assert [int(f["k"]) for f in fixes] == [0, 1, 2]
    for k, f in enumerate(fixes):
        assert float(f["t_capture"]) == pytest.approx(k + 1.0, abs=1e-12)
        assert float(f["t_stamp"]) == pytest.approx(k + 1.0, abs=1e-12)
        assert float(f["t_arrival"]) == pytest.approx(k + 1.05, abs=1e-12)
        # no noise: the fix is the true pose, and that is the log's true pose at capture
        row = log[round(float(f["t_capture"]) / 0.01)]
        for q in ("x", "y", "theta"):
            assert float(f[f"{q}_fix"]) == float(f[f"{q}_true"])
            assert float(f[f"{q}_true"]) == pytest.approx(row[col[f"{q}_true"]], abs=1e-9)
        assert f["verdict"] in output.VERDICTS
    assert float(fixes[1]["x_true"]) > float(fixes[0]["x_true"]) > 0.0  # it moved
    metrics = __import__("json").loads((run_dir / "metrics.json").read_text())
    verdicts = Counter(f["verdict"] for f in fixes)
    assert verdicts["accepted"] == metrics["counters"]["fixes_used"]
    assert verdicts["dropped"] == 3 - metrics["counters"]["fixes_used"]
    assert set(verdicts) <= {"accepted", "dropped"} and verdicts["dropped"] >= 1


def _bench(est: str, **sections) -> object:
    data = {"name": "t", "trajectory": {"kind": "benchmark"}, "estimator": {"kind": est}}
    data.update(sections)
    return simulate(from_dict(data))


def test_outliers_are_rejected_and_dropped_fixes_never_arrive() -> None:
    r = _bench(
        "kalman",
        timing={"duration": 30.0},
        vision={"period": 1.0, "outliers": 0.3, "outlier_size": 1.0, "dropout": 0.1, "seed": 8},
    )
    t = r.fix_table
    err = np.hypot(t["x_fix"] - t["x_true"], t["y_fix"] - t["y_true"])
    v = t["verdict"]
    assert set(v) == {"accepted", "rejected", "dropped"}
    assert np.all(err[v == "rejected"] > 0.5) and np.all(err[v == "accepted"] < 1e-12)
    assert np.array_equal(v == "dropped", r.fixes[:, 1] < 0.5)  # the sim's own arrival flags
    assert (v == "rejected").sum() == r.counters["fixes_rejected"] >= 3
    assert (v == "accepted").sum() == r.counters["fixes_used"]


@pytest.mark.parametrize("max_rejections, lost_verdict", [(3, "forced"), (10, "agreed")])
def test_reanchors_are_agreed_or_forced_by_the_rejection_run(max_rejections, lost_verdict):
    """A frozen encoder leaves the estimator lost; its true fixes are rejected until it
    re-anchors: by force after ``max_rejections`` rejections in a row, or earlier, because
    two rejected fixes agree (the doubt test's rule, counted in ``reanchors``)."""
    r = _bench(
        "both",
        timing={"duration": 40.0},
        slip={"kind": "varying"},
        vision={"period": 3.0},
        faults={"stuck_wheel": 2, "stuck_start": 10.0, "stuck_end": 20.0},
        rectification={"max_rejections": max_rejections},
    )
    v = list(r.fix_table["verdict"])
    c = r.counters
    assert v.count(lost_verdict) == c["reanchors"] == 1
    assert v.count("rejected") == c["fixes_rejected"] >= 2
    assert v.count("accepted") == c["fixes_used"] - c["reanchors"]
    i = v.index(lost_verdict)
    run = 0
    while run < i and v[i - 1 - run] == "rejected":
        run += 1
    if lost_verdict == "forced":
        assert run == max_rejections  # exactly that many in a row before it
    else:
        assert 1 <= run < max_rejections
    assert float(r.fix_table["t_capture"][i]) > 10.0


def test_estimators_without_fixes_say_unused_and_have_no_correction() -> None:
    r = _bench("odometry", timing={"duration": 10.0}, vision={"period": 2.0})
    assert set(r.fix_table["verdict"]) == {"unused"}
    assert len(r.fix_table) == 5  # at 2, 4, ..., 10 s: the last arrives on the last tick
    for q in ("c_x", "c_y", "c_theta"):
        assert np.all(r.column(q) == 0.0)


def test_the_logged_correction_is_the_papers_low_pass() -> None:
    """Between fixes, c[j+1] = c[j] + (1 - exp(-T_enc/T_f))·(e_held - c[j]) per encoder
    sample: log samples 10 ms apart see increments in a geometric progression of ratio
    exp(-0.01/T_f); nothing before the first fix arrives; estimate - c is the odometry,
    which drifts with the slip."""
    tf = 2.0
    r = _bench(
        "symptomatic",
        timing={"duration": 9.0},
        slip={"kind": "constant"},
        vision={"period": 3.0},
        rectification={"lowpass_time_constant": tf},
    )
    t, cx = r.column("t"), r.column("c_x")
    assert np.all(cx[t <= 3.0] == 0.0) and np.all(r.column("c_theta")[t <= 3.0] == 0.0)
    window = (t > 3.0 + 1e-9) & (t < 6.0 - 1e-9)  # after the first fix, before the second
    d = np.diff(cx[window])
    assert np.all(np.abs(d) > 0.0)
    np.testing.assert_allclose(d[1:] / d[:-1], math.exp(-0.01 / tf), rtol=1e-6)
    assert abs(cx[np.searchsorted(t, 5.99)]) > 0.005  # the slip's drift is being corrected


def test_the_outputs_are_documented_column_by_column() -> None:
    import re

    from mecanum.layout import LOG_UNITS

    text = (Path(__file__).resolve().parents[1] / "docs" / "scenario.md").read_text("utf-8")
    body = text.split("\n## Outputs\n", 1)[1].split("\n## ", 1)[0]
    for name in output.RUN_FILES:
        assert f"| `{name}` |" in body, name
    for c in LOG_COLUMNS:
        group = re.sub(r"[1-4]", "1", c), re.sub(r"[1-4]", "4", c)
        assert (
            f"| `{c}` | {LOG_UNITS[c]} |" in body
            or f"| `{group[0]}` … `{group[1]}` | {LOG_UNITS[c]} |" in body
        ), c
    for name, unit, _ in output.FIX_COLUMNS:
        assert f"| `{name}` | {unit} |" in body, name
    for verdict in output.VERDICTS:
        assert f"| `{verdict}` |" in body, verdict


@pytest.mark.skipif(
    __import__("importlib").util.find_spec("wpimath") is None,
    reason="robotpy-wpimath is not installed (pip install 'mecanum[wpilib]')",
)
def test_a_python_level_estimator_gets_its_verdicts_from_its_own_counters() -> None:
    """WPILib (stepped from Python) trusts every fix it gets, and ignores those older than
    its 1.5 s history: 2 s of latency makes every fix late."""
    for latency, verdict in ((0.0, "accepted"), (2.0, "late")):
        r = _bench("wpilib", timing={"duration": 12.0}, vision={"period": 3.0, "latency": latency})
        v = list(r.fix_table["verdict"])
        assert v and set(v) == {verdict}, (latency, v)
        key = "fixes_used" if verdict == "accepted" else "late_fixes"
        assert len(v) == r.counters[key]
