"""Speed and memory of the simulation core, measured against what a user would pick instead.

    python benchmarks/bench_sim.py            # table
    python benchmarks/bench_sim.py --json     # one JSON object
    python benchmarks/bench_sim.py --quick    # smaller batch and memory runs (smoke test)

Figures (all wall-clock on this machine, best of several repetitions where stated):

- realtime_factor_single: simulated seconds per wall second, benchmark trajectory, varying
  slip, both rectifications, 1 kHz servo, no log (best of 5; includes preparing the run).
- traction_realtime_factor: the same benchmark with the oracle on the traction plant
  (friction 1, no slip profile; best of 3).
- compile_s: first run in a fresh process with an empty kernel cache (compiles every kernel
  the run needs); cached_load_s: the same in a second fresh process (the cache is used).
- batch_steps_per_s: vehicle-servo-steps per second over a batch of scenario variants
  (random constant slip per wheel) on all cores (mecanum.batch.simulate_many).
- tick_median_us / tick_p99_us: the deployable controller's tick (mecanum.control.controller
  .Controller.tick) called from CPython, one call per servo period of a closed-loop run;
  tick_over_wpilib_update: its median over WPILib's updateWithTime (median of one sample,
  both measured in this run); in_loop_tick_ns: one servo tick of the compiled loop (the
  real-time run's time over its 53,888 ticks).
- peak_rss_mb_1h: peak resident memory of a fresh process running one hour of simulated time
  with log_period 0.01 s written to log.csv as `mecanum simulate` does (streamed chunk by
  chunk); rss_growth_mb_log_off: peak RSS of a 1 h run minus that of a 0.25 h run, logging
  off (memory independent of duration).
- speedup_vs_forced_response: python-control's forced_response on the equivalent linear
  closed loop (lifted to the position period) against our simulator on the same reference,
  time ratio; max_diff_vs_forced_response_m: largest difference of the two trajectories.
- wpilib_update_us / estimator_update_us: one encoder sample into WPILib's
  MecanumDrivePoseEstimator.updateWithTime as robot code makes it (wheel positions and
  heading built, then the call; mean) vs into our RectifiedOdometry.encoder (mean, both
  from CPython); wpilib_call_median_us: the bare updateWithTime call alone (median);
  estimator_update_compiled_ns: our update inside the compiled loop.

OpenBLAS worker threads spin after each call and take a core from the loop: the script pins
them to one thread before numpy loads (set OPENBLAS_NUM_THREADS yourself to override).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

SCENARIO_CODE = """
from mecanum import slip, trajectory
from mecanum.scenario import Scenario
sc = Scenario(trajectory=trajectory.benchmark(), estimator="both",
              slip=slip.scenario("varying"), log_period=0.0)
