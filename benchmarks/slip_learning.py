"""Slip learning on floors nobody tuned on: the targets of the slip-learning issue.

Every case is a closed-loop run of each estimator with its default settings (nothing is tuned
per case); the figures are tracking-position RMS (true - reference, m) unless said otherwise,
and ratios to a comparator on the same case.

Cases (``--cases`` selects; all by default):

- ``ou``: Ornstein-Uhlenbeck slip per wheel (mean 0.05, sd 0.025, 10 s), ideal fixes every
  3 s, ``--seeds`` seeds: kalman / oracle (whole run, mean and worst; after the first fix);
- ``realistic``: the same slip with realistic fixes (10 mm, 0.5 deg, 100 ms, 10 % dropouts,
  2 % outliers of 0.5 m): kalman / oracle;
- ``patch``: one wheel at s = 0.3 for 5 s (a wet patch), ideal fixes: kalman vs WPILib and the
  number of exact fixes rejected; ``patch-floor``: the same as a spatial floor patch;
- ``outliers``: 20 % outliers of 1 m: each fix-using estimator's RMS over its clean RMS, and
  over its *perfect-rejector* RMS (the same run with exactly the outlying fixes dropped: what
  an estimator that recognised every outlier would do; a rejected first fix, or two in a
  row, cost that one too);
- ``direction``: lateral loss 0.1 and reverse slip per wheel: kalman / oracle;
- ``traction``: the traction plant at mu 0.3 with twice the benchmark's speeds: kalman vs
  WPILib and every estimator vs odometry;
- ``eight``: a figure-eight at 1 m/s with random slip and a fix every 10 s: every estimator
  vs odometry;
- ``traction-sweep``: the ``traction`` case with realistic fixes on mu 0.2, 0.3 and 0.4 and
  camera seeds 1-6 (18 runs): every estimator vs odometry (mean, worst, runs worse);
- ``traction-seeds``: the ``traction`` case with realistic fixes, mu 0.3, ``--seeds`` camera
  seeds (the same figures);
- ``slip-free``: the benchmark on the kinematic plant without slip, realistic fixes,
  ``--seeds`` camera seeds: every estimator vs odometry (a learner reading fix noise as
  slip shows here);
- ``skid``: wheel 1 at s = 0.999 for 2 s: exact fixes rejected.

Usage: ``python benchmarks/slip_learning.py [--cases ou,patch] [--seeds 100,101,...]``.
"""

from __future__ import annotations

import argparse
import copy
import math
import statistics
import sys
import time
from typing import Any

from mecanum.batch import simulate_many
from mecanum.compare import IDEAL_VISION, REALISTIC_VISION
from mecanum.estimation import registry
from mecanum.scenario import from_dict

IDEAL = dict(IDEAL_VISION)
REALISTIC = {**REALISTIC_VISION, "seed": 7}
OU = {"kind": "random", "mean": [0.05] * 4, "sigma": [0.025] * 4, "time_constant": 10.0}


def _estimators() -> list[str]:
    return [n for n in registry.names(compared=True) if registry.available(registry.spec(n))]


def _run(cases: list[tuple[str, str, dict[str, Any]]]) -> dict[tuple[str, str], dict]:
    scen = []
    for case, est, data in cases:
        d = copy.deepcopy(data)
        d["name"] = f"{case}_{est}"
        d["estimator"] = {"kind": est}
        scen.append(from_dict(d))
    res = simulate_many(scen)
    return {(c, e): {**r.metrics, **r.counters} for (c, e, _), r in zip(cases, res, strict=True)}


def _perfect_rejector(cases: list[tuple[str, str, dict[str, Any]]]) -> dict[tuple[str, str], float]:
    """Tracking RMS of each run with its outlying fixes (offset > 0.5 m) dropped."""
    import numpy as np

    from mecanum.sim import prepare, run_prepared

    out = {}
    for case, est, data in cases:
        d = copy.deepcopy(data)
        d["name"] = f"{case}_{est}_rejector"
        d["estimator"] = {"kind": est}
        p = prepare(from_dict(d))
        plan = p.record.sensors.plan
        plan.ok[np.hypot(plan.offset[:, 0], plan.offset[:, 1]) > 0.5] = False
        run_prepared(p)
        out[case, est] = p.result().metrics["tracking_position_rms_m"]
    return out


def _eight() -> dict[str, Any]:
    return {
        "kind": "moves",
        "v_max": 1.0,
        "a_max": 0.5,
        "omega_max": 1.2,
        "alpha_max": 1.0,
        "moves": [
            {
                "kind": "path",
                "heading": "tangent",
                "pieces": [
                    {"kind": "arc", "center": [0.0, 1.0], "sweep": 2 * math.pi},
                    {"kind": "arc", "center": [0.0, -1.0], "sweep": -2 * math.pi},
                ],
            }
        ]
        * 3,
    }


