"""The true vehicle: wheel dynamics (eq. 21) plus kinematic slip and SE(2) pose integration.

The controller sees the plant only through :class:`Plant`: ``step(torques, dt)``, the wheel
angles and rates its drives measure, and (for scoring and for the vision sensor) the true
pose. A higher-fidelity plant (force-based roller traction with emergent slip) implements the
same protocol.

Kinematic slip (the paper's plant): the wheels obey eq. 21 exactly; the contact speed of
wheel i is (1 - s_i)·R_w·theta_dot_i, so the true body displacement over one step is
J^+·R_w·diag(1 - s)·Δtheta, integrated by the SE(2) exponential map (exact for a twist held
constant over the step).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from . import _checks
from ._jit import njit, overload
from .dynamics import discretize
from .errors import MecanumError
from .kinematics import advance, body_increment, jacobian_pinv, wheel_positions
from .layout import new_record, record_dtype
from .params import VehicleParams
from .slip import SlipProfile, floor_slip
from .traction import TractionPlant, TractionPlantRecord, traction_record, traction_step

__all__ = [
    "ExternalPlantRecord",
    "KinematicPlantRecord",
    "KinematicSlipPlant",
    "Plant",
    "TractionPlant",
    "TractionPlantRecord",
    "make_plant",
    "plant_record",
    "plant_slip",
    "plant_step",
]


class Plant(Protocol):
    """What a controller may use of a vehicle."""

    @property
    def time(self) -> float: ...
    @property
    def wheel_angles(self) -> np.ndarray: ...
    @property
    def wheel_rates(self) -> np.ndarray: ...
    @property
    def pose(self) -> np.ndarray: ...
    def step(self, torques: object, dt: float) -> None: ...


@njit
def _row(ad, bd, q, tau, r):
    acc = 0.0
    for c in range(8):
        acc += ad[r, c] * q[c]
    for c in range(4):
        acc += bd[r, c] * tau[c]
    return acc


PLANT_CONFIG_DTYPE = record_dtype(
    [
        ("ad", np.float64, (8, 8)),  # ZOH wheel dynamics for the period
        ("bd", np.float64, (8, 4)),
        ("jp_r", np.float64, (3, 4)),  # R_w·J^+
        ("wheel_xy", np.float64, (4, 2)),  # body-frame contact positions, m
        ("body_scale", np.float64, (3,)),  # (1, 1 - lateral, 1 - yaw) of the floor
    ]
)
"""Constant numbers of the kinematic-slip plant."""

PLANT_STATE_DTYPE = record_dtype(
    [
        ("q", np.float64, (8,)),  # [theta (rad); theta_dot (rad/s)]
        ("pose", np.float64, (3,)),  # world (x m, y m, theta rad continuous)
        ("slip", np.float64, (4,)),  # slip rates over the coming step (set by the caller)
        ("next_q", np.float64, (8,)),  # scratch: q after the step
        ("dtheta", np.float64, (4,)),  # scratch: wheel increments of the step, rad
        ("contact", np.float64, (4,)),  # scratch: 1 - slip
    ]
)
"""State of the kinematic-slip plant."""


class KinematicPlantRecord(NamedTuple):
    """The kinematic-slip plant as the compiled core takes it: ``cfg`` and ``state`` records
    (:data:`PLANT_CONFIG_DTYPE`, :data:`PLANT_STATE_DTYPE`)."""

    cfg: np.ndarray
    state: np.ndarray


@njit
def kinematic_step(plant, tau):
    """Advance the kinematic-slip plant one servo period in place.

    x[k+1] = A_d·x[k] + B_d·tau[k] (x = [theta; theta_dot], tau (4,) N·m held over the
    period); the true pose advances by the wheel increments scaled by the contact-speed
    ratios 1 - slip (``plant.state[0].slip``, the slip over the period), the body
    displacement scaled by the floor's ``body_scale`` (1, 1 - lateral, 1 - yaw).
    """
    cfg = plant.cfg[0]
    st = plant.state[0]
    ad, bd, q, nq = cfg.ad, cfg.bd, st.q, st.next_q
    for r in range(8):
        nq[r] = _row(ad, bd, q, tau, r)
    for c in range(4):
        st.dtheta[c] = nq[c] - q[c]
        st.contact[c] = 1.0 - st.slip[c]
    dx, dy, dth = body_increment(cfg.jp_r, st.contact, 0, st.dtheta)
    bs = cfg.body_scale
    advance(st.pose, 0, bs[0] * dx, bs[1] * dy, bs[2] * dth)
    for r in range(8):
        q[r] = nq[r]


def kinematic_plant(
    ad: np.ndarray,
    bd: np.ndarray,
    jp_r: np.ndarray,
    initial_pose: object = (0.0, 0.0, 0.0),
    wheel_xy: object = np.zeros((4, 2)),
    body_scale: object = (1.0, 1.0, 1.0),
) -> KinematicPlantRecord:
    """The plant record at rest (wheel angles and rates zero) at ``initial_pose`` with the
    given ZOH matrices ad (8, 8), bd (8, 4), jp_r (3, 4) = R_w·J^+, the wheels' body-frame
    contact positions (4, 2) m and the floor's body scale (1, 1 - lateral, 1 - yaw)."""
    cfg = new_record(PLANT_CONFIG_DTYPE)
    cfg[0]["ad"] = ad
    cfg[0]["bd"] = bd
    cfg[0]["jp_r"] = jp_r
    cfg[0]["wheel_xy"] = _checks.array("wheel_xy", wheel_xy, (4, 2))
    cfg[0]["body_scale"] = _checks.array("body_scale", body_scale, (3,))
    st = new_record(PLANT_STATE_DTYPE)
    st[0]["pose"] = _checks.array("initial_pose", initial_pose, (3,))
    return KinematicPlantRecord(cfg, st)


