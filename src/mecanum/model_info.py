"""What ``mecanum model`` reports: a vehicle's model, its servo design and the natural
frequency, damping ratio and time constant of every pole.

Everything comes from the functions the simulator uses (:func:`~mecanum.kinematics.jacobian`,
:func:`~mecanum.dynamics.state_space` and :func:`~mecanum.dynamics.discretize` for the
wheels, :func:`~mecanum.control.servo_design.design` for the servo, whose closed loop is
:func:`~mecanum.control.servo_design.closed_loop` on
:func:`~mecanum.control.servo_design.augmented`); the damping figures are computed here from
the eigenvalues of each system matrix, as python-control's ``damp`` computes them (the tests
check them against it). Two models each time, as the servo design checks them: the
wheels locked to the chassis (mass matrix M) and every wheel free (diag(J_w), traction lost).

Per pole: natural frequency wn (rad/s and Hz), damping ratio zeta and time constant
tau = 1/(zeta·wn) = -1/Re(s). A discrete pole z (period T_s) is reported through its
equivalent continuous pole s = ln(z)/T_s (principal logarithm, as ``control.damp`` does): a
negative real z has Im s = pi/T_s, an oscillation at the Nyquist frequency. A pole at
s = 0 (z = 1; the wheel angles integrate their rates) has wn = 0, no damping ratio and an
infinite time constant (``null`` in JSON).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable

import numpy as np

from .params import ServoParams, VehicleParams

MODELS = (("locked", "wheels locked to the chassis (M)"), ("free", "free wheels (diag(J_w))"))
"""The two models of every table: key and title."""


# --------------------------------------------------------------------------- numbers


def damp_rows(a: np.ndarray, period: float | None = None) -> list[dict[str, object]]:
    """One row per pole of the system matrix ``a`` (continuous, or discrete with sample
    period ``period`` s): ``pole`` (complex; z for a discrete system), ``s`` (the continuous
    pole: ln(z)/T_s when discrete), ``wn_rad_s`` = |s|, ``wn_hz``, ``zeta`` = -Re(s)/|s| and
    ``time_constant_s`` (NaN and inf where undefined: an integrator). Sorted by natural
    frequency (the slowest first), then imaginary part."""
    poles = np.linalg.eigvals(np.asarray(a, dtype=float)).astype(complex)
    dt = period
    with np.errstate(divide="ignore", invalid="ignore"):
        ss = np.log(poles) / dt if dt else poles
        wn = np.abs(ss)
        zeta = -ss.real / wn
    rows = []
    for p, w, z in zip(poles, wn, zeta, strict=True):
        s = complex(np.log(p) / dt) if dt else complex(p)
        w, z = float(w), float(z)
        rate = z * w  # = -Re(s)
        tau = 1.0 / rate if w > 0.0 and rate != 0.0 else math.inf
        rows.append(
            {
                "pole": complex(p),
                "s": s,
                "wn_rad_s": w,
                "wn_hz": w / (2.0 * math.pi),
                "zeta": z if w > 0.0 else math.nan,
                "time_constant_s": tau,
            }
        )
    rows.sort(key=lambda r: (r["wn_rad_s"], r["pole"].imag, r["pole"].real))  # type: ignore[union-attr]
    return rows


def model(vehicle: VehicleParams, period: float) -> dict[str, object]:
    """The wheel model: J, J+, M, the locked model's A_d, B_d, and the open-loop damping
    tables (``damp``: ``open_<model>_continuous`` and ``open_<model>_discrete`` for both
    models)."""
    from .dynamics import discretize, free_wheel_mass_matrix, mass_matrix, state_space
    from .kinematics import jacobian, jacobian_pinv

    masses = {"locked": None, "free": free_wheel_mass_matrix(vehicle)}
    discrete = discretize(vehicle, period)
    damp: dict[str, dict[str, object]] = {}
    for key, title in MODELS:
        c = state_space(vehicle, masses[key])
        d = discretize(vehicle, period, masses[key])
        damp[f"open_{key}_continuous"] = {
            "title": f"open loop, {title}, continuous: x_dot = A x + B tau",
            "period_s": None,
            "rows": damp_rows(c.A),
        }
        damp[f"open_{key}_discrete"] = {
            "title": f"open loop, {title}, zero-order hold: x[i+1] = A_d x[i] + B_d tau[i]",
            "period_s": period,
            "rows": damp_rows(d.A, period),
        }
    return {
        "J": jacobian(vehicle),
        "J_pinv": jacobian_pinv(vehicle),
        "M": mass_matrix(vehicle),
        "M_free": masses["free"],
        "A_d": discrete.A,
        "B_d": discrete.B,
        "damp": damp,
    }


def servo(vehicle: VehicleParams, servo_params: ServoParams, period: float) -> dict[str, object]:
    """The servo design the simulator uses (h, k and the closed-loop poles on both models)
    and the closed loop's damping tables (``damp``: ``closed_<model>``; state (theta_dot, z),
    input theta_dot_ref, output theta_dot)."""
    from .control.servo_design import augmented, closed_loop, design
    from .dynamics import free_wheel_mass_matrix

    gains = design(vehicle, servo_params, period)
    masses = {"locked": None, "free": free_wheel_mass_matrix(vehicle)}
    poles = {"locked": gains.poles_locked, "free": gains.poles_free}
    damp: dict[str, dict[str, object]] = {}
    for key, title in MODELS:
        a, b = augmented(vehicle, period, masses[key])
        a_cl = closed_loop(a, b, gains.h_rate, gains.k)
        damp[f"closed_{key}"] = {
            "title": f"closed servo loop, {title}: [theta_dot; z][i+1], theta_dot_ref in",
            "period_s": period,
            "rows": damp_rows(a_cl, period),
        }
    return {
        "h": gains.h,
        "k": gains.k,
        "poles_locked": np.asarray(poles["locked"], dtype=complex),
        "poles_free": np.asarray(poles["free"], dtype=complex),
        "largest_pole_locked": float(np.max(np.abs(poles["locked"]))),
        "largest_pole_free": float(np.max(np.abs(poles["free"]))),
        "damp": damp,
    }


# --------------------------------------------------------------------------- JSON


def _plain(x: object) -> object:
    """JSON-ready: arrays as nested lists, complex numbers as {re, im}, non-finite numbers as
    None, tuples as lists, dataclasses as dicts."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (complex, np.complexfloating)):
        return {"re": _plain(float(x.real)), "im": _plain(float(x.imag))}
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


