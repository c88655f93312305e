"""The whole on-vehicle controller as one compiled tick: estimator, position loop, servo.

:func:`controller_tick` is what runs at every servo sample (T_s) on the vehicle and inside the
simulator: what is simulated is what runs. :class:`Controller` is the deployable object: wheel
angles, wheel rates and an optional fix in, torques out, all state kept inside.

Schedule within tick i (t = i·T_s), all on integer tick counts:

1. encoder sample (every ``n_enc`` ticks, i > 0): odometry and rectification;
2. a fix that has arrived this tick (``has_fix``): rectification;
3. estimate p_hat (the oracle: the true pose handed in);
4. position loop (every ``n_pos`` ticks): wheel-rate references;
5. velocity servo: torques, held over [t, t + T_s).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _checks
from .._jit import njit
from ..errors import MecanumError
from ..estimation import registry
from ..estimation.family import (
    BLOB_PREFIX,
    EstimatorRecord,
    estimator_encoder,
    estimator_estimate,
    estimator_fix,
    estimator_from_blob,
    estimator_kappa,
    make_estimator,
)
from ..estimation.ring import Ring
from ..kinematics import jacobian_pinv
from ..layout import FIX_SIZE, Fix, new_record, record_dict, record_dtype
from ..params import (
    KalmanParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
)
from .position import position_record, position_step
from .servo import ServoGains, design, servo_record, servo_step

SCHEDULE_DTYPE = record_dtype(
    [
        ("servo_period", np.float64),  # T_s, s
        ("n_pos", np.int64),  # servo ticks per position-loop sample
        ("n_enc", np.int64),  # servo ticks per encoder sample
        ("jp_r", np.float64, (3, 4)),  # R_w·J^+ (odometry)
    ]
)
"""When each block of the controller runs, and the odometry's matrix."""

CONTROLLER_STATE_DTYPE = record_dtype(
    [
        ("z", np.float64, (4,)),  # servo integrators, rad/s summed per tick
        ("wheel_ref", np.float64, (4,)),  # rad/s, held between position samples
        ("est", np.float64, (3,)),  # current estimate, world (m, m, rad)
        ("tau", np.float64, (4,)),  # last torques, N·m
    ]
)
"""State of the controller besides its estimator's."""


class ControllerRecord(NamedTuple):
    """The whole on-vehicle controller as the compiled tick takes it: the ``schedule``,
    ``position`` and ``servo`` records (constant), its ``state`` and its ``estimator`` (a
    family record; see :mod:`mecanum.estimation.family`)."""

    schedule: np.ndarray
    position: np.ndarray
    servo: np.ndarray
    state: np.ndarray
    estimator: EstimatorRecord


def make_controller(
    vehicle: VehicleParams,
    timing: TimingParams,
    servo: ServoParams,
    position: PositionParams,
    estimator: EstimatorRecord,
) -> tuple[ControllerRecord, ServoGains]:
    """The controller record (at rest, no reference yet) around an estimator record, and the
    servo design it uses."""
    gains = design(vehicle, servo, timing.servo_period)
    sched = new_record(SCHEDULE_DTYPE)
    s = sched[0]
    s["servo_period"] = float(timing.servo_period)
    s["n_pos"] = timing.position_ticks
    s["n_enc"] = timing.encoder_ticks
    s["jp_r"] = vehicle.wheel_radius * jacobian_pinv(vehicle)
    rec = ControllerRecord(
        schedule=sched,
        position=position_record(vehicle, position),
        servo=servo_record(gains, vehicle.torque_limit, servo.anti_windup),
        state=new_record(CONTROLLER_STATE_DTYPE),
        estimator=estimator,
    )
    return rec, gains


