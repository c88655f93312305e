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
- **Loads.** N_i = m·g/4 − m·h·a_x·sgn(x_i)/(4L) − m·h·a_y·sgn(y_i)/(4l) (≥ 0): static loads
  plus the longitudinal and lateral transfer of a centre of gravity at height h
  (``cog_height``; 0 = static), a_x, a_y the chassis' body-frame acceleration of the previous
  sub-step.
- **Equations.** Wheel: J_w·θ̈_i = τ_i − D_θ·θ̇_i − R_w·F_i/√2 (the floor's reaction on the
  wheel). Chassis, body frame: m·(v̇_x − ω·v_y) = Σ F_i/√2, m·(v̇_y + ω·v_x) = Σ σ_i·F_i/√2,
  J_z·ω̇ = Σ (x_i·σ_i − y_i)·F_i/√2 (the generalised force Σ J_iᵀ·F_i/√2).
- **Integration.** Sub-steps of the servo period: semi-implicit Euler; each wheel's rate is
  integrated implicitly in its own friction and damping (the stiff part when J_w is small),
  the chassis explicitly; the pose advances by the SE(2) exponential map of each sub-step's
  twist. The number of sub-steps follows the chassis' friction stiffness:
  n = ⌈T_s·λ/0.3⌉ with λ = (2·μ·m·g/4/ε)·4·(1/(2m) + (L + l)²/(2·J_z)).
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
    ]
)
"""State of the traction plant (``q`` and ``pose`` as the kinematic plant's)."""


class TractionPlantRecord(NamedTuple):
    """The traction plant as the compiled core takes it."""

    cfg: np.ndarray
    state: np.ndarray


def substeps(vehicle: VehicleParams, friction: float, creep_speed: float, period_s: float) -> int:
    """Sub-steps per period that keep the explicit chassis update stable (see the module)."""
    lam = (2.0 * friction * vehicle.mass * GRAVITY / 4.0 / creep_speed) * 4.0
    lam *= 1.0 / (2.0 * vehicle.mass) + vehicle.lever**2 / (2.0 * vehicle.yaw_inertia)
    return max(1, min(10_000, math.ceil(period_s * lam / 0.3)))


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


@njit
def traction_step(plant, tau, locked):
    """Advance the traction plant one period with torques ``tau`` (4,) N·m held over it;
    a wheel with ``locked[i]`` = 1 is braked (its rate held at zero: it slides)."""
    cfg = plant.cfg[0]
    st = plant.state[0]
    q, twist, accel, force, normal = st.q, st.twist, st.accel, st.force, st.normal
    n_sub = cfg.n_sub
    h = cfg.period / n_sub
    m, jz, jw, r = cfg.mass, cfg.yaw_inertia, cfg.wheel_inertia, cfg.wheel_radius
    mu, eps, d = cfg.friction, cfg.creep_speed, cfg.damping
    j, sigma, xy = cfg.j, cfg.sigma, cfg.wheel_xy
    g4 = m * GRAVITY / 4.0
    hx = m * cfg.cog_height / (4.0 * cfg.half_wheelbase)
    hy = m * cfg.cog_height / (4.0 * cfg.half_track)
    s2 = math.sqrt(2.0)
    for _ in range(n_sub):
        vx, vy, w = twist[0], twist[1], twist[2]
        fx = 0.0
        fy = 0.0
        mz = 0.0
        for i in range(4):
            sx = 1.0 if xy[i, 0] > 0.0 else -1.0
            sy = 1.0 if xy[i, 1] > 0.0 else -1.0
            n_i = max(g4 - hx * accel[0] * sx - hy * accel[1] * sy, 0.0)
            normal[i] = n_i
            surf = j[i, 0] * vx + j[i, 1] * vy + j[i, 2] * w  # (J·V)_i, m/s
            rate = q[4 + i]
            u = (surf - r * rate) / s2
            den = math.sqrt(u * u + eps * eps)
            f = -mu * n_i * u / den
            # wheel rate, implicit in its own friction and damping
            dfdu = -mu * n_i * eps * eps / (den * den * den)  # <= 0
            rhs = (tau[i] - d * rate - r * f / s2) / jw
            drhs = (-d + r * r * dfdu / 2.0) / jw  # d rhs / d rate (u falls with the rate)
            if locked[i] > 0.5:
                q[4 + i] = 0.0
            else:
                q[4 + i] = rate + h * rhs / (1.0 - h * drhs)
                q[i] += h * q[4 + i]
            force[i] = f
            fx += f / s2
            fy += sigma[i] * f / s2
            mz += (xy[i, 0] * sigma[i] - xy[i, 1]) * f / s2
        ax = fx / m
        ay = fy / m
        accel[0] = ax
        accel[1] = ay
        twist[0] = vx + h * (ax + w * vy)
        twist[1] = vy + h * (ay - w * vx)
        twist[2] = w + h * mz / jz
        advance(st.pose, 0, h * twist[0], h * twist[1], h * twist[2])
    measured_slip(j, twist, r, q, 4, st.slip)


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
    body frame) and ``wheel_slip`` (each wheel's measured slip).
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
        traction_step(self._plant, _checks.array("torques", torques, (4,)), self._locked)
        self._ticks += 1
