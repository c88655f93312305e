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
from ._jit import njit
from .dynamics import discretize
from .errors import MecanumError
from .geometry import se2_exp
from .kinematics import jacobian_pinv
from .params import VehicleParams
from .slip import SlipProfile, slip_at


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


@njit
def plant_step(ad, bd, jp_r, q, pose, tau, slip):
    """Advance the kinematic-slip plant one servo period in place.

    ad (8, 8), bd (8, 4): ZOH wheel dynamics for the period; jp_r (3, 4) = R_w·J^+;
    q (8,) = [theta (rad); theta_dot (rad/s)]; pose (3,) world (x m, y m, theta rad);
    tau (4,) N·m held over the period; slip (4,) slip rates over the period.
    """
    n0 = _row(ad, bd, q, tau, 0)
    n1 = _row(ad, bd, q, tau, 1)
    n2 = _row(ad, bd, q, tau, 2)
    n3 = _row(ad, bd, q, tau, 3)
    n4 = _row(ad, bd, q, tau, 4)
    n5 = _row(ad, bd, q, tau, 5)
    n6 = _row(ad, bd, q, tau, 6)
    n7 = _row(ad, bd, q, tau, 7)
    d0 = (1.0 - slip[0]) * (n0 - q[0])
    d1 = (1.0 - slip[1]) * (n1 - q[1])
    d2 = (1.0 - slip[2]) * (n2 - q[2])
    d3 = (1.0 - slip[3]) * (n3 - q[3])
    dx = jp_r[0, 0] * d0 + jp_r[0, 1] * d1 + jp_r[0, 2] * d2 + jp_r[0, 3] * d3
    dy = jp_r[1, 0] * d0 + jp_r[1, 1] * d1 + jp_r[1, 2] * d2 + jp_r[1, 3] * d3
    dth = jp_r[2, 0] * d0 + jp_r[2, 1] * d1 + jp_r[2, 2] * d2 + jp_r[2, 3] * d3
    pose[0], pose[1], pose[2] = se2_exp(pose[0], pose[1], pose[2], dx, dy, dth)
    q[0], q[1], q[2], q[3] = n0, n1, n2, n3
    q[4], q[5], q[6], q[7] = n4, n5, n6, n7


class PlantArrays(NamedTuple):
    """The kinematic-slip plant as arrays: ZOH matrices, R_w·J^+, state q, true pose."""

    ad: np.ndarray
    bd: np.ndarray
    jp_r: np.ndarray
    q: np.ndarray
    pose: np.ndarray


def plant_arrays(
    params: VehicleParams, period_s: float, initial_pose: object = (0.0, 0.0, 0.0)
) -> PlantArrays:
    """The plant at rest (wheel angles and rates zero) at ``initial_pose``, stepping by
    ``period_s`` s: what :func:`plant_step` takes."""
    model = discretize(params, _checks.positive("period_s", period_s))
    return PlantArrays(
        np.ascontiguousarray(model.A),
        np.ascontiguousarray(model.B),
        params.wheel_radius * jacobian_pinv(params),
        np.zeros(8),
        _checks.array("initial_pose", initial_pose, (3,)).copy(),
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
        self._arrays = plant_arrays(params, self.period_s, initial_pose)
        self._q = self._arrays.q
        self._pose = self._arrays.pose
        self._slip = np.zeros(4)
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
        p = self.slip_profile
        slip_at(p.times, p.values, p.amplitude, p.period, p.phase, self.time, self._slip)
        a = self._arrays
        plant_step(a.ad, a.bd, a.jp_r, a.q, a.pose, tau, self._slip)
        self._ticks += 1
