"""``mecanum model [SCENARIO] [--json]``: the model the simulator uses, and the natural
frequency, damping ratio and time constant of every pole, checked against values derived by
hand."""

from __future__ import annotations

import cmath
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

from mecanum import cli, model_info
from mecanum.control.servo_design import augmented, closed_loop, design
from mecanum.dynamics import discretize, mass_matrix, state_space
from mecanum.kinematics import jacobian, jacobian_pinv
from mecanum.params import ServoParams, VehicleParams

TABLES = (
    "open_locked_continuous",
    "open_locked_discrete",
    "open_free_continuous",
    "open_free_discrete",
    "closed_locked",
    "closed_free",
)

SCENARIO = """\
name = "light"

[vehicle]
mass = 50.0
wheel_inertia = 0.02
viscous_friction = 0.4

[timing]
servo_period = 0.002
position_period = 0.01
encoder_period = 0.002

[trajectory]
kind = "step"
target = [0.2, 0.0, 0.0]
"""

PLACED = """\
name = "placed"

[servo]
design = "poles"
poles = [0.95, 0.9]

[trajectory]
kind = "step"
target = [0.2, 0.0, 0.0]
"""


def _strict(text: str) -> dict:
    def refuse(name: str) -> float:
        raise ValueError(f"non-finite number in JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _model_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert cli.main(["model", *args, "--json"]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    return _strict(cap.out)


def _c(d: dict) -> complex:
    return complex(d["re"], d["im"])


def _hand_open_loop_rates(v: VehicleParams) -> list[float]:
    """-Re of the locked model's wheel-rate poles, by hand: M's eigenvectors are the
    kinematic rows a = [1,1,1,1], b = [-1,1,1,-1], c = [-1,1,-1,1] and the null direction
    [1,1,-1,-1] (mutually orthogonal, |.|² = 4), with eigenvalues 2A + J_w (a and b),
    4B + J_w (c) and J_w (null), A = m R²/8, B = J_z R²/(16 (L+l)²); each rate decays at
    D_theta / eigenvalue."""
    r2 = v.wheel_radius**2
    a = v.mass * r2 / 8.0
    b = v.yaw_inertia * r2 / (16.0 * v.lever**2)
    eig = [2 * a + v.wheel_inertia] * 2 + [4 * b + v.wheel_inertia, v.wheel_inertia]
    return sorted(v.viscous_friction / e for e in eig)


def test_default_json_is_strict_and_matches_the_library(capsys) -> None:
    d = _model_json(capsys)
    v, s, ts = VehicleParams(), ServoParams(), 1e-3
    assert d["scenario"] is None and d["period_s"] == ts
    assert d["vehicle"]["mass"] == v.mass and d["servo"]["design"] == s.design
    np.testing.assert_array_equal(d["J"], jacobian(v))
    np.testing.assert_array_equal(d["J_pinv"], jacobian_pinv(v))
    np.testing.assert_array_equal(d["M"], mass_matrix(v))
    model = discretize(v, ts)
    np.testing.assert_array_equal(d["A_d"], model.A)
    np.testing.assert_array_equal(d["B_d"], model.B)
    gains = design(v, s, ts)
    np.testing.assert_array_equal(d["h"], gains.h)
    np.testing.assert_array_equal(d["k"], gains.k)
    for key, poles in (("locked", gains.poles_locked), ("free", gains.poles_free)):
        got = np.array([_c(p) for p in d[f"poles_{key}"]])
        np.testing.assert_array_equal(got, poles)
        assert d[f"largest_pole_{key}"] == pytest.approx(np.max(np.abs(poles)), abs=0)
    assert set(d["damp"]) == set(TABLES)
    for name in TABLES:
        assert len(d["damp"][name]["rows"]) == 8, name


def test_open_loop_poles_by_hand(capsys) -> None:
    d = _model_json(capsys)
    v, ts = VehicleParams(), 1e-3
    rates = _hand_open_loop_rates(v)  # 1.667 (x2), 4.306, 10 rad/s for the default vehicle
    assert rates[0] == pytest.approx(0.5 / 0.3)
    for key, expect in (("locked", rates), ("free", [v.viscous_friction / v.wheel_inertia] * 4)):
        for time in ("continuous", "discrete"):
            rows = d["damp"][f"open_{key}_{time}"]["rows"]
            # the wheel angles: four integrators, wn 0, no damping ratio, no time constant
            for r in rows[:4]:
                assert r["wn_rad_s"] == 0.0 and r["zeta"] is None
                assert r["time_constant_s"] is None
                assert _c(r["pole"]) == (1.0 if time == "discrete" else 0.0)
            for r, wn in zip(rows[4:], expect, strict=True):
                assert r["wn_rad_s"] == pytest.approx(wn, rel=1e-9)
                assert r["wn_hz"] == pytest.approx(wn / (2 * math.pi), rel=1e-9)
                assert r["zeta"] == pytest.approx(1.0, rel=1e-9)
                assert r["time_constant_s"] == pytest.approx(1.0 / wn, rel=1e-9)
                p = _c(r["pole"])
                if time == "discrete":  # z = exp(-wn T_s), and s = ln(z)/T_s
                    assert p == pytest.approx(math.exp(-wn * ts), rel=1e-12)
                    assert _c(r["s"]) == pytest.approx(-wn, rel=1e-9)
                else:
                    assert p == pytest.approx(-wn, rel=1e-9) and _c(r["s"]) == p


def test_closed_loop_damping_is_that_of_the_designs_poles(capsys) -> None:
    """For each discrete pole z: s = ln z / T_s, wn = |s|, zeta = -Re(s)/|s|; the poles are
    the design's own (both models), including the free wheels' negative real pair, whose s
    lies on the Nyquist line Im s = pi/T_s."""
    d = _model_json(capsys)
    ts = 1e-3
    gains = design(VehicleParams(), ServoParams(), ts)
    for key, poles in (("locked", gains.poles_locked), ("free", gains.poles_free)):
        rows = d["damp"][f"closed_{key}"]["rows"]
        got = np.array([_c(r["pole"]) for r in rows])
        np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(poles), atol=1e-12)
        for r in rows:
            z = _c(r["pole"])
            s = cmath.log(z) / ts
            assert r["wn_rad_s"] == pytest.approx(abs(s), rel=1e-9)
            assert r["zeta"] == pytest.approx(-s.real / abs(s), rel=1e-9)
            assert r["time_constant_s"] == pytest.approx(-1.0 / s.real, rel=1e-9)
            assert r["wn_hz"] == pytest.approx(abs(s) / (2 * math.pi), rel=1e-9)
            if z.real < 0.0:
                assert _c(r["s"]).imag == pytest.approx(math.pi / ts)
                assert r["zeta"] < 1.0
    # the default locked loop is dominated by real poles near 0.98: tau ~ 50 ms
    slowest = d["damp"]["closed_locked"]["rows"][0]
    assert slowest["time_constant_s"] == pytest.approx(-ts / math.log(0.980198), rel=1e-4)


