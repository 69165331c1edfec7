"""The body-frame forward recursion, recorded once per robot as a `Tape` and replayed on blocks.

`BodyRecursion` runs the recursion over a robot's joints for fixed-size blocks of samples,
extended with every joint's unit twist in every body frame it carries: the regressor and the
simulator's dynamics terms are built on it. `wrench_map` is the constant map from a body's motion
features to its wrench, and `fingerprint` the key under which recorded programs are kept.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np
from dynid.pipeline.dynamics.tape import Scalar, Tape
from dynid.pipeline.model.robot import Joint, JointKind, RobotModel


def _snap(value: float) -> float:
    # URDF rpy of ±π/2 leaves 6e-17 where the rotation has an exact 0 (and 1 - 1e-16 for 1):
    # snapping them lets the recorded recursion skip the term; the geometry changes by less than 1e-15.
    for exact in (0.0, 1.0, -1.0):
        if abs(value - exact) < 1e-15:
            return exact
    return value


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
        src: Sequence[Scalar],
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

    def sample_twists(self) -> np.ndarray:
        """The twists as [sample, body j, coordinate, joint i], copied out of the buffers."""
        n, m = self.n, self.m
        return self.twists.reshape(n, 6, n, m).transpose(3, 0, 1, 2).copy()

    def joint_torques(self, wrench: np.ndarray) -> np.ndarray:
        """τ (m, n) of the last `run`: τᵢ = Σⱼ Zᵢⱼ · Wⱼ, body j's wrench Wⱼ = bⱼᵀ wrench[j] from its
        features bⱼ and its map wrench[j] (n, 12, 6) (`body_wrench_maps`)."""
        n, m = self.n, self.m
        body_wrench = np.matmul(wrench.transpose(0, 2, 1), self.features)  # (n, 6, m)
        # One contraction over (body, coordinate) on the buffers as they lie (Zᵢⱼ is zero where
        # joint i does not carry body j): 8× faster than a batched product of per-sample copies.
        return np.einsum("kim,km->mi", self.twists.reshape(n * 6, n, m), body_wrench.reshape(n * 6, m))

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
                    terms: list[tuple[float, Scalar] | tuple[float, Scalar, Scalar]] = [
                        (1.0, zp[r, 1]),
                        (1.0, zp[k1, 0], d[k2]),
                        (-1.0, zp[k2, 0], d[k1]),
                    ]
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


_WRENCH_MAP = wrench_map()


def body_wrench_maps(inertials: np.ndarray) -> np.ndarray:
    """Per body, the map (n, 12, 6) from its features to its wrench (W = bᵀ H) under its 10
    parameters `inertials` (n, 10) (any values: a physical body or identified ones)."""
    return np.einsum("fcr,jc->jfr", _WRENCH_MAP, np.asarray(inertials, dtype=float).reshape(-1, 10))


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
