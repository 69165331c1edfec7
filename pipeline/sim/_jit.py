"""Numba-compiled functions of `dynid.pipeline.sim.kernel` (imported only when numba is installed).

Every per-run (or per-sample) quantity is a flat array with a trailing **lane** axis of L
lanes: entry (i, e, r) of an (n, m, L) quantity is at ``(m·i + e)·L + r``. A lane is one run of
a Monte-Carlo batch (or one sample, for the nominal B(q_d), g(q_d) and the tests). Each
arithmetic step is a loop over the lanes innermost, without calls or branches, so LLVM turns it
into SIMD instructions across runs; the joint recursions stay outside (their structure is the
robot's, the same for every lane). Two things let LLVM do so, measured 3–4× faster per lane:

- L is a compile-time constant: the first argument ``tag`` of every per-lane function is a tuple
  of L zeros, numba compiles one version per tuple length and ``len(tag)`` is a constant in it,
  so the distance between two rows of a quantity is known;
- array arguments are marked ``noalias`` (as numba marks those of its own parallel gufuncs), so
  LLVM needs no overlap checks between the arrays of a loop; without them it gives up ("too
  many memory checks"). Every caller here passes distinct arrays.

sin and cos are written out in plain arithmetic (`sincos`): a call to libm does not vectorize
without a vector math library.

Bit-for-bit: no fast-math flags, so LLVM neither reassociates nor fuses multiply-adds, and a
vectorized lane computes exactly what a scalar one does: a run gives the same bits whatever
its batch, its lane, the lane count and the number of threads. `error_model="numpy"`: a
division by zero gives inf/NaN (caught by the caller's checks) instead of a Python exception,
which would put a branch in every lane loop.

Module-level functions, so numba's on-disk cache (``cache=True``) keeps them between processes.
"""

from typing import TYPE_CHECKING, Any

import numba
import numpy as np

if TYPE_CHECKING:
    from numba.core.compiler import CompilerBase


def _no_alias_pipeline() -> "type[CompilerBase] | None":
    """numba's compiler with the `noalias` flag on (None where this numba has no such flag)."""
    try:
        from numba.core.compiler import Compiler, Flags
    except ImportError:  # pragma: no cover - a numba without the compiler module layout
        return None
    if not hasattr(Flags, "noalias"):  # pragma: no cover
        return None

    class NoAliasCompiler(Compiler):
        def __init__(  # numba's compiler state, passed through unchanged
            self,
            typingctx: object,
            targetctx: object,
            library: object,
            args: object,
            return_type: object,
            flags: Flags,
            locals: object,
        ) -> None:
            flags = flags.copy()
            flags.noalias = True  # type: ignore[misc, assignment]  # not in the stub's Flags; hasattr checked
            super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)

    return NoAliasCompiler


_PIPELINE = _no_alias_pipeline()
# cache, nogil, error_model="numpy" for every function (spelled out: the stub types each keyword);
# no C callback wrapper (nothing takes their address), and none for Python either for the
# functions only compiled code calls (`internal`): less for LLVM to compile (numba's stub has
# neither keyword, hence the dictionaries).
_NO_CFUNC: dict[str, Any] = {"no_cfunc_wrapper": True}
_INTERNAL: dict[str, Any] = {"no_cfunc_wrapper": True, "no_cpython_wrapper": True}
if _PIPELINE is not None:
    jit = numba.njit(pipeline_class=_PIPELINE, cache=True, nogil=True, error_model="numpy", **_NO_CFUNC)
    internal = numba.njit(pipeline_class=_PIPELINE, cache=True, nogil=True, error_model="numpy", **_INTERNAL)
else:  # pragma: no cover
    jit = numba.njit(cache=True, nogil=True, error_model="numpy", **_NO_CFUNC)
    internal = numba.njit(cache=True, nogil=True, error_model="numpy", **_INTERNAL)
# Small functions, the phases of a long kernel (`bias_torque`, `mass_matrix`, `run_block`) and
# `acceleration` are inlined into their caller's numba IR, so the caller compiles to the loops of
# one body (measured: the same time per lane in benchmarks/bench_simulate.py, the same bits).
# Each function compiled on its own is a library that LLVM optimizes and emits, then again inside
# every caller's: measured on an empty cache, the phases compiled on their own took 8.3 s against
# 4.8 s inlined, and `acceleration` inlined (its four calls in `run_block`) 4.8 s against 5.3 s,
# with the kernel 7 % faster. Inlining the rest as well (one body per caller) made LLVM take a
# minute: the leaves (`kinematics`, `bias_torque`, `mass_matrix`, `_drives`, `_solve`) stay apart.
inline = numba.njit(inline="always", cache=True, nogil=True, error_model="numpy", **_NO_CFUNC)


def lane_tag(lanes: int) -> tuple[int, ...]:
    """The `tag` argument that compiles the per-lane functions for `lanes` lanes."""
    return (0,) * lanes


# Rows of the per-body motion `kin` (n + 1, 9, L): ω, α, a (linear acceleration of the origin),
# body frame; row n is the base (ω = α = 0, a = −g), so a root needs no branch.
_W, _AL, _ACC = 0, 3, 6


# sin and cos in plain arithmetic, so the kinematics' lane loop vectorizes (a call to libm's sin
# does not): Cody–Waite reduction by π/2 in three parts (hi with its low 21 bits zero, so k·hi is
# exact for |k| < 2²¹; lo = the rest of the double π/2; the double's own error π/2 − fl(π/2)),
# then Taylor series on |r| ≤ π/4 to r¹⁷ (sin) and r¹⁶ (cos), whose next terms are below 1e-19
# relative; the quadrant picks and signs the pair (Muller, "Elementary Functions", ch. 11).
_PIO2_HI = float(np.array(np.array(np.pi / 2).view(np.int64) & ~np.int64((1 << 21) - 1)).view(np.float64))
_PIO2_LO = np.pi / 2 - _PIO2_HI
_PIO2_TAIL = 6.123233995736766e-17  # π/2 − fl(π/2)
_SIN = tuple((-1.0) ** k / float(np.prod(np.arange(1, 2 * k + 2, dtype=float))) for k in range(1, 9))
_COS = tuple((-1.0) ** k / float(np.prod(np.arange(1, 2 * k + 1, dtype=float))) for k in range(2, 9))


