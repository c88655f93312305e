"""The default servo and position loop on random vehicles: accepted, and a 1 m step settles.

    python benchmarks/servo_fit.py                  # 40 vehicles (seed 1) x 0.5, 1, 2, 5 ms
    python benchmarks/servo_fit.py --seed 7 --n 20

Each vehicle is drawn physically plausible: mass 10-250 kg (log-uniform), L and l 0.1-0.5 m,
J_z of a uniform plate of that size (x 0.7-1.3), R_w 0.03-0.2 m, a wheel inertia to match its
size (0.4-0.8 x 0.3-3 x R_w^2 kg m^2, within [1e-4, 2e-2]), D 1e-3-0.1, a torque limit of
1.5-8 x m R_w / 4 and a speed limit of 1.5-4 m/s at the rim. For every servo period the
default design (``ServoParams()``, ``PositionParams()``: automatic torque weight and position
gains) is built and a 1 m step in x is simulated for 12 s with the oracle estimator. Printed:
per period the vehicles refused (with the reason's field), accepted and settled (final error
< 2 mm), accepted but not settled; and the position gains chosen.
"""

from __future__ import annotations

import argparse
import math
import random
import warnings

PERIODS = (5e-4, 1e-3, 2e-3, 5e-3)


def vehicles(seed: int, n: int) -> list[dict[str, float]]:
    rng = random.Random(seed)

    def lu(a: float, b: float) -> float:
        return math.exp(rng.uniform(math.log(a), math.log(b)))

    out = []
    for _ in range(n):
        m = lu(10, 250)
        half_l, half_t = rng.uniform(0.1, 0.5), rng.uniform(0.1, 0.5)
        jz = m * ((2 * half_l) ** 2 + (2 * half_t) ** 2) / 12 * rng.uniform(0.7, 1.3)
        rw = rng.uniform(0.03, 0.2)
        jw = min(max(rng.uniform(0.4, 0.8) * lu(0.3, 3.0) * rw * rw, 1e-4), 2e-2)
        out.append(
            dict(
                mass=m,
                yaw_inertia=jz,
                wheel_inertia=jw,
                wheel_radius=rw,
                half_wheelbase=half_l,
                half_track=half_t,
                viscous_friction=lu(1e-3, 0.1),
                torque_limit=rng.uniform(1.5, 8) * m * rw / 4,
                wheel_speed_limit=rng.uniform(1.5, 4) / rw,
            )
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n", type=int, default=40)
    a = ap.parse_args(argv)
    from mecanum import MecanumError, ServoParams, VehicleParams
    from mecanum.control.cascade import position_gains
    from mecanum.control.servo_design import design
    from mecanum.params import PositionParams, TimingParams
    from mecanum.scenario import Scenario
    from mecanum.sim import simulate
    from mecanum.trajectory import step

    drawn = vehicles(a.seed, a.n)
    print(f"{a.n} vehicles (seed {a.seed}); a 1 m step, oracle estimator, 12 s, settled: < 2 mm")
    for period in PERIODS:
        refused: dict[str, int] = {}
        settled, unsettled, gains = 0, [], []
        timing = TimingParams(servo_period=period, encoder_period=period, duration=12.0)
        for i, v in enumerate(drawn):
            vp = VehicleParams(**v)
            try:
                design(vp, ServoParams(), period)
                kp = position_gains(vp, timing, ServoParams(), PositionParams())
            except MecanumError as exc:
                field = str(exc).split(":")[0]
                refused[field] = refused.get(field, 0) + 1
                continue
            gains.append(kp[0])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(
                    Scenario(
                        trajectory=step((1.0, 0.0, 0.0)),
                        vehicle=vp,
                        timing=timing,
                        estimator="oracle",
                        log_period=0.0,
                    )
                )
            final = res.metrics["tracking_position_final_m"]
            if final < 2e-3:
                settled += 1
            else:
                unsettled.append(f"#{i} {1000 * final:.1f} mm")
        lowered = sum(k < 3.0 for k in gains)
        print(
            f"T_s {1000 * period:g} ms: settled {settled}, not settled {len(unsettled)}"
            f"{' (' + ', '.join(unsettled) + ')' if unsettled else ''}, refused "
            f"{sum(refused.values())} {refused if refused else ''}; position gains below 3 "
            f"on {lowered} (lowest {min(gains, default=3.0):.2f})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
