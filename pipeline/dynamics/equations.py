"""Batched rigid-body dynamics: recursive Newton–Euler, mass matrix, forward dynamics.

The joint-space model of Siciliano et al., "Robotics: Modelling, Planning and Control"
(Springer 2009), Sec. 7.1 (motor inertia in B_m) and 7.1.3 (friction), plus a torque offset::

    (B(q) + B_m) q̈ + c(q, q̇) + g(q) + F_v q̇ + F_c sgn(q̇) + F_o = τ

with B_m = diag(armature). Every function takes (n,) or (N, n) arrays and returns
arrays with a leading N. Loops run over joints, never over samples.

A closed chain (`RobotModel.closure`) is evaluated on its spanning tree at θ = T q and projected
back with Tᵀ (the constraint forces do no work on motions with θ = T q, d'Alembert); the drives
act on q.

Forward dynamics solves with the whole (B + B_m): inverting only its diagonal would drop
the inertial coupling between the joints that the off-diagonal terms describe, and
integrate another, non-physical motion.

`dynamics_terms` and `forward_dynamics`, which a simulator calls at every step for small
batches, take another route to the same terms: the body-frame twists of
`recursion.BodyRecursion`, τ = Σⱼ Zⱼᵀ Wⱼ and B = Σⱼ Zⱼᵀ Mⱼ Zⱼ, replayed from a recording
(a few hundred numpy calls whatever the batch size). The other functions keep recursive
Newton–Euler and the composite-rigid-body algorithm, so each route checks the other.
"""

from __future__ import annotations

import functools

import numpy as np
from dynid.pipeline.dynamics.kinematics import (
    JointTransforms,
    as_batch,
    body_states,
    cross,
    forward_kinematics,
    joint_transforms,
    rotate,
    world_placements,
)
from dynid.pipeline.dynamics.recursion import BodyRecursion, body_wrench_maps, fingerprint
from dynid.pipeline.dynamics.tape import ProgramCache
from dynid.pipeline.model.robot import JointKind, RobotModel

__all__ = [
    "coriolis_vector",
    "coulomb_term",
    "dynamics_terms",
    "forward_dynamics",
    "forward_kinematics",
    "friction_torque",
    "gravity_vector",
    "inverse_dynamics",
    "mass_matrix",
    "rigid_body_torque",
]


def coulomb_term(qd: np.ndarray, coulomb_eps: float | None) -> np.ndarray:
    """sgn(q̇), or the smooth tanh(q̇/ε) when `coulomb_eps` is given."""
    if coulomb_eps is None:
        return np.sign(qd)
    if coulomb_eps <= 0:
        raise ValueError(f"coulomb_eps must be positive, got {coulomb_eps}")
    return np.tanh(qd / coulomb_eps)


def _closed(model: RobotModel, *arrays: np.ndarray) -> tuple[RobotModel, np.ndarray, list[np.ndarray]]:
    """A closed chain's tree, T and the (N, n) arrays mapped to tree coordinates θ = T q."""
    assert model.closure is not None  # called for closed chains only
    coupling = np.asarray(model.closure.coupling, dtype=float)
    n = model.n_dof
    mapped = [as_batch(a, n, "q") @ coupling.T for a in arrays]
    return model.tree(), coupling, mapped


def _rnea(
    model: RobotModel, motion: JointTransforms, qd: np.ndarray, qdd: np.ndarray, gravity: bool
) -> np.ndarray:
    states = body_states(model, motion, qd, qdd, gravity=gravity)
    n_samples, n = qd.shape
    # complex when differentiated by complex step (dynid.pipeline.dynamics.derivatives)
    dtype = np.result_type(states.acc, motion.rot[0] if n else 0.0)
    force = np.empty((n_samples, n, 3), dtype=dtype)
    moment = np.empty((n_samples, n, 3), dtype=dtype)
    for j in range(n):
        pi = model.inertials[j]
        mass, h = pi[0], pi[1:4]
        inertia = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
        w, wd, a = states.omega[:, j], states.omega_dot[:, j], states.acc[:, j]
        force[:, j] = mass * a + cross(wd, h) + cross(w, cross(w, h))
        moment[:, j] = wd @ inertia + cross(w, w @ inertia) + cross(h, a)
    tau = np.empty((n_samples, n), dtype=dtype)
    parents = model.parents
    for j in range(n - 1, -1, -1):
        joint = model.joints[j]
        # einsum, not `@`: matmul of a strided complex (N, 3) view is ~100× slower than this
        side = force[:, j] if joint.kind is JointKind.PRISMATIC else moment[:, j]
        tau[:, j] = np.einsum("ni,i->n", side, joint.axis)
        parent = parents[j]
        if parent >= 0:
            f_p = rotate(motion.rot[j], force[:, j])
            force[:, parent] += f_p
            moment[:, parent] += rotate(motion.rot[j], moment[:, j]) + cross(motion.pos[j], f_p)
    return tau