def test_damp_rows_of_complex_poles_by_hand() -> None:
    """p = -a ± jb: wn = sqrt(a² + b²), zeta = a/wn, tau = 1/a; a discrete pole
    z = r·e^(±jφ): wn = sqrt(ln² r + φ²)/T, zeta = -ln r/(wn T)."""
    a, b = 3.0, 4.0
    rows = model_info.damp_rows(np.array([[-a, b], [-b, -a]]))
    assert len(rows) == 2
    for r in rows:
        assert r["wn_rad_s"] == pytest.approx(5.0) and r["zeta"] == pytest.approx(0.6)
        assert r["time_constant_s"] == pytest.approx(1.0 / 3.0)
        assert abs(r["pole"].imag) == pytest.approx(4.0)
    rr, phi, t = 0.9, 0.3, 0.01
    c, s = rr * math.cos(phi), rr * math.sin(phi)
    rows = model_info.damp_rows(np.array([[c, s], [-s, c]]), t)
    wn = math.hypot(math.log(rr), phi) / t
    for r in rows:
        assert r["wn_rad_s"] == pytest.approx(wn)
        assert r["zeta"] == pytest.approx(-math.log(rr) / (wn * t))
        assert r["time_constant_s"] == pytest.approx(-t / math.log(rr))


def test_damp_rows_equal_python_controls_damp() -> None:
    """The damping tables of the default vehicle's open and closed loops against
    python-control's own ``damp`` (an independent implementation), pole by pole."""
    v, ts = VehicleParams(), 0.001
    gains = design(v, ServoParams(), ts)
    a, b = augmented(v, ts)
    cases = [
        (state_space(v).A, None),
        (discretize(v, ts).A, ts),
        (closed_loop(a, b, gains.h_rate, gains.k), ts),
    ]
    for mat, dt in cases:
        n = mat.shape[0]
        sys_ = control.ss(mat, np.zeros((n, 1)), np.zeros((1, n)), 0, 0 if dt is None else dt)
        with np.errstate(divide="ignore", invalid="ignore"):  # the integrators' poles
            wn, zeta, poles = sys_.damp()
        ref = sorted(zip(np.abs(wn), poles.imag, poles.real, zeta, strict=True))
        rows = model_info.damp_rows(mat, dt)
        assert len(rows) == n
        for r, (w, _, _, z) in zip(rows, ref, strict=True):
            assert r["wn_rad_s"] == pytest.approx(w, rel=1e-9, abs=1e-9)
            if w > 0.0:
                assert r["zeta"] == pytest.approx(z, rel=1e-9, abs=1e-12)


