"""Batched kinematics of a `RobotModel`: body poses, velocities and accelerations.

Everything here is vectorized over samples: arrays have a leading axis N and the only
Python loop runs over the joints (in topological order). Each body's velocity and
acceleration are expressed in its own body frame; the base "accelerates" with −gravity
so that gravity enters every body's acceleration (the usual Newton–Euler trick).

`BodyRecursion` is the same forward recursion for fixed-size blocks of samples, recorded
once per model as a `Tape` of numpy calls (sample index last, constants folded), and
extended with every joint's unit twist in every body frame it carries: the regressor and
the simulator's dynamics terms are built on it.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from dynid.pipeline.model.robot import Joint, JointKind, RobotModel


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
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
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
    out = np.empty((angle.shape[0], 3, 3))
    outer = np.outer(axis, axis)
    # R = cos·1 + sin·[a]× + (1 − cos)·a aᵀ, entry by entry to avoid (N, 3, 3) temporaries.
    for r in range(3):
        for col in range(3):
            base = outer[r, col]
            out[:, r, col] = base + (float(r == col) - base) * c + k[r, col] * s
    return out


@dataclass(frozen=True)
class JointMotion:
    """Relative placement of each body in its parent body's frame (lists of length n).

    rot[j] : (N, 3, 3) rotation of body j's frame in its parent's frame
    pos[j] : (N, 3) position of body j's origin in its parent's frame
    """

    rot: list[np.ndarray]
    pos: list[np.ndarray]


def joint_motion(model: RobotModel, q: np.ndarray) -> JointMotion:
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
    return JointMotion(rots, poss)


def forward_kinematics(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Pose of every body frame in the base frame.

    Parameters
    ----------
    q : array-like, shape (N, n) or (n,)

    Returns
    -------
    ndarray, shape (N, n, 4, 4)
        Homogeneous transforms base → body j.
    """
    q = as_batch(q, model.n_dof, "q")
    rot_w, pos_w = world_placements(model, joint_motion(model, q))
    out = np.zeros((q.shape[0], model.n_dof, 4, 4))
    out[:, :, :3, :3] = rot_w
    out[:, :, :3, 3] = pos_w
    out[:, :, 3, 3] = 1.0
    return out