@inline
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) within a few units in the last place for |x| < 2²¹ π/2."""
    k = np.floor(x * (2.0 / np.pi) + 0.5)
    r = ((x - k * _PIO2_HI) - k * _PIO2_LO) - k * _PIO2_TAIL
    z = r * r
    s1, s2, s3, s4, s5, s6, s7, s8 = _SIN
    c2, c3, c4, c5, c6, c7, c8 = _COS
    ps = s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * (s6 + z * (s7 + z * s8))))))
    pc = c2 + z * (c3 + z * (c4 + z * (c5 + z * (c6 + z * (c7 + z * c8)))))
    sr = r + r * z * ps
    cr = 1.0 - 0.5 * z + z * z * pc
    quadrant = k - 4.0 * np.floor(0.25 * k)  # 0, 1, 2, 3
    odd = quadrant == 1.0 or quadrant == 3.0
    sin = cr if odd else sr
    cos = sr if odd else cr
    sin = -sin if quadrant >= 2.0 else sin
    cos = -cos if (quadrant == 1.0 or quadrant == 2.0) else cos
    return sin, cos


# tanh in plain arithmetic, for the same reason: t = expm1(−2|x|) from its Taylor series at
# a = −2|x|/64 (|a| ≤ 0.625 for |x| ≤ 20; terms to a¹⁷, the next below 1e-19 relative), then six
# doublings expm1(2a) = m (m + 2), which keep the relative error within a few ulp (m + 2 is
# well conditioned); tanh |x| = −t / (2 + t). Beyond |x| = 20, tanh rounds to ±1.
_EXPM1 = tuple(1.0 / float(np.prod(np.arange(1, k + 1, dtype=float))) for k in range(2, 18))


@inline
def tanh(x: float) -> float:
    """tanh x within a few units in the last place (NaN stays NaN)."""
    ax = abs(x)
    ax = 20.0 if ax > 20.0 else ax
    a = ax * (-2.0 / 64.0)
    e2, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12, e13, e14, e15, e16, e17 = _EXPM1
    p = e13 + a * (e14 + a * (e15 + a * (e16 + a * e17)))
    p = e8 + a * (e9 + a * (e10 + a * (e11 + a * (e12 + a * p))))
    p = e2 + a * (e3 + a * (e4 + a * (e5 + a * (e6 + a * (e7 + a * p)))))
    m = a + a * a * p
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    t = -m / (2.0 + m)
    return t if x >= 0.0 else -t


@inline
def _cross(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> tuple[float, float, float]:
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@internal
def workspace(tag: tuple[int, ...], n: int) -> tuple[np.ndarray, ...]:
    """The scratch arrays of `acceleration` for n joints and len(tag) lanes."""
    L = len(tag)
    rot = np.empty(n * 9 * L)  # joint rotations, row-major 3×3
    pos = np.empty(n * 3 * L)
    kin = np.zeros((n + 1) * 9 * L)
    fm = np.empty(n * 6 * L)  # force, moment about the origin
    bias = np.empty(n * L)
    comp = np.empty(n * 13 * L)  # composite mass, first moment, inertia (3×3)
    bm = np.empty(n * n * L)
    rhs = np.empty(n * L)
    tmp = np.empty(6 * L)
    ok = np.ones(L, dtype=np.bool_)
    # A body's row computed from another row of the same array goes through `moved` first: a
    # lane loop that reads and writes one array at a distance LLVM cannot bound does not vectorize.
    moved = np.empty(13 * L)
    return rot, pos, kin, fm, bias, comp, bm, rhs, tmp, ok, moved


@internal
def set_base(tag: tuple[int, ...], kin: np.ndarray, gravity: np.ndarray) -> None:
    L = len(tag)
    base = kin.shape[0] - 9 * L
    for a in range(3):
        for r in range(L):
            kin[base + (_W + a) * L + r] = 0.0
            kin[base + (_AL + a) * L + r] = 0.0
            kin[base + (_ACC + a) * L + r] = -gravity[a]


@internal
def kinematics(
    tag: tuple[int, ...],
    q: np.ndarray,
    kind: np.ndarray,
    r0: np.ndarray,
    p0: np.ndarray,
    axis: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
) -> None:
    """Joint rotations and origins (parent frame) of every lane: origin · motion about/along the axis."""
    L = len(tag)
    n = kind.shape[0]
    for j in range(n):
        a00, a01, a02 = r0[j, 0, 0], r0[j, 0, 1], r0[j, 0, 2]
        a10, a11, a12 = r0[j, 1, 0], r0[j, 1, 1], r0[j, 1, 2]
        a20, a21, a22 = r0[j, 2, 0], r0[j, 2, 1], r0[j, 2, 2]
        x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
        qj, rj, pj = j * L, 9 * j * L, 3 * j * L
        if kind[j] == 0:
            p0x, p0y, p0z = p0[j, 0], p0[j, 1], p0[j, 2]
            for r in range(L):
                s, c = sincos(q[qj + r])
                t = 1.0 - c
                # Rodrigues' rotation about the unit axis (x, y, z).
                k00, k01, k02 = c + x * x * t, x * y * t - z * s, x * z * t + y * s
                k10, k11, k12 = y * x * t + z * s, c + y * y * t, y * z * t - x * s
                k20, k21, k22 = z * x * t - y * s, z * y * t + x * s, c + z * z * t
                rot[rj + r] = a00 * k00 + a01 * k10 + a02 * k20
                rot[rj + L + r] = a00 * k01 + a01 * k11 + a02 * k21
                rot[rj + 2 * L + r] = a00 * k02 + a01 * k12 + a02 * k22
                rot[rj + 3 * L + r] = a10 * k00 + a11 * k10 + a12 * k20
                rot[rj + 4 * L + r] = a10 * k01 + a11 * k11 + a12 * k21
                rot[rj + 5 * L + r] = a10 * k02 + a11 * k12 + a12 * k22
                rot[rj + 6 * L + r] = a20 * k00 + a21 * k10 + a22 * k20
                rot[rj + 7 * L + r] = a20 * k01 + a21 * k11 + a22 * k21
                rot[rj + 8 * L + r] = a20 * k02 + a21 * k12 + a22 * k22
                pos[pj + r] = p0x
                pos[pj + L + r] = p0y
                pos[pj + 2 * L + r] = p0z
        else:
            d0 = a00 * x + a01 * y + a02 * z
            d1 = a10 * x + a11 * y + a12 * z
            d2 = a20 * x + a21 * y + a22 * z
            for e in range(9):
                v = r0[j, e // 3, e % 3]
                for r in range(L):
                    rot[rj + e * L + r] = v
            for r in range(L):
                pos[pj + r] = p0[j, 0] + q[qj + r] * d0
                pos[pj + L + r] = p0[j, 1] + q[qj + r] * d1
                pos[pj + 2 * L + r] = p0[j, 2] + q[qj + r] * d2


@internal
def bias_torque(
    tag: tuple[int, ...],
    qd: np.ndarray,
    parents: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    kin: np.ndarray,
    fm: np.ndarray,
    moved: np.ndarray,
    out: np.ndarray,
) -> None:
    """c + g by Newton–Euler (no friction) for every lane, body frames, base accelerating at −g.

    pi (n, 10, L) standard parameters about each body origin; `kin`'s base row must be set
    (`set_base`).
    """
    _body_motions(tag, qd, parents, kind, axis, rot, pos, kin, moved)
    _body_forces(tag, parents, kind, axis, pi, rot, pos, kin, fm, moved, out)


@inline
def _body_motions(
    tag: tuple[int, ...],
    qd: np.ndarray,
    parents: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    kin: np.ndarray,
    moved: np.ndarray,
) -> None:
    """ω, α and a of every body in its frame into `kin`, from the base outwards."""
    L = len(tag)
    n = parents.shape[0]
    for j in range(n):
        p = parents[j]
        kp = _at(9 * L * (p if p >= 0 else n))
        kj, rj, pj = 9 * L * j, 9 * L * j, 3 * L * j
        for r in range(L):
            wx, wy, wz = kin[kp + r], kin[kp + L + r], kin[kp + 2 * L + r]
            lx, ly, lz = kin[kp + 3 * L + r], kin[kp + 4 * L + r], kin[kp + 5 * L + r]
            ax, ay, az = kin[kp + 6 * L + r], kin[kp + 7 * L + r], kin[kp + 8 * L + r]
            px, py, pz = pos[pj + r], pos[pj + L + r], pos[pj + 2 * L + r]
            # a_p + α_p × p + ω_p × (ω_p × p), in the parent frame.
            t1x, t1y, t1z = _cross(lx, ly, lz, px, py, pz)
            t2x, t2y, t2z = _cross(wx, wy, wz, px, py, pz)
            t3x, t3y, t3z = _cross(wx, wy, wz, t2x, t2y, t2z)
            t1x = t1x + (ax + t3x)
            t1y = t1y + (ay + t3y)
            t1z = t1z + (az + t3z)
            r00, r01, r02 = rot[rj + r], rot[rj + L + r], rot[rj + 2 * L + r]
            r10, r11, r12 = rot[rj + 3 * L + r], rot[rj + 4 * L + r], rot[rj + 5 * L + r]
            r20, r21, r22 = rot[rj + 6 * L + r], rot[rj + 7 * L + r], rot[rj + 8 * L + r]
            # Into the body frame (Rᵀ).
            moved[r] = r00 * wx + r10 * wy + r20 * wz
            moved[L + r] = r01 * wx + r11 * wy + r21 * wz
            moved[2 * L + r] = r02 * wx + r12 * wy + r22 * wz
            moved[3 * L + r] = r00 * lx + r10 * ly + r20 * lz
            moved[4 * L + r] = r01 * lx + r11 * ly + r21 * lz
            moved[5 * L + r] = r02 * lx + r12 * ly + r22 * lz
            moved[6 * L + r] = r00 * t1x + r10 * t1y + r20 * t1z
            moved[7 * L + r] = r01 * t1x + r11 * t1y + r21 * t1z
            moved[8 * L + r] = r02 * t1x + r12 * t1y + r22 * t1z
        zx, zy, zz = axis[j, 0], axis[j, 1], axis[j, 2]
        qj = L * j
        if kind[j] == 0:
            for r in range(L):
                t2x, t2y, t2z = zx * qd[qj + r], zy * qd[qj + r], zz * qd[qj + r]
                t3x, t3y, t3z = _cross(moved[r], moved[L + r], moved[2 * L + r], t2x, t2y, t2z)
                kin[kj + r] = moved[r] + t2x
                kin[kj + L + r] = moved[L + r] + t2y
                kin[kj + 2 * L + r] = moved[2 * L + r] + t2z
                kin[kj + 3 * L + r] = moved[3 * L + r] + t3x
                kin[kj + 4 * L + r] = moved[4 * L + r] + t3y
                kin[kj + 5 * L + r] = moved[5 * L + r] + t3z
                kin[kj + 6 * L + r] = moved[6 * L + r]
                kin[kj + 7 * L + r] = moved[7 * L + r]
                kin[kj + 8 * L + r] = moved[8 * L + r]
        else:
            for r in range(L):
                t2x, t2y, t2z = zx * qd[qj + r], zy * qd[qj + r], zz * qd[qj + r]
                t3x, t3y, t3z = _cross(moved[r], moved[L + r], moved[2 * L + r], t2x, t2y, t2z)
                for e in range(6):
                    kin[kj + e * L + r] = moved[e * L + r]
                kin[kj + 6 * L + r] = moved[6 * L + r] + 2.0 * t3x
                kin[kj + 7 * L + r] = moved[7 * L + r] + 2.0 * t3y
                kin[kj + 8 * L + r] = moved[8 * L + r] + 2.0 * t3z


@inline
def _body_forces(
    tag: tuple[int, ...],
    parents: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    kin: np.ndarray,
    fm: np.ndarray,
    moved: np.ndarray,
    out: np.ndarray,
) -> None:
    """Each body's subtree force and moment about its origin into `fm`, from the leaves inwards;
    out = each joint's share (its axis against the moment, or the force for a prismatic joint)."""
    L = len(tag)
    n = parents.shape[0]
    fm[:] = 0.0
    for j in range(n - 1, -1, -1):
        kj, fj, ij = 9 * L * j, 6 * L * j, 10 * L * j
        for r in range(L):
            m = pi[ij + r]
            hx, hy, hz = pi[ij + L + r], pi[ij + 2 * L + r], pi[ij + 3 * L + r]
            i00, i01, i02 = pi[ij + 4 * L + r], pi[ij + 5 * L + r], pi[ij + 6 * L + r]
            i11, i12, i22 = pi[ij + 7 * L + r], pi[ij + 8 * L + r], pi[ij + 9 * L + r]
            wx, wy, wz = kin[kj + r], kin[kj + L + r], kin[kj + 2 * L + r]
            lx, ly, lz = kin[kj + 3 * L + r], kin[kj + 4 * L + r], kin[kj + 5 * L + r]
            ax, ay, az = kin[kj + 6 * L + r], kin[kj + 7 * L + r], kin[kj + 8 * L + r]
            # f = m a + α × h + ω × (ω × h); n = I α + ω × (I ω) + h × a (about the origin).
            t1x, t1y, t1z = _cross(lx, ly, lz, hx, hy, hz)
            t2x, t2y, t2z = _cross(wx, wy, wz, hx, hy, hz)
            t3x, t3y, t3z = _cross(wx, wy, wz, t2x, t2y, t2z)
            moved[r] = m * ax + t1x + t3x
            moved[L + r] = m * ay + t1y + t3y
            moved[2 * L + r] = m * az + t1z + t3z
            t1x = i00 * wx + i01 * wy + i02 * wz
            t1y = i01 * wx + i11 * wy + i12 * wz
            t1z = i02 * wx + i12 * wy + i22 * wz
            t2x, t2y, t2z = _cross(wx, wy, wz, t1x, t1y, t1z)
            t3x, t3y, t3z = _cross(hx, hy, hz, ax, ay, az)
            moved[3 * L + r] = i00 * lx + i01 * ly + i02 * lz + t2x + t3x
            moved[4 * L + r] = i01 * lx + i11 * ly + i12 * lz + t2y + t3y
            moved[5 * L + r] = i02 * lx + i12 * ly + i22 * lz + t2z + t3z
        # The children's forces are already in row j (a read-modify-write of several rows of one
        # array in the loop above would not vectorize).
        for e in range(6):
            for r in range(L):
                fm[fj + e * L + r] += moved[e * L + r]
        zx, zy, zz = axis[j, 0], axis[j, 1], axis[j, 2]
        o = fj + (3 if kind[j] == 0 else 0) * L
        qj = L * j
        for r in range(L):
            out[qj + r] = zx * fm[o + r] + zy * fm[o + L + r] + zz * fm[o + 2 * L + r]
        p = parents[j]
        if p >= 0:
            rj, pj, fp = 9 * L * j, 3 * L * j, 6 * L * p
            for r in range(L):
                r00, r01, r02 = rot[rj + r], rot[rj + L + r], rot[rj + 2 * L + r]
                r10, r11, r12 = rot[rj + 3 * L + r], rot[rj + 4 * L + r], rot[rj + 5 * L + r]
                r20, r21, r22 = rot[rj + 6 * L + r], rot[rj + 7 * L + r], rot[rj + 8 * L + r]
                fx, fy, fz = fm[fj + r], fm[fj + L + r], fm[fj + 2 * L + r]
                nx, ny, nz = fm[fj + 3 * L + r], fm[fj + 4 * L + r], fm[fj + 5 * L + r]
                t1x = r00 * fx + r01 * fy + r02 * fz
                t1y = r10 * fx + r11 * fy + r12 * fz
                t1z = r20 * fx + r21 * fy + r22 * fz
                t2x = r00 * nx + r01 * ny + r02 * nz
                t2y = r10 * nx + r11 * ny + r12 * nz
                t2z = r20 * nx + r21 * ny + r22 * nz
                t3x, t3y, t3z = _cross(pos[pj + r], pos[pj + L + r], pos[pj + 2 * L + r], t1x, t1y, t1z)
                moved[r], moved[L + r], moved[2 * L + r] = t1x, t1y, t1z
                moved[3 * L + r], moved[4 * L + r], moved[5 * L + r] = t2x + t3x, t2y + t3y, t2z + t3z
            fp = _at(fp)
            for e in range(6):
                for r in range(L):
                    fm[fp + e * L + r] += moved[e * L + r]


