"""Parameters: the vehicle, timing, sensors, controllers and rectification.

Every parameter set is a frozen dataclass validated on construction: a non-finite, zero or
negative value (where a positive one is needed) raises :class:`~mecanum.errors.MecanumError`
naming the field and the value. SI units everywhere (m, s, rad, kg, N·m).

The defaults of :class:`VehicleParams` are the Mecanum wheelchair of the project's design
reference (the paper "Position Rectification Control for Mecanum Wheeled Omni-directional
Vehicles" gives no numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from . import _checks
from .errors import MecanumError
from .layout import Preventive

MAX_COUNTS_PER_REV = 2**31
"""Largest encoder resolution, counts per revolution (the quantiser's integer range)."""

RANGES: dict[str, tuple[float, float, str]] = {
    "vehicle.mass": (1e-3, 1e5, "kg"),
    "vehicle.yaw_inertia": (1e-6, 1e5, "kg·m²"),
    "vehicle.wheel_inertia": (1e-8, 1e3, "kg·m²"),
    "vehicle.wheel_radius": (1e-3, 10.0, "m"),
    "vehicle.half_wheelbase": (1e-3, 100.0, "m"),
    "vehicle.half_track": (1e-3, 100.0, "m"),
    "vehicle.viscous_friction": (1e-9, 1e4, "N·m·s/rad"),
    "vehicle.torque_limit": (1e-6, 1e12, "N·m"),
    "vehicle.wheel_speed_limit": (1e-3, 1e12, "rad/s"),
    "plant.friction": (1e-3, 10.0, ""),
    "plant.cog_height": (0.0, 10.0, "m"),
    "plant.creep_speed": (1e-6, 10.0, "m/s"),
    "timing.servo_period": (1e-5, 1.0, "s"),
    "timing.position_period": (1e-5, 100.0, "s"),
    "timing.encoder_period": (1e-5, 100.0, "s"),
    "timing.duration": (1e-6, 86400.0, "s"),
    "servo.q_velocity": (1e-9, 1e9, "(rad/s)⁻²"),
    "servo.q_integral": (1e-12, 1e9, "(rad/s)⁻²"),
    "servo.r_torque": (1e-12, 1e9, "(N·m)⁻²"),
    "position.kp": (0.0, 1e3, "1/s"),
    "position.speed_limit": (1e-6, 1e12, "m/s"),
    "position.yaw_rate_limit": (1e-6, 1e12, "rad/s"),
    "encoder.counts_per_rev": (0.0, MAX_COUNTS_PER_REV, "counts"),
    "encoder.noise_rad": (0.0, 10.0, "rad"),
    "vision.period": (1e-5, 1e4, "s"),
    "vision.latency": (0.0, 1e4, "s"),
    "vision.noise_xy": (0.0, 1e3, "m"),
    "vision.noise_heading": (0.0, 10.0, "rad"),
    "vision.dropout": (0.0, 1.0, ""),
    "vision.outliers": (0.0, 1.0, ""),
    "vision.outlier_size": (0.0, 1e3, "m"),
    "vision.outlier_heading": (0.0, 10.0, "rad"),
    "rectification.lowpass_time_constant": (1e-6, 1e4, "s"),
    "rectification.min_travel": (0.0, 1e3, "m"),
    "rectification.smoothing": (0.0, 1.0, ""),
    "rectification.forgetting": (0.0, 1.0, ""),
    "rectification.initial_covariance": (1e-12, 1e3, ""),
    "rectification.covariance_limit": (1e-12, 1e3, ""),
    "rectification.heading_weight": (1e-6, 1e3, "m/rad"),
    "rectification.measurement_sigma": (1e-9, 1e3, "m"),
    "rectification.skid_threshold": (1e-6, 1e12, ""),
    "rectification.skid_floor": (0.0, 1e3, "rad/s"),
    "rectification.fix_sigma_xy": (1e-9, 1e3, "m"),
    "rectification.fix_sigma_heading": (1e-9, 10.0, "rad"),
    "rectification.gate_chi2": (1e-3, 1e6, ""),
    "rectification.gate_drift": (0.0, 10.0, ""),
    "rectification.max_rejections": (0.0, 1e6, "fixes"),
    "rectification.max_kappa_step": (1e-6, 10.0, ""),
    "rectification.validation_forgetting": (0.0, 1.0, ""),
    "rectification.mean_gain": (0.0, 1.0, ""),
    "rectification.symptomatic_drift": (0.0, 1.0, ""),
    "rectification.skid_window": (1e-6, 1e3, "s"),
    "rectification.skid_false_alarm": (1e-12, 0.5, ""),
    "kalman.travel_noise": (1e-9, 10.0, "rad/√rad"),
    "kalman.kappa_walk": (1e-9, 10.0, "1/√m"),
    "kalman.kappa_initial_std": (1e-9, 10.0, ""),
    "kalman.kappa_common_std": (0.0, 10.0, ""),
    "kalman.model_forgetting": (0.0, 1.0, ""),
    "kalman.nominal_travel_noise": (1e-9, 10.0, "rad/√rad"),
    "kalman.model_margin": (0.0, 1e6, ""),
    "kalman.switch_chi2": (1e-3, 1e15, ""),
    "kalman.model_lead_max": (0.0, 1e6, ""),
    "kalman.kappa_correlation_length": (0.0, 1e9, "m"),
    "kalman.kappa_mean_gain": (0.0, 1.0, ""),
    "kalman.lateral_walk": (1e-9, 10.0, "1/√m"),
    "kalman.lateral_initial_std": (1e-9, 10.0, ""),
    "kalman.fix_sigma_xy": (1e-9, 1e3, "m"),
    "kalman.fix_sigma_heading": (1e-9, 10.0, "rad"),
    "kalman.gate_chi2": (1e-3, 1e15, ""),
    "kalman.gate_drift": (0.0, 10.0, ""),
    "kalman.max_rejections": (0.0, 1e6, "fixes"),
    "kalman.change_chi2": (1e-3, 1e12, ""),
    "kalman.output_time_constant": (0.0, 1e4, "s"),
    "kalman.skid_threshold": (1e-6, 1e12, ""),
    "kalman.skid_floor": (0.0, 1e3, "rad/s"),
    "kalman.skid_window": (1e-6, 1e3, "s"),
    "kalman.skid_false_alarm": (1e-12, 0.5, ""),
    "wpilib.state_std": (1e-9, 1e3, "m, m, rad"),
    "wpilib.vision_std": (1e-9, 1e3, "m, m, rad"),
    "faults.torque_limits": (0.0, 1e6, "N·m"),
    "faults.actuator_lag": (0.0, 1e4, "s"),
    "faults.counts_per_rev": (0.0, MAX_COUNTS_PER_REV, "counts"),
    "faults.glitch_rate": (0.0, 1e3, "1/s"),
    "faults.glitch_counts": (-MAX_COUNTS_PER_REV, MAX_COUNTS_PER_REV, "counts"),
    "faults.rate_noise": (0.0, 1e3, "rad/s"),
    "faults.fix_latency_jitter": (0.0, 1e4, "s"),
    "faults.stale_fraction": (0.0, 1.0, ""),
    "faults.stale_delay": (1e-6, 1e5, "s"),
    "faults.future_fraction": (0.0, 1.0, ""),
    "faults.future_offset": (1e-6, 1e5, "s"),
    "faults.burst_length": (1.0, 1e6, "fixes"),
    "trajectory.v_max": (1e-6, 1e3, "m/s"),
    "trajectory.a_max": (1e-6, 1e4, "m/s²"),
    "trajectory.omega_max": (1e-6, 1e3, "rad/s"),
    "trajectory.alpha_max": (1e-6, 1e4, "rad/s²"),
    "slip.period": (1e-5, 1e7, "s"),
    "slip.time_constant": (1e-5, 1e7, "s"),
    "slip.sample_period": (1e-5, 1e4, "s"),
    "slip.time": (0.0, 1e7, "s"),
}
"""The physical range [low, high] (and unit) of every number of a scenario, by
``section.key`` (a list: each of its values); documented in ``docs/scenario.md``. Values
outside are refused when the parameters are built, naming the field and the range."""


def check_ranges(obj: object, section: str, prefix: str | None = None) -> None:
    """Check every field of the dataclass ``obj`` that has a :data:`RANGES` entry under
    ``section`` (None values are left to the dataclass: they mean "automatic"); messages
    name ``prefix.field`` (default: ``section.field``)."""
    where = section if prefix is None else prefix
    for f in fields(obj):  # type: ignore[arg-type]
        _check_type(f"{where}.{f.name}", getattr(obj, f.name), str(f.type))
    for f in fields(obj):  # type: ignore[arg-type]
        r = RANGES.get(f"{section}.{f.name}")
        value = getattr(obj, f.name)
        if r is None or (value is None and f.default is None):
            continue
        listed = "tuple" in str(f.type)  # the field holds a list of values
        if isinstance(value, (tuple, list)) and listed:
            for i, v in enumerate(value):
                _checks.bounded(f"{where}.{f.name}[{i}]", v, *r)
        elif listed:
            raise MecanumError(
                f"{where}.{f.name}: expected a list of numbers, got {_checks.show(value)}"
            )
        else:  # a list here is no number (bounded says so)
            _checks.bounded(f"{where}.{f.name}", value, *r)


def _check_type(name: str, value: object, declared: str) -> None:
    """The checks a field's declared type asks for beyond its range: a ``bool`` is True or
    False (the string "false" is truthy, and was taken as on), a ``str`` a string, a list
    a list or tuple (a numpy array is neither hashable nor what a scenario file gives)."""
    optional = declared.endswith("| None")
    if value is None and optional:
        return
    base = declared.removesuffix("| None").strip()
    if base == "bool" and not isinstance(value, (bool, np.bool_)):
        raise MecanumError(f"{name}: expected true or false, got {_checks.show(value)}")
    if base == "str" and not isinstance(value, str):
        raise MecanumError(f"{name}: expected a string, got {_checks.show(value)}")
    if base.startswith("tuple") and isinstance(value, np.ndarray):
        raise MecanumError(f"{name}: expected a list, got {_checks.show(value)}")


def _check_count(name: str, value: object) -> None:
    """A number of events: an integer >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise MecanumError(f"{name}: expected an integer >= 0, got {_checks.show(value)}")


def _check_seed(name: str, seed: object) -> None:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise MecanumError(
            f"{name}: expected a non-negative integer seed, got {_checks.show(seed)}"
        )


@dataclass(frozen=True)
class VehicleParams:
    """The vehicle (paper section II).

    Wheels are numbered 1 front-left (+L, +l), 2 front-right (+L, -l), 3 rear-left (-L, +l),
    4 rear-right (-L, -l) in the body frame (x forward, y left); positive wheel rotation drives
    the vehicle forward.
    """

    mass: float = 100.0
    """m: total vehicle mass, kg."""
    yaw_inertia: float = 8.0
    """J_z: vehicle moment of inertia about the vertical axis through the centre, kg·m²."""
    wheel_inertia: float = 0.05
    """J_w: one wheel's moment of inertia about its axle, kg·m²."""
    wheel_radius: float = 0.10
    """R_w: wheel radius, m."""
    half_wheelbase: float = 0.30
    """L: longitudinal distance from the centre to a wheel axle, m."""
    half_track: float = 0.25
    """l: lateral distance from the centre to a wheel's contact point, m."""
    viscous_friction: float = 0.5
    """D_theta: viscous friction of one wheel, N·m·s/rad."""
    torque_limit: float = 40.0
    """tau_max: largest torque one wheel drive delivers, N·m (|tau_i| <= tau_max)."""
    wheel_speed_limit: float = 15.0
    """Largest commanded wheel rate, rad/s; references are scaled down together above it."""

    def __post_init__(self) -> None:
        check_ranges(self, "vehicle")

    @property
    def lever(self) -> float:
        """L + l, m: the yaw lever arm of every wheel in the Jacobian."""
        return self.half_wheelbase + self.half_track


@dataclass(frozen=True)
class TimingParams:
    """Sampling periods of the multi-rate loop, s.

    Every period is an integer multiple of ``servo_period`` (checked here); the simulator
    schedules on integer tick counts so nothing drifts over long runs.
    """

    servo_period: float = 1e-3
    """T_s: velocity servo and plant step, s."""
    position_period: float = 1e-2
    """T_p: outer position loop, s."""
    encoder_period: float = 1e-3
    """T_enc: encoder sampling (odometry), s."""
    duration: float | None = None
    """Simulated time, s; None means the trajectory's end plus 5 s."""

    def __post_init__(self) -> None:
        check_ranges(self, "timing")
        _checks.positive("timing.servo_period", self.servo_period)
        _checks.positive("timing.position_period", self.position_period)
        _checks.positive("timing.encoder_period", self.encoder_period)
        _checks.multiple_of(
            "timing.position_period", self.position_period, self.servo_period, "servo_period"
        )
        _checks.multiple_of(
            "timing.encoder_period", self.encoder_period, self.servo_period, "servo_period"
        )
        if self.duration is not None:
            _checks.positive("timing.duration", self.duration)

    @property
    def position_ticks(self) -> int:
        """Servo ticks per position-loop sample."""
        return _checks.multiple_of(
            "timing.position_period", self.position_period, self.servo_period, "servo_period"
        )

    @property
    def encoder_ticks(self) -> int:
        """Servo ticks per encoder sample."""
        return _checks.multiple_of(
            "timing.encoder_period", self.encoder_period, self.servo_period, "servo_period"
        )


@dataclass(frozen=True)
class ServoParams:
    """Design of the digital velocity servo (paper eq. 26-28).

    ``design="lq"``: discrete LQ on the reduced augmented model (theta_dot, z) with diagonal
    weights ``q_velocity`` on each wheel-rate error state ((rad/s)^-2), ``q_integral`` on each
    integrator state ((rad/s)^-2: z sums the wheel-rate error over the samples, so it is in
    rad/s and T_s·z is the error's integral in rad) and
    ``r_torque`` on each torque ((N·m)^-2; None: chosen for the vehicle and the period, see
    :func:`mecanum.control.servo.auto_r_torque`). ``design="poles"``: the closed-loop poles of the
    reduced augmented system (z-plane): 8 values, or 2 values each used for all four wheels.
    """

    design: str = "lq"
    q_velocity: float = 1.0
    q_integral: float = 4e-4
    r_torque: float | None = None
    poles: tuple[float, ...] = ()
    anti_windup: bool = True
    """Conditional integration: a saturated wheel's integrator stops while its error would
    drive it further into saturation."""

    def __post_init__(self) -> None:
        if self.design not in ("lq", "poles"):
            raise MecanumError(
                f"servo.design: expected 'lq' or 'poles', got {_checks.show(self.design)}"
            )
        check_ranges(self, "servo")
        _checks.positive("servo.q_velocity", self.q_velocity)
        _checks.positive("servo.q_integral", self.q_integral)
        if self.r_torque is not None:
            _checks.positive("servo.r_torque", self.r_torque)
        if self.design == "poles":
            if len(self.poles) not in (2, 8):
                raise MecanumError(
                    f"servo.poles: expected 2 or 8 z-plane poles, got {len(self.poles)}"
                )
            for i, p in enumerate(self.poles):
                _checks.in_range(f"servo.poles[{i}]", p, -1.0, 1.0, closed=False)


@dataclass(frozen=True)
class PositionParams:
    """Outer position loop (paper Fig. 4), world frame.

    v = r_dot + diag(kp)·(r - p_hat) with the heading error wrapped; the position part of v is
    limited to ``speed_limit`` in norm and the yaw rate to ``yaw_rate_limit``.
    """

    kp: tuple[float, float, float] | None = None
    """Proportional gains on x, y, theta errors, 1/s. None (the default): automatic,
    :data:`~mecanum.control.cascade.KP_NOMINAL` (3, 3, 3) scaled down together until the
    linearised cascade with the servo is damped at least
    :data:`~mecanum.control.cascade.ZETA_MIN` (:func:`~mecanum.control.cascade.position_gains`):
    (3, 3, 3) for the design reference's vehicle at 0.5-2 ms, lower where the servo is slow
    (light wheels, long servo periods)."""
    speed_limit: float = 0.5
    """Largest commanded translation speed, m/s."""
    yaw_rate_limit: float = 1.0
    """Largest commanded yaw rate, rad/s."""

    def __post_init__(self) -> None:
        if self.kp is not None and (
            not isinstance(self.kp, (tuple, list, np.ndarray)) or len(self.kp) != 3
        ):
            raise MecanumError(
                f"position.kp: expected 3 gains [kx, ky, kth], got {_checks.show(self.kp)}"
            )
        check_ranges(self, "position")
        for i, k in enumerate(self.kp or ()):
            _checks.nonnegative(f"position.kp[{i}]", k)
        _checks.positive("position.speed_limit", self.speed_limit)
        _checks.positive("position.yaw_rate_limit", self.yaw_rate_limit)


@dataclass(frozen=True)
class EncoderParams:
    """Wheel encoders: sampled every ``timing.encoder_period``.

    ``counts_per_rev`` = 0 means ideal (unquantised) angles; ``noise_rad`` is the standard
    deviation of additive Gaussian angle noise, rad.
    """

    counts_per_rev: int = 0
    noise_rad: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.counts_per_rev, bool) or not isinstance(
            self.counts_per_rev, (int, np.integer)
        ):
            raise MecanumError(
                "encoder.counts_per_rev: expected an integer, got "
                f"{_checks.show(self.counts_per_rev)}"
            )
        object.__setattr__(self, "counts_per_rev", int(self.counts_per_rev))
        check_ranges(self, "encoder")
        if self.counts_per_rev < 0:
            raise MecanumError(
                f"encoder.counts_per_rev: expected >= 0, got {self.counts_per_rev!r}"
            )
        _checks.nonnegative("encoder.noise_rad", self.noise_rad)
        _check_seed("encoder.seed", self.seed)