def rigid_body_torque(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *, gravity: bool = True
) -> np.ndarray:
    """B(q) q̈ + c(q, q̇) (+ g(q)) by recursive Newton–Euler, without drives; shape (N, n)."""
    if model.closure is not None:
        tree, coupling, (th, thd, thdd) = _closed(model, q, qd, qdd)
        return rigid_body_torque(tree, th, thd, thdd, gravity=gravity) @ coupling
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    return _rnea(model, joint_transforms(model, q), qd, qdd, gravity)


def friction_torque(model: RobotModel, qd: np.ndarray, *, coulomb_eps: float | None = None) -> np.ndarray:
    """F_v q̇ + F_c sgn(q̇) + F_o with the model's drive parameters; shape (N, n)."""
    qd = as_batch(qd, model.n_dof, "qd")
    drives = model.drive_array()
    return drives[:, 1] * qd + drives[:, 2] * coulomb_term(qd, coulomb_eps) + drives[:, 3]


def inverse_dynamics(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    drives: bool = True,
    coulomb_eps: float | None = None,
) -> np.ndarray:
    """Joint torques τ(q, q̇, q̈) of the full model; shape (N, n).

    Parameters
    ----------
    q, qd, qdd : array-like, shape (N, n) or (n,)
    drives : include rotor inertia (armature·q̈) and friction
    coulomb_eps : None for sgn(q̇), else the width ε of tanh(q̇/ε)
    """
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    tau = rigid_body_torque(model, q, qd, qdd)
    if drives:
        tau += model.drive_array()[:, 0] * qdd + friction_torque(model, qd, coulomb_eps=coulomb_eps)
    return tau