@inline
def _moved(
    m: float, pa: float, pb: float, rha: float, rhb: float, rr: float, diagonal: bool, pp: float, pc: float
) -> float:
    # −m [p]×² − [p]×[c]× − [c]×[p]× for c = R h: off-diagonal −m p_a p_b − p_a c_b − c_a p_b, plus
    # m pᵀp + 2 pᵀc on the diagonal.
    extra = -m * pa * pb - pa * rhb - rha * pb
    if diagonal:
        extra += m * pp + 2.0 * pc
    return rr + extra


@internal
def mass_matrix(
    tag: tuple[int, ...],
    parents: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    comp: np.ndarray,
    tmp: np.ndarray,
    moved: np.ndarray,
    out: np.ndarray,
) -> None:
    """B(q) (n, n, L) by composite rigid bodies, lower triangle only (what `_solve` reads);
    entries of other branches are zero.

    Composite inertias are kept as 10 parameters about each body origin (mass, first moment h,
    inertia I); a child's move to its parent's frame is h' = R h + m p,
    I' = R I Rᵀ − m [p]×² − [p]×[R h]× − [R h]×[p]× (the parallel-axis theorem about a moved point).
    """
    _standard_composites(tag, parents, pi, comp)
    out[:] = 0.0
    _composites(tag, parents, rot, pos, comp, moved)
    _columns(tag, parents, kind, axis, rot, pos, comp, tmp, out)