@dataclass(frozen=True)
class VisionParams:
    """Absolute pose sensor: one fix of the true pose every ``period`` s, the first at
    t = period. A fix describes capture time t_k and arrives at t_k + ``latency``.

    ``noise_xy`` (m) and ``noise_heading`` (rad) are Gaussian standard deviations;
    ``dropout`` is the probability that a fix never arrives; ``outliers`` the probability that
    an arriving fix is displaced by ``outlier_size`` m in a random direction (and heading by
    ``outlier_heading`` rad). ``enabled=False`` means no fix at all.
    """

    enabled: bool = True
    period: float = 3.0
    latency: float = 0.0
    noise_xy: float = 0.0
    noise_heading: float = 0.0
    dropout: float = 0.0
    outliers: float = 0.0
    outlier_size: float = 0.5
    outlier_heading: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise MecanumError(
                f"vision.enabled: expected true or false, got {_checks.show(self.enabled)}"
            )
        _check_seed("vision.seed", self.seed)
        check_ranges(self, "vision")
        _checks.positive("vision.period", self.period)
        _checks.nonnegative("vision.latency", self.latency)
        if self.latency >= self.period:
            raise MecanumError(
                f"vision.latency: expected less than vision.period ({self.period} s), "
                f"got {self.latency} s"
            )
        _checks.nonnegative("vision.noise_xy", self.noise_xy)
        _checks.nonnegative("vision.noise_heading", self.noise_heading)
        _checks.in_range("vision.dropout", self.dropout, 0.0, 1.0)
        _checks.in_range("vision.outliers", self.outliers, 0.0, 1.0)
        _checks.nonnegative("vision.outlier_size", self.outlier_size)
        _checks.nonnegative("vision.outlier_heading", self.outlier_heading)


