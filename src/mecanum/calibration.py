"""Slip calibration files: what an estimator learned, to start the next run from it.

A calibration is a small JSON object::

    {"format": "mecanum-calibration/1", "estimator": "kalman",
     "kappa": [k1, k2, k3, k4], "kappa_covariance": [[...4 x 4...]] or null}

``kappa`` are the effective-radius factors (FL, FR, RL, RR; 1 = no slip); the covariance is
their 4 x 4 block where the estimator keeps one (the Kalman filter's kappa states, the
per-wheel learner's recursive-least-squares covariance). Files are written atomically.

A calibration fitted from a drive (``mecanum calibrate``, :mod:`mecanum.calibrate`) adds,
all optional (a file without them is read as before)::

    "lateral_efficiency": eta, "lever_scale": lambda, "gyro_scale": g   (numbers or null),
    "ci95": {"kappa_1": [low, high] or null, ..., "gyro_scale": [...], "kappa_mean": ...},
    "undetermined": ["what the drive could not determine, and what was fixed", ...],
    "residual_rms": {"fix_xy": m, "fix_heading": rad, "gyro": rad},
    "source": "the log it came from",
    "fit": {"method": "...", "fixes": n, "duration_s": s, ...}   (numbers and strings)

``kappa_covariance`` of a fit is the fit's (with the Kalman filter's prior variance along a
kappa combination the drive did not determine), so a warm-started filter starts as sure of
kappa as the drive made it.
"""

from __future__ import annotations

import json
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MecanumError
from .output import atomic_write_text

FORMAT = "mecanum-calibration/1"


@dataclass(frozen=True)
class Calibration:
    """Learned effective-radius factors (4,) and, where known, their covariance (4, 4)."""

    kappa: tuple[float, float, float, float]
    kappa_covariance: tuple[tuple[float, ...], ...] | None = None
    estimator: str = ""
    lateral_efficiency: float | None = None
    lever_scale: float | None = None
    gyro_scale: float | None = None
    ci95: dict[str, tuple[float, float] | None] | None = None
    undetermined: tuple[str, ...] = ()
    residual_rms: dict[str, float] | None = None
    source: str = ""
    fit: dict[str, float | int | str] | None = None

    def __post_init__(self) -> None:
        self._check_fit_fields()
        self._check_kappa()

    def _check_fit_fields(self) -> None:
        s = object.__setattr__
        for name in ("lateral_efficiency", "lever_scale", "gyro_scale"):
            v = getattr(self, name)
            if v is not None:
                if not _finite_number(v) or v <= 0:
                    raise MecanumError(f"calibration.{name}: expected a positive number or null")
                s(self, name, float(v))
        if self.ci95 is not None:
            if not isinstance(self.ci95, dict):
                raise MecanumError("calibration.ci95: expected a table of [low, high] or null")
            ci = {}
            for k, v in self.ci95.items():
                if v is not None and not (
                    isinstance(v, list | tuple)
                    and len(v) == 2
                    and all(_finite_number(x) for x in v)
                    and v[0] <= v[1]
                ):
                    raise MecanumError(
                        f"calibration.ci95.{str(k)[:40]}: expected [low, high] (low <= high) "
                        f"or null, got {str(v)[:60]}"
                    )
                ci[str(k)] = None if v is None else (float(v[0]), float(v[1]))
            s(self, "ci95", ci)
        if not isinstance(self.undetermined, list | tuple) or not all(
            isinstance(v, str) for v in self.undetermined
        ):
            raise MecanumError("calibration.undetermined: expected a list of strings")
        s(self, "undetermined", tuple(self.undetermined))
        if self.residual_rms is not None:
            if not isinstance(self.residual_rms, dict) or not all(
                _finite_number(v) and v >= 0 for v in self.residual_rms.values()
            ):
                raise MecanumError(
                    "calibration.residual_rms: expected a table of non-negative numbers"
                )
            s(self, "residual_rms", {str(k): float(v) for k, v in self.residual_rms.items()})
        if not isinstance(self.source, str):
            raise MecanumError("calibration.source: expected a string")
        if self.fit is not None and not (
            isinstance(self.fit, dict)
            and all(isinstance(v, str) or _finite_number(v) for v in self.fit.values())
        ):
            raise MecanumError("calibration.fit: expected a table of numbers and strings")

    def _check_kappa(self) -> None:
        try:
            k = np.asarray(self.kappa, dtype=float)
        except (TypeError, ValueError, OverflowError):
            k = np.full((0,), np.nan)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or np.any(k <= 0.0):
            raise MecanumError(
                f"calibration.kappa: expected 4 positive numbers, got {self.kappa!r}"
            )
        object.__setattr__(self, "kappa", tuple(float(v) for v in k))
        if self.kappa_covariance is not None:
            try:
                p = np.asarray(self.kappa_covariance, dtype=float)
            except (TypeError, ValueError, OverflowError):  # ragged, strings
                p = np.full((0,), np.nan)
            if (
                p.shape != (4, 4)
                or not np.all(np.isfinite(p))
                or not np.allclose(p, p.T, rtol=1e-9, atol=1e-15)
                or np.min(np.linalg.eigvalsh(p)) < -1e-12
            ):
                raise MecanumError(
                    "calibration.kappa_covariance: expected a symmetric positive semi-definite "
                    "4 x 4 matrix"
                )
            object.__setattr__(self, "kappa_covariance", tuple(tuple(map(float, r)) for r in p))

    def to_json(self) -> str:
        data = {
            "format": FORMAT,
            "estimator": self.estimator,
            "kappa": list(self.kappa),
            "kappa_covariance": None
            if self.kappa_covariance is None
            else [list(r) for r in self.kappa_covariance],
        }
        if self.is_fitted:
            data["lateral_efficiency"] = self.lateral_efficiency
            data["lever_scale"] = self.lever_scale
            data["gyro_scale"] = self.gyro_scale
            data["ci95"] = (
                None
                if self.ci95 is None
                else {k: None if v is None else list(v) for k, v in self.ci95.items()}
            )
            data["undetermined"] = list(self.undetermined)
            data["residual_rms"] = self.residual_rms
            data["source"] = self.source
            data["fit"] = self.fit
        return json.dumps(data, indent=2) + "\n"

    @property
    def is_fitted(self) -> bool:
        """Whether this holds a fit's fields (written only then: a learned calibration's file
        stays the four keys it always was)."""
        return any(
            getattr(self, n) is not None
            for n in ("lateral_efficiency", "lever_scale", "gyro_scale", "ci95", "fit")
        ) or bool(self.undetermined or self.source or self.residual_rms)