@inline
def _standard_composites(tag: tuple[int, ...], parents: np.ndarray, pi: np.ndarray, comp: np.ndarray) -> None:
    """Each body's own 10 parameters as a composite (mass, h, the 9 entries of I) in `comp`."""
    L = len(tag)
    n = parents.shape[0]
    # Inertia rows (I00 I01 I02 | I01 I11 I12 | I02 I12 I22) from the 6 standard entries.
    for j in range(n):
        cj, ij = 13 * L * j, 10 * L * j
        for e in range(7 * L):
            comp[cj + e] = pi[ij + e]
        for r in range(L):
            comp[cj + 7 * L + r] = pi[ij + 5 * L + r]
            comp[cj + 8 * L + r] = pi[ij + 7 * L + r]
            comp[cj + 9 * L + r] = pi[ij + 8 * L + r]
            comp[cj + 10 * L + r] = pi[ij + 6 * L + r]
            comp[cj + 11 * L + r] = pi[ij + 8 * L + r]
            comp[cj + 12 * L + r] = pi[ij + 9 * L + r]


@inline
def _composites(
    tag: tuple[int, ...],
    parents: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    comp: np.ndarray,
    moved: np.ndarray,
) -> None:
    """Each child's composite moved to its parent's frame and added to the parent's, leaves first."""
    L = len(tag)
    n = parents.shape[0]
    for j in range(n - 1, -1, -1):
        p = parents[j]
        if p < 0:
            continue
        cj, cp, rj, pj = 13 * L * j, 13 * L * p, 9 * L * j, 3 * L * j
        for r in range(L):
            m = comp[cj + r]
            px, py, pz = pos[pj + r], pos[pj + L + r], pos[pj + 2 * L + r]
            r00, r01, r02 = rot[rj + r], rot[rj + L + r], rot[rj + 2 * L + r]
            r10, r11, r12 = rot[rj + 3 * L + r], rot[rj + 4 * L + r], rot[rj + 5 * L + r]
            r20, r21, r22 = rot[rj + 6 * L + r], rot[rj + 7 * L + r], rot[rj + 8 * L + r]
            hx, hy, hz = comp[cj + L + r], comp[cj + 2 * L + r], comp[cj + 3 * L + r]
            c00, c01, c02 = comp[cj + 4 * L + r], comp[cj + 5 * L + r], comp[cj + 6 * L + r]
            c10, c11, c12 = comp[cj + 7 * L + r], comp[cj + 8 * L + r], comp[cj + 9 * L + r]
            c20, c21, c22 = comp[cj + 10 * L + r], comp[cj + 11 * L + r], comp[cj + 12 * L + r]
            h0 = r00 * hx + r01 * hy + r02 * hz
            h1 = r10 * hx + r11 * hy + r12 * hz
            h2 = r20 * hx + r21 * hy + r22 * hz
            # R I, row by row.
            i00 = r00 * c00 + r01 * c10 + r02 * c20
            i01 = r00 * c01 + r01 * c11 + r02 * c21
            i02 = r00 * c02 + r01 * c12 + r02 * c22
            i10 = r10 * c00 + r11 * c10 + r12 * c20
            i11 = r10 * c01 + r11 * c11 + r12 * c21
            i12 = r10 * c02 + r11 * c12 + r12 * c22
            i20 = r20 * c00 + r21 * c10 + r22 * c20
            i21 = r20 * c01 + r21 * c11 + r22 * c21
            i22 = r20 * c02 + r21 * c12 + r22 * c22
            pp = px * px + py * py + pz * pz
            pc = px * h0 + py * h1 + pz * h2
            # (R I) Rᵀ entry by entry, plus the parallel-axis terms.
            rr = i00 * r00 + i01 * r01 + i02 * r02
            moved[4 * L + r] = _moved(m, px, px, h0, h0, rr, True, pp, pc)
            rr = i00 * r10 + i01 * r11 + i02 * r12
            moved[5 * L + r] = _moved(m, px, py, h0, h1, rr, False, pp, pc)
            rr = i00 * r20 + i01 * r21 + i02 * r22
            moved[6 * L + r] = _moved(m, px, pz, h0, h2, rr, False, pp, pc)
            rr = i10 * r00 + i11 * r01 + i12 * r02
            moved[7 * L + r] = _moved(m, py, px, h1, h0, rr, False, pp, pc)
            rr = i10 * r10 + i11 * r11 + i12 * r12
            moved[8 * L + r] = _moved(m, py, py, h1, h1, rr, True, pp, pc)
            rr = i10 * r20 + i11 * r21 + i12 * r22
            moved[9 * L + r] = _moved(m, py, pz, h1, h2, rr, False, pp, pc)
            rr = i20 * r00 + i21 * r01 + i22 * r02
            moved[10 * L + r] = _moved(m, pz, px, h2, h0, rr, False, pp, pc)
            rr = i20 * r10 + i21 * r11 + i22 * r12
            moved[11 * L + r] = _moved(m, pz, py, h2, h1, rr, False, pp, pc)
            rr = i20 * r20 + i21 * r21 + i22 * r22
            moved[12 * L + r] = _moved(m, pz, pz, h2, h2, rr, True, pp, pc)
            moved[r] = m
            moved[L + r] = h0 + m * px
            moved[2 * L + r] = h1 + m * py
            moved[3 * L + r] = h2 + m * pz
        cp = _at(cp)
        for e in range(13):
            for r in range(L):
                comp[cp + e * L + r] += moved[e * L + r]