PREVENTIVE_MODES = tuple(m.label for m in Preventive)
"""Names of the preventive modes, in the order of :class:`mecanum.layout.Preventive`."""


@dataclass(frozen=True)
class RectificationParams:
    """Position rectification (paper section IV).

    Symptomatic: the error e_k = p_vis(t_k) - p_odo(t_k) is held (zero-order hold) and
    low-pass filtered with time constant ``lowpass_time_constant`` (T_f, s); the estimate is
    odometry plus the filtered correction. None (the default): the estimator's tuned law at
    the vision period (:func:`mecanum.estimation.registry.default_lowpass`, fitted by
    ``mecanum tune``). ``symptomatic_drift`` (beyond the paper; 0: the paper's form, every
    fix's error held whole): the held error is the average of the fixes' errors that two
    drift models give (a Kalman filter per axis on the odometry's error, random-walking by
    ``symptomatic_drift``, a quiet floor, or ``gate_drift``, a slipping one, times the motion
    budget since the last fix, the fixes' noise the camera's), the likelier on the recent
    fixes handed out: on a floor where the odometry hardly drifts a noisy camera's noise is
    averaged away instead of being added to the estimate at every fix; on a slipping one
    each fix is taken nearly whole (:mod:`mecanum.estimation.rectification`).

    Preventive: the effective-radius factors kappa = 1 - beta are learned from the fixes and
    used in the odometry and in the inverse kinematics. Both learners fit the interval's
    displacement linearised at the kappa in use, the heading a factor turns included.
    ``paper``: one beta for all wheels by least squares over the interval between fixes
    (skipped when the odometry travelled less than ``min_travel`` m; in both modes such an
    interval does not enter the validation); ``per-wheel``: recursive least squares with
    forgetting factor ``forgetting`` and a covariance bound ``covariance_limit``
    (regularises towards the previous estimate); ``initial_covariance`` is the prior
    variance of each factor, ``measurement_sigma`` (m) the standard deviation of one
    displacement component of a fix (or the camera's own, when larger; the heading row is
    scaled by ``heading_weight`` m/rad). kappa stays in
    [``kappa_min``, ``kappa_max``]; ``smoothing`` in (0, 1]
    is the fraction of each paper-mode update applied. An interval whose redundancy residual
    exceeded, over a block of ``skid_window`` s, ``skid_threshold`` times the mean wheel
    travel plus the encoders' own bound at a false-alarm probability ``skid_false_alarm`` per
    block plus ``skid_floor`` rad/s is a skid and teaches nothing
    (:mod:`mecanum.estimation.skid`).

    Every fix is doubted (:mod:`mecanum.estimation.doubt`): the change of the odometry's error
    since the last used fix must lie within ``gate_chi2`` (squared Mahalanobis distance, 3
    dof) of the fix's standard deviations ``fix_sigma_xy`` (m) and ``fix_sigma_heading``
    (rad) plus ``gate_drift`` times the motion budget since then; a rejected fix that agrees
    with the one rejected before it re-anchors the estimate, and after ``max_rejections``
    rejections in a row the next fix re-anchors it by force (kappa back to the nominal one,
    1 or a calibration's; 0: never).
    ``heading_feedback``: the odometry turns each increment into the world at the corrected
    heading (beyond the paper, which keeps p_odo and adds c; false: the paper's form). A
    learned kappa that makes the next interval's fix residual larger than the kappa before
    it did is refused (reverted) before the next update; one update moves each kappa by at
    most ``max_kappa_step``. ``validate_kappa``: the learned kappa is used only while it has
    predicted the fixes, out of sample, better than the nominal kappa (1, or a
    calibration's): each new interval's residual with the kappa learned before it against
    that with the nominal one, summed with older intervals fading by
    ``validation_forgetting`` per interval; otherwise the odometry runs with the nominal
    kappa and the learner goes on learning (false: the paper's form, the learned kappa
    always). ``mean_gain``: the learned factors' long-run mean steps this fraction of the way
    toward them after each update and is scored likewise; the odometry runs with it while
    its score is the lower (0: off).
    """

    symptomatic: bool = False
    lowpass_time_constant: float | None = None
    preventive: str = "off"
    min_travel: float = 0.05
    smoothing: float = 1.0
    forgetting: float = 0.8
    initial_covariance: float = 0.01
    covariance_limit: float = 0.01
    heading_weight: float = 0.55
    measurement_sigma: float = 0.005
    kappa_min: float = 0.5
    kappa_max: float = 1.2
    skid_threshold: float = 0.2
    skid_floor: float = 0.0
    skid_window: float = 0.05
    skid_false_alarm: float = 1e-6
    fix_sigma_xy: float = 0.01
    fix_sigma_heading: float = 0.01
    gate_chi2: float = 16.27
    gate_drift: float = 0.05
    max_rejections: int = 3
    heading_feedback: bool = True
    max_kappa_step: float = 0.1
    validate_kappa: bool = True
    validation_forgetting: float = 0.8
    mean_gain: float = 0.2
    symptomatic_drift: float = 1e-5

    def __post_init__(self) -> None:
        if not isinstance(self.validate_kappa, bool):
            raise MecanumError(
                "rectification.validate_kappa: expected true or false, got "
                f"{_checks.show(self.validate_kappa)}"
            )
        if not isinstance(self.heading_feedback, bool):
            raise MecanumError(
                "rectification.heading_feedback: expected true or false, got "
                f"{_checks.show(self.heading_feedback)}"
            )
        if not isinstance(self.symptomatic, bool):
            raise MecanumError(
                "rectification.symptomatic: expected true or false, got "
                f"{_checks.show(self.symptomatic)}"
            )
        check_ranges(self, "rectification")
        if self.lowpass_time_constant is not None:
            _checks.positive("rectification.lowpass_time_constant", self.lowpass_time_constant)
        if self.preventive not in PREVENTIVE_MODES:
            raise MecanumError(
                "rectification.preventive: expected one of "
                f"{', '.join(PREVENTIVE_MODES)}, got {_checks.show(self.preventive)}"
            )
        _checks.nonnegative("rectification.min_travel", self.min_travel)
        _checks.in_range("rectification.smoothing", self.smoothing, 0.0, 1.0)
        if self.smoothing == 0.0:
            raise MecanumError("rectification.smoothing: expected a value in (0, 1], got 0")
        _checks.in_range("rectification.forgetting", self.forgetting, 0.0, 1.0)
        if self.forgetting == 0.0:
            raise MecanumError("rectification.forgetting: expected a value in (0, 1], got 0")
        _checks.positive("rectification.initial_covariance", self.initial_covariance)
        _checks.positive("rectification.covariance_limit", self.covariance_limit)
        _checks.positive("rectification.heading_weight", self.heading_weight)
        _checks.positive("rectification.measurement_sigma", self.measurement_sigma)
        _checks.kappa_bounds("rectification", self.kappa_min, self.kappa_max)
        _check_count("rectification.max_rejections", self.max_rejections)
        _checks.positive("rectification.skid_threshold", self.skid_threshold)
        _checks.nonnegative("rectification.skid_floor", self.skid_floor)

    @property
    def preventive_code(self) -> Preventive:
        """The mode as the enum the compiled core switches on."""
        return Preventive.from_label(self.preventive)


