"""The deployable Controller on a real vehicle: bad input never poisons it, bad arguments
are clear errors, its clock and the first reading, and the velocity output."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum import slip, trajectory
from mecanum.control.controller import Controller
from mecanum.errors import MecanumError
from mecanum.params import VehicleParams
from mecanum.plant import KinematicSlipPlant

V = VehicleParams()
T = 1e-3


def _loop(estimator: str, inject: dict[int, tuple[str, int, float]], n: int = 8000):
    """The benchmark's first n ticks through Controller + plant; ``inject`` maps a tick to
    (input, index, bad value). Returns torques (n, 4) and the true poses (n, 3)."""
    ctl = Controller(V, estimator=estimator)
    plant = KinematicSlipPlant(V, slip.scenario("constant"), T)
    traj = trajectory.benchmark()
    r, rd = traj.sample(np.arange(n) * T)
    taus, poses = np.empty((n, 4)), np.empty((n, 3))
    for i in range(n):
        inputs = {
            "wheel_angles": plant.wheel_angles,
            "wheel_rates": plant.wheel_rates,
            "r": r[i].copy(),
            "r_dot": rd[i].copy(),
        }
        if i in inject:
            name, j, value = inject[i]
            inputs[name][j] = value
        tau = ctl.tick(**inputs)
        taus[i] = tau
        plant.step(tau, T)
        poses[i] = plant.pose
    return taus, poses, ctl


@pytest.mark.parametrize("estimator", ["both", "kalman"])
def test_nan_and_inf_at_random_ticks_never_poison_the_loop(estimator: str) -> None:
    rng = np.random.default_rng(11)
    names = ["wheel_angles", "wheel_rates", "r", "r_dot"]
    ticks = sorted(rng.choice(np.arange(500, 6000), 25, replace=False).tolist())
    inject = {}
    for t in ticks:
        name = names[rng.integers(4)]
        inject[t] = (name, int(rng.integers(3)), [np.nan, np.inf, -np.inf][rng.integers(3)])
    _, clean_pose, _ = _loop(estimator, {})
    taus, poses, ctl = _loop(estimator, inject)
    assert np.isfinite(taus).all()
    assert ctl.counters["bad_samples"] == len(ticks)
    # one second after the last injection the vehicle is where the clean run is (to 1 mm)
    after = ticks[-1] + 1000
    assert np.max(np.hypot(*(poses[after:, :2] - clean_pose[after:, :2]).T)) < 1e-3


def test_bad_input_raises_when_asked_or_after_too_many_in_a_row() -> None:
    ctl = Controller(V, on_bad_input="raise")
    with pytest.raises(MecanumError, match="wheel_rates"):
        ctl.tick(np.zeros(4), [0.0, np.nan, 0.0, 0.0], np.zeros(3), np.zeros(3))
    ctl = Controller(V, max_bad_ticks=5)
    for _ in range(4):
        ctl.tick([np.inf, 0, 0, 0], np.zeros(4), np.zeros(3), np.zeros(3))
    with pytest.raises(MecanumError, match="wheel_angles: 5 tick"):
        ctl.tick([np.inf, 0, 0, 0], np.zeros(4), np.zeros(3), np.zeros(3))
    ok = Controller(V, max_bad_ticks=5)
    for i in range(20):  # bad every other tick: never 5 in a row
        ok.tick([np.nan if i % 2 else 0.0, 0, 0, 0], np.zeros(4), np.zeros(3), np.zeros(3))
    assert ok.counters["bad_samples"] == 10


@pytest.mark.parametrize(
    ("kwargs", "where"),
    [
        ({"fix": (None, (0.0, 0.0, 0.0))}, "fix"),
        ({"fix": {"t": 0.0}}, "fix"),
        ({"fix": (0.0, (1.0, 2.0))}, "fix pose"),
        ({"wheel_angles": "four"}, "wheel_angles"),
        ({"r": [0.0, 0.0]}, "r"),
    ],
)
def test_bad_arguments_are_mecanum_errors_naming_the_argument(kwargs: dict, where: str) -> None:
    args = {
        "wheel_angles": np.zeros(4),
        "wheel_rates": np.zeros(4),
        "r": np.zeros(3),
        "r_dot": np.zeros(3),
    } | kwargs
    with pytest.raises(MecanumError, match=f"^{where}"):
        Controller(V).tick(**args)


def test_bad_parameters_are_mecanum_errors() -> None:
    with pytest.raises(MecanumError, match=r"^vehicle"):
        Controller({"mass": 100})  # type: ignore[arg-type]
    with pytest.raises(MecanumError, match=r"^output"):
        Controller(V, output="volts")
    for h in (float("nan"), 1e9, 0.0, -1.0, "2"):
        with pytest.raises(MecanumError, match=r"^history_s"):
            Controller(V, history_s=h)  # type: ignore[arg-type]


def _still(ctl: Controller, n: int, fix_at: dict[int, tuple], t0: float | None = None):
    for i in range(n):
        kw = {"fix": fix_at.get(i)}
        if t0 is not None and i == 0:
            kw["t"] = t0
        ctl.tick(np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), **kw)


def test_future_fixes_are_rejected_and_counted() -> None:
    ctl = Controller(V, estimator="both")
    _still(ctl, 300, {100: (1e6, (0.5, 0.0, 0.0)), 200: (0.1, (0.01, 0.0, 0.0))})
    assert ctl.counters["future_fixes"] == 1
    assert ctl.counters["fixes_used"] == 1
    assert abs(ctl.estimate[0]) < 0.011  # the 0.5 m future fix never acted


@pytest.mark.parametrize("estimator", ["preventive-paper", "preventive-per-wheel", "both"])
def test_a_stray_re_anchor_is_undone_by_the_next_true_fix(estimator: str) -> None:
    """Holding the origin with exact fixes every 0.5 s: three 1 m outliers rejected, a
    0.2 m one re-anchors by force, the next true fix rolls it back. The re-anchor moved the
    odometry itself, so the rollback has to move it back: before, the preventive-only
    rectifiers (whose estimate is the odometry) stayed 0.2 m off for good with every later
    fix counted as used, and ``both`` took 20 s to creep back."""
    outliers = {1000: (1, 0, 0), 1500: (-1, 0, 0), 2000: (0, 1, 0), 2500: (0.2, 0, 0)}
    ctl = Controller(V, estimator=estimator)
    plant = KinematicSlipPlant(V, slip.none(), T)
    for i in range(6000):
        fix = None
        if i and i % 500 == 0:
            fix = (i * T, plant.pose + np.array(outliers.get(i, (0, 0, 0))))
        plant.step(
            ctl.tick(plant.wheel_angles, plant.wheel_rates, np.zeros(3), np.zeros(3), fix=fix), T
        )
    assert ctl.counters["reanchors"] == 1 and ctl.counters["rollbacks"] == 1
    assert np.hypot(*plant.pose[:2]) < 1e-3, plant.pose


def test_a_fix_out_of_range_is_dropped_and_counted() -> None:
    """A finite but absurd fix (1e200 m) never reaches the estimator: the Kalman filter,
    re-anchored onto it by force after three rejections, was NaN for good."""
    ctl = Controller(V, estimator="kalman")
    fixes = {100: (0.1, (5.0, 0, 0)), 200: (0.2, (-5.0, 0, 0)), 300: (0.3, (0, 5.0, 0))}
    fixes[400] = (0.4, (1e200, 0.0, 0.0))
    fixes.update({k: (k * T, (0.0, 0.0, 0.0)) for k in range(500, 1500, 100)})
    _still(ctl, 1500, fixes)
    assert ctl.counters["bad_fixes"] == 1
    assert np.all(np.abs(ctl.estimate) < 1e-3), ctl.estimate
    with pytest.raises(MecanumError, match=r"^fix: expected finite numbers, \|x\|"):
        Controller(V, on_bad_input="raise").tick(
            np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), fix=(0.0, (1e7, 0.0, 0.0))
        )


def test_an_out_of_range_reference_is_named() -> None:
    for name in ("r", "r_dot"):
        args = {"r": np.zeros(3), "r_dot": np.zeros(3)}
        args[name] = np.array([1e13, 0.0, 0.0])
        with pytest.raises(MecanumError, match=f"^{name}: 1 tick"):
            Controller(V, on_bad_input="raise").tick(np.zeros(4), np.zeros(4), **args)


def test_fix_times_are_on_the_users_clock_when_t_is_given() -> None:
    ctl = Controller(V, estimator="kalman")
    _still(ctl, 400, {300: (1000.2, (0.0, 0.0, 0.0))}, t0=1000.0)
    assert ctl.counters["fixes_used"] == 1 and ctl.counters["future_fixes"] == 0
    late = Controller(V, estimator="kalman")
    _still(late, 400, {300: (1000.2, (0.0, 0.0, 0.0))})  # no t: 1000.2 s is in the future
    assert late.counters["future_fixes"] == 1


def test_initial_angles_none_takes_the_first_reading() -> None:
    start = np.array([5.0, -3.0, 12.0, 0.5])
    for initial, jumps in ((None, False), ((0.0, 0.0, 0.0, 0.0), True)):
        ctl = Controller(V, estimator="odometry", initial_angles=initial)
        for _ in range(3):
            ctl.tick(start, np.zeros(4), np.zeros(3), np.zeros(3))
        assert (np.max(np.abs(ctl.estimate)) > 0.01) == jumps


def test_velocity_output_is_the_wheel_rate_set_point() -> None:
    ctl = Controller(V, output="wheel_speeds")
    w = ctl.tick(np.zeros(4), np.zeros(4), np.zeros(3), np.array([0.2, 0.0, 0.0]))
    np.testing.assert_allclose(w, 0.2 / V.wheel_radius, rtol=1e-12)  # J·(0.2, 0, 0)/R_w
    for _ in range(10):  # the position loop runs every 10th tick; the set-point is held
        strafe = ctl.tick(np.zeros(4), np.zeros(4), np.zeros(3), np.array([0.0, 0.1, 0.0]))
    np.testing.assert_allclose(strafe, np.array([-1, 1, 1, -1]) * 0.1 / V.wheel_radius, atol=1e-9)


def test_a_reference_faster_than_the_position_loop_is_a_warning() -> None:
    from mecanum.errors import MecanumWarning
    from mecanum.scenario import from_dict

    fast = {"kind": "benchmark", "v_max": 0.8, "a_max": 0.4, "omega_max": 0.9}
    with pytest.warns(MecanumWarning, match=r"^position\.speed_limit: the reference reaches 0\.8"):
        from_dict({"trajectory": fast})
    with pytest.warns(MecanumWarning, match=r"^position\.yaw_rate_limit"):
        from_dict({"trajectory": fast, "position": {"speed_limit": 1.0, "yaw_rate_limit": 0.5}})
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from_dict({"trajectory": fast, "position": {"speed_limit": 1.0}})  # within: silent


def test_covariance_where_the_estimator_has_one() -> None:
    k = Controller(V, estimator="kalman")
    for _ in range(50):
        k.tick(np.full(4, 0.01), np.zeros(4), np.zeros(3), np.zeros(3))
    p = k.covariance
    assert p.shape == (8, 8) and np.allclose(p, p.T) and np.all(np.linalg.eigvalsh(p) >= -1e-15)
    assert Controller(V, estimator="both").covariance is None


def test_covariance_is_the_shadows_while_it_is_handed_out() -> None:
    """Straight ahead at 0.3 m/s on wheels that do not slip, an exact fix every second: the
    nominal shadow explains them with the smaller covariance and is handed out; the
    covariance handed out is then its 3 x 3 pose block, the filter's factor block, and no
    cross terms."""
    from mecanum.kinematics import inverse

    rates = inverse(V, np.array([0.3, 0.0, 0.0]))
    k = Controller(V, estimator="kalman")
    for i in range(6000):
        t = i * 1e-3
        pose = np.array([0.3 * t, 0.0, 0.0])
        fix = (t, pose) if i % 1000 == 999 else None
        k.tick(rates * t, rates, pose, np.array([0.3, 0.0, 0.0]), fix=fix)
    s = k.record.estimator.state[0]
    assert s["shadow_out"]
    p = k.covariance
    np.testing.assert_array_equal(p[:3, :3], s["P0"])
    np.testing.assert_array_equal(p[3:, 3:], s["P"][3:, 3:])
    np.testing.assert_array_equal(p[:3, 3:], 0.0)
    assert np.all(np.linalg.eigvalsh(p) >= -1e-15)


@pytest.mark.parametrize("estimator", ["kalman", "preventive-per-wheel"])
def test_calibration_round_trip_warm_starts_kappa(tmp_path, estimator: str) -> None:
    import json

    ctl = Controller(V, estimator=estimator)
    st = ctl.record.estimator.state[0]
    learned = np.array([0.95, 0.97, 0.93, 0.99])
    if "x" in st.dtype.names:  # the filter handed out, with what it learned
        st["x"][3:7] = learned
        st["kappa_out"][:] = learned
        st["shadow_out"] = False
        st["P"][3:7, 3:7] = np.diag([1e-4, 2e-4, 3e-4, 4e-4])
    else:
        st["kappa"][:] = learned
        st["P"][:, :] = np.diag([1e-4, 2e-4, 3e-4, 4e-4])
    path = ctl.save_calibration(tmp_path / "cal.json")
    data = json.loads(path.read_text())
    assert data["format"] == "mecanum-calibration/1" and data["estimator"] == estimator
    np.testing.assert_array_equal(data["kappa"], learned)
    fresh = Controller(V, estimator=estimator)
    np.testing.assert_array_equal(fresh.kappa, 1.0)
    fresh.load_calibration(path)
    np.testing.assert_array_equal(fresh.kappa, learned)
    np.testing.assert_allclose(fresh.calibration().kappa_covariance, np.diag([1, 2, 3, 4]) * 1e-4)


def test_a_calibration_holds_the_factors_handed_out(tmp_path) -> None:
    """The Kalman filter learned 0.95 from a slip-free drive's noise but its nominal shadow
    is handed out (kappa = 1 to the controller): the calibration written is 1, what the
    estimator trusts, not the noise (the next run's shadow would take it as nominal)."""
    ctl = Controller(V, estimator="kalman")
    st = ctl.record.estimator.state[0]
    st["x"][3:7] = 0.95
    assert st["shadow_out"]
    np.testing.assert_array_equal(ctl.kappa, 1.0)
    np.testing.assert_array_equal(ctl.calibration().kappa, 1.0)


@pytest.mark.parametrize(
    ("content", "where"),
    [
        ("{", "not a calibration file"),
        ('{"format": "x"}', "format"),
        ('{"format": "mecanum-calibration/1"}', "kappa: missing"),
        ('{"format": "mecanum-calibration/1", "kappa": [1, 1, 1]}', "calibration.kappa"),
        ('{"format": "mecanum-calibration/1", "kappa": [1, 1, 1, -1]}', "calibration.kappa"),
        ('{"format": "mecanum-calibration/1", "kappa": [1, 1, 1, 1], "x": 1}', "x: unknown"),
    ],
)
def test_bad_calibration_files_name_the_problem(tmp_path, content: str, where: str) -> None:
    f = tmp_path / "bad.json"
    f.write_text(content)
    with pytest.raises(MecanumError, match=where):
        Controller(V, estimator="kalman").load_calibration(f)


# ------------------------------------------------------------ the audit's API fuzzer, pinned


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda c: Controller(None), "vehicle: expected a VehicleParams, got None"),
        (lambda c: c.tick([10**400] * 4, Z4, Z3, Z3), "wheel_angles: expected numbers"),
        (lambda c: c.tick(["1", "2", "3", "4"], Z4, Z3, Z3), "wheel_angles: expected numbers"),
        (lambda c: c.tick(Z4, Z4, [True, False, False], Z3), "r: expected numbers"),
        (lambda c: c.tick(np.array([1 + 2j, 0, 0, 0]), Z4, Z3, Z3), "wheel_angles: expected"),
        (lambda c: c.tick(Z4, Z4, Z3, Z3, fix=(10**400, Z3)), "fix: expected (capture_time_s"),
        (lambda c: c.tick(Z4, Z4, Z3, Z3, fix=("0.0", Z3)), "fix: expected (capture_time_s"),
        (lambda c: c.tick(Z4, Z4, Z3, Z3, t="0"), "t: expected a number"),
        (lambda c: c.tick(Z4, Z4, Z3, Z3, pose=[5, 5, 0]), "pose: the 'rectified' estimator"),
        (lambda c: Controller(V, initial_pose=[10**400, 0, 0]), "initial_pose: expected"),
        (lambda c: Controller(V, initial_pose=[1e300, 0, 0]), "initial_pose: expected |x|"),
        (
            lambda c: Controller(V, estimator="oracle", initial_angles=[0.0]),
            "initial_angles: expected shape (4,), got (1,)",
        ),
        (
            lambda c: Controller(V, estimator="oracle", initial_angles=[math.nan] * 4),
            "initial_angles: expected finite values",
        ),
        (lambda c: Controller(V, initial_angles=[1e12] * 4), "initial_angles: expected |angle|"),
    ],
)
def test_a_bad_argument_is_named_at_once(call, message: str) -> None:
    """Each was an OverflowError, AttributeError or broadcast ValueError from inside, or
    was taken silently (strings as numbers, a complex number's real part, a pose ignored)."""
    with pytest.raises(MecanumError) as exc:
        call(_CTL)
    assert type(exc.value) is MecanumError
    assert str(exc.value).startswith(message), str(exc.value)


