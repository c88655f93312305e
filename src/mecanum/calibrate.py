"""Calibration from one drive: a batch least-squares fit of the odometry model over the whole log.

The model (wheel order FL, FR, RL, RR; body x forward, y left; rim distances d_i = R_w x
wheel angle, as :class:`~mecanum.logs.drive.DriveLog` holds them). Between two odometry
samples k-1, k the body displacement is

    (dx, dy, dth) = diag(1, eta, 1/lambda) . J^+ . diag(kappa) . (d_k - d_{k-1})

with J^+ the pseudo-inverse of :func:`mecanum.kinematics.jacobian` at the nominal lever
L + l (so ``J^+ diag(kappa)`` is the project's one body increment); kappa_i the effective-
radius factor of wheel i (contact travel over rim travel, 1 - s), eta the lateral
efficiency (the true body-frame lateral travel over what the wheels say), lambda the lever
scale (the effective L + l over the nominal one: the wheels' yaw is divided by it). The
world pose is advanced by the SE(2) exponential map of each displacement (exact for a twist
held constant between samples) from the initial pose (x0, y0, theta0) at t_0. The gyro
reads ``gyro_k = b + g . theta_k`` (g the gyro scale, b its offset). A fix captured at t_c
measures the pose there (linearly interpolated between the odometry samples around t_c).

The fit: :func:`scipy.optimize.least_squares` over every fix (x, y and wrapped heading
residuals) and the gyro sampled at about 4 Hz, each channel weighted by its own noise level
(a fix's logged standard deviations as relative weights, each channel's scale estimated
from its residuals by a first pass). A batch fit rather than a smoother: the parameters are
constants of the whole drive, the state between fixes is the deterministic dead reckoning
given them, and the residuals of a correct model are the fixes' noise plus the odometry's
drift; a smoother would add a process-noise model the log does not determine.

Identifiability. The unknowns are expressed in a basis that says what a move excites:
kappa = kbar.(1,1,1,1) + a_lat.(-1,1,1,-1) + a_yaw.(-1,1,-1,1) + a_split.(1,1,-1,-1) (the
mean, the lateral and yaw patterns, J's columns, and the front/rear split, J^+'s null
direction), then eta, lambda, g. Forward travel measures kbar (and, as drift, a_lat and
a_yaw); lateral travel measures eta.kbar (and a_split as a turn); rotation kbar/lambda and,
against the gyro, g/lambda; the fixes' headings separate g. The Fisher information of the
fit (the Schur complement over the initial pose and the gyro offset) is decomposed: each
eigen-direction with a standard deviation above ``max_std`` is not determined by the drive,
and one parameter of it (the first of :data:`FIX_ORDER` that takes part in it) is fixed at
its nominal value (0 for a pattern, 1 for a scale); the fit is redone with the rest. What
was fixed is listed, with what it was confounded with, in :attr:`Fit.undetermined`.

Intervals. ci95 = value +- 1.96 sigma from the covariance of the fit, (J^T W J)^-1 with each
channel's variance estimated from its residuals, inflated for correlated residuals: odometry
drift makes consecutive residuals of a channel alike, which shrinks the information the
plain covariance assumes; each channel's share of the information is counted (1 + rho)/(1 - rho)
times less (its AR(1) variance factor; rho the lag-1 autocorrelation of the channel's
residuals in time order, clipped to [0, 0.9]): the sandwich
(J^T W J)^-1 (sum_c f_c J_c^T W J_c) (J^T W J)^-1 over the channels c (fix x, y, heading,
gyro). ``tests/test_calibrate.py``
checks the stated coverage by Monte Carlo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kinematics
from .errors import MecanumError
from .params import VehicleParams

PARAMETERS = (
    "kappa_1",
    "kappa_2",
    "kappa_3",
    "kappa_4",
    "lateral_efficiency",
    "lever_scale",
    "gyro_scale",
)
"""The calibrated parameters, in the order of :attr:`Fit.values`."""

BASIS = ("kappa_mean", "kappa_lateral", "kappa_yaw", "kappa_split", "eta", "lever", "gyro")
"""The fit's coordinates (see the module docstring)."""

