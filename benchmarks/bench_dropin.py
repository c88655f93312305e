"""The robotpy drop-in against WPILib's own estimator, fed exactly the same data.

    python benchmarks/bench_dropin.py                 # table (camera seeds 5-9)
    python benchmarks/bench_dropin.py --seeds 0,1,2   # other camera seeds
    python benchmarks/bench_dropin.py --quick         # one slip scenario, one seed, a small sweep
    python benchmarks/bench_dropin.py --loop 0.02     # a robot loop of 20 ms (WPILib's)
    python benchmarks/bench_dropin.py --loop 0.02 --fix-period 0.1   # and a 10 Hz camera

A recorded drive: the benchmark trajectory driven by the deployable Controller (oracle pose,
so the path is the same for everyone) on the kinematic-slip plant under the constant,
uneven and varying slip scenarios, and without slip (``none``: a floor that does not slip,
where a learner can only read the fixes' noise as slip; noisy fixes only, the odometry
being exact). Both estimators get, at every 1 ms sample, the same wheel
positions (R_w·theta, metres) and the same gyro (the true heading: WPILib's best case), and
every 3 s the same fix of the true pose (ideal, or 10 mm / 0.01 rad noise, 100 ms late;
the noisy fixes once per camera seed: one seed's luck moves the figures by 2x, so the noisy
rows are means over ``--seeds``, with the worst seed's ratio). WPILib is best-tuned per
scenario and seed: its state and vision standard deviations are swept
({0.01, 0.03, 0.1, 0.3} x {0.003, 0.01, 0.03, 0.1, 0.3, 0.9}) and the lowest estimation RMS
is kept. ``SlipAwareMecanumDrivePoseEstimator`` runs with its defaults and the fixes' true
standard deviation. Printed: estimation RMS (estimate - true, m) over the whole run and
from the first fix's arrival on (before it nobody has seen a fix: both dead-reckon the
first 3 s, which dominates whole-run figures), the largest estimate jump (|change of
(estimate - true)| between samples, m) and the ratios WPILib / ours.

A second table measures how much of WPILib's error any estimator that learns slip from
the fixes could remove: two fix-limit comparators (:func:`fix_limit`) told the plant's
true slip, averaged over each fix interval (what a learner reading each interval's slip
exactly from the fixes would know) or at each fix's capture (what no fix can tell), fusing
the same fixes with a best-tuned position filter. Where even the first falls short of a
ratio, a slip learner fed these fixes would have to know more than each interval's exact
slip (predict its change within the interval) to reach it.

``--loop`` (s) is the period of the robot loop that calls ``updateWithTime``: the recorded
1 kHz drive is sampled every ``loop`` s (an FRC robot: 0.02), and the camera's clock is not
in phase with the loop: every fix is captured ``--phase`` s (default 7 ms at a loop longer
than 1 ms) after a loop sample and arrives at the first loop sample after its latency.
``--fix-period`` (s, default 3) is the camera's period (the latency stays 100 ms, so a
period of 0.1 s has up to one fix in flight); ``--outliers`` the fraction of fixes that
are 1 m off in a random direction (and 0.3 rad), on top of the noise.

The main table runs ours with ``stateStdDevs=None`` (the filters' own odometry model), the
fixes' true standard deviation and ``smoothing_s=0.05`` (the output smoothing: no jumps).
``--same-args`` instead constructs both estimators with the *same* arguments, WPILib's
defaults and every point of the sweep (and their default smoothing), and prints
ours / WPILib per case (whole run and after the first fix; the drop-in's promise is <= 1
at every one). ``--timing`` measures the cost of a call instead: a 10-minute drive at a
50 Hz loop with a 10 Hz camera, both estimators in the same process, per-call median, p99
and worst of ``updateWithTime`` and ``addVisionMeasurement``, the first call after
construction, and the ratios to WPILib; then the same on the Python backend
(``MECANUM_BACKEND=python``, a subprocess, a 60 s drive).
"""