def _pulse(wheel: int, slip: float, start: float, end: float) -> dict[str, Any]:
    """A ``table`` slip profile: wheel ``wheel`` (1-4) at ``slip`` from ``start`` to ``end``
    s, every wheel at 0 otherwise."""
    on = [0.0] * 4
    on[wheel - 1] = slip
    off = [0.0] * 4
    return {
        "kind": "table",
        "table": [[0.0, *off], [start, *off], [start, *on], [end, *on], [end, *off]],
    }


def _fast_benchmark() -> dict[str, Any]:
    return {
        "kind": "benchmark",
        "v_max": 0.8,
        "a_max": 0.4,
        "omega_max": 1.0,
        "alpha_max": 1.0,
    }


def case_data(case: str, seeds: list[int]) -> list[tuple[str, dict[str, Any]]]:
    """(case label, scenario dict without name and estimator) of one case."""
    bench = {"kind": "benchmark"}
    if case in ("ou", "realistic"):
        vis = IDEAL if case == "ou" else REALISTIC
        return [
            (
                f"{case}-{s}",
                {
                    "trajectory": bench,
                    "slip": {**OU, "seed": s},
                    "vision": {**vis, "seed": s},
                },
            )
            for s in seeds
        ]
    if case == "patch":
        return [
            (
                "patch",
                {
                    "trajectory": bench,
                    "slip": _pulse(wheel=2, slip=0.3, start=11.0, end=16.0),
                    "vision": IDEAL,
                },
            )
        ]
    if case == "patch-placements":
        return [
            (
                f"patch-w{wheel}-{start:g}s",
                {
                    "trajectory": bench,
                    "slip": _pulse(wheel=wheel, slip=0.3, start=start, end=start + 5.0),
                    "vision": IDEAL,
                },
            )
            for wheel, start in PATCH_PLACEMENTS
        ]
    if case == "patch-floor":
        return [
            (
                "patch-floor",
                {
                    "trajectory": bench,
                    "slip": {
                        "kind": "none",
                        "patch": [{"box": [0.8, -5.0, 1.6, 5.0], "wheels": [3], "slip": 0.3}],
                    },
                    "vision": IDEAL,
                },
            )
        ]
    if case == "skid":
        return [
            (
                "skid",
                {
                    "trajectory": bench,
                    "slip": _pulse(wheel=1, slip=0.999, start=6.0, end=8.0),
                    "vision": IDEAL,
                },
            )
        ]
    if case == "outliers":
        out = []
        for s in seeds[:3]:
            for tag, frac in (("clean", 0.0), ("dirty", 0.2)):
                out.append(
                    (
                        f"outliers-{tag}-{s}",
                        {
                            "trajectory": bench,
                            "slip": {"kind": "varying"},
                            "vision": {**IDEAL, "outliers": frac, "outlier_size": 1.0, "seed": s},
                        },
                    )
                )
        return out
    if case == "direction":
        return [
            (
                f"direction-{s}",
                {
                    "trajectory": bench,
                    "slip": {
                        "kind": "constant",
                        "values": [0.03, 0.05, 0.04, 0.02],
                        "reverse": [0.08, 0.02, 0.06, 0.1],
                        "lateral": 0.1,
                    },
                    "vision": {**IDEAL, "seed": s},
                },
            )
            for s in seeds[:1]
        ]
    if case == "traction":
        return [
            (
                f"traction-{v}",
                {
                    "trajectory": _fast_benchmark(),
                    "position": {"speed_limit": 1.0},
                    "plant": {"kind": "traction", "friction": 0.3},
                    "vision": vis,
                },
            )
            for v, vis in (("ideal", IDEAL), ("realistic", REALISTIC))
        ]
    if case in ("traction-sweep", "traction-seeds"):
        grid = [(mu, s) for mu in (0.2, 0.3, 0.4) for s in range(1, 7)]
        if case == "traction-seeds":
            grid = [(0.3, s) for s in seeds]
        return [
            (
                f"traction-{mu}-{s}",
                {
                    "trajectory": _fast_benchmark(),
                    "position": {"speed_limit": 1.0},
                    "plant": {"kind": "traction", "friction": mu},
                    "vision": {**REALISTIC, "seed": s},
                },
            )
            for mu, s in grid
        ]
    if case == "slip-free":
        return [
            (f"slip-free-{s}", {"trajectory": bench, "vision": {**REALISTIC, "seed": s}})
            for s in seeds
        ]
    if case == "eight":
        return [
            (
                f"eight-{s}",
                {
                    "trajectory": _eight(),
                    "position": {"speed_limit": 1.5},
                    "slip": {
                        "kind": "random",
                        "mean": [0.05] * 4,
                        "sigma": [0.04] * 4,
                        "time_constant": 5.0,
                        "seed": s,
                    },
                    "vision": {**IDEAL, "period": 10.0, "seed": s},
                },
            )
            for s in seeds[:5]
        ]
    raise SystemExit(f"slip_learning.py: --cases: unknown case {case!r}")


