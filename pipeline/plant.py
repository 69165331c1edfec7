"""The simulator's plant: lean batched forward dynamics of one robot, tested equal to `dynamics`.

`dynid.pipeline.dynamics` is the reference implementation every stage shares. The
simulator calls forward dynamics a million times per minute of simulated motion, on
batches of a few thousand states, so it uses this leaner formulation of the *same*
model (tests assert that `Plant.terms` equals `dynamics.dynamics_terms` and that the
accelerations equal Pinocchio's ABA):

- everything is expressed in the base frame at the base origin (Featherstone's fixed-frame
  form), where composite inertias and subtree forces simply add, with no per-joint
  change of frame;
- arrays are component-first, ``(3, N)`` vectors and ``(3, 3, N)`` matrices, so each
  component is one contiguous row and most work is a handful of large numpy calls;
- (B + B_m) comes from the composite-rigid-body algorithm, the bias c + g from recursive
  Newton–Euler with q̈ = 0, and the solve from a batched Cholesky factorization written
  out over the joints (LAPACK's per-matrix call overhead dominates for 7×7 matrices).

The full (B + B_m) is always solved: inverting only its diagonal ignores the inertial
coupling between joints (the notes' "realizzazione scorretta").

Coulomb friction uses F_c·tanh(q̇/ε) with a user-given ε, so the right-hand side is
Lipschitz and a fixed-step explicit integrator applies; see `dynid.pipeline.simulate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.model import JointKind, RobotModel


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for component-first (3, N) arrays (written out with `out=`: fewer temporaries)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    tmp = np.empty(out.shape[1:])
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.multiply(a[j], b[k], out=out[i])
        np.multiply(a[k], b[j], out=tmp)
        out[i] -= tmp
    return out


def _skew_axis(axis: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])


@dataclass(frozen=True)
class _JointConstants:
    """Per-joint constants.

    The body's rotation in the parent frame is R(q) = A0 + sin q·A1 + (1 − cos q)·A2
    (Rodrigues about the joint axis, after the origin rotation A0). `rows` stacks, as rows
    of one (14, 3) matrix, everything that is multiplied by the parent's base-frame rotation
    R_p, so one BLAS call per joint gives R_p·A0, R_p·A1, R_p·A2 (as 3×3 blocks), the axis,
    the origin offset and the three Rodrigues parts of the first moment.
    """

    parent: int
    revolute: bool
    rows: np.ndarray  # (14, 3)
    mass: float
    inertia_t: np.ndarray  # (3, 3) transpose of the inertia about the body origin (body axes)


@dataclass(frozen=True)
class Placements:
    """Base-frame kinematics and inertias of every body at a batch of positions (component-first).

    axes : (n, 6, N) Plücker joint axes (angular; linear velocity of the point at the base origin)
    inertia, first_moment : per body, (3, 3, N) inertia about the base origin and (3, N) m·c_world
    mass : (n,) body masses
    """

    axes: np.ndarray
    inertia: list[np.ndarray]
    first_moment: list[np.ndarray]
    mass: np.ndarray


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
        self._joints: list[_JointConstants] = []
        for j, joint in enumerate(model.joints):
            origin = np.asarray(joint.origin, dtype=float)
            r0 = origin[:3, :3]
            axis = np.asarray(joint.axis, dtype=float)
            k = _skew_axis(axis)
            a0, a1, a2 = r0, r0 @ k, r0 @ k @ k
            if joint.kind is not JointKind.REVOLUTE:
                a1 = a2 = np.zeros((3, 3))
            pi = np.asarray(model.inertials[j], dtype=float)
            h_b = pi[1:4]
            rows = np.vstack([a0.T, a1.T, a2.T, r0 @ axis, origin[:3, 3], a0 @ h_b, a1 @ h_b, a2 @ h_b])
            inertia = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
            self._joints.append(
                _JointConstants(
                    parent=joint.parent,
                    revolute=joint.kind is JointKind.REVOLUTE,
                    rows=rows,
                    mass=float(pi[0]),
                    inertia_t=inertia.T.copy(),
                )
            )
        # Ancestors of each joint (itself included): the non-zero entries of column k of B.
        self._ancestors: list[np.ndarray | slice] = []
        for k in range(self.n):
            chain = []
            i = k
            while i >= 0:
                chain.append(i)
                i = model.joints[i].parent
            chain.sort()
            self._ancestors.append(slice(0, k + 1) if chain == list(range(k + 1)) else np.array(chain))

    # ------------------------------------------------------------------ kinematics
    def placements(self, q: np.ndarray) -> Placements:
        """Plücker axes and base-frame inertias of every body at positions q (n, N)."""
        n_samples = q.shape[1]
        rot: list[np.ndarray] = []
        pos: list[np.ndarray] = []
        axes = np.empty((self.n, 6, n_samples))
        inertia: list[np.ndarray] = []
        first: list[np.ndarray] = []
        for j, jc in enumerate(self._joints):
            qj = q[j]
            if jc.parent < 0:
                x = jc.rows.T[:, :, None]  # R_p = 1: the products are the constants themselves
                p_p: np.ndarray | float = 0.0
            else:
                x = np.matmul(jc.rows, rot[jc.parent])  # (3, 14, N)
                p_p = pos[jc.parent]
            z_j = x[:, 9]
            if jc.revolute:
                s = np.sin(qj)
                c1 = 1.0 - np.cos(qj)
                r_j = x[:, 0:3] + x[:, 3:6] * s + x[:, 6:9] * c1
                g = x[:, 11] + x[:, 12] * s + x[:, 13] * c1
                p_j = p_p + x[:, 10]
            else:
                r_j = x[:, 0:3]
                g = x[:, 11]
                p_j = p_p + x[:, 10] + z_j * qj
            r_j = np.broadcast_to(r_j, (3, 3, n_samples))
            z_j = np.broadcast_to(z_j, (3, n_samples))
            p_j = np.broadcast_to(p_j, (3, n_samples))
            g = np.broadcast_to(g, (3, n_samples))
            rot.append(r_j)
            pos.append(p_j)
            if jc.revolute:
                axes[j, 0:3] = z_j
                axes[j, 3:6] = _cross(p_j, z_j)
            else:
                axes[j, 0:3] = 0.0
                axes[j, 3:6] = z_j
            # Inertia about the base origin: R I Rᵀ shifted from the body origin (parallel axes).
            h = g + jc.mass * p_j
            i_o = np.einsum("akn,ckn->acn", np.matmul(jc.inertia_t, r_j), r_j)
            i_o -= p_j[:, None, :] * h[None, :, :]
            i_o -= g[:, None, :] * p_j[None, :, :]
            i_o.reshape(9, n_samples)[::4] += 2.0 * np.einsum("an,an->n", p_j, g) + jc.mass * np.einsum(
                "an,an->n", p_j, p_j
            )
            inertia.append(i_o)
            first.append(h)
        return Placements(axes, inertia, first, np.array([jc.mass for jc in self._joints]))

    # ------------------------------------------------------------------ B and bias
    def mass_matrix(self, pl: Placements) -> np.ndarray:
        """(B + B_m), shape (n, n, N), by the composite-rigid-body algorithm."""
        n = self.n
        n_samples = pl.axes.shape[2]
        i_c = [a.copy() for a in pl.inertia]
        h_c = [a.copy() for a in pl.first_moment]
        m_c = pl.mass.astype(float).copy()
        for j in range(n - 1, -1, -1):
            p = self._joints[j].parent
            if p >= 0:
                i_c[p] += i_c[j]
                h_c[p] += h_c[j]
                m_c[p] += m_c[j]
        out = np.zeros((n, n, n_samples))
        force = np.empty((6, n_samples))
        for k in range(n):
            w, v = pl.axes[k, 0:3], pl.axes[k, 3:6]
            force[0:3] = np.einsum("abn,bn->an", i_c[k], w) + _cross(h_c[k], v)
            force[3:6] = m_c[k] * v - _cross(h_c[k], w)
            anc = self._ancestors[k]
            values = np.einsum("ian,an->in", pl.axes[anc], force)
            out[anc, k] = values
            out[k, anc] = values
        idx = np.arange(n)
        out[idx, idx] += self.armature[:, None]
        return out

    def bias(self, pl: Placements, qd: np.ndarray, *, friction: bool = True) -> np.ndarray:
        """c(q, q̇) + g(q) (+ friction), shape (n, N), by Newton–Euler with q̈ = 0."""
        n = self.n
        n_samples = qd.shape[1]
        vel: list[np.ndarray] = []
        forces: list[np.ndarray] = []
        base_acc = np.zeros((6, 1))
        base_acc[3:6, 0] = -self.gravity
        accs: list[np.ndarray] = []
        for j, jc in enumerate(self._joints):
            s_qd = pl.axes[j] * qd[j]  # (6, N)
            if jc.parent < 0:
                v_j = s_qd
                a_p = base_acc
            else:
                v_j = vel[jc.parent] + s_qd
                a_p = accs[jc.parent]
            w, vo = v_j[0:3], v_j[3:6]
            mu, nu = s_qd[0:3], s_qd[3:6]
            a_j = np.empty((6, n_samples))
            # ṡ q̇ = v ×ₘ (s q̇): (ω × μ, ω × ν + v_O × μ)
            a_j[0:3] = a_p[0:3] + _cross(w, mu)
            a_j[3:6] = a_p[3:6] + _cross(w, nu) + _cross(vo, mu)
            vel.append(v_j)
            accs.append(a_j)
            i_o, h, m = pl.inertia[j], pl.first_moment[j], pl.mass[j]
            # Momentum I v and the inertial force I a, then f = I a + v ×* (I v).
            mom_ang = np.einsum("abn,bn->an", i_o, w) + _cross(h, vo)
            mom_lin = m * vo - _cross(h, w)
            f = np.empty((6, n_samples))
            f[0:3] = (
                np.einsum("abn,bn->an", i_o, a_j[0:3])
                + _cross(h, a_j[3:6])
                + _cross(w, mom_ang)
                + _cross(vo, mom_lin)
            )
            f[3:6] = m * a_j[3:6] - _cross(h, a_j[0:3]) + _cross(w, mom_lin)
            forces.append(f)
        tau = np.empty((n, n_samples))
        for j in range(n - 1, -1, -1):
            tau[j] = np.einsum("an,an->n", pl.axes[j], forces[j])
            p = self._joints[j].parent
            if p >= 0:
                forces[p] += forces[j]
        return tau + self.friction(qd) if friction else tau

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q), shape (n, N)."""
        return self.bias(self.placements(q), np.zeros_like(q), friction=False)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F_v q̇ + F_c tanh(q̇/ε) + F_o, shape (n, N)."""
        return (
            self.viscous[:, None] * qd
            + self.coulomb[:, None] * np.tanh(qd / self.coulomb_eps)
            + self.offset[:, None]
        )

    def friction_slope(self, qd: np.ndarray) -> np.ndarray:
        """∂friction/∂q̇ = F_v + (F_c/ε) sech²(q̇/ε), shape (n, N)."""
        sech = 1.0 / np.cosh(np.clip(qd / self.coulomb_eps, -350.0, 350.0))
        return self.viscous[:, None] + (self.coulomb / self.coulomb_eps)[:, None] * sech * sech

    def terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((B + B_m) (n, n, N), bias (n, N)) with (B + B_m) q̈ + bias = τ."""
        pl = self.placements(q)
        return self.mass_matrix(pl), self.bias(pl, qd)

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
