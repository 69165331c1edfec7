"""Batched kinematics of a `RobotModel`: body poses, velocities and accelerations.

Everything here is vectorized over samples: arrays have a leading axis N and the only
Python loop runs over the joints (in topological order). Each body's velocity and
acceleration are expressed in its own body frame; the base "accelerates" with −gravity
so that gravity enters every body's acceleration (the usual Newton–Euler trick).

The same recursion recorded for fixed-size blocks is `dynid.pipeline.dynamics.recursion`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.model.robot import JointKind, RobotModel


def as_batch(values: np.ndarray | list[float] | list[list[float]], n: int, label: str) -> np.ndarray:
    """Return `values` as a float64 array of shape (N, n); a single sample (n,) becomes (1, n).

    Raises
    ------
    ValueError
        The last axis is not n long.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n:
        raise ValueError(f"{label} must have shape (N, {n}) or ({n},), got {np.shape(values)}")
    return arr


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (size 3), broadcasting; faster than np.cross for small batches."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def rotate(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """R @ v for batches: rot (..., 3, 3), vec (..., 3)."""
    return np.einsum("...ij,...j->...i", rot, vec)


def rotate_t(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rᵀ @ v for batches: rot (..., 3, 3), vec (..., 3)."""
    return np.einsum("...ji,...j->...i", rot, vec)


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about a fixed unit `axis` by `angle` (N,) (Rodrigues)."""
    k = np.array(
        [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=np.float64
    )
    s = np.sin(angle)
    c = np.cos(angle)
    out = np.empty((angle.shape[0], 3, 3), dtype=np.result_type(angle, np.float64))
    outer = np.outer(axis, axis)
    # R = cos·1 + sin·[a]× + (1 − cos)·a aᵀ, entry by entry to avoid (N, 3, 3) temporaries.
    for r in range(3):
        for col in range(3):
            base = outer[r, col]
            out[:, r, col] = base + (float(r == col) - base) * c + k[r, col] * s
    return out


@dataclass(frozen=True)
class JointTransforms:
    """Relative placement of each body in its parent body's frame (lists of length n).

    rot[j] : (N, 3, 3) rotation of body j's frame in its parent's frame
    pos[j] : (N, 3) position of body j's origin in its parent's frame
    """

    rot: list[np.ndarray]
    pos: list[np.ndarray]


def joint_transforms(model: RobotModel, q: np.ndarray) -> JointTransforms:
    """Relative transforms parent body → child body at joint positions `q` (N, n)."""
    rots: list[np.ndarray] = []
    poss: list[np.ndarray] = []
    n_samples = q.shape[0]
    for j, joint in enumerate(model.joints):
        r0 = joint.origin[:3, :3]
        p0 = joint.origin[:3, 3]
        if joint.kind is JointKind.REVOLUTE:
            rot = r0 @ axis_rotation(joint.axis, q[:, j])
            pos = np.broadcast_to(p0, (n_samples, 3))
        else:
            rot = np.broadcast_to(r0, (n_samples, 3, 3))
            pos = p0 + q[:, j, None] * (r0 @ joint.axis)
        rots.append(rot)
        poss.append(pos)
    return JointTransforms(rots, poss)


def forward_kinematics(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Pose of every body frame in the base frame.

    Parameters
    ----------
    q : array-like, shape (N, n) or (n,)

    Returns
    -------
    ndarray, shape (N, n, 4, 4)
        Homogeneous transforms base → body j (for a closed chain: its b tree bodies, (N, b, 4, 4)).
    """
    q = as_batch(q, model.n_dof, "q")
    if model.closure is not None:
        q, model = q @ np.asarray(model.closure.coupling, dtype=float).T, model.tree()
    rot_w, pos_w = world_placements(model, joint_transforms(model, q))
    out = np.zeros((q.shape[0], model.n_dof, 4, 4))
    out[:, :, :3, :3] = rot_w
    out[:, :, :3, 3] = pos_w
    out[:, :, 3, 3] = 1.0
    return out


def world_placements(model: RobotModel, motion: JointTransforms) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (N, n, 3, 3) and origins (N, n, 3) of every body from relative motions."""
    n_samples = motion.rot[0].shape[0] if model.n_dof else 0
    dtype = np.result_type(*(motion.rot[:1] + motion.pos[:1])) if model.n_dof else np.float64
    rot_w = np.empty((n_samples, model.n_dof, 3, 3), dtype=dtype)
    pos_w = np.empty((n_samples, model.n_dof, 3), dtype=dtype)
    for j, parent in enumerate(model.parents):
        if parent < 0:
            rot_w[:, j] = motion.rot[j]
            pos_w[:, j] = motion.pos[j]
        else:
            rot_w[:, j] = rot_w[:, parent] @ motion.rot[j]
            pos_w[:, j] = pos_w[:, parent] + rotate(rot_w[:, parent], motion.pos[j])
    return rot_w, pos_w


@dataclass(frozen=True)
class BodyStates:
    """Velocity and acceleration of every body in its own frame, shape (N, n, 3) each.

    omega, omega_dot : angular velocity and acceleration
    vel : linear velocity of the body frame origin
    acc : linear acceleration of the origin minus gravity (so gravity loads appear as inertia)
    """

    omega: np.ndarray
    omega_dot: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


def body_states(
    model: RobotModel,
    motion: JointTransforms,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    gravity: bool = True,
) -> BodyStates:
    """Forward Newton–Euler recursion: body velocities and accelerations in body frames."""
    n_samples = qd.shape[0]
    n = model.n_dof
    # complex when differentiated by complex step (dynid.pipeline.dynamics.derivatives)
    dtype = np.result_type(qd, qdd, *(motion.rot[:1] + motion.pos[:1]))
    omega = np.empty((n_samples, n, 3), dtype=dtype)
    omega_dot = np.empty((n_samples, n, 3), dtype=dtype)
    vel = np.empty((n_samples, n, 3), dtype=dtype)
    acc = np.empty((n_samples, n, 3), dtype=dtype)
    base_acc = -np.asarray(model.gravity, dtype=np.float64) if gravity else np.zeros(3)
    zero = np.zeros((n_samples, 3))
    for j, joint in enumerate(model.joints):
        parent = joint.parent
        if parent < 0:
            w_p, wd_p, v_p = zero, zero, zero
            a_p = np.broadcast_to(base_acc, (n_samples, 3))
        else:
            w_p, wd_p, v_p, a_p = omega[:, parent], omega_dot[:, parent], vel[:, parent], acc[:, parent]
        rot, pos = motion.rot[j], motion.pos[j]
        w_in = rotate_t(rot, w_p)
        wd_in = rotate_t(rot, wd_p)
        v_in = rotate_t(rot, v_p + cross(w_p, pos))
        a_in = rotate_t(rot, a_p + cross(wd_p, pos) + cross(w_p, cross(w_p, pos)))
        axis_qd = joint.axis * qd[:, j, None]
        axis_qdd = joint.axis * qdd[:, j, None]
        if joint.kind is JointKind.REVOLUTE:
            omega[:, j] = w_in + axis_qd
            omega_dot[:, j] = wd_in + axis_qdd + cross(w_in, axis_qd)
            vel[:, j] = v_in
            acc[:, j] = a_in
        else:
            omega[:, j] = w_in
            omega_dot[:, j] = wd_in
            vel[:, j] = v_in + axis_qd
            acc[:, j] = a_in + axis_qdd + 2.0 * cross(w_in, axis_qd)
    return BodyStates(omega, omega_dot, vel, acc)