@dataclass(frozen=True)
class KalmanParams:
    """Tuning of the EKF in physical terms (standard deviations)."""

    travel_noise: float = 0.01
    """Wheel-increment noise, rad per sqrt(rad) of that wheel's travel."""
    kappa_walk: float = 0.04
    """Random walk of each kappa, per sqrt(m) of that wheel's surface travel (over a short
    travel; see ``kappa_correlation_length``)."""
    kappa_correlation_length: float = 6.0
    """Wheel-surface travel, m, over which a factor's departure from its long-run mean decays
    by e: each kappa is an Ornstein-Uhlenbeck process in distance around that mean
    (stationary standard deviation ``kappa_walk``·sqrt(l/2), 0.069 here), so a factor
    learned from one interval's slip is trusted over the next few metres and then fades to
    the floor's mean, instead of being carried for ever. 0: the random walk of
    ``kappa_walk`` alone. Measured (``benchmarks/slip_learning.py``, seeds 200-209, against
    the random walk): a figure-eight at 1 m/s with a fix every 10 s 0.54x -> 0.42x odometry
    on seeds 205-209 (worse than odometry on one seed -> none; 0.37x -> 0.34x on 200-204,
    0.39x -> 0.36x on 210-214); OU slip, realistic fixes
    4.45x -> 4.23x the oracle; ideal fixes 1.70x -> 1.69x; a wet patch 28.3 -> 29.2 mm
    (WPILib 34.3); 3 m and 10 m give about the same. The filter uses at least
    2·(``kappa_initial_std``² + ``kappa_common_std``²)/``kappa_walk``² (3.1 m here), so its
    factors never relax to a spread below their prior's: a slow walk is a random walk."""
    kappa_mean_gain: float = 0.2
    """Step of the factors' long-run mean toward the factors after each fix that teaches
    them (0.2: about the last five fixes; 0.1 and 0.4 measured worse on Ornstein-Uhlenbeck
    slip, 1.81x and 1.72x the oracle at a 3 m length, against 1.76x)."""
    kappa_initial_std: float = 0.05
    """Prior standard deviation of each kappa (prior mean 1), wheel by wheel."""
    kappa_common_std: float = 0.0
    """Prior standard deviation of a slip common to the four wheels (the floor's), on top of
    ``kappa_initial_std``: the prior covariance of the kappas is
    ``kappa_common_std²·11ᵀ + kappa_initial_std²·I``. 0 (the default): the wheels' factors
    are independent a priori, as on the Ornstein-Uhlenbeck floors of the benchmarks. A
    positive value says a floor slips alike under every wheel more than the wheels differ,
    so one noisy fix teaches the common slip and not a wheel-to-wheel pattern (a pattern is
    what drives the vehicle sideways or turns it)."""
    lateral_walk: float = 0.02
    """Random walk of lambda (the body-frame lateral multiplier), per sqrt(m) of lateral
    travel."""
    lateral_initial_std: float = 0.1
    """Prior standard deviation of lambda (prior mean 1)."""
    fix_sigma_xy: float | None = None
    """Standard deviation of a fix's x and y, m. Unset: the scenario's ``vision.noise_xy``,
    at least :data:`KALMAN_CAMERA_SIGMA_MIN` (2 mm: the filter's measurement model is the
    camera's; see :func:`kalman_for_vision`); without a scenario (the deployable
    Controller) :data:`KALMAN_FIX_SIGMA_MIN` (5 mm)."""
    fix_sigma_heading: float | None = None
    """Standard deviation of a fix's heading, rad. Unset: the scenario's
    ``vision.noise_heading``, at least the minimum, as ``fix_sigma_xy``."""
    gate_chi2: float = 16.27
    """Innovation gate on the squared Mahalanobis distance (3 dof; 16.27 = 99.9 %)."""
    gate_drift: float = 0.05
    """Model allowance of the gate: the fraction of the motion budget since the last used fix
    a consistent fix may differ by (:mod:`mecanum.estimation.doubt`)."""
    max_rejections: int = 3
    """After this many fixes rejected in a row the next one re-anchors the filter by force
    and the factors return to the nominal ones, 1 or a calibration's (0: never)."""
    change_chi2: float = 11.34
    """Change detector: a used fix whose squared Mahalanobis distance (without the allowance)
    exceeds this (3 dof; 11.34 = 99 %) inflates the kappa covariance back to its prior. The
    false alarms are this one's per 3 s of fixes: with a camera faster than every 3 s the
    bar rises (18.6 at 0.1 s; :func:`~mecanum.estimation.kalman.change_threshold`)."""
    output_time_constant: float = 0.05
    """Time constant of the output smoothing, s (0: hand over the raw state); it decays
    over the time between encoder samples, so a 20 ms loop smooths over as long as a 1 ms
    one. The smoothing delays the correction a fix brings, and on the kinematic plant
    every case tracks better the shorter it is (``benchmarks/slip_learning.py``, 0.1 ->
    0.05 -> 0.03 s: OU slip 1.70x -> 1.67x -> 1.66x the oracle, realistic fixes 4.12x ->
    4.09x -> 4.08x, direction-dependent slip 1.36x -> 1.34x -> 1.33x, the wet patch at six
    places 0.97x -> 0.96x -> 0.95x WPILib's); on a physical plant a faster correction is a
    torque step the rollers slip under: MuJoCo, μ 0.3, realistic fixes, camera seeds 1-6,
    31.9 / 32.4 / 38.2 mm tracking RMS (every seed worse at 0.03 s than at 0.1 s), exact
    fixes 23.3 / 19.1 / 20.1 mm (WPILib 21.9). The drop-in at a 20 ms loop: largest jumps
    5-9 / 10-17 / 14-25 mm, WPILib's 54-90."""
    kappa_min: float = 0.5
    kappa_max: float = 1.2
    skid_threshold: float = 0.2
    """Skid test: residual allowed per unit of mean wheel travel (dimensionless)."""
    skid_floor: float = 0.0
    """Skid test: extra allowance, rad/s of residual rate (0: the sensor's bound only)."""
    skid_window: float = 0.05
    """Skid test: block length, s."""
    skid_false_alarm: float = 1e-6
    """Skid test: probability that encoder noise alone flags a block."""
    nominal_model: bool = True
    """Run a nominal shadow beside the filter (the same odometry with the factors held at
    their nominal values, 1 or a calibration's, updated by the same fixes) and hand out
    whichever explains the recent fixes better (the shadow first; at the first fix the
    likelier one, without ``model_margin`` when the fix is beyond the shadow's gate): on a
    floor that does not slip as kappa says, factors learned from fix noise or from
    transient slip are what make the estimate worse than the odometry. ``false``: the
    slip-learning filter alone."""
    nominal_travel_noise: float = 0.001
    """The nominal shadow's wheel-increment noise, rad per sqrt(rad) of travel (as
    ``travel_noise``): the shadow says the odometry is as exact as its encoders, where
    ``travel_noise`` is also the slip-learning filter's model slack. Measured with the
    filter's 0.01 instead: traction plant, realistic fixes, 7.0 mm tracking RMS against
    3.3 mm (odometry 3.2); slip-free floor 4.0x odometry against 2.7x."""
    model_forgetting: float = 0.8
    """Weight of a model's past log-likelihood after 3 s (at a used fix dt s after the last
    scored one it is multiplied by this to the power dt/3 s: 0.8, with a fix every 3 s the
    last ~5 count, and the memory is ~15 s at any fix rate)."""
    model_margin: float = 2.0
    """Log-likelihood lead a model needs over the one handed out to take over (2: the
    fixes have been e² ≈ 7 times likelier under it), so a tie never switches."""
    switch_chi2: float = 30.66
    """A single fix beyond this squared Mahalanobis distance of the handed-out model's own
    prediction (3 dof; 30.66: 1 in 10^6 for a consistent fix), and likelier by
    ``model_margin`` under the other model, hands the other out at once (a floor that starts
    slipping). At ``gate_chi2`` (1 in 1000) one noisy fix in a thousand handed out the
    filter that had just learned it (traction plant, realistic fixes, camera seed 23: 2.5x
    odometry's tracking RMS, 0.98x now)."""
    model_lead_max: float = 5.0
    """The most the model in the background may trail the one handed out, in faded
    log-likelihood: a model that missed badly for a while (the shadow on a wet patch) is
    handed out again after the one or two fixes it predicts better once the patch is over,
    whatever its misses cost (unbounded, one 150 mm miss against a 3 mm covariance kept it
    out for 30 fixes). Measured, wet patch s = 0.3 for 5 s on wheel 4 from 30 s, exact
    fixes: 18.2 -> 16.7 mm tracking RMS (WPILib 16.1); 4 and 6 give the same."""

    def __post_init__(self) -> None:
        check_ranges(self, "kalman")
        if not isinstance(self.nominal_model, bool):
            raise MecanumError(
                "kalman.nominal_model: expected true or false, got "
                f"{_checks.show(self.nominal_model)}"
            )
        for name in (
            "travel_noise",
            "kappa_walk",
            "kappa_initial_std",
            "gate_chi2",
            "skid_threshold",
        ):
            _checks.positive(f"kalman.{name}", getattr(self, name))
        for name in ("fix_sigma_xy", "fix_sigma_heading"):
            if getattr(self, name) is not None:
                _checks.positive(f"kalman.{name}", getattr(self, name))
        _checks.nonnegative("kalman.output_time_constant", self.output_time_constant)
        _checks.nonnegative("kalman.kappa_common_std", self.kappa_common_std)
        _checks.nonnegative("kalman.skid_floor", self.skid_floor)
        _checks.kappa_bounds("kalman", self.kappa_min, self.kappa_max)
        _check_count("kalman.max_rejections", self.max_rejections)


