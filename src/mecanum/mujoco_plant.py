"""The MuJoCo plant: an explicit-roller Mecanum vehicle in the MuJoCo physics engine.

``pip install 'mecanum[mujoco]'``. The model is generated from the vehicle parameters
(:func:`mjcf`): the chassis on a free joint at axle height; four wheels on hinges about their
axles (damping D_theta, torque motors limited to ±tau_max); on each wheel ``n_rollers``
capsule rollers on free hinges about their own axes, set at 45° so that the bottom roller's
axis is (1, σ_i)/√2 in the body frame (the traction plant's contact geometry, see
:mod:`mecanum.traction`); the floor a plane with Coulomb friction mu. Only rollers touch the
floor (contype/conaffinity); MuJoCo's soft contacts and pyramidal friction cone decide the
rest. The wheel hub's inertia is J_w minus the rollers' share, so the wheel turns with J_w.

One MuJoCo step per servo period by default (``implicitfast`` integrator); before time 0 the
vehicle settles on its rollers for 0.2 s with zero torque (the wheel angles are then reported
from zero). See docs/plants.md for what was measured against the friction limits.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from . import _checks
from .errors import MecanumError, MecanumWarning
from .kinematics import jacobian, wheel_positions
from .params import VehicleParams
from .traction import GRAVITY, ROLLER_SIGN, measured_slip

SETTLE_S = 0.2
"""Time the model settles on its rollers before time 0, s."""

START_TORQUE_FACTOR = 0.75
"""The torque a wheel needs to roll from one capsule roller onto the next, over its load
N·r_c·sin(pi/n) (r_c the rollers' centre radius, n the rollers): the rim is a polygon, and
the load on the roller ahead acts at up to r_c·sin(pi/n) from the axle. Measured: a 2 t
vehicle (4.9 kN per wheel, default wheel: N·r_c·sin(pi/12) = 76 N·m) stays put with
55 N·m and drives with 60 N·m: 0.75 of it."""


def start_torque(vehicle: VehicleParams, n_rollers: int = 12) -> float:
    """About the torque, N·m, one MuJoCo wheel needs to start rolling under a quarter of the
    vehicle's weight (:data:`START_TORQUE_FACTOR`)."""
    rc = 0.6 * vehicle.wheel_radius  # the rollers' centres (mjcf: r - 0.4 r)
    load = vehicle.mass * GRAVITY / 4.0
    return START_TORQUE_FACTOR * load * rc * math.sin(math.pi / n_rollers)


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MecanumError(
            "plant.kind: 'mujoco' needs the MuJoCo physics engine: pip install 'mecanum[mujoco]'"
        ) from exc
    return mujoco


def mjcf(
    vehicle: VehicleParams,
    friction: float = 1.0,
    timestep_s: float = 1e-3,
    n_rollers: int = 12,
    roller_mass: float = 0.02,
    hub_mass: float = 1.0,
) -> str:
    """The MJCF (MuJoCo XML) of ``vehicle`` on a floor of Coulomb friction ``friction``."""
    mu = _checks.positive("plant.friction", friction)
    dt = _checks.positive("timestep_s", timestep_s)
    if isinstance(n_rollers, bool) or not isinstance(n_rollers, int) or n_rollers < 6:
        raise MecanumError(f"n_rollers: expected an integer >= 6, got {n_rollers!r}")
    r = vehicle.wheel_radius
    rr = 0.4 * r  # roller radius
    rc = r - rr  # roller centres' distance from the axle
    half = 1.15 * math.pi * rc / n_rollers * math.sqrt(2.0)  # neighbours overlap
    m_wheel = hub_mass + n_rollers * roller_mass
    m_chassis = vehicle.mass - 4.0 * m_wheel
    L, l = vehicle.half_wheelbase, vehicle.half_track
    iz = vehicle.yaw_inertia - 4.0 * m_wheel * (L * L + l * l)
    j_hub = vehicle.wheel_inertia - n_rollers * roller_mass * rc * rc
    if m_chassis <= 0.0 or iz <= 0.0 or j_hub <= 0.0:
        raise MecanumError(
            "vehicle: too light for the MuJoCo wheels (hub 1 kg, rollers 0.02 kg each): "
            f"chassis mass {m_chassis:.3g} kg, yaw inertia {iz:.3g}, hub inertia {j_hub:.3g}"
        )
    fr = f"{mu} 0.005 0.0001"
    wheels = []
    for i, (x, y) in enumerate(wheel_positions(vehicle)):
        s = ROLLER_SIGN[i]
        rollers = []
        for k in range(n_rollers):
            phi = 2.0 * math.pi * k / n_rollers
            cx, cz = rc * math.cos(phi), rc * math.sin(phi)
            ax = np.array([-math.sin(phi), s, math.cos(phi)]) / math.sqrt(2.0)
            a, b = -half * ax, half * ax
            rollers.append(
                f'<body pos="{cx:.9g} 0 {cz:.9g}">'
                f'<joint name="roller{i}_{k}" type="hinge" axis="{ax[0]:.9g} {ax[1]:.9g} '
                f'{ax[2]:.9g}" damping="1e-5"/>'
                f'<geom type="capsule" fromto="{a[0]:.9g} {a[1]:.9g} {a[2]:.9g} {b[0]:.9g} '
                f'{b[1]:.9g} {b[2]:.9g}" size="{rr:.9g}" mass="{roller_mass}" contype="1" '
                f'conaffinity="0" condim="3" friction="{fr}"/></body>'
            )
        wheels.append(
            f'<body name="wheel{i}" pos="{x:.9g} {y:.9g} 0">'
            f'<joint name="wheel{i}" type="hinge" axis="0 1 0" '
            f'damping="{vehicle.viscous_friction:.9g}"/>'
            f'<inertial pos="0 0 0" mass="{hub_mass}" '
            f'diaginertia="{j_hub / 2:.9g} {j_hub:.9g} {j_hub / 2:.9g}"/>'
            + "".join(rollers)
            + "</body>"
        )
    tau = vehicle.torque_limit
    motors = "".join(
        f'<motor joint="wheel{i}" ctrllimited="true" ctrlrange="{-tau:.9g} {tau:.9g}"/>'
        for i in range(4)
    )
    return (
        '<mujoco model="mecanum">'
        f'<option timestep="{dt:.9g}" integrator="implicitfast" gravity="0 0 {-GRAVITY}"/>'
        "<worldbody>"
        f'<geom type="plane" size="1000 1000 0.1" contype="0" conaffinity="1" friction="{fr}"/>'
        f'<body name="chassis" pos="0 0 {r:.9g}"><freejoint name="chassis"/>'
        f'<inertial pos="0 0 0" mass="{m_chassis:.9g}" '
        f'diaginertia="{iz / 2:.9g} {iz / 2:.9g} {iz:.9g}"/>'
        + "".join(wheels)
        + "</body></worldbody>"
        f"<actuator>{motors}</actuator></mujoco>"
    )


class MujocoPlant:
    """The MuJoCo plant behind the :class:`~mecanum.plant.Plant` protocol, plus
    ``body_velocity`` (v_x, v_y, omega, body frame), ``wheel_slip`` (measured, as the
    traction plant's) and ``lock(wheel)`` (a braked wheel)."""

    def __init__(
        self,
        vehicle: VehicleParams,
        friction: float = 1.0,
        period_s: float = 1e-3,
        initial_pose: object = (0.0, 0.0, 0.0),
        substeps: int = 1,
        n_rollers: int = 12,
    ) -> None:
        mj = _mujoco()
        self._mj = mj
        self.vehicle = vehicle
        need = start_torque(vehicle, n_rollers) if isinstance(n_rollers, int) else 0.0
        if vehicle.torque_limit < 1.25 * need:
            warnings.warn(
                MecanumWarning(
                    f"vehicle.torque_limit: {vehicle.torque_limit:g} N·m is within 25 % of "
                    f"the ~{need:.3g} N·m a MuJoCo wheel needs to roll over its capsule "
                    f"rollers under {vehicle.mass * GRAVITY / 4.0:.4g} N (a polygonal rim): "
                    "the vehicle may not start; real wheels' barrel rollers do not cog"
                ),
                stacklevel=2,
            )
        self.period_s = _checks.positive("period_s", period_s)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise MecanumError(f"substeps: expected an integer >= 1, got {substeps!r}")
        self._n_sub = substeps
        self.model = mj.MjModel.from_xml_string(
            mjcf(vehicle, friction, self.period_s / substeps, n_rollers)
        )
        self.data = mj.MjData(self.model)
        pose0 = _checks.array("initial_pose", initial_pose, (3,))
        d = self.data
        d.qpos[0], d.qpos[1] = pose0[0], pose0[1]
        d.qpos[3:7] = (math.cos(pose0[2] / 2), 0.0, 0.0, math.sin(pose0[2] / 2))
        jid = [mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_JOINT, f"wheel{i}") for i in range(4)]
        self._qadr = np.array([self.model.jnt_qposadr[j] for j in jid])
        self._vadr = np.array([self.model.jnt_dofadr[j] for j in jid])
        for _ in range(round(SETTLE_S / self.model.opt.timestep)):
            mj.mj_step(self.model, d)
        d.qvel[:] = 0.0
        self._angle0 = d.qpos[self._qadr].copy()
        self._yaw = float(pose0[2])
        self._locked = np.zeros(4, dtype=bool)
        self._j = jacobian(vehicle)
        self._ticks = 0

    def _heading(self) -> float:
        w, x, y, z = self.data.qpos[3:7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self._yaw += (yaw - self._yaw + math.pi) % (2.0 * math.pi) - math.pi
        return self._yaw

    @property
    def time(self) -> float:
        """Simulated time, s (from the end of the settling)."""
        return self._ticks * self.period_s

    @property
    def wheel_angles(self) -> np.ndarray:
        """theta (4,), rad, from zero after the settling."""
        return self.data.qpos[self._qadr] - self._angle0

    @property
    def wheel_rates(self) -> np.ndarray:
        """theta_dot (4,), rad/s."""
        return self.data.qvel[self._vadr].copy()

    @property
    def pose(self) -> np.ndarray:
        """True world pose (x m, y m, theta rad continuous) of the chassis."""
        return np.array([self.data.qpos[0], self.data.qpos[1], self._heading()])

    def _twist(self, heading: float) -> np.ndarray:
        """Chassis twist (v_x, v_y, omega), body frame, at the given heading."""
        c, s = math.cos(heading), math.sin(heading)
        vx, vy = self.data.qvel[0], self.data.qvel[1]
        return np.array([c * vx + s * vy, -s * vx + c * vy, self.data.qvel[5]])

    @property
    def body_velocity(self) -> np.ndarray:
        """Chassis twist (v_x m/s, v_y m/s, omega rad/s), body frame."""
        return self._twist(self._heading())

    @property
    def wheel_slip(self) -> np.ndarray:
        """Measured slip of each wheel (:func:`mecanum.traction.measured_slip`)."""
        out = np.zeros(4)
        measured_slip(
            self._j, self.body_velocity, self.vehicle.wheel_radius, self.wheel_rates, 0, out
        )
        return out

    @property
    def slip(self) -> np.ndarray:
        """The same as :attr:`wheel_slip`."""
        return self.wheel_slip

    def lock(self, wheel: int, locked: bool = True) -> None:
        """Brake wheel ``wheel`` (1-4) from the next step on (``locked=False`` releases it)."""
        if isinstance(wheel, bool) or wheel not in (1, 2, 3, 4):
            raise MecanumError(f"wheel: expected 1-4, got {wheel!r}")
        self._locked[wheel - 1] = locked

    def apply(self, torques: np.ndarray, locked: np.ndarray | None = None) -> None:
        """One period with torques (4,) N·m and the braked wheels ``locked`` (4,) (for the
        simulator's loop; :meth:`step` checks its arguments)."""
        mj, m, d = self._mj, self.model, self.data
        lock = self._locked if locked is None else (np.asarray(locked) > 0.5) | self._locked
        if lock.any():
            d.ctrl[:] = np.where(lock, 0.0, torques)
            for _ in range(self._n_sub):
                d.qvel[self._vadr[lock]] = 0.0
                mj.mj_step(m, d)
                d.qvel[self._vadr[lock]] = 0.0
        else:
            d.ctrl[:] = torques
            for _ in range(self._n_sub):
                mj.mj_step(m, d)
        self._ticks += 1

    def mirror(self, q: np.ndarray, pose: np.ndarray, slip: np.ndarray) -> None:
        """Write [angles; rates], the pose and the measured slip into the given arrays (the
        simulator's record), without the properties' copies."""
        d = self.data
        q[:4] = d.qpos[self._qadr] - self._angle0
        q[4:] = d.qvel[self._vadr]
        th = self._heading()
        pose[0], pose[1], pose[2] = d.qpos[0], d.qpos[1], th
        measured_slip(self._j, self._twist(th), self.vehicle.wheel_radius, q, 4, slip)

    def step(self, torques: object, dt: float) -> None:
        """Hold ``torques`` (4,) N·m for ``dt`` s (must equal the plant's period)."""
        dt = _checks.positive("dt", dt)
        if abs(dt - self.period_s) > 1e-12 * self.period_s:
            raise MecanumError(f"dt: expected the plant period {self.period_s} s, got {dt} s")
        self.apply(_checks.array("torques", torques, (4,)))