from __future__ import annotations

import argparse

import numpy as np

SWEEP = [(s, v) for s in (0.01, 0.03, 0.1, 0.3) for v in (0.003, 0.01, 0.03, 0.1, 0.3, 0.9)]


def record(slip_name: str, duration: float) -> dict[str, np.ndarray]:
    from mecanum import slip, trajectory
    from mecanum.control.controller import Controller
    from mecanum.params import VehicleParams
    from mecanum.plant import KinematicSlipPlant

    v = VehicleParams()
    ctl = Controller(v, estimator="oracle")
    plant = KinematicSlipPlant(v, slip.scenario(slip_name), 1e-3)
    traj = trajectory.benchmark()
    n = round(duration / 1e-3)
    r, rd = traj.sample(np.arange(n) * 1e-3)
    wheels, poses, slips = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 4))
    for i in range(n):
        wheels[i] = v.wheel_radius * plant.wheel_angles
        poses[i] = plant.pose
        tau = ctl.tick(plant.wheel_angles, plant.wheel_rates, r[i], rd[i], pose=plant.pose)
        plant.step(tau, 1e-3)
        slips[i] = plant.slip  # the slip of the step from sample i to i + 1
    return {
        "t": np.arange(n) * 1e-3,
        "wheels": wheels,
        "poses": poses,
        "slips": slips,
        "L": v.half_wheelbase,
        "l": v.half_track,
    }