def to_json(data: dict[str, object]) -> str:
    """Strict JSON (every number finite; undefined ones ``null``), indent 2, newline."""
    return json.dumps(_plain(data), indent=2, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- text


def _num(x: float) -> str:
    return f"{x:>12.6g}"


def _cplx(z: complex) -> str:
    if z.imag == 0.0:
        return _num(z.real)
    return f"{z.real:.6g}{z.imag:+.6g}j"


_FORMAT = {"float_kind": _num, "complex_kind": _cplx}


def block(title: str, a: np.ndarray) -> str:
    """A titled matrix (or vector), numbers in %12.6g."""
    text = np.array2string(np.asarray(a), formatter=_FORMAT, max_line_width=120)
    return f"{title}\n{text}\n"


def poles_block(title: str, poles: np.ndarray) -> str:
    """Poles, the largest |pole| first, with the largest |pole| in the title."""
    p = np.asarray(poles)
    p = p[np.argsort(-np.abs(p), kind="stable")]
    return f"{title} (largest |pole| {np.max(np.abs(p)):.6f})\n{block('', p).lstrip()}"


def _cell(x: float, width: int = 12) -> str:
    if math.isnan(x):
        return "-".rjust(width)
    if math.isinf(x):
        return "inf".rjust(width)
    return f"{x:>{width}.6g}"


def _complex_cell(z: complex, width: int = 24) -> str:
    text = f"{z.real:.6g}" if z.imag == 0.0 else f"{z.real:.6g}{z.imag:+.6g}j"
    return text.rjust(width)


def damp_block(table: dict[str, object]) -> str:
    """One damping table as text: pole (and s = ln(z)/T_s for a discrete one), wn, zeta, tau."""
    discrete = table["period_s"] is not None
    head = (" " * 18 + "pole z" + " " * 9 + "s = ln(z)/T_s") if discrete else " " * 20 + "pole s"
    lines = [
        str(table["title"]),
        f"{head}    wn rad/s       wn Hz        zeta       tau s",
    ]
    for r in table["rows"]:  # type: ignore[union-attr]
        cells = _complex_cell(r["pole"])
        if discrete:
            cells += _complex_cell(r["s"])
        cells += "".join(_cell(r[k]) for k in ("wn_rad_s", "wn_hz", "zeta", "time_constant_s"))
        lines.append(cells)
    return "\n".join(lines) + "\n"


DAMP_NOTE = (
    "natural frequency wn, damping ratio zeta and time constant tau = 1/(zeta wn) of every pole\n"
    "(python-control damp; a discrete pole z through its equivalent continuous pole\n"
    "s = ln(z)/T_s; an integrator: wn 0, zeta -, tau inf)\n"
)


def header(
    vehicle: VehicleParams,
    servo_params: ServoParams,
    period: float,
    source: str | None,
    period_from: str,
) -> list[str]:
    """The text report's first lines: what vehicle, servo and period."""
    lead = "default " if source is None else ""
    lines = [] if source is None else [f"scenario: {source}"]
    lines += [
        f"{lead}vehicle: {vehicle}",
        f"{lead}servo: {servo_params}",
        f"sample period T_s = {period:g} s{period_from}",
        "",
    ]
    return lines


def model_text(m: dict[str, object]) -> str:
    """The wheel model part of the report (printed before the servo is designed)."""
    damp = m["damp"]
    parts = [
        block("J (4x3): wheel surface speeds [m/s] = J @ [v_x, v_y, omega_z]", m["J"]),
        block("J+ (3x4) = (J^T J)^-1 J^T", m["J_pinv"]),
        block("M (4x4, kg m^2): tau = M theta_ddot + D_theta theta_dot", m["M"]),
        block("A_d (8x8): x = [theta; theta_dot], zero-order hold", m["A_d"]),
        block("B_d (8x4)", m["B_d"]),
        DAMP_NOTE,
    ]
    parts += [damp_block(t) for t in damp.values()]  # type: ignore[union-attr]
    return "\n".join(parts)


def servo_text(s: dict[str, object]) -> str:
    """The servo part of the report."""
    parts = [
        block("h (4x8): u = -h x + k z (zeros on theta)", s["h"]),
        block("k (4x4)", s["k"]),
        poles_block("closed-loop poles, wheels locked to the chassis (M)", s["poles_locked"]),
        poles_block("closed-loop poles, free wheels (diag(J_w))", s["poles_free"]),
    ]
    parts += [damp_block(t) for t in s["damp"].values()]  # type: ignore[union-attr]
    return "\n".join(parts).rstrip("\n")


def report(
    vehicle: VehicleParams,
    servo_params: ServoParams,
    period: float,
    *,
    source: str | None = None,
    period_from: str = "",
    as_json: bool = False,
    write: Callable[[str], None] = print,
) -> None:
    """Write the whole report through ``write``: text (the wheel model first, so that it is
    out even when the servo design then fails) or, with ``as_json``, one JSON document
    (nothing when anything fails)."""
    m = model(vehicle, period)
    if as_json:
        s = servo(vehicle, servo_params, period)
        data = {
            "scenario": source,
            "vehicle": vehicle,
            "servo": servo_params,
            "period_s": period,
            **{k: v for k, v in m.items() if k != "damp"},
            **{k: v for k, v in s.items() if k != "damp"},
            "damp": {**m["damp"], **s["damp"]},  # type: ignore[dict-item]
        }
        write(to_json(data).rstrip("\n"))
        return
    write(
        "\n".join(header(vehicle, servo_params, period, source, period_from)) + "\n" + model_text(m)
    )
    s = servo(vehicle, servo_params, period)
    write(servo_text(s))
