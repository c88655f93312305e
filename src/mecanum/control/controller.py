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

from .._jit import njit
from ..errors import MecanumError
from ..estimation.kalman import (
    KalmanParams,
    kalman_encoder,
    kalman_estimate,
    kalman_fix,
    make_kalman,
)
from ..estimation.rectification import (
    make_config,
    make_state,
    rectifier_encoder,
    rectifier_estimate,
    rectifier_fix,
)
from ..kinematics import jacobian, jacobian_pinv
from ..params import (
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
)
from .position import position_step
from .servo import design, servo_step

EST_ORACLE = 0
EST_ENCODER = 1  # odometry / symptomatic / preventive / both: the rectifier core
EST_EXTERNAL = 2  # an estimate supplied from outside (e.g. WPILib's estimator)
EST_KALMAN = 3  # the multi-rate EKF of mecanum.estimation.kalman


class ControllerConfig(NamedTuple):
    """Constant numbers of the controller (derived from the parameter dataclasses)."""

    servo_period: float
    n_pos: int
    n_enc: int
    h_rate: np.ndarray
    k: np.ndarray
    tau_max: float
    anti_windup: bool
    kp: np.ndarray
    speed_limit: float
    yaw_rate_limit: float
    j_over_r: np.ndarray
    wheel_limit: float
    jp_r: np.ndarray
    est_kind: int


class ControllerState(NamedTuple):
    """Mutable arrays of the controller (besides the estimator's)."""

    z: np.ndarray  # (4,) servo integrators
    wheel_ref: np.ndarray  # (4,) rad/s, held between position samples
    est: np.ndarray  # (3,) current estimate, world
    tau: np.ndarray  # (4,) last torques, N·m


def make_controller(
    vehicle: VehicleParams,
    timing: TimingParams,
    servo: ServoParams,
    position: PositionParams,
    est_kind: int,
):
    """(ControllerConfig, ControllerState, ServoGains) for the given parameters."""
    gains = design(vehicle, servo, timing.servo_period)
    cfg = ControllerConfig(
        servo_period=float(timing.servo_period),
        n_pos=timing.position_ticks,
        n_enc=timing.encoder_ticks,
        h_rate=np.ascontiguousarray(gains.h_rate),
        k=np.ascontiguousarray(gains.k),
        tau_max=float(vehicle.torque_limit),
        anti_windup=bool(servo.anti_windup),
        kp=np.array(position.kp, dtype=float),
        speed_limit=float(position.speed_limit),
        yaw_rate_limit=float(position.yaw_rate_limit),
        j_over_r=jacobian(vehicle) / vehicle.wheel_radius,
        wheel_limit=float(vehicle.wheel_speed_limit),
        jp_r=vehicle.wheel_radius * jacobian_pinv(vehicle),
        est_kind=int(est_kind),
    )
    st = ControllerState(np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(4))
    return cfg, st, gains


@njit
def controller_tick(
    cc, cs, rcfg, rst, kcfg, kst, tick, theta_meas, rate_meas, fix, r, r_dot, ir, outside_pose
):
    """One servo tick of the controller (see the module docstring for the schedule).

    theta_meas (4,) rad: encoder reading (used on encoder ticks); rate_meas (4,) rad/s: the
    drives' wheel rates; fix (5,): the fix record [arrived this tick (1/0), capture time s,
    x m, y m, theta rad]; r, r_dot (N, 3): reference poses and rates, row ``ir`` used on
    position ticks; outside_pose (3,): the estimate for the oracle / external estimators.
    (rcfg, rst) is the rectifier, (kcfg, kst) the Kalman filter (kcfg = kst = None when the
    estimator is not the Kalman filter: numba then compiles a specialisation without it).
    Torques land in cs.tau.
    """
    t = tick * cc.servo_period
    encoder_tick = tick > 0 and tick % cc.n_enc == 0
    has_fix = fix[0] > 0.5
    if kst is None:  # resolved at compile time: one specialisation per estimator family
        if encoder_tick:
            rectifier_encoder(rcfg, cc.jp_r, rst, t, theta_meas)
        if has_fix and (rcfg.symptomatic or rcfg.preventive > 0):  # else fixes are unused
            rectifier_fix(rcfg, rst, fix)
        if cc.est_kind == EST_ENCODER:
            rectifier_estimate(rst, cs.est)
        else:
            for j in range(3):
                cs.est[j] = outside_pose[j]
        kappa, k0 = rst.kappa, 0
    else:
        if encoder_tick:
            kalman_encoder(kcfg, cc.jp_r, kst, t, theta_meas)
        if has_fix:
            kalman_fix(kcfg, cc.jp_r, kst, fix)
        kalman_estimate(kst, cs.est)
        kappa, k0 = kst.x, 3
    if tick % cc.n_pos == 0:
        position_step(
            cc.kp,
            cc.speed_limit,
            cc.yaw_rate_limit,
            cc.j_over_r,
            cc.wheel_limit,
            kappa,
            k0,
            r,
            r_dot,
            ir,
            cs.est,
            cs.wheel_ref,
        )
    servo_step(cc.h_rate, cc.k, cc.tau_max, cc.anti_windup, rate_meas, cs.wheel_ref, cs.z, cs.tau)


