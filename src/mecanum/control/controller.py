"""The whole on-vehicle controller as one compiled tick: estimator, position loop, servo.

:func:`controller_tick` is what runs at every servo sample (T_s) on the vehicle and inside the
simulator: what is simulated is what runs. :class:`Controller` is the deployable object: wheel
angles, wheel rates and an optional fix in, torques out, all state kept inside.

Schedule within tick i (t = i·T_s), all on integer tick counts:

1. encoder sample (every ``n_enc`` ticks, i > 0): the step check
   (:func:`mecanum.sensors.check_step`: a reading that moved more than the wheel-speed
   limit allows since the last accepted one is held), then odometry and rectification;
2. a fix that has arrived this tick (``has_fix``): rectification;
3. estimate p_hat (the oracle: the true pose handed in);
4. position loop (every ``n_pos`` ticks): wheel-rate references;
5. velocity servo: torques, held over [t, t + T_s).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .. import _checks, calibration
from .._jit import njit
from ..calibration import Calibration
from ..errors import MecanumError
from ..estimation import registry
from ..estimation.family import (
    _TRUTH,
    BLOB_PREFIX,
    EstimatorRecord,
    estimator_encoder,
    estimator_estimate,
    estimator_fix,
    estimator_from_blob,
    estimator_kappa,
    estimator_truth,
    make_estimator,
)
from ..estimation.family import _kernels as _family_kernels
from ..estimation.ring import Ring
from ..faults import encoder_counts
from ..kinematics import jacobian_pinv
from ..layout import FIX_SIZE, Fix, new_record, put_fix, record_dict, record_dtype
from ..params import (
    EncoderParams,
    FaultParams,
    KalmanParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
)
from ..sensors import STEP_CHECK_DTYPE, STEP_MARGIN, check_step, configure_step_check, step_slack
from .cascade import position_gains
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
        ("theta", np.float64, (4,)),  # the encoder sample the estimator took, rad
        ("encoders", STEP_CHECK_DTYPE),  # the step check (mecanum.sensors.check_step)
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
    encoder_counts: tuple[int, ...] = (0, 0, 0, 0),
    encoder_noise: float = 0.0,
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
) -> tuple[ControllerRecord, ServoGains]:
    """The controller record (at rest, no reference yet) around an estimator record, and the
    servo design it uses. ``encoder_counts`` (counts/rev per wheel, 0 ideal) and
    ``encoder_noise`` (rad) set the step check's slack, ``initial_angles`` (4,) rad its
    reference (:func:`mecanum.sensors.check_step`: a step beyond
    :data:`~mecanum.sensors.STEP_MARGIN` x ``vehicle.wheel_speed_limit`` x the time since the
    last accepted sample, plus the slack, is held)."""
    gains = design(vehicle, servo, timing.servo_period)
    sched = new_record(SCHEDULE_DTYPE)
    s = sched[0]
    s["servo_period"] = float(timing.servo_period)
    s["n_pos"] = timing.position_ticks
    s["n_enc"] = timing.encoder_ticks
    s["jp_r"] = vehicle.wheel_radius * jacobian_pinv(vehicle)
    rec = ControllerRecord(
        schedule=sched,
        position=position_record(
            vehicle, position, position_gains(vehicle, timing, servo, position)
        ),
        servo=servo_record(gains, vehicle.torque_limit, servo.anti_windup),
        state=new_record(CONTROLLER_STATE_DTYPE),
        estimator=estimator,
    )
    configure_step_check(
        rec.state[0]["encoders"],
        STEP_MARGIN * vehicle.wheel_speed_limit,
        step_slack(encoder_counts, encoder_noise),
        ANGLE_BOUND,
        initial_angles,
    )
    return rec, gains


@njit
def controller_tick(ctl, tick, theta_meas, rate_meas, fix, r, r_dot, given):
    """One servo tick of the controller (see the module docstring for the schedule).

    ``ctl`` a :class:`ControllerRecord`; theta_meas (4,) rad: encoder reading (read on
    encoder ticks); rate_meas (4,) rad/s: the drives' wheel rates; fix: the fix record
    (:class:`~mecanum.layout.Fix`); r, r_dot (3,): reference pose and rate (world, read on
    position ticks); given (3,): the pose handed in (GIVEN estimators). Torques land in
    ``ctl.state[0].tau``. Returns how many wheel readings the step check refused this tick
    (:func:`mecanum.sensors.check_step`; the estimator took the held sample instead).
    """
    sched = ctl.schedule[0]
    cs = ctl.state[0]
    est = ctl.estimator
    refused = 0
    if tick > 0 and tick % sched.n_enc == 0:
        t = tick * sched.servo_period
        refused = check_step(cs.encoders, t, theta_meas, cs.theta)
        estimator_encoder(est, sched.jp_r, t, cs.theta)
    if fix[Fix.ARRIVED] > 0.5:
        estimator_fix(est, sched.jp_r, fix)
    estimator_estimate(est, given, cs.est)
    if tick % sched.n_pos == 0:
        kappa, k0 = estimator_kappa(est)
        position_step(ctl.position, kappa, k0, r, r_dot, cs.est, cs.wheel_ref)
    servo_step(ctl.servo, rate_meas, cs.wheel_ref, cs.z, cs.tau)
    return refused


GUARD_DTYPE = record_dtype(
    [
        ("theta", np.float64, (4,)),  # the inputs the tick uses (last good values held)
        ("rate", np.float64, (4,)),
        ("r", np.float64, (3,)),
        ("r_dot", np.float64, (3,)),
        ("angle_bound", np.float64),  # |angle| above this is out of range, rad
        ("rate_bound", np.float64),  # |rate| above this is out of range, rad/s
        ("bad", np.int64),  # inputs replaced in the last tick
        ("steps", np.int64),  # of which wheel readings refused by the step check
    ]
)
"""The deployable tick's input guard: a non-finite or out-of-range value is replaced by the
last good one (see :class:`Controller`)."""


@njit
def _take(src, dst, bound):
    """Copy ``src`` into ``dst`` where finite and within ±bound; returns how many were not."""
    bad = 0
    for j in range(src.shape[0]):
        v = src[j]
        if math.isfinite(v) and abs(v) <= bound:
            dst[j] = v
        else:
            bad += 1
    return bad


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
    fields += [
        ("fix", np.float64, (FIX_SIZE,)),
        ("given", np.float64, (3,)),
        ("tick", np.int64),
        ("guard", GUARD_DTYPE),
    ]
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
    the fix record and the given pose are read from ``blob``; every input passes the guard
    (a non-finite or out-of-range value is replaced by the last good one), the wheel angles
    the step check too (the tick takes them as read: the check holds a missing one without
    counting it twice); the number replaced or refused is returned and kept in
    ``guard.bad`` (the refused ones in ``guard.steps``); afterwards the fix is marked
    consumed and the tick counter advanced."""
    b = blob[0]
    g = blob.guard[0]
    bad = _take(theta_meas, g.theta, g.angle_bound) + _take(rate_meas, g.rate, g.rate_bound)
    bad += _take(r, g.r, REFERENCE_BOUND) + _take(r_dot, g.r_dot, REFERENCE_BOUND)
    ctl = ControllerRecord(
        blob.schedule, blob.position, blob.servo, blob.state, estimator_from_blob(blob)
    )
    steps = controller_tick(ctl, b.tick, theta_meas, g.rate, b.fix, g.r, g.r_dot, b.given)
    g.steps = steps
    bad += steps
    g.bad = bad
    b.fix[Fix.ARRIVED] = 0.0
    b.tick += 1
    return bad