KALMAN_FIX_SIGMA_MIN = (0.005, 0.005)
"""The fix standard deviations (m, rad) the Kalman filter assumes with no scenario and
``kalman.fix_sigma_*`` unset (the deployable Controller: a real camera, whose noise it does
not know), and the smallest the rectifier's kappa validation allows for
(:func:`~mecanum.estimation.rectification.make_rectifier`)."""

KALMAN_CAMERA_SIGMA_MIN = (0.002, 0.002)
"""The smallest fix standard deviations (m, rad) the Kalman filter takes from a scenario's
camera (:func:`kalman_for_vision`): an exact fix is still compared with a model that is not
exact (the per-wheel random-walk slip). Measured with exact fixes: on direction-dependent
slip (four floors of lateral loss 0.05-0.2 and reverse slip per wheel) 2 mm gave 1.21-1.55x
the oracle (mean 1.38x), 5 mm 1.48-1.85x (1.68x), 3 mm 1.48x; on the kinematic benchmark
rows 6.06 / 6.76 / 6.26 mm against 6.10 / 6.77 / 6.43; on the traction plant 3.13 against
3.16 mm; what it costs: MuJoCo 19.4 against 18.0 mm (its slip is no per-wheel factor), and
OU slip the same on average (1.72x / 1.70x the oracle on two sets of ten seeds against
1.75x / 1.71x)."""


