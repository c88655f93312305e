"""The estimator registry: every estimator's name and what it is, in one place.

Scenario validation, the CLI, ``compare`` and ``reproduce``, the batch runner, the output
writer and the deployable :class:`~mecanum.control.controller.Controller` all read this table;
no other source file spells an estimator's name. The registry is data only (it imports no
kernel): the compiled record of each *family* is built by
:func:`mecanum.estimation.family.make_estimator`.

Adding an estimator: a preset of an existing family is one :class:`EstimatorSpec` here. A new
family is one record type with its kernels (``encoder``, ``fix``, ``estimate``, ``kappa``),
one branch in :mod:`mecanum.estimation.family`, and its entries here. A Python-level
estimator (any object with ``encoder(t, angles, true_heading)``, ``fix(capture_time, pose)``,
``estimate``, ``kappa`` and ``counters``) needs only an entry naming its class.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from ..errors import MecanumError


class Family(Enum):
    """How an estimator runs."""

    GIVEN = "given"
    """The pose is handed in every tick (the true pose, or an outside estimator's)."""
    RECTIFIER = "rectifier"
    """Encoder odometry with symptomatic and/or preventive rectification (compiled)."""
    KALMAN = "kalman"
    """The multi-rate EKF with per-wheel scale states (compiled)."""
    PYTHON = "python"
    """A Python-level object fed by the simulator each tick (its estimate is GIVEN)."""


@dataclass(frozen=True)
class EstimatorSpec:
    """One estimator of the registry."""

    name: str
    """The name scenario files, the CLI and the Controller use."""
    family: Family
    summary: str
    """One line for help texts and reports."""
    uses_fixes: bool
    """Whether it uses the vision fixes at all."""
    rectification: tuple[bool, str] | None = None
    """RECTIFIER presets: (symptomatic, preventive mode) overriding ``[rectification]``;
    None takes the section as written."""
    factory: str | None = None
    """PYTHON family: ``module:Class`` of the estimator object, constructed as
    ``Class(vehicle, params, sample_period_s)`` with ``params`` the scenario section
    named ``params_section``."""
    params_section: str | None = None
    """The scenario section holding its tuning (``kalman``, ``wpilib``), if any."""
    extra: str | None = None
    """The ``pip install mecanum[EXTRA]`` it needs, if any."""
    requires: str | None = None
    """The module that extra provides (what to import to know it is installed)."""
    paper: bool = False
    """One of the paper's own configurations (the rows of ``mecanum reproduce``)."""
    compared: bool = False
    """A column of ``mecanum compare``."""
    lowpass_law: tuple[float, float] | None = None
    """RECTIFIER with symptomatic rectification: ``(a, b)`` of its tuned default low-pass
    time constant T_f = a * T_v ** b (s; T_v the vision period, s), used when
    ``[rectification] lowpass_time_constant`` is not given (see :data:`TUNED_LOWPASS`)."""
    true_slip: bool = False
    """GIVEN family: the factors handed to the controller are the true ones, kappa = 1 - s
    (the simulator's slip of the last step; the Controller's ``tick(..., slip=...)``)."""

    @property
    def compiled(self) -> bool:
        """Whether it runs inside the compiled loop (else a Python-level loop feeds it)."""
        return self.family is not Family.PYTHON

    @property
    def takes_pose(self) -> bool:
        """Whether the controller's estimate is handed in from outside every tick."""
        return self.family in (Family.GIVEN, Family.PYTHON)


ORACLE = "oracle"
ORACLE_SLIP = "oracle-slip"
ODOMETRY = "odometry"
RECTIFIED = "rectified"
SYMPTOMATIC = "symptomatic"
PREVENTIVE_PAPER = "preventive-paper"
PREVENTIVE_PER_WHEEL = "preventive-per-wheel"
BOTH = "both"
BOTH_PAPER = "both-paper"
WPILIB = "wpilib"
KALMAN = "kalman"
"""Every estimator's name, spelled once (other modules use these constants)."""

DEFAULT = ODOMETRY
"""The estimator of a scenario that names none."""

TUNED_LOWPASS: dict[str, tuple[float, float]] = {
    BOTH: (0.03, 0.0),
    BOTH_PAPER: (0.03, 0.0),
    SYMPTOMATIC: (0.03, 0.0),
}
"""Default T_f = a * T_v ** b (s) of the estimators with symptomatic rectification, chosen by
the procedure that chose WPILib's standard deviations (the lowest mean tracking-RMS ratio to
the oracle over the comparison's scenarios, here with the benchmark on a mu = 0.3 traction
floor too, three vision seeds each), as measured by::

    mecanum tune examples/tune/*.toml \
        --param rectification.lowpass_time_constant=0.03,0.1,0.3,1,3,10 \
        --over vision.period=1,2,3,6,10 --set vision.seed=0:3 \
        --estimator both,both-paper,symptomatic --out results/tune

(docs/tune/: tune.md and law.json). None has a law: the shortest T_f of the grid wins at
every T_v (``both``: at 1-6 s; at 10 s 0.3 s scores 1.6 % better), so each default is that
T_f for every T_v: the filter costs accuracy and buys smoothness, and since the held error
is the drift models' average of the fixes (``rectification.symptomatic_drift``) the fix
noise is averaged before the low-pass sees it. ``both`` had a power law, 0.567·T_v^0.146
(0.666 s at 3 s), from the estimators of an earlier version; re-run on this version its
score at T_v = 3 s is 2.07 at 0.03 s against 2.37 at 0.666 s (at 10 s 11.48 against
11.19: the long fix period is where a slower filter still pays, by 2.5 %).
"""

LOWPASS_FALLBACK = 4.0
"""T_f (s) of a rectifier without a tuned law (``rectified``, the preventive-only ones, where
it does nothing): the paper's 4 s."""


_SPECS = (
    EstimatorSpec(
        ORACLE,
        Family.GIVEN,
        "the true pose, kappa = 1 (lags with slip by s·v/((1 - s)·K_p))",
        uses_fixes=False,
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        ORACLE_SLIP,
        Family.GIVEN,
        "the true pose and the true slip, kappa = 1 - s (the physical limit of this loop)",
        uses_fixes=False,
        compared=True,
        true_slip=True,
    ),
    EstimatorSpec(
        ODOMETRY,
        Family.RECTIFIER,
        "encoders only, kappa = 1 (the ceiling to beat)",
        uses_fixes=False,
        rectification=(False, "off"),
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        RECTIFIED,
        Family.RECTIFIER,
        "odometry with the [rectification] section as written",
        uses_fixes=True,
    ),
    EstimatorSpec(
        SYMPTOMATIC,
        Family.RECTIFIER,
        "low-pass-filtered vision correction (paper Fig. 5)",
        uses_fixes=True,
        rectification=(True, "off"),
        lowpass_law=TUNED_LOWPASS[SYMPTOMATIC],
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        PREVENTIVE_PAPER,
        Family.RECTIFIER,
        "one slip rate for all wheels revises 1 - beta (paper Fig. 7)",
        uses_fixes=True,
        rectification=(False, "paper"),
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        PREVENTIVE_PER_WHEEL,
        Family.RECTIFIER,
        "per-wheel kappa by recursive least squares",
        uses_fixes=True,
        rectification=(False, "per-wheel"),
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        BOTH,
        Family.RECTIFIER,
        "symptomatic + per-wheel preventive (paper Fig. 8, 9, 15)",
        uses_fixes=True,
        rectification=(True, "per-wheel"),
        lowpass_law=TUNED_LOWPASS[BOTH],
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        BOTH_PAPER,
        Family.RECTIFIER,
        "symptomatic + the paper's own preventive, one beta for all wheels (paper Fig. 8, 9)",
        uses_fixes=True,
        rectification=(True, "paper"),
        lowpass_law=TUNED_LOWPASS[BOTH_PAPER],
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        WPILIB,
        Family.PYTHON,
        "WPILib's MecanumDrivePoseEstimator (robotpy-wpimath)",
        uses_fixes=True,
        factory="mecanum.estimation.wpilib:WpilibEstimator",
        params_section=WPILIB,
        extra=WPILIB,
        requires="wpimath",
        compared=True,
    ),
    EstimatorSpec(
        KALMAN,
        Family.KALMAN,
        "multi-rate EKF with per-wheel kappa states",
        uses_fixes=True,
        params_section=KALMAN,
        compared=True,
    ),
)

ESTIMATORS: dict[str, EstimatorSpec] = {s.name: s for s in _SPECS}
"""Every estimator by name, in report order."""


def names(**flags: bool) -> tuple[str, ...]:
    """Estimator names in report order, filtered by attributes: ``names(paper=True)``,
    ``names(compiled=False)``, ``names(uses_fixes=False)``."""
    return tuple(
        s.name for s in _SPECS if all(getattr(s, key) == value for key, value in flags.items())
    )


def spec(name: object, field: str = "estimator.kind") -> EstimatorSpec:
    """The spec of ``name``; a :class:`MecanumError` naming ``field`` for any other value."""
    try:
        return ESTIMATORS[name]  # type: ignore[index]
    except (KeyError, TypeError):
        raise MecanumError(
            f"{field}: expected one of {', '.join(ESTIMATORS)}, got {str(name)[:40]!r}"
        ) from None


def default_lowpass(estimator: EstimatorSpec, vision_period: float | None) -> float:
    """The default T_f (s) of ``estimator`` at vision period ``vision_period`` (s): its tuned
    law a * T_v ** b (:data:`TUNED_LOWPASS`), else :data:`LOWPASS_FALLBACK`; without a
    period the law is read at the benchmark's 3 s."""
    if estimator.lowpass_law is None:
        return LOWPASS_FALLBACK
    a, b = estimator.lowpass_law
    t_v = 3.0 if vision_period is None else float(vision_period)
    return float(a * t_v**b)


def rectification_for(estimator: EstimatorSpec, rect, vision_period: float | None = None):
    """The :class:`~mecanum.params.RectificationParams` the estimator runs with: its preset
    switches applied to ``rect`` (a non-rectifier runs with both rectifications off), and an
    unset ``lowpass_time_constant`` replaced by :func:`default_lowpass` at ``vision_period``
    (s)."""
    from dataclasses import replace

    if rect.lowpass_time_constant is None:
        rect = replace(rect, lowpass_time_constant=default_lowpass(estimator, vision_period))
    if estimator.family is not Family.RECTIFIER:
        return replace(rect, symptomatic=False, preventive="off")
    if estimator.rectification is None:
        return rect
    sym, prev = estimator.rectification
    return replace(rect, symptomatic=sym, preventive=prev)


def available(estimator: EstimatorSpec) -> bool:
    """Whether the module an estimator's extra provides can be imported here."""
    if estimator.requires is None:
        return True
    import importlib

    try:
        importlib.import_module(estimator.requires)
    except ImportError:
        return False
    return True


def install_hint(estimator: EstimatorSpec) -> str:
    """``pip install 'mecanum[EXTRA]'`` for an estimator behind an extra ('' otherwise)."""
    return f"pip install 'mecanum[{estimator.extra}]'" if estimator.extra else ""