BASIS_LABEL = {
    "kappa_mean": "kappa mean (k1 + k2 + k3 + k4)/4",
    "kappa_lateral": "kappa lateral pattern (-k1 + k2 + k3 - k4)/4",
    "kappa_yaw": "kappa yaw pattern (-k1 + k2 - k3 + k4)/4",
    "kappa_split": "kappa front/rear split (k1 + k2 - k3 - k4)/4",
    "eta": "lateral_efficiency",
    "lever": "lever_scale",
    "gyro": "gyro_scale",
}

NOMINAL = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
"""The value each coordinate is fixed at when the drive does not determine it."""

FIX_ORDER = ("kappa_split", "gyro", "eta", "lever", "kappa_yaw", "kappa_lateral", "kappa_mean")
"""Which coordinate of an undetermined direction is fixed: the first of these in it."""

PATTERNS = np.array(
    [
        [1.0, -1.0, -1.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [1.0, 1.0, -1.0, -1.0],
        [1.0, -1.0, 1.0, -1.0],
    ]
)
"""kappa = PATTERNS @ (kbar, a_lat, a_yaw, a_split): rows FL, FR, RL, RR."""

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal."""

MIN_FIXES = 5
"""Fewest fixes (inside the odometry's time span) a calibration is fitted from."""

GYRO_RATE = 4.0
"""Gyro samples per second of log used as heading residuals (at most)."""


@dataclass(frozen=True)
class Fit:
    """What :func:`fit` found.

    ``values`` (7,): kappa_1..4, lateral_efficiency, lever_scale, gyro_scale (1);
    ``coordinates`` (7,): the same in :data:`BASIS`; ``covariance`` (7, 7) of ``values``
    (nothing along what was fixed; the sandwich), ``plain_covariance`` the same without
    the correlation allowance ((J^T W J)^-1); ``ci95``: the (low, high) of each of
    :data:`PARAMETERS` and of the four kappa coordinates (``kappa_mean`` ...), None where
    the drive did not determine it (a parameter that depends on a fixed coordinate or one
    confounded with it); ``undetermined``: one sentence per coordinate that was fixed;
    ``fixed``: their :data:`BASIS` names; ``pose0`` (x m, y m, theta rad) at the first
    odometry sample; ``residual_rms``: per channel (``fix_xy`` m, ``fix_heading`` rad,
    ``gyro`` rad); ``inflation``: the largest variance ratio of the sandwich over the plain
    covariance;
    ``fixes_used``, ``duration_s``, ``cost_evaluations``.
    """

    values: np.ndarray
    coordinates: np.ndarray
    covariance: np.ndarray
    plain_covariance: np.ndarray
    ci95: dict[str, tuple[float, float] | None]
    undetermined: tuple[str, ...]
    fixed: tuple[str, ...]
    pose0: np.ndarray
    residual_rms: dict[str, float]
    inflation: float
    fixes_used: int
    duration_s: float
    evaluations: int = 0
    notes: tuple[str, ...] = field(default=())

    @property
    def kappa(self) -> np.ndarray:
        return self.values[:4]

    @property
    def kappa_covariance(self) -> np.ndarray:
        return self.covariance[:4, :4]

    def value(self, name: str) -> float:
        return float(self.values[PARAMETERS.index(name)])


def parameters_of(u: np.ndarray) -> np.ndarray:
    """The 7 parameters (kappa_1..4, eta, lambda, g) of the fit's coordinates ``u`` (..., 7)."""
    u = np.asarray(u, dtype=float)
    return np.concatenate([u[..., :4] @ PATTERNS.T, u[..., 4:7]], axis=-1)


def _transform() -> np.ndarray:
    """d parameters / d coordinates (7 x 7): linear."""
    t = np.eye(7)
    t[:4, :4] = PATTERNS
    return t


def se2_path(pose0: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """World poses (..., N + 1, 3) from ``pose0`` (..., 3) and N body displacements
    (..., N, 3): the batch form of :func:`mecanum.geometry.se2_exp` applied in turn (the
    same series below 0.01 rad; heading continuous)."""
    pose0 = np.asarray(pose0, dtype=float)
    dx, dy, dth = disp[..., 0], disp[..., 1], disp[..., 2]
    zero = np.zeros((*dth.shape[:-1], 1))
    th = pose0[..., 2:3] + np.concatenate([zero, np.cumsum(dth, axis=-1)], axis=-1)
    d2 = dth * dth
    small = d2 < 1e-4
    safe = np.where(small, 1.0, dth)
    s = np.where(small, 1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)), np.sin(safe) / safe)
    c = np.where(
        small, dth / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0)), (1.0 - np.cos(safe)) / safe
    )
    ux = s * dx - c * dy
    uy = c * dx + s * dy
    ct, st = np.cos(th[..., :-1]), np.sin(th[..., :-1])
    out = np.empty((*disp.shape[:-2], disp.shape[-2] + 1, 3))
    out[..., 0] = pose0[..., 0:1] + np.concatenate([zero, np.cumsum(ct * ux - st * uy, -1)], -1)
    out[..., 1] = pose0[..., 1:2] + np.concatenate([zero, np.cumsum(st * ux + ct * uy, -1)], -1)
    out[..., 2] = th
    return out


