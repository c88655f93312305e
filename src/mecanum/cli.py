"""The ``mecanum`` command line: parses arguments and calls library functions.

Commands: ``simulate`` (one scenario file), ``model`` (a scenario's or the default vehicle's
matrices, servo gains, poles and their damping; ``--json``), ``reproduce`` (the paper's
figures and tables), ``compare`` (estimator comparison),
``sweep`` (one scenario over a grid of parameter values, on all cores or a Dask cluster).

Exit codes: 0 success; 2 bad input (each problem on its own stderr line, prefixed
``mecanum: error:``; no output file written; ``--out`` is checked before anything runs) or a
command not available in this installation; 3 the run diverged (its state turned non-finite:
``diverged at t = ... s``; nothing written); 1 an output that cannot be written; 130
interrupted (Ctrl-C), 143 terminated (SIGTERM): outputs are built in a temporary directory,
which is removed, so no partial output is left behind.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import shlex
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from . import __version__, _jit
from .errors import MecanumError, MecanumWarning, SimulationDiverged
from .estimation import registry
from .progress import Reporter

EXIT_OK = 0
EXIT_IO = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

_PREFIX = "mecanum: error: "


class _CommandUnavailable(Exception):
    """A command whose implementing module is missing from this installation."""


class _Terminated(BaseException):
    """SIGTERM arrived: unwinds like Ctrl-C (temporary outputs are removed on the way)."""


def _on_signal(signum, frame) -> None:
    """SIGTERM and SIGINT: unwind (the temporary output directory is removed on the way);
    recorded too, so a run whose exception was swallowed still never publishes."""
    from . import output

    exc: BaseException = KeyboardInterrupt() if signum == signal.SIGINT else _Terminated()
    output.abort_with(exc)
    raise exc


def _install_handlers() -> dict[int, object]:
    """Our SIGTERM/SIGINT handlers; returns the previous ones (none off the main thread)."""
    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            previous[sig] = signal.signal(sig, _on_signal)
        except ValueError:  # not the main thread: the signals keep their handlers
            pass
    return previous


def _check_out(args: argparse.Namespace) -> None:
    """``--out`` of the commands that write a directory, checked before anything runs."""
    if getattr(args, "out", None) is not None:
        from .output import check_out_dir

        check_out_dir(args.out, "--out")


MAX_LINE = 200
"""Longest line an error or refusal prints (characters)."""


def fit_line(line: str, limit: int = MAX_LINE) -> str:
    """``line`` in at most ``limit`` characters: cut in the middle of its longest word (a
    path, a value echoed back), else of its longest ``": "``-separated part (a sweep row's
    values), else at its end."""
    excess = len(line) - limit
    if excess <= 0:
        return line
    for sep in (" ", ": "):
        parts = line.split(sep)
        i = max(range(len(parts)), key=lambda k: len(parts[k]))
        keep = len(parts[i]) - excess - 3
        if keep >= 16:
            w = parts[i]
            parts[i] = f"{w[: keep // 2]}...{w[len(w) - (keep - keep // 2) :]}"
            return sep.join(parts)
    return line[: limit - 3] + "..."


def _err(line: str) -> None:
    print(fit_line(f"{_PREFIX}{line}"), file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors in one line of at most :data:`MAX_LINE` characters (it
    echoes an unknown argument or a bad value whole)."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, fit_line(f"{self.prog}: error: {message}") + "\n")


_progress: Reporter = Reporter()
"""Progress lines and bars of the running command on stderr (a :class:`Reporter`, also
callable as ``_progress(message)``); :func:`main` makes a new one for each run, writing
nothing with ``--quiet``. Errors and warnings do not go through it: ``--quiet`` keeps them,
and keeps the result lines on stdout."""


# --------------------------------------------------------------------------- simulate


def _summary(result, paths: dict[str, Path]) -> str:
    sc = result.scenario
    m = result.metrics
    mm = 1000.0
    est = sc.estimator
    rect = sc.effective_rectification()
    if registry.spec(est).family is registry.Family.RECTIFIER and est != registry.ODOMETRY:
        parts = []
        if rect.symptomatic:
            parts.append(f"symptomatic T_f {rect.lowpass_time_constant:g} s")
        if rect.preventive != "off":
            parts.append(f"preventive {rect.preventive}")
        est = f"{est} ({', '.join(parts) or 'no rectification'})"
    kappa = " ".join(f"{k:.4f}" for k in np.asarray(result.kappa).ravel())
    heading_deg = round(math.degrees(m["tracking_heading_final_rad"]), 3) + 0.0  # no "-0.000"
    lines = [
        f"scenario    {sc.name}",
        f"estimator   {est}",
        f"duration    {m['duration_s']:g} s ({m['servo_steps']} servo steps)",
        f"tracking    position error RMS {m['tracking_position_rms_m'] * mm:.2f} mm, "
        f"max {m['tracking_position_max_m'] * mm:.2f} mm, "
        f"final {m['tracking_position_final_m'] * mm:.2f} mm",
        f"estimation  position error RMS {m['estimation_position_rms_m'] * mm:.2f} mm",
        f"heading     final tracking error {heading_deg:.3f} deg",
        f"kappa       {kappa}",
        "wrote       " + ", ".join(str(p) for p in paths.values()),
    ]
    return "\n".join(lines)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .scenario import load

    scenario = load(args.scenario)  # before importing the simulator: bad files fail fast

    from .progress import compiling_notice
    from .sim import simulate_to_dir

    out_dir = Path(args.out) if args.out is not None else Path("out") / scenario.name
    if args.out is None:
        from .output import check_out_dir

        name = scenario.name
        if (
            name.strip() in ("", ".", "..")
            or any(c in name for c in ("/", "\\", "\x00"))
            or len(name.encode("utf-8", "replace")) > 200
        ):  # the name is a label; as a directory it would escape out/ or be out/ itself
            raise MecanumError(
                f"--out (default out/<scenario name>): the scenario name {name[:60]!r} is not "
                "a file name; give --out"
            )
        check_out_dir(out_dir, "--out (default out/<scenario name>)")
    extra = None
    if args.wpilog:
        from .logs import simulated, wpilog

        wpilog.require()  # the extra is missing: say so before the run
        simulated.check_scenario(scenario)
        extra = simulated.write_run_wpilog
    compiling_notice(_progress)
    try:
        result, paths = simulate_to_dir(scenario, out_dir, extra)
    except ImportError as exc:
        raise _CommandUnavailable(
            f"estimator {scenario.estimator!r} is not available in this installation ({exc})"
        ) from exc
    print(_summary(result, paths))
    return EXIT_OK


# --------------------------------------------------------------------------- model


def _cmd_precompile(args: argparse.Namespace) -> int:
    from .precompile import precompile

    precompile(args.scenario, simulator=args.simulator, say=lambda line: print(line, flush=True))
    return EXIT_OK


def _cmd_model(args: argparse.Namespace) -> int:
    from . import _checks, model_info
    from .params import RANGES, ServoParams, VehicleParams

    vehicle, servo, period, source, period_from = VehicleParams(), ServoParams(), 1e-3, None, ""
    if args.scenario is not None:
        from .scenario import load

        sc = load(args.scenario)  # a bad file: one line per problem, exit 2
        vehicle, servo, period, source = sc.vehicle, sc.servo, sc.timing.servo_period, args.scenario
        period_from = " (timing.servo_period)"
    if args.period is not None:
        lo, hi, _ = RANGES["timing.servo_period"]  # the range a scenario file has
        period, period_from = _checks.bounded("--period", args.period, lo, hi, "s"), " (--period)"
    try:
        model_info.report(
            vehicle,
            servo,
            period,
            source=source,
            period_from=period_from if source is not None else "",
            as_json=args.json,
            write=lambda text: print(text, flush=True),
        )
    except MecanumError as exc:
        key = "timing.servo_period"
        if args.period is None or not str(exc).startswith(key):
            raise
        raise MecanumError("--period" + str(exc)[len(key) :]) from exc  # what was given
    return EXIT_OK


# --------------------------------------------------------------------------- reproduce / compare


PLOTS_EXTRA = "pip install 'mecanum[plots]'"
"""What installs matplotlib, which the figure-writing commands need."""


def _is_matplotlib(exc: ImportError) -> bool:
    """Whether an ImportError is matplotlib missing (or blocked)."""
    name = getattr(exc, "name", None) or ""
    return name == "matplotlib" or name.startswith("matplotlib.") or "matplotlib" in str(exc)


def _lazy(module: str, command: str) -> Callable[..., Path]:
    """``mecanum.<module>.run``, imported only when the command runs."""
    try:
        mod = importlib.import_module(f"mecanum.{module}")
    except ImportError as exc:
        if isinstance(exc, ModuleNotFoundError) and exc.name == f"mecanum.{module}":
            why = f"mecanum.{module} is not part of this installation"
        elif _is_matplotlib(exc):
            why = f"it draws figures with matplotlib: {PLOTS_EXTRA}"
        else:
            why = f"importing mecanum.{module} failed: {exc}"
        raise _CommandUnavailable(f"the {command!r} command is not available ({why})") from exc
    return mod.run


def _cmd_reproduce(args: argparse.Namespace) -> int:
    run = _lazy("reproduce", "reproduce")
    extra = {} if args.docs is None else {"docs": args.docs}
    report = run(args.out, quick=args.quick, progress=_progress, **extra)
    print(f"report: {report}")
    if args.docs is not None:
        print(f"results page: {Path(args.docs) / 'results.md'}")
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
    run = _lazy("compare", "compare")
    extra = {"sweep_wpilib": True} if args.sweep_wpilib else {}
    plants = [p.strip() for p in args.plant.split(",") if p.strip()]
    if not plants:
        raise MecanumError(f"--plant: expected one or more plants, got {args.plant!r}")
    if plants != ["kinematic"]:  # checked by the comparison before anything runs
        extra["plants"] = plants
    report = run(args.out, progress=_progress, **extra)
    print(f"report: {report}")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .batch import parse_axis
    from .progress import Reporter

    axes = [parse_axis(spec, "--set") for spec in args.set]  # sized before anything loads
    try:
        from .sweep import check_axes, sweep_to_dir
    except ImportError as exc:
        raise _CommandUnavailable(f"the 'sweep' command is not available ({exc})") from exc
    axes = check_axes(axes)  # the grid's size too
    from .scenario import read

    data = read(args.scenario)
    if "name" not in data:  # named after the file, as `mecanum simulate` names it
        data = {"name": Path(args.scenario).stem, **data}
    rows, paths = sweep_to_dir(
        data,
        axes,
        args.out,
        source=args.scenario,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=Reporter(quiet=getattr(args, "quiet", False)),
        resume=args.resume,
    )
    print(f"{len(rows)} runs: " + ", ".join(str(p) for p in paths.values()))
    return EXIT_OK


# --------------------------------------------------------------------------- tune


def _cmd_tune(args: argparse.Namespace) -> int:
    from .batch import parse_axis

    param = parse_axis(args.param, "--param")
    over = parse_axis(args.over, "--over")
    averaged = tuple((k, tuple(v)) for k, v in (parse_axis(s, "--set") for s in args.set))
    estimators = ()
    if args.estimator is not None:
        estimators = tuple(e.strip() for e in args.estimator.split(",") if e.strip())
        if not estimators:
            raise MecanumError(
                f"--estimator: expected one or more estimator names, got {args.estimator!r:.60}"
            )
    tune = importlib.import_module("mecanum.tune")
    relative = None if args.relative_to in ("", "none") else args.relative_to
    spec = tune.TuneSpec(
        param=(param[0], tuple(param[1])),
        over=(over[0], tuple(over[1])),
        averaged=averaged,
        estimators=estimators,
        metric=args.metric,
        relative_to=relative,
    )
    # sized before the files load (each file's own estimator when --estimator is not given)
    tune.check_size(spec, [len(estimators) or 1] * len(args.scenario))
    command = shlex.join(["mecanum", *getattr(args, "words", ["tune"])])
    engine = tune.sweep_engine(args.scheduler, args.workers, spec)
    report = tune.run(
        args.scenario, spec, args.out, command=command, engine=engine, progress=_progress
    )
    print(f"report: {report}")
    return EXIT_OK


# --------------------------------------------------------------------------- animate


def _cmd_animate(args: argparse.Namespace) -> int:
    try:
        animate = importlib.import_module("mecanum.animate")
    except ImportError as exc:
        why = f"it draws with matplotlib: {PLOTS_EXTRA}" if _is_matplotlib(exc) else str(exc)
        raise _CommandUnavailable(f"the 'animate' command is not available ({why})") from exc
    path, summary = animate.run(
        args.scenario,
        args.gif,
        fps=args.fps,
        speedup=args.speedup,
        max_frames=args.max_frames,
        progress=_progress,
    )
    print(f"animation: {path} ({summary})")
    return EXIT_OK


def _check_map(args: argparse.Namespace) -> None:
    """``--map`` read and checked before the log, its problems naming the option."""
    if args.map is not None:
        from .logs import mapping

        try:
            mapping.load(args.map)
        except MecanumError as exc:
            raise MecanumError(f"--map: {exc}") from None


def _cmd_replay(args: argparse.Namespace) -> int:
    from . import replay

    _check_map(args)
    names = None
    if args.estimator is not None:
        names = [n.strip() for n in args.estimator.split(",") if n.strip()]
        if not names:
            raise MecanumError(f"--estimator: expected one or more names, got {args.estimator!r}")
    result, lines = replay.run(
        args.log, args.out, args.map, names, args.vehicle, progress=_progress
    )
    for line in lines:
        print(fit_line(f"mecanum: replay: {line}"), file=sys.stderr)
    for name, r in result.runs.items():
        m = r.metrics
        rms = m["fix_prediction_rms_m"]
        score = "no fix scored" if rms is None else f"fix prediction RMS {rms * 1e3:.2f} mm"
        print(f"{name}: {score} ({m['fixes_scored']} fixes)")
    print(f"replay: {Path(args.out) / replay.MD_NAME}")
    return EXIT_OK


# --------------------------------------------------------------------------- calibrate


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from . import calibrate, calibration, output

    text = os.fspath(args.cal_out)
    if text == "":
        raise MecanumError("--out: expected a calibration file name, got an empty string")
    out = Path(os.path.abspath(text))
    output.check_path_length(out, "--out", text)
    if out.is_dir():
        raise MecanumError(f"--out: {text} is an existing directory, expected a .json file")
    output.check_writable_parent(out, "--out", text)
    vehicle = None
    if args.vehicle is not None:
        from . import scenario

        vehicle = scenario.load(args.vehicle).vehicle
    from .logs import read

    _check_map(args)
    log = read(args.log, mapping=args.map)
    result = calibrate.fit(log, vehicle)
    cal = calibrate.to_calibration(result, source=str(args.log))
    calibration.save(cal, out)
    print(f"log         {args.log}: {log.duration:.1f} s of odometry, {log.fix_capture.size} fixes")
    print(calibrate.table(result))
    print(f"wrote       {text}")
    return EXIT_OK


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mecanum`` command."""
    parser = _Parser(
        prog="mecanum",
        description="Model, control and simulate Mecanum-wheeled vehicles with position "
        "rectification.",
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"mecanum {__version__} (kernels: {_jit.backend_description()})",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help=_QUIET_HELP)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "simulate",
        help="run one TOML scenario, write log.csv and metrics.json",
        description="Run one scenario file (schema: docs/scenario.md) and write log.csv and "
        "metrics.json into the output directory.",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file")
    p.add_argument("--out", metavar="DIR", help="output directory (default: out/<scenario name>)")
    p.add_argument(
        "--wpilog",
        action="store_true",
        help="also write DIR/run.wpilog: what a robot would log, the truth and the estimate "
        "(robotpy-wpiutil: mecanum[wpilib]; entries: docs/logs.md)",
    )
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "model",
        help="print a vehicle's model matrices, servo gains, poles and their damping",
        description="Print J, J+, M, the discretised A_d, B_d, the servo gains h, k, the "
        "closed-loop poles on the locked and free-wheel models, and the natural frequency, "
        "damping ratio and time constant of every pole (open loop and closed servo loop, both "
        "models) of the scenario's vehicle and servo (without a "
        "scenario: the defaults).",
    )
    p.add_argument(
        "scenario", nargs="?", metavar="SCENARIO.toml", help="scenario file (default vehicle)"
    )
    p.add_argument(
        "--period",
        type=float,
        default=None,
        metavar="S",
        help="servo period T_s, s (default: the scenario's timing.servo_period, else 0.001)",
    )
    p.add_argument(
        "--json", action="store_true", help="the same content as one JSON document on stdout"
    )
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser(
        "precompile",
        help="compile the kernels ahead of time (the Controller, the drop-in, ...)",
        description="Compile, or load from the kernel cache, the deployable Controller of "
        "every compiled estimator and the robotpy drop-in (when robotpy-wpimath is "
        "installed), so that the first run on this machine does not wait for the compiler. "
        "Nothing to do where the kernels run as Python.",
    )
    p.add_argument(
        "scenario",
        nargs="*",
        metavar="SCENARIO.toml",
        help="scenario files whose own Controller and simulation to compile too",
    )
    p.add_argument(
        "--simulator",
        action="store_true",
        help="also the simulator's loop of every compiled estimator (minutes)",
    )
    p.set_defaults(func=_cmd_precompile)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's figures and tables",
        description="Run the paper's scenarios and write figures, tables and a report.",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument(
        "--docs",
        metavar="DOCS_DIR",
        help="also write DOCS_DIR/results.md (the generated results page) and copy the "
        "figures it and the README embed into DOCS_DIR/img/ (other files there are kept)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="leave out the optional second panels of the figures (every file is still written)",
    )
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser(
        "compare",
        help="compare the estimators on the benchmark",
        description="Compare the estimators (rectification, Kalman, WPILib) and write a report.",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument(
        "--sweep-wpilib",
        action="store_true",
        help="also sweep WPILib's standard deviations (wpilib_sweep.csv/.md; minutes)",
    )
    p.add_argument(
        "--plant",
        default="kinematic",
        metavar="P1,P2",
        help="plants to compare on: kinematic (the slip scenarios), traction, mujoco "
        "(the benchmark on a mu = 0.3 floor; mujoco needs mecanum[mujoco]); default kinematic",
    )
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "sweep",
        help="run a scenario over a grid of parameter values (all cores, or a Dask cluster)",
        description="Run SCENARIO.toml for every combination of the --set values and write "
        "sweep.parquet and sweep.csv: one row per run with its axis values, every metric, "
        "kappa, the estimator's counters and its whole scenario (docs/sweep.md).",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="base scenario file")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUES",
        help="an axis: comma-separated TOML values (2,4,8 or true,false) or an integer "
        "range a:b; repeat for a grid",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    _engine_args(p)
    p.add_argument(
        "--resume",
        action="store_true",
        help="skip the rows an interrupted sweep (or the published sweep.parquet) finished",
    )
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "tune",
        help="the best value of one parameter for each value of another, and the law between",
        description="For each --over value, run every --param value on the scenario files "
        "(averaged over the --set axes), score each by --metric (divided by the same run of "
        "--relative-to), pick the best --param value and fit best = a * over^b. Writes "
        "tune.csv, scores.csv, best.csv, law.json, tune.md, heatmap_<estimator>.png, law.png.",
    )
    p.add_argument("scenario", nargs="+", metavar="SCENARIO.toml", help="scenario files")
    p.add_argument(
        "--param",
        required=True,
        metavar="SECTION.KEY=VALUES",
        help="the parameter to tune: positive values, e.g. "
        "rectification.lowpass_time_constant=0.1,0.3,1,3",
    )
    p.add_argument(
        "--over",
        required=True,
        metavar="SECTION.KEY=VALUES",
        help="the parameter the best value depends on: positive values, e.g. "
        "vision.period=1,2,3,6,10",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUES",
        help="an axis the score is averaged over (seeds: vision.seed=0:5); repeat for more",
    )
    p.add_argument(
        "--estimator",
        default=None,
        metavar="E1,E2",
        help="estimators to tune, each on its own (default: each file's [estimator] kind)",
    )
    p.add_argument(
        "--metric",
        default="tracking_position_rms_m",
        help="the metric of metrics.json to minimise (tracking_position_rms_m)",
    )
    p.add_argument(
        "--relative-to",
        default=registry.ORACLE,
        metavar="ESTIMATOR",
        help="divide each run's metric by this estimator's on the same scenario "
        "(oracle; 'none': the raw metric)",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    _engine_args(p)
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser(
        "animate",
        help="animate one scenario as a GIF: vehicle, wheels, fixes and locus",
        description="Simulate SCENARIO.toml and write an animated GIF of the run: the "
        "reference path, the driven locus, the vehicle outline with its four wheels, the "
        "estimate and every vision fix as it arrives (written whole, or not at all).",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file")
    p.add_argument("--out", dest="gif", metavar="F.gif", required=True, help="the GIF to write")
    p.add_argument("--fps", type=float, default=None, help="frames per second (12)")
    p.add_argument(
        "--speedup",
        type=float,
        default=None,
        metavar="X",
        help="simulated seconds per second of GIF (default: the smallest, at least 1, that "
        "fits --max-frames)",
    )
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="most frames (300)")
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser(
        "replay",
        help="run every estimator offline over a drive log; score each on the fixes it predicts",
        description="Replay a drive log (.wpilog or .csv; --map names its entries) through "
        "every estimator, each fed what the robot program was, and score each fix against "
        "the estimate before the fix was fed (with truth in the log, the estimate's error "
        "too). Writes replay.csv, replay.md, fix_error.png and estimates.wpilog into DIR "
        "(whole, or not at all). docs/logs.md#replay.",
    )
    p.add_argument("log", metavar="LOG", help="the drive log: .wpilog or .csv")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument("--map", metavar="MAP.toml", default=None, help="entry names of the log")
    p.add_argument(
        "--estimator",
        metavar="E,...",
        default=None,
        help="estimators to run, comma-separated: registry names (odometry, both, kalman, "
        "...), dropin, wpilib (default: odometry, symptomatic, preventive-per-wheel, both, "
        "kalman, dropin, wpilib)",
    )
    p.add_argument(
        "--vehicle",
        metavar="SCENARIO.toml",
        default=None,
        help="take the vehicle geometry from this scenario (default: the log's)",
    )
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser(
        "calibrate",
        help="fit kappa, lateral efficiency, lever and gyro scale from one drive's log",
        description="Fit, from one drive with vision fixes (a .wpilog or .csv log), each "
        "wheel's effective-radius factor, the lateral efficiency, the lever scale and the "
        "gyro scale with 95 % intervals, by least squares over the whole log, and write "
        "them as a calibration file ([estimator] calibration = CAL.json). What the drive "
        "did not determine is said and left at its nominal value (docs/calibrate.md).",
    )
    p.add_argument("log", metavar="LOG", help="the drive's log (.wpilog or .csv)")
    p.add_argument(
        "--out", dest="cal_out", metavar="CAL.json", required=True, help="calibration to write"
    )
    p.add_argument("--map", metavar="MAP.toml", default=None, help="the log's entry names")
    p.add_argument(
        "--vehicle",
        metavar="SCENARIO.toml",
        default=None,
        help="the nominal geometry (its [vehicle]; default: the log's, else the default vehicle)",
    )
    p.set_defaults(func=_cmd_calibrate)
    _quiet_everywhere(sub)
    return parser


_QUIET_HELP = "no progress lines or bars on stderr (errors, warnings and results still shown)"


def _engine_args(p: argparse.ArgumentParser) -> None:
    """--scheduler and --workers: where a sweep's runs go (mecanum.sweep.sweep_engine)."""
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing dask.distributed cluster (tcp://host:8786; needs "
        "mecanum[sweep]); default: threads on this machine",
    )
    p.add_argument("--workers", type=int, default=None, help="local threads (default: all cores)")


def _quiet_everywhere(sub: argparse._SubParsersAction) -> None:
    """``-q/--quiet`` after any command's name too (``mecanum sweep ... --quiet``), the same
    as before it (``mecanum --quiet sweep ...``): without a default of its own, so it never
    overrides the global one."""
    for p in sub.choices.values():
        if not {"-q", "--quiet"} & set(p._option_string_actions):
            p.add_argument(
                "-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help=_QUIET_HELP
            )


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"mecanum: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(words)
        _single_values(parser, args)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    args.words = words  # the command as given (global options included), for the reports
    from . import output

    global _progress
    _progress = Reporter(quiet=bool(getattr(args, "quiet", False)))
    output.abort_with(None)
    previous = _install_handlers()
    try:
        with np.printoptions(precision=6, suppress=True, linewidth=110), warnings.catch_warnings():
            warnings.simplefilter("default", MecanumWarning)  # printed once each, one line
            warnings.showwarning = _show_warning
            _check_out(args)
            code = int(args.func(args))
            output.raise_if_aborted()  # a signal whose exception was swallowed
            return code
    except KeyboardInterrupt:
        print("mecanum: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated:
        print("mecanum: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except SimulationDiverged as exc:
        source = getattr(args, "scenario", None)
        if isinstance(source, list):  # tune and compare take several files
            source = ", ".join(map(str, source))
        _err(f"{source}: {exc}" if source else str(exc))
        return EXIT_DIVERGED
    except MecanumError as exc:
        source = getattr(exc, "source", None)
        lead = f"{source}: " if source else ""
        for line in str(exc).splitlines() or [type(exc).__name__]:
            _err(lead + line)
        return EXIT_USAGE
    except _CommandUnavailable as exc:
        _err(str(exc))
        return EXIT_USAGE
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        _err(f"{where}{exc.strerror or exc}")
        return EXIT_IO
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        output.abort_with(None)


def _single_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """A usage error for an option of one value that argparse handed over as a list: it
    turns ``--out=--`` into ``[]`` (its "--" marker), which no command expects."""
    parsers = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            parsers += [sub for name, sub in action.choices.items() if name == args.command]
    for p in parsers:
        for action in p._actions:
            if action.nargs is not None or not action.option_strings:
                continue
            value = getattr(args, action.dest, None)
            if isinstance(action, argparse._AppendAction) and isinstance(value, list):
                bad = any(isinstance(v, list) for v in value)  # each given once: one value
            else:
                bad = isinstance(action, argparse._StoreAction) and isinstance(value, list)
            if bad:
                p.error(f"argument {action.option_strings[-1]}: expected one value, got '--'")


def console() -> int:
    """The ``mecanum`` console script: :func:`main`, and after Ctrl-C or SIGTERM an exit
    that does not wait for worker threads still running a row (a compile cannot be
    interrupted): the outputs are already cleaned up when :func:`main` returns."""
    code = main()
    if code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(console())