FIT_KEYS = (
    "lateral_efficiency",
    "lever_scale",
    "gyro_scale",
    "ci95",
    "undetermined",
    "residual_rms",
    "source",
    "fit",
)
"""The optional keys of a fitted calibration (module docstring)."""

MAX_BYTES = 1 << 20
"""The largest calibration file read (a few hundred bytes is what one holds)."""


def _shown(path: object) -> str:
    """A path as a message names it: cut to 80 characters."""
    text = str(path)
    return text if len(text) <= 80 else text[:77] + "..."


def save(calibration: Calibration, path: str | os.PathLike[str]) -> Path:
    """Write ``calibration`` to ``path`` atomically; a :class:`MecanumError` names the path
    it cannot be written to (a directory, a missing directory, no path)."""
    if not isinstance(path, str | os.PathLike) or not os.fspath(path).strip():
        raise MecanumError(f"path: expected a calibration file name, got {path!r:.80}")
    shown = _shown(path)
    try:
        return atomic_write_text(path, calibration.to_json())
    except OSError as exc:
        raise MecanumError(
            f"{shown}: cannot write the calibration ({exc.strerror or type(exc).__name__})"
        ) from None
    except ValueError as exc:  # a NUL in the name
        raise MecanumError(f"{shown}: cannot write the calibration ({exc})") from None


