"""The whole on-vehicle wiring, once: a Controller, a plant, a camera, at 1 kHz.

    python examples/vehicle_loop.py --plant traction --friction 0.5 --estimator kalman
    python examples/vehicle_loop.py --plant mujoco          # needs pip install 'mecanum[mujoco]'

On a real vehicle the plant is the robot: read the encoders and the drives' rates, call
``Controller.tick`` once per servo period, send the torques, and hand it each camera fix with
the time the image was taken. Here any plant of ``mecanum.plant`` stands in for the robot and
a camera stub takes a fix of the true pose every ``--fix-period`` s, delivered
``--latency`` s later with noise. Prints the tracking error and what the estimator did.
"""

from __future__ import annotations

import argparse
import math
from collections import deque

import numpy as np

from mecanum import slip, trajectory
from mecanum.control.controller import Controller
from mecanum.params import VehicleParams
from mecanum.plant import KinematicSlipPlant, MujocoPlant, TractionPlant


class CameraStub:
    """A fix of the true pose every ``period`` s, arriving ``latency`` s later with Gaussian
    noise (``sigma`` m on x and y, ``sigma`` rad on the heading); seeded."""

    def __init__(self, period: float, latency: float, sigma: float, seed: int = 0) -> None:
        self.period, self.latency, self.sigma = period, latency, sigma
        self._rng = np.random.default_rng(seed)
        self._queue: deque[tuple[float, float, np.ndarray]] = deque()
        self._next = period

    def sense(self, t: float, true_pose: np.ndarray) -> tuple[float, np.ndarray] | None:
        """Capture at its instants; return the fix arriving at time t, if any."""
        if t >= self._next - 1e-12:
            noisy = true_pose + self.sigma * self._rng.standard_normal(3)
            self._queue.append((t + self.latency, t, noisy))
            self._next += self.period
        if self._queue and self._queue[0][0] <= t + 1e-12:
            _, captured, pose = self._queue.popleft()
            return captured, pose
        return None


def make_plant(kind: str, vehicle: VehicleParams, friction: float, period: float):
    if kind == "kinematic":
        return KinematicSlipPlant(vehicle, slip.scenario("varying"), period)
    if kind == "traction":
        return TractionPlant(vehicle, friction=friction, period_s=period)
    if kind == "mujoco":
        return MujocoPlant(vehicle, friction=friction, period_s=period)
    raise SystemExit(f"--plant: expected kinematic, traction or mujoco, got {kind!r}")


def run(
    plant_kind: str,
    estimator: str,
    friction: float,
    duration: float,
    fix_period: float,
    latency: float,
    sigma: float,
) -> dict[str, float]:
    """Drive the benchmark for ``duration`` s; returns tracking RMS / final (m) and counters."""
    vehicle = VehicleParams()
    period = 1e-3
    ctl = Controller(vehicle, estimator=estimator, initial_angles=None)
    plant = make_plant(plant_kind, vehicle, friction, period)
    camera = CameraStub(fix_period, latency, sigma)
    ref = trajectory.benchmark()
    n = round(duration / period)
    r, r_dot = ref.sample(np.arange(n) * period)
    sq = 0.0
    err = 0.0
    for i in range(n):
        t = i * period
        fix = camera.sense(t, plant.pose)
        torques = ctl.tick(plant.wheel_angles, plant.wheel_rates, r[i], r_dot[i], fix=fix, t=t)
        plant.step(torques, period)
        err = math.hypot(*(plant.pose[:2] - r[i, :2]))
        sq += err * err
    return {"tracking_rms_m": math.sqrt(sq / n), "tracking_final_m": err, **ctl.counters}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="kinematic", help="kinematic, traction or mujoco")
    ap.add_argument("--estimator", default="kalman", help="any compiled estimator's name")
    ap.add_argument("--friction", type=float, default=1.0, help="floor mu (physics plants)")
    ap.add_argument("--duration", type=float, default=20.0, help="s of the benchmark")
    ap.add_argument("--fix-period", type=float, default=3.0, help="s between camera fixes")
    ap.add_argument("--latency", type=float, default=0.1, help="camera latency, s")
    ap.add_argument("--sigma", type=float, default=0.005, help="camera noise, m and rad")
    a = ap.parse_args(argv)
    out = run(a.plant, a.estimator, a.friction, a.duration, a.fix_period, a.latency, a.sigma)
    for key, value in out.items():
        print(f"{key:>20}: {value:.4g}" if isinstance(value, float) else f"{key:>20}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
