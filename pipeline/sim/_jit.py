"""Numba-compiled functions of `dynid.pipeline.sim.kernel` (imported only when numba is installed).

Every per-run (or per-sample) quantity carries a trailing **lane** axis L: a lane is one run of
a Monte-Carlo batch (or one sample, for the nominal B(q_d), g(q_d) and the tests). Each
arithmetic step is a loop over the lanes innermost, over contiguous memory and without calls or
branches, so LLVM turns it into SIMD instructions across runs; the joint recursions stay outside
(their structure is the robot's, the same for every lane). sin and cos are written out in plain
arithmetic (`sincos`): a call to libm does not vectorize without a vector math library. Where
lane loops would be tiny and many (Cholesky, the PD products), the loop runs lane by lane.

Bit-for-bit: no fast-math flags, so LLVM neither reassociates nor fuses multiply-adds, and a
vectorized lane computes exactly what the scalar remainder loop would: a run gives the same
bits whatever its batch, its lane and the number of threads. `error_model="numpy"`: a division
by zero gives inf/NaN (caught by the caller's checks) instead of a Python exception, which would
put a branch in every lane loop.

Module-level functions, so numba's on-disk cache (``cache=True``) keeps them between processes.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True, error_model="numpy")
inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

# Workspace rows of the per-body motion `kin` (n + 1, 9, L): ω, α, a (linear acceleration of the
# origin), body frame; row n is the base (ω = α = 0, a = −g), so a root needs no branch.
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
def sincos(x):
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


@inline
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def workspace(n, lanes):
    """The scratch arrays of `acceleration` for n joints and `lanes` lanes (plain numpy)."""
    return _workspace(n, lanes)


@jit
def _workspace(n, lanes):
    rot = np.empty((n, 9, lanes))  # joint rotations, row-major 3×3
    pos = np.empty((n, 3, lanes))
    kin = np.zeros((n + 1, 9, lanes))
    fm = np.empty((n, 6, lanes))  # force, moment about the origin
    bias = np.empty((n, lanes))
    comp = np.empty((n, 13, lanes))  # composite mass, first moment, inertia (3×3)
    bm = np.empty((n, n, lanes))
    rhs = np.empty((n, lanes))
    tmp = np.empty((6, lanes))
    ok = np.ones(lanes, dtype=np.bool_)
    return rot, pos, kin, fm, bias, comp, bm, rhs, tmp, ok


@jit
def set_base(kin, gravity):
    n = kin.shape[0] - 1
    for a in range(3):
        for r in range(kin.shape[2]):
            kin[n, _W + a, r] = 0.0
            kin[n, _AL + a, r] = 0.0
            kin[n, _ACC + a, r] = -gravity[a]


@jit
def kinematics(q, kind, r0, p0, axis, rot, pos, tmp):
    """Joint rotations and origins (parent frame) of every lane: origin · motion about/along the axis."""
    n, lanes = q.shape
    for j in range(n):
        a00, a01, a02 = r0[j, 0, 0], r0[j, 0, 1], r0[j, 0, 2]
        a10, a11, a12 = r0[j, 1, 0], r0[j, 1, 1], r0[j, 1, 2]
        a20, a21, a22 = r0[j, 2, 0], r0[j, 2, 1], r0[j, 2, 2]
        x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
        if kind[j] == 0:
            p0x, p0y, p0z = p0[j, 0], p0[j, 1], p0[j, 2]
            for r in range(lanes):
                s, c = sincos(q[j, r])
                t = 1.0 - c
                # Rodrigues' rotation about the unit axis (x, y, z).
                k00, k01, k02 = c + x * x * t, x * y * t - z * s, x * z * t + y * s
                k10, k11, k12 = y * x * t + z * s, c + y * y * t, y * z * t - x * s
                k20, k21, k22 = z * x * t - y * s, z * y * t + x * s, c + z * z * t
                rot[j, 0, r] = a00 * k00 + a01 * k10 + a02 * k20
                rot[j, 1, r] = a00 * k01 + a01 * k11 + a02 * k21
                rot[j, 2, r] = a00 * k02 + a01 * k12 + a02 * k22
                rot[j, 3, r] = a10 * k00 + a11 * k10 + a12 * k20
                rot[j, 4, r] = a10 * k01 + a11 * k11 + a12 * k21
                rot[j, 5, r] = a10 * k02 + a11 * k12 + a12 * k22
                rot[j, 6, r] = a20 * k00 + a21 * k10 + a22 * k20
                rot[j, 7, r] = a20 * k01 + a21 * k11 + a22 * k21
                rot[j, 8, r] = a20 * k02 + a21 * k12 + a22 * k22
                pos[j, 0, r] = p0x
                pos[j, 1, r] = p0y
                pos[j, 2, r] = p0z
        else:
            d0 = a00 * x + a01 * y + a02 * z
            d1 = a10 * x + a11 * y + a12 * z
            d2 = a20 * x + a21 * y + a22 * z
            for e in range(9):
                v = r0[j, e // 3, e % 3]
                for r in range(lanes):
                    rot[j, e, r] = v
            for r in range(lanes):
                pos[j, 0, r] = p0[j, 0] + q[j, r] * d0
                pos[j, 1, r] = p0[j, 1] + q[j, r] * d1
                pos[j, 2, r] = p0[j, 2] + q[j, r] * d2


@jit
def bias_torque(qd, parents, kind, axis, pi, rot, pos, kin, fm, out):
    """c + g by Newton–Euler (no friction) for every lane, body frames, base accelerating at −g.

    pi (n, 10, L) standard parameters about each body origin; `kin` row n must hold the base
    (`set_base`).
    """
    n, lanes = qd.shape
    for j in range(n):
        p = parents[j]
        pr = p if p >= 0 else n
        for r in range(lanes):
            wx, wy, wz = kin[pr, _W, r], kin[pr, _W + 1, r], kin[pr, _W + 2, r]
            lx, ly, lz = kin[pr, _AL, r], kin[pr, _AL + 1, r], kin[pr, _AL + 2, r]
            ax, ay, az = kin[pr, _ACC, r], kin[pr, _ACC + 1, r], kin[pr, _ACC + 2, r]
            px, py, pz = pos[j, 0, r], pos[j, 1, r], pos[j, 2, r]
            # a_p + α_p × p + ω_p × (ω_p × p), in the parent frame.
            t1x, t1y, t1z = _cross(lx, ly, lz, px, py, pz)
            t2x, t2y, t2z = _cross(wx, wy, wz, px, py, pz)
            t3x, t3y, t3z = _cross(wx, wy, wz, t2x, t2y, t2z)
            t1x = t1x + (ax + t3x)
            t1y = t1y + (ay + t3y)
            t1z = t1z + (az + t3z)
            r00, r01, r02 = rot[j, 0, r], rot[j, 1, r], rot[j, 2, r]
            r10, r11, r12 = rot[j, 3, r], rot[j, 4, r], rot[j, 5, r]
            r20, r21, r22 = rot[j, 6, r], rot[j, 7, r], rot[j, 8, r]
            # Into the body frame (Rᵀ).
            kin[j, _W, r] = r00 * wx + r10 * wy + r20 * wz
            kin[j, _W + 1, r] = r01 * wx + r11 * wy + r21 * wz
            kin[j, _W + 2, r] = r02 * wx + r12 * wy + r22 * wz
            kin[j, _AL, r] = r00 * lx + r10 * ly + r20 * lz
            kin[j, _AL + 1, r] = r01 * lx + r11 * ly + r21 * lz
            kin[j, _AL + 2, r] = r02 * lx + r12 * ly + r22 * lz
            kin[j, _ACC, r] = r00 * t1x + r10 * t1y + r20 * t1z
            kin[j, _ACC + 1, r] = r01 * t1x + r11 * t1y + r21 * t1z
            kin[j, _ACC + 2, r] = r02 * t1x + r12 * t1y + r22 * t1z
        zx, zy, zz = axis[j, 0], axis[j, 1], axis[j, 2]
        revolute = kind[j] == 0
        for r in range(lanes):
            t2x, t2y, t2z = zx * qd[j, r], zy * qd[j, r], zz * qd[j, r]
            t3x, t3y, t3z = _cross(kin[j, _W, r], kin[j, _W + 1, r], kin[j, _W + 2, r], t2x, t2y, t2z)
            if revolute:
                kin[j, _W, r] += t2x
                kin[j, _W + 1, r] += t2y
                kin[j, _W + 2, r] += t2z
                kin[j, _AL, r] += t3x
                kin[j, _AL + 1, r] += t3y
                kin[j, _AL + 2, r] += t3z
            else:
                kin[j, _ACC, r] += 2.0 * t3x
                kin[j, _ACC + 1, r] += 2.0 * t3y
                kin[j, _ACC + 2, r] += 2.0 * t3z
    fm[:, :, :] = 0.0
    for j in range(n - 1, -1, -1):
        for r in range(lanes):
            m = pi[j, 0, r]
            hx, hy, hz = pi[j, 1, r], pi[j, 2, r], pi[j, 3, r]
            i00, i01, i02, i11, i12, i22 = (
                pi[j, 4, r],
                pi[j, 5, r],
                pi[j, 6, r],
                pi[j, 7, r],
                pi[j, 8, r],
                pi[j, 9, r],
            )
            wx, wy, wz = kin[j, _W, r], kin[j, _W + 1, r], kin[j, _W + 2, r]
            lx, ly, lz = kin[j, _AL, r], kin[j, _AL + 1, r], kin[j, _AL + 2, r]
            ax, ay, az = kin[j, _ACC, r], kin[j, _ACC + 1, r], kin[j, _ACC + 2, r]
            # f = m a + α × h + ω × (ω × h); n = I α + ω × (I ω) + h × a (about the origin).
            t1x, t1y, t1z = _cross(lx, ly, lz, hx, hy, hz)
            t2x, t2y, t2z = _cross(wx, wy, wz, hx, hy, hz)
            t3x, t3y, t3z = _cross(wx, wy, wz, t2x, t2y, t2z)
            fm[j, 0, r] += m * ax + t1x + t3x
            fm[j, 1, r] += m * ay + t1y + t3y
            fm[j, 2, r] += m * az + t1z + t3z
            t1x = i00 * wx + i01 * wy + i02 * wz
            t1y = i01 * wx + i11 * wy + i12 * wz
            t1z = i02 * wx + i12 * wy + i22 * wz
            t2x, t2y, t2z = _cross(wx, wy, wz, t1x, t1y, t1z)
            t3x, t3y, t3z = _cross(hx, hy, hz, ax, ay, az)
            fm[j, 3, r] += i00 * lx + i01 * ly + i02 * lz + t2x + t3x
            fm[j, 4, r] += i01 * lx + i11 * ly + i12 * lz + t2y + t3y
            fm[j, 5, r] += i02 * lx + i12 * ly + i22 * lz + t2z + t3z
        zx, zy, zz = axis[j, 0], axis[j, 1], axis[j, 2]
        o = 3 if kind[j] == 0 else 0
        for r in range(lanes):
            out[j, r] = zx * fm[j, o, r] + zy * fm[j, o + 1, r] + zz * fm[j, o + 2, r]
        p = parents[j]
        if p >= 0:
            for r in range(lanes):
                r00, r01, r02 = rot[j, 0, r], rot[j, 1, r], rot[j, 2, r]
                r10, r11, r12 = rot[j, 3, r], rot[j, 4, r], rot[j, 5, r]
                r20, r21, r22 = rot[j, 6, r], rot[j, 7, r], rot[j, 8, r]
                fx, fy, fz = fm[j, 0, r], fm[j, 1, r], fm[j, 2, r]
                nx, ny, nz = fm[j, 3, r], fm[j, 4, r], fm[j, 5, r]
                t1x = r00 * fx + r01 * fy + r02 * fz
                t1y = r10 * fx + r11 * fy + r12 * fz
                t1z = r20 * fx + r21 * fy + r22 * fz
                t2x = r00 * nx + r01 * ny + r02 * nz
                t2y = r10 * nx + r11 * ny + r12 * nz
                t2z = r20 * nx + r21 * ny + r22 * nz
                t3x, t3y, t3z = _cross(pos[j, 0, r], pos[j, 1, r], pos[j, 2, r], t1x, t1y, t1z)
                fm[p, 0, r] += t1x
                fm[p, 1, r] += t1y
                fm[p, 2, r] += t1z
                fm[p, 3, r] += t2x + t3x
                fm[p, 4, r] += t2y + t3y
                fm[p, 5, r] += t2z + t3z


@inline
def _moved(ci, m, pa, pb, rha, rhb, rr, diagonal, pp, pc):
    # −m [p]×² − [p]×[c]× − [c]×[p]× for c = R h: off-diagonal −m p_a p_b − p_a c_b − c_a p_b, plus
    # m pᵀp + 2 pᵀc on the diagonal.
    extra = -m * pa * pb - pa * rhb - rha * pb
    if diagonal:
        extra += m * pp + 2.0 * pc
    return ci + (rr + extra)


@jit
def mass_matrix(parents, kind, axis, pi, rot, pos, comp, tmp, out):
    """B(q) (n, n, L) by composite rigid bodies; entries of other branches are zero.

    Composite inertias are kept as 10 parameters about each body origin (mass, first moment h,
    inertia I); a child's move to its parent's frame is h' = R h + m p,
    I' = R I Rᵀ − m [p]×² − [p]×[R h]× − [R h]×[p]× (the parallel-axis theorem about a moved point).
    """
    n = parents.shape[0]
    lanes = pi.shape[2]
    for j in range(n):
        for r in range(lanes):
            comp[j, 0, r] = pi[j, 0, r]
            comp[j, 1, r] = pi[j, 1, r]
            comp[j, 2, r] = pi[j, 2, r]
            comp[j, 3, r] = pi[j, 3, r]
            comp[j, 4, r] = pi[j, 4, r]
            comp[j, 5, r] = pi[j, 5, r]
            comp[j, 6, r] = pi[j, 6, r]
            comp[j, 7, r] = pi[j, 5, r]
            comp[j, 8, r] = pi[j, 7, r]
            comp[j, 9, r] = pi[j, 8, r]
            comp[j, 10, r] = pi[j, 6, r]
            comp[j, 11, r] = pi[j, 8, r]
            comp[j, 12, r] = pi[j, 9, r]
    out[:, :, :] = 0.0
    for j in range(n - 1, -1, -1):
        p = parents[j]
        if p < 0:
            continue
        for r in range(lanes):
            m = comp[j, 0, r]
            px, py, pz = pos[j, 0, r], pos[j, 1, r], pos[j, 2, r]
            r00, r01, r02 = rot[j, 0, r], rot[j, 1, r], rot[j, 2, r]
            r10, r11, r12 = rot[j, 3, r], rot[j, 4, r], rot[j, 5, r]
            r20, r21, r22 = rot[j, 6, r], rot[j, 7, r], rot[j, 8, r]
            hx, hy, hz = comp[j, 1, r], comp[j, 2, r], comp[j, 3, r]
            c00, c01, c02 = comp[j, 4, r], comp[j, 5, r], comp[j, 6, r]
            c10, c11, c12 = comp[j, 7, r], comp[j, 8, r], comp[j, 9, r]
            c20, c21, c22 = comp[j, 10, r], comp[j, 11, r], comp[j, 12, r]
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
            comp[p, 4, r] = _moved(comp[p, 4, r], m, px, px, h0, h0, rr, True, pp, pc)
            rr = i00 * r10 + i01 * r11 + i02 * r12
            comp[p, 5, r] = _moved(comp[p, 5, r], m, px, py, h0, h1, rr, False, pp, pc)
            rr = i00 * r20 + i01 * r21 + i02 * r22
            comp[p, 6, r] = _moved(comp[p, 6, r], m, px, pz, h0, h2, rr, False, pp, pc)
            rr = i10 * r00 + i11 * r01 + i12 * r02
            comp[p, 7, r] = _moved(comp[p, 7, r], m, py, px, h1, h0, rr, False, pp, pc)
            rr = i10 * r10 + i11 * r11 + i12 * r12
            comp[p, 8, r] = _moved(comp[p, 8, r], m, py, py, h1, h1, rr, True, pp, pc)
            rr = i10 * r20 + i11 * r21 + i12 * r22
            comp[p, 9, r] = _moved(comp[p, 9, r], m, py, pz, h1, h2, rr, False, pp, pc)
            rr = i20 * r00 + i21 * r01 + i22 * r02
            comp[p, 10, r] = _moved(comp[p, 10, r], m, pz, px, h2, h0, rr, False, pp, pc)
            rr = i20 * r10 + i21 * r11 + i22 * r12
            comp[p, 11, r] = _moved(comp[p, 11, r], m, pz, py, h2, h1, rr, False, pp, pc)
            rr = i20 * r20 + i21 * r21 + i22 * r22
            comp[p, 12, r] = _moved(comp[p, 12, r], m, pz, pz, h2, h2, rr, True, pp, pc)
            comp[p, 0, r] += m
            comp[p, 1, r] += h0 + m * px
            comp[p, 2, r] += h1 + m * py
            comp[p, 3, r] += h2 + m * pz
    # tmp rows 0..5: [moment about the origin; force] of column i's unit motion, body frame.
    for i in range(n):
        zx, zy, zz = axis[i, 0], axis[i, 1], axis[i, 2]
        if kind[i] == 0:
            # Composite inertia times [z; 0]: moment I z, force z × h.
            for r in range(lanes):
                hx, hy, hz = comp[i, 1, r], comp[i, 2, r], comp[i, 3, r]
                f0 = comp[i, 4, r] * zx + comp[i, 5, r] * zy + comp[i, 6, r] * zz
                f1 = comp[i, 7, r] * zx + comp[i, 8, r] * zy + comp[i, 9, r] * zz
                f2 = comp[i, 10, r] * zx + comp[i, 11, r] * zy + comp[i, 12, r] * zz
                tmp[0, r], tmp[1, r], tmp[2, r] = f0, f1, f2
                tmp[3, r], tmp[4, r], tmp[5, r] = zy * hz - zz * hy, zz * hx - zx * hz, zx * hy - zy * hx
                out[i, i, r] = zx * f0 + zy * f1 + zz * f2
        else:
            # Times [0; z]: moment h × z, force m z.
            for r in range(lanes):
                hx, hy, hz = comp[i, 1, r], comp[i, 2, r], comp[i, 3, r]
                m = comp[i, 0, r]
                tmp[0, r], tmp[1, r], tmp[2, r] = hy * zz - hz * zy, hz * zx - hx * zz, hx * zy - hy * zx
                tmp[3, r], tmp[4, r], tmp[5, r] = m * zx, m * zy, m * zz
                out[i, i, r] = zx * tmp[3, r] + zy * tmp[4, r] + zz * tmp[5, r]
        j = i
        while parents[j] >= 0:
            # To the parent frame: f_p = R f, n_p = R n + p × (R f); then the parent's row of
            # column i is its axis against the moment (revolute) or the force (prismatic).
            p = parents[j]
            ax, ay, az = axis[p, 0], axis[p, 1], axis[p, 2]
            revolute = kind[p] == 0
            for r in range(lanes):
                r00, r01, r02 = rot[j, 0, r], rot[j, 1, r], rot[j, 2, r]
                r10, r11, r12 = rot[j, 3, r], rot[j, 4, r], rot[j, 5, r]
                r20, r21, r22 = rot[j, 6, r], rot[j, 7, r], rot[j, 8, r]
                nx, ny, nz = tmp[0, r], tmp[1, r], tmp[2, r]
                fx, fy, fz = tmp[3, r], tmp[4, r], tmp[5, r]
                gx = r00 * fx + r01 * fy + r02 * fz
                gy = r10 * fx + r11 * fy + r12 * fz
                gz = r20 * fx + r21 * fy + r22 * fz
                mx = r00 * nx + r01 * ny + r02 * nz
                my = r10 * nx + r11 * ny + r12 * nz
                mz = r20 * nx + r21 * ny + r22 * nz
                px, py, pz = pos[j, 0, r], pos[j, 1, r], pos[j, 2, r]
                mx = mx + (py * gz - pz * gy)
                my = my + (pz * gx - px * gz)
                mz = mz + (px * gy - py * gx)
                tmp[0, r], tmp[1, r], tmp[2, r] = mx, my, mz
                tmp[3, r], tmp[4, r], tmp[5, r] = gx, gy, gz
                if revolute:
                    v = ax * mx + ay * my + az * mz
                else:
                    v = ax * gx + ay * gy + az * gz
                out[p, i, r] = v
                out[i, p, r] = v
            j = p


@jit
def acceleration(q, qd, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, out):
    """q̈ (n, L) = (B + B_m)⁻¹ (u − c − g − F_v q̇ − F_c tanh(q̇/ε) − F_o) for every lane.

    pi (n, 10, L), dr (n, 4, L) armature, viscous, Coulomb, offset; ws from `workspace` (with
    the base set by `set_base`). A lane whose B + B_m is not positive definite gets ws ok = False
    (and NaN or inf accelerations).
    """
    rot, pos, kin, fm, bias, comp, bm, rhs, tmp, ok = ws
    n, lanes = q.shape
    kinematics(q, kind, r0, p0, axis, rot, pos, tmp)
    bias_torque(qd, parents, kind, axis, pi, rot, pos, kin, fm, bias)
    mass_matrix(parents, kind, axis, pi, rot, pos, comp, tmp, bm)
    for j in range(n):
        for r in range(lanes):
            bm[j, j, r] += dr[j, 0, r]
            rhs[j, r] = (
                u[j, r]
                - bias[j, r]
                - dr[j, 1, r] * qd[j, r]
                - dr[j, 2, r] * np.tanh(qd[j, r] / eps)
                - dr[j, 3, r]
            )
    if lanes >= 4:
        _solve_lanes(bm, rhs, tmp, ok, out)
    else:
        _solve_lane_by_lane(bm, rhs, ok, out)


# Cholesky B = L Lᵀ in place (lower; each entry minus its products in the order k = 0, 1, …),
# 1/L_jj once per column, then the two triangular solves. Two loop orders of the same arithmetic,
# so they give the same bits: across lanes (n³/6 short lane loops, which pay off from a few
# lanes on) and lane by lane (scalar, for one to three lanes). A pivot ≤ 0 flags its lane and
# gives NaN or inf accelerations; nothing branches inside the lane loops.


@jit
def _solve_lanes(bm, rhs, tmp, ok, out):
    n, lanes = rhs.shape
    for j in range(n):
        for k in range(j):
            for i in range(j, n):
                for r in range(lanes):
                    bm[i, j, r] -= bm[i, k, r] * bm[j, k, r]
        for r in range(lanes):
            ok[r] &= bm[j, j, r] > 0.0
            d = np.sqrt(bm[j, j, r])
            bm[j, j, r] = d
            tmp[0, r] = 1.0 / d
            out[j, r] = rhs[j, r]
        for i in range(j + 1, n):
            for r in range(lanes):
                bm[i, j, r] *= tmp[0, r]
    for j in range(n):
        for k in range(j):
            for r in range(lanes):
                out[j, r] -= bm[j, k, r] * out[k, r]
        for r in range(lanes):
            out[j, r] = out[j, r] / bm[j, j, r]
    for j in range(n - 1, -1, -1):
        for k in range(j + 1, n):
            for r in range(lanes):
                out[j, r] -= bm[k, j, r] * out[k, r]
        for r in range(lanes):
            out[j, r] = out[j, r] / bm[j, j, r]


@jit
def _solve_lane_by_lane(bm, rhs, ok, out):
    n, lanes = rhs.shape
    for r in range(lanes):
        for j in range(n):
            for k in range(j):
                for i in range(j, n):
                    bm[i, j, r] -= bm[i, k, r] * bm[j, k, r]
            ok[r] &= bm[j, j, r] > 0.0
            d = np.sqrt(bm[j, j, r])
            bm[j, j, r] = d
            inv = 1.0 / d
            out[j, r] = rhs[j, r]
            for i in range(j + 1, n):
                bm[i, j, r] *= inv
        for j in range(n):
            for k in range(j):
                out[j, r] -= bm[j, k, r] * out[k, r]
            out[j, r] = out[j, r] / bm[j, j, r]
        for j in range(n - 1, -1, -1):
            for k in range(j + 1, n):
                out[j, r] -= bm[k, j, r] * out[k, r]
            out[j, r] = out[j, r] / bm[j, j, r]


@jit
def forward_dynamics(q, qd, u, parents, kind, r0, p0, axis, pi, dr, gravity, eps):
    """q̈ (n, L) at states (n, L) of lanes with parameters pi (n, 10, L), dr (n, 4, L); ok (L,)."""
    n, lanes = q.shape
    ws = _workspace(n, lanes)
    set_base(ws[2], gravity)
    out = np.empty((n, lanes))
    acceleration(q, qd, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, out)
    return out, ws[9]


@jit
def _run_block(
    parents,
    kind,
    r0,
    p0,
    axis,
    pis,
    drives,
    gravity,
    eps,
    h,
    substeps,
    xd,
    ff,
    kp,
    kd,
    limit,
    x0,
    lo,
    hi,
    x,
    ubar,
    ok,
):
    """Integrate runs lo..hi−1 as the lanes of one block (see `closed_loop`)."""
    n = pis.shape[1]
    lanes = hi - lo
    steps = h.shape[0]
    constant = kp.shape[0] == 1
    pi = np.empty((n, 10, lanes))
    dr = np.empty((n, 4, lanes))
    for j in range(n):
        for c in range(10):
            for r in range(lanes):
                pi[j, c, r] = pis[lo + r, j, c]
        for c in range(4):
            for r in range(lanes):
                dr[j, c, r] = drives[lo + r, j, c]
    ws = _workspace(n, lanes)
    set_base(ws[2], gravity)
    # Flat state vectors (one loop per RK4 stage update), viewed (n, L) for the dynamics.
    size = n * lanes
    qf, vf, uf = np.empty(size), np.empty(size), np.empty(size)
    a1f, a2f, a3f, a4f = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    qtf, v2f, v3f, v4f = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    q, v, u = qf.reshape((n, lanes)), vf.reshape((n, lanes)), uf.reshape((n, lanes))
    a1, a2, a3, a4 = (
        a1f.reshape((n, lanes)),
        a2f.reshape((n, lanes)),
        a3f.reshape((n, lanes)),
        a4f.reshape((n, lanes)),
    )
    qt, v2, v3, v4 = (
        qtf.reshape((n, lanes)),
        v2f.reshape((n, lanes)),
        v3f.reshape((n, lanes)),
        v4f.reshape((n, lanes)),
    )
    for i in range(n):
        for r in range(lanes):
            q[i, r] = x0[lo + r, i]
            v[i, r] = x0[lo + r, n + i]
    for k in range(steps + 1):
        g = 0 if constant else k
        # The PD command of every lane (shared gains and desired state), then its saturation;
        # lane by lane (n² multiply-adds, cheaper scalar than as n² tiny lane loops).
        for r in range(lanes):
            for i in range(n):
                x[lo + r, i, k] = q[i, r]
                x[lo + r, n + i, k] = v[i, r]
            for i in range(n):
                s = ff[k, i]
                for j in range(n):
                    s += kp[g, i, j] * (xd[k, j] - q[j, r]) + kd[g, i, j] * (xd[k, n + j] - v[j, r])
                ubar[lo + r, i, k] = s
                u[i, r] = min(max(s, -limit[i]), limit[i])
        if k == steps:
            break
        dt = h[k]
        half = 0.5 * dt
        sixth = dt / 6.0
        for _ in range(substeps):
            acceleration(q, v, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a1)
            for e in range(size):
                qtf[e] = qf[e] + half * vf[e]
                v2f[e] = vf[e] + half * a1f[e]
            acceleration(qt, v2, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a2)
            for e in range(size):
                qtf[e] = qf[e] + half * v2f[e]
                v3f[e] = vf[e] + half * a2f[e]
            acceleration(qt, v3, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a3)
            for e in range(size):
                qtf[e] = qf[e] + dt * v3f[e]
                v4f[e] = vf[e] + dt * a3f[e]
            acceleration(qt, v4, u, parents, kind, r0, p0, axis, pi, dr, eps, ws, a4)
            for e in range(size):
                qf[e] += sixth * (vf[e] + 2.0 * v2f[e] + 2.0 * v3f[e] + v4f[e])
                vf[e] = vf[e] + sixth * (a1f[e] + 2.0 * a2f[e] + 2.0 * a3f[e] + a4f[e])
    for r in range(lanes):
        ok[lo + r] = ws[9][r]


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def closed_loop(
    parents, kind, r0, p0, axis, pis, drives, gravity, eps, h, substeps, xd, ff, kp, kd, limit, x0, blocks
):
    """Every run's closed loop; the runs are split into `blocks` blocks of lanes, one per thread.

    Returns x (R, 2n, K+1), ubar (R, n, K+1), ok (R,).
    """
    runs, n = pis.shape[0], pis.shape[1]
    steps = h.shape[0]
    x = np.empty((runs, 2 * n, steps + 1))
    ubar = np.empty((runs, n, steps + 1))
    ok = np.ones(runs, dtype=np.bool_)
    size = (runs + blocks - 1) // blocks
    for b in numba.prange(blocks):
        lo = b * size
        hi = min(runs, lo + size)
        if hi > lo:
            _run_block(
                parents,
                kind,
                r0,
                p0,
                axis,
                pis,
                drives,
                gravity,
                eps,
                h,
                substeps,
                xd,
                ff,
                kp,
                kd,
                limit,
                x0,
                lo,
                hi,
                x,
                ubar,
                ok,
            )
    return x, ubar, ok


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def mass_and_gravity(q, parents, kind, r0, p0, axis, pi, drives, gravity):
    """(B + B_m)(q) (N, n, n) and g(q) (N, n) for states q (N, n) of one robot, in blocks of lanes."""
    count, n = q.shape
    inertia = np.empty((count, n, n))
    grav = np.empty((count, n))
    width = 64
    for b in numba.prange((count + width - 1) // width):
        lo = b * width
        lanes = min(count, lo + width) - lo
        ws = _workspace(n, lanes)
        rot, pos, kin, fm, bias, comp, bm, _, tmp, _ = ws
        set_base(kin, gravity)
        ql = np.empty((n, lanes))
        zero = np.zeros((n, lanes))
        pil = np.empty((n, 10, lanes))
        for j in range(n):
            for r in range(lanes):
                ql[j, r] = q[lo + r, j]
            for c in range(10):
                for r in range(lanes):
                    pil[j, c, r] = pi[j, c]
        kinematics(ql, kind, r0, p0, axis, rot, pos, tmp)
        mass_matrix(parents, kind, axis, pil, rot, pos, comp, tmp, bm)
        bias_torque(zero, parents, kind, axis, pil, rot, pos, kin, fm, bias)
        for i in range(n):
            for j in range(n):
                for r in range(lanes):
                    inertia[lo + r, i, j] = bm[i, j, r]
            for r in range(lanes):
                inertia[lo + r, i, i] += drives[i, 0]
                grav[lo + r, i] = bias[i, r]
    return inertia, grav
