"""The traction plant: a rigid chassis on four Mecanum wheels whose slip emerges from friction.

Where the kinematic plant *prescribes* slip, this plant computes it. Bodies: the chassis
(mass m, yaw inertia J_z) moving on a level floor, and four wheels (inertia J_w, viscous
friction D_theta), each turned by its own drive torque. Wheel angles and rates are the
wheels' own, so a wheel spins when its torque exceeds what friction holds and stops when it
is braked. Modelling choices (also in docs/plants.md):

- **Contact geometry.** Wheel i touches the floor at its body position r_i = (±L, ±l). Its
  rollers sit at 45°: the roller axis is a_i = (1, σ_i)/√2 in the body frame with
  σ = (−1, +1, +1, −1) (FL, FR, RL, RR; the signs that make √2·a_i·v_contact equal the
  design's Jacobian row J_i·V). A roller turns freely about its own axis, so the contact
  transmits force only *along* a_i.
- **Slip velocity.** The contact point's velocity along a_i relative to the rolling wheel
  surface: u_i = a_i·(v + ω × r_i) − R_w·θ̇_i·(a_i·x̂) = ((J·V)_i − R_w·θ̇_i)/√2 (m/s), zero
  for rigid rolling.
- **Friction law: regularised Coulomb**, F_i = −μ·N_i·u_i/√(u_i² + ε²), ε = ``creep_speed``
  (default 0.01 m/s). Chosen over a tyre slip curve (Pacejka) because a Mecanum contact is a
  hard roller on a floor with no measured curve to fit, because it has a single parameter
  with a physical meaning (the creep speed below which sticking is smooth rather than
  discontinuous), and because it reaches exactly μ·N when the wheel spins: the limits of the
  design reference (μ·g/√2 forward, μ·m·g·(L + l)/(√2·J_z) in yaw) follow from it.
- **Loads.** The centre of pressure of a centre of gravity at height h (``cog_height``;
  0 = static loads) under the chassis' body-frame acceleration (a_x, a_y), in units of the
  half wheelbase and half track: ξ = −h·a_x/(g·L), η = −h·a_y/(g·l). The rigid chassis'
  symmetric distribution N_i = m·g·(1 + sgn(x_i)·ξ + sgn(y_i)·η)/4 (static loads plus the
  longitudinal and lateral transfer); where it would make one wheel's load negative
  (|ξ| + |η| > 1) that wheel lifts and the other three carry the vehicle (Σ N_i = m·g and
  both moments kept). The acceleration is the sub-step's own (the end of its backward-Euler
  step): loads and friction are solved together, the centre of pressure p a fixed point of
  the acceleration its loads produce (:func:`_solve_loads`: Newton's method on the two
  numbers of p around the friction solve). Beyond |ξ| = 1 or |η| = 1 (an acceleration
  above g·L/h forward or g·l/h sideways, with the loads at the edge of the wheels) the
  vehicle tips over, which a plant without pitch and roll cannot continue: it marks itself
  ``tipped`` and its state turns NaN (the simulator reports the run diverged at that time;
  :class:`TractionPlant` raises).
- **Equations.** Wheel: J_w·θ̈_i = τ_i − D_θ·θ̇_i − R_w·F_i/√2 (the floor's reaction on the
  wheel). Chassis, body frame: m·(v̇_x − ω·v_y) = Σ F_i/√2, m·(v̇_y + ω·v_x) = Σ σ_i·F_i/√2,
  J_z·ω̇ = Σ (x_i·σ_i − y_i)·F_i/√2 (the generalised force Σ J_iᵀ·F_i/√2).
- **Integration.** Sub-steps of the servo period, each backward Euler in the friction and
  the damping, wheels and chassis together (the stiff part: the friction's slope μ·N_i/ε
  at rest; torques and the Coriolis terms held at the sub-step's start), for given loads
  solved by Newton's method on the step's convex potential (:func:`traction_step`), the
  loads then solved around it (above); the wheel angles
  and the pose then advance with the mean of the sub-step's start and end rates (the pose
  by the SE(2) exponential map). Stable for any step, so the number of sub-steps is an
  accuracy choice: n = ⌈T_s·min(λ/0.3, 1/h_min)⌉ with the chassis' friction stiffness
  λ = (2·μ·m·g/4/ε)·4·(1/(2m) + (L + l)²/(2·J_z)) and h_min = 250 µs.
- **Measured slip** of wheel i: s_i = 1 − (J·V)_i/(R_w·θ̇_i) (the kinematic plant's
  definition), 0 while |R_w·θ̇_i| < 1 mm/s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _checks
from ._jit import njit
from .errors import MecanumError
from .kinematics import advance, jacobian, wheel_positions
from .layout import new_record, record_dtype
from .params import VehicleParams

GRAVITY = 9.80665
"""Standard gravity, m/s²."""

ROLLER_SIGN = np.array([-1.0, 1.0, 1.0, -1.0])
"""σ_i: the roller axis of wheel i is (1, σ_i)/√2 in the body frame (FL, FR, RL, RR)."""

TRACTION_CONFIG_DTYPE = record_dtype(
    [
        ("mass", np.float64),  # kg
        ("yaw_inertia", np.float64),  # kg·m²
        ("wheel_inertia", np.float64),  # kg·m²
        ("wheel_radius", np.float64),  # m
        ("damping", np.float64),  # N·m·s/rad
        ("friction", np.float64),  # mu
        ("cog_height", np.float64),  # m
        ("creep_speed", np.float64),  # epsilon, m/s
        ("half_wheelbase", np.float64),  # L, m
        ("half_track", np.float64),  # l, m
        ("wheel_xy", np.float64, (4, 2)),  # body-frame contact positions, m
        ("sigma", np.float64, (4,)),  # roller signs
        ("j", np.float64, (4, 3)),  # J (surface speeds from the body twist)
        ("period", np.float64),  # the step, s
        ("n_sub", np.int64),  # sub-steps per step
    ]
)
"""Constant numbers of the traction plant."""

TRACTION_STATE_DTYPE = record_dtype(
    [
        ("q", np.float64, (8,)),  # [theta (rad); theta_dot (rad/s)], the wheels' own
        ("pose", np.float64, (3,)),  # world (x m, y m, theta rad continuous)
        ("slip", np.float64, (4,)),  # measured slip of each wheel (dimensionless)
        ("twist", np.float64, (3,)),  # body (v_x m/s, v_y m/s, omega rad/s)
        ("accel", np.float64, (2,)),  # body-frame acceleration (m/s²) of the last sub-step
        ("force", np.float64, (4,)),  # F_i along each roller axis, N (last sub-step)
        ("normal", np.float64, (4,)),  # N_i, N (last sub-step)
        ("tipped", np.float64),  # 1.0 once the vehicle tipped over (state then NaN), else 0
        # the friction solve's scratch, per wheel (no meaning between steps): rows 0 rates,
        # 1 their step, 2 residual, 3 and 4 the elimination's factors, 5 u_i, 6 trial rates,
        # 7 the friction slope used, 8 and 9 the loads' slopes ∂N/∂ξ and ∂N/∂η
        ("work", np.float64, (10, 4)),
        ("load_residual", np.float64),  # the loads' largest residual in the last step
    ]
)
"""State of the traction plant (``q`` and ``pose`` as the kinematic plant's)."""


class TractionPlantRecord(NamedTuple):
    """The traction plant as the compiled core takes it."""

    cfg: np.ndarray
    state: np.ndarray


SUBSTEP_FLOOR_S = 250e-6
"""Shortest sub-step, s: the implicit friction update is stable for any step, so the
chassis' friction stiffness sets the sub-steps only while they are longer than this."""

MAX_SUBSTEPS = 10_000
"""Most sub-steps per period (a long period, say 1 s, with a stiff floor)."""

NEWTON_ITERATIONS = 60
"""Most iterations of one sub-step's friction solve (see :func:`traction_step`)."""

LOAD_ITERATIONS = 20
"""Most iterations of one sub-step's load solve (see :func:`_solve_loads`)."""

TOLERANCE = 1e-6
"""The friction solve stops after a Newton step whose contact forces are exact to this
fraction of their friction limits μ·N_i (the bound of :func:`_remainder`)."""


def substeps(vehicle: VehicleParams, friction: float, creep_speed: float, period_s: float) -> int:
    """Sub-steps per period: n = ⌈T_s·min(λ/0.3, 1/h_min)⌉, at least 1 and at most
    :data:`MAX_SUBSTEPS`, with λ = (2·μ·m·g/4/ε)·4·(1/(2m) + (L + l)²/(2·J_z)) (1/s) the
    chassis' friction stiffness and h_min = :data:`SUBSTEP_FLOOR_S` (see the module)."""
    lam = (2.0 * friction * vehicle.mass * GRAVITY / 4.0 / creep_speed) * 4.0
    lam *= 1.0 / (2.0 * vehicle.mass) + vehicle.lever**2 / (2.0 * vehicle.yaw_inertia)
    rate = min(lam / 0.3, 1.0 / SUBSTEP_FLOOR_S)
    return max(1, min(MAX_SUBSTEPS, math.ceil(period_s * rate * (1.0 - 1e-12))))


def traction_record(
    vehicle: VehicleParams,
    period_s: float,
    friction: float = 1.0,
    cog_height: float = 0.0,
    creep_speed: float = 0.01,
    initial_pose: object = (0.0, 0.0, 0.0),
) -> TractionPlantRecord:
    """The traction plant at rest at ``initial_pose``, stepping by ``period_s`` s."""
    period = _checks.positive("period_s", period_s)
    mu = _checks.positive("plant.friction", friction)
    h = _checks.nonnegative("plant.cog_height", cog_height)
    eps = _checks.positive("plant.creep_speed", creep_speed)
    cfg = new_record(TRACTION_CONFIG_DTYPE)
    c = cfg[0]
    c["mass"] = vehicle.mass
    c["yaw_inertia"] = vehicle.yaw_inertia
    c["wheel_inertia"] = vehicle.wheel_inertia
    c["wheel_radius"] = vehicle.wheel_radius
    c["damping"] = vehicle.viscous_friction
    c["friction"] = mu
    c["cog_height"] = h
    c["creep_speed"] = eps
    c["half_wheelbase"] = vehicle.half_wheelbase
    c["half_track"] = vehicle.half_track
    c["wheel_xy"] = wheel_positions(vehicle)
    c["sigma"] = ROLLER_SIGN
    c["j"] = jacobian(vehicle)
    c["period"] = period
    c["n_sub"] = substeps(vehicle, mu, eps, period)
    st = new_record(TRACTION_STATE_DTYPE)
    st[0]["pose"] = _checks.array("initial_pose", initial_pose, (3,))
    st[0]["normal"] = vehicle.mass * GRAVITY / 4.0
    return TractionPlantRecord(cfg, st)


def wheel_loads(cfg, accel, normal) -> bool:
    """The wheels' normal loads N_i (N) into ``normal`` (4,) for the body-frame acceleration
    ``accel`` (a_x, a_y) m/s² of a centre of gravity ``cfg.cog_height`` h above the floor.
    Returns False when the vehicle tips over (``normal`` then untouched), else True.

    With ξ = −h·a_x/(g·L) and η = −h·a_y/(g·l) (the centre of pressure in units of the half
    wheelbase and half track), the loads are N_i = m·g·w_i with the rigid chassis' symmetric
    distribution w_i = (1 + sgn(x_i)·ξ + sgn(y_i)·η)/4; where that makes one wheel's w_k
    negative (|ξ| + |η| > 1) the wheel k lifts and the other three carry the vehicle:
    w_i − w_k·sgn(x_i·y_i·x_k·y_k) (adding the warp mode, which keeps Σ N_i = m·g and both
    moments; within |ξ|, |η| ≤ 1 at most one wheel lifts, and the three loads are
    nonnegative). The vehicle tips over where |ξ| > 1 or |η| > 1."""
    xi, eta = centre_of_pressure(cfg, accel[0], accel[1])
    if not (abs(xi) <= 1.0 and abs(eta) <= 1.0):  # a NaN acceleration too
        return False
    load_shares(cfg, xi, eta, normal, np.empty((2, 4)))
    return True


@njit
def centre_of_pressure(cfg, ax, ay):
    """(ξ, η) = (−h·a_x/(g·L), −h·a_y/(g·l)): the centre of pressure of the body-frame
    acceleration (a_x, a_y) m/s² in units of the half wheelbase L and half track l."""
    h = cfg.cog_height
    return -h * ax / (GRAVITY * cfg.half_wheelbase), -h * ay / (GRAVITY * cfg.half_track)


@njit
def load_shares(cfg, xi, eta, normal, slopes):
    """The loads of :func:`wheel_loads` at the centre of pressure (ξ, η) with |ξ|, |η| ≤ 1
    into ``normal`` (4,) N, and their slopes ∂N_i/∂ξ, ∂N_i/∂η (N) into ``slopes`` (2, 4).
    Piecewise linear: m·g·(sgn(x_i), sgn(y_i))/4 while four wheels carry the vehicle; with
    wheel k lifted m·g·(sgn(x_i), sgn(y_i))/4 − m·g·sgn(x_i·y_i·x_k·y_k)·(sgn(x_k), sgn(y_k))/4
    (zero for k itself)."""
    xy = cfg.wheel_xy
    k = 0
    wk = 1.0
    for i in range(4):
        sx = 1.0 if xy[i, 0] > 0.0 else -1.0
        sy = 1.0 if xy[i, 1] > 0.0 else -1.0
        w = 0.25 * (1.0 + sx * xi + sy * eta)
        normal[i] = w
        slopes[0, i] = 0.25 * sx
        slopes[1, i] = 0.25 * sy
        if w < wk:
            wk = w
            k = i
    mg = cfg.mass * GRAVITY
    if wk < 0.0:
        sxk = 1.0 if xy[k, 0] > 0.0 else -1.0
        syk = 1.0 if xy[k, 1] > 0.0 else -1.0
        sk = sxk * syk
        for i in range(4):
            si = (1.0 if xy[i, 0] > 0.0 else -1.0) * (1.0 if xy[i, 1] > 0.0 else -1.0)
            w = normal[i] - wk * si * sk
            if w > 0.0 and i != k:
                normal[i] = mg * w
                slopes[0, i] = mg * (slopes[0, i] - 0.25 * sxk * si * sk)
                slopes[1, i] = mg * (slopes[1, i] - 0.25 * syk * si * sk)
            else:
                normal[i] = 0.0
                slopes[0, i] = 0.0
                slopes[1, i] = 0.0
    else:
        for i in range(4):
            normal[i] *= mg
            slopes[0, i] *= mg
            slopes[1, i] *= mg


@njit
def _solve3(s00, s01, s02, s11, s12, s22, b0, b1, b2):
    """x (3,) of the symmetric positive definite 3×3 system S·x = b (Cholesky)."""
    l00 = math.sqrt(s00)
    l10 = s01 / l00
    l20 = s02 / l00
    l11 = math.sqrt(s11 - l10 * l10)
    l21 = (s12 - l20 * l10) / l11
    l22 = math.sqrt(s22 - l20 * l20 - l21 * l21)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@njit
def _objective(cfg, st, tau, locked, h, row, vx, vy, w):
    """Φ of one sub-step's backward-Euler problem (see :func:`traction_step`) at the wheel
    rates ``st.work[row]`` (4,) rad/s and the chassis twist (vx, vy, w), J."""
    m, jz, jw, r = cfg.mass, cfg.yaw_inertia, cfg.wheel_inertia, cfg.wheel_radius
    mu, eps, d, j = cfg.friction, cfg.creep_speed, cfg.damping, cfg.j
    q, twist, normal, rates = st.q, st.twist, st.normal, st.work[row]
    vx0, vy0, w0 = twist[0], twist[1], twist[2]
    phi = 0.5 * m * ((vx - vx0) ** 2 + (vy - vy0) ** 2) + 0.5 * jz * (w - w0) ** 2
    phi -= h * m * w0 * (vy0 * vx - vx0 * vy)
    s2 = math.sqrt(2.0)
    for i in range(4):
        rate = rates[i]
        u = (j[i, 0] * vx + j[i, 1] * vy + j[i, 2] * w - r * rate) / s2
        phi += h * mu * normal[i] * math.sqrt(u * u + eps * eps)
        if locked[i] <= 0.5:
            dr = rate - q[4 + i]
            phi += 0.5 * jw * dr * dr + h * (0.5 * d * rate * rate - tau[i] * rate)
    return phi


@njit
def _direction(cfg, st, tau, locked, h, vx, vy, w, secant):
    """One step δ = −H⁻¹·∇Φ of the sub-step's problem from the wheel rates ``st.work[0]``
    and the chassis twist (vx, vy, w); H is Φ's Hessian (``secant`` False: Newton) or, with
    each contact's slope μ·N_i·ε²/ψ_i³ replaced by its secant μ·N_i/ψ_i (ψ_i = √(u_i² + ε²)),
    the Hessian of a quadratic that majorises Φ (``secant`` True: a step that lowers Φ).
    The wheels are eliminated (Schur complement on the chassis' 3×3 block). Writes δθ̇ into
    ``st.work[1]`` and each contact's force at the step's end point, linearised,
    F_i − k_i·δu_i (N, k_i the slope used), into ``st.force``.
    Returns (Φ, ∇Φ·δ, δv_x, δv_y, δω, max_i |δu_i| over the loaded contacts)."""
    m, jz, jw, r = cfg.mass, cfg.yaw_inertia, cfg.wheel_inertia, cfg.wheel_radius
    mu, eps, d, j = cfg.friction, cfg.creep_speed, cfg.damping, cfg.j
    q, twist, normal, force, work = st.q, st.twist, st.normal, st.force, st.work
    s2 = math.sqrt(2.0)
    vx0, vy0, w0 = twist[0], twist[1], twist[2]
    # chassis residual: inertia and the Coriolis terms (explicit), then the contacts
    rx = m * (vx - vx0) - h * m * w0 * vy0
    ry = m * (vy - vy0) + h * m * w0 * vx0
    rz = jz * (w - w0)
    phi = 0.5 * m * ((vx - vx0) ** 2 + (vy - vy0) ** 2) + 0.5 * jz * (w - w0) ** 2
    phi -= h * m * w0 * (vy0 * vx - vx0 * vy)
    s00, s01, s02, s11, s12, s22 = m, 0.0, 0.0, m, 0.0, jz
    bx, by, bz = 0.0, 0.0, 0.0  # the wheels' residuals carried to the chassis
    for i in range(4):
        rate = work[0, i]
        u = (j[i, 0] * vx + j[i, 1] * vy + j[i, 2] * w - r * rate) / s2
        psi = math.sqrt(u * u + eps * eps)
        mun = mu * normal[i]
        f = -mun * u / psi
        force[i] = f
        work[5, i] = u
        phi += h * mun * psi
        k = mun / psi if secant else mun * eps * eps / (psi * psi * psi)
        work[7, i] = k
        hk = h * k
        rx -= h * f * j[i, 0] / s2
        ry -= h * f * j[i, 1] / s2
        rz -= h * f * j[i, 2] / s2
        if locked[i] > 0.5:  # rate held at zero: the contact acts on the chassis alone
            beta = 0.5 * hk
            work[2, i] = 0.0
            work[3, i] = 0.0
            work[4, i] = 1.0
        else:
            dr = rate - q[4 + i]
            res = jw * dr + h * (d * rate - tau[i]) + h * r * f / s2
            phi += 0.5 * jw * dr * dr + h * (0.5 * d * rate * rate - tau[i] * rate)
            a = jw + h * d + 0.5 * hk * r * r
            gam = 0.5 * hk * r / a
            beta = 0.5 * hk * (jw + h * d) / a
            bx += gam * res * j[i, 0]
            by += gam * res * j[i, 1]
            bz += gam * res * j[i, 2]
            work[2, i] = res
            work[3, i] = gam
            work[4, i] = a
        s00 += beta * j[i, 0] * j[i, 0]
        s01 += beta * j[i, 0] * j[i, 1]
        s02 += beta * j[i, 0] * j[i, 2]
        s11 += beta * j[i, 1] * j[i, 1]
        s12 += beta * j[i, 1] * j[i, 2]
        s22 += beta * j[i, 2] * j[i, 2]
    dvx, dvy, dw = _solve3(s00, s01, s02, s11, s12, s22, -rx - bx, -ry - by, -rz - bz)
    slope = rx * dvx + ry * dvy + rz * dw
    err = 0.0
    for i in range(4):
        jdv = j[i, 0] * dvx + j[i, 1] * dvy + j[i, 2] * dw
        if locked[i] > 0.5:
            dr = 0.0
        else:  # the wheel's row: a·δθ̇_i − (h·k·R_w/2)·J_i·δV = −res
            dr = -work[2, i] / work[4, i] + work[3, i] * jdv
            slope += work[2, i] * dr
        work[1, i] = dr
        du = (jdv - r * dr) / s2
        force[i] -= work[7, i] * du  # the linearised force at the step's end point
        if normal[i] > 0.0:
            err = max(err, _remainder(work[5, i], du, eps))
    return phi, slope, dvx, dvy, dw, err


@njit
def _remainder(u, du, eps):
    """Bound of the Taylor remainder of F(u) = −μ·N·u/√(u² + ε²) over the step from u to
    u + du (m/s), in units of μ·N: max |F''|·du²/2 on that segment, |F''|/(μ·N) =
    3·ε²·|u|/(u² + ε²)^(5/2), which rises to 0.859/ε² at |u| = ε/2 and falls beyond."""
    u1 = u + du
    lo = 0.0 if u * u1 <= 0.0 else min(abs(u), abs(u1))
    hi = max(abs(u), abs(u1))
    t = 0.5 * eps if lo <= 0.5 * eps <= hi else (hi if hi < 0.5 * eps else lo)
    p = t * t + eps * eps
    return 1.5 * eps * eps * t / (p * p * math.sqrt(p)) * du * du


@njit
def _friction_solve(cfg, st, tau, locked, h, vx, vy, w):
    """The sub-step's backward-Euler friction problem for the loads in ``st.normal``: the
    minimum of Φ (see :func:`traction_step`) from the wheel rates ``st.work[0]`` and the
    chassis twist (vx, vy, w). Newton steps, each kept when it lowers Φ (Armijo), else
    replaced by a majorise-minimise step (:func:`_direction`), until a Newton step leaves
    every loaded contact's force exact to :data:`TOLERANCE`·μ·N_i. Leaves the rates in
    ``st.work[0]`` and the contact forces in ``st.force``; returns the twist."""
    work = st.work
    for _it in range(NEWTON_ITERATIONS):
        phi, slope, dvx, dvy, dw, err = _direction(cfg, st, tau, locked, h, vx, vy, w, False)
        if err > TOLERANCE:  # not yet the last step: keep it only if it lowers Φ
            for i in range(4):
                work[6, i] = work[0, i] + work[1, i]
            trial = _objective(cfg, st, tau, locked, h, 6, vx + dvx, vy + dvy, w + dw)
            if not trial <= phi + 1e-4 * slope:  # a NaN trial too
                _, _, dvx, dvy, dw, _ = _direction(cfg, st, tau, locked, h, vx, vy, w, True)
        vx += dvx
        vy += dvy
        w += dw
        for i in range(4):
            work[0, i] += work[1, i]
        if err <= TOLERANCE:
            break
    return vx, vy, w


@njit
def _acceleration(cfg, force):
    """The chassis' body-frame acceleration (a_x, a_y) m/s² under the contact forces
    ``force`` (4,) N: Σ F_i·a_i/m (the chassis equations' translation without ω × v)."""
    j = cfg.j
    s2 = math.sqrt(2.0)
    fx = 0.0
    fy = 0.0
    for i in range(4):
        fx += force[i] * j[i, 0] / s2
        fy += force[i] * j[i, 1] / s2
    return fx / cfg.mass, fy / cfg.mass


@njit
def _load_response(cfg, st, locked, h, vx, vy, w):
    """∂a/∂ξ and ∂a/∂η (m/s² per unit of the centre of pressure; four numbers a_x/ξ, a_y/ξ,
    a_x/η, a_y/η): how the solution of the sub-step's friction problem at the wheel rates
    ``st.work[0]`` and twist (vx, vy, w) moves when the loads move along their slopes
    ``st.work[8]`` (∂N/∂ξ) and ``st.work[9]`` (∂N/∂η). The implicit function theorem on the
    backward-Euler residual R (Φ's gradient): H·δz = −(∂R/∂N)·δN with H Φ's Hessian (the
    Newton slopes k_i = μ·N_i·ε²/ψ_i³), ∂F_i/∂N_i = −μ·u_i/ψ_i, and a = (V − V⁰)/h less
    the Coriolis terms held, so δa = δV/h. The wheels are eliminated as in
    :func:`_direction`."""
    m, jz, jw, r = cfg.mass, cfg.yaw_inertia, cfg.wheel_inertia, cfg.wheel_radius
    mu, eps, d, j = cfg.friction, cfg.creep_speed, cfg.damping, cfg.j
    normal, work = st.normal, st.work
    s2 = math.sqrt(2.0)
    s00, s01, s02, s11, s12, s22 = m, 0.0, 0.0, m, 0.0, jz
    b0x, b0y, b0z, b1x, b1y, b1z = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(4):
        u = (j[i, 0] * vx + j[i, 1] * vy + j[i, 2] * w - r * work[0, i]) / s2
        psi = math.sqrt(u * u + eps * eps)
        dfdn = -mu * u / psi
        hk = h * mu * normal[i] * eps * eps / (psi * psi * psi)
        if locked[i] > 0.5:
            beta = 0.5 * hk
            gam = 0.0
        else:
            a = jw + h * d + 0.5 * hk * r * r
            gam = 0.5 * hk * r / a
            beta = 0.5 * hk * (jw + h * d) / a
        s00 += beta * j[i, 0] * j[i, 0]
        s01 += beta * j[i, 0] * j[i, 1]
        s02 += beta * j[i, 0] * j[i, 2]
        s11 += beta * j[i, 1] * j[i, 1]
        s12 += beta * j[i, 1] * j[i, 2]
        s22 += beta * j[i, 2] * j[i, 2]
        # −∂R_V/∂N_i − γ_i·∂R_i/∂N_i·J_iᵀ per unit load: h·(1 − γ_i·R_w)·(∂F_i/∂N_i)·J_iᵀ/√2
        c = h * (1.0 - gam * r) * dfdn / s2
        b0x += c * work[8, i] * j[i, 0]
        b0y += c * work[8, i] * j[i, 1]
        b0z += c * work[8, i] * j[i, 2]
        b1x += c * work[9, i] * j[i, 0]
        b1y += c * work[9, i] * j[i, 1]
        b1z += c * work[9, i] * j[i, 2]
    x0, y0, _ = _solve3(s00, s01, s02, s11, s12, s22, b0x, b0y, b0z)
    x1, y1, _ = _solve3(s00, s01, s02, s11, s12, s22, b1x, b1y, b1z)
    return x0 / h, y0 / h, x1 / h, y1 / h


@njit
def _solve_loads(cfg, st, tau, locked, h):
    """One sub-step's friction and loads solved together: the centre of pressure p = (ξ, η)
    with p = P(a(p)), a(p) the acceleration :func:`_friction_solve` gives with the loads of
    p (:func:`load_shares`, p clamped to the wheels' box |ξ|, |η| ≤ 1) and P the map
    :func:`centre_of_pressure`. Newton's method on G(p) = p − P(a(p)) from the previous
    sub-step's acceleration, with G's Jacobian I − P·∂a/∂p (:func:`_load_response`) and
    halved steps while |G|_∞ does not fall below its least so far, until
    |G|_∞ ≤ :data:`TOLERANCE`·(1 + 2·μ·h_cg/min(L, l)) (the accuracy of the friction solve's
    forces, TOLERANCE·μ·N_i, carried to the centre of pressure) or after
    :data:`LOAD_ITERATIONS`, when the point of least |G|_∞ is taken. Each friction solve
    starts from the previous one's solution. Returns (vx, vy, w, |G|_∞): the twist and the
    loads' residual; ``st.normal`` and ``st.force`` hold the loads and forces of that
    point."""
    work, twist = st.work, st.twist
    gx = GRAVITY * cfg.half_wheelbase / cfg.cog_height
    gy = GRAVITY * cfg.half_track / cfg.cog_height
    tol = TOLERANCE * (
        1.0 + 2.0 * cfg.friction * cfg.cog_height / min(cfg.half_wheelbase, cfg.half_track)
    )
    xi, eta = centre_of_pressure(cfg, st.accel[0], st.accel[1])
    vx, vy, w = twist[0], twist[1], twist[2]
    base_xi, base_eta, step_xi, step_eta = xi, eta, 0.0, 0.0
    best = np.inf
    res = np.inf
    last_best = False
    for it in range(LOAD_ITERATIONS + 1):
        if it == LOAD_ITERATIONS:  # not converged: back to the point of least |G|
            if last_best or not math.isfinite(best):
                break
            xi, eta = base_xi, base_eta
        cx = min(max(xi, -1.0), 1.0)
        ce = min(max(eta, -1.0), 1.0)
        load_shares(cfg, cx, ce, st.normal, work[8:10])
        if cx != xi:
            for i in range(4):
                work[8, i] = 0.0
        if ce != eta:
            for i in range(4):
                work[9, i] = 0.0
        vx, vy, w = _friction_solve(cfg, st, tau, locked, h, vx, vy, w)
        ax, ay = _acceleration(cfg, st.force)
        rxi = xi + ax / gx  # G(p) = p − P(a(p)), P(a) = (−a_x/gx, −a_y/gy)
        reta = eta + ay / gy
        res = max(abs(rxi), abs(reta))
        if res <= tol or not math.isfinite(res) or it == LOAD_ITERATIONS:
            break
        last_best = res < best
        if last_best:  # a new Newton step from here
            best = res
            t00, t10, t01, t11 = _load_response(cfg, st, locked, h, vx, vy, w)
            # G' = I − P·∂a/∂p: rows ξ and η
            g00 = 1.0 + t00 / gx
            g01 = t01 / gx
            g10 = t10 / gy
            g11 = 1.0 + t11 / gy
            det = g00 * g11 - g01 * g10
            base_xi, base_eta = xi, eta
            if det != 0.0 and math.isfinite(det):
                step_xi = -(g11 * rxi - g01 * reta) / det
                step_eta = -(g00 * reta - g10 * rxi) / det
            else:  # the fixed-point step
                step_xi, step_eta = -rxi, -reta
        else:  # no decrease: back towards the point of least |G|
            step_xi *= 0.5
            step_eta *= 0.5
        xi = base_xi + step_xi
        eta = base_eta + step_eta
    return vx, vy, w, res


@njit
def traction_step(plant, tau, locked):
    """Advance the traction plant one period with torques ``tau`` (4,) N·m held over it;
    a wheel with ``locked[i]`` = 1 is braked (its rate held at zero: it slides).

    Each of the ``cfg.n_sub`` sub-steps of length h: the wheel rates θ̇ and the chassis
    twist V by backward Euler in the friction, the damping and the loads (torques and the
    Coriolis terms held at the sub-step's start). With the loads N fixed that step is the
    minimum of the strictly convex
    Φ = Σ_i [J_w·(θ̇_i − θ̇_i⁰)²/2 + h·(D_θ·θ̇_i²/2 − τ_i·θ̇_i)] + (V − V⁰)ᵀ·M_c·(V − V⁰)/2
    − h·cᵀ·V + h·Σ_i μ·N_i·√(u_i² + ε²), M_c = diag(m, m, J_z), c = m·(ω⁰·v_y⁰, −ω⁰·v_x⁰, 0)
    the Coriolis force (∇Φ is the backward-Euler residual: −F_i is the derivative of
    μ·N_i·√(u_i² + ε²)), found by :func:`_friction_solve`. The loads are those of the step's
    own end acceleration (:func:`wheel_loads`), found by :func:`_solve_loads` (with
    ``cog_height`` 0 they are m·g/4 and one friction solve is the step). The vehicle tips
    over when that acceleration's centre of pressure lies outside the wheels (the loads
    then at their edge): ``tipped`` is set, the wheel state, pose, twist and slip turn NaN
    (later calls return at once) and ``accel`` holds the acceleration that tipped it.
    Otherwise θ_i and the pose advance by h times the mean of the start and end rates (the
    pose by the SE(2) map). ``load_residual`` is the largest
    residual |G|_∞ of the step's loads (:func:`_solve_loads`; 0 with ``cog_height`` 0)."""
    cfg = plant.cfg[0]
    st = plant.state[0]
    q, twist, accel, work = st.q, st.twist, st.accel, st.work
    if st.tipped > 0.0:
        return
    n_sub = cfg.n_sub
    h = cfg.period / n_sub
    st.load_residual = 0.0
    for _ in range(n_sub):
        for i in range(4):
            work[0, i] = 0.0 if locked[i] > 0.5 else q[4 + i]
        if cfg.cog_height > 0.0:
            vx, vy, w, res = _solve_loads(cfg, st, tau, locked, h)
            st.load_residual = max(st.load_residual, res)
        else:
            load_shares(cfg, 0.0, 0.0, st.normal, work[8:10])
            vx, vy, w = _friction_solve(cfg, st, tau, locked, h, twist[0], twist[1], twist[2])
        ax, ay = _acceleration(cfg, st.force)
        accel[0] = ax
        accel[1] = ay
        xi, eta = centre_of_pressure(cfg, ax, ay)
        if not (abs(xi) <= 1.0 and abs(eta) <= 1.0):  # a NaN too
            st.tipped = 1.0
            for i in range(8):
                q[i] = np.nan
            for i in range(4):
                st.slip[i] = np.nan
            for i in range(3):
                st.pose[i] = np.nan
                twist[i] = np.nan
            return
        for i in range(4):
            rate = 0.0 if locked[i] > 0.5 else work[0, i]
            q[i] += 0.5 * h * (q[4 + i] + rate)
            q[4 + i] = rate
        mx = 0.5 * h * (twist[0] + vx)
        my = 0.5 * h * (twist[1] + vy)
        mw = 0.5 * h * (twist[2] + w)
        advance(st.pose, 0, mx, my, mw)
        twist[0] = vx
        twist[1] = vy
        twist[2] = w
    measured_slip(cfg.j, twist, cfg.wheel_radius, q, 4, st.slip)


@njit
def measured_slip(j, twist, wheel_radius, q, q0, out):
    """Each wheel's slip into ``out`` (4,): s_i = 1 - (J·V)_i/(R_w·q[q0 + i]) for the body
    twist V (3,) and the wheel rates q[q0 : q0 + 4] rad/s; 0 while |R_w·rate| < 1 mm/s.
    The definition every physics plant reports (the kinematic plant's s)."""
    for i in range(4):
        rw = wheel_radius * q[q0 + i]
        surf = j[i, 0] * twist[0] + j[i, 1] * twist[1] + j[i, 2] * twist[2]
        out[i] = 1.0 - surf / rw if abs(rw) > 1e-3 else 0.0


class TractionPlant:
    """The traction plant behind the :class:`~mecanum.plant.Plant` protocol.

    ``friction`` mu, ``cog_height`` m (load transfer; 0 = static loads), ``creep_speed`` m/s
    (the friction law's regularisation). ``period_s`` is the only step it takes (its
    sub-steps are chosen for it). Besides the protocol: ``body_velocity`` (v_x, v_y, omega,
    body frame), ``wheel_slip`` (each wheel's measured slip), ``loads`` and ``tipped``. A step that
    tips the vehicle over (an acceleration above g·L/h forward or g·l/h sideways, h the
    ``cog_height``) raises
    :class:`~mecanum.errors.MecanumError`, as does every later one.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        friction: float = 1.0,
        cog_height: float = 0.0,
        period_s: float = 1e-3,
        initial_pose: object = (0.0, 0.0, 0.0),
        creep_speed: float = 0.01,
    ) -> None:
        self.vehicle = vehicle
        self.period_s = _checks.positive("period_s", period_s)
        self._plant = traction_record(
            vehicle, self.period_s, friction, cog_height, creep_speed, initial_pose
        )
        self._st = self._plant.state[0]
        self._locked = np.zeros(4)
        self._ticks = 0

    def lock(self, wheel: int, locked: bool = True) -> None:
        """Brake wheel ``wheel`` (1-4) from the next step on (``locked=False`` releases it)."""
        if isinstance(wheel, bool) or wheel not in (1, 2, 3, 4):
            raise MecanumError(f"wheel: expected 1-4, got {wheel!r}")
        self._locked[wheel - 1] = 1.0 if locked else 0.0

    @property
    def substeps(self) -> int:
        """Sub-steps per period."""
        return int(self._plant.cfg[0]["n_sub"])

    @property
    def loads(self) -> np.ndarray:
        """Normal load N_i (4,) of each wheel in the last sub-step, N."""
        return self._st["normal"].copy()

    @property
    def load_residual(self) -> float:
        """How far the last step's loads were from its own acceleration's (the largest
        |G|_∞ of the load solve, centre of pressure in units of L and l; 0 at
        ``cog_height`` 0)."""
        return float(self._st["load_residual"])

    @property
    def tipped(self) -> bool:
        """Whether the vehicle tipped over (its state is then NaN)."""
        return bool(self._st["tipped"] > 0.0)

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self._ticks * self.period_s

    @property
    def wheel_angles(self) -> np.ndarray:
        """theta (4,), rad: the wheels' own angles (what the encoders see)."""
        return self._st["q"][:4].copy()

    @property
    def wheel_rates(self) -> np.ndarray:
        """theta_dot (4,), rad/s."""
        return self._st["q"][4:].copy()

    @property
    def pose(self) -> np.ndarray:
        """True world pose (x m, y m, theta rad continuous)."""
        return self._st["pose"].copy()

    @property
    def body_velocity(self) -> np.ndarray:
        """Chassis twist (v_x m/s, v_y m/s, omega rad/s), body frame."""
        return self._st["twist"].copy()

    @property
    def wheel_slip(self) -> np.ndarray:
        """Measured slip of each wheel after the last step (1 - contact speed / R_w·rate)."""
        return self._st["slip"].copy()

    @property
    def slip(self) -> np.ndarray:
        """The same as :attr:`wheel_slip` (the kinematic plant's name)."""
        return self.wheel_slip

    def step(self, torques: object, dt: float) -> None:
        """Hold ``torques`` (4,) N·m for ``dt`` s (must equal the plant's period)."""
        dt = _checks.positive("dt", dt)
        if abs(dt - self.period_s) > 1e-12 * self.period_s:
            raise MecanumError(f"dt: expected the plant period {self.period_s} s, got {dt} s")
        if not self.tipped:
            traction_step(self._plant, _checks.array("torques", torques, (4,)), self._locked)
            self._ticks += 1
        if self.tipped:
            a = self._st["accel"]
            raise MecanumError(
                f"plant.cog_height: the vehicle tipped over by t = {self.time:.6g} s (the "
                f"acceleration ({a[0]:.3g}, {a[1]:.3g}) m/s² moved the centre of pressure of "
                f"a centre of gravity {self._plant.cfg[0]['cog_height']:g} m high outside the "
                f"wheels: past g·L/h forward, g·l/h sideways)"
            )
