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
        paper=True,
        compared=True,
    ),
    EstimatorSpec(
        BOTH_PAPER,
        Family.RECTIFIER,
        "symptomatic + the paper's own preventive, one beta for all wheels (paper Fig. 8, 9)",
        uses_fixes=True,
        rectification=(True, "paper"),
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


def rectification_for(estimator: EstimatorSpec, rect):
    """The :class:`~mecanum.params.RectificationParams` the estimator runs with: its preset
    switches applied to ``rect`` (a non-rectifier runs with both rectifications off)."""
    from dataclasses import replace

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