def dead_reckon(
    vehicle: VehicleParams, wheel_positions: np.ndarray, params: np.ndarray, pose0: np.ndarray
) -> np.ndarray:
    """The model's poses (N, 3) at the N odometry samples: ``params`` = kappa_1..4, eta,
    lambda (and optionally g, unused here), ``pose0`` the pose at the first sample."""
    jp = kinematics.jacobian_pinv(vehicle)
    inc = np.diff(np.asarray(wheel_positions, dtype=float), axis=0) * params[:4]
    disp = inc @ jp.T
    disp[:, 1] *= params[4]
    disp[:, 2] /= params[5]
    return se2_path(np.asarray(pose0, dtype=float), disp)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


class _Problem:
    """The residuals of one log (arrays prepared once; ``free`` the coordinates fitted)."""

    def __init__(self, log, vehicle: VehicleParams) -> None:
        t = log.t
        self.t = t
        self.jp = kinematics.jacobian_pinv(vehicle)
        self.inc = np.diff(log.wheel_positions, axis=0)
        inside = (log.fix_capture >= t[0]) & (log.fix_capture <= t[-1])
        self.tc = log.fix_capture[inside]
        self.fix = log.fix_pose[inside]
        std = log.fix_std[inside]
        rel = np.ones((self.tc.size, 3))
        for c in range(3):  # logged standard deviations as relative weights within a channel
            col = std[:, c]
            ok = np.isfinite(col)
            if ok.any():
                rel[ok, c] = col[ok] / np.median(col[ok])
        self.rel = rel
        self.dropped = int((~inside).sum())
        # where each capture falls between odometry samples
        j = np.clip(np.searchsorted(t, self.tc, side="right") - 1, 0, t.size - 2)
        self.j = j
        self.w = ((self.tc - t[j]) / (t[j + 1] - t[j]))[:, None]
        self.has_gyro = log.gyro is not None
        if self.has_gyro:
            step = max(1, round(1.0 / (GYRO_RATE * np.median(np.diff(t)))))
            self.gi = np.arange(0, t.size, step)
            self.gyro = log.gyro[self.gi]
        else:
            self.gi = np.zeros(0, dtype=int)
            self.gyro = np.zeros(0)
        self.free = np.ones(7, dtype=bool)
        if not self.has_gyro:
            self.free[6] = False
        self.fixed_u = NOMINAL.copy()
        # channel scales: fix x/y (m), fix heading (rad), gyro (rad)
        self.sigma = np.array([0.01, 0.01, 0.002])

    # the vector of unknowns: free coordinates of u, then x0, y0, th0, (gyro offset b)
    def n_nuisance(self) -> int:
        return 4 if self.has_gyro else 3

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coordinates (..., 7), initial poses (..., 3), gyro offsets (...) of ``z`` (..., n)."""
        u = np.broadcast_to(self.fixed_u, (*z.shape[:-1], 7)).copy()
        nf = int(self.free.sum())
        u[..., self.free] = z[..., :nf]
        pose0 = z[..., nf : nf + 3]
        b = z[..., nf + 3] if self.has_gyro else np.zeros(z.shape[:-1])
        return u, pose0, b

    def poses(self, u: np.ndarray, pose0: np.ndarray) -> np.ndarray:
        p = parameters_of(u)
        disp = (self.inc * p[..., None, :4]) @ self.jp.T
        disp[..., 1] *= p[..., 4:5]
        disp[..., 2] /= p[..., 5:6]
        return se2_path(pose0, disp)

    def raw(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unweighted residuals: fixes (..., F, 3) model - fix, gyro (..., G) model - reading."""
        u, pose0, b = self.unpack(z)
        path = self.poses(u, pose0)
        at = path[..., self.j, :] * (1.0 - self.w) + path[..., self.j + 1, :] * self.w
        rf = at - self.fix
        rf[..., 2] = _wrap(rf[..., 2])
        if self.has_gyro:
            rg = b[..., None] + u[..., 6:7] * path[..., self.gi, 2] - self.gyro
        else:
            rg = np.zeros((*z.shape[:-1], 0))
        return rf, rg

    def residuals(self, z: np.ndarray) -> np.ndarray:
        rf, rg = self.raw(z)
        s = self.sigma
        wf = rf / (self.rel * np.array([s[0], s[0], s[1]]))
        return np.concatenate([wf.reshape((*z.shape[:-1], -1)), rg / s[2]], axis=-1)

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """Forward differences, every column in one batched evaluation (the model is smooth)."""
        n = z.size
        h = 1e-7 * np.maximum(1.0, np.abs(z))
        zz = np.repeat(z[None, :], n + 1, axis=0)
        zz[1 + np.arange(n), np.arange(n)] += h
        r = self.residuals(zz)
        return ((r[1:] - r[0]) / h[:, None]).T


