"""Exact derivatives of dynid's own dynamics, and frame Jacobians.

`torque_derivatives` differentiates the recursive Newton–Euler torque of
`dynid.pipeline.dynamics.equations` by complex step (Squire & Trapp, SIAM Review 1998;
Martins, Sturdza & Alonso, ACM TOMS 2003): for a real-analytic f, f'(x) = Im f(x + i h)/h + O(h²),
with no subtractive cancellation, so h = 1e-30 gives the derivative to round-off. The same code
that `identify` fits and `simulate` integrates is evaluated on complex arrays; nothing is
re-derived by hand and no step size has to be tuned.

For τ(q, q̇, q̈) = B(q) q̈ + c(q, q̇) + g(q) (Siciliano et al. §7.5, linearization along a
trajectory)::

    ∂τ/∂q  = G + C₁ + Σᵢ (∂bᵢ/∂q) q̈ eᵢᵀ = D,        ∂τ/∂q̇ = C₂,

and at rest (q̇ = q̈ = 0) ∂τ/∂q = G = ∂g/∂q.

`frame_kinematics` gives the geometric Jacobian of a body frame's origin, linear rows first, in
base-aligned axes, and J̇ q̇ (the frame's acceleration at q̈ = 0), from the Newton–Euler forward
recursion: the columns are the frame's velocities for unit joint rates. A frame is a body's (by
its link or joint name) or a fixed frame of the robot file (`RobotModel.frames`: tool0, flange,
TCP), which moves with its body at a constant pose in it (`resolve_frame`, `FrameRef`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.dynamics.equations import _rnea
from dynid.pipeline.dynamics.kinematics import (
    as_batch,
    body_states,
    joint_transforms,
    rotate,
    world_placements,
)
from dynid.pipeline.model.robot import RobotModel

COMPLEX_STEP = 1e-30
"""The complex step h: the O(h²) error is far below round-off of any torque."""

_CHUNK = 256
"""Samples per complex evaluation (each carries n perturbed copies): bounds memory."""


def _tree(model: RobotModel) -> tuple[RobotModel, np.ndarray]:
    """The model to evaluate (the spanning tree of a closed chain) and T (identity for a tree)."""
    if model.closure is None:
        return model, np.eye(model.n_dof)
    return model.tree(), np.asarray(model.closure.coupling, dtype=float)


@dataclass(frozen=True)
class TorqueDerivatives:
    """Rigid-body torque and its exact partial derivatives at N states (drives excluded).

    tau : ndarray, shape (N, n)     B q̈ + c + g (N·m or N)
    d_q : ndarray, shape (N, n, n)  ∂τ/∂q, [sample, torque i, coordinate k]
    d_qd : ndarray, shape (N, n, n) ∂τ/∂q̇, same layout
    """

    tau: np.ndarray
    d_q: np.ndarray
    d_qd: np.ndarray


def torque_derivatives(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> TorqueDerivatives:
    """∂τ/∂q and ∂τ/∂q̇ of the rigid-body torque by complex step (module docstring).

    Parameters
    ----------
    q, qd, qdd : array-like, shape (N, n) or (n,)

    Returns
    -------
    TorqueDerivatives
    """
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    tree, coupling = _tree(model)
    th, thd, thdd = q @ coupling.T, qd @ coupling.T, qdd @ coupling.T
    n_samples, b = th.shape
    tau = np.empty((n_samples, n))
    d_q = np.empty((n_samples, n, n))
    d_qd = np.empty((n_samples, n, n))
    step = 1j * COMPLEX_STEP * coupling.T  # row k: the perturbation of θ for a step in q_k
    for start in range(0, n_samples, _CHUNK):
        stop = min(start + _CHUNK, n_samples)
        m = stop - start
        base = [np.repeat(a[start:stop, None, :], n, axis=1).astype(complex) for a in (th, thd, thdd)]
        for which, out in ((0, d_q), (1, d_qd)):
            args = [a.copy() if k == which else a for k, a in enumerate(base)]
            args[which] += step[None]
            flat = [a.reshape(m * n, b) for a in args]
            tau_c = _rnea(tree, joint_transforms(tree, flat[0]), flat[1], flat[2], True) @ coupling
            # [sample, perturbed k, torque i] → [sample, i, k]
            out[start:stop] = (tau_c.imag / COMPLEX_STEP).reshape(m, n, n).transpose(0, 2, 1)
            if which == 0:
                tau[start:stop] = tau_c.real.reshape(m, n, n)[:, 0]
    return TorqueDerivatives(tau=tau, d_q=d_q, d_qd=d_qd)


@dataclass(frozen=True)
class FrameKinematics:
    """A body frame's pose, Jacobian and bias acceleration at N states.

    position : ndarray, shape (N, 3)      origin in the base frame (m)
    rotation : ndarray, shape (N, 3, 3)   axes in the base frame
    jacobian : ndarray, shape (N, 6, n)   rows (v_x, v_y, v_z, ω_x, ω_y, ω_z) of the origin, base-aligned axes
    jdot_qd : ndarray, shape (N, 6)       J̇ q̇: the origin's linear and the frame's angular
                                           acceleration at q̈ = 0, same axes
    """

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray
    jdot_qd: np.ndarray


@dataclass(frozen=True)
class FrameRef:
    """A frame a user named, resolved: its body and its constant pose in that body.

    name : str                       the name as the model spells it (the link's)
    body : int                       index of the body (of the spanning tree for a closed chain)
    transform : ndarray, shape (4, 4) the frame's pose in the body's frame (identity for a body frame)
    """

    name: str
    body: int
    transform: np.ndarray


def frame_names(model: RobotModel) -> tuple[str, ...]:
    """Names a frame can be chosen by: each body's link name (or its joint's name), then the fixed
    frames attached to a moving body (frames fixed to the base never move and are left out)."""
    tree, _ = _tree(model)
    bodies = tuple(j.child_link or j.name for j in tree.joints)
    return bodies + tuple(f.name for f in model.frames if f.body >= 0)


def resolve_frame(model: RobotModel, frame: str | None) -> FrameRef:
    """The body and pose of a frame named by link, joint or fixed-frame name; None → the last body.

    Raises
    ------
    KeyError
        The name is none of `frame_names` (a frame fixed to the base included).
    """
    tree, _ = _tree(model)
    if frame is None:
        last = tree.joints[-1]
        return FrameRef(last.child_link or last.name, tree.n_dof - 1, np.eye(4))
    for k, joint in enumerate(tree.joints):
        if frame in (joint.child_link, joint.name):
            return FrameRef(joint.child_link or joint.name, k, np.eye(4))
    for fixed in model.frames:
        if fixed.name == frame and fixed.body >= 0:
            return FrameRef(fixed.name, fixed.body, np.asarray(fixed.transform, dtype=float))
    raise KeyError(frame)


def frame_index(model: RobotModel, frame: str | None) -> int:
    """Index of the body a frame moves with (by link, joint or fixed-frame name); None → the last body.

    Raises
    ------
    KeyError
        The name is none of `frame_names`.
    """
    return resolve_frame(model, frame).body


def frame_kinematics(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    body: int,
    point: np.ndarray | None = None,
    *,
    transform: np.ndarray | None = None,
) -> FrameKinematics:
    """Pose, geometric Jacobian and J̇ q̇ of body `body`'s frame (see `FrameKinematics`).

    Parameters
    ----------
    q, qd : array-like, shape (N, n) or (n,)
    body : int
        Index of the body (of the spanning tree for a closed chain), e.g. from `frame_index`.
    point : array-like, shape (3,), optional
        A point fixed in the frame, in its axes (m): the frame is moved there (same axes), so
        `position`, the linear rows and J̇ q̇ are the point's.
    transform : array-like, shape (4, 4), optional
        A frame fixed in the body, by its pose there (a `FrameRef.transform`): `rotation` is that
        frame's axes and `point` is read in them. The Jacobian's rows are base-aligned, so the
        frame's axes change only `rotation`; its origin moves the linear rows as a point does.
    """
    if transform is not None:
        fixed = np.asarray(transform, dtype=float).reshape(4, 4)
        local = np.zeros(3) if point is None else np.asarray(point, dtype=float).reshape(3)
        kin = frame_kinematics(model, q, qd, body, fixed[:3, :3] @ local + fixed[:3, 3])
        return FrameKinematics(kin.position, kin.rotation @ fixed[:3, :3], kin.jacobian, kin.jdot_qd)
    n = model.n_dof
    q, qd = as_batch(q, n, "q"), as_batch(qd, n, "qd")
    tree, coupling = _tree(model)
    th, thd = q @ coupling.T, qd @ coupling.T
    n_samples = th.shape[0]
    motion = joint_transforms(tree, th)
    rot_w, pos_w = world_placements(tree, motion)
    rot = rot_w[:, body]
    # Columns: the frame's velocity for a unit rate of each independent coordinate (θ̇ = T eₖ).
    rep = np.repeat(np.arange(n_samples), n)
    unit = np.tile(coupling.T, (n_samples, 1))
    motion_rep = joint_transforms(tree, th[rep])
    states = body_states(tree, motion_rep, unit, np.zeros_like(unit), gravity=False)
    rot_rep = rot[rep]
    v = rotate(rot_rep, states.vel[:, body]).reshape(n_samples, n, 3)
    w = rotate(rot_rep, states.omega[:, body]).reshape(n_samples, n, 3)
    jac = np.concatenate([v, w], axis=2).transpose(0, 2, 1)
    bias = body_states(tree, motion, thd, np.zeros_like(thd), gravity=False)
    acc = rotate(rot, bias.acc[:, body])
    omega_dot = rotate(rot, bias.omega_dot[:, body])
    position = pos_w[:, body]
    if point is not None:
        # Rigid-body transport: v_p = v_o + ω × r, a_p = a_o + ω̇ × r + ω × (ω × r), r = R p.
        r = rotate(rot, np.broadcast_to(np.asarray(point, dtype=float), (n_samples, 3)))
        position = position + r
        jac[:, :3] += np.cross(jac[:, 3:].transpose(0, 2, 1), r[:, None, :]).transpose(0, 2, 1)
        omega = rotate(rot, bias.omega[:, body])
        acc = acc + np.cross(omega_dot, r) + np.cross(omega, np.cross(omega, r))
    jdot = np.concatenate([acc, omega_dot], axis=1)
    return FrameKinematics(position=position, rotation=rot, jacobian=jac, jdot_qd=jdot)