def load(path: str | os.PathLike[str]) -> Calibration:
    """Read a calibration file; a :class:`MecanumError` names the file and the field."""
    if not str(path).strip():
        raise MecanumError(f"expected a calibration file name, got {str(path)!r}")
    shown = _shown(path)
    try:
        p = Path(path)
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):  # a directory, a device, a FIFO (would block)
            raise MecanumError(f"{shown}: not a calibration file (not a regular file)")
        if st.st_size > MAX_BYTES:
            raise MecanumError(
                f"{shown}: not a calibration file ({st.st_size} bytes, at most {MAX_BYTES})"
            )
        data = json.loads(p.read_text(encoding="utf-8"))
    except MecanumError:
        raise
    except RecursionError:  # "[[[[...": nested beyond Python's stack
        raise MecanumError(f"{shown}: not a calibration file (nested too deeply)") from None
    except FileNotFoundError:
        raise MecanumError(f"{shown}: no such calibration file") from None
    except OSError as exc:  # permissions, a bad name: the reason without the path
        reason = exc.strerror or type(exc).__name__
        raise MecanumError(f"{shown}: not a calibration file ({reason})") from None
    except (ValueError, TypeError) as exc:  # not UTF-8, not JSON
        raise MecanumError(f"{shown}: not a calibration file ({str(exc)[:80]})") from None
    p = Path(shown)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise MecanumError(f"{p}: format: expected {FORMAT!r}")
    unknown = set(data) - {"format", "estimator", "kappa", "kappa_covariance"} - set(FIT_KEYS)
    if unknown:
        raise MecanumError(f"{p}: {sorted(unknown)[0]}: unknown key")
    if "kappa" not in data:
        raise MecanumError(f"{p}: kappa: missing key")
    kappa = data["kappa"]
    if not isinstance(kappa, list) or not all(_finite_number(v) for v in kappa):
        raise MecanumError(f"{p}: kappa: expected 4 numbers, got {str(kappa)[:80]}")
    cov = data.get("kappa_covariance")
    if cov is not None and not (
        isinstance(cov, list)
        and all(isinstance(r, list) and all(_finite_number(v) for v in r) for r in cov)
    ):
        raise MecanumError(
            f"{p}: kappa_covariance: expected a 4 x 4 list of numbers or null, got {str(cov)[:80]}"
        )
    est = data.get("estimator", "")
    if not isinstance(est, str):
        raise MecanumError(f"{p}: estimator: expected a string, got {str(est)[:80]}")
    extra = {k: data[k] for k in FIT_KEYS if k in data}
    if extra.get("undetermined") is None:
        extra.pop("undetermined", None)
    if extra.get("source") is None:
        extra.pop("source", None)
    try:
        return Calibration(tuple(kappa), cov, est, **extra)
    except MecanumError as exc:
        raise MecanumError(f"{p}: {str(exc)[:160]}") from None


def _finite_number(v: object) -> bool:
    """A JSON number that is finite as a float (not a boolean; 10**400 is not)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def of_record(record, estimator: str) -> Calibration:
    """What an estimator record (a compiled family's NamedTuple with a ``state`` record) has
    learned: kappa and, where it keeps one, its 4 x 4 covariance."""
    st = record.state[0]
    names = record.state.dtype.names
    if "x" in names:  # the Kalman filter: the factors it hands out (its learned states
        # 3..6, or the nominal ones while its nominal shadow is handed out: a calibration
        # holds what the estimator trusts, as the rectifier's holds the kappa in use) and the
        # filter's covariance of them
        return Calibration(tuple(st["kappa_out"]), st["P"][3:7, 3:7].copy(), estimator)
    cov = st["P"].copy() if "P" in names else None
    return Calibration(tuple(st["kappa"]), cov, estimator)


def apply(record, cal: Calibration) -> None:
    """Start an estimator record from ``cal``: its kappa (and covariance, where the record
    keeps one) replace the record's; the Kalman filter's pose-kappa cross terms start at 0."""
    st = record.state[0]
    names = record.state.dtype.names
    k = np.array(cal.kappa)
    cfg_names = record.cfg.dtype.names if hasattr(record, "cfg") else ()
    if "kappa_min" in cfg_names and "kappa_max" in cfg_names:
        lo, hi = float(record.cfg[0]["kappa_min"]), float(record.cfg[0]["kappa_max"])
        for i, v in enumerate(k):
            if not lo <= v <= hi:
                raise MecanumError(
                    f"calibration.kappa[{i}]: {v:g} is outside the estimator's [kappa_min, "
                    f"kappa_max] = [{lo:g}, {hi:g}]"
                )
    if "x" in names:  # the Kalman filter: its factors and its nominal shadow's
        st["x"][3:7] = k
        st["x0"][3:7] = k
        st["kappa_mean"][:] = k
        st["kappa_out"][:] = k
    else:
        st["kappa"][:] = k
        for name in ("kappa_prev", "learned", "kappa_mean", "nominal"):  # the rectifier: the
            if name in names:  # calibration is the learner's start and the nominal kappa
                st[name][:] = k
    if cal.kappa_covariance is not None and "P" in names:
        p = st["P"]
        if "x" in names:  # the Kalman filter: kappa are states 3..6
            p[3:7, 3:7] = cal.kappa_covariance
            p[:3, 3:7] = 0.0
            p[3:7, :3] = 0.0
            p[7:, 3:7] = 0.0
            p[3:7, 7:] = 0.0
        else:
            p[:, :] = cal.kappa_covariance
