"""Numba-compiled functions of `dynid.pipeline.sim.kernel` (imported only when numba is installed).

Module-level functions, so numba's on-disk cache (``cache=True``) keeps them between runs.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)


@jit
def kinematics(q, kind, r0, p0, axis, rot, pos):
    n = q.shape[0]
    for j in range(n):
        if kind[j] == 0:
            x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
            c, s = np.cos(q[j]), np.sin(q[j])
            t = 1.0 - c
            rk = np.empty((3, 3))
            rk[0, 0], rk[0, 1], rk[0, 2] = c + x * x * t, x * y * t - z * s, x * z * t + y * s
            rk[1, 0], rk[1, 1], rk[1, 2] = y * x * t + z * s, c + y * y * t, y * z * t - x * s
            rk[2, 0], rk[2, 1], rk[2, 2] = z * x * t - y * s, z * y * t + x * s, c + z * z * t
            for a in range(3):
                for b in range(3):
                    rot[j, a, b] = r0[j, a, 0] * rk[0, b] + r0[j, a, 1] * rk[1, b] + r0[j, a, 2] * rk[2, b]
                pos[j, a] = p0[j, a]
        else:
            for a in range(3):
                for b in range(3):
                    rot[j, a, b] = r0[j, a, b]
                pos[j, a] = p0[j, a] + q[j] * (
                    r0[j, a, 0] * axis[j, 0] + r0[j, a, 1] * axis[j, 1] + r0[j, a, 2] * axis[j, 2]
                )


@jit
def cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit
def bias_torque(qd, parents, kind, axis, pi, gravity, rot, pos, out):
    """c + g by Newton–Euler (no friction), body frames, base accelerating at −g."""
    n = qd.shape[0]
    w = np.zeros((n, 3))
    al = np.zeros((n, 3))
    acc = np.zeros((n, 3))
    force = np.zeros((n, 3))
    moment = np.zeros((n, 3))
    wp = np.zeros(3)
    alp = np.zeros(3)
    ap = np.zeros(3)
    t1 = np.zeros(3)
    t2 = np.zeros(3)
    t3 = np.zeros(3)
    for j in range(n):
        p = parents[j]
        if p < 0:
            for a in range(3):
                wp[a], alp[a], ap[a] = 0.0, 0.0, -gravity[a]
        else:
            for a in range(3):
                wp[a], alp[a], ap[a] = w[p, a], al[p, a], acc[p, a]
        # a_p + α_p × p + ω_p × (ω_p × p), in the parent frame.
        cross(alp, pos[j], t1)
        cross(wp, pos[j], t2)
        cross(wp, t2, t3)
        for a in range(3):
            t1[a] += ap[a] + t3[a]
        for b in range(3):
            w[j, b] = rot[j, 0, b] * wp[0] + rot[j, 1, b] * wp[1] + rot[j, 2, b] * wp[2]
            al[j, b] = rot[j, 0, b] * alp[0] + rot[j, 1, b] * alp[1] + rot[j, 2, b] * alp[2]
            acc[j, b] = rot[j, 0, b] * t1[0] + rot[j, 1, b] * t1[1] + rot[j, 2, b] * t1[2]
        for a in range(3):
            t2[a] = axis[j, a] * qd[j]
        cross(w[j], t2, t3)
        if kind[j] == 0:
            for a in range(3):
                w[j, a] += t2[a]
                al[j, a] += t3[a]
        else:
            for a in range(3):
                acc[j, a] += 2.0 * t3[a]
    for j in range(n - 1, -1, -1):
        m = pi[j, 0]
        h = pi[j, 1:4]
        inertia = np.empty((3, 3))
        inertia[0, 0], inertia[0, 1], inertia[0, 2] = pi[j, 4], pi[j, 5], pi[j, 6]
        inertia[1, 0], inertia[1, 1], inertia[1, 2] = pi[j, 5], pi[j, 7], pi[j, 8]
        inertia[2, 0], inertia[2, 1], inertia[2, 2] = pi[j, 6], pi[j, 8], pi[j, 9]
        # f = m a + α × h + ω × (ω × h); n = I α + ω × (I ω) + h × a (about the origin).
        cross(al[j], h, t1)
        cross(w[j], h, t2)
        cross(w[j], t2, t3)
        for a in range(3):
            force[j, a] += m * acc[j, a] + t1[a] + t3[a]
        for a in range(3):
            t1[a] = inertia[a, 0] * w[j, 0] + inertia[a, 1] * w[j, 1] + inertia[a, 2] * w[j, 2]
        cross(w[j], t1, t2)
        cross(h, acc[j], t3)
        for a in range(3):
            moment[j, a] += (
                inertia[a, 0] * al[j, 0] + inertia[a, 1] * al[j, 1] + inertia[a, 2] * al[j, 2] + t2[a] + t3[a]
            )
        if kind[j] == 0:
            out[j] = axis[j, 0] * moment[j, 0] + axis[j, 1] * moment[j, 1] + axis[j, 2] * moment[j, 2]
        else:
            out[j] = axis[j, 0] * force[j, 0] + axis[j, 1] * force[j, 1] + axis[j, 2] * force[j, 2]
        p = parents[j]
        if p >= 0:
            for a in range(3):
                t1[a] = rot[j, a, 0] * force[j, 0] + rot[j, a, 1] * force[j, 1] + rot[j, a, 2] * force[j, 2]
                t2[a] = (
                    rot[j, a, 0] * moment[j, 0] + rot[j, a, 1] * moment[j, 1] + rot[j, a, 2] * moment[j, 2]
                )
            cross(pos[j], t1, t3)
            for a in range(3):
                force[p, a] += t1[a]
                moment[p, a] += t2[a] + t3[a]


@jit
def mass_matrix(parents, kind, axis, pi, rot, pos, out):
    """B(q) by composite rigid bodies (entries of other branches are left as they are: zero them).

    Composite inertias are kept as 10 parameters about each body origin (mass, first moment h,
    inertia I); a child's move to its parent's frame is h' = R h + m p,
    I' = R I Rᵀ − m [p]×² − [p]×[R h]× − [R h]×[p]× (the parallel-axis theorem about a moved point).
    """
    n = parents.shape[0]
    cm = np.empty(n)
    ch = np.empty((n, 3))
    ci = np.empty((n, 3, 3))
    for j in range(n):
        cm[j] = pi[j, 0]
        ch[j, 0], ch[j, 1], ch[j, 2] = pi[j, 1], pi[j, 2], pi[j, 3]
        ci[j, 0, 0], ci[j, 0, 1], ci[j, 0, 2] = pi[j, 4], pi[j, 5], pi[j, 6]
        ci[j, 1, 0], ci[j, 1, 1], ci[j, 1, 2] = pi[j, 5], pi[j, 7], pi[j, 8]
        ci[j, 2, 0], ci[j, 2, 1], ci[j, 2, 2] = pi[j, 6], pi[j, 8], pi[j, 9]
    ri = np.empty((3, 3))
    rh = np.empty(3)
    for j in range(n - 1, -1, -1):
        p = parents[j]
        if p < 0:
            continue
        m = cm[j]
        px, py, pz = pos[j, 0], pos[j, 1], pos[j, 2]
        for a in range(3):
            rh[a] = rot[j, a, 0] * ch[j, 0] + rot[j, a, 1] * ch[j, 1] + rot[j, a, 2] * ch[j, 2]
        for a in range(3):
            for b in range(3):
                ri[a, b] = (
                    rot[j, a, 0] * ci[j, 0, b] + rot[j, a, 1] * ci[j, 1, b] + rot[j, a, 2] * ci[j, 2, b]
                )
        # −[p]×² = (pᵀp) 1 − p pᵀ; −([p]×[c]× + [c]×[p]×) = 2 (pᵀc) 1 − p cᵀ − c pᵀ for c = R h.
        pp = px * px + py * py + pz * pz
        pc = px * rh[0] + py * rh[1] + pz * rh[2]
        pv = (px, py, pz)
        for a in range(3):
            for b in range(3):
                rr = ri[a, 0] * rot[j, b, 0] + ri[a, 1] * rot[j, b, 1] + ri[a, 2] * rot[j, b, 2]
                extra = -m * pv[a] * pv[b] - pv[a] * rh[b] - rh[a] * pv[b]
                if a == b:
                    extra += m * pp + 2.0 * pc
                ci[p, a, b] += rr + extra
        cm[p] += m
        for a in range(3):
            ch[p, a] += rh[a] + m * pv[a]
    fvec = np.empty(6)  # [moment about the origin; force], body frame
    fnew = np.empty(6)
    for i in range(n):
        zx, zy, zz = axis[i, 0], axis[i, 1], axis[i, 2]
        hx, hy, hz = ch[i, 0], ch[i, 1], ch[i, 2]
        if kind[i] == 0:
            # Composite inertia times [z; 0]: moment I z, force z × h.
            for a in range(3):
                fvec[a] = ci[i, a, 0] * zx + ci[i, a, 1] * zy + ci[i, a, 2] * zz
            fvec[3], fvec[4], fvec[5] = zy * hz - zz * hy, zz * hx - zx * hz, zx * hy - zy * hx
            out[i, i] = zx * fvec[0] + zy * fvec[1] + zz * fvec[2]
        else:
            # Times [0; z]: moment h × z, force m z.
            fvec[0], fvec[1], fvec[2] = hy * zz - hz * zy, hz * zx - hx * zz, hx * zy - hy * zx
            fvec[3], fvec[4], fvec[5] = cm[i] * zx, cm[i] * zy, cm[i] * zz
            out[i, i] = zx * fvec[3] + zy * fvec[4] + zz * fvec[5]
        j = i
        while parents[j] >= 0:
            # To the parent frame: f_p = R f, n_p = R n + p × (R f).
            for a in range(3):
                fnew[3 + a] = rot[j, a, 0] * fvec[3] + rot[j, a, 1] * fvec[4] + rot[j, a, 2] * fvec[5]
                fnew[a] = rot[j, a, 0] * fvec[0] + rot[j, a, 1] * fvec[1] + rot[j, a, 2] * fvec[2]
            px, py, pz = pos[j, 0], pos[j, 1], pos[j, 2]
            fnew[0] += py * fnew[5] - pz * fnew[4]
            fnew[1] += pz * fnew[3] - px * fnew[5]
            fnew[2] += px * fnew[4] - py * fnew[3]
            for a in range(6):
                fvec[a] = fnew[a]
            j = parents[j]
            if kind[j] == 0:
                v = axis[j, 0] * fvec[0] + axis[j, 1] * fvec[1] + axis[j, 2] * fvec[2]
            else:
                v = axis[j, 0] * fvec[3] + axis[j, 1] * fvec[4] + axis[j, 2] * fvec[5]
            out[j, i] = v
            out[i, j] = v


@jit
def acceleration(q, qd, u, parents, kind, r0, p0, axis, pi, drives, gravity, eps, out):
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    kinematics(q, kind, r0, p0, axis, rot, pos)
    bias = np.empty(n)
    bias_torque(qd, parents, kind, axis, pi, gravity, rot, pos, bias)
    b = np.zeros((n, n))  # bodies on other branches do not couple
    mass_matrix(parents, kind, axis, pi, rot, pos, b)
    rhs = np.empty(n)
    for j in range(n):
        b[j, j] += drives[j, 0]
        rhs[j] = u[j] - bias[j] - drives[j, 1] * qd[j] - drives[j, 2] * np.tanh(qd[j] / eps) - drives[j, 3]
    # Cholesky B = L Lᵀ in place (lower), then two triangular solves.
    for j in range(n):
        s = b[j, j]
        for k in range(j):
            s -= b[j, k] * b[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        b[j, j] = d
        for i in range(j + 1, n):
            s = b[i, j]
            for k in range(j):
                s -= b[i, k] * b[j, k]
            b[i, j] = s / d
    for j in range(n):
        s = rhs[j]
        for k in range(j):
            s -= b[j, k] * out[k]
        out[j] = s / b[j, j]
    for j in range(n - 1, -1, -1):
        s = out[j]
        for k in range(j + 1, n):
            s -= b[k, j] * out[k]
        out[j] = s / b[j, j]
    return True


@numba.njit(cache=True, nogil=True, parallel=True)
def closed_loop(
    parents, kind, r0, p0, axis, pis, drives, gravity, eps, h, substeps, xd, ff, kp, kd, limit, x0
):
    runs, n = pis.shape[0], pis.shape[1]
    steps = h.shape[0]
    x = np.empty((runs, steps + 1, 2 * n))
    ubar = np.empty((runs, steps + 1, n))
    ok = np.ones(runs, dtype=np.bool_)
    constant = kp.shape[0] == 1
    for r in numba.prange(runs):
        q = x0[r, :n].copy()
        v = x0[r, n:].copy()
        u = np.empty(n)
        a1, a2, a3, a4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        qt, vt = np.empty(n), np.empty(n)
        v2, v3, v4 = np.empty(n), np.empty(n), np.empty(n)
        for k in range(steps + 1):
            g = 0 if constant else k
            for i in range(n):
                x[r, k, i] = q[i]
                x[r, k, n + i] = v[i]
            for i in range(n):
                s = ff[k, i]
                for j in range(n):
                    s += kp[g, i, j] * (xd[k, j] - q[j]) + kd[g, i, j] * (xd[k, n + j] - v[j])
                ubar[r, k, i] = s
                u[i] = min(max(s, -limit[i]), limit[i])
            if k == steps:
                break
            dt = h[k]
            half = 0.5 * dt
            pi, dr = pis[r], drives[r]
            for _ in range(substeps):
                good = acceleration(q, v, u, parents, kind, r0, p0, axis, pi, dr, gravity, eps, a1)
                for i in range(n):
                    qt[i] = q[i] + half * v[i]
                    v2[i] = v[i] + half * a1[i]
                good &= acceleration(qt, v2, u, parents, kind, r0, p0, axis, pi, dr, gravity, eps, a2)
                for i in range(n):
                    qt[i] = q[i] + half * v2[i]
                    v3[i] = v[i] + half * a2[i]
                good &= acceleration(qt, v3, u, parents, kind, r0, p0, axis, pi, dr, gravity, eps, a3)
                for i in range(n):
                    qt[i] = q[i] + dt * v3[i]
                    v4[i] = v[i] + dt * a3[i]
                good &= acceleration(qt, v4, u, parents, kind, r0, p0, axis, pi, dr, gravity, eps, a4)
                if not good:
                    ok[r] = False
                for i in range(n):
                    q[i] += dt / 6.0 * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
                    vt[i] = v[i] + dt / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
                for i in range(n):
                    v[i] = vt[i]
    return x, ubar, ok


@numba.njit(cache=True, nogil=True, parallel=True)
def mass_and_gravity(q, parents, kind, r0, p0, axis, pi, drives, gravity):
    """(B + B_m)(q) (N, n, n) and g(q) (N, n) for states q (N, n) of one robot."""
    count, n = q.shape
    inertia = np.zeros((count, n, n))
    grav = np.empty((count, n))
    for k in numba.prange(count):
        rot = np.empty((n, 3, 3))
        pos = np.empty((n, 3))
        kinematics(q[k], kind, r0, p0, axis, rot, pos)
        mass_matrix(parents, kind, axis, pi, rot, pos, inertia[k])
        for j in range(n):
            inertia[k, j, j] += drives[j, 0]
        bias_torque(np.zeros(n), parents, kind, axis, pi, gravity, rot, pos, grav[k])
    return inertia, grav