def make_estimators(
    est_kind: int,
    vehicle: VehicleParams,
    timing: TimingParams,
    rect: RectificationParams,
    kalman: KalmanParams,
    history_s: float,
    initial_pose: object = (0.0, 0.0, 0.0),
    initial_angles: object = (0.0, 0.0, 0.0, 0.0),
):
    """(rcfg, rst, kcfg, kst): the rectifier and, for ``EST_KALMAN`` only, the Kalman filter
    (otherwise kcfg = kst = None). The rectifier also carries kappa = 1 for the oracle and
    external estimators."""
    kal = est_kind == EST_KALMAN
    rcfg = make_config(rect, timing.encoder_period)
    rst = make_state(
        rect, timing.encoder_period, 0.0 if kal else history_s, initial_pose, initial_angles
    )
    if not kal:
        return rcfg, rst, None, None
    kcfg, kst = make_kalman(
        kalman, vehicle.wheel_radius, timing.encoder_period, history_s, initial_pose, initial_angles
    )
    return rcfg, rst, kcfg, kst


class Controller:
    """Deployable controller: call :meth:`tick` once per servo period.

    ``tick(wheel_angles, wheel_rates, r, r_dot, fix=None)`` with angles (4,) rad from the
    encoders, rates (4,) rad/s from the drives, the reference pose and rate (world), and an
    optional fix ``(capture_time_s, (x, y, theta))``; returns the torques (4,) N·m.
    ``estimator`` is ``"rectified"`` (odometry with the given rectification; all off = plain
    odometry) or ``"kalman"``. The same compiled tick runs inside the simulator.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        timing: TimingParams | None = None,
        servo: ServoParams | None = None,
        position: PositionParams | None = None,
        rectification: RectificationParams | None = None,
        estimator: str = "rectified",
        kalman: KalmanParams | None = None,
        history_s: float = 2.0,
        initial_pose: object = (0.0, 0.0, 0.0),
        initial_angles: object = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        if estimator not in ("rectified", "kalman"):
            raise MecanumError(f"estimator: expected 'rectified' or 'kalman', got {estimator!r}")
        timing = timing or TimingParams()
        kind = EST_KALMAN if estimator == "kalman" else EST_ENCODER
        self.cfg, self.state, self.gains = make_controller(
            vehicle, timing, servo or ServoParams(), position or PositionParams(), kind
        )
        self.rect_cfg, self.rect_state, self.kalman_cfg, self.kalman_state = make_estimators(
            kind,
            vehicle,
            timing,
            rectification or RectificationParams(),
            kalman or KalmanParams(),
            history_s,
            initial_pose,
            initial_angles,
        )
        self._tick = 0
        self._nofix = np.zeros(3)
        self._fix = np.zeros(5)  # the fix record [arrived, capture time, x, y, theta]
        self._ref = np.zeros((2, 3))  # rows: r, r_dot

    @property
    def time(self) -> float:
        """Controller time of the next tick, s."""
        return self._tick * self.cfg.servo_period

    @property
    def estimate(self) -> np.ndarray:
        """Pose estimate used by the last tick (x m, y m, theta rad), world."""
        return self.state.est.copy()

    @property
    def kappa(self) -> np.ndarray:
        """Effective-radius factors (4,) in use."""
        if self.cfg.est_kind == EST_KALMAN:
            return self.kalman_state.x[3:].copy()
        return self.rect_state.kappa.copy()

    def tick(self, wheel_angles, wheel_rates, r, r_dot, fix=None) -> np.ndarray:
        """Run one servo period; see the class docstring. Returns torques (4,) N·m."""
        theta = np.asarray(wheel_angles, dtype=np.float64)
        rate = np.asarray(wheel_rates, dtype=np.float64)
        if (
            theta.shape != (4,)
            or rate.shape != (4,)
            or np.shape(r) != (3,)
            or np.shape(r_dot) != (3,)
        ):
            raise MecanumError(
                "tick: expected wheel_angles (4,), wheel_rates (4,), r (3,), r_dot (3,), got "
                f"{theta.shape}, {rate.shape}, {np.shape(r)}, {np.shape(r_dot)}"
            )
        self._ref[0] = r
        self._ref[1] = r_dot
        rec = self._fix
        rec[0] = 0.0
        if fix is not None:
            tc = float(fix[0])
            fp = np.asarray(fix[1], dtype=np.float64)
            if fp.shape != (3,) or not (np.all(np.isfinite(fp)) and np.isfinite(tc)):
                raise MecanumError(f"fix: expected (finite time, finite pose (3,)), got {fix!r}")
            rec[0], rec[1] = 1.0, tc
            rec[2:] = fp
        controller_tick(
            self.cfg,
            self.state,
            self.rect_cfg,
            self.rect_state,
            self.kalman_cfg,
            self.kalman_state,
            self._tick,
            theta,
            rate,
            rec,
            self._ref[0:1],
            self._ref[1:2],
            0,
            self._nofix,
        )
        self._tick += 1
        return self.state.tau.copy()