def kalman_for_vision(kalman: KalmanParams, vision: VisionParams) -> KalmanParams:
    """``kalman`` with unset fix standard deviations taken from the scenario's camera:
    ``vision.noise_xy`` and ``vision.noise_heading``, each at least
    :data:`KALMAN_CAMERA_SIGMA_MIN`. A filter told the fixes are better than they are
    trusts their noise: with realistic fixes (10 mm, 0.5 degrees) and the former fixed
    5 mm / 5 mrad the Kalman filter was 5.0x the oracle, with the camera's values 4.2x
    (``benchmarks/slip_learning.py --cases realistic``)."""
    xy, th = kalman.fix_sigma_xy, kalman.fix_sigma_heading
    cam_xy, cam_th = camera_fix_sigmas(vision, KALMAN_CAMERA_SIGMA_MIN)
    return replace(
        kalman,
        fix_sigma_xy=cam_xy if xy is None else xy,
        fix_sigma_heading=cam_th if th is None else th,
    )


def camera_fix_sigmas(vision: VisionParams, floor: tuple[float, float]) -> tuple[float, float]:
    """The fix standard deviations (m, rad) an estimator assumes from the scenario's camera:
    ``vision.noise_xy`` and ``vision.noise_heading``, each at least ``floor``
    (:data:`KALMAN_CAMERA_SIGMA_MIN` for the Kalman filter's unset ``fix_sigma_*``; the
    rectifier takes the camera's own, flooring them itself where it must)."""
    return (max(vision.noise_xy, floor[0]), max(vision.noise_heading, floor[1]))