PATCH_PLACEMENTS = ((1, 20.0), (3, 20.0), (4, 30.0), (2, 5.0), (3, 40.0), (4, 14.0))
"""Other places of the wet patch (wheel 1-4, start s; s = 0.3 for 5 s, exact fixes): the
issue's target on placements nobody tuned on."""

CASES = (
    "ou",
    "realistic",
    "patch",
    "patch-placements",
    "patch-floor",
    "skid",
    "outliers",
    "direction",
    "traction",
    "traction-sweep",
    "traction-seeds",
    "slip-free",
    "eight",
)


def _mm(x: float) -> str:
    return f"{1000 * x:8.1f}"


def report(case: str, labels: list[str], ests: list[str], res: dict) -> None:
    key = "tracking_position_rms_m"
    print(f"\n## {case}\n")
    print(f"{'run':22s}" + "".join(f"{e:>21s}" for e in ests))
    for lab in labels:
        print(f"{lab:22s}" + "".join(f"{_mm(res[lab, e][key]):>21s}" for e in ests))
    if case in ("ou", "realistic", "direction"):
        for e in ests:
            r = [res[lab, e][key] / res[lab, registry.ORACLE][key] for lab in labels]
            a = [
                res[lab, e]["tracking_position_rms_after_first_fix_m"]
                / res[lab, registry.ORACLE]["tracking_position_rms_after_first_fix_m"]
                for lab in labels
            ]
            print(
                f"  {e:22s} / oracle: mean {statistics.mean(r):.2f}x worst {max(r):.2f}x; "
                f"after the first fix mean {statistics.mean(a):.2f}x worst {max(a):.2f}x"
            )
    if case in ("patch", "patch-floor", "skid", "traction"):
        for lab in labels:
            for e in ests:
                m = res[lab, e]
                print(
                    f"  {lab} {e:22s} rms {_mm(m[key])} mm  max {_mm(m['tracking_position_max_m'])}"
                    f" mm  est {_mm(m['estimation_position_rms_m'])} mm  rejected "
                    f"{m.get('fixes_rejected', 0)} used {m.get('fixes_used', 0)}"
                )
    if case == "patch-placements" and registry.WPILIB in ests:
        for e in ests:
            if e == registry.WPILIB or not registry.spec(e).uses_fixes:
                continue
            r = [res[lab, e][key] / res[lab, registry.WPILIB][key] for lab in labels]
            rej = sum(res[lab, e].get("fixes_rejected", 0) for lab in labels)
            print(
                f"  {e:22s} / wpilib: mean {statistics.mean(r):.2f}x worst {max(r):.2f}x, "
                f"<= wpilib in {sum(x <= 1.0 for x in r)}/{len(r)}; exact fixes rejected {rej}"
            )
    if case == "outliers":
        for e in ests:
            if not registry.spec(e).uses_fixes:
                continue
            r = [
                res[lab, e][key] / res[lab.replace("dirty", "clean"), e][key]
                for lab in labels
                if "dirty" in lab
            ]
            best = res.get(("perfect-rejector", e))
            tail = ""
            if best:
                q = [res[lab, e][key] / best[lab] for lab in labels if "dirty" in lab]
                tail = f"; dirty / perfect rejector: worst {max(q):.2f}x"
            print(f"  {e:22s} dirty / clean: worst {max(r):.2f}x{tail}")
    if case in ("traction", "eight", "traction-sweep", "traction-seeds", "slip-free"):
        for e in ests:
            r = [res[lab, e][key] / res[lab, registry.ODOMETRY][key] for lab in labels]
            print(
                f"  {e:22s} / odometry: mean {statistics.mean(r):.2f}x worst {max(r):.2f}x, "
                f"worse in {sum(x > 1.0 for x in r)}/{len(r)}"
            )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--seeds", default=",".join(str(s) for s in range(100, 110)))
    ap.add_argument("--estimators", default="")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    ests = a.estimators.split(",") if a.estimators else _estimators()
    for need in (registry.ORACLE, registry.ODOMETRY):
        if need not in ests:
            ests.insert(0, need)
    for case in a.cases.split(","):
        t0 = time.perf_counter()
        data = case_data(case, seeds)
        runs = [(lab, e, d) for lab, d in data for e in ests]
        res = _run(runs)
        if case == "outliers":
            dirty = [(lab, e, d) for lab, e, d in runs if "dirty" in lab and e != registry.ODOMETRY]
            for (lab, e), v in _perfect_rejector(dirty).items():
                res.setdefault(("perfect-rejector", e), {})[lab] = v
        report(case, [lab for lab, _ in data], ests, res)
        print(f"  ({time.perf_counter() - t0:.1f} s)")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
