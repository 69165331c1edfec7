"""Linearization of the dynamic model.

Siciliano et al., "Robotics: Modelling, Planning and Control" (Springer 2009), Sec. 7.5, and the
"Linearizzazione approssimata" slides of A. De Luca's Robotica 2 course (at an equilibrium and
along a trajectory).

With M(q) = B(q) + B_m, the model M(q) q̈ + c(q, q̇) + g(q) + F_v q̇ + F_c sgn(q̇) + F_o = u, and the state
Δx = (Δq, Δq̇) around a reference:

- at an equilibrium (q_e, 0), u_e = g(q_e) (+ F_o): Δẋ = A Δx + B Δu with
  A = [[0, I], [−M⁻¹ G, −M⁻¹ F_v]], B = [[0], [M⁻¹]], G = ∂g/∂q at q_e;
- along a trajectory (q_d, q̇_d, q̈_d) with u_d its torque: A(t) = [[0, I], [−M⁻¹ D, −M⁻¹ (C₂ + F_v)]],
  B(t) = [[0], [M⁻¹]], D = G + C₁ + Σᵢ (∂bᵢ/∂q) q̈_d eᵢᵀ = ∂τ/∂q and C₂ = ∂c/∂q̇ = ∂τ/∂q̇.

The partial derivatives are exact (complex step on dynid's own Newton–Euler torque,
`dynid.pipeline.dynamics.derivatives`). Coulomb friction F_c sgn(q̇) has zero slope away from q̇ = 0 and
is not differentiable at it; like the textbook, the linear model keeps only the viscous slope F_v.

With a frame (a link, or a fixed frame of the robot file such as tool0), an output equation
Δy = C Δx is added: y is the frame's pose, its origin's position and a small rotation vector in
base-aligned axes, so C = [J(q), 0] (6 × 2n) with J the frame's geometric Jacobian, exact to first
order (`with_output`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from dynid.pipeline.dynamics.derivatives import FrameRef, frame_kinematics, torque_derivatives
from dynid.pipeline.dynamics.equations import inverse_dynamics, mass_matrix
from dynid.pipeline.errors import ConfigurationError
from dynid.pipeline.model.robot import RobotModel

_BLOCK = 2048
"""Samples per step along a trajectory (memory stays flat in its length)."""


@dataclass(frozen=True)
class Linearization:
    """Δẋ = A Δx + B Δu at N reference states (N = 1 at an equilibrium).

    joints : tuple of str, length n
    t : ndarray, shape (N,)            reference times (s); 0 at an equilibrium
    q : ndarray, shape (N, n)          reference positions
    u : ndarray, shape (N, n)          reference torques (N·m or N)
    A : ndarray, shape (N, 2n, 2n)     state matrix, state (Δq, Δq̇)
    B : ndarray, shape (N, 2n, n)      input matrix
    frame : str or None                the frame of the output equation (None: no output equation)
    C : ndarray, shape (N, 6, 2n)      output matrix of the frame's pose (x, y, z, rx, ry, rz), or None
    """

    joints: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    frame: str | None = None
    C: np.ndarray | None = None

    def eigenvalues(self, k: int = 0) -> np.ndarray:
        """Eigenvalues of A at reference state k (complex, sorted by real then imaginary part)."""
        values = np.linalg.eigvals(self.A[k])
        return values[np.lexsort((values.imag, values.real))]

    def to_dict(self) -> dict[str, object]:
        """The equilibrium contract: joints, q, u, A, B and eigenvalues as [re, im] pairs (state 0),
        plus frame and C with an output equation."""
        out: dict[str, object] = {
            "joints": list(self.joints),
            "q": self.q[0].tolist(),
            "u": self.u[0].tolist(),
            "A": self.A[0].tolist(),
            "B": self.B[0].tolist(),
            "eigenvalues": [[float(v.real), float(v.imag)] for v in self.eigenvalues(0)],
        }
        if self.frame is not None and self.C is not None:
            out["frame"] = self.frame
            out["C"] = self.C[0].tolist()
        return out


def with_output(model: RobotModel, lin: Linearization, frame: FrameRef) -> Linearization:
    """`lin` with the output equation Δy = C Δx of `frame`'s pose (module docstring)."""
    n = model.n_dof
    jacobian = frame_kinematics(
        model, lin.q, np.zeros_like(lin.q), frame.body, transform=frame.transform
    ).jacobian
    c = np.concatenate([jacobian, np.zeros((lin.q.shape[0], 6, n))], axis=2)
    return replace(lin, frame=frame.name, C=c)


def _state_matrices(
    model: RobotModel, q: np.ndarray, d_q: np.ndarray, d_qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    n_samples, n = q.shape
    inertia = mass_matrix(model, q, armature=True)
    try:
        # M⁻¹ [D, C₂ + F_v, I] with one factorization per sample
        rhs = np.concatenate(
            [d_q, d_qd + np.diag(model.drive_array()[:, 1]), np.broadcast_to(np.eye(n), d_q.shape)], axis=2
        )
        sol = np.linalg.solve(inertia, rhs)
    except np.linalg.LinAlgError:
        raise ConfigurationError(
            "the mass matrix B(q) + B_m is singular at a reference state",
            hint="Check the robot's masses and inertias (an identified model needs physically "
            "consistent parameters)",
        ) from None
    a = np.zeros((n_samples, 2 * n, 2 * n))
    a[:, :n, n:] = np.eye(n)
    a[:, n:, :n] = -sol[:, :, :n]
    a[:, n:, n:] = -sol[:, :, n : 2 * n]
    b = np.zeros((n_samples, 2 * n, n))
    b[:, n:, :] = sol[:, :, 2 * n :]
    return a, b


def linearize_at(model: RobotModel, q_e: np.ndarray) -> Linearization:
    """The linear model at the equilibrium (q_e, 0) (module docstring).

    Parameters
    ----------
    q_e : array-like, shape (n,)
        Already checked against the model (`dynid.pipeline.analysis.configuration`).
    """
    q = np.asarray(q_e, dtype=float).reshape(1, model.n_dof)
    zeros = np.zeros_like(q)
    der = torque_derivatives(model, q, zeros, zeros)
    a, b = _state_matrices(model, q, der.d_q, der.d_qd)
    u = inverse_dynamics(model, q, zeros, zeros)
    return Linearization(model.joint_names, np.zeros(1), q, u, a, b)


def linearize_along(
    model: RobotModel,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    coulomb_eps: float | None = None,
) -> Linearization:
    """The time-varying linear model along a desired trajectory (module docstring).

    Parameters
    ----------
    t : array-like, shape (N,)   s
    q, qd, qdd : array-like, shape (N, n)
    coulomb_eps : None for sgn(q̇) in the reference torque u_d, else the ε of tanh(q̇/ε)
    """
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
    n_samples, n = q.shape
    a = np.empty((n_samples, 2 * n, 2 * n))
    b = np.empty((n_samples, 2 * n, n))
    for start in range(0, n_samples, _BLOCK):
        sl = slice(start, min(start + _BLOCK, n_samples))
        der = torque_derivatives(model, q[sl], qd[sl], qdd[sl])
        a[sl], b[sl] = _state_matrices(model, q[sl], der.d_q, der.d_qd)
    u = inverse_dynamics(model, q, qd, qdd, coulomb_eps=coulomb_eps)
    return Linearization(model.joint_names, np.asarray(t, dtype=float), q, u, a, b)
