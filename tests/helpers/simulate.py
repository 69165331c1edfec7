"""Shared pieces of the simulator tests: analytic trajectories and a naive sequential reference.

The reference simulator is deliberately the obvious loop (one state, one step at a time)
built on the lead's `dynamics.dynamics_terms`, so the batched closed loop of
`pipeline/sim/simulate.py` and `pipeline/sim/plant.py` are checked against code that
shares neither their algorithm nor their dynamics implementation.
"""

from __future__ import annotations

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import dynamics_terms
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.sim import kernel

ENGINES = [
    "numpy",
    pytest.param("compiled", marks=pytest.mark.skipif(not kernel.available(), reason="no numba")),
]
"""The simulator's engines as test parameters (the compiled one where numba is installed)."""


def cosine_trajectory(
    model: RobotModel,
    duration: float,
    rate: float = 1000.0,
    *,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    seed: int = 0,
    fraction: float = 0.4,
) -> Log:
    """q_j(t) = q0_j + A_j (1 − cos ω_j t) + v0_j t, at rest at q0 when v0 is None.

    Amplitudes and frequencies keep |q̇| and |q̈| within `fraction` of the velocity and
    acceleration limits (where the robot gives them) and q within the position limits.
    """
    n = model.n_dof
    rng = np.random.default_rng(seed)
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(bounded, 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)), 0.0)
    half = np.where(bounded, 0.5 * (np.where(bounded, hi, 0.0) - np.where(bounded, lo, 0.0)), np.pi)
    q0 = mid if q0 is None else np.asarray(q0, dtype=float)
    amp = np.minimum(0.4, 0.2 * half) * rng.choice([-1.0, 1.0], n)
    vel = np.where(np.isfinite(model.limit_array("velocity")), model.limit_array("velocity"), 3.0)
    acc = np.where(np.isfinite(model.limit_array("acceleration")), model.limit_array("acceleration"), 10.0)
    omega = 2 * np.pi * rng.uniform(0.15, 0.4, n)
    omega = np.minimum(omega, np.minimum(fraction * vel / np.abs(amp), np.sqrt(fraction * acc / np.abs(amp))))
    t = np.arange(round(duration * rate) + 1) / rate
    wt = np.outer(t, omega)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    q = q0 + amp * (1 - np.cos(wt)) + v0 * t[:, None]
    qd = amp * omega * np.sin(wt) + v0
    qdd = amp * omega**2 * np.cos(wt)
    return Log(
        t_ns=np.round(t * 1e9).astype(np.int64),
        joint_names=model.joint_names,
        position=q,
        velocity=qd,
        acceleration=qdd,
    )


def reference_run(
    truth: RobotModel,
    q_des: np.ndarray,
    qd_des: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    limit: np.ndarray,
    period: float,
    substeps: int,
    eps: float,
    *,
    diagonal_inverse: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step the PD loop one control period at a time with RK4; returns q, q̇, u at the instants.

    `diagonal_inverse` replaces (B + B_m)⁻¹ by the inverse of its diagonal: a wrong simulator
    that drops the inertial coupling between the joints.
    """
    steps = q_des.shape[0] - 1
    n = truth.n_dof
    q, v = q_des[0].copy(), qd_des[0].copy()
    out_q, out_v, out_u = [q.copy()], [v.copy()], []

    def accel(qq: np.ndarray, vv: np.ndarray, uu: np.ndarray) -> np.ndarray:
        inertia, bias = dynamics_terms(truth, qq, vv, coulomb_eps=eps)
        if diagonal_inverse:
            return (uu - bias[0]) / np.diag(inertia[0])
        return np.linalg.solve(inertia[0], uu - bias[0])

    h = period / substeps
    for k in range(steps + 1):
        u = np.clip(kp @ (q_des[k] - q) + kd @ (qd_des[k] - v) + ff[k], -limit, limit)
        out_u.append(u)
        if k == steps:
            break
        for _ in range(substeps):
            a1 = accel(q, v, u)
            q2, v2 = q + h / 2 * v, v + h / 2 * a1
            a2 = accel(q2, v2, u)
            q3, v3 = q + h / 2 * v2, v + h / 2 * a2
            a3 = accel(q3, v3, u)
            q4, v4 = q + h * v3, v + h * a3
            a4 = accel(q4, v4, u)
            q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        out_q.append(q.copy())
        out_v.append(v.copy())
    assert len(out_q) == steps + 1
    assert out_u[0].shape == (n,)
    return np.array(out_q), np.array(out_v), np.array(out_u)


def mechanical_energy(model: RobotModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """½ q̇ᵀ (B + B_m) q̇ − Σ m_i gᵀ c_i (N,), from the lead's mass matrix and forward kinematics."""
    from dynid.pipeline.dynamics.equations import forward_kinematics, mass_matrix

    inertia = mass_matrix(model, q, armature=True)
    kinetic = 0.5 * np.einsum("ni,nij,nj->n", qd, inertia, qd)
    poses = forward_kinematics(model, q)
    pis = np.asarray(model.inertials)
    first_moment = poses[:, :, :3, 3] * pis[None, :, 0, None] + np.einsum(
        "nbij,bj->nbi", poses[:, :, :3, :3], pis[:, 1:4]
    )
    return kinetic - np.einsum("i,nbi->n", np.asarray(model.gravity), first_moment)
