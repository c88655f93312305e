"""How well could any fix-learner track OU slip? A bound for the slip-learning issue's OU case.

    python benchmarks/ou_bound.py                      # seeds 100-109
    python benchmarks/ou_bound.py --seeds 200,201,202

The OU case of ``slip_learning.py`` (per-wheel Ornstein-Uhlenbeck slip, mean 0.05, sd 0.025,
10 s; exact fixes every 3 s). The *hold bound* is the estimate of an estimator better than
any that learns slip from fixes: at each fix it knows the true pose and the true
instantaneous kappa = 1 - s of every wheel (fixes only ever give the average over the last
interval) and dead-reckons with that kappa until the next fix; before the first fix kappa = 1,
like everyone. It is computed from the Kalman run's own log (true pose, wheel rates and true
slip every 10 ms, the plant's kinematics), so its error is only the slip's change within a
fix interval. Printed per seed: its estimation RMS, whole run and from the first fix on,
beside the Kalman filter's estimation and tracking RMS and the oracle's tracking RMS.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys

import numpy as np

from mecanum.batch import simulate_many
from mecanum.kinematics import jacobian_pinv, wheel_step
from mecanum.params import VehicleParams
from mecanum.scenario import from_dict

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from slip_learning import case_data


def hold_bound(r, period: float) -> tuple[float, float]:
    """(whole-run, from-the-first-fix) estimation RMS of the hold bound on run ``r``, m."""
    v = VehicleParams()
    jp = v.wheel_radius * jacobian_pinv(v)
    c = r.column
    t = c("t")
    dt = t[1] - t[0]
    w = np.stack([c(f"w{i}") for i in range(1, 5)], 1)
    kappa = 1.0 - np.stack([c(f"slip{i}") for i in range(1, 5)], 1)
    true = np.stack([c("x_true"), c("y_true"), c("theta_true")], 1)
    pose, kh = true[0].copy(), np.ones(4)
    err = np.zeros(t.size)
    every = round(period / dt)
    for k in range(t.size):
        if k > 0 and k % every == 0:
            pose, kh = true[k].copy(), kappa[k].copy()
        err[k] = np.hypot(*(pose[:2] - true[k, :2]))
        if k + 1 < t.size:
            wheel_step(jp, kh, 0, 0.5 * (w[k] + w[k + 1]) * dt, pose, 0)
    return float(np.sqrt(np.mean(err**2))), float(np.sqrt(np.mean(err[every:] ** 2)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=",".join(str(s) for s in range(100, 110)))
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    data = case_data("ou", seeds)
    scen = []
    for lab, d in data:
        for est in ("kalman", "oracle"):
            dd = copy.deepcopy(d)
            dd.update(name=f"{lab}_{est}", estimator={"kind": est}, output={"log_period": 0.01})
            scen.append(from_dict(dd))
    res = simulate_many(scen)
    period = float(data[0][1]["vision"]["period"])
    rows = []
    print(
        f"{'run':10s} {'bound est':>10s} {'after fix 1':>12s} {'kalman est':>11s} "
        f"{'kalman trk':>11s} {'oracle trk':>11s}   (mm)"
    )
    for i, (lab, _) in enumerate(data):
        kal, ora = res[2 * i], res[2 * i + 1]
        b, b1 = hold_bound(kal, period)
        row = (
            b,
            b1,
            kal.metrics["estimation_position_rms_m"],
            kal.metrics["tracking_position_rms_m"],
            ora.metrics["tracking_position_rms_m"],
        )
        rows.append(row)
        print(f"{lab:10s} " + " ".join(f"{1e3 * x:11.2f}" for x in row))
    mean = [statistics.mean(r[j] for r in rows) for j in range(5)]
    print(f"{'mean':10s} " + " ".join(f"{1e3 * x:11.2f}" for x in mean))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
