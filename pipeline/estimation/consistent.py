"""Physically consistent standard parameters that reproduce an identified set of base parameters.

The base parameters β = C·π determine only r combinations of the p standard parameters π. A
simulator, a controller or Pinocchio needs all of π, and each body's must be physically
possible. This module finds π with

1. C_e·π as close to the estimate β̂ as its covariance Σ allows (the Mahalanobis distance
   ‖Σ^{-1/2}(C_e π − β̂)‖; zero when β̂ itself is consistent),
2. every body's 4×4 pseudo-inertia J = [[Σ_o, h], [hᵀ, m]] (Σ_o = ½tr(I)·1 − I, h = m·c, both
   about the body frame origin) positive definite: m > 0 and the inertia about the COM
   satisfying the strict triangle inequalities (Wensing, Kim & Slotine, "Linear matrix
   inequalities for physically consistent inertial parameter identification", RA-L 2018),
3. rotor inertia, viscous and Coulomb friction ≥ 0 (offsets are free),
4. otherwise as close as possible to the robot file's own values (the prior), which decide
   every direction the data do not.

Positive definiteness is built into the parametrization instead of being a constraint: the
log-Cholesky factor of Rucker & Wensing ("Smooth parameterization of rigid-body inertia",
RA-L 2022), J = U Uᵀ with

    U = e^α [[e^{d₁}, s₁₂, s₁₃, t₁], [0, e^{d₂}, s₂₃, t₂], [0, 0, e^{d₃}, t₃], [0, 0, 0, 1]],

maps every θ = (α, d₁, d₂, d₃, s₁₂, s₂₃, s₁₃, t₁, t₂, t₃) ∈ ℝ¹⁰ to a positive-definite J (and
back, one to one). The problem is then an unconstrained (for the drives, bound-constrained)
nonlinear least-squares problem, solved by `scipy.optimize.least_squares` with the exact
Jacobian (dogbox trust regions, for the bounds on the drives); no semidefinite-programming
library is needed. The prior enters as a small penalty λ‖(π − π₀)/s‖² (s: unit scales per
parameter), so the data term decides everything it can and the prior only breaks the ties, plus
a small penalty on each body's log det J − log det J₀ (linear in θ), which keeps bodies off the
boundary of the consistent set (degenerate, flat bodies) when the data leave room elsewhere. The
iteration starts from the solution without the physical constraints (linear least squares),
projected onto the consistent set; when that solution is already consistent it is the answer.

Which parameters the data determine is read from the resolution matrix of the linearized
problem with a prior of one scale unit (100 % of the robot file's magnitude): R = (H_d + 1)⁻¹H_d,
H_d = (Σ^{-1/2} C_e S)ᵀ(Σ^{-1/2} C_e S); R_kk ≈ 1 when the data pin parameter k down far better
than the prior, ≈ 0 when only the prior decides it (Tarantola, "Inverse Problem Theory", §3.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from dynid.pipeline.common.blas import blas_single_threaded
from dynid.pipeline.dynamics.regressor import RegressorOptions, column_names, parameter_vector
from dynid.pipeline.errors import ConsistencyError
from dynid.pipeline.estimation.base_params import BaseParameters
from dynid.pipeline.model.robot import DRIVE_NAMES, INERTIAL_NAMES, Drive, RobotModel, inertia_matrix

NONNEGATIVE_DRIVES: tuple[str, ...] = ("Ia", "Fv", "Fc")
"""Drive parameters that are ≥ 0 in a physical drive (the offset Fo has either sign)."""

MAX_MISFIT_SIGMA = 5.0
"""Default gate: no consistent solution when the closest one is more than this many σ away
(RMS of the whitened misfit over the base parameters, or any single one beyond 2× this)."""

PRIOR_WEIGHT = 1e-4
"""The prior's weight λ per unit-scaled parameter, relative to one σ² of the data: small, so the
data decide every direction they determine (the bias is ~λ·σ/s there) and the prior the rest."""

BARRIER = 0.1
"""Weight of each body's log-det penalty relative to the prior's (see `consistent_parameters`)."""

SIGMA_FLOOR = 1e-8
"""Smallest σ of a base parameter, relative to the largest |β̂| (noise-free estimates)."""

DATA_THRESHOLD = 0.9
PRIOR_THRESHOLD = 0.1


@dataclass(frozen=True)
class LinkSource:
    """Where one body's parameters come from.

    joint : joint name; source : "data", "prior" or "data+prior";
    resolution : per standard parameter (m, mx, …, Izz) the data's share in [0, 1];
    from_data : names with share ≥ `DATA_THRESHOLD`; from_prior : names with share ≤ `PRIOR_THRESHOLD`.
    """

    joint: str
    source: str
    resolution: tuple[float, ...]
    from_data: tuple[str, ...]
    from_prior: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        return {
            "joint": self.joint,
            "source": self.source,
            "resolution": dict(zip(INERTIAL_NAMES, self.resolution, strict=True)),
            "from_data": list(self.from_data),
            "from_prior": list(self.from_prior),
        }


@dataclass(frozen=True)
class ConsistentParameters:
    """Physically consistent standard parameters and how well they reproduce the estimate.

    Attributes
    ----------
    column_names : tuple of str, length p
    standard : ndarray, shape (p,)
        π in regressor column order (inertials about each body frame origin, then drives).
    inertials : ndarray, shape (n, 10)
        Per body (m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz), kg, kg·m, kg·m².
    drives : ndarray, shape (n, 4)
        Per joint (Ia, Fv, Fc, Fo); columns the model did not estimate keep the prior's value.
    base_names : tuple of str, length r'
        The estimated base parameters.
    base_estimate, base_consistent : ndarray, shape (r',)
        β̂ and C_e·π.
    z : ndarray, shape (r',)
        (C_e·π − β̂)/σ per base parameter.
    misfit_rms_sigma : float
        RMS of the whitened misfit Σ^{-1/2}(C_e π − β̂) (0 when β̂ is consistent).
    min_eigenvalue : ndarray, shape (n,)
        Smallest eigenvalue of each body's pseudo-inertia (kg·m²; > 0).
    links : tuple of LinkSource
    """

    column_names: tuple[str, ...]
    standard: np.ndarray
    inertials: np.ndarray
    drives: np.ndarray
    base_names: tuple[str, ...]
    base_estimate: np.ndarray
    base_consistent: np.ndarray
    z: np.ndarray
    misfit_rms_sigma: float
    min_eigenvalue: np.ndarray
    links: tuple[LinkSource, ...]


# --------------------------------------------------------------------------- log-Cholesky map


def pseudo_inertia(pi: np.ndarray) -> np.ndarray:
    """The 4×4 pseudo-inertia J (..., 4, 4) of standard parameters (..., 10) about the frame origin."""
    pi = np.asarray(pi, dtype=float)
    inertia = np.stack([inertia_matrix(p) for p in pi.reshape(-1, 10)]).reshape(*pi.shape[:-1], 3, 3)
    trace = np.trace(inertia, axis1=-2, axis2=-1)
    sigma = 0.5 * trace[..., None, None] * np.eye(3) - inertia
    j = np.zeros((*pi.shape[:-1], 4, 4))
    j[..., :3, :3] = sigma
    j[..., :3, 3] = pi[..., 1:4]
    j[..., 3, :3] = pi[..., 1:4]
    j[..., 3, 3] = pi[..., 0]
    return j


def _pi_from_j(j: np.ndarray) -> np.ndarray:
    """Standard parameters (..., 10) from pseudo-inertias (..., 4, 4): I = tr(Σ_o)·1 − Σ_o (linear)."""
    sigma = j[..., :3, :3]
    tr = np.trace(sigma, axis1=-2, axis2=-1)
    inertia = tr[..., None, None] * np.eye(3) - sigma
    return np.stack(
        [
            j[..., 3, 3],
            j[..., 0, 3],
            j[..., 1, 3],
            j[..., 2, 3],
            inertia[..., 0, 0],
            inertia[..., 0, 1],
            inertia[..., 0, 2],
            inertia[..., 1, 1],
            inertia[..., 1, 2],
            inertia[..., 2, 2],
        ],
        axis=-1,
    )


# Positions in U of (s₁₂, s₂₃, s₁₃, t₁, t₂, t₃), Rucker & Wensing's ordering.
_OFF = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))


def _factor(theta: np.ndarray) -> np.ndarray:
    """U (b, 4, 4) of log-Cholesky coordinates θ (b, 10)."""
    b = theta.shape[0]
    u = np.zeros((b, 4, 4))
    for k in range(3):
        u[:, k, k] = np.exp(theta[:, 1 + k])
    u[:, 3, 3] = 1.0
    for k, (r, c) in enumerate(_OFF):
        u[:, r, c] = theta[:, 4 + k]
    return np.exp(theta[:, 0])[:, None, None] * u


def theta_to_pi(theta: np.ndarray) -> np.ndarray:
    """Standard parameters (b, 10) of log-Cholesky coordinates (b, 10); always physically consistent."""
    u = _factor(np.asarray(theta, dtype=float).reshape(-1, 10))
    return _pi_from_j(u @ np.swapaxes(u, 1, 2))


def pi_to_theta(pi: np.ndarray) -> np.ndarray:
    """Log-Cholesky coordinates (b, 10) of standard parameters (b, 10) with positive-definite J.

    J = U Uᵀ with U upper triangular is the Cholesky factorization of J with rows and columns
    reversed (P J P = L Lᵀ, U = P L P).
    """
    j = pseudo_inertia(np.asarray(pi, dtype=float).reshape(-1, 10))
    flip = j[:, ::-1, ::-1]
    lower = np.linalg.cholesky(flip)
    u = lower[:, ::-1, ::-1]
    scale = u[:, 3, 3]
    theta = np.empty((u.shape[0], 10))
    theta[:, 0] = np.log(scale)
    for k in range(3):
        theta[:, 1 + k] = np.log(u[:, k, k] / scale)
    for k, (r, c) in enumerate(_OFF):
        theta[:, 4 + k] = u[:, r, c] / scale
    return theta


def theta_jacobian(theta: np.ndarray) -> np.ndarray:
    """∂π/∂θ, shape (b, 10, 10), of `theta_to_pi` (exact: J is quadratic in U, U smooth in θ)."""
    theta = np.asarray(theta, dtype=float).reshape(-1, 10)
    b = theta.shape[0]
    u = _factor(theta)
    ea = np.exp(theta[:, 0])
    du = np.zeros((b, 10, 4, 4))
    du[:, 0] = u
    for k in range(3):
        du[:, 1 + k, k, k] = ea * np.exp(theta[:, 1 + k])
    for k, (r, c) in enumerate(_OFF):
        du[:, 4 + k, r, c] = ea
    dj = du @ np.swapaxes(u, 1, 2)[:, None] + u[:, None] @ np.swapaxes(du, 2, 3)
    return np.swapaxes(_pi_from_j(dj), 1, 2)


def _projected_prior(pi: np.ndarray) -> np.ndarray:
    """Bodies made strictly consistent: pseudo-inertia eigenvalues floored at 1e-6 of the largest."""
    out = np.array(pi, dtype=float).reshape(-1, 10)
    for b in range(out.shape[0]):
        j = pseudo_inertia(out[b])
        w, v = np.linalg.eigh(j)
        floor = 1e-6 * max(float(w.max()), 1e-12)
        if w.min() < floor:
            j = (v * np.maximum(w, floor)) @ v.T
            out[b] = _pi_from_j(j)
    return out


# --------------------------------------------------------------------------- the problem


def _whitener(cov: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W, σ) with Wᵀ W = Σ⁻¹ (eigenvalues floored so a noise-free estimate stays finite)."""
    cov = 0.5 * (np.asarray(cov, dtype=float) + np.asarray(cov, dtype=float).T)
    w, v = np.linalg.eigh(cov)
    # A noise-free fit has Σ ≈ 0: a floor of (SIGMA_FLOOR·max|β|)² keeps the problem well scaled
    # without letting any base parameter be missed by more than about that fraction.
    ref = max(float(np.abs(values).max()) if values.size else 1.0, 1e-300)
    floor = max(float(w.max()) * 1e-14, (SIGMA_FLOOR * ref) ** 2)
    w = np.maximum(w, floor)
    whiten = (v / np.sqrt(w)).T
    sigma = np.sqrt(np.maximum(np.diag(cov), floor))
    return whiten, sigma


def _scales(prior: RobotModel, drive_cols: tuple[str, ...], pi0: np.ndarray) -> np.ndarray:
    """Unit scales s per standard parameter: a body's mass, mass·length, mass·length² (SI)."""
    inert = np.asarray(prior.inertials, dtype=float)
    masses = inert[:, 0]
    m_ref = np.maximum(masses, 0.1 * max(float(masses.mean()), 1e-3))
    com = inert[:, 1:4] / np.where(masses > 0, masses, 1.0)[:, None]
    gyr = np.array(
        [np.sqrt(max(np.trace(inertia_matrix(p)), 0.0) / max(p[0], 1e-12)) for p in inert]
    )  # radius of gyration about the origin
    length = np.maximum(np.maximum(np.linalg.norm(com, axis=1), gyr), 0.05)
    per_link = np.stack(
        [m_ref, *(m_ref * length,) * 3, *(m_ref * length**2,) * 6],
        axis=1,
    )
    n_drive = len(drive_cols)
    drive_prior = np.abs(pi0[10 * prior.n_dof :]).reshape(prior.n_dof, n_drive) if n_drive else None
    drives = np.zeros((prior.n_dof, n_drive))
    for k, name in enumerate(drive_cols):
        # Drive values of a robot file are often 0 (unknown): fall back to a generic magnitude.
        typical = {"Ia": 0.01, "Fv": 0.1, "Fc": 0.1, "Fo": 0.1}[name]
        assert drive_prior is not None
        drives[:, k] = np.maximum(drive_prior[:, k], typical)
    return np.concatenate([per_link.ravel(), drives.ravel()])


def _resolution(ce: np.ndarray, whiten: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """diag((H + 1)⁻¹H) with H the data's information on the unit-scaled parameters."""
    a = whiten @ ce * scale[None, :]
    h = a.T @ a
    p = h.shape[0]
    m = h + np.eye(p)
    return np.clip(np.diag(np.linalg.solve(m, h)), 0.0, 1.0)


def _checked_column_names(
    prior: RobotModel, base: BaseParameters, options: RegressorOptions
) -> tuple[str, ...]:
    """The regressor's column names, after checking the robot is an open chain matching `base`."""
    if getattr(prior, "closure", None) is not None:
        raise ConsistencyError(
            f"{prior.name} is a closed chain: physically consistent parameters are for open chains "
            "(one body per joint) only",
            hint="Use the model's base parameters (dynid predict, --model in torques/linearize)",
        )
    names = column_names(prior, options)
    if names != tuple(base.column_names):
        raise ConsistencyError("the model's regressor columns do not match the robot file")
    return names


class _Problem:
    """The nonlinear least-squares problem in x = (θ of every body, drives) (module docstring)."""

    def __init__(
        self,
        n: int,
        nd: int,
        whiten: np.ndarray,
        ce: np.ndarray,
        beta: np.ndarray,
        pi0: np.ndarray,
        scale: np.ndarray,
    ) -> None:
        self.n, self.nd = n, nd
        self.whiten, self.beta, self.pi0, self.scale = whiten, beta, pi0, scale
        self.wc = whiten @ ce
        self.root = np.sqrt(PRIOR_WEIGHT)
        # The Euclidean prior alone would let tight data push a body onto the boundary of the
        # consistent set (a degenerate, flat or massless body) whenever the prior-closest point that
        # reproduces them lies there. A small penalty on each body's log det J, linear in θ
        # (log det J = 8α + 2(d₁ + d₂ + d₃)), grows without bound towards that boundary and steers
        # to another point of the same data fit.
        self.logdet0 = np.log(np.linalg.det(pseudo_inertia(_projected_prior(pi0[: 10 * n]))))
        self.logdet_row = np.array([8.0, 2.0, 2.0, 2.0, 0, 0, 0, 0, 0, 0])

    def linear_start(self, drive_cols: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(x₀, lower bounds on x): the unconstrained solution projected onto the consistent set."""
        n, wc, scale, root = self.n, self.wc, self.scale, self.root
        # Start from the same objective without the physical constraints, a linear least-squares
        # problem in u = (π − π₀)/s; when its solution is consistent it is already the answer.
        design = np.vstack([wc * scale[None, :], root * np.eye(scale.size)])
        rhs = np.concatenate([self.whiten @ self.beta - wc @ self.pi0, np.zeros(scale.size)])
        pi_lin = self.pi0 + scale * np.linalg.lstsq(design, rhs, rcond=None)[0]
        links0 = _projected_prior(pi_lin[: 10 * n])
        theta0 = pi_to_theta(links0).ravel()
        lower_drive = np.array([0.0 if d in NONNEGATIVE_DRIVES else -np.inf for d in drive_cols] * n)
        drives0 = np.maximum(pi_lin[10 * n :], lower_drive)
        x = np.concatenate([theta0, drives0])
        lower = np.concatenate([np.full(10 * n, -np.inf), lower_drive])
        return x, lower

    def standard(self, xv: np.ndarray) -> np.ndarray:
        n = self.n
        return np.concatenate([theta_to_pi(xv[: 10 * n].reshape(n, 10)).ravel(), xv[10 * n :]])

    def jac_standard(self, xv: np.ndarray) -> np.ndarray:
        n, nd = self.n, self.nd
        blocks = theta_jacobian(xv[: 10 * n].reshape(n, 10))
        jac = np.zeros((10 * n + nd * n, 10 * n + nd * n))
        jac[: 10 * n, : 10 * n] = scipy.linalg.block_diag(*blocks)
        jac[10 * n :, 10 * n :] = np.eye(nd * n)
        return jac

    def residual(self, xv: np.ndarray) -> np.ndarray:
        n, root = self.n, self.root
        pi = self.standard(xv)
        logdet = xv[: 10 * n].reshape(n, 10) @ self.logdet_row
        return np.concatenate(
            [
                self.wc @ pi - self.whiten @ self.beta,
                root * (pi - self.pi0) / self.scale,
                root * BARRIER * (logdet - self.logdet0),
            ]
        )

    def jacobian(self, xv: np.ndarray) -> np.ndarray:
        n, root = self.n, self.root
        d = self.jac_standard(xv)
        barrier = np.zeros((n, xv.size))
        for b in range(n):
            barrier[b, 10 * b : 10 * b + 10] = root * BARRIER * self.logdet_row
        return np.vstack([self.wc @ d, root * d / self.scale[:, None], barrier])

    def solve(self, x: np.ndarray, lower: np.ndarray) -> np.ndarray:
        """The standard parameters π at the least-squares solution started from x."""
        # Dogbox (rectangular trust regions) suits the bounds on the drives and converges in tens of
        # steps where trf needs hundreds; a rejected trial step may overflow exp(θ), then shrinks.
        from scipy.optimize import least_squares  # ~0.5 s import: only when solving

        with np.errstate(over="ignore", invalid="ignore"):
            sol = least_squares(
                self.residual,
                x,
                jac=self.jacobian,
                bounds=(lower, np.full_like(lower, np.inf)),
                method="dogbox",
                xtol=1e-12,
                ftol=1e-12,
                gtol=1e-10,
                max_nfev=2000,
            )
        return self.standard(sol.x)


def _check_misfit(
    rms: float, z: np.ndarray, labels: tuple[str, ...], n_base: int, max_misfit_sigma: float
) -> None:
    """Raise when the closest consistent parameters miss β̂ by more than the gate allows."""
    if not (rms <= max_misfit_sigma and (np.abs(z).max(initial=0.0) <= 2 * max_misfit_sigma)):
        worst = np.argsort(-np.abs(z))[:3]
        listed = ", ".join(f"{labels[k]} by {abs(z[k]):.3g} σ" for k in worst)
        raise ConsistencyError(
            f"no physically consistent parameters reproduce the estimate: the closest miss {listed} "
            f"(RMS {rms:.3g} σ over {n_base} base parameters, gate {max_misfit_sigma:g} σ)",
            hint="Re-identify with a more exciting trajectory or the right drive columns "
            "(--friction, --no-armature for link-side torque sensors), check the robot file's "
            "kinematics, or accept the misfit with --max-misfit inf",
        )


def _drive_table(prior: RobotModel, drive_cols: tuple[str, ...], pi: np.ndarray) -> np.ndarray:
    """Drives (n, 4) in `DRIVE_NAMES` order: the estimated columns from π, the others the prior's."""
    n, nd = prior.n_dof, len(drive_cols)
    drives = np.array(prior.drive_array(), dtype=float)
    for k, d in enumerate(drive_cols):
        drives[:, DRIVE_NAMES.index(d)] = pi[10 * n :].reshape(n, nd)[:, k]
    return drives


def _link_sources(prior: RobotModel, res: np.ndarray) -> tuple[LinkSource, ...]:
    """Per body, which of its parameters the data decide and which the prior (from `_resolution`)."""
    links = []
    for b, joint in enumerate(prior.joint_names):
        share = res[10 * b : 10 * b + 10]
        data = tuple(nm for nm, s in zip(INERTIAL_NAMES, share, strict=True) if s >= DATA_THRESHOLD)
        from_prior = tuple(nm for nm, s in zip(INERTIAL_NAMES, share, strict=True) if s <= PRIOR_THRESHOLD)
        source = "data" if len(data) == 10 else "prior" if len(from_prior) == 10 else "data+prior"
        links.append(LinkSource(joint, source, tuple(float(s) for s in share), data, from_prior))
    return tuple(links)


@blas_single_threaded
def consistent_parameters(
    prior: RobotModel,
    base: BaseParameters,
    options: RegressorOptions,
    columns: tuple[int, ...],
    values: np.ndarray,
    covariance: np.ndarray,
    *,
    base_names: tuple[str, ...] = (),
    max_misfit_sigma: float = MAX_MISFIT_SIGMA,
) -> ConsistentParameters:
    """Physically consistent π reproducing the estimated base parameters (see the module docstring).

    Parameters
    ----------
    prior : RobotModel
        The robot file's model: kinematics, and the prior values of every parameter.
    base : BaseParameters
    options : RegressorOptions
        The regressor's drive columns (must match `base.column_names`).
    columns : tuple of int
        Rows of `base.combination` that were estimated (model.json's estimate columns).
    values : ndarray, shape (r',)
        β̂.
    covariance : ndarray, shape (r', r')
    base_names : names of the estimated base parameters (for messages)
    max_misfit_sigma : float
        Gate (see `MAX_MISFIT_SIGMA`); ``inf`` accepts any misfit.

    Raises
    ------
    ConsistencyError
        When the closest consistent parameters are further from β̂ than the gate allows.
    """
    names = _checked_column_names(prior, base, options)
    n = prior.n_dof
    drive_cols = options.drive_columns
    ce = base.combination[list(columns)]
    beta = np.asarray(values, dtype=float)
    whiten, sigma = _whitener(covariance, beta)
    pi0 = parameter_vector(prior, options)
    scale = _scales(prior, drive_cols, pi0)
    problem = _Problem(n, len(drive_cols), whiten, ce, beta, pi0, scale)
    pi = problem.solve(*problem.linear_start(drive_cols))
    fitted = ce @ pi
    white = whiten @ (fitted - beta)
    rms = float(np.sqrt(np.mean(white**2))) if white.size else 0.0
    z = (fitted - beta) / sigma
    labels = base_names or tuple(base.names[c] for c in columns)
    _check_misfit(rms, z, labels, len(beta), max_misfit_sigma)
    inertials = pi[: 10 * n].reshape(n, 10)
    eig = np.array([np.linalg.eigvalsh(pseudo_inertia(p)).min() for p in inertials])
    return ConsistentParameters(
        column_names=names,
        standard=pi,
        inertials=inertials,
        drives=_drive_table(prior, drive_cols, pi),
        base_names=labels,
        base_estimate=beta,
        base_consistent=fitted,
        z=z,
        misfit_rms_sigma=rms,
        min_eigenvalue=eig,
        links=_link_sources(prior, _resolution(ce, whiten, scale)),
    )


def consistent_robot(prior: RobotModel, params: ConsistentParameters) -> RobotModel:
    """The robot with the consistent inertials and drives (kinematics and gravity from `prior`)."""
    drives = tuple(Drive(*map(float, row)) for row in params.drives)
    return prior.with_inertials(params.inertials).with_drives(drives)


def is_consistent(inertials: np.ndarray, drives: np.ndarray, *, rtol: float = 1e-12) -> list[str]:
    """Reasons a set of standard parameters is not physically consistent (empty when it is).

    inertials (n, 10), drives (n, 4) in `DRIVE_NAMES` order; a pseudo-inertia eigenvalue must
    exceed rtol·(its largest).
    """
    problems = []
    for b, p in enumerate(np.asarray(inertials, dtype=float)):
        w = np.linalg.eigvalsh(pseudo_inertia(p))
        if not w.min() > rtol * max(abs(w.max()), 1e-300):
            problems.append(f"body {b}: pseudo-inertia not positive definite (eigenvalue {w.min():.3g})")
    d = np.asarray(drives, dtype=float)
    for k, name in enumerate(DRIVE_NAMES):
        if name in NONNEGATIVE_DRIVES and np.any(d[:, k] < 0):
            problems.append(f"{name} negative on joint(s) {np.flatnonzero(d[:, k] < 0).tolist()}")
    return problems
