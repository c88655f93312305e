"""20 % outliers of 1 m on many seeds and slips: what the doubt test lets through.

    python benchmarks/outlier_sweep.py                    # seeds 10-29 x constant, uneven, varying
    python benchmarks/outlier_sweep.py --seeds 0-49 --estimators kalman,both

The benchmark with exact fixes every 3 s, 20 % of them 1 m off (``vision.outliers = 0.2``,
``outlier_size = 1``), for every compiled estimator that uses fixes. Per estimator, over all
runs: the tracking RMS over the same run without outliers (the slip-learning issue's target:
<= 2x) and over its *perfect rejector* (the same run with exactly the outlying fixes dropped:
what an estimator that recognised every outlier would do; a rejected first fix or two in a
row cost it too), and what became of the outliers and of the true fixes (``fixes.csv``
verdicts: an outlier ``accepted`` or re-anchoring the estimator, ``agreed``/``forced``, is a
miss; a true fix ``rejected`` is one lost).
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import time

import numpy as np

from mecanum.batch import simulate_many
from mecanum.estimation import registry
from mecanum.scenario import from_dict

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from slip_learning import IDEAL, _perfect_rejector

SLIPS = ("constant", "uneven", "varying")


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = (int(x) for x in text.split("-"))
        return list(range(a, b + 1))
    return [int(x) for x in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="10-29", help="a-b or a,b,c (10-29)")
    ap.add_argument("--estimators", default="")
    a = ap.parse_args(argv)
    ests = (
        a.estimators.split(",")
        if a.estimators
        else [e for e in registry.names(uses_fixes=True, compiled=True) if e != registry.RECTIFIED]
    )
    t0 = time.perf_counter()
    runs = []
    for slip in SLIPS:
        for s in _seeds(a.seeds):
            for e in ests:
                for frac in (0.0, 0.2):
                    vis = {**IDEAL, "outliers": frac, "outlier_size": 1.0, "seed": s}
                    runs.append(((slip, s, e, frac), {"slip": {"kind": slip}, "vision": vis}))
    scen = [
        from_dict(
            {"name": "o", "trajectory": {"kind": "benchmark"}, "estimator": {"kind": k[2]}, **d}
        )
        for k, d in runs
    ]
    res = dict(zip([k for k, _ in runs], simulate_many(scen), strict=True))
    dirty = [
        (f"{k[0]}-{k[1]}", k[2], {"trajectory": {"kind": "benchmark"}, **d})
        for k, d in runs
        if k[3] > 0.0
    ]
    best = _perfect_rejector(dirty)
    key = "tracking_position_rms_m"
    print(
        f"{len(runs) // 2} runs per kind ({len(SLIPS)} slips x {len(_seeds(a.seeds))} seeds x "
        f"{len(ests)} estimators)\n"
    )
    for e in ests:
        r_clean, r_best, verdicts = [], [], collections.Counter()
        for slip in SLIPS:
            for s in _seeds(a.seeds):
                d = res[slip, s, e, 0.2]
                r_clean.append((d.metrics[key] / res[slip, s, e, 0.0].metrics[key], f"{slip}-{s}"))
                r_best.append((d.metrics[key] / best[f"{slip}-{s}", e], f"{slip}-{s}"))
                ft = d.fix_table
                out = np.hypot(ft["x_fix"] - ft["x_true"], ft["y_fix"] - ft["y_true"]) > 0.5
                for o, v in zip(out, ft["verdict"], strict=True):
                    verdicts[("outlier " if o else "true ") + str(v)] += 1
        n = len(r_clean)
        wc, wb = max(r_clean), max(r_best)
        print(
            f"{e:22s} / clean: median {statistics.median(x for x, _ in r_clean):.2f}x, "
            f"> 2x in {sum(x > 2 for x, _ in r_clean)}/{n}, worst {wc[0]:.2f}x ({wc[1]}); "
            f"/ perfect rejector: median {statistics.median(x for x, _ in r_best):.2f}x, "
            f"> 2x in {sum(x > 2 for x, _ in r_best)}/{n}, worst {wb[0]:.2f}x ({wb[1]})"
        )
        print(f"{'':22s} fixes: " + ", ".join(f"{k} {v}" for k, v in sorted(verdicts.items())))
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