"""


BENCHMARK_TICKS = 53_888
"""Servo ticks of the benchmark run (48.887 s of motion + 5 s at rest, 1 kHz)."""


def _benchmark_scenario():
    ns: dict = {}
    exec(SCENARIO_CODE, ns)
    return ns["sc"]


def realtime_factor() -> tuple[float, float]:
    from mecanum.sim import simulate

    sc = _benchmark_scenario()
    simulate(sc)
    best = min(_timed(lambda: simulate(sc)) for _ in range(5))
    return sc.duration / best, best


def traction_realtime_factor(friction: float = 1.0) -> float:
    """The benchmark with the oracle on the traction plant (mu = ``friction``), no log."""
    from dataclasses import replace

    from mecanum import slip
    from mecanum.params import PlantParams
    from mecanum.sim import simulate

    sc = replace(
        _benchmark_scenario(),
        estimator="oracle",
        slip=slip.none(),
        plant=PlantParams(kind="traction", friction=friction),
    )
    simulate(sc)
    best = min(_timed(lambda: simulate(sc)) for _ in range(3))
    return sc.duration / best


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def compile_times() -> tuple[float, float]:
    code = (
        "import time; t = time.perf_counter()\n"
        + SCENARIO_CODE
        + "from mecanum.sim import simulate\nsimulate(sc)\nprint(time.perf_counter() - t)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        first = float(_run(code, env))
        second = float(_run(code, env))
    return first, second


def _run(code: str, env: dict) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return out.stdout.strip().splitlines()[-1]


def batch_throughput(n: int) -> tuple[float, int]:
    from mecanum import slip
    from mecanum.batch import simulate_many, variants

    base = _benchmark_scenario()
    rng = np.random.default_rng(0)
    slips = [slip.constant(rng.uniform(0.0, 0.08, 4)) for _ in range(n)]
    scenarios = variants(base, slip=slips)
    simulate_many(scenarios[:2])  # compiled and cached
    t = time.perf_counter()
    results = simulate_many(scenarios)
    dt = time.perf_counter() - t
    steps = sum(r.metrics["servo_steps"] for r in results)
    return steps / dt, os.cpu_count() or 1


def tick_latency(n_ticks: int) -> tuple[float, float]:
    from mecanum import RectificationParams, VehicleParams, slip, trajectory
    from mecanum.control.controller import Controller
    from mecanum.plant import KinematicSlipPlant

    v = VehicleParams()
    ctl = Controller(v, rectification=RectificationParams(symptomatic=True, preventive="per-wheel"))
    plant = KinematicSlipPlant(v, slip.scenario("varying"), 1e-3)
    traj = trajectory.benchmark()
    r, rd = traj.sample(np.arange(n_ticks) * 1e-3)
    times = np.empty(n_ticks)
    clock = time.perf_counter_ns
    for i in range(n_ticks):
        fix = (i * 1e-3, plant.pose) if i > 0 and i % 3000 == 0 else None
        angles, rates = plant.wheel_angles, plant.wheel_rates
        t0 = clock()
        tau = ctl.tick(angles, rates, r[i], rd[i], fix)
        times[i] = clock() - t0
        plant.step(tau, 1e-3)
    times = times[1000:] / 1e3
    return float(np.median(times)), float(np.percentile(times, 99))


def peak_rss(duration: float, log_period: float) -> float:
    code = (
        "import resource, os\nos.environ.setdefault('OPENBLAS_NUM_THREADS', '1')\n"
        + SCENARIO_CODE
        + "from dataclasses import replace\nfrom mecanum import TimingParams\n"
        + f"sc = replace(sc, timing=TimingParams(duration={duration}), log_period={log_period})\n"
        + "import tempfile\nfrom mecanum.sim import simulate_to_dir\n"
        + "with tempfile.TemporaryDirectory() as d:\n    simulate_to_dir(sc, d)\n"
        + "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n"
    )
    return float(_run(code, dict(os.environ)))


def forced_response_comparison() -> tuple[float, float]:
    import control

    from mecanum.control.linear import lifted_closed_loop, linear_step_scenario
    from mecanum.sim import simulate

    target = np.array([1.0, 0.0, 0.0])
    sc = linear_step_scenario(target, duration=30.0)
    simulate(sc)
    ours = min(_timed(lambda: simulate(sc)) for _ in range(5))
    res = simulate(sc)
    sys_ = lifted_closed_loop(sc.vehicle, sc.timing, sc.servo, sc.position)
    n = res.log.shape[0]
    t = np.arange(n) * sc.timing.position_period
    u = np.repeat(target[:, None], n, axis=1)
    theirs = min(_timed(lambda: control.forced_response(sys_, T=t, U=u)) for _ in range(5))
    y = np.asarray(control.forced_response(sys_, T=t, U=u).outputs)
    diff = max(
        float(np.max(np.abs(res.column(c) - y[k])))
        for k, c in enumerate(("x_true", "y_true", "theta_true"))
    )
    return theirs / ours, diff


def estimator_costs(n: int) -> dict[str, float]:
    from mecanum import RectificationParams, VehicleParams
    from mecanum.estimation.rectification import RectifiedOdometry

    v = VehicleParams()
    ours = RectifiedOdometry(v, RectificationParams(symptomatic=True, preventive="per-wheel"))
    angles = np.cumsum(np.full((n, 4), 0.004), axis=0)
    ours.encoder(1e-3, angles[0])
    t = time.perf_counter()
    for i in range(1, n):
        ours.encoder((i + 1) * 1e-3, angles[i])
    out = {"estimator_update_us": (time.perf_counter() - t) / (n - 1) * 1e6}
    out["estimator_update_compiled_ns"] = _compiled_update_ns(n)
    try:
        from wpimath.estimator import MecanumDrivePoseEstimator
        from wpimath.geometry import Pose2d, Rotation2d, Translation2d
        from wpimath.kinematics import MecanumDriveKinematics, MecanumDriveWheelPositions
    except ImportError:
        out["wpilib_update_us"] = out["wpilib_call_median_us"] = float("nan")
        return out
    kin = MecanumDriveKinematics(
        Translation2d(0.3, 0.25),
        Translation2d(0.3, -0.25),
        Translation2d(-0.3, 0.25),
        Translation2d(-0.3, -0.25),
    )
    est = MecanumDrivePoseEstimator(
        kin,
        Rotation2d(0.0),
        MecanumDriveWheelPositions(),
        Pose2d(),
        (0.1, 0.1, 0.1),
        (0.45, 0.45, 0.45),
    )
    times = np.empty(n)
    clock = time.perf_counter_ns
    t = time.perf_counter()
    for i in range(n):
        wp = MecanumDriveWheelPositions()
        a = angles[i] * 0.1
        wp.frontLeft, wp.frontRight, wp.rearLeft, wp.rearRight = a[0], a[1], a[2], a[3]
        heading = Rotation2d(0.0)
        t0 = clock()
        est.updateWithTime((i + 1) * 1e-3, heading, wp)
        times[i] = clock() - t0
    out["wpilib_update_us"] = (time.perf_counter() - t) / n * 1e6
    out["wpilib_call_median_us"] = float(np.median(times)) / 1e3
    return out


def _compiled_update_ns(n: int) -> float:
    from mecanum import RectificationParams, VehicleParams
    from mecanum._jit import njit
    from mecanum.estimation.rectification import make_rectifier, rectifier_encoder
    from mecanum.kinematics import jacobian_pinv

    v = VehicleParams()
    rect = RectificationParams(symptomatic=True, preventive="per-wheel")
    est = make_rectifier(rect, 1e-3, 0.5)
    jp = v.wheel_radius * jacobian_pinv(v)

    @njit(inline=False, nrt=False)  # compiled as the simulation loop is
    def loop(est, jp, n, theta):
        for i in range(1, n + 1):
            for c in range(4):
                theta[c] += 0.004
            rectifier_encoder(est, jp, i * 1e-3, theta)

    loop(est, jp, 10, np.zeros(4))
    best = min(_timed(lambda: loop(est, jp, n, np.zeros(4))) for _ in range(3))
    return best / n * 1e9


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="small batch and memory runs")
    ap.add_argument(
        "--no-compile",
        action="store_true",
        help="skip the compile measurement (two fresh processes, one compiling every kernel "
        "of the run from an empty cache: about a minute)",
    )
    args = ap.parse_args()
    quick = args.quick
    res: dict[str, object] = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, {platform.platform()}",
    }
    res["realtime_factor_single"], res["single_run_s"] = realtime_factor()
    res["traction_realtime_factor"] = traction_realtime_factor()
    if not args.no_compile:
        res["compile_s"], res["cached_load_s"] = compile_times()
    res["batch_steps_per_s"], res["batch_workers"] = batch_throughput(20 if quick else 1000)
    res["batch_size"] = 20 if quick else 1000
    res["tick_median_us"], res["tick_p99_us"] = tick_latency(5000 if quick else 30000)
    hour = 360.0 if quick else 3600.0
    res["rss_run_s"] = hour
    res["peak_rss_mb_1h"] = peak_rss(hour, 0.01)
    res["rss_growth_mb_log_off"] = peak_rss(hour, 0.0) - peak_rss(hour / 4, 0.0)
    res["speedup_vs_forced_response"], res["max_diff_vs_forced_response_m"] = (
        forced_response_comparison()
    )
    res.update(estimator_costs(2000 if quick else 20000))
    res["in_loop_tick_ns"] = res["single_run_s"] / BENCHMARK_TICKS * 1e9
    res["tick_over_wpilib_update"] = res["tick_median_us"] / res["wpilib_update_us"]
    res["tick_over_wpilib_call"] = res["tick_median_us"] / res["wpilib_call_median_us"]
    if args.json:
        print(json.dumps(res, indent=2, sort_keys=True))
        return 0
    rows = [
        ("machine", res["machine"], ""),
        (
            "real-time factor, one run (both, varying)",
            f"{res['realtime_factor_single']:.0f}x",
            f"{res['single_run_s'] * 1e3:.1f} ms for 53.9 s",
        ),
        (
            "real-time factor, traction plant (oracle, mu 1)",
            f"{res['traction_realtime_factor']:.0f}x",
            "sub-stepped friction physics",
        ),
        (
            "compile, first run / cached load",
            f"{res['compile_s']:.1f} s" if "compile_s" in res else "not measured",
            f"{res['cached_load_s']:.1f} s" if "cached_load_s" in res else "(--no-compile)",
        ),
        (
            f"batch of {res['batch_size']}",
            f"{res['batch_steps_per_s'] / 1e6:.2f} M steps/s",
            f"{res['batch_workers']} workers",
        ),
        (
            "deployable tick from CPython, median / p99",
            f"{res['tick_median_us']:.1f} us",
            f"{res['tick_p99_us']:.1f} us",
        ),
        (
            "deployable tick / WPILib update (with args)",
            f"{res['tick_over_wpilib_update']:.2f}",
            f"/ bare call: {res['tick_over_wpilib_call']:.2f}",
        ),
        (
            "tick inside the compiled loop (one run)",
            f"{res['in_loop_tick_ns']:.0f} ns",
            "sensors, controller, plant, scoring",
        ),
        (f"peak RSS, {hour:.0f} s run logged every 10 ms", f"{res['peak_rss_mb_1h']:.0f} MB", ""),
        ("RSS growth 4x duration, logging off", f"{res['rss_growth_mb_log_off']:.1f} MB", ""),
        (
            "forced_response time / ours (linear loop)",
            f"{res['speedup_vs_forced_response']:.2f}",
            f"max diff {res['max_diff_vs_forced_response_m']:.1e} m",
        ),
        (
            "encoder update: WPILib / ours (CPython)",
            f"{res['wpilib_update_us']:.2f} us",
            f"{res['estimator_update_us']:.2f} us (bare WPILib call "
            f"{res['wpilib_call_median_us']:.2f} us)",
        ),
        (
            "encoder update inside the compiled loop",
            f"{res['estimator_update_compiled_ns']:.0f} ns",
            "",
        ),
    ]
    w = max(len(r[0]) for r in rows)
    for name, a, b in rows:
        print(f"{name:<{w}}  {a:>16}  {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