def fixes(
    rec,
    period: float,
    latency: float,
    sigma: float,
    seed: int = 0,
    loop: int = 1,
    phase: int = 0,
    outliers: float = 0.0,
):
    """{arrival sample: (capture time, pose)} of fixes every ``period`` s, captured
    ``phase`` 1 ms samples after a multiple of the period; with ``loop`` > 1 the arrival is
    the index in the drive sampled every ``loop`` samples (:func:`subsample`). A fraction
    ``outliers`` of them is 1 m off in a random direction and 0.3 rad off in heading."""
    rng = np.random.default_rng(seed)
    out = {}
    step = round(period / 1e-3)
    lag = round(latency / 1e-3)
    for k in range(step + phase, rec["t"].size - lag, step):
        noisy = rec["poses"][k] + sigma * rng.standard_normal(3)
        if outliers > 0.0 and rng.uniform() < outliers:
            a = rng.uniform(0.0, 2.0 * np.pi)
            noisy = noisy + np.array([np.cos(a), np.sin(a), 0.3])
        out[-(-(k + lag) // loop)] = (rec["t"][k], noisy)
    return out


def subsample(rec, loop: int):
    """The recorded drive at every ``loop``-th 1 ms sample (a slower robot loop)."""
    if loop == 1:
        return rec
    return {k: (v[::loop] if isinstance(v, np.ndarray) else v) for k, v in rec.items()}


def _score(est_poses, true_poses, first: int = 0):
    """(estimation RMS, largest jump, estimation RMS from sample ``first`` on), m."""
    err = est_poses[:, :2] - true_poses[:, :2]
    sq = np.sum(err**2, axis=1)
    rms = float(np.sqrt(np.mean(sq)))
    jump = float(np.max(np.hypot(*np.diff(err, axis=0).T)))
    return rms, jump, float(np.sqrt(np.mean(sq[first:])))


def run(estimator_factory, rec, fx) -> tuple[float, float, float]:
    from wpimath.geometry import Pose2d, Rotation2d
    from wpimath.kinematics import MecanumDriveWheelPositions

    def wp(row):
        w = MecanumDriveWheelPositions()
        w.frontLeft, w.frontRight, w.rearLeft, w.rearRight = (float(x) for x in row)
        return w

    poses = rec["poses"]
    est = estimator_factory(
        Rotation2d(float(poses[0, 2])),
        wp(rec["wheels"][0]),
        Pose2d(*poses[0, :2], Rotation2d(float(poses[0, 2]))),
    )
    out = np.empty_like(poses)
    for i, t in enumerate(rec["t"]):
        est.updateWithTime(float(t) + 1.0, Rotation2d(float(poses[i, 2])), wp(rec["wheels"][i]))
        if i in fx:
            tc, p = fx[i]
            est.addVisionMeasurement(Pose2d(p[0], p[1], Rotation2d(float(p[2]))), float(tc) + 1.0)
        e = est.getEstimatedPosition()
        out[i] = (e.X(), e.Y(), e.rotation().radians())
    return _score(out, poses, min(fx) if fx else 0)


LIMIT_SWEEP = (1e-9, 1e-8, 1e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3)
"""Process noise (m^2 per m of travel) of the fix-limit comparators' position filter."""

LIMIT_INITIAL = (1.0, 1e-4, 1e-6)
"""Its variance (m^2) before the first fix: the first fix taken whole, or weighed against
odometry of 10 mm or 1 mm (a floor that does not slip)."""


def fix_limit(rec1, fx, sigma: float, loop: int = 1, told: str = "interval"):
    """Estimation RMS (m, from the first fix's arrival on, at the loop's samples) of a
    comparator told the truth no estimator is told: the TRUE slip of each wheel (the
    plant's), averaged over the interval between the last two fixes' captures
    (``told="interval"``: what a learner that read each interval's slip exactly from the
    fixes would know) or at the last fix's capture (``"capture"``: what no fix can tell),
    from each fix's arrival on (kappa = 1 before the first); the odometry with those
    factors and the true heading (the gyro), fused with the fixes by a position Kalman
    filter (its variance before the first fix, :data:`LIMIT_INITIAL`, and its growth per
    metre of travel, :data:`LIMIT_SWEEP`, both best-tuned; a fix's correction made at its
    capture time and carried on, as a replay does; an outlier, 0.5 m or more off, not
    used: a perfect rejector). The lowest RMS over the tunings is returned.

    Computed on the 1 kHz record ``rec1`` (:func:`record`): the odometry's error against
    the truth advances by R(theta) J+ ((kappa - (1 - s)) * dw) per sample.
    """
    from mecanum.kinematics import jacobian_pinv
    from mecanum.params import VehicleParams

    jp = jacobian_pinv(VehicleParams(half_wheelbase=rec1["L"], half_track=rec1["l"]))
    poses, slips = rec1["poses"], rec1["slips"]
    n = poses.shape[0]
    dw = np.diff(rec1["wheels"], axis=0)
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    travel = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))))
    arrivals = sorted(fx)
    captures = [round(fx[a][0] / 1e-3) for a in arrivals]
    at = [a * loop for a in arrivals]  # arrival, 1 kHz sample
    kappa = np.ones((n, 4))
    prev = 0
    for a, k in zip(at, captures, strict=True):
        kappa[a:] = 1.0 - (slips[prev:k].mean(axis=0) if told == "interval" else slips[k])
        prev = k
    b = ((kappa[:-1] - (1.0 - slips[:-1])) * dw) @ jp.T  # body-frame error increments
    drift = np.zeros((n, 2))
    drift[1:] = np.cumsum(np.stack((c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1]), 1), 0)
    noise = [fx[a][1][:2] - poses[k, :2] for a, k in zip(arrivals, captures, strict=True)]
    # told the truth, it is told the outliers too: a fix 0.5 m or more off is not used
    used = [bool(np.hypot(*nz) < 0.5) for nz in noise]
    best = np.inf
    tunings = [(v0, q) for v0 in LIMIT_INITIAL for q in LIMIT_SWEEP] if sigma > 0.0 else [(1, 0)]
    for v0, q in tunings:
        err = drift.copy()
        var, last = v0, 0
        for a, k, nz, ok in zip(at, captures, noise, used, strict=True):
            if not ok:
                continue
            var += q * (travel[k] - travel[last])
            last = k
            gain = var / (var + sigma**2) if sigma > 0.0 else 1.0
            err[a:] += gain * (nz - err[k])
            var *= 1.0 - gain
        sub = err[::loop][min(fx) :]
        best = min(best, float(np.sqrt(np.mean(np.sum(sub**2, axis=1)))))
    return best