def _initial_pose(prob: _Problem) -> np.ndarray:
    """The rigid motion that best puts the nominal dead reckoning (from the origin) on the
    fixes: heading from the circular mean, position from the mean offset."""
    path = prob.poses(NOMINAL, np.zeros(3))
    at = path[prob.j] * (1.0 - prob.w) + path[prob.j + 1] * prob.w
    dth = _wrap(prob.fix[:, 2] - at[:, 2])
    th0 = float(np.arctan2(np.sin(dth).mean(), np.cos(dth).mean()))
    c, s = np.cos(th0), np.sin(th0)
    rx = c * at[:, 0] - s * at[:, 1]
    ry = s * at[:, 0] + c * at[:, 1]
    return np.array([np.mean(prob.fix[:, 0] - rx), np.mean(prob.fix[:, 1] - ry), th0])


def _solve(prob: _Problem, z0: np.ndarray) -> tuple[np.ndarray, int]:
    from scipy.optimize import least_squares

    sol = least_squares(prob.residuals, z0, jac=prob.jacobian, method="lm", xtol=1e-12, ftol=1e-12)
    return sol.x, int(sol.nfev)


def _marginal_information(prob: _Problem, jac: np.ndarray) -> np.ndarray:
    """Information of the free coordinates with the nuisance (pose0, gyro offset) eliminated."""
    f = jac.T @ jac
    nf = int(prob.free.sum())
    a, b, c = f[:nf, :nf], f[:nf, nf:], f[nf:, nf:]
    return a - b @ np.linalg.pinv(c) @ b.T


PLAUSIBLE = 0.1
"""How far a fixed coordinate may plausibly be from its nominal value (kappa patterns,
scales: dimensionless), to test what depends on it."""


