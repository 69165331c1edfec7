"""Numba-compiled regressor rows (imported only when numba is installed, see `compiled_regressor`).

Module-level functions, so numba's on-disk cache (``cache=True``) keeps them between runs.
The arithmetic is that of `dynid.pipeline.dynamics.recursion` (same frames, same features, same
wrench map), one sample at a time: per sample the forward recursion gives every body's motion
features b and every ancestor twist Zᵢⱼ; per body the (10, 6) matrix Aⱼᵀ = Σ_f b_f G_f is built
once from the nonzeros of G, and joint i's row block of body j is Aⱼᵀ Zᵢⱼ, only for i carrying
j (Atkeson, An & Hollerbach 1986; Khalil & Dombre, ch. 9): the rest of the row is zero.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)

# Drive column codes (see `dynid.pipeline.dynamics.compiled.DRIVE_CODES`).
_IA, _FV, _FC_SIGN, _FC_TANH, _FO = 0, 1, 2, 3, 4


@jit
def regressor_rows(
    q,
    qd,
    qdd,
    parents,
    revolute,
    rot_t,
    offset,
    slide,
    axis,
    base_acc,
    carries,
    g_feature,
    g_param,
    g_coord,
    g_sign,
    drive_codes,
    eps,
    out,
):
    """Write the regressor rows of samples q, qd, qdd (m, n) into out (m, n, p).

    rot_t (n, 3, 3, 3): Rⱼᵀ = rot_t[j, 0] + cos qⱼ rot_t[j, 1] + sin qⱼ rot_t[j, 2] (child from
    parent); offset, slide (n, 3): the child origin in the parent frame is offset + slide qⱼ;
    axis (n, 3); base_acc (3,) = −g; carries (n, n): joint i carries body j; G's nonzeros as
    (feature, parameter, twist coordinate, sign) with twist coordinates (u_x, u_y, u_z, v_x, v_y,
    v_z); drive_codes (k,) the drive columns per joint, eps the Coulomb ε (tanh code only).
    """
    m, n = q.shape
    k = drive_codes.shape[0]
    n_terms = g_feature.shape[0]
    w = np.empty((n, 3))
    wd = np.empty((n, 3))
    acc = np.empty((n, 3))
    z = np.zeros((n, n, 6))  # [body j, joint i, twist coordinate], zero unless i carries j
    at = np.empty((n, 10, 6))
    rt = np.empty((3, 3))
    d = np.empty(3)
    t = np.empty(3)
    b = np.empty(12)
    y = np.empty(10)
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
            ox, oy, oz = w[j, 0], w[j, 1], w[j, 2]
            b[0], b[1], b[2] = acc[j, 0], acc[j, 1], acc[j, 2]
            b[3], b[4], b[5] = wd[j, 0], wd[j, 1], wd[j, 2]
            b[6], b[7], b[8] = ox * oy, ox * oz, oy * oz
            b[9], b[10], b[11] = ox * ox, oy * oy, oz * oz
            for c_ in range(10):
                for r in range(6):
                    at[j, c_, r] = 0.0
            for e in range(n_terms):
                at[j, g_param[e], g_coord[e]] += g_sign[e] * b[g_feature[e]]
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
        for i in range(n):
            for j in range(n):
                base = 10 * j
                if carries[i, j]:
                    for c_ in range(10):
                        y[c_] = 0.0
                        for r in range(6):
                            y[c_] += at[j, c_, r] * z[j, i, r]
                        out[s, i, base + c_] = y[c_]
                else:
                    for c_ in range(10):
                        out[s, i, base + c_] = 0.0
            for col in range(10 * n, 10 * n + k * n):
                out[s, i, col] = 0.0
            for c_ in range(k):
                code = drive_codes[c_]
                if code == _IA:
                    value = qdd[s, i]
                elif code == _FV:
                    value = qd[s, i]
                elif code == _FC_SIGN:
                    value = np.sign(qd[s, i])
                elif code == _FC_TANH:
                    value = np.tanh(qd[s, i] / eps)
                else:
                    value = 1.0
                out[s, i, 10 * n + k * i + c_] = value