@inline
def _columns(
    tag: tuple[int, ...],
    parents: np.ndarray,
    kind: np.ndarray,
    axis: np.ndarray,
    rot: np.ndarray,
    pos: np.ndarray,
    comp: np.ndarray,
    tmp: np.ndarray,
    out: np.ndarray,
) -> None:
    """Column i of B: joint i's unit motion times its composite, carried to the root through
    its ancestors, each ancestor's row its axis against the carried wrench."""
    L = len(tag)
    n = parents.shape[0]
    # tmp rows 0..5: [moment about the origin; force] of column i's unit motion, body frame.
    for i in range(n):
        zx, zy, zz = axis[i, 0], axis[i, 1], axis[i, 2]
        ci = 13 * L * i
        dg = _at((n + 1) * i * L)
        if kind[i] == 0:
            # Composite inertia times [z; 0]: moment I z, force z × h.
            for r in range(L):
                hx, hy, hz = comp[ci + L + r], comp[ci + 2 * L + r], comp[ci + 3 * L + r]
                f0 = comp[ci + 4 * L + r] * zx + comp[ci + 5 * L + r] * zy + comp[ci + 6 * L + r] * zz
                f1 = comp[ci + 7 * L + r] * zx + comp[ci + 8 * L + r] * zy + comp[ci + 9 * L + r] * zz
                f2 = comp[ci + 10 * L + r] * zx + comp[ci + 11 * L + r] * zy + comp[ci + 12 * L + r] * zz
                tmp[r], tmp[L + r], tmp[2 * L + r] = f0, f1, f2
                tmp[3 * L + r] = zy * hz - zz * hy
                tmp[4 * L + r] = zz * hx - zx * hz
                tmp[5 * L + r] = zx * hy - zy * hx
                out[dg + r] = zx * f0 + zy * f1 + zz * f2
        else:
            # Times [0; z]: moment h × z, force m z.
            for r in range(L):
                hx, hy, hz = comp[ci + L + r], comp[ci + 2 * L + r], comp[ci + 3 * L + r]
                m = comp[ci + r]
                tmp[r] = hy * zz - hz * zy
                tmp[L + r] = hz * zx - hx * zz
                tmp[2 * L + r] = hx * zy - hy * zx
                tmp[3 * L + r], tmp[4 * L + r], tmp[5 * L + r] = m * zx, m * zy, m * zz
                out[dg + r] = zx * tmp[3 * L + r] + zy * tmp[4 * L + r] + zz * tmp[5 * L + r]
        j = i
        while parents[j] >= 0:
            # To the parent frame: f_p = R f, n_p = R n + p × (R f); then the parent's row of
            # column i is its axis against the moment (revolute) or the force (prismatic).
            p = parents[j]
            ax, ay, az = axis[p, 0], axis[p, 1], axis[p, 2]
            rj, pj, ob = _at(9 * L * j), _at(3 * L * j), _at((n * i + p) * L)
            revolute = kind[p] == 0
            for r in range(L):
                r00, r01, r02 = rot[rj + r], rot[rj + L + r], rot[rj + 2 * L + r]
                r10, r11, r12 = rot[rj + 3 * L + r], rot[rj + 4 * L + r], rot[rj + 5 * L + r]
                r20, r21, r22 = rot[rj + 6 * L + r], rot[rj + 7 * L + r], rot[rj + 8 * L + r]
                nx, ny, nz = tmp[r], tmp[L + r], tmp[2 * L + r]
                fx, fy, fz = tmp[3 * L + r], tmp[4 * L + r], tmp[5 * L + r]
                gx = r00 * fx + r01 * fy + r02 * fz
                gy = r10 * fx + r11 * fy + r12 * fz
                gz = r20 * fx + r21 * fy + r22 * fz
                mx = r00 * nx + r01 * ny + r02 * nz
                my = r10 * nx + r11 * ny + r12 * nz
                mz = r20 * nx + r21 * ny + r22 * nz
                px, py, pz = pos[pj + r], pos[pj + L + r], pos[pj + 2 * L + r]
                mx = mx + (py * gz - pz * gy)
                my = my + (pz * gx - px * gz)
                mz = mz + (px * gy - py * gx)
                tmp[r], tmp[L + r], tmp[2 * L + r] = mx, my, mz
                tmp[3 * L + r], tmp[4 * L + r], tmp[5 * L + r] = gx, gy, gz
                v = (ax * mx + ay * my + az * mz) if revolute else (ax * gx + ay * gy + az * gz)
                out[ob + r] = v
            j = p