def _dependents(prob: _Problem, z: np.ndarray, sigma_u: np.ndarray) -> dict[str, list[str]]:
    """For each fixed coordinate, the free ones whose estimate a change of it by
    :data:`PLAUSIBLE` moves by more than their sigma (from the information with every
    coordinate free: d free / d fixed = -F_ff^-1 F_fx)."""
    fixed = [i for i in range(7) if not prob.free[i] and (i != 6 or prob.has_gyro)]
    if not fixed:
        return {}
    free0 = prob.free.copy()
    u, _pose0, _b = prob.unpack(z)
    prob.free = np.ones(7, dtype=bool)
    prob.free[6] = prob.has_gyro
    try:
        zz = np.concatenate([u[prob.free], z[int(free0.sum()) :]])
        jac = prob.jacobian(zz)
        cols = np.flatnonzero(prob.free)
    finally:
        prob.free = free0
    f = jac.T @ jac
    pos = {c: k for k, c in enumerate(cols)}
    fx = [pos[i] for i in fixed]
    ff = [k for k in range(f.shape[0]) if k not in fx]
    g = -np.linalg.pinv(f[np.ix_(ff, ff)]) @ f[np.ix_(ff, fx)]
    free_idx = [c for c in cols if free0[c]]
    out: dict[str, list[str]] = {}
    for jj, j in enumerate(fixed):
        dep = [BASIS[c] for r, c in enumerate(free_idx) if abs(g[r, jj]) * PLAUSIBLE > sigma_u[c]]
        if dep:
            out[BASIS[j]] = dep
    return out


def _ar1_factors(prob: _Problem, z: np.ndarray) -> np.ndarray:
    """Each channel's AR(1) variance factor (1 + rho)/(1 - rho): fix x, y, heading, gyro."""
    rf, rg = prob.raw(z)
    order = np.argsort(prob.tc, kind="stable")
    chans = [rf[order, 0], rf[order, 1], rf[order, 2], rg]
    out = np.ones(4)
    for c, r in enumerate(chans):
        if r.size < 8:
            continue
        r = r - r.mean()
        den = float(r @ r)
        if den <= 0.0:
            continue
        rho = float(np.clip((r[1:] @ r[:-1]) / den, 0.0, 0.9))
        out[c] = (1.0 + rho) / (1.0 - rho)
    return out


