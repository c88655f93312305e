"""Tests of mecanum.animate and ``mecanum animate``: frame schedule, vehicle geometry, the
fixes drawn, the GIF read back with Pillow, and bad inputs (exit 2, no file)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from mecanum import animate, cli
from mecanum.errors import MecanumError
from mecanum.params import VehicleParams
from mecanum.scenario import load

SHORT = """\
name = "short_step"

[timing]
duration = 4.0

[position]
speed_limit = 0.4

[trajectory]
kind = "step"
target = [0.6, 0.3, 0.5]

[slip]
kind = "constant"

[vision]
period = 1.0

[estimator]
kind = "both"
"""


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


# ----------------------------------------------------------------------------- schedule


def test_frame_times_fit_the_limit_and_end_at_the_end() -> None:
    times, fps, speed = animate.frame_times(53.9)
    assert fps == animate.DEFAULT_FPS and len(times) <= animate.MAX_FRAMES
    assert times[0] == 0.0 and times[-1] == 53.9
    assert np.allclose(np.diff(times)[:-1], speed / fps)
    assert speed == pytest.approx(53.9 * fps / (animate.MAX_FRAMES - 1))
    # a short run plays in real time (never slower)
    times, fps, speed = animate.frame_times(4.0, fps=5)
    assert speed == 1.0 and len(times) == 21
    times, _, speed = animate.frame_times(10.0, fps=10, speedup=2.0)
    assert speed == 2.0 and len(times) == 51
    with pytest.raises(MecanumError, match=r"--speedup 0\.1 at --fps 10 needs 1,001 frames"):
        animate.frame_times(10.0, fps=10, speedup=0.1)
    for kw, field in (
        ({"fps": 0}, "--fps"),
        ({"fps": math.nan}, "--fps"),
        ({"fps": 1e3}, "--fps"),
        ({"speedup": -1.0}, "--speedup"),
        ({"max_frames": 1}, "--max-frames"),
    ):
        with pytest.raises(MecanumError, match=field):
            animate.frame_times(10.0, **kw)


# ----------------------------------------------------------------------------- drawing


def test_vehicle_wheels_and_rollers_follow_the_pose() -> None:
    veh = VehicleParams()
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    drawn = animate._Vehicle(ax, veh, color="C0")
    x, y, th = 1.0, 2.0, math.pi / 2  # facing +y: body x is world +y, body y is world -x
    drawn.place(x, y, th)
    L, l = veh.half_wheelbase, veh.half_track
    body = [(L, l), (L, -l), (-L, l), (-L, -l)]  # 1 FL, 2 FR, 3 RL, 4 RR
    for (bx, by), (_, patch) in zip(body, drawn.wheels, strict=True):
        centre = patch.get_xy()[:4].mean(axis=0)
        assert np.allclose(centre, (x - by, y + bx))
        assert np.ptp(patch.get_xy()[:4, 1]) == pytest.approx(2 * veh.wheel_radius)  # along y
    assert [t.get_text() for _, t in drawn.labels] == ["1", "2", "3", "4"]
    # the stripes of wheel 1 lie along its roller axis, body (1, -1) -> world (1, 1)
    (_, line) = drawn.stripes[0]
    d = np.diff(np.column_stack(line.get_data()), axis=0)[0]
    assert abs(d[0] - d[1]) < 1e-12 and np.hypot(*d) > 0
    (_, line) = drawn.stripes[3]  # wheel 2: body (1, 1) -> world (-1, 1)
    d = np.diff(np.column_stack(line.get_data()), axis=0)[0]
    assert abs(d[0] + d[1]) < 1e-12
    arrow = np.column_stack(drawn.arrow.get_data())
    assert np.allclose(arrow[1] - arrow[0], (0.0, 0.9 * L))  # forward arrow points +y


def test_fixes_are_the_measured_poses_at_arrival(scenario_file: Path) -> None:
    sc = load(scenario_file)
    res = animate.simulate_for_animation(sc, 0.2)
    assert res.scenario.log_period == pytest.approx(0.05)  # half a frame, at most 50 ms
    t_arr, xy, kind = animate._fixes(res)
    assert np.allclose(t_arr, [1.0, 2.0, 3.0, 4.0])  # ideal fixes: no latency
    t = res.column("t")
    truth = np.column_stack(
        [np.interp(t_arr, t, res.column("x_true")), np.interp(t_arr, t, res.column("y_true"))]
    )
    assert np.allclose(xy, truth, atol=1e-9)
    assert list(kind) == ["used"] * 4
    planned = animate._planned_fixes(res)  # the fallback without a fix table agrees
    assert np.allclose(planned[0], t_arr) and np.allclose(planned[1], xy, atol=1e-9)


# ----------------------------------------------------------------------------- the GIF


def test_gif_has_the_frames_the_schedule_says(scenario_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "sub" / "run.gif"
    lines: list[str] = []
    path, summary = animate.run(scenario_file, out, fps=5, progress=lines.append)
    assert path == out and out.is_file()
    times, _, _ = animate.frame_times(4.0, fps=5)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(times) == 21
        assert im.size == tuple(round(v * animate.DPI) for v in animate.FIGSIZE_IN)
        assert im.info["duration"] == pytest.approx(200, abs=10)  # ms per frame at 5 fps
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert np.abs(first - last).sum() > 0  # the vehicle moved
    assert summary.startswith("21 frames, 5 fps, 1x real time, 480 x 448 px")
    assert lines[-1].startswith(f"animate [{'#' * 24}] 21/21")
    assert sorted(p.name for p in out.parent.iterdir()) == ["run.gif"]  # nothing left over


def test_cli_writes_the_gif_and_refuses_bad_input(scenario_file: Path, tmp_path: Path, capsys):
    out = tmp_path / "a.gif"
    assert cli.main(["animate", str(scenario_file), "--out", str(out), "--fps", "4"]) == 0
    assert out.is_file() and "animation: " in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace('kind = "both"', 'kind = "psychic"'))
    cases = [
        [str(bad), "--out", str(tmp_path / "b.gif")],
        [str(tmp_path / "missing.toml"), "--out", str(tmp_path / "b.gif")],
        [str(scenario_file), "--out", str(tmp_path / "b.png")],
        [str(scenario_file), "--out", str(tmp_path)],
        [str(scenario_file), "--out", str(tmp_path / "b.gif"), "--fps", "-1"],
        [str(scenario_file), "--out", str(tmp_path / "b.gif"), "--speedup", "0.001"],
        [str(scenario_file), "--out", str(tmp_path / "b.gif"), "--fps", "many"],
    ]
    for argv in cases:
        capsys.readouterr()
        assert cli.main(["animate", *argv]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        if err[0].startswith("usage:"):  # argparse: the usage, then its one error line
            assert err[-1].startswith("mecanum animate: error: argument --fps"), err
        else:
            assert len(err) == 1 and err[0].startswith("mecanum: error: "), err
        assert not (tmp_path / "b.gif").exists() and not (tmp_path / "b.png").exists()


def test_a_failed_render_leaves_the_old_file(scenario_file, tmp_path, monkeypatch) -> None:
    out = tmp_path / "keep.gif"
    out.write_bytes(b"old")

    def boom(*args, **kwargs):
        raise RuntimeError("render failed")

    monkeypatch.setattr(animate, "render", boom)
    with pytest.raises(RuntimeError, match="render failed"):
        animate.run(scenario_file, out, fps=4)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.gif", "short.toml"]