@inline
def acceleration(
    tag: tuple[int, ...],
    q: np.ndarray,
    qd: np.ndarray,
    u: np.ndarray,
    parents: np.ndarray,
    kind: np.ndarray,
    r0: np.ndarray,
    p0: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    dr: np.ndarray,
    eps: float,
    ws: tuple[np.ndarray, ...],
    out: np.ndarray,
) -> None:
    """q̈ (n, L) = (B + B_m)⁻¹ (u − c − g − F_v q̇ − F_c tanh(q̇/ε) − F_o) for every lane.

    pi (n, 10, L), dr (n, 4, L) armature, viscous, Coulomb, offset; ws from `workspace` (with
    the base set by `set_base`). A lane whose B + B_m is not positive definite gets ws ok = False
    (and NaN or inf accelerations).
    """
    rot, pos, kin, fm, bias, comp, bm, rhs, tmp, ok, moved = ws
    n = parents.shape[0]
    kinematics(tag, q, kind, r0, p0, axis, rot, pos)
    bias_torque(tag, qd, parents, kind, axis, pi, rot, pos, kin, fm, moved, bias)
    mass_matrix(tag, parents, kind, axis, pi, rot, pos, comp, tmp, moved, bm)
    _drives(tag, n, qd, u, bias, dr, eps, bm, rhs)
    _solve(tag, n, bm, rhs, tmp, ok, out)


