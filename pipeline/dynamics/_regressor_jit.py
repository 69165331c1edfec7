"""Numba-compiled regressor rows (imported only when numba is installed, see `compiled`).

Module-level functions, so numba's on-disk cache (``cache=True``) keeps them between runs.
The arithmetic is that of `dynid.pipeline.dynamics.recursion` (same frames, same features, same
wrench map), one sample at a time: the forward recursion gives every body's ω, ω̇, a − g and
every ancestor twist Zᵢⱼ; then joint i's row block of body j is Aⱼᵀ Zᵢⱼ, only for the joints i
that carry j (Atkeson, An & Hollerbach 1986; Khalil & Dombre, ch. 9), zero elsewhere.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)

# Drive column codes (see `dynid.pipeline.dynamics.compiled.DRIVE_CODES`).
_IA, _FV, _FC = 0, 1, 2


@jit
def _body_rows(
    s: int,
    j: int,
    acc: np.ndarray,
    wd: np.ndarray,
    w: np.ndarray,
    z: np.ndarray,
    carries: np.ndarray,
    out: np.ndarray,
) -> None:
    """Body j's block of every row: Aⱼᵀ Zᵢⱼ where joint i carries j, else zero.

    acc = a − g, wd = ω̇, w = ω (n, 3) of the bodies in their frames; z (n, n, 6) the twists
    Zᵢⱼ as [j, i, (u, v)]; out (m, n, p) the rows, of sample s here. (Whole arrays, not views of
    them: a view costs numba a reference count per call.)
    Aⱼ's entries are those of `dynid.pipeline.dynamics.recursion._BODY_MATRIX` (the features'
    map G, `wrench_map`), written out so that its structural zeros cost nothing: the mass sees
    v·a, the first moments a × u + Kᵀ v with K = [ω̇]× + [ω]×², the inertia uᵀ(L(ω̇) + [ω]× L(ω)).
    """
    ax, ay, az = acc[j, 0], acc[j, 1], acc[j, 2]
    dx, dy, dz = wd[j, 0], wd[j, 1], wd[j, 2]
    wx, wy, wz = w[j, 0], w[j, 1], w[j, 2]
    wxy, wxz, wyz = wx * wy, wx * wz, wy * wz
    wxx, wyy, wzz = wx * wx, wy * wy, wz * wz
    # Kᵀ, row by row (the first moments' coefficients of v).
    k00, k01, k02 = -wyy - wzz, wxy - dz, wxz + dy
    k10, k11, k12 = wxy + dz, -wxx - wzz, wyz - dx
    k20, k21, k22 = wxz - dy, wyz + dx, -wxx - wyy
    # The inertia columns' coefficients of u (Ixy, Ixz, Iyz: two entries each per axis).
    xy_x, xy_y, xy_z = dy - wxz, dx + wyz, wxx - wyy
    xz_x, xz_y, xz_z = dz + wxy, wzz - wxx, dx - wyz
    yz_x, yz_y, yz_z = wyy - wzz, dz - wxy, dy + wxz
    base = 10 * j
    for i in range(z.shape[0]):
        if not carries[i, j]:
            for c in range(10):
                out[s, i, base + c] = 0.0
            continue
        ux, uy, uz = z[j, i, 0], z[j, i, 1], z[j, i, 2]
        vx, vy, vz = z[j, i, 3], z[j, i, 4], z[j, i, 5]
        out[s, i, base] = vx * ax + vy * ay + vz * az
        out[s, i, base + 1] = uz * ay - uy * az + vx * k00 + vy * k10 + vz * k20
        out[s, i, base + 2] = ux * az - uz * ax + vx * k01 + vy * k11 + vz * k21
        out[s, i, base + 3] = uy * ax - ux * ay + vx * k02 + vy * k12 + vz * k22
        out[s, i, base + 4] = ux * dx + uy * wxz - uz * wxy
        out[s, i, base + 5] = ux * xy_x + uy * xy_y + uz * xy_z
        out[s, i, base + 6] = ux * xz_x + uy * xz_y + uz * xz_z
        out[s, i, base + 7] = uy * dy + uz * wxy - ux * wyz
        out[s, i, base + 8] = ux * yz_x + uy * yz_y + uz * yz_z
        out[s, i, base + 9] = ux * wyz - uy * wxz + uz * dz


# One body on purpose (a compiled kernel may keep a long body where splitting costs speed). Its
# split into helpers was measured with benchmarks/bench_regressor.py (100 000 samples, best of 5,
# alternating with this body in one session; the inlined variant's rows checked bit-identical): the
# per-joint steps as `inline="always"` or plain compiled helpers (`_motion`, `_twists`,
# `_drive_columns`, called per sample and joint) took 0.15-0.16 s on the UR5 and 0.19 s on the
# Panda against 0.055-0.057 s and 0.067-0.072 s here (2.7x slower); the forward recursion as one
# compiled helper per sample 0.064-0.067 s and 0.078-0.082 s (10-15 % slower). Each such call
# passes a dozen arrays and runs N or N·n times per call of the kernel.
@jit
def regressor_rows(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    parents: np.ndarray,
    revolute: np.ndarray,
    rot_t: np.ndarray,
    offset: np.ndarray,
    slide: np.ndarray,
    axis: np.ndarray,
    base_acc: np.ndarray,
    carries: np.ndarray,
    drive_codes: np.ndarray,
    coulomb: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write the regressor rows of samples q, qd, qdd (m, n) into out (m, n, p).

    rot_t (n, 3, 3, 3): Rⱼᵀ = rot_t[j, 0] + cos qⱼ rot_t[j, 1] + sin qⱼ rot_t[j, 2] (child from
    parent); offset, slide (n, 3): the child origin in the parent frame is offset + slide qⱼ;
    axis (n, 3); base_acc (3,) = −g; carries (n, n): joint i carries body j; drive_codes (k,)
    the drive columns per joint; coulomb (m, n) the Coulomb column's signal.
    """
    m, n = q.shape
    k = drive_codes.shape[0]
    w = np.empty((n, 3))
    wd = np.empty((n, 3))
    acc = np.empty((n, 3))
    z = np.zeros((n, n, 6))  # [body j, joint i, twist coordinate], zero unless i carries j
    rt = np.empty((3, 3))
    d = np.empty(3)
    t = np.empty(3)
    for s in range(m):
        for j in range(n):
            if revolute[j]:
                c, sn = np.cos(q[s, j]), np.sin(q[s, j])
                for r in range(3):
                    for col in range(3):
                        rt[r, col] = rot_t[j, 0, r, col] + c * rot_t[j, 1, r, col] + sn * rot_t[j, 2, r, col]
                    d[r] = offset[j, r]
            else:
                for r in range(3):
                    for col in range(3):
                        rt[r, col] = rot_t[j, 0, r, col]
                    d[r] = offset[j, r] + slide[j, r] * q[s, j]
            p = parents[j]
            # The parent's motion at the child origin: a_p + ω̇_p × d + ω_p × (ω_p × d).
            if p < 0:
                for r in range(3):
                    t[r] = base_acc[r]
                wx, wy, wz, ax, ay, az = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            else:
                wx, wy, wz = w[p, 0], w[p, 1], w[p, 2]
                ax, ay, az = wd[p, 0], wd[p, 1], wd[p, 2]
                cx = wy * d[2] - wz * d[1]
                cy = wz * d[0] - wx * d[2]
                cz = wx * d[1] - wy * d[0]
                t[0] = acc[p, 0] + (ay * d[2] - az * d[1]) + (wy * cz - wz * cy)
                t[1] = acc[p, 1] + (az * d[0] - ax * d[2]) + (wz * cx - wx * cz)
                t[2] = acc[p, 2] + (ax * d[1] - ay * d[0]) + (wx * cy - wy * cx)
            ex, ey, ez = axis[j, 0], axis[j, 1], axis[j, 2]
            vd, vdd = qd[s, j], qdd[s, j]
            for r in range(3):
                w[j, r] = rt[r, 0] * wx + rt[r, 1] * wy + rt[r, 2] * wz
                wd[j, r] = rt[r, 0] * ax + rt[r, 1] * ay + rt[r, 2] * az
                acc[j, r] = rt[r, 0] * t[0] + rt[r, 1] * t[1] + rt[r, 2] * t[2]
            # ω_in × (e q̇): the joint's own motion added after the parent's is moved in.
            ix, iy, iz = w[j, 0], w[j, 1], w[j, 2]
            sx = (iy * ez - iz * ey) * vd
            sy = (iz * ex - ix * ez) * vd
            sz = (ix * ey - iy * ex) * vd
            if revolute[j]:
                wd[j, 0] += ex * vdd + sx
                wd[j, 1] += ey * vdd + sy
                wd[j, 2] += ez * vdd + sz
                w[j, 0] += ex * vd
                w[j, 1] += ey * vd
                w[j, 2] += ez * vd
            else:
                acc[j, 0] += ex * vdd + 2.0 * sx
                acc[j, 1] += ey * vdd + 2.0 * sy
                acc[j, 2] += ez * vdd + 2.0 * sz
            # Twists: the joint's own axis through the body origin, then the parent's twists
            # (u, v) moved to this origin (u, v + u × d) and turned into this frame.
            for r in range(6):
                z[j, j, r] = 0.0
            if revolute[j]:
                z[j, j, 0], z[j, j, 1], z[j, j, 2] = ex, ey, ez
            else:
                z[j, j, 3], z[j, j, 4], z[j, j, 5] = ex, ey, ez
            if p >= 0:
                for i in range(n):
                    if not carries[i, p]:
                        continue
                    ux, uy, uz = z[p, i, 0], z[p, i, 1], z[p, i, 2]
                    vx = z[p, i, 3] + (uy * d[2] - uz * d[1])
                    vy = z[p, i, 4] + (uz * d[0] - ux * d[2])
                    vz = z[p, i, 5] + (ux * d[1] - uy * d[0])
                    for r in range(3):
                        z[j, i, r] = rt[r, 0] * ux + rt[r, 1] * uy + rt[r, 2] * uz
                        z[j, i, 3 + r] = rt[r, 0] * vx + rt[r, 1] * vy + rt[r, 2] * vz
        # Row i: body j's block where joint i carries it, zero elsewhere, then the drive columns.
        for j in range(n):
            _body_rows(s, j, acc, wd, w, z, carries, out)
        for i in range(n):
            for col in range(10 * n, 10 * n + k * n):
                out[s, i, col] = 0.0
            for c_ in range(k):
                code = drive_codes[c_]
                if code == _IA:
                    value = qdd[s, i]
                elif code == _FV:
                    value = qd[s, i]
                elif code == _FC:
                    value = coulomb[s, i]
                else:
                    value = 1.0
                out[s, i, 10 * n + k * i + c_] = value