@njit
def controller_tick(ctl, tick, theta_meas, rate_meas, fix, r, r_dot, given):
    """One servo tick of the controller (see the module docstring for the schedule).

    ``ctl`` a :class:`ControllerRecord`; theta_meas (4,) rad: encoder reading (read on
    encoder ticks); rate_meas (4,) rad/s: the drives' wheel rates; fix: the fix record
    (:class:`~mecanum.layout.Fix`); r, r_dot (3,): reference pose and rate (world, read on
    position ticks); given (3,): the pose handed in (GIVEN estimators). Torques land in
    ``ctl.state[0].tau``.
    """
    sched = ctl.schedule[0]
    cs = ctl.state[0]
    est = ctl.estimator
    if tick > 0 and tick % sched.n_enc == 0:
        estimator_encoder(est, sched.jp_r, tick * sched.servo_period, theta_meas)
    if fix[Fix.ARRIVED] > 0.5:
        estimator_fix(est, sched.jp_r, fix)
    estimator_estimate(est, given, cs.est)
    if tick % sched.n_pos == 0:
        kappa, k0 = estimator_kappa(est)
        position_step(ctl.position, kappa, k0, r, r_dot, cs.est, cs.wheel_ref)
    servo_step(ctl.servo, rate_meas, cs.wheel_ref, cs.z, cs.tau)


def pack(rec: ControllerRecord) -> tuple[np.ndarray, ControllerRecord]:
    """The whole controller in one packed record, for the deployable tick.

    Returns ``(blob, views)``: ``blob`` is a structured array of shape (1,) holding every
    block of ``rec`` (a copy of its values: the schedule, position, servo and state records,
    the estimator's parts under its family's prefix, its history ring), the fix record
    ``fix``, the handed-in pose ``given`` and the tick counter ``tick``; ``views`` is a
    :class:`ControllerRecord` whose arrays are views into ``blob``. Handing one array to the
    compiled tick instead of a tree of ~12 costs a fraction of a microsecond instead of
    several (numba unboxes every array argument on every call)."""
    est = rec.estimator
    prefix = BLOB_PREFIX[type(est)]
    parts = [(name, getattr(rec, name)) for name in ("schedule", "position", "servo", "state")]
    for name, value in zip(type(est)._fields, est, strict=True):
        if isinstance(value, Ring):
            parts += [(f"{prefix}_ring_{f}", v) for f, v in zip(Ring._fields, value, strict=True)]
        else:
            parts.append((f"{prefix}_{name}", value))
    fields: list = [
        (name, arr.dtype) if arr.dtype.names else (name, arr.dtype, arr.shape)
        for name, arr in parts
    ]
    fields += [("fix", np.float64, (FIX_SIZE,)), ("given", np.float64, (3,)), ("tick", np.int64)]
    blob = new_record(record_dtype(fields))
    for name, arr in parts:
        blob[name][0] = arr[0] if arr.dtype.names else arr
    views = ControllerRecord(
        blob["schedule"], blob["position"], blob["servo"], blob["state"], estimator_from_blob(blob)
    )
    return blob, views


@njit
def controller_tick_packed(blob, theta_meas, rate_meas, r, r_dot):
    """:func:`controller_tick` on a packed controller (see :func:`pack`): the tick number,
    the fix record and the given pose are read from ``blob``; afterwards the fix is marked
    consumed and the tick counter advanced."""
    b = blob[0]
    ctl = ControllerRecord(
        blob.schedule, blob.position, blob.servo, blob.state, estimator_from_blob(blob)
    )
    controller_tick(ctl, b.tick, theta_meas, rate_meas, b.fix, r, r_dot, b.given)
    b.fix[Fix.ARRIVED] = 0.0
    b.tick += 1