@internal
def _drives(
    tag: tuple[int, ...],
    n: int,
    qd: np.ndarray,
    u: np.ndarray,
    bias: np.ndarray,
    dr: np.ndarray,
    eps: float,
    bm: np.ndarray,
    rhs: np.ndarray,
) -> None:
    """B + B_m, and u − c − g − F_v q̇ − F_c tanh(q̇/ε) − F_o (its own function, so that its array
    arguments, which come out of the workspace tuple, are known not to alias)."""
    L = len(tag)
    for j in range(n):
        qj, dj = L * j, 4 * L * j
        dg = _at((n + 1) * j * L)
        for r in range(L):
            bm[dg + r] += dr[dj + r]
            rhs[qj + r] = (
                u[qj + r]
                - bias[qj + r]
                - dr[dj + L + r] * qd[qj + r]
                - dr[dj + 2 * L + r] * tanh(qd[qj + r] / eps)
                - dr[dj + 3 * L + r]
            )


@internal
def _solve(
    tag: tuple[int, ...],
    n: int,
    bm: np.ndarray,
    rhs: np.ndarray,
    tmp: np.ndarray,
    ok: np.ndarray,
    out: np.ndarray,
) -> None:
    """out = B⁻¹ rhs by Cholesky B = L Lᵀ in place (lower; each entry minus its products in the
    order k = 0, 1, …), 1/L_jj once per column, then the two triangular solves. A pivot ≤ 0
    flags its lane and gives NaN or inf accelerations; nothing branches inside the lane loops.

    Each entry is accumulated in `tmp` and stored once: updating one row of `bm` (or `out`) from
    another inside a lane loop would need overlap checks and not vectorize.
    """
    L = len(tag)
    acc, inv = tmp[:L], tmp[L : 2 * L]
    for j in range(n):
        bj = n * L * j
        for i in range(j, n):
            bi = n * L * i
            bij = _at(bi + j * L)
            for r in range(L):
                acc[r] = bm[bij + r]
            for k in range(j):
                bik, bjk = _at(bi + k * L), _at(bj + k * L)
                for r in range(L):
                    acc[r] -= bm[bik + r] * bm[bjk + r]
            if i == j:
                for r in range(L):
                    ok[r] &= acc[r] > 0.0
                    d = np.sqrt(acc[r])
                    bm[bij + r] = d
                    inv[r] = 1.0 / d
            else:
                for r in range(L):
                    bm[bij + r] = acc[r] * inv[r]
    for j in range(n):
        bj = n * L * j
        for r in range(L):
            acc[r] = rhs[j * L + r]
        for k in range(j):
            bjk = _at(bj + k * L)
            for r in range(L):
                acc[r] -= bm[bjk + r] * out[k * L + r]
        bjj = _at(bj + j * L)
        for r in range(L):
            out[j * L + r] = acc[r] / bm[bjj + r]
    for j in range(n - 1, -1, -1):
        for r in range(L):
            acc[r] = out[j * L + r]
        for k in range(j + 1, n):
            bkj = _at(n * L * k + j * L)
            for r in range(L):
                acc[r] -= bm[bkj + r] * out[k * L + r]
        bjj = _at(n * L * j + j * L)
        for r in range(L):
            out[j * L + r] = acc[r] / bm[bjj + r]


@inline
def _at(offset: int) -> int:
    # An offset that LLVM can see is non-negative (and far from overflowing when a lane is
    # added). numba tests every signed index for a negative value to wrap around; when the offset
    # is a product of run-time values (or comes from `parents`), LLVM cannot drop that test, and
    # a lane loop with a test in every access does not vectorize. A view instead would cost a
    # reference count per row.
    return offset & 0x3FFF_FFFF_FFFF_FFFF


@internal
def _lanes_of(tag: tuple[int, ...], rows: np.ndarray, lo: int, count: int, flat: np.ndarray) -> None:
    """flat (n, m, L) ← rows[lo + r] (n, m) for r < count, the last one repeated in the padding."""
    L = len(tag)
    n, m = rows.shape[1], rows.shape[2]
    for j in range(n):
        for c in range(m):
            o = (m * j + c) * L
            for r in range(L):
                flat[o + r] = rows[lo + min(r, count - 1), j, c]