@dataclass(frozen=True)
class WpilibParams:
    """Standard deviations handed to WPILib (x m, y m, heading rad).

    The defaults are the best setting of the sweep in ``mecanum compare --sweep-wpilib``
    (state_std s in {0.01, 0.03, 0.1, 0.3} x vision_std v in {0.003, 0.01, 0.03, 0.1, 0.3,
    0.9}, the same for x, y and heading) over the four comparison scenarios: the lowest mean
    tracking-RMS ratio to the oracle, 5.69 at s = 0.3, v = 0.003 (see docs/comparators.md).
    WPILib's vision gain per axis is s²/(s² + sqrt(s²·v²)) = s/(s + v), so only the ratio
    s/v matters: the best setting is the largest ratio of the grid (gain 0.99, a fix is
    taken almost whole), a corner of the grid; ``ideal_gyro`` stays off (no gyro on the
    paper's vehicle).
    """

    state_std: tuple[float, float, float] = (0.3, 0.3, 0.3)
    vision_std: tuple[float, float, float] = (0.003, 0.003, 0.003)
    ideal_gyro: bool = False

    def __post_init__(self) -> None:
        for name in ("state_std", "vision_std"):
            v = getattr(self, name)
            if len(v) != 3:
                raise MecanumError(
                    f"wpilib.{name}: expected 3 values (x, y, heading), got {_checks.show(v)}"
                )
        check_ranges(self, "wpilib")
        if not isinstance(self.ideal_gyro, bool):
            raise MecanumError(
                f"wpilib.ideal_gyro: expected true or false, got {_checks.show(self.ideal_gyro)}"
            )


PLANT_KINDS = ("kinematic", "traction", "mujoco")