def gravity_vector(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """g(q) = ∂U/∂q; shape (N, n)."""
    q = as_batch(q, model.n_dof, "q")
    zeros = np.zeros_like(q)
    return rigid_body_torque(model, q, zeros, zeros)


def coriolis_vector(model: RobotModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """c(q, q̇), the centrifugal and Coriolis torques; shape (N, n)."""
    n = model.n_dof
    q, qd = as_batch(q, n, "q"), as_batch(qd, n, "qd")
    return rigid_body_torque(model, q, qd, np.zeros_like(qd), gravity=False)


def _world_inertials(model: RobotModel, rot_w: np.ndarray, pos_w: np.ndarray) -> tuple[np.ndarray, ...]:
    """Mass (n,), first moments (N, n, 3) and inertias about the world origin (N, n, 3, 3)."""
    pis = model.inertials
    mass = pis[:, 0]
    inertia_body = np.empty((model.n_dof, 3, 3))
    inertia_body[:, 0, 0], inertia_body[:, 0, 1], inertia_body[:, 0, 2] = pis[:, 4], pis[:, 5], pis[:, 6]
    inertia_body[:, 1, 0], inertia_body[:, 1, 1], inertia_body[:, 1, 2] = pis[:, 5], pis[:, 7], pis[:, 8]
    inertia_body[:, 2, 0], inertia_body[:, 2, 1], inertia_body[:, 2, 2] = pis[:, 6], pis[:, 8], pis[:, 9]
    h_rot = np.einsum("nbij,bj->nbi", rot_w, pis[:, 1:4])
    h_w = h_rot + mass[:, None] * pos_w
    eye = np.eye(3)
    # Σ m r rᵀ with r = R r_b + p, expanded (see model.transform_inertial).
    i_w = (
        np.einsum("nbij,bjk,nblk->nbil", rot_w, inertia_body, rot_w)
        + 2.0 * np.einsum("nbi,nbi->nb", pos_w, h_rot)[..., None, None] * eye
        - np.einsum("nbi,nbj->nbij", pos_w, h_rot)
        - np.einsum("nbi,nbj->nbij", h_rot, pos_w)
        + mass[None, :, None, None]
        * (
            np.einsum("nbi,nbi->nb", pos_w, pos_w)[..., None, None] * eye
            - np.einsum("nbi,nbj->nbij", pos_w, pos_w)
        )
    )
    return mass, h_w, i_w


def _mass_matrix(model: RobotModel, motion: JointTransforms) -> np.ndarray:
    rot_w, pos_w = world_placements(model, motion)
    mass, h_w, i_w = _world_inertials(model, rot_w, pos_w)
    n = model.n_dof
    n_samples = rot_w.shape[0]
    parents = model.parents
    # Composite-rigid-body algorithm in the world frame: all three quantities are additive there.
    mass_c = np.array(mass, dtype=float)
    h_c, i_c = h_w.copy(), i_w.copy()
    for j in range(n - 1, -1, -1):
        p = parents[j]
        if p >= 0:
            mass_c[p] += mass_c[j]
            h_c[:, p] += h_c[:, j]
            i_c[:, p] += i_c[:, j]
    # Plücker axes in the world frame: (angular, linear velocity of the point at the world origin).
    axis_w = np.einsum("nbij,bj->nbi", rot_w, np.array([j.axis for j in model.joints]).reshape(n, 3))
    revolute = model.revolute_mask
    s_ang = np.where(revolute[None, :, None], axis_w, 0.0)
    s_lin = np.where(revolute[None, :, None], cross(pos_w, axis_w), axis_w)
    out = np.zeros((n_samples, n, n))
    for k in range(n):
        w, v = s_ang[:, k], s_lin[:, k]
        # Spatial force of the composite body k moving along axis k.
        moment = np.einsum("nij,nj->ni", i_c[:, k], w) + cross(h_c[:, k], v)
        force = mass_c[k] * v - cross(h_c[:, k], w)
        i = k
        while i >= 0:
            value = np.einsum("ni,ni->n", s_ang[:, i], moment) + np.einsum("ni,ni->n", s_lin[:, i], force)
            out[:, i, k] = value
            out[:, k, i] = value
            i = parents[i]
    return out


def mass_matrix(model: RobotModel, q: np.ndarray, *, armature: bool = True) -> np.ndarray:
    """The joint-space inertia of the model, B(q) + B_m with B_m = diag(armature); shape (N, n, n).

    By default the matrix that multiplies q̈ in `inverse_dynamics` (whose `drives=True` includes
    the rotor inertia reflected to the joints, Siciliano et al. §7.1.3), so
    τ = mass_matrix(q) q̈ + c(q, q̇) + g(q) + friction(q̇) = inverse_dynamics(q, q̇, q̈).
    ``armature=False`` gives the links' B(q) alone (the Hessian of their kinetic energy).
    """
    q = as_batch(q, model.n_dof, "q")
    if model.closure is not None:
        tree, coupling, (th,) = _closed(model, q)
        out = coupling.T @ _mass_matrix(tree, joint_transforms(tree, th)) @ coupling
    else:
        out = _mass_matrix(model, joint_transforms(model, q))
    if armature:
        idx = np.arange(model.n_dof)
        out[:, idx, idx] += model.drive_array()[:, 0]
    return out


def dynamics_terms(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, *, coulomb_eps: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(B + B_m, bias) with bias = c + g + friction, so that (B + B_m) q̈ + bias = τ.

    One kinematic pass serves both terms; this is what a simulator calls each step, so it runs
    as a recorded recursion (`BodyRecursion`, a few hundred numpy calls whatever the batch).
    """
    n = model.n_dof
    q, qd = as_batch(q, n, "q"), as_batch(qd, n, "qd")
    if q.shape != qd.shape:
        raise ValueError(f"q and qd shapes differ: {q.shape}, {qd.shape}")
    if model.closure is not None:
        tree, coupling, (th, thd) = _closed(model, q, qd)
        bias, inertia = _body_jacobian_terms(tree, th, thd, np.zeros_like(thd))
        bias, inertia = bias @ coupling, coupling.T @ inertia @ coupling
    else:
        bias, inertia = _body_jacobian_terms(model, q, qd, np.zeros_like(qd))
    drives = model.drive_array()
    idx = np.arange(n)
    inertia[:, idx, idx] += drives[:, 0]
    bias += drives[:, 1] * qd + drives[:, 2] * coulomb_term(qd, coulomb_eps) + drives[:, 3]
    return inertia, bias


_BLOCK = 512
"""Samples per replay of a recorded recursion (bounds its buffers)."""

_RECURSIONS: ProgramCache[BodyRecursion] = ProgramCache()


def _body_constants(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Per body, in the twist coordinates of `BodyRecursion`: the wrench map (n, 12, 6) from its
    features (W = bᵀ H) and the spatial inertia (n, 6, 6) (kinetic energy ½ ξᵀ M ξ)."""
    return _body_constants_of(np.asarray(model.inertials, dtype=float).reshape(model.n_dof, 10).tobytes())


@functools.lru_cache(maxsize=16)
def _body_constants_of(inertials: bytes) -> tuple[np.ndarray, np.ndarray]:
    pis = np.frombuffer(inertials).reshape(-1, 10)
    n = pis.shape[0]
    wrench = body_wrench_maps(pis)
    mass, h = pis[:, 0], pis[:, 1:4]
    inertia = pis[:, [4, 5, 6, 5, 7, 8, 6, 8, 9]].reshape(n, 3, 3)
    h_cross = np.zeros((n, 3, 3))  # [h]×, so that [h]× v = h × v
    h_cross[:, 0, 1], h_cross[:, 0, 2], h_cross[:, 1, 2] = -h[:, 2], h[:, 1], -h[:, 0]
    h_cross -= h_cross.transpose(0, 2, 1)
    spatial = np.zeros((n, 3, 2, 3, 2))  # [body, axis, angular/linear, axis, angular/linear]
    # Angular momentum about the origin I ω + h × v; linear momentum m v − h × ω.
    spatial[:, :, 0, :, 0] = inertia
    spatial[:, :, 0, :, 1] = h_cross
    spatial[:, :, 1, :, 0] = -h_cross
    spatial[:, :, 1, :, 1] = mass[:, None, None] * np.eye(3)
    wrench.flags.writeable = False  # shared by every call with these parameters
    spatial.flags.writeable = False
    return wrench, spatial.reshape(n, 6, 6)


def _body_jacobian_terms(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rigid-body τ (N, n) and B (N, n, n) from body-frame twists: τᵢ = Σⱼ Zᵢⱼ·Wⱼ, B = Σⱼ Zⱼᵀ Mⱼ Zⱼ.

    Wⱼ is body j's wrench (gravity included) and Mⱼ its spatial inertia, both in its own frame;
    Zᵢⱼ is joint i's unit twist in that frame (zero unless joint i carries body j).
    """
    n, n_samples = model.n_dof, q.shape[0]
    wrench, spatial = _body_constants(model)
    key = fingerprint(model)
    tau = np.empty((n_samples, n))
    inertia = np.empty((n_samples, n, n))
    for start in range(0, n_samples, _BLOCK):
        stop = min(start + _BLOCK, n_samples)
        m = stop - start
        with _RECURSIONS.take((key, m), functools.partial(BodyRecursion, model, m)) as recursion:
            recursion.run(q[start:stop], qd[start:stop], qdd[start:stop])
            tau[start:stop] = recursion.joint_torques(wrench)
            twists = recursion.sample_twists()  # copied out: the buffers go back to the cache
        per_body = np.matmul(twists.transpose(0, 1, 3, 2), np.matmul(spatial, twists))  # (m, n, n, n)
        block = per_body.sum(axis=1)
        np.add(block, block.transpose(0, 2, 1), out=inertia[start:stop])
        inertia[start:stop] *= 0.5  # exactly symmetric, as the composite-body algorithm's
    return tau, inertia


def forward_dynamics(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, *, coulomb_eps: float | None = None
) -> np.ndarray:
    """q̈ = (B + B_m)⁻¹ (τ − c − g − friction), by a linear solve with the full matrix; shape (N, n)."""
    inertia, bias = dynamics_terms(model, q, qd, coulomb_eps=coulomb_eps)
    rhs = as_batch(tau, model.n_dof, "tau") - bias
    return np.linalg.solve(inertia, rhs[..., None])[..., 0]
