"""Known-truth rehearsals for the physical-consistency, export, payload and drive-gain tests.

The truth is the robot file's arm with every body's mass, COM and inertia about the COM
scaled by seeded factors within ±`pct` % (so it stays physically consistent) and distinct
drive parameters; torques come from the lead's inverse dynamics on analytic sines, so the
states are exact (no differentiation error).
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import EffortKind, Log, write_log_csv
from dynid.pipeline.model.robot import Drive, RobotModel, inertia_matrix, inertial_vector

from helpers.identify import sines


def com_parameters(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, COM, inertia about the COM) of 10 standard parameters about the frame origin."""
    m = float(pi[0])
    c = np.asarray(pi[1:4]) / m
    return m, c, inertia_matrix(pi) - m * (c @ c * np.eye(3) - np.outer(c, c))


def perturbed_truth(model: RobotModel, pct: float = 10.0, seed: int = 0) -> RobotModel:
    """A physically consistent truth near `model`, with non-zero drives (no offset)."""
    rng = np.random.default_rng(seed)
    rows = []
    for pi in np.asarray(model.inertials):
        m, c, ic = com_parameters(pi)
        f = 1 + rng.uniform(-pct, pct, 5) / 100
        rows.append(inertial_vector(m * f[0], c * f[1:4], ic * f[4]))
    n = model.n_dof
    drives = tuple(
        Drive(armature=0.02 * (i + 1), viscous=0.3 + 0.05 * i, coulomb=0.5 - 0.04 * i, offset=0.0)
        for i in range(n)
    )
    return model.with_inertials(np.array(rows)).with_drives(drives)


def with_payload(model: RobotModel, mass: float, com: np.ndarray, inertia_com: np.ndarray) -> RobotModel:
    """`model` with a payload rigidly added to the last body (its frame)."""
    inert = np.array(model.inertials, dtype=float)
    inert[-1] += inertial_vector(mass, np.asarray(com, dtype=float), np.asarray(inertia_com, dtype=float))
    return model.with_inertials(inert)


def exact_states(
    truth: RobotModel,
    duration_s: float,
    rate_hz: float,
    *,
    seed: int,
    noise_pct: float = 0.0,
    noise_seed: int = 1,
) -> Log:
    """A state log (t, q, q̇, q̈, τ) of sines with exact torques (+ Gaussian noise, % of each joint's RMS)."""
    t, q, qd, qdd = sines(truth, duration_s, rate_hz, seed=seed)
    tau = inverse_dynamics(truth, q, qd, qdd)
    if noise_pct > 0:
        rms = np.sqrt(np.mean(tau**2, axis=0))
        tau = tau + np.random.default_rng(noise_seed).normal(size=tau.shape) * rms * noise_pct / 100
    return Log(np.round(t * 1e9).astype(np.int64), truth.joint_names, q, qd, qdd, tau, source="truth")


def raw_current_log(
    truth: RobotModel,
    path,
    gains: np.ndarray,
    *,
    duration_s: float,
    rate_hz: float,
    seed: int,
    noise_pct: float,
    noise_seed: int,
) -> None:
    """A raw log (positions, motor currents τ/k with noise) written as a canonical CSV."""
    t, q, qd, qdd = sines(truth, duration_s, rate_hz, seed=seed)
    tau = inverse_dynamics(truth, q, qd, qdd)
    rms = np.sqrt(np.mean(tau**2, axis=0))
    tau = tau + np.random.default_rng(noise_seed).normal(size=tau.shape) * rms * noise_pct / 100
    log = Log(
        np.round(t * 1e9).astype(np.int64),
        truth.joint_names,
        q,
        effort=tau / gains,
        effort_kind=EffortKind.CURRENT,
        source="truth",
    )
    write_log_csv(path, log)
