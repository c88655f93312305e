"""How well could any fix-learner track OU slip? Closed-loop limits for the slip-learning issue.

    python benchmarks/ou_bound.py                      # seeds 100-109, ideal fixes
    python benchmarks/ou_bound.py --seeds 200,201,202
    python benchmarks/ou_bound.py --case realistic     # the same floors, realistic fixes

The OU case of ``slip_learning.py``: per-wheel Ornstein-Uhlenbeck slip (mean 0.05, sd 0.025,
10 s), a fix every 3 s, the benchmark trajectory. Beside the oracle (true pose, kappa = 1)
and the Kalman filter, two *fix-limit* comparators run in the same closed loop (the
simulator's Python-level estimator path, the one WPILib is fed through). Each cheats where
an estimator that learns slip from fixes cannot:

- ``fix-limit``: at every fix it takes the true pose and every wheel's true slip *averaged
  over the interval since the previous fix*, and dead-reckons with those factors until the
  next fix. A fix tells at most that much: it measures the interval's displacement, three
  numbers, where the four wheels' average factors are four (so a real learner needs several
  intervals, and by then the slip has moved on). With realistic fixes it takes the true
  pose when a fix arrives (dropped fixes never do), so it is the limit of a camera without
  noise, latency or outliers;
- ``fix-limit-instant``: the same, but with every wheel's true slip *at the fix* (what no
  fix shows: the slip of the coming interval's first instant): the limit of any estimator
  that holds its factors between fixes.

Before the first fix both dead-reckon with kappa = 1, as every estimator does. Neither
predicts the slip's change after the fix (for an OU process the best prediction moves the
factor toward the floor's mean by 1 - exp(-h/10 s) over h s: 14 % at 1.5 s).

Printed per seed: the tracking (true - reference) position RMS of each, whole run and from
the first fix on (mm), then each one's mean and worst ratio to the oracle, the ratios the
issue's targets are stated in.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from mecanum.kinematics import jacobian_pinv, wheel_step
from mecanum.layout import COUNTERS_DTYPE
from mecanum.scenario import from_dict
from mecanum.sim import prepare, run_prepared

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from slip_learning import case_data

TRACK = "tracking_position_rms_m"
AFTER = "tracking_position_rms_after_first_fix_m"


class FixLimit:
    """A fix-limit comparator (see the module docstring) with the interface the simulator
    feeds a Python-level estimator through (``encoder``, ``fix``, ``estimate``, ``kappa``,
    ``counters``).

    ``slip`` is the plant's slip over the coming servo step (its state record's field,
    read at every encoder sample: the simulator writes it before the step); ``true_pose``
    the plant's pose (3,), read at each fix; ``instant`` picks the slip at the fix instead
    of the interval's average.
    """

    def __init__(self, vehicle, slip: np.ndarray, true_pose: np.ndarray, instant: bool) -> None:
        self._jp = vehicle.wheel_radius * jacobian_pinv(vehicle)
        self._slip, self._true, self._instant = slip, true_pose, instant
        self._pose = np.array(true_pose, dtype=float)
        self._kappa = np.ones(4)
        self._prev: np.ndarray | None = None
        self._sum = np.zeros(4)
        self._n = 0
        self.fixes = 0

    def encoder(self, t: float, theta: np.ndarray, true_heading: float | None = None) -> None:
        th = np.array(theta, dtype=float)
        if self._prev is not None:
            wheel_step(self._jp, self._kappa, 0, th - self._prev, self._pose, 0)
        self._prev = th
        self._sum += self._slip
        self._n += 1

    def fix(self, capture_time: float | None, pose: object = None) -> bool:
        if capture_time is None:
            return False
        self._pose[:] = self._true
        if self._instant:
            self._kappa = 1.0 - np.array(self._slip, dtype=float)
        elif self._n:
            self._kappa = 1.0 - self._sum / self._n
        self._sum[:] = 0.0
        self._n = 0
        self.fixes += 1
        return True

    @property
    def estimate(self) -> np.ndarray:
        return self._pose.copy()

    @property
    def kappa(self) -> np.ndarray:
        return self._kappa.copy()

    @property
    def counters(self) -> dict[str, int]:
        out = dict.fromkeys(COUNTERS_DTYPE.names, 0)
        out["fixes_used"] = self.fixes
        return out


def run_one(data: dict, kind: str) -> dict[str, float]:
    """Metrics of one run: ``kind`` an estimator name, or fix-limit[-instant]."""
    d = copy.deepcopy(data)
    limit = kind.startswith("fix-limit")
    d.update(name=kind, estimator={"kind": "oracle" if limit else kind})
    p = prepare(from_dict(d))
    if limit:
        # the oracle's record (kappa = 1, the pose handed in) driven by the comparator
        plant = p.record.plant.state[0]
        p.python_estimator = FixLimit(
            p.scenario.vehicle, plant["slip"], plant["pose"], kind.endswith("instant")
        )
    run_prepared(p)
    res = p.result()
    if limit and res.counters["fixes_used"] == 0:
        raise SystemExit(f"{kind}: no fix reached the comparator")
    return res.metrics


KINDS = ("oracle", "kalman", "fix-limit", "fix-limit-instant")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=",".join(str(s) for s in range(100, 110)))
    ap.add_argument("--case", default="ou", choices=("ou", "realistic"))
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    data = case_data(a.case, seeds)
    jobs = [(d, k) for _, d in data for k in KINDS]
    with ThreadPoolExecutor(2) as pool:
        out = list(pool.map(lambda job: run_one(*job), jobs))
    res = {
        (lab, k): out[i * len(KINDS) + j]
        for i, (lab, _) in enumerate(data)
        for j, k in enumerate(KINDS)
    }
    print(f"tracking position RMS, mm: whole run (from the first fix on); case {a.case}\n")
    print(f"{'run':14s}" + "".join(f"{k:>24s}" for k in KINDS))
    for lab, _ in data:
        cells = [
            f"{1e3 * res[lab, k][TRACK]:9.2f} ({1e3 * res[lab, k][AFTER]:6.2f})" for k in KINDS
        ]
        print(f"{lab:14s}" + "".join(f"{c:>24s}" for c in cells))
    print()
    for k in KINDS[1:]:
        whole = [res[lab, k][TRACK] / res[lab, "oracle"][TRACK] for lab, _ in data]
        after = [res[lab, k][AFTER] / res[lab, "oracle"][AFTER] for lab, _ in data]
        print(
            f"{k:18s} / oracle: whole run mean {statistics.mean(whole):.2f}x worst "
            f"{max(whole):.2f}x; from the first fix mean {statistics.mean(after):.2f}x worst "
            f"{max(after):.2f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