def _best_wpilib(kin, rec, fx, sweep):
    """(scores, state std, vision std) of the WPILib setting with the lowest whole-run RMS."""
    from wpimath.estimator import MecanumDrivePoseEstimator

    return min(
        (
            run(
                lambda g, w, p, s=s, v=v: MecanumDrivePoseEstimator(
                    kin, g, w, p, (s, s, s), (v, v, v)
                ),
                rec,
                fx,
            ),
            s,
            v,
        )
        for s, v in sweep
    )


WPILIB_DEFAULTS = ((0.1, 0.1, 0.1), (0.45, 0.45, 0.45))
"""WPILib's own default state and vision standard deviations."""

TIE_M = 1e-5
"""RMS errors (m) closer than this count as equal in ``--same-args`` (10 µm: with exact
fixes on a floor that does not slip both are a few µm off, from how each interpolates the
pose between two loop samples)."""


def same_args(rec, rec1, kin, fix_period, loop, phase, outliers, seeds, sweep):
    """[(label, worst ours/WPILib whole run, worst after the first fix, the arguments of the
    worst)] over WPILib's defaults and every (state, vision) point of ``sweep``: both
    estimators constructed with the same arguments, fed the same drive and fixes."""
    from wpimath.estimator import MecanumDrivePoseEstimator

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

    args = [WPILIB_DEFAULTS] + [((a,) * 3, (b,) * 3) for a, b in sweep]
    out = []
    for label, latency, sigma, runs in (("exact", 0.0, 0.0, [0]), ("10mm", 0.1, 0.01, seeds)):
        worst = (0.0, 0.0, (0.0, 0.0, 0, 0.0, 0.0))
        for seed in runs:
            fx = fixes(rec1, fix_period, latency, sigma, seed, loop, phase, outliers)
            for st, vi in args:
                w = run(
                    lambda g, wp, p, st=st, vi=vi: MecanumDrivePoseEstimator(kin, g, wp, p, st, vi),
                    rec,
                    fx,
                )
                o = run(
                    lambda g, wp, p, st=st, vi=vi: SlipAwareMecanumDrivePoseEstimator(
                        kin, g, wp, p, st, vi
                    ),
                    rec,
                    fx,
                )
                # within TIE_M of each other the two are the same (interpolation round-off)
                r_whole = 1.0 if abs(o[0] - w[0]) < TIE_M else o[0] / max(w[0], 1e-12)
                r_after = 1.0 if abs(o[2] - w[2]) < TIE_M else o[2] / max(w[2], 1e-12)
                if max(r_whole, r_after) > max(worst[0], worst[1]):
                    worst = (r_whole, r_after, (st[0], vi[0], seed, o[0], w[0]))
        out.append((label, *worst))
    return out


