"""The simulator's plant: batched forward dynamics of the true robot, component-first.

The physics is `dynid.pipeline.dynamics.equations` (one implementation for every stage: the
simulator integrates the same model `identify` fits). This module only adapts it to the
simulator's layout and needs:

- arrays are component-first, q, q̇, τ of shape (n, N) and matrices (n, n, N), so the
  integrator's per-joint rows are contiguous;
- Coulomb friction is F_c·tanh(q̇/ε) with a user-given ε, so the right-hand side is
  Lipschitz and a fixed-step explicit integrator applies (see `dynid.pipeline.sim.simulate`),
  and its slope ∂friction/∂q̇ is available for the step-size and stability checks;
- the solve uses a batched Cholesky factorization written out over the joints (LAPACK's
  per-matrix call overhead dominates for 7×7 matrices), always with the full (B + B_m):
  inverting only its diagonal ignores the inertial coupling between joints and integrates
  another, non-physical motion.
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.dynamics import equations as dynamics
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.model.robot import RobotModel


class Plant:
    """Forward dynamics q̈ = (B + B_m)⁻¹ (τ − c − g − friction) of `model`, batched.

    Arrays are component-first: q, q̇, τ have shape (n, N); matrices (n, n, N).

    Parameters
    ----------
    model : RobotModel
        The true robot (inertials, armature, friction) the simulation runs.
    coulomb_eps : float
        ε of the friction term F_c·tanh(q̇/ε), in rad/s (m/s for prismatic joints).
    """

    def __init__(self, model: RobotModel, *, coulomb_eps: float) -> None:
        if not coulomb_eps > 0:
            raise ValueError(f"coulomb_eps must be positive, got {coulomb_eps}")
        self.model = model
        self.n = model.n_dof
        self.coulomb_eps = float(coulomb_eps)
        drives = model.drive_array()
        self.armature, self.viscous, self.coulomb, self.offset = (drives[:, k].copy() for k in range(4))
        self.gravity = np.asarray(model.gravity, dtype=float)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """B(q) + B_m, shape (n, n, N)."""
        return np.ascontiguousarray(dynamics.mass_matrix(self.model, q.T, armature=True).transpose(1, 2, 0))

    def bias(self, q: np.ndarray, qd: np.ndarray, *, friction: bool = True) -> np.ndarray:
        """c + g (+ friction), shape (n, N): the torque that holds (q, q̇) with q̈ = 0."""
        tau = dynamics.rigid_body_torque(self.model, q.T, qd.T, np.zeros_like(qd.T)).T
        return tau + self.friction(qd) if friction else np.ascontiguousarray(tau)

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q), shape (n, N)."""
        return np.ascontiguousarray(dynamics.gravity_vector(self.model, q.T).T)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F_v q̇ + F_c tanh(q̇/ε) + F_o, shape (n, N)."""
        return dynamics.friction_torque(self.model, qd.T, coulomb_eps=self.coulomb_eps).T

    def friction_slope(self, qd: np.ndarray) -> np.ndarray:
        """∂friction/∂q̇ = F_v + (F_c/ε) sech²(q̇/ε), shape (n, N)."""
        sech = 1.0 / np.cosh(np.clip(qd / self.coulomb_eps, -350.0, 350.0))
        return self.viscous[:, None] + (self.coulomb / self.coulomb_eps)[:, None] * sech * sech

    def terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((B + B_m) (n, n, N), bias (n, N)) with (B + B_m) q̈ + bias = τ."""
        inertia, bias = dynamics.dynamics_terms(self.model, q.T, qd.T, coulomb_eps=self.coulomb_eps)
        return np.ascontiguousarray(inertia.transpose(1, 2, 0)), np.ascontiguousarray(bias.T)

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ (n, N) for joint torques τ (n, N) at state (q, q̇)."""
        inertia, bias = self.terms(q, qd)
        return cholesky_solve(cholesky(inertia), tau - bias)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Sample-major convenience wrapper: (N, n) arrays in, q̈ (N, n) out."""
        q, qd, tau = (np.atleast_2d(np.asarray(a, dtype=float)).T.copy() for a in (q, qd, tau))
        return self.acceleration(q, qd, tau).T


def cholesky(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a batch of SPD matrices a (n, n, N), same layout.

    Raises
    ------
    SimulationError
        A matrix is not positive definite (physically inconsistent inertials).
    """
    n = a.shape[0]
    low = np.zeros_like(a)
    for j in range(n):
        row = low[j, :j]
        pivot = a[j, j] - np.einsum("kn,kn->n", row, row)
        if not np.all(pivot > 0):
            raise SimulationError(
                "the mass matrix (B + B_m) is not positive definite at a simulated state",
                hint="Check the robot's or the truth file's masses and inertias (they must be physical)",
            )
        d = np.sqrt(pivot)
        low[j, j] = d
        if j + 1 < n:
            low[j + 1 :, j] = (a[j + 1 :, j] - np.einsum("ikn,kn->in", low[j + 1 :, :j], row)) / d
    return low


def cholesky_solve(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve (L Lᵀ) x = b for b of shape (n, N) or (n, r, N) (r right-hand sides)."""
    n = low.shape[0]
    extra = b.ndim == 3
    lo = low[:, :, None, :] if extra else low
    y = np.empty_like(b)
    for j in range(n):
        acc = b[j] - np.einsum("k...n,k...n->...n", lo[j, :j], y[:j]) if j else b[j]
        y[j] = acc / lo[j, j]
    x = np.empty_like(b)
    for j in range(n - 1, -1, -1):
        acc = y[j] - np.einsum("k...n,k...n->...n", lo[j + 1 :, j], x[j + 1 :]) if j + 1 < n else y[j]
        x[j] = acc / lo[j, j]
    return x