@jit
def forward_dynamics(
    tag: tuple[int, ...],
    q: np.ndarray,
    qd: np.ndarray,
    u: np.ndarray,
    parents: np.ndarray,
    kind: np.ndarray,
    r0: np.ndarray,
    p0: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    dr: np.ndarray,
    gravity: np.ndarray,
    eps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """q̈ (N, n) at states (N, n) of one robot (pi (n, 10), dr (n, 4)) in blocks of L lanes; ok (N,)."""
    L = len(tag)
    count, n = q.shape
    ws = workspace(tag, n)
    set_base(tag, ws[2], gravity)
    pil, drl = np.empty(n * 10 * L), np.empty(n * 4 * L)
    for j in range(n):
        for c in range(10):
            for r in range(L):
                pil[(10 * j + c) * L + r] = pi[j, c]
        for c in range(4):
            for r in range(L):
                drl[(4 * j + c) * L + r] = dr[j, c]
    ql, vl, ul, al = np.empty(n * L), np.empty(n * L), np.empty(n * L), np.empty(n * L)
    out = np.empty((count, n))
    ok = np.empty(count, dtype=np.bool_)
    for lo in range(0, count, L):
        lanes = min(count - lo, L)
        for j in range(n):
            for r in range(L):
                s = lo + min(r, lanes - 1)
                ql[j * L + r], vl[j * L + r], ul[j * L + r] = q[s, j], qd[s, j], u[s, j]
        ws[9][:] = True
        acceleration(tag, ql, vl, ul, parents, kind, r0, p0, axis, pil, drl, eps, ws, al)
        for r in range(lanes):
            ok[lo + r] = ws[9][r]
            for j in range(n):
                out[lo + r, j] = al[j * L + r]
    return out, ok


@jit
def run_block(
    tag: tuple[int, ...],
    parents: np.ndarray,
    kind: np.ndarray,
    r0: np.ndarray,
    p0: np.ndarray,
    axis: np.ndarray,
    pis: np.ndarray,
    drives: np.ndarray,
    gravity: np.ndarray,
    eps: float,
    h: np.ndarray,
    substeps: int,
    xd: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    limit: np.ndarray,
    x0: np.ndarray,
    lo: int,
    hi: int,
    x: np.ndarray,
    ubar: np.ndarray,
    ok: np.ndarray,
) -> None:
    """Integrate runs lo..hi−1 as the lanes of one block into x (R, 2n, K+1), ubar (R, n, K+1) and
    ok (R,) (see `dynid.pipeline.sim.kernel.closed_loop`); the lanes past hi repeat run hi − 1 and
    are dropped."""
    L = len(tag)
    n = pis.shape[1]
    count = hi - lo
    steps = h.shape[0]
    constant = kp.shape[0] == 1
    pi, dr = np.empty(n * 10 * L), np.empty(n * 4 * L)
    _lanes_of(tag, pis, lo, count, pi)
    _lanes_of(tag, drives, lo, count, dr)
    ws = workspace(tag, n)
    set_base(tag, ws[2], gravity)
    size = n * L
    q, v, u, s = np.empty(size), np.empty(size), np.empty(size), np.empty(L)
    a1, a2, a3, a4 = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    qt, v2, v3, v4 = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    for i in range(n):
        for r in range(L):
            q[i * L + r] = x0[lo + min(r, count - 1), i]
            v[i * L + r] = x0[lo + min(r, count - 1), n + i]
    for k in range(steps + 1):
        g = 0 if constant else k
        _record(tag, n, k, lo, count, q, v, x)
        _command(tag, n, k, g, lo, count, q, v, xd, ff, kp, kd, limit, s, ubar, u)
        if k == steps:
            break
        dt = h[k]
        half = 0.5 * dt
        sixth = dt / 6.0
        for _ in range(substeps):
            acceleration(tag, q, v, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a1)
            for e in range(size):
                qt[e] = q[e] + half * v[e]
                v2[e] = v[e] + half * a1[e]
            acceleration(tag, qt, v2, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a2)
            for e in range(size):
                qt[e] = q[e] + half * v2[e]
                v3[e] = v[e] + half * a2[e]
            acceleration(tag, qt, v3, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a3)
            for e in range(size):
                qt[e] = q[e] + dt * v3[e]
                v4[e] = v[e] + dt * a3[e]
            acceleration(tag, qt, v4, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a4)
            for e in range(size):
                q[e] += sixth * (v[e] + 2.0 * v2[e] + 2.0 * v3[e] + v4[e])
                v[e] = v[e] + sixth * (a1[e] + 2.0 * a2[e] + 2.0 * a3[e] + a4[e])
    for r in range(count):
        ok[lo + r] = ws[9][r]


@inline
def _record(
    tag: tuple[int, ...], n: int, k: int, lo: int, count: int, q: np.ndarray, v: np.ndarray, x: np.ndarray
) -> None:
    """The state of runs lo..lo+count−1 at instant k into x."""
    L = len(tag)
    for r in range(count):
        for i in range(n):
            x[lo + r, i, k] = q[i * L + r]
            x[lo + r, n + i, k] = v[i * L + r]


@inline
def _command(
    tag: tuple[int, ...],
    n: int,
    k: int,
    g: int,
    lo: int,
    count: int,
    q: np.ndarray,
    v: np.ndarray,
    xd: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    limit: np.ndarray,
    s: np.ndarray,
    ubar: np.ndarray,
    u: np.ndarray,
) -> None:
    """The PD command of every lane at instant k (shared gains and desired state) into ubar, then
    its saturation into u."""
    L = len(tag)
    for i in range(n):
        for r in range(L):
            s[r] = ff[k, i]
        for j in range(n):
            gp, gd, qj, vj = kp[g, i, j], kd[g, i, j], xd[k, j], xd[k, n + j]
            for r in range(L):
                s[r] += gp * (qj - q[j * L + r]) + gd * (vj - v[j * L + r])
        for r in range(count):
            ubar[lo + r, i, k] = s[r]
        lim = limit[i]
        for r in range(L):
            u[i * L + r] = min(max(s[r], -lim), lim)


@jit
def mass_and_gravity(
    tag: tuple[int, ...],
    q: np.ndarray,
    parents: np.ndarray,
    kind: np.ndarray,
    r0: np.ndarray,
    p0: np.ndarray,
    axis: np.ndarray,
    pi: np.ndarray,
    drives: np.ndarray,
    gravity: np.ndarray,
    lo: int,
    hi: int,
    inertia: np.ndarray,
    grav: np.ndarray,
) -> None:
    """(B + B_m)(q) into inertia (N, n, n) and g(q) into grav (N, n) for the states lo..hi−1 of
    q (N, n) of one robot, in blocks of len(tag) lanes (the caller spreads ranges over threads)."""
    L = len(tag)
    n = q.shape[1]
    rot, pos, kin, fm, bias, comp, bm, _, tmp, _, moved = workspace(tag, n)
    set_base(tag, kin, gravity)
    ql, zero, pil = np.empty(n * L), np.zeros(n * L), np.empty(n * 10 * L)
    for j in range(n):
        for e in range(10):
            for r in range(L):
                pil[(10 * j + e) * L + r] = pi[j, e]
    for s in range(lo, hi, L):
        lanes = min(hi - s, L)
        for j in range(n):
            for r in range(L):
                ql[j * L + r] = q[s + min(r, lanes - 1), j]
        kinematics(tag, ql, kind, r0, p0, axis, rot, pos)
        mass_matrix(tag, parents, kind, axis, pil, rot, pos, comp, tmp, moved, bm)
        bias_torque(tag, zero, parents, kind, axis, pil, rot, pos, kin, fm, moved, bias)
        for r in range(lanes):
            for i in range(n):
                for j in range(n):
                    inertia[s + r, i, j] = bm[(n * max(i, j) + min(i, j)) * L + r]
                inertia[s + r, i, i] += drives[i, 0]
                grav[s + r, i] = bias[i * L + r]