BAD_INPUT_MODES = ("hold", "raise")

REFERENCE_BOUND = 1e12
"""|r|, |r_dot| components above this (m, rad; m/s, rad/s) are out of range: missing."""

ANGLE_BOUND = 1e9
"""Largest |wheel angle| (rad) a reading may hold: beyond it a sample is bad (held, counted);
``initial_angles`` beyond it are refused."""


class Controller:
    """Deployable controller: call :meth:`tick` once per servo period.

    ``tick(wheel_angles, wheel_rates, r, r_dot, fix=None, pose=None, t=None)`` with angles
    (4,) rad from the encoders, rates (4,) rad/s from the drives, the reference pose and rate
    (world), an optional fix ``(capture_time_s, (x, y, theta))`` and, for estimators that
    take the pose from outside (``oracle``, ``oracle-slip``), the pose (3,) (and for
    ``oracle-slip`` the true slip ``slip=`` (4,), kappa = 1 - s clipped to [0.5, 1.2] as in the
    simulator); returns the torques (4,) N·m, or
    with ``output="wheel_speeds"`` the kappa-corrected wheel-rate set-points (4,) rad/s for
    drives that run their own velocity loop. The same compiled tick runs inside the
    simulator, on the same records.

    ``estimator`` is any compiled estimator of the registry by its scenario name
    (``rectified`` takes ``rectification`` as written; ``odometry``, ``symptomatic``,
    ``both``, ... apply their presets; ``kalman`` the ``kalman`` tuning).

    Clock: tick n runs at n·T_s after the first; with ``t=`` (s, your clock) on the first
    tick, fix capture times are on your clock (the first tick's ``t`` is time 0 of the
    controller); a later tick's ``t`` must be a finite number but only the first sets the
    epoch (the controller's clock is its tick count). A fix stamped more than one tick after
    the current tick is rejected and counted (``future_fixes``). ``pose=`` is refused for
    an estimator that takes none.

    Bad input never poisons the controller: a non-finite sensor value, an angle beyond
    ±1e9 rad, a rate beyond 10x the wheel-speed limit, a non-finite reference or pose makes
    that value missing (the last good one is held) and is counted (``bad_samples``); so does
    a wheel angle that moved more than the wheel-speed limit allows since the last accepted
    encoder sample: |Δθ| > 10·ω_max·Δt + slack (ω_max the vehicle's ``wheel_speed_limit``,
    Δt the time since that sample, the slack 4 counts plus 8 noise standard deviations of
    ``encoder``; :func:`mecanum.sensors.check_step`). The estimator then takes the whole
    encoder sample as the last accepted one (the wheels stood still for a sample; the next
    good reading carries the motion, so a one-sample glitch changes nothing once the
    reading is back). A reading that stays off by a jump, reading consistently from there
    (an encoder re-zeroed or wrapped), is held for 10 samples
    (:data:`~mecanum.sensors.REZERO_SAMPLES`, each counted) and then re-zeroed: the jump is
    dropped, the motion read since counts. The first encoder sample is taken as it comes
    (``initial_angles`` are not a timed reading). After ``max_bad_ticks`` ticks in a row
    with missing or refused values (default 100: 0.1 s at 1 kHz; at 10 or fewer, a re-zero
    raises instead), or at once with ``on_bad_input="raise"``, :class:`MecanumError` names
    the input (a bad ``pose=`` or ``slip=`` too). Values that are not numbers (strings,
    booleans, complex numbers) are a :class:`MecanumError` at once. A non-finite fix is
    dropped and counted (``bad_fixes``). ``initial_angles=None`` takes the first
    reading as the encoders' zero. ``encoder`` (:class:`~mecanum.params.EncoderParams`: its
    ``counts_per_rev`` and ``noise_rad``) tells the skid test and the step check what the
    encoders alone can do (default: ideal encoders; give it, or quantisation reads as skids,
    and a count coarser than the step bound as a jump). ``vision_period``
    (s, default 3): the nominal period of your fixes; with ``lowpass_time_constant`` unset
    in ``rectification``, T_f is the estimator's tuned law at that period
    (:func:`mecanum.estimation.registry.default_lowpass`), and the Kalman filter's change
    detector keeps its false alarms per 3 s of fixes at it
    (:func:`mecanum.estimation.kalman.change_threshold`). ``history_s`` (s, 1e-3 to 3600,
    default 2): the span of encoder samples kept so that a late fix is applied at its
    capture time; a fix older than that is late (counted, not used).

    Ready once constructed: the constructor compiles (or loads from the cache) every kernel
    a tick, :attr:`kappa` or ``slip=`` calls (:meth:`warmup`; ``warmup=False`` defers it),
    so no tick compiles. Where numba is not installed the same kernels run as Python
    (:func:`mecanum.backend`).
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
        encoder: EncoderParams | None = None,
        vision_period: float = 3.0,
        history_s: float = 2.0,
        initial_pose: object = (0.0, 0.0, 0.0),
        initial_angles: object = (0.0, 0.0, 0.0, 0.0),
        output: str = "torques",
        on_bad_input: str = "hold",
        max_bad_ticks: int = 100,
        warmup: bool = True,
    ) -> None:
        if not isinstance(vehicle, VehicleParams):
            raise MecanumError(
                f"vehicle: expected a VehicleParams, got {_checks.show(vehicle, 60)}"
            )
        for name, value, cls in (
            ("timing", timing, TimingParams),
            ("servo", servo, ServoParams),
            ("position", position, PositionParams),
            ("rectification", rectification, RectificationParams),
            ("kalman", kalman, KalmanParams),
            ("encoder", encoder, EncoderParams),
        ):
            if value is not None and not isinstance(value, cls):
                raise MecanumError(f"{name}: expected a {cls.__name__}, got {type(value).__name__}")
        spec = registry.spec(estimator, "estimator")
        if not spec.compiled:
            raise MecanumError(
                f"estimator: {estimator!r} runs in Python, not in the compiled controller; "
                f"expected one of {', '.join(registry.names(compiled=True))}"
            )
        if output not in ("torques", "wheel_speeds"):
            raise MecanumError(f"output: expected 'torques' or 'wheel_speeds', got {output!r}")
        if on_bad_input not in BAD_INPUT_MODES:
            raise MecanumError(f"on_bad_input: expected 'hold' or 'raise', got {on_bad_input!r}")
        if (
            isinstance(max_bad_ticks, bool)
            or not isinstance(max_bad_ticks, int)
            or max_bad_ticks < 1
        ):
            raise MecanumError(f"max_bad_ticks: expected an integer >= 1, got {max_bad_ticks!r}")
        _checks.bounded("vision_period", vision_period, 1e-3, 1e4, "s")
        # the history holds every encoder sample of that span (a fix older is late): at
        # least one servo period, at most an hour (1e9 s asked for 7 TiB)
        history_s = _checks.bounded("history_s", history_s, 1e-3, 3600.0, "s")
        timing = timing or TimingParams()
        pose0 = _checks.array("initial_pose", initial_pose, (3,))
        if not _checks.pose_in_range(pose0):
            raise MecanumError(
                f"initial_pose: expected |x|, |y| <= {_checks.POSE_BOUND:g} m and |theta| <= "
                f"{_checks.HEADING_BOUND:g} rad, got {_checks.show(pose0.tolist())}"
            )
        if initial_angles is not None:
            initial_angles = _checks.array("initial_angles", initial_angles, (4,))
            if not (np.abs(initial_angles) <= ANGLE_BOUND).all():
                raise MecanumError(
                    f"initial_angles: expected |angle| <= {ANGLE_BOUND:g} rad (the readings' "
                    f"bound), got {_checks.show(initial_angles.tolist())}"
                )
        self._first_angles = initial_angles is None
        counts = encoder_counts(FaultParams(), encoder or EncoderParams())
        noise = encoder.noise_rad if encoder else 0.0
        est = make_estimator(
            spec,
            vehicle,
            timing,
            rectification or RectificationParams(),
            kalman or KalmanParams(),
            history_s,
            initial_pose,
            (0.0, 0.0, 0.0, 0.0) if initial_angles is None else initial_angles,
            encoder_counts=counts,
            encoder_noise=noise,
            vision_period=float(vision_period),
        )
        self.spec = spec
        rec, self.gains = make_controller(
            vehicle,
            timing,
            servo or ServoParams(),
            position or PositionParams(),
            est,
            encoder_counts=counts,
            encoder_noise=noise,
            initial_angles=(0.0, 0.0, 0.0, 0.0) if initial_angles is None else initial_angles,
        )
        self._blob, self.record = pack(rec)
        """The controller's records: views into the one packed record the tick takes."""
        self._period = float(timing.servo_period)
        self._takes_pose = spec.takes_pose
        state = self.record.state[0]
        self._out = state["tau"] if output == "torques" else state["wheel_ref"]
        self._est = state["est"]
        self._fix = self._blob["fix"][0]
        self._given = self._blob["given"][0]
        self._given[:] = pose0
        guard = self._blob["guard"][0]
        guard["angle_bound"] = ANGLE_BOUND
        guard["rate_bound"] = 10.0 * vehicle.wheel_speed_limit
        guard["theta"] = 0.0 if initial_angles is None else initial_angles
        self._raise = on_bad_input == "raise"
        self._max_bad = max_bad_ticks
        self._bad_run = 0
        self._extra = {"bad_samples": 0, "bad_fixes": 0}
        self._t0: float | None = None
        if warmup:
            self.warmup()

    def warmup(self) -> float:
        """Compile (or load from the cache) every kernel the controller calls, so that no
        tick compiles; returns the seconds it took. One line on stderr when something had
        to be compiled (the first run of an installation; ``mecanum precompile`` does it
        ahead of time). The constructor calls it unless ``warmup=False``."""
        from .. import _jit

        z4, z3 = np.zeros(4), np.zeros(3)
        est = self.record.estimator
        calls = [
            (controller_tick_packed, (self._blob, z4, z4, z3, z3)),
            (_family_kernels(est)[3], (est,)),
        ]
        if self.spec.true_slip:
            calls.append((_TRUTH[type(est)], (est, z4)))
        return _jit.warm(f"the {self.spec.name!r} controller", calls)

    @property
    def time(self) -> float:
        """Controller time of the next tick, s (from the first tick)."""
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
    def covariance(self) -> np.ndarray | None:
        """The estimator's covariance where it has one (the Kalman filter: 8 x 8 over
        [x m, y m, theta rad, kappa_1..4, lambda]); None otherwise. While the Kalman
        filter's nominal shadow is handed out (its pose is the estimate), the pose block is
        the shadow's 3 x 3 pose covariance, the factors' block the filter's (what it has
        learned of them meanwhile), and the cross terms are 0 (the shadow's factors are
        held)."""
        st = self.record.estimator.state
        if "x" not in st.dtype.names:
            return None
        s = st[0]
        p = s["P"].copy()
        if s["shadow_out"]:
            p[:3, :] = 0.0
            p[:, :3] = 0.0
            p[:3, :3] = s["P0"]
        return p

    def calibration(self) -> Calibration:
        """What the estimator has learned: kappa and, where it keeps one, the 4 x 4
        covariance of kappa (see :mod:`mecanum.calibration`)."""
        return calibration.of_record(self.record.estimator, self.spec.name)

    def save_calibration(self, path) -> Path:
        """Write :meth:`calibration` to the JSON file ``path`` (atomically)."""
        return calibration.save(self.calibration(), path)

    def load_calibration(self, path) -> None:
        """Start from a calibration file: its kappa (and covariance, where this estimator
        keeps one) replace the estimator's."""
        calibration.apply(self.record.estimator, calibration.load(path))

    @property
    def counters(self) -> dict[str, int]:
        """The estimator's decisions (:data:`~mecanum.layout.COUNTERS_DTYPE`, including
        ``future_fixes``) and the controller's own: ``bad_samples``, ``bad_fixes``."""
        return record_dict(self.record.estimator.counters) | self._extra

    @staticmethod
    def _vector(name: str, value: object, n: int) -> np.ndarray:
        """An (n,) reading; non-finite values pass (the guard holds them). Not
        :func:`mecanum._checks.array`: this runs four times a tick and must stay cheap."""
        if (
            type(value) is np.ndarray
            and value.dtype == np.float64
            and value.flags.c_contiguous
            and value.flags.writeable
        ):  # the common case, and the array type the tick was compiled for
            a = value
        else:
            a = np.array(_checks.numbers(name, value), dtype=np.float64)
        if a.shape != (n,):
            raise MecanumError(f"{name}: expected shape ({n},), got {a.shape}")
        return a

    def _take_fix(self, fix: object) -> None:
        try:
            tc, fp = fix  # type: ignore[misc]
            if isinstance(tc, str | bytes | bool):
                raise TypeError
            tc = float(tc)
        except (TypeError, ValueError, OverflowError):
            raise MecanumError(
                "fix: expected (capture_time_s, (x, y, theta)), got " + str(fix)[:80]
            ) from None
        fp = self._vector("fix pose", fp, 3)
        if self._t0 is not None:
            tc -= self._t0
        if not (math.isfinite(tc) and _checks.pose_in_range(fp)):
            if self._raise:
                raise MecanumError(
                    f"fix: expected finite numbers, |x|, |y| <= {_checks.POSE_BOUND:g} m and "
                    f"|theta| <= {_checks.HEADING_BOUND:g} rad, got {str(fix)[:80]}"
                )
            self._extra["bad_fixes"] += 1
            return
        if tc > self.time + self._period:
            self.record.estimator.counters[0]["future_fixes"] += 1
            return
        put_fix(self._fix, tc, fp[0], fp[1], fp[2])

    def tick(
        self, wheel_angles, wheel_rates, r, r_dot, fix=None, pose=None, t=None, slip=None
    ) -> np.ndarray:
        """Run one servo period; see the class docstring. Returns torques (4,) N·m, or the
        wheel-rate set-points (4,) rad/s with ``output="wheel_speeds"``."""
        theta = self._vector("wheel_angles", wheel_angles, 4)
        rate = self._vector("wheel_rates", wheel_rates, 4)
        r = self._vector("r", r, 3)
        r_dot = self._vector("r_dot", r_dot, 3)
        if t is not None:
            tt = _checks.finite("t", t)  # every tick's: a bad clock is named at once
            if self._t0 is None:
                self._t0 = tt
        if self._first_angles:  # the first good reading is the encoders' zero
            if np.isfinite(theta).all():
                for part in self.record.estimator:
                    names = getattr(getattr(part, "dtype", None), "names", None) or ()
                    if "prev_theta" in names:
                        part[0]["prev_theta"] = theta
                self._blob["guard"][0]["theta"] = theta
                self.record.state[0]["encoders"]["ref"] = theta
                self._first_angles = False
        if fix is not None:
            self._take_fix(fix)
        bad_given = ""  # the given input held this tick: "pose" or "slip"
        if pose is not None:
            if not self._takes_pose:
                raise MecanumError(
                    f"pose: the {self.spec.name!r} estimator takes no pose (oracle and "
                    "oracle-slip do: give an external estimate as the oracle's pose)"
                )
            given = self._vector("pose", pose, 3)
            if _checks.pose_in_range(given):
                self._given[:] = given
            else:
                self._extra["bad_samples"] += 1
                bad_given = "pose"
        elif self._takes_pose:
            raise MecanumError(f"pose: the {self.spec.name!r} estimator needs the pose each tick")
        if slip is not None:
            if not self.spec.true_slip:
                raise MecanumError(f"slip: the {self.spec.name!r} estimator takes no slip")
            s = self._vector("slip", slip, 4)
            if np.isfinite(s).all() and (np.abs(s) < 1.0).all():
                estimator_truth(self.record.estimator, s)  # as in the simulator
            else:
                self._extra["bad_samples"] += 1
                bad_given = "slip"
        if bad_given and (self._raise or self._bad_run + 1 >= self._max_bad):
            self._bad_run += 1
            raise MecanumError(
                f"{bad_given}: {self._bad_run} tick(s) in a row with non-finite or out-of-range "
                "values"
            )
        bad = controller_tick_packed(self._blob, theta, rate, r, r_dot)
        if bad or bad_given:
            self._extra["bad_samples"] += int(bad)
            self._bad_run += 1
            if self._raise or self._bad_run >= self._max_bad:
                g = self._blob["guard"][0]
                which = [
                    name
                    for name, v, bound in (
                        ("wheel_angles", theta, g["angle_bound"]),
                        ("wheel_rates", rate, g["rate_bound"]),
                        ("r", r, REFERENCE_BOUND),
                        ("r_dot", r_dot, REFERENCE_BOUND),
                    )
                    if not (np.abs(v) <= bound).all()  # NaN fails too
                    or (name == "wheel_angles" and g["steps"])
                ] or ["wheel_angles/wheel_rates"]
                what = ", out-of-range or implausible" if g["steps"] else " or out-of-range"
                raise MecanumError(
                    f"{', '.join(which)}: {self._bad_run} tick(s) in a row with non-finite"
                    f"{what} values"
                )
        else:
            self._bad_run = 0
        return self._out.copy()
