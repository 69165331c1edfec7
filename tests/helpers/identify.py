"""Known-truth data for the identification tests: sums of sines within the limits, exact torques."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel


def with_friction(model: RobotModel) -> RobotModel:
    """The model with distinct, non-zero armature, viscous, Coulomb and offset values per joint."""
    n = model.n_dof
    drives = tuple(
        Drive(armature=0.01 * (i + 1), viscous=0.4 + 0.1 * i, coulomb=0.6 - 0.05 * i, offset=0.1 * (-1) ** i)
        for i in range(n)
    )
    return model.with_drives(drives)


def sines(
    model: RobotModel,
    duration_s: float,
    rate_hz: float,
    *,
    seed: int = 0,
    harmonics: int = 5,
    f0_hz: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t (N,) and analytic q, q̇, q̈ (N, n): a sum of sines per joint inside 35 % of its range."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    n = model.n_dof
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    mid, amp = 0.5 * (lo + hi), np.minimum(0.35 * 0.5 * (hi - lo), 1.2)
    q = np.zeros((t.size, n))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for i in range(n):
        coef = rng.normal(size=(harmonics, 2)) / np.arange(1, harmonics + 1)[:, None]
        w = 2 * np.pi * f0_hz * np.arange(1, harmonics + 1)
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
        x = s @ coef[:, 0] + c @ coef[:, 1]
        v = (c * w) @ coef[:, 0] - (s * w) @ coef[:, 1]
        a = -(s * w**2) @ coef[:, 0] - (c * w**2) @ coef[:, 1]
        k = amp[i] / np.abs(x).max()
        q[:, i], qd[:, i], qdd[:, i] = mid[i] + k * x, k * v, k * a
    return t, q, qd, qdd


def state_log(
    model: RobotModel,
    duration_s: float = 20.0,
    rate_hz: float = 100.0,
    *,
    seed: int = 0,
    noise: np.ndarray | float = 0.0,
    noise_seed: int = 1,
) -> Log:
    """States with exact torques (+ Gaussian noise of std `noise`, per joint or scalar)."""
    t, q, qd, qdd = sines(model, duration_s, rate_hz, seed=seed)
    tau = inverse_dynamics(model, q, qd, qdd)
    if np.any(np.asarray(noise) > 0):
        tau = tau + np.random.default_rng(noise_seed).normal(size=tau.shape) * np.asarray(noise)
    return Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd, tau, source="synthetic")


def fleet_logs(robot_path: Path, folder: Path, seeds: Iterable[int]) -> list[Path]:
    """Raw CSV logs (positions, torques with 0.02 N·m noise) of one arm, a different 12 s motion per
    seed: the fleet the batch tests map over."""
    model = with_friction(load_robot(robot_path))
    paths = []
    for seed in seeds:
        t, q, qd, qdd = sines(model, 12.0, 200.0, seed=seed)
        tau = inverse_dynamics(model, q, qd, qdd)
        tau += np.random.default_rng(seed + 10).normal(size=tau.shape) * 0.02
        path = folder / f"run{seed}.csv"
        write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau))
        paths.append(path)
    return paths