class Controller:
    """Deployable controller: call :meth:`tick` once per servo period.

    ``tick(wheel_angles, wheel_rates, r, r_dot, fix=None, pose=None)`` with angles (4,) rad
    from the encoders, rates (4,) rad/s from the drives, the reference pose and rate (world),
    an optional fix ``(capture_time_s, (x, y, theta))`` and, for estimators that take the
    pose from outside (``oracle``), the pose (3,); returns the torques (4,) N·m. The capture
    time is on the controller's clock: tick n runs at n·T_s, the first at 0.
    ``estimator`` is any compiled estimator of the registry by its scenario name
    (``rectified`` takes ``rectification`` as written; ``odometry``, ``symptomatic``,
    ``both``, ... apply their presets; ``kalman`` the ``kalman`` tuning). The same compiled
    tick runs inside the simulator, on the same records.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        timing: TimingParams | None = None,
        servo: ServoParams | None = None,
        position: PositionParams | None = None,
        rectification: RectificationParams | None = None,
        estimator: str = registry.RECTIFIED,
        kalman: KalmanParams | None = None,
        history_s: float = 2.0,
        initial_pose: object = (0.0, 0.0, 0.0),
        initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        spec = registry.spec(estimator, "estimator")
        if not spec.compiled:
            raise MecanumError(
                f"estimator: {estimator!r} runs in Python, not in the compiled controller; "
                f"expected one of {', '.join(registry.names(compiled=True))}"
            )
        timing = timing or TimingParams()
        est = make_estimator(
            spec,
            vehicle,
            timing,
            rectification or RectificationParams(),
            kalman or KalmanParams(),
            history_s,
            initial_pose,
            initial_angles,
        )
        self.spec = spec
        rec, self.gains = make_controller(
            vehicle, timing, servo or ServoParams(), position or PositionParams(), est
        )
        self._blob, self.record = pack(rec)
        """The controller's records: views into the one packed record the tick takes."""
        self._period = float(timing.servo_period)
        self._takes_pose = spec.takes_pose
        state = self.record.state[0]
        self._tau = state["tau"]
        self._est = state["est"]
        self._fix = self._blob["fix"][0]
        self._given = self._blob["given"][0]
        self._given[:] = _checks.array("initial_pose", initial_pose, (3,))

    @property
    def time(self) -> float:
        """Controller time of the next tick, s."""
        return int(self._blob["tick"][0]) * self._period

    @property
    def estimate(self) -> np.ndarray:
        """Pose estimate used by the last tick (x m, y m, theta rad), world."""
        return self._est.copy()

    @property
    def kappa(self) -> np.ndarray:
        """Effective-radius factors (4,) in use."""
        arr, k0 = estimator_kappa(self.record.estimator)
        return np.array(arr[k0 : k0 + 4])

    @property
    def counters(self) -> dict[str, int]:
        """The estimator's decisions so far, by name (:data:`~mecanum.layout.COUNTERS_DTYPE`)."""
        return record_dict(self.record.estimator.counters)

    def tick(self, wheel_angles, wheel_rates, r, r_dot, fix=None, pose=None) -> np.ndarray:
        """Run one servo period; see the class docstring. Returns torques (4,) N·m."""
        theta = np.asarray(wheel_angles, dtype=np.float64)
        rate = np.asarray(wheel_rates, dtype=np.float64)
        r = np.asarray(r, dtype=np.float64)
        r_dot = np.asarray(r_dot, dtype=np.float64)
        if theta.shape != (4,) or rate.shape != (4,) or r.shape != (3,) or r_dot.shape != (3,):
            raise MecanumError(
                "tick: expected wheel_angles (4,), wheel_rates (4,), r (3,), r_dot (3,), got "
                f"{theta.shape}, {rate.shape}, {r.shape}, {r_dot.shape}"
            )
        rec = self._fix
        if fix is not None:
            tc = float(fix[0])
            fp = np.asarray(fix[1], dtype=np.float64)
            if fp.shape != (3,) or not (np.all(np.isfinite(fp)) and np.isfinite(tc)):
                raise MecanumError(f"fix: expected (finite time, finite pose (3,)), got {fix!r}")
            rec[Fix.ARRIVED], rec[Fix.T] = 1.0, tc
            rec[Fix.X : Fix.THETA + 1] = fp
        if pose is not None:
            given = np.asarray(pose, dtype=np.float64)
            if given.shape != (3,):
                raise MecanumError(f"pose: expected (3,), got {given.shape}")
            self._given[:] = given
        elif self._takes_pose:
            raise MecanumError(f"pose: the {self.spec.name!r} estimator needs the pose each tick")
        controller_tick_packed(self._blob, theta, rate, r, r_dot)
        return self._tau.copy()