def _sandwich(prob: _Problem, jac: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """(J^T J)^-1 (sum_c f_c J_c^T J_c) (J^T J)^-1: each channel's share of the information
    counted f_c times less (its residuals' correlation), the channels independent."""
    nf = prob.tc.size
    rows = np.concatenate([np.tile(np.arange(3), nf), np.full(jac.shape[0] - 3 * nf, 3)])
    a_inv = np.linalg.pinv(jac.T @ jac)
    meat = np.zeros_like(a_inv)
    for c in range(4):
        jc = jac[rows == c]
        meat += factors[c] * (jc.T @ jc)
    return a_inv @ meat @ a_inv


def _interval(value: float, var: float) -> tuple[float, float]:
    h = Z95 * float(np.sqrt(max(var, 0.0)))
    return (float(value - h), float(value + h))


def _rms(prob: _Problem, z: np.ndarray) -> tuple[float, float, float]:
    rf, rg = prob.raw(z)
    xy = float(np.sqrt(np.mean(rf[:, :2] ** 2)))
    hd = float(np.sqrt(np.mean(rf[:, 2] ** 2)))
    gy = float(np.sqrt(np.mean(rg**2))) if rg.size else float("nan")
    return xy, hd, gy


def _reweight(prob: _Problem, z: np.ndarray, n_free: int) -> None:
    """Each channel's noise level from its weighted residuals (degrees of freedom shared)."""
    rf, rg = prob.raw(z)
    nf = rf.shape[0]
    n = 3 * nf + rg.size
    dof = max(1.0, (n - n_free) / n)
    xy = np.sqrt(np.mean((rf[:, :2] / prob.rel[:, :2]) ** 2) / dof)
    hd = np.sqrt(np.mean((rf[:, 2] / prob.rel[:, 2]) ** 2) / dof)
    gy = np.sqrt(np.mean(rg**2) / dof) if rg.size else prob.sigma[2]
    prob.sigma = np.maximum([xy, hd, gy], [1e-6, 1e-7, 1e-7])


def fit(
    log, vehicle: VehicleParams | None = None, *, max_std: float = 0.05, min_fixes: int = MIN_FIXES
) -> Fit:
    """Fit the model of the module docstring to ``log`` (a :class:`~mecanum.logs.DriveLog`).

    ``vehicle``: the nominal geometry (its lever L + l; the default vehicle's when None and
    the log has none). ``max_std``: a coordinate whose standard deviation along an
    eigen-direction of the information would exceed this is not determined (fixed). A log
    with fewer than ``min_fixes`` fixes inside its odometry, or whose odometry never moves, is
    refused with a :class:`MecanumError`.
    """
    from .logs.drive import DriveLog

    if not isinstance(log, DriveLog):
        raise MecanumError(f"log: expected a DriveLog, got {type(log).__name__}")
    if vehicle is None:
        vehicle = log.vehicle if log.vehicle is not None else VehicleParams()
    if not isinstance(vehicle, VehicleParams):
        raise MecanumError(f"vehicle: expected a VehicleParams, got {type(vehicle).__name__}")
    if not (isinstance(max_std, int | float) and 0.0 < max_std < np.inf):
        raise MecanumError(f"max_std: expected a positive number, got {max_std!r:.40}")
    prob = _Problem(log, vehicle)
    where = f"{log.source}: " if log.source else ""
    nfix = prob.tc.size
    if nfix < min_fixes:
        got = "no fixes" if log.fix_capture.size == 0 else f"{nfix} fixes"
        inside = "" if log.fix_capture.size == nfix else " captured inside the odometry's time"
        raise MecanumError(
            f"{where}cannot calibrate: {got}{inside} (at least {min_fixes} needed: the fit "
            "compares the dead reckoning with fixes)"
        )
    travel = np.abs(prob.inc).sum(axis=0)
    if travel.max() < 1e-3:
        raise MecanumError(f"{where}cannot calibrate: the wheels never turned (under 1 mm)")
    notes = []
    if prob.dropped:
        notes.append(
            f"{prob.dropped} fixes captured outside the odometry's time span were left out"
        )

    try:
        with np.errstate(all="ignore"):
            out = _fit(prob, log, max_std, notes)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise MecanumError(f"{where}cannot calibrate: the fit failed ({str(exc)[:80]})") from None
    if not (np.isfinite(out.values).all() and np.isfinite(out.covariance).all()):
        raise MecanumError(f"{where}cannot calibrate: the fit did not converge (non-finite)")
    for i, name in enumerate(PARAMETERS):
        if not out.values[i] > 0.0:
            raise MecanumError(
                f"{where}cannot calibrate: the fitted {name} is {out.values[i]:.3g}, not "
                "positive (the log's odometry, gyro and fixes disagree)"
            )
    return out


def _fit(prob: _Problem, log, max_std: float, notes: list[str]) -> Fit:
    """:func:`fit` once the log is checked."""
    from scipy.optimize import least_squares

    pose0 = _initial_pose(prob)
    tail = np.concatenate([pose0, [float(log.gyro[0]) - pose0[2]]]) if prob.has_gyro else pose0
    evals = 0
    # pass 1: everything free under a weak prior (keeps an undetermined direction finite),
    # to find the channels' noise levels and a point to judge the information at
    z = np.concatenate([NOMINAL[prob.free], tail])
    prior = 0.3
    base = prob.residuals

    def with_prior(zz: np.ndarray) -> np.ndarray:
        nfr = int(prob.free.sum())
        return np.concatenate([base(zz), (zz[:nfr] - NOMINAL[prob.free]) / prior])

    def with_prior_jac(zz: np.ndarray) -> np.ndarray:
        nfr = int(prob.free.sum())
        extra = np.zeros((nfr, zz.size))
        extra[np.arange(nfr), np.arange(nfr)] = 1.0 / prior
        return np.vstack([prob.jacobian(zz), extra])

    for _ in range(1):
        sol = least_squares(with_prior, z, jac=with_prior_jac, method="lm", xtol=1e-10, ftol=1e-10)
        z, evals = sol.x, evals + int(sol.nfev)
        _reweight(prob, z, int(prob.free.sum()) + prob.n_nuisance())

    undetermined: list[str] = []
    fixed: list[str] = []
    confounded: set[str] = set()
    for _ in range(7):  # fix what the drive does not determine, one coordinate at a time
        info = _marginal_information(prob, prob.jacobian(z))
        vals, vecs = np.linalg.eigh(info)
        idx = np.flatnonzero(prob.free)
        k = int(np.argmin(vals))
        std = 1.0 / np.sqrt(max(vals[k], 1e-300))
        if std <= max_std:
            break
        v = vecs[:, k]
        names = [BASIS[i] for i in idx]
        part = [n for n, c in zip(names, v, strict=True) if abs(c) >= 0.3]
        pick = next(n for n in FIX_ORDER if n in part)
        others = [BASIS_LABEL[n] for n in part if n != pick]
        with_ = f", confounded with {' and '.join(others)}" if others else ""
        nominal = NOMINAL[BASIS.index(pick)]
        spread = f"1-sigma {std:.2g}" if std < 1e3 else "not excited"
        undetermined.append(
            f"{BASIS_LABEL[pick]}: not determined by this drive ({spread}{with_}); "
            f"fixed at {nominal:g}"
        )
        fixed.append(pick)
        keep = [i for i in range(len(idx)) if names[i] != pick]
        nf = len(idx)
        z = np.concatenate([z[:nf][keep], z[nf:]])
        prob.free[BASIS.index(pick)] = False
        prob.fixed_u[BASIS.index(pick)] = nominal
        confounded.update(n for n in part if n != pick)

    # pass 2: the determined coordinates, no prior; noise levels re-estimated once
    for _ in range(1):
        z, n = _solve(prob, z)
        evals += n
        _reweight(prob, z, int(prob.free.sum()) + prob.n_nuisance())
    z, n = _solve(prob, z)
    evals += n

    jac = prob.jacobian(z)
    factors = _ar1_factors(prob, z)
    cov_z = _sandwich(prob, jac, factors)
    plain = np.linalg.pinv(jac.T @ jac)
    nf = int(prob.free.sum())
    cov_u = np.zeros((7, 7))
    idx = np.flatnonzero(prob.free)
    cov_u[np.ix_(idx, idx)] = cov_z[:nf, :nf]
    with np.errstate(divide="ignore", invalid="ignore"):  # the largest variance ratio
        ratio = np.diag(cov_z)[:nf] / np.diag(plain)[:nf]
    ratio = ratio[np.isfinite(ratio)]
    inflation = float(ratio.max()) if ratio.size else 1.0
    u, pose0, _ = prob.unpack(z)
    t7 = _transform()
    values = parameters_of(u)
    cov = t7 @ cov_u @ t7.T
    cov = 0.5 * (cov + cov.T)
    plain_u = np.zeros((7, 7))
    plain_u[np.ix_(idx, idx)] = plain[:nf, :nf]
    # a free coordinate that a plausible change of a fixed one (PLAUSIBLE) would move by
    # more than its own sigma holds only with that fixed value: not determined either
    sigma_u = np.sqrt(np.maximum(np.diag(cov_u), 0.0))
    for j, dep in _dependents(prob, z, sigma_u).items():
        names = " and ".join(BASIS_LABEL[n] for n in dep)
        k = next(i for i, line in enumerate(undetermined) if line.startswith(BASIS_LABEL[j]))
        undetermined[k] += f"; {names} only determined with it"
        confounded.update(dep)
    if not prob.has_gyro:
        fixed.append("gyro")
    unknown = set(fixed) | confounded
    ci: dict[str, tuple[float, float] | None] = {}
    for i, name in enumerate(PARAMETERS):
        needs = BASIS[:4] if i < 4 else (BASIS[i],)
        ci[name] = None if unknown & set(needs) else _interval(values[i], cov[i, i])
    for i, name in enumerate(BASIS[:4]):
        ci[name] = None if name in unknown else _interval(u[i], cov_u[i, i])
    xy, hd, gy = _rms(prob, z)
    rms = {"fix_xy": xy, "fix_heading": hd}
    if prob.has_gyro:
        rms["gyro"] = gy
    if not prob.has_gyro:
        undetermined.append("gyro_scale: no gyro in the log; not fitted")
    return Fit(
        values=values,
        coordinates=u,
        covariance=cov,
        plain_covariance=t7 @ plain_u @ t7.T,
        ci95=ci,
        undetermined=tuple(undetermined),
        fixed=tuple(fixed),
        pose0=pose0,
        residual_rms=rms,
        inflation=float(inflation),
        fixes_used=int(prob.tc.size),
        duration_s=log.duration,
        evaluations=evals,
        notes=tuple(notes),
    )


METHOD = (
    "least squares over every fix and the gyro (scipy.optimize.least_squares); covariance "
    "(J^T W J)^-1 with per-channel variances from the residuals, each channel's information "
    "counted (1 + rho)/(1 - rho) times less (AR(1) sandwich)"
)
"""How a fit's intervals were made (written into the calibration file's ``fit``)."""


def to_calibration(result: Fit, source: str = "", prior_std: float | None = None):
    """The :class:`~mecanum.calibration.Calibration` of a fit: kappa, its covariance (the
    fit's, plus ``prior_std``² (default: the Kalman filter's ``kappa_initial_std``) along
    each kappa combination the drive did not determine, so a warm-started filter learns
    it), the scales, ci95, what was undetermined, the residual RMS and the source."""
    from .calibration import Calibration
    from .params import KalmanParams

    sigma0 = KalmanParams().kappa_initial_std if prior_std is None else float(prior_std)
    cov = result.kappa_covariance.copy()
    unknown = {n for n in BASIS[:4] if result.ci95[n] is None}
    for i, name in enumerate(BASIS[:4]):
        if name in unknown:
            n = PATTERNS[:, i] / 2.0
            cov += sigma0**2 * np.outer(n, n)
    cov = 0.5 * (cov + cov.T)
    scales = {}
    for name in ("lateral_efficiency", "lever_scale", "gyro_scale"):
        scales[name] = None if result.ci95[name] is None else result.value(name)
    return Calibration(
        kappa=tuple(float(v) for v in result.kappa),
        kappa_covariance=cov,
        estimator="calibrate",
        ci95=dict(result.ci95),
        undetermined=result.undetermined,
        residual_rms=dict(result.residual_rms),
        source=source,
        fit={
            "method": METHOD,
            "fixes": result.fixes_used,
            "duration_s": result.duration_s,
            "inflation": result.inflation,
            "pose0_x": float(result.pose0[0]),
            "pose0_y": float(result.pose0[1]),
            "pose0_theta": float(result.pose0[2]),
        },
        **scales,
    )


def table(result: Fit) -> str:
    """A plain-text table of every parameter and kappa combination: value, ci95, and what
    the drive did not determine."""
    rows = [f"{'parameter':<20} {'value':>9}  ci95"]
    u = dict(zip(BASIS[:4], result.coordinates[:4], strict=True))
    for name in PARAMETERS + BASIS[:4]:
        v = result.value(name) if name in PARAMETERS else float(u[name])
        ci = result.ci95[name]
        shown = "not determined" if ci is None else f"[{ci[0]:.4f}, {ci[1]:.4f}]"
        rows.append(f"{name:<20} {v:>9.4f}  {shown}")
    rms = ", ".join(f"{k} {v:.3g}" for k, v in result.residual_rms.items())
    rows.append(
        f"fit: {result.fixes_used} fixes over {result.duration_s:.1f} s; residual RMS {rms}; "
        f"variances up to x{result.inflation:.2f} for correlated residuals"
    )
    rows += [f"undetermined: {line}" for line in result.undetermined]
    rows += [f"note: {line}" for line in result.notes]
    return "\n".join(rows)