def test_a_bad_pose_raises_at_once_in_raise_mode_and_after_the_limit_in_hold_mode() -> None:
    """A non-finite pose given to the oracle was counted for ever, even with
    on_bad_input="raise"."""
    strict = Controller(V, estimator="oracle", on_bad_input="raise")
    with pytest.raises(MecanumError, match=r"^pose: 1 tick\(s\) in a row"):
        strict.tick(Z4, Z4, Z3, Z3, pose=[math.nan] * 3)
    hold = Controller(V, estimator="oracle", max_bad_ticks=5)
    for _ in range(4):
        assert np.isfinite(hold.tick(Z4, Z4, Z3, Z3, pose=[math.nan] * 3)).all()
    with pytest.raises(MecanumError, match=r"^pose: 5 tick\(s\) in a row"):
        hold.tick(Z4, Z4, Z3, Z3, pose=[math.nan] * 3)
    assert hold.counters["bad_samples"] == 5


def test_calibration_files_out_of_bounds_or_malformed_are_named(tmp_path) -> None:
    def write(body: str):
        f = tmp_path / "c.json"
        f.write_text('{"format": "mecanum-calibration/1", ' + body + "}")
        return f

    ctl = Controller(V, estimator="kalman")
    with pytest.raises(MecanumError, match=r"calibration\.kappa\[0\]: 50 is outside .* 1\.2\]"):
        ctl.load_calibration(write('"kappa": [50, 1, 1, 1]'))
    with pytest.raises(MecanumError, match="kappa: expected 4 numbers"):
        ctl.load_calibration(write('"kappa": [1' + "0" * 400 + ", 1, 1, 1]"))
    with pytest.raises(MecanumError, match="kappa_covariance: expected a 4 x 4 list"):
        ctl.load_calibration(write('"kappa": [1, 1, 1, 1], "kappa_covariance": "abc"'))
    with pytest.raises(MecanumError, match=r"calibration\.kappa_covariance: expected a symmetric"):
        ctl.load_calibration(write('"kappa": [1, 1, 1, 1], "kappa_covariance": [[1], [1, 2]]'))
    with pytest.raises(MecanumError, match="estimator: expected a string"):
        ctl.load_calibration(write('"kappa": [1, 1, 1, 1], "estimator": 123'))
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(MecanumError, match="nested too deeply"):
        ctl.load_calibration(deep)
    for bad in (tmp_path, tmp_path / "missing" / "c.json", ""):
        with pytest.raises(MecanumError, match="calibration"):
            ctl.save_calibration(bad)
    with pytest.raises(MecanumError, match=r"^path: expected a calibration file name"):
        ctl.save_calibration(None)


Z3 = [0.0] * 3
Z4 = [0.0] * 4
_CTL = Controller(V)