def plant_record(
    params: VehicleParams,
    period_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    slip: SlipProfile | None = None,
) -> KinematicPlantRecord:
    """The plant of ``params`` at rest at ``initial_pose``, stepping by ``period_s`` s, on
    the floor of ``slip`` (its body-frame scale; None: none): what :func:`plant_step`
    takes."""
    model = discretize(params, _checks.positive("period_s", period_s))
    return kinematic_plant(
        model.A,
        model.B,
        params.wheel_radius * jacobian_pinv(params),
        initial_pose,
        wheel_positions(params),
        (1.0, 1.0, 1.0) if slip is None else slip.body_scale,
    )


class KinematicSlipPlant:
    """The paper's plant: rigid wheel dynamics, slip between wheel and floor only.

    ``period_s`` is the only step the plant takes (its ZOH matrices are built for it);
    stepping with another dt is an error, not a silent resample.
    """

    def __init__(
        self,
        params: VehicleParams,
        slip: SlipProfile,
        period_s: float,
        initial_pose: object = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params
        self.slip_profile = slip
        self.period_s = _checks.positive("period_s", period_s)
        self._slip_table = slip.table
        self._plant = plant_record(params, self.period_s, initial_pose, slip)
        st = self._plant.state[0]
        self._q = st["q"]
        self._pose = st["pose"]
        self._slip = st["slip"]
        self._ticks = 0

    @property
    def time(self) -> float:
        """Simulated time, s (integer ticks times the period)."""
        return self._ticks * self.period_s

    @property
    def wheel_angles(self) -> np.ndarray:
        """theta (4,), rad: what the encoders see (slip does not reach them)."""
        return self._q[:4].copy()

    @property
    def wheel_rates(self) -> np.ndarray:
        """theta_dot (4,), rad/s: what the drives' speed sensing sees."""
        return self._q[4:].copy()

    @property
    def pose(self) -> np.ndarray:
        """True world pose (x m, y m, theta rad continuous)."""
        return self._pose.copy()

    @property
    def slip(self) -> np.ndarray:
        """Slip rates applied during the last step."""
        return self._slip.copy()

    def step(self, torques: object, dt: float) -> None:
        """Hold ``torques`` (4,) N·m for ``dt`` s (must equal the plant's period)."""
        dt = _checks.positive("dt", dt)
        if abs(dt - self.period_s) > 1e-12 * self.period_s:
            raise MecanumError(f"dt: expected the plant period {self.period_s} s, got {dt} s")
        tau = _checks.array("torques", torques, (4,))
        cfg = self._plant.cfg[0]
        floor_slip(self._slip_table, self.time, self._pose, cfg["wheel_xy"], self._q, 4, self._slip)
        kinematic_step(self._plant, tau)
        self._ticks += 1


# --------------------------------------------------------------------------- plant families

EXTERNAL_STATE_DTYPE = record_dtype(
    [
        ("q", np.float64, (8,)),  # [theta (rad); theta_dot (rad/s)]
        ("pose", np.float64, (3,)),  # world (x m, y m, theta rad continuous)
        ("slip", np.float64, (4,)),  # measured slip
    ]
)
"""What the compiled loop reads of a plant stepped in Python (MuJoCo)."""


class ExternalPlantRecord(NamedTuple):
    """A plant stepped outside the compiled loop: the loop reads ``state`` (copied from the
    plant after every step); its compiled step does nothing."""

    state: np.ndarray


PlantRecord = KinematicPlantRecord | TractionPlantRecord | ExternalPlantRecord


def plant_step(plant, tau, locked):
    """Advance any plant record one servo period with torques ``tau`` (4,) N·m; ``locked``
    (4,) 1.0 for a braked wheel (the traction plant; the kinematic plant cannot express one,
    which the scenario refuses). Compiled: resolved by the record's type, like the estimator
    families."""
    if isinstance(plant, TractionPlantRecord):
        traction_step(plant, tau, locked)
    elif isinstance(plant, KinematicPlantRecord):
        kinematic_step(plant, tau)


def plant_slip(plant, table, t, out):
    """The slip of the step starting at t (s) into ``out`` (4,): the floor's (profile,
    reverse, patches) on the kinematic plant; the traction plant's measured slip of the last
    step (its slip comes from friction, not from the table)."""
    if isinstance(plant, KinematicPlantRecord):
        _floor_slip(plant, table, t, out)
    else:
        _measured_slip(plant, out)


@overload(plant_step)
def _ov_plant_step(plant, tau, locked):
    cls = getattr(plant, "instance_class", None)
    if cls is TractionPlantRecord:
        return lambda plant, tau, locked: traction_step(plant, tau, locked)
    if cls is KinematicPlantRecord:
        return lambda plant, tau, locked: kinematic_step(plant, tau)
    if cls is ExternalPlantRecord:
        return lambda plant, tau, locked: None
    return None


@njit
def _measured_slip(plant, out):
    st = plant.state[0]
    for i in range(4):
        out[i] = st.slip[i]


@njit
def _floor_slip(plant, table, t, out):
    st = plant.state[0]
    floor_slip(table, t, st.pose, plant.cfg[0].wheel_xy, st.q, 4, out)


@overload(plant_slip)
def _ov_plant_slip(plant, table, t, out):
    cls = getattr(plant, "instance_class", None)
    if cls is TractionPlantRecord or cls is ExternalPlantRecord:
        return lambda plant, table, t, out: _measured_slip(plant, out)
    if cls is KinematicPlantRecord:
        return lambda plant, table, t, out: _floor_slip(plant, table, t, out)
    return None


def make_plant(kind: str, vehicle: VehicleParams, period_s: float, slip=None, **options):
    """(plant record, Python-level plant or None) of ``kind``: ``kinematic``, ``traction``
    (options ``friction``, ``cog_height``, ``creep_speed``) or ``mujoco`` (``friction``;
    stepped in Python, its state mirrored into an :class:`ExternalPlantRecord`)."""
    if kind == "traction":
        return traction_record(vehicle, period_s, **options), None
    if kind == "mujoco":
        from .mujoco_plant import MujocoPlant

        plant = MujocoPlant(vehicle, options["friction"], period_s)
        rec = ExternalPlantRecord(new_record(EXTERNAL_STATE_DTYPE))
        mirror_plant(plant, rec)
        return rec, plant
    return plant_record(vehicle, period_s, slip=slip), None


def mirror_plant(plant, rec: ExternalPlantRecord) -> None:
    """Copy a Python-level plant's wheel state, pose and slip into its record (the plant's
    own ``mirror(q, pose, slip)`` when it has one: the fast path)."""
    st = rec.state[0]
    if hasattr(plant, "mirror"):
        plant.mirror(st["q"], st["pose"], st["slip"])
        return
    st["q"][:4] = plant.wheel_angles
    st["q"][4:] = plant.wheel_rates
    st["pose"] = plant.pose
    st["slip"] = plant.wheel_slip


def __getattr__(name: str):
    if name == "MujocoPlant":  # the optional extra is imported only when asked for
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    raise AttributeError(name)
