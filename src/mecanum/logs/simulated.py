"""What a robot would have logged on a simulated drive: a :class:`DriveLog` from one run.

The odometry samples are the simulator's log rows (every ``output.log_period``) after t = 0:
the estimator takes its first encoder sample one encoder period in (the controller skips
tick 0), and a ``.wpilog`` cannot hold a timestamp of 0 (:mod:`mecanum.logs.wpilog`).

- wheel positions, m: R_w x the encoder reading the controller was handed at the sample (the
  log's ``enc1`` .. ``enc4``: quantised, noisy, with the encoder faults; before the
  controller's own step check), so a log row must fall on an encoder sample
  (``output.log_period`` a multiple of ``timing.encoder_period``);
- commands, rad/s: the position loop's wheel-rate references (``w1_ref`` ..);
- gyro: the simulator has no gyro. With ``[wpilib] ideal_gyro = true`` the drive logs the
  true heading (what the WPILib comparator is handed then); otherwise no gyro (the paper's
  vehicle has none);
- vision fixes: every fix that arrived within the run (dropped ones are not logged), in
  arrival order, with the capture time it was stamped with, the measured pose, and the
  scenario's noise as std devs (``vision.noise_xy`` twice, ``vision.noise_heading``; NaN
  where the noise is 0: an ideal fix has no std dev to report);
- truth: the true pose and the true slip of every wheel at the sample;
- vehicle: the scenario's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MecanumError
from ..layout import Log, Wheel, wheel_column
from ..scenario import Scenario
from ..sim import SimResult, simulate
from .drive import DriveLog


def check_scenario(scenario: Scenario) -> None:
    """Raise a :class:`MecanumError` naming the setting when a run of ``scenario`` cannot
    make a drive log: no log (``output.log_period = 0``) or log rows off the encoder
    samples (call it before the run)."""
    timing = scenario.timing
    if scenario.log_period <= 0.0:
        raise MecanumError("output.log_period: 0 (no log); a drive log is made of log rows")
    n_log = round(scenario.log_period / timing.servo_period)
    if n_log % timing.encoder_ticks:
        raise MecanumError(
            f"output.log_period: {scenario.log_period} s is not a multiple of "
            f"timing.encoder_period ({timing.encoder_period} s): a drive log's samples are "
            "encoder samples"
        )


def from_run(result: SimResult, log: np.ndarray) -> DriveLog:
    """The drive of a finished run from its log rows ``log`` (N, LOG_WIDTH), which may be
    streamed ones (``simulate(..., log_sink=...)`` leaves ``result.log`` empty). A
    :class:`MecanumError` names the setting when the run cannot make a drive log (no log,
    log rows off the encoder samples, a future-stamped fix)."""
    sc = result.scenario
    check_scenario(sc)
    rows = np.asarray(log, dtype=float)
    rows = rows[rows[:, Log.T] > 0.0]
    if rows.shape[0] < 2:
        raise MecanumError("duration: a drive log needs at least 2 log rows after t = 0")
    t = rows[:, Log.T]
    enc = rows[:, Log.ENC : Log.ENC + 4]
    commands = rows[:, [wheel_column(c, Wheel.W_REF) for c in range(4)]]
    true_pose = rows[:, Log.X_TRUE : Log.X_TRUE + 3]
    true_slip = rows[:, [wheel_column(c, Wheel.SLIP) for c in range(4)]]
    gyro = true_pose[:, 2] if sc.wpilib.ideal_gyro else None

    table = result.fix_table
    kw: dict[str, np.ndarray] = {}
    if table is not None and table.shape[0]:
        arrived = table[table["verdict"] != "dropped"]
        arrived = arrived[np.argsort(arrived["t_arrival"], kind="stable")]
        future = arrived["t_stamp"] > arrived["t_arrival"]
        if future.any():
            raise MecanumError(
                "faults: a fix stamped after it arrived (a future-stamped fault) cannot be "
                "logged as a drive (capture after arrival)"
            )
        v = sc.vision
        std = np.array([v.noise_xy, v.noise_xy, v.noise_heading], dtype=float)
        std[std == 0.0] = np.nan
        kw = {
            "fix_arrival": arrived["t_arrival"],
            "fix_capture": arrived["t_stamp"],
            "fix_pose": np.column_stack([arrived[f"{q}_fix"] for q in ("x", "y", "theta")]),
            "fix_std": np.tile(std, (arrived.shape[0], 1)),
        }
    return DriveLog(
        t=t,
        wheel_positions=sc.vehicle.wheel_radius * enc,
        gyro=gyro,
        commands=commands,
        true_pose=true_pose,
        true_slip=true_slip,
        vehicle=sc.vehicle,
        source=f"simulated {sc.name}",
        **kw,
    )


def drive_log(scenario: Scenario) -> tuple[SimResult, DriveLog]:
    """Run ``scenario`` (:func:`mecanum.sim.simulate`) and return the result and what a robot
    would have logged on the drive (:func:`from_run`)."""
    result = simulate(scenario)
    return result, from_run(result, result.log)


RUN_WPILOG = "run.wpilog"
"""The ``.wpilog`` ``mecanum simulate --wpilog`` adds to the run's directory."""


def write_run_wpilog(out_dir: Path, result: SimResult, log: np.ndarray) -> list[str]:
    """Write :data:`RUN_WPILOG` into ``out_dir``: the drive of the run (:func:`from_run`) and
    its estimator's pose at every sample, ``entries.ESTIMATE_PREFIX`` + the estimator's
    name; returns the names of the files written (``extra`` of
    :func:`mecanum.sim.simulate_to_dir`)."""
    from . import wpilog

    drive = from_run(result, log)
    rows = np.asarray(log, dtype=float)
    rows = rows[rows[:, Log.T] > 0.0]
    est = rows[:, Log.X_EST : Log.X_EST + 3]
    wpilog.write(out_dir / RUN_WPILOG, drive, {result.scenario.estimator: (drive.t, est)})
    return [RUN_WPILOG]