def world_placements(model: RobotModel, motion: JointMotion) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (N, n, 3, 3) and origins (N, n, 3) of every body from relative motions."""
    n_samples = motion.rot[0].shape[0] if model.n_dof else 0
    rot_w = np.empty((n_samples, model.n_dof, 3, 3))
    pos_w = np.empty((n_samples, model.n_dof, 3))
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
    motion: JointMotion,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    gravity: bool = True,
) -> BodyStates:
    """Forward Newton–Euler recursion: body velocities and accelerations in body frames."""
    n_samples = qd.shape[0]
    n = model.n_dof
    omega = np.empty((n_samples, n, 3))
    omega_dot = np.empty((n_samples, n, 3))
    vel = np.empty((n_samples, n, 3))
    acc = np.empty((n_samples, n, 3))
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


T = TypeVar("T")

Scalar = float | np.ndarray
"""A matrix entry that is either a constant or one value per sample."""


def _snap(value: float) -> float:
    # URDF rpy of ±π/2 leaves 6e-17 where the rotation has an exact 0 (and 1 - 1e-16 for 1):
    # snapping them lets the recorded recursion skip the term; the geometry changes by less than 1e-15.
    for exact in (0.0, 1.0, -1.0):
        if abs(value - exact) < 1e-15:
            return exact
    return value


# --- Recorded body-frame recursion -----------------------------------------------------------
#
# For blocks of a few hundred samples, numpy's per-call cost (~0.5 µs) is as large as the
# arithmetic, and the recursion over joints is a long chain of small operations whose shape
# never changes. So it is recorded once per model and block size as a `Tape` of numpy calls on
# preallocated buffers, with the model's exact zeros and unit factors folded away while
# recording, and replayed for every block.
class Tape:
    """A straight-line program of numpy calls on fixed buffers, recorded once and replayed.

    Parameters
    ----------
    temps : ndarray, shape (k, m)
        Scratch rows handed out by `temp` (one block of m samples each) until `release_temps`.

    Values while recording are `Scalar`: a Python float is a constant known at recording time
    (it costs nothing at replay), an array is a buffer filled at replay.
    """

    def __init__(self, temps: np.ndarray) -> None:
        self.steps: list[tuple[object, tuple[object, ...]]] = []
        self._temps = temps
        self._next = 0

    def run(self) -> None:
        """Replay every recorded call."""
        for func, args in self.steps:
            func(*args)  # type: ignore[operator]

    def emit(self, func: object, *args: object) -> None:
        """Record `func(*args)` (numpy ufuncs take their output as the last positional argument)."""
        self.steps.append((func, args))

    def temp(self) -> np.ndarray:
        """A scratch row, valid until `release_temps`."""
        if self._next == self._temps.shape[0]:
            raise RuntimeError("tape scratch exhausted")  # a recording bug, not a user error
        row = self._temps[self._next]
        self._next += 1
        return row

    def release_temps(self) -> None:
        """Make every scratch row available again: later steps may overwrite what temps held."""
        self._next = 0

    def lin(
        self,
        terms: list[tuple[float, Scalar] | tuple[float, Scalar, Scalar]],
        out: np.ndarray | None = None,
        scratch: np.ndarray | None = None,
    ) -> Scalar:
        """Record Σ coef·x·factor over `terms` ((coef, x) or (coef, x, factor)) with few calls.

        Constant parts are summed now; unit coefficients become add/subtract; the first product
        is computed straight into the result. The result goes to `out` if given (which may be
        the first term's own buffer, for accumulation), else to a temp, else, for a lone unit
        term, it is that term itself. Later non-trivial products use `scratch` (default: a temp).
        """
        const = 0.0
        arrays: list[tuple[float, np.ndarray, np.ndarray | None]] = []
        for term in terms:
            coef, x = term[0], term[1]
            factor = term[2] if len(term) > 2 else 1.0  # type: ignore[misc]
            if isinstance(factor, float):
                coef, factor = coef * factor, None
            if isinstance(x, float):
                if factor is None:
                    const += coef * x
                    continue
                coef, x, factor = coef * x, factor, None
            if coef != 0.0:
                arrays.append((coef, x, factor))
        if not arrays:
            if out is None:
                return const
            self.emit(out.fill, const)
            return out
        if out is None and const == 0.0 and len(arrays) == 1 and arrays[0][0] == 1.0 and arrays[0][2] is None:
            return arrays[0][1]
        if out is None or out.shape == self._temps.shape[1:]:
            arrays = self._group(arrays)
        arrays.sort(key=lambda t: t[0] < 0)  # stable: an accumulated `out` given first stays first
        negate = arrays[0][0] < 0
        if negate:  # all terms negative: sum their magnitudes, then flip once
            arrays = [(-c, x, f) for c, x, f in arrays]
            const = -const
        dst = out if out is not None else self.temp()
        pending: np.ndarray | None = None  # a plain first term, added to the second in one call
        written = False
        for coef, x, factor in arrays:
            operand = x
            if factor is not None or abs(coef) != 1.0:
                if not written and pending is None:
                    operand = dst
                else:
                    operand = self.temp() if scratch is None else scratch
                self.emit(np.multiply, x, abs(coef) if factor is None else factor, operand)
                if factor is not None and abs(coef) != 1.0:
                    self.emit(np.multiply, operand, abs(coef), operand)
            if written:
                self.emit(np.add if coef > 0 else np.subtract, dst, operand, dst)
            elif pending is not None:
                self.emit(np.add if coef > 0 else np.subtract, pending, operand, dst)
                pending, written = None, True
            elif operand is dst:
                written = True
            else:
                pending = operand
        if pending is not None:
            self.emit(np.copyto, dst, pending)
        if const != 0.0:
            self.emit(np.add, dst, const, dst)
        if negate:
            self.emit(np.negative, dst, dst)
        return dst

    def _group(
        self, arrays: list[tuple[float, np.ndarray, np.ndarray | None]]
    ) -> list[tuple[float, np.ndarray, np.ndarray | None]]:
        """Fold plain terms sharing a non-unit |coef| into one: c·x + c·y costs 3 calls, not 4."""
        groups: dict[float, list[tuple[float, np.ndarray]]] = {}
        for coef, x, factor in arrays:
            if factor is None and abs(coef) != 1.0:
                groups.setdefault(abs(coef), []).append((coef, x))
        folded = []
        for coef, x, factor in arrays:
            members = groups.get(abs(coef), []) if factor is None else []
            if len(members) < 2:
                folded.append((coef, x, factor))
            elif members[0][1] is x:  # the group's first member stands for all of them
                sign = 1.0 if coef > 0 else -1.0
                total = self.lin([(sign * c / abs(c), y) for c, y in members])
                folded.append((coef, total, None))  # type: ignore[arg-type]
        return folded

    def mul(self, a: Scalar, b: Scalar, out: np.ndarray | None = None) -> Scalar:
        """Record a·b."""
        return self.lin([(1.0, a, b)], out)

    @staticmethod
    def cross_terms(a: list[Scalar], b: list[Scalar]) -> list[list[tuple[float, Scalar, Scalar]]]:
        """a × b as `lin` terms per component (nothing recorded: the caller sums them in)."""
        return [
            [(1.0, a[1], b[2]), (-1.0, a[2], b[1])],
            [(1.0, a[2], b[0]), (-1.0, a[0], b[2])],
            [(1.0, a[0], b[1]), (-1.0, a[1], b[0])],
        ]


class JointStep:
    """The constant part of one joint's parent → child transform, prepared for recording.

    The child frame's rotation in the parent frame is R = r0·Rot(e, q) (revolute) or r0
    (prismatic); its origin is at d = p0 (+ r0·e·q when prismatic). Vectors move into the child
    frame by Rᵀ = Rot(e, q)ᵀ r0ᵀ, applied in that order: r0ᵀ is nearly always a signed
    permutation (URDF rpy in multiples of π/2), which costs nothing once folded, and Rot(e, q)ᵀ
    about a coordinate axis touches two components with cos q and sin q.
    """

    def __init__(self, joint: Joint) -> None:
        self.revolute = joint.kind is JointKind.REVOLUTE
        self.parent = joint.parent
        axis = np.array([_snap(float(v)) for v in joint.axis])
        self.axis = [float(v) for v in axis]
        r0 = np.array([[_snap(float(v)) for v in row] for row in joint.origin[:3, :3]])
        self.offset = [float(v) for v in joint.origin[:3, 3]]
        self.slide = [_snap(float(v)) for v in r0 @ axis]  # d's rate with q (prismatic)
        self.r0t = [[float(v) for v in row] for row in r0.T]
        outer = np.outer(axis, axis)
        skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        # Rot(e, q)ᵀ = e eᵀ + cos q (1 − e eᵀ) − sin q [e]×, as one matrix per factor (1, cos, sin).
        if self.revolute:
            factors = (outer, np.eye(3) - outer, -skew)
        else:
            factors = (np.eye(3), np.zeros((3, 3)), np.zeros((3, 3)))
        self.rot_t = [[[_snap(float(v)) for v in row] for row in mat] for mat in factors]

    def lever(self, tape: Tape, q: np.ndarray) -> list[Scalar]:
        """Record d, the child origin in the parent frame."""
        if self.revolute:
            return list(self.offset)
        return [tape.lin([(1.0, self.offset[k]), (self.slide[k], q)]) for k in range(3)]

    def rotate(
        self,
        tape: Tape,
        src: list[Scalar],
        trig: tuple[Scalar, Scalar, Scalar],
        dst: list[np.ndarray],
        spare: list[np.ndarray],
    ) -> None:
        """Record dst = Rᵀ src, component by component.

        src and dst are 3 components (arrays of one shape, or constants for src); trig is
        (1.0, cos q, sin q) with (m,) arrays that broadcast over them; spare holds at least 9
        buffers shaped like a component of dst.
        """
        # y = r0ᵀ x as linear forms; a single (signed) term stays an alias of x.
        forms: list[list[tuple[float, Scalar]]] = []
        for r, row in enumerate(self.r0t):
            terms: list[tuple[float, Scalar]] = [(c, src[k]) for k, c in enumerate(row) if c != 0.0]
            if len(terms) > 1 and not all(isinstance(x, float) for _, x in terms):
                terms = [(1.0, tape.lin(terms, spare[r], spare[3]))]
            forms.append(terms)
        for r in range(3):
            parts: list[tuple[float, Scalar] | tuple[float, Scalar, Scalar]] = []
            free = iter(spare[4:])
            for f, mat in enumerate(self.rot_t):
                form = [(coef * c, x) for k, c in enumerate(mat[r]) if c != 0.0 for coef, x in forms[k]]
                if not form:
                    continue
                if f == 0:
                    parts.extend(form)
                elif len(form) == 1:
                    parts.append((form[0][0], form[0][1], trig[f]))
                else:
                    if all(isinstance(x, float) for _, x in form):
                        parts.append((1.0, tape.lin(form), trig[f]))
                    else:
                        parts.append((1.0, tape.lin(form, next(free), next(free)), trig[f]))
            tape.lin(parts, dst[r], next(free))


FEATURES: tuple[str, ...] = ("ax", "ay", "az", "dx", "dy", "dz", "wxy", "wxz", "wyz", "wxx", "wyy", "wzz")
"""The 12 features of a body's motion in its own frame, in `BodyRecursion.features` order:
a − g (ax, ay, az), ω̇ (dx, dy, dz), ω_x ω_y, ω_x ω_z, ω_y ω_z, ω_x², ω_y², ω_z². A body's
wrench is linear in them for fixed inertial parameters, and bilinear in them and the parameters."""

_ACC, _WD, _W01, _W02, _W12, _W00, _W11, _W22 = 0, 3, 6, 7, 8, 9, 10, 11


class BodyRecursion:
    """The forward recursion over a robot's joints for blocks of exactly m samples, recorded once.

    After `run(q, qd, qdd)` (each (m, n)), the buffers hold, with the sample index last:

    kin : (n, 3, 3, m)
        ω, ω̇ and a − g of every body in its own frame, as [body, axis, quantity].
    features : (n, 12, m)
        `FEATURES` of every body.
    twists : (n, 3, 2, n, m)
        Zᵢⱼ, the unit twist of joint i expressed in body j's frame (angular part; linear
        velocity of the point at j's origin), as [j, axis, angular/linear, i]; zero unless
        joint i carries body j. Joint i's torque is Σⱼ Zᵢⱼ · Wⱼ for body wrenches Wⱼ (moment
        about j's origin; force) in frame j, and the mass matrix is Σⱼ Zⱼᵀ Mⱼ Zⱼ.

    Twists depend on q only, features on q, q̇, q̈ and gravity.
    """

    def __init__(self, model: RobotModel, m: int) -> None:
        n = model.n_dof
        self.n, self.m = n, m
        steps = [JointStep(joint) for joint in model.joints]
        self.q, self.qd, self.qdd = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
        self.cos, self.sin = np.empty((n, m)), np.empty((n, m))
        self.kin = np.zeros((n, 3, 3, m))
        self.twists = np.zeros((n, 3, 2, n, m))
        for j, step in enumerate(steps):
            # Zⱼⱼ: the joint's own axis, through the body origin.
            self.twists[j, :, 0 if step.revolute else 1, j] = np.array(step.axis)[:, None]
        self.features = np.zeros((n, 12, m))
        self.first = list(range(n))  # rows first[j]..j of twists[j] can be non-zero
        self.tape = Tape(np.empty((48, m)))
        self._record(model, steps)

    def run(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
        """Compute every buffer for samples q, qd, qdd, each (m, n) (sample-major)."""
        np.copyto(self.q, q.T)
        np.copyto(self.qd, qd.T)
        np.copyto(self.qdd, qdd.T)
        self.tape.run()

    def _record(self, model: RobotModel, steps: list[JointStep]) -> None:
        tape, n, m = self.tape, self.n, self.m
        moved_in = np.empty((3, 3, m))  # ω, ω̇ and a of the parent, at the child origin
        ancestors = np.empty((3, 2, n, m))  # the parent's twists, moved to the child origin
        spare = np.empty((9, 2 * n * m))
        tape.emit(np.cos, self.q, self.cos)
        tape.emit(np.sin, self.q, self.sin)
        first = self.first  # first[j]: the root of j's branch; rows first[j]..j hold Zᵢⱼ
        for j, step in enumerate(steps):
            tape.release_temps()
            kin = self.kin[j]
            trig = (1.0, self.cos[j], self.sin[j]) if step.revolute else (1.0, 0.0, 0.0)
            d = step.lever(tape, self.q[j])
            e_qd = [tape.mul(step.axis[k], self.qd[j]) for k in range(3)]
            e_qdd = [tape.mul(step.axis[k], self.qdd[j]) for k in range(3)]
            p = step.parent
            if p < 0:
                # The base does not move and "accelerates" with −g.
                rows = [spare[s, :m] for s in range(9)]
                base_acc = [float(-g) for g in model.gravity]
                step.rotate(tape, base_acc, trig, [kin[k, 2] for k in range(3)], rows)
                w_in: list[Scalar] = [0.0, 0.0, 0.0]
                tape.emit(kin[:, 0:2].fill, 0.0)
            else:
                first[j] = first[p]
                parent = self.kin[p]
                xy, xz, yz, xx, yy, zz = (self.features[p, i] for i in (_W01, _W02, _W12, _W00, _W11, _W22))
                # a_p + ω̇ × d + ω × (ω × d), the last from the parent's products ωₖωₗ.
                spin = [
                    [(-1.0, yy, d[0]), (-1.0, zz, d[0]), (1.0, xy, d[1]), (1.0, xz, d[2])],
                    [(1.0, xy, d[0]), (-1.0, xx, d[1]), (-1.0, zz, d[1]), (1.0, yz, d[2])],
                    [(1.0, xz, d[0]), (1.0, yz, d[1]), (-1.0, xx, d[2]), (-1.0, yy, d[2])],
                ]
                turn = tape.cross_terms([parent[k, 1] for k in range(3)], d)
                for k in range(3):
                    tape.lin([(1.0, parent[k, 2]), *turn[k], *spin[k]], moved_in[k, 2])
                tape.emit(np.copyto, moved_in[:, 0:2], parent[:, 0:2])
                rows = [spare[s, : 3 * m].reshape(3, m) for s in range(9)]
                step.rotate(tape, list(moved_in), trig, list(kin), rows)
                # The ancestors' twists (u, v) become (u, v + u × d) at the child origin, then turn.
                lo, count = first[j], p + 1 - first[p]
                zp = self.twists[p][:, :, lo : p + 1]
                z_in = ancestors[:, :, :count]
                tape.emit(np.copyto, z_in[:, 0], zp[:, 0])
                scratch = spare[0, : count * m].reshape(count, m)
                for r in range(3):
                    k1, k2 = (r + 1) % 3, (r + 2) % 3
                    terms = [(1.0, zp[r, 1]), (1.0, zp[k1, 0], d[k2]), (-1.0, zp[k2, 0], d[k1])]
                    tape.lin(terms, z_in[r, 1], scratch)
                rows = [spare[s, : 2 * count * m].reshape(2, count, m) for s in range(9)]
                step.rotate(tape, list(z_in), trig, list(self.twists[j][:, :, lo : p + 1]), rows)
                w_in = [kin[k, 0] for k in range(3)]
            # The joint's own motion (after the parent's has been moved in).
            w_x_e = tape.cross_terms(w_in, e_qd)
            if step.revolute:
                for k in range(3):
                    tape.lin([(1.0, kin[k, 1]), (1.0, e_qdd[k]), *w_x_e[k]], kin[k, 1])
                for k in range(3):
                    tape.lin([(1.0, kin[k, 0]), (1.0, e_qd[k])], kin[k, 0])
            else:
                for k in range(3):
                    coriolis = [(2.0 * c, x, y) for c, x, y in w_x_e[k]]
                    tape.lin([(1.0, kin[k, 2]), (1.0, e_qdd[k]), *coriolis], kin[k, 2])
            b, w = self.features[j], kin[:, 0]
            tape.emit(np.copyto, b[_ACC : _ACC + 3], kin[:, 2])
            tape.emit(np.copyto, b[_WD : _WD + 3], kin[:, 1])
            tape.emit(np.multiply, w[0], w[1], b[_W01])
            tape.emit(np.multiply, w[0], w[2], b[_W02])
            tape.emit(np.multiply, w[1], w[2], b[_W12])
            tape.emit(np.multiply, w, w, b[_W00 : _W22 + 1])


# Aⱼ: the coefficient of each twist coordinate in each parameter's column of Yᵢⱼ = Zᵢⱼᵀ Aⱼ.
# With u, v the angular and linear parts of the twist and ω, ω̇, a in the body frame:
#   m: v·a;  (mx, my, mz): a × u + Kᵀv, K = [ω̇]× + [ω]×²;  inertia: uᵀ(L(ω̇) + [ω]× L(ω)),
# where I ω = L(ω) (Ixx, Ixy, Ixz, Iyy, Iyz, Izz). Columns: m mx my mz Ixx Ixy Ixz Iyy Iyz Izz.
_BODY_MATRIX = {
    "ux": ("", "", "az", "-ay", "dx", "dy -wxz", "dz +wxy", "-wyz", "wyy -wzz", "wyz"),
    "uy": ("", "-az", "", "ax", "wxz", "dx +wyz", "wzz -wxx", "dy", "dz -wxy", "-wxz"),
    "uz": ("", "ay", "-ax", "", "-wxy", "wxx -wyy", "dx -wyz", "wxy", "dy +wxz", "dz"),
    "vx": ("ax", "-wyy -wzz", "wxy -dz", "wxz +dy", "", "", "", "", "", ""),
    "vy": ("ay", "wxy +dz", "-wxx -wzz", "wyz -dx", "", "", "", "", "", ""),
    "vz": ("az", "wxz -dy", "wyz +dx", "-wxx -wyy", "", "", "", "", "", ""),
}


def wrench_map() -> np.ndarray:
    """G, shape (12, 10, 6): body j's Aⱼᵀ = Σ_f b_f G[f] for its features b (see `FEATURES`).

    Aⱼ (6 twist coordinates × 10 standard parameters) maps body j's parameters to its wrench in
    its frame, in the coordinates dual to the twists: twist coordinate r = 2·k + 0 is the
    angular part along axis k, 2·k + 1 the linear part (the order of `BodyRecursion.twists`).
    So Zᵀ Aⱼ are the regressor columns of body j for a twist Z, and Aⱼ πⱼ is its wrench.
    """
    g = np.zeros((12, 10, 3, 2))
    for row, entries in _BODY_MATRIX.items():
        axis, part = "xyz".index(row[1]), "uv".index(row[0])
        for param, entry in enumerate(entries):
            for term in entry.split():
                sign = -1.0 if term[0] == "-" else 1.0
                g[FEATURES.index(term.lstrip("+-")), param, axis, part] += sign
    return g.reshape(12, 10, 6)


_FINGERPRINTS: dict[int, tuple[weakref.ref[RobotModel], bytes]] = {}


def fingerprint(model: RobotModel) -> bytes:
    """What a `BodyRecursion` depends on (joint kinds, tree, origins, axes, gravity), as a key.

    Remembered per model object: a simulator asks for it at every step.
    """
    known = _FINGERPRINTS.get(id(model))
    if known is not None and known[0]() is model:
        return known[1]
    parts = [np.asarray(model.gravity, dtype=float).tobytes()]
    for joint in model.joints:
        parts += [joint.kind.value.encode(), str(joint.parent).encode()]
        parts += [np.asarray(joint.origin, float).tobytes(), np.asarray(joint.axis, float).tobytes()]
    key = b"|".join(parts)
    if len(_FINGERPRINTS) > 64:
        _FINGERPRINTS.clear()
    _FINGERPRINTS[id(model)] = (weakref.ref(model), key)
    return key


class ProgramCache(Generic[T]):
    """Recorded programs kept between calls, keyed by (fingerprint, block size).

    `take` lends a program to one user at a time (concurrent users get their own), so the
    buffers of a program are never shared between threads.
    """

    def __init__(self, max_keys: int = 8, per_key: int = 2) -> None:
        self._free: dict[Hashable, list[T]] = {}
        self._lock = threading.Lock()
        self._max_keys, self._per_key = max_keys, per_key

    @contextmanager
    def take(self, key: Hashable, build: Callable[[], T]) -> Iterator[T]:
        """A program for `key`, built by `build()` if none is free, returned to the cache after use."""
        with self._lock:
            free = self._free.get(key)
            program = free.pop() if free else None
        if program is None:
            program = build()
        try:
            yield program
        finally:
            with self._lock:
                if key not in self._free and len(self._free) >= self._max_keys:
                    self._free.pop(next(iter(self._free)))  # the oldest key goes
                free = self._free.setdefault(key, [])
                if len(free) < self._per_key:
                    free.append(program)

    def clear(self) -> None:
        """Drop every kept program (their buffers are freed once no call uses them)."""
        with self._lock:
            self._free.clear()
