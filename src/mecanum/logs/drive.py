"""One drive as a robot records it: odometry samples, vision fixes, and (from a simulator) truth.

Times are seconds on the log's own clock (a robot's FPGA clock, or the simulator's time since
the start of the run); poses are world frame (x, y in m, heading in rad, counter-clockwise
from world +x, continuous: not wrapped); wheels are ordered FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MecanumError
from ..params import VehicleParams


def _as(name: str, value: object, shape: tuple[int | None, ...], finite: bool = True):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise MecanumError(f"{name}: expected numbers") from None
    if a.ndim != len(shape) or any(
        n is not None and n != m for n, m in zip(shape, a.shape, strict=True)
    ):
        want = " x ".join("N" if n is None else str(n) for n in shape)
        got = " x ".join(map(str, a.shape)) or "a scalar"
        raise MecanumError(f"{name}: expected an array of {want}, got {got}")
    if finite and not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a))[0][0])
        raise MecanumError(f"{name}: row {bad} is not finite")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class DriveLog:
    """A drive's samples, checked on construction (a :class:`MecanumError` names the field).

    Odometry (N samples, strictly increasing ``t``):

    - ``t`` (N,) s: when the wheels (and gyro) were read;
    - ``wheel_positions`` (N, 4) m: distance each wheel's rim has turned, R_w x angle
      (WPILib's ``MecanumDriveWheelPositions``);
    - ``gyro`` (N,) rad or None: the gyro's heading at ``t`` (continuous);
    - ``commands`` (N, 4) rad/s or None: the wheel-rate set-points in force at ``t``.

    Vision fixes (F of them, in arrival order; F may be 0):

    - ``fix_arrival`` (F,) s: when the fix reached the robot program (non-decreasing);
    - ``fix_capture`` (F,) s: when the pose was measured (<= its arrival);
    - ``fix_pose`` (F, 3): the measured pose;
    - ``fix_std`` (F, 3) (m, m, rad): the standard deviations it was reported with (NaN
      where the log has none).

    Truth, only from a simulator (None otherwise): ``true_pose`` (N, 3) and ``true_slip``
    (N, 4) at ``t``. ``vehicle``: the geometry the log was recorded with, when known.
    ``source``: where it was read from (for messages).
    """

    t: np.ndarray
    wheel_positions: np.ndarray
    fix_arrival: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fix_capture: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fix_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    fix_std: np.ndarray | None = None
    gyro: np.ndarray | None = None
    commands: np.ndarray | None = None
    true_pose: np.ndarray | None = None
    true_slip: np.ndarray | None = None
    vehicle: VehicleParams | None = None
    source: str = ""

    def __post_init__(self) -> None:
        s = object.__setattr__
        t = _as("t", self.t, (None,))
        n = t.shape[0]
        if n < 2:
            raise MecanumError(f"t: expected at least 2 odometry samples, got {n}")
        if not (np.diff(t) > 0).all():
            bad = int(np.argmax(np.diff(t) <= 0)) + 1
            raise MecanumError(f"t: sample {bad} is not later than the one before")
        s(self, "t", t)
        s(self, "wheel_positions", _as("wheel_positions", self.wheel_positions, (n, 4)))
        for name in ("gyro", "commands", "true_pose", "true_slip"):
            v = getattr(self, name)
            if v is not None:
                shape = {"gyro": (n,), "commands": (n, 4), "true_pose": (n, 3)}.get(name, (n, 4))
                s(self, name, _as(name, v, shape))
        arrival = _as("fix_arrival", self.fix_arrival, (None,))
        f = arrival.shape[0]
        capture = _as("fix_capture", self.fix_capture, (f,))
        s(self, "fix_arrival", arrival)
        s(self, "fix_capture", capture)
        s(self, "fix_pose", _as("fix_pose", self.fix_pose, (f, 3)))
        std = np.full((f, 3), np.nan) if self.fix_std is None else self.fix_std
        std = _as("fix_std", std, (f, 3), finite=False)
        if (std <= 0).any() or np.isinf(std).any():
            raise MecanumError("fix_std: expected positive finite numbers (or NaN: not logged)")
        s(self, "fix_std", std)
        if f and (np.diff(arrival) < 0).any():
            bad = int(np.argmax(np.diff(arrival) < 0)) + 1
            raise MecanumError(f"fix_arrival: fix {bad} arrived before the one before it")
        if f and (capture > arrival).any():
            bad = int(np.argmax(capture > arrival))
            raise MecanumError(f"fix_capture: fix {bad} was captured after it arrived")
        if self.vehicle is not None and not isinstance(self.vehicle, VehicleParams):
            raise MecanumError("vehicle: expected a VehicleParams")

    @property
    def duration(self) -> float:
        """Seconds from the first odometry sample to the last."""
        return float(self.t[-1] - self.t[0])

    @property
    def has_truth(self) -> bool:
        """Whether the log holds the true pose (a simulated drive)."""
        return self.true_pose is not None