def test_a_scenario_gives_its_own_vehicle_servo_and_period(tmp_path: Path, capsys) -> None:
    f = tmp_path / "light.toml"
    f.write_text(SCENARIO)
    d = _model_json(capsys, str(f))
    v = VehicleParams(mass=50.0, wheel_inertia=0.02, viscous_friction=0.4)
    assert d["scenario"] == str(f) and d["period_s"] == 0.002 and d["vehicle"]["mass"] == 50.0
    np.testing.assert_array_equal(d["M"], mass_matrix(v))
    np.testing.assert_array_equal(d["A_d"], discretize(v, 0.002).A)
    np.testing.assert_array_equal(d["k"], design(v, ServoParams(), 0.002).k)
    free = d["damp"]["open_free_continuous"]["rows"][4:]
    assert all(r["wn_rad_s"] == pytest.approx(0.4 / 0.02) for r in free)  # D/J_w = 20 rad/s
    locked = [r["wn_rad_s"] for r in d["damp"]["open_locked_discrete"]["rows"][4:]]
    np.testing.assert_allclose(locked, _hand_open_loop_rates(v), rtol=1e-9)
    # --period overrides the scenario's
    assert _model_json(capsys, str(f), "--period", "0.001")["period_s"] == 0.001
    # and the text report names the scenario and where the period came from
    assert cli.main(["model", str(f)]) == 0
    out = capsys.readouterr().out
    assert f"scenario: {f}" in out and "T_s = 0.002 s (timing.servo_period)" in out


def test_placed_poles_by_hand(tmp_path: Path, capsys) -> None:
    """Pole placement at z = 0.95 and 0.9 (four each) on the locked model: wn = -ln z / T_s,
    zeta = 1, tau = T_s / -ln z."""
    f = tmp_path / "placed.toml"
    f.write_text(PLACED)
    rows = _model_json(capsys, str(f))["damp"]["closed_locked"]["rows"]
    ts = 1e-3
    expect = [-math.log(0.95) / ts] * 4 + [-math.log(0.9) / ts] * 4  # 51.3 and 105.4 rad/s
    np.testing.assert_allclose([r["wn_rad_s"] for r in rows], expect, rtol=1e-6)
    np.testing.assert_allclose([r["zeta"] for r in rows], 1.0, rtol=1e-9)
    np.testing.assert_allclose([r["time_constant_s"] for r in rows], 1 / np.array(expect), 1e-6)


def test_text_keeps_todays_report_and_adds_the_tables(capsys) -> None:
    assert cli.main(["model"]) == 0
    out = capsys.readouterr().out
    for label in ("default vehicle:", "J (4x3)", "J+", "M (4x4", "A_d", "B_d", "h (4x8)"):
        assert label in out, label
    assert out.count("largest |pole|") == 2
    assert out.count("open loop, ") == 4 and out.count("closed servo loop, ") == 2
    assert out.count("wn rad/s") == 6 and "s = ln(z)/T_s" in out
    # the slowest closed-loop pole of the locked model, 0.980198: 20.0 rad/s, 3.18 Hz, 50 ms
    assert "20.0004" in out and "3.18317" in out and "0.049999" in out


@pytest.mark.parametrize("as_json", [False, True])
def test_a_bad_scenario_is_one_line_and_exit_2(tmp_path: Path, capsys, as_json: bool) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(SCENARIO.replace("mass = 50.0", "mass = -1"))
    args = ["model", str(f)] + (["--json"] if as_json else [])
    assert cli.main(args) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert cap.err.count("\n") == 1 and cap.err.startswith("mecanum: error: ")
    assert "vehicle.mass" in cap.err
    assert cli.main(["model", str(tmp_path / "missing.toml"), "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1