def timing(minutes: float = 10.0, backend_label: str = "") -> dict[str, float]:
    """Per-call cost (us) of both estimators on a drive at 50 Hz with a 10 Hz camera (100 ms
    latency), in this process; prints a table and returns the medians."""
    import time

    from wpimath.estimator import MecanumDrivePoseEstimator
    from wpimath.geometry import Pose2d, Rotation2d, Translation2d
    from wpimath.kinematics import MecanumDriveKinematics, MecanumDriveWheelPositions

    import mecanum
    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

    kin = MecanumDriveKinematics(
        Translation2d(0.3, 0.25),
        Translation2d(0.3, -0.25),
        Translation2d(-0.3, 0.25),
        Translation2d(-0.3, -0.25),
    )
    n = round(minutes * 60 / 0.02)
    t = np.arange(1, n + 1) * 0.02
    # a weave: ahead at 0.7-1.3 m/s, turning; the wheels slip 5 %, the camera is 10 mm noisy
    rng = np.random.default_rng(0)
    heading = 0.5 * np.sin(0.1 * t)
    step = (1.0 + 0.3 * np.sin(0.3 * t)) * 0.02
    wheels = np.repeat(np.cumsum(step)[:, None], 4, axis=1)
    x = np.cumsum(0.95 * step * np.cos(heading))
    y = np.cumsum(0.95 * step * np.sin(heading))
    poses = [
        Pose2d(float(a), float(b), Rotation2d(float(h)))
        for a, b, h in zip(x, y, heading, strict=True)
    ]
    wps, gyros = [], []
    for row, h in zip(wheels, heading, strict=True):
        w = MecanumDriveWheelPositions()
        w.frontLeft, w.frontRight, w.rearLeft, w.rearRight = (float(v) for v in row)
        wps.append(w)
        gyros.append(Rotation2d(float(h)))
    noise = 0.01 * rng.standard_normal((n, 2))
    results = {}
    for name in ("WPILib", "ours"):
        t0 = time.perf_counter()
        if name == "WPILib":
            est = MecanumDrivePoseEstimator(kin, gyros[0], wps[0], Pose2d())
        else:
            est = SlipAwareMecanumDrivePoseEstimator(kin, gyros[0], wps[0], Pose2d())
        build = time.perf_counter() - t0
        up, fx = np.empty(n), []
        clock = time.perf_counter_ns
        for i in range(n):
            a = clock()
            est.updateWithTime(float(t[i]), gyros[i], wps[i])
            up[i] = clock() - a
            if i % 5 == 4 and i >= 5:
                k = i - 5  # captured 100 ms ago
                p = poses[k]
                fix = Pose2d(p.X() + noise[k, 0], p.Y() + noise[k, 1], p.rotation())
                a = clock()
                est.addVisionMeasurement(fix, float(t[k]))
                fx.append(clock() - a)
        fx = np.array(fx)
        up, fx = up / 1e3, fx / 1e3
        loop = up.copy()
        loop[9::5] += fx[: loop[9::5].size]
        results[name] = {
            "build_s": build,
            "first_update_us": float(up[0]),
            "update_median_us": float(np.median(up)),
            "update_p99_us": float(np.percentile(up, 99)),
            "update_max_us": float(up.max()),
            "fix_median_us": float(np.median(fx)),
            "fix_p99_us": float(np.percentile(fx, 99)),
            "fix_max_us": float(fx.max()),
            "loop_median_us": float(np.median(loop)),
            "loop_mean_us": float(np.mean(loop)),
        }
    label = backend_label or mecanum.backend()
    print(f"\ncost per call, {minutes:g} min at 50 Hz, 10 Hz camera, kernels: {label} (us)")
    print(
        f"{'':8} {'build s':>8} {'1st upd':>8} {'update':>8} {'p99':>8} {'worst':>8} "
        f"{'fix':>8} {'p99':>8} {'worst':>8} {'loop mean':>10}"
    )
    for name, r in results.items():
        print(
            f"{name:8} {r['build_s']:8.2f} {r['first_update_us']:8.1f} "
            f"{r['update_median_us']:8.2f} {r['update_p99_us']:8.1f} {r['update_max_us']:8.0f} "
            f"{r['fix_median_us']:8.2f} {r['fix_p99_us']:8.1f} {r['fix_max_us']:8.0f} "
            f"{r['loop_mean_us']:10.2f}"
        )
    w, o = results["WPILib"], results["ours"]
    print(
        f"ours / WPILib: update {o['update_median_us'] / w['update_median_us']:.2f}x, fix "
        f"{o['fix_median_us'] / w['fix_median_us']:.2f}x, loop (update + fix, mean) "
        f"{o['loop_mean_us'] / w['loop_mean_us']:.2f}x; ours' worst call "
        f"{max(o['update_max_us'], o['fix_max_us']) / 1e3:.2f} ms"
    )
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", default="5,6,7,8,9", help="camera seeds of the noisy fixes")
    ap.add_argument("--loop", type=float, default=1e-3, help="robot loop period, s")
    ap.add_argument("--phase", type=float, default=None, help="fix capture after a loop, s")
    ap.add_argument("--fix-period", type=float, default=3.0, help="camera period, s")
    ap.add_argument("--outliers", type=float, default=0.0, help="fraction of 1 m outliers")
    ap.add_argument("--same-args", action="store_true", help="ours vs WPILib, same arguments")
    ap.add_argument("--timing", action="store_true", help="the cost of a call, not accuracy")
    ap.add_argument("--minutes", type=float, default=10.0, help="--timing: the drive, min")
    ap.add_argument("--json", metavar="FILE", help="--timing: write the figures as JSON")
    args = ap.parse_args()
    if args.timing:
        import json
        import os
        import subprocess
        import sys

        results = {"compiled": timing(args.minutes)}
        env = dict(os.environ, MECANUM_BACKEND="python")
        minutes = min(args.minutes, 1.0)
        code = f"import bench_dropin, json; print(json.dumps(bench_dropin.timing({minutes})))"
        done = subprocess.run(
            [sys.executable, "-c", code],
            env=env,
            cwd=os.path.dirname(os.path.abspath(__file__)),
            capture_output=True,
            text=True,
            check=True,
        )
        print(done.stdout.rsplit("\n", 2)[0])
        results["python"] = json.loads(done.stdout.strip().splitlines()[-1])
        if args.json:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(results, f, indent=2)
        return 0
    loop = round(args.loop / 1e-3)
    if loop < 1 or abs(loop * 1e-3 - args.loop) > 1e-9:
        ap.error("--loop: expected a whole number of milliseconds")
    default_phase = 0.007 if loop > 1 else 0.0
    phase = round((default_phase if args.phase is None else args.phase) / 1e-3)
    from wpimath.geometry import Translation2d
    from wpimath.kinematics import MecanumDriveKinematics

    from mecanum.wpilib import SlipAwareMecanumDrivePoseEstimator

    slips = ["varying"] if args.quick else ["none", "constant", "uneven", "varying"]
    sweep = SWEEP[::5] if args.quick else SWEEP
    seeds = [int(x) for x in args.seeds.split(",")][: 1 if args.quick else None]
    rows = []
    for slip_name in slips:
        rec1 = record(slip_name, 53.9)
        rec = subsample(rec1, loop)
        kin = MecanumDriveKinematics(
            Translation2d(rec["L"], rec["l"]),
            Translation2d(rec["L"], -rec["l"]),
            Translation2d(-rec["L"], rec["l"]),
            Translation2d(-rec["L"], -rec["l"]),
        )
        if args.same_args:
            for label, whole, after, where in same_args(
                rec, rec1, kin, args.fix_period, loop, phase, args.outliers, seeds, sweep
            ):
                rows.append((slip_name, label, whole, after, where))
            continue
        kinds = (("ideal", 0.0, 0.0, [0]), ("noisy", 0.1, 0.01, seeds))
        if slip_name == "none":  # exact fixes of an exact odometry: both are exact
            kinds = kinds[1:]
        for label, latency, sigma, runs in kinds:
            vis = max(sigma, 0.005)
            per_seed = []
            for seed in runs:
                fx = fixes(rec1, args.fix_period, latency, sigma, seed, loop, phase, args.outliers)
                best = _best_wpilib(kin, rec, fx, sweep)
                ours = run(
                    lambda g, w, p, vis=vis, kin=kin: SlipAwareMecanumDrivePoseEstimator(
                        kin,
                        g,
                        w,
                        p,
                        stateStdDevs=None,
                        visionMeasurementStdDevs=(vis,) * 3,
                        smoothing_s=0.05,
                    ),
                    rec,
                    fx,
                )
                limits = tuple(
                    fix_limit(rec1, fx, sigma, loop, told) for told in ("interval", "capture")
                )
                per_seed.append((best, ours, limits))
            rows.append((f"{slip_name}-{label}", per_seed))
    if args.same_args:
        print("ours / WPILib, both constructed with the same arguments (WPILib's defaults and")
        print("every point of the sweep): the worst case (<= 1: never worse)")
        print(f"{'slip':<10} {'fixes':<7} {'whole run':>10} {'after fix 1':>12}  worst at")
        for slip_name, label, whole, after, where in rows:
            st, vi, seed, o, w = where
            print(
                f"{slip_name:<10} {label:<7} {whole:10.3f} {after:12.3f}  state {st:g}, "
                f"vision {vi:g}, seed {seed} (whole run {1e3 * o:.4f} mm / {1e3 * w:.4f} mm)"
            )
        print(
            f"robot loop {1e3 * args.loop:g} ms, a fix every {args.fix_period:g} s; 10mm rows "
            f"over camera seeds {','.join(str(x) for x in seeds)}"
        )
        return 0
    print(
        f"{'scenario':<16} {'WPILib rms':>11} {'jump':>8} {'after fix 1':>11} "
        f"{'(state, vision)':>16} {'ours rms':>9} {'jump':>8} {'after fix 1':>11} "
        f"{'ratio (worst)':>14} {'after (worst)':>14}"
    )
    for name, per_seed in rows:
        w = np.mean([b[0] for b, _, _ in per_seed], axis=0)
        o = np.mean([ours for _, ours, _ in per_seed], axis=0)
        whole = [b[0][0] / ours[0] for b, ours, _ in per_seed]
        after = [b[0][2] / ours[2] for b, ours, _ in per_seed]
        tuned = {(b[1], b[2]) for b, _, _ in per_seed}
        s, v = tuned.pop() if len(tuned) == 1 else ("mixed", "")
        print(
            f"{name:<16} {1e3 * w[0]:9.2f}mm {1e3 * w[1]:6.2f}mm {1e3 * w[2]:9.2f}mm "
            f"{f'({s:g}, {v:g})' if v != '' else s:>16} {1e3 * o[0]:7.2f}mm {1e3 * o[1]:6.2f}mm "
            f"{1e3 * o[2]:9.2f}mm {np.mean(whole):6.2f} ({min(whole):4.2f}) "
            f"{np.mean(after):6.2f} ({min(after):4.2f})"
        )
    print(
        "\nfix-limit comparators, after fix 1 (told the true slip: averaged over the last "
        "fix interval / at the last capture; WPILib's and ours as above)"
    )
    print(
        f"{'scenario':<16} {'interval':>9} {'WPILib/it':>10} {'capture':>9} "
        f"{'WPILib/cap':>10} {'ours/interval':>14}"
    )

    def ratio(num, den):  # mean over seeds; "exact" where the comparator is
        if min(den) < 1e-6:
            return "exact"
        return f"{np.mean([a / b for a, b in zip(num, den, strict=True)]):.2f}"

    for name, per_seed in rows:
        lim = np.mean([x for _, _, x in per_seed], axis=0)
        wp = [b[0][2] for b, _, _ in per_seed]
        it = [x[0] for _, _, x in per_seed]
        print(
            f"{name:<16} {1e3 * lim[0]:7.2f}mm {ratio(wp, it):>10} {1e3 * lim[1]:7.2f}mm "
            f"{ratio(wp, [x[1] for _, _, x in per_seed]):>10} "
            f"{ratio([o[2] for _, o, _ in per_seed], it):>14}"
        )
    print(f"noisy rows: means over camera seeds {','.join(str(x) for x in seeds)}")
    print(
        f"robot loop {1e3 * args.loop:g} ms, a fix every {args.fix_period:g} s captured "
        f"{phase} ms after a loop sample, outliers {100 * args.outliers:g} %"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