@dataclass(frozen=True)
class PlantParams:
    """The true vehicle the simulator runs (``[plant]``).

    ``kinematic``: the paper's plant, slip prescribed by ``[slip]``. ``traction``: a rigid
    chassis on four wheels whose slip emerges from Coulomb friction along each roller axis
    (``friction`` mu, ``cog_height`` m for load transfer, ``creep_speed`` m/s the friction
    law's regularisation; see :mod:`mecanum.traction`). ``mujoco``: an explicit-roller
    model in MuJoCo (``friction`` only; ``pip install 'mecanum[mujoco]'``; see
    :mod:`mecanum.mujoco_plant`).
    """

    kind: str = "kinematic"
    friction: float = 1.0
    cog_height: float = 0.0
    creep_speed: float = 0.01

    def __post_init__(self) -> None:
        if self.kind not in PLANT_KINDS:
            raise MecanumError(
                f"plant.kind: expected one of {', '.join(PLANT_KINDS)}, got "
                f"{_checks.show(self.kind)}"
            )
        check_ranges(self, "plant")
        _checks.positive("plant.friction", self.friction)
        _checks.nonnegative("plant.cog_height", self.cog_height)
        _checks.positive("plant.creep_speed", self.creep_speed)

    @property
    def options(self) -> dict[str, float]:
        """Keyword options of :func:`mecanum.plant.make_plant` for this kind."""
        if self.kind == "mujoco":
            return {"friction": self.friction}
        if self.kind == "traction":
            return {
                "friction": self.friction,
                "cog_height": self.cog_height,
                "creep_speed": self.creep_speed,
            }
        return {}


def _wheel(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= 4:
        raise MecanumError(f"{name}: expected a wheel 1-4 (0: none), got {_checks.show(value)}")
    return int(value)


def _window(name: str, start: float, end: float) -> None:
    _checks.nonnegative(f"{name}_start", start)
    if isinstance(end, bool) or not isinstance(end, (int, float, np.integer, np.floating)):
        raise MecanumError(f"{name}_end: expected a number, got {_checks.show(end)}")
    if not end > start:
        raise MecanumError(
            f"{name}_end: expected after {name}_start ({start} s), got {_checks.show(end)} s"
        )


@dataclass(frozen=True)
class FaultParams:
    """Faults of the drives, the encoders and the vision fixes (``[faults]``), each with its
    unit; windows are [start, end) s of simulated time (``end = inf``: to the end). All draws
    come from a generator seeded by ``seed``.

    Actuators: ``dead_wheel`` gives no torque; ``locked_wheel`` is braked (its rate held at
    zero; traction plant only); ``torque_limits`` (4, N·m) replace the vehicle's limit per
    wheel; ``actuator_lag`` (s) is a first-order lag between command and torque.
    Encoders: ``counts_per_rev`` (4) per wheel (replaces ``encoder.counts_per_rev``);
    ``glitch_rate`` (1/s per wheel) jumps of ``glitch_counts`` counts (a count is 2π/4096
    rad on an ideal encoder), kept from then on; ``stuck_wheel``'s reading freezes; the drives'
    wheel-rate measurement gets Gaussian noise ``rate_noise`` (rad/s).
    Fixes: ``fix_latency_jitter`` (s) extra delay, uniform in [0, jitter] per fix (fixes
    arrive out of order when it exceeds the period); a fraction ``stale_fraction`` of the fixes
    arrives ``stale_delay`` s late (older than an estimator's history); a fraction
    ``future_fraction`` is stamped ``future_offset`` s ahead of its capture; dropouts
    (``vision.dropout``) come in bursts of mean length ``burst_length`` fixes
    (Gilbert-Elliott; 1 = independent).
    """

    dead_wheel: int = 0
    dead_start: float = 0.0
    dead_end: float = float("inf")
    locked_wheel: int = 0
    locked_start: float = 0.0
    locked_end: float = float("inf")
    torque_limits: tuple[float, ...] = ()
    actuator_lag: float = 0.0
    counts_per_rev: tuple[float, ...] = ()
    glitch_rate: float = 0.0
    glitch_counts: int = 1
    stuck_wheel: int = 0
    stuck_start: float = 0.0
    stuck_end: float = float("inf")
    rate_noise: float = 0.0
    fix_latency_jitter: float = 0.0
    stale_fraction: float = 0.0
    stale_delay: float = 5.0
    future_fraction: float = 0.0
    future_offset: float = 1.0
    burst_length: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("torque_limits", "counts_per_rev"):
            v = getattr(self, name)
            _check_type(f"faults.{name}", v, "tuple")
            if v and len(v) != 4:
                raise MecanumError(f"faults.{name}: expected 4 values, got {_checks.show(v)}")
        check_ranges(self, "faults")
        for name in ("dead", "locked", "stuck"):
            _wheel(f"faults.{name}_wheel", getattr(self, f"{name}_wheel"))
            _window(f"faults.{name}", getattr(self, f"{name}_start"), getattr(self, f"{name}_end"))
        if self.torque_limits:  # 4 of them (checked above)
            for i, v in enumerate(self.torque_limits):
                _checks.nonnegative(f"faults.torque_limits[{i}]", v)
        _checks.nonnegative("faults.actuator_lag", self.actuator_lag)
        if self.counts_per_rev:  # 4 of them (checked above)
            for i, v in enumerate(self.counts_per_rev):
                if not (float(v) == int(v) and 0 <= v <= 2**31):
                    raise MecanumError(
                        f"faults.counts_per_rev[{i}]: expected an integer in [0, 2^31], got {v!r}"
                    )
        _checks.nonnegative("faults.glitch_rate", self.glitch_rate)
        if isinstance(self.glitch_counts, bool) or not isinstance(self.glitch_counts, int):
            raise MecanumError(
                f"faults.glitch_counts: expected an integer, got {_checks.show(self.glitch_counts)}"
            )
        _checks.nonnegative("faults.rate_noise", self.rate_noise)
        _checks.nonnegative("faults.fix_latency_jitter", self.fix_latency_jitter)
        _checks.in_range("faults.stale_fraction", self.stale_fraction, 0.0, 1.0)
        _checks.positive("faults.stale_delay", self.stale_delay)
        _checks.in_range("faults.future_fraction", self.future_fraction, 0.0, 1.0)
        _checks.positive("faults.future_offset", self.future_offset)
        if not self.burst_length >= 1.0 or not math.isfinite(self.burst_length):
            raise MecanumError(
                "faults.burst_length: expected a mean burst length >= 1 fix, got "
                f"{self.burst_length!r}"
            )
        _check_seed("faults.seed", self.seed)
