"""Drive gains (current → joint torque) identified with a known added mass.

Arms such as Universal Robots log motor currents i, not torques: τ_j = k_j·i_j with one unknown
gain k_j (torque constant × gear ratio) per joint. Currents alone determine the model only up to
one scale per joint; a known payload fixes it (Gautier & Briot, "Global identification of joint
drive gains and dynamic parameters of robots", Multibody System Dynamics 2014; on a UR10e,
Mamedov & Mikhel, Front. Robot. AI 2020). Two logs of the same motion, without and with a
payload of known mass m_P and center of mass c_P (in the last link's frame):

    unloaded:  Ȳ_j(q, q̇, q̈)·β − k_j·i_j = 0
    loaded:    Ȳ_j(q, q̇, q̈)·β − k_j·i_j = −Y_L,j(q, q̇, q̈)·π_P

with β the arm's base parameters in torque units, Y_L the last body's regressor columns and π_P
the payload's standard parameters (a point mass: m_P, m_P·c_P, m_P(|c_P|²1 − c_P c_Pᵀ)). Both are
linear in x = (β, k): one least-squares problem, weighted per joint by the residuals (Gautier),
its covariance scaled by the residuals' autocorrelation time. Only the per-joint triangular
factors of ``[Ȳ_j  i_j  Y_L,j·π_P]`` are kept: memory does not depend on the logs' length.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.linalg
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor_chunks
from dynid.pipeline.errors import DriveGainError
from dynid.pipeline.estimation.base_params import BaseParameters, find_base_parameters
from dynid.pipeline.estimation.estimate import correlation_time
from dynid.pipeline.estimation.payload import point_mass
from dynid.pipeline.estimation.sections import DriveGains
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.model.robot import RobotModel

MAX_GAIN_REL_STD_PCT = 2.0
"""A gain whose σ exceeds this % of it is not determined: the payload is too light (or the motion
does not make it matter on that joint)."""

MAX_MOTION_DIFFERENCE = 0.05
"""The loaded and unloaded logs are the same motion when each joint's RMS position difference is
below this fraction of its range."""

BUFFER = 2048
_COMPARE = 4000
"""Position samples per log kept (evenly strided) to compare the two motions."""


@dataclass(frozen=True, kw_only=True)
class DriveGainConfig:
    """The known payload of the loaded log.

    payload_log : log of the same motion as the unloaded log(s), payload attached
    payload_mass_kg : kg (> 0)
    payload_com_m : its center of mass in the last link's frame (m)
    """

    payload_log: Path
    payload_mass_kg: float
    payload_com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.payload_mass_kg) and self.payload_mass_kg > 0):
            raise ValueError(f"payload mass must be positive, got {self.payload_mass_kg}")


class _Accumulator:
    """Per-joint R factors of [Ȳ_j, i_j, Y_L,j·π_P] and a strided copy of the positions."""

    def __init__(self, model: RobotModel, base: BaseParameters, options: RegressorOptions, known: np.ndarray):
        self.model, self.base, self.options, self.known = model, base, options, known
        n, r = model.n_dof, base.n_base
        self.r = np.zeros((n, r + 2, r + 2))
        self.rows = 0
        self.q_kept = np.zeros((0, n))
        self.stride = 1
        self.buffer: list[np.ndarray] = []
        self.buffered = 0

    def add(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, current: np.ndarray) -> None:
        n, r = self.model.n_dof, self.base.n_base
        cols = list(self.base.independent)
        last = slice(10 * (n - 1), 10 * n)
        self._keep_positions(q)
        for sl, y in regressor_chunks(self.model, q, qd, qdd, self.options):
            m = sl.stop - sl.start
            y3 = y.reshape(m, n, -1)
            rows = np.concatenate(
                [y3[:, :, cols], current[sl][:, :, None], (y3[:, :, last] @ self.known)[:, :, None]], axis=2
            )
            for j in range(n):
                block = np.vstack([self.r[j], rows[:, j]])
                self.r[j] = np.triu(scipy.linalg.qr(block, mode="r", check_finite=False)[0][: r + 2])
            if self.buffered < BUFFER:
                take = min(m, BUFFER - self.buffered)
                self.buffer.append(rows[:take])
                self.buffered += take
            self.rows += m

    def _keep_positions(self, q: np.ndarray) -> None:
        """Keep samples whose index is a multiple of `stride`, doubling it to stay under 2·_COMPARE."""
        first = (-self.rows) % self.stride
        self.q_kept = np.vstack([self.q_kept, q[first :: self.stride]])
        while self.q_kept.shape[0] > 2 * _COMPARE:
            self.q_kept = self.q_kept[::2]
            self.stride *= 2


def _accumulate(acc: _Accumulator, path: Path, pieces: Iterable[Log]) -> None:
    for piece in pieces:
        if piece.n_samples == 0:
            continue
        if piece.effort_kind is not EffortKind.CURRENT:
            raise DriveGainError(
                "holds torques, not motor currents",
                path=path,
                hint="--drive-gains identify is for current logs: pass --effort-kind current",
            )
        assert piece.velocity is not None
        assert piece.acceleration is not None
        assert piece.effort is not None
        acc.add(piece.position, piece.velocity, piece.acceleration, piece.effort)


def _check_same_motion(model: RobotModel, free: _Accumulator, loaded: _Accumulator, path: Path) -> None:
    a, b = free.q_kept, loaded.q_kept
    sa, sb = free.stride, loaded.stride
    na, nb = free.rows, loaded.rows
    if not 0.95 <= nb / max(na, 1) <= 1.05:
        raise DriveGainError(
            f"has {loaded.rows} samples of motion, the unloaded log {free.rows}: not the same motion",
            path=path,
            hint="Record the loaded log with the same trajectory as the unloaded one",
        )
    # Compare at common sample indices (multiples of both strides), positions only.
    step = max(sa, sb)
    idx = np.arange(0, min(na, nb), step)
    qa = a[np.minimum(idx // sa, a.shape[0] - 1)]
    qb = b[np.minimum(idx // sb, b.shape[0] - 1)]
    span = np.maximum(np.ptp(qa, axis=0), 1e-3)
    rms = np.sqrt(np.mean((qa - qb) ** 2, axis=0))
    worst = int(np.argmax(rms / span))
    if rms[worst] > MAX_MOTION_DIFFERENCE * span[worst]:
        raise DriveGainError(
            f"moves differently from the unloaded log: {model.joint_names[worst]} differs by "
            f"{rms[worst]:.3g} RMS ({100 * rms[worst] / span[worst]:.3g} % of its range)",
            path=path,
            hint="Gautier's known-added-mass method needs both logs recorded with the same trajectory",
        )


def _solve(free: _Accumulator, loaded: _Accumulator, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x = [β; k], design A) of the weighted problem."""
    n = free.model.n_dof
    r = free.base.n_base
    blocks_a, blocks_b = [], []
    for acc in (free, loaded):
        for j in range(n):
            f = acc.r[j] * weights[j]
            a = np.zeros((r + 2, r + n))
            a[:, :r] = f[:, :r]
            a[:, r + j] = -f[:, r]
            blocks_a.append(a)
            blocks_b.append(-f[:, r + 1])
    design = np.vstack(blocks_a)
    rhs = np.concatenate(blocks_b)
    x = np.linalg.lstsq(design, rhs, rcond=None)[0]
    return x, np.column_stack([design, rhs])


def _check_request(ingest: IngestConfig, logs: list[Path]) -> None:
    if ingest.torque_constants is not None:
        raise DriveGainError(
            "--torque-constants and --drive-gains identify exclude each other",
            hint="Drop --torque-constants: the gains are what is identified",
        )
    if len(logs) != 1:
        raise DriveGainError(
            f"--drive-gains identify takes one unloaded LOG, got {len(logs)}",
            hint="Give the log of the same motion as --payload-log, without the payload",
        )


def _gautier_weights(free: _Accumulator, loaded: _Accumulator, x: np.ndarray) -> np.ndarray:
    """1/σⱼ per joint, σⱼ the joint's residual σ (in N·m) of the unweighted fit x."""
    n, r = free.model.n_dof, free.base.n_base
    sigma = np.zeros(n)
    for j in range(n):
        v = np.concatenate([x[:r], [-x[r + j], 1.0]])
        ss = sum(float(np.sum((acc.r[j] @ v) ** 2)) for acc in (free, loaded))
        sigma[j] = np.sqrt(ss / max(free.rows + loaded.rows - (r + n) / n, 1.0))
    return 1.0 / np.where(sigma > 0, sigma, 1.0)


def _gain_std(
    free: _Accumulator, loaded: _Accumulator, x: np.ndarray, augmented: np.ndarray
) -> tuple[np.ndarray, float]:
    """(σ of each gain, inf where the data leave it free; the residuals' correlation time)."""
    n, r = free.model.n_dof, free.base.n_base
    design, rhs = augmented[:, :-1], augmented[:, -1]
    res = design @ x - rhs
    dof = max(n * (free.rows + loaded.rows) - (r + n), 1)
    chi2 = float(res @ res) / dof
    buf = np.concatenate(loaded.buffer)  # (k, n, r+2)
    e = np.stack(
        [buf[:, j, :r] @ x[:r] - x[r + j] * buf[:, j, r] + buf[:, j, r + 1] for j in range(n)], axis=1
    )
    tau_c = max(correlation_time(e[None, :, j], 256) for j in range(n))
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    tol = s[0] * max(design.shape) * np.finfo(float).eps
    keep = s > tol
    cov = (vt[keep].T / s[keep] ** 2) @ vt[keep] * chi2 * tau_c
    std = np.sqrt(np.abs(np.diag(cov)[r:]))
    # A gain along a direction the data leave free (no scale from the payload) is undetermined.
    free_share = np.sum(vt[~keep][:, r:] ** 2, axis=0)
    return np.where(free_share > 1e-12, np.inf, std), tau_c


def _check_determined(model: RobotModel, config: DriveGainConfig, result: DriveGains) -> None:
    """Raise naming the joints whose gain is not positive or not determined well enough."""
    gains = result.gains
    bad = [
        j for j in range(model.n_dof) if not (gains[j] > 0 and result.rel_std_pct[j] <= MAX_GAIN_REL_STD_PCT)
    ]
    if bad:
        listed = ", ".join(f"{model.joint_names[j]} (σ {result.rel_std_pct[j]:.3g} %)" for j in bad)
        raise DriveGainError(
            f"the payload of {config.payload_mass_kg:g} kg is too light to determine the drive gains "
            f"of {listed}",
            path=config.payload_log,
            hint="Use a heavier payload, farther from the flange, and a motion that loads every joint "
            f"(σ must stay below {MAX_GAIN_REL_STD_PCT:g} %)",
        )


def identify_drive_gains(
    model: RobotModel,
    logs: list[Path],
    config: DriveGainConfig,
    *,
    ingest: IngestConfig,
    states_of: Callable[[Path, IngestConfig], Iterable[Log]],
    options: RegressorOptions,
    seed: int = 0,
) -> DriveGains:
    """Drive gains from an unloaded current log and one loaded log of the same motion.

    `states_of(path, ingest)` yields a log's state pieces (q, q̇, q̈, current) made as the caller's
    identification makes them; `ingest` is the caller's mapping (read as currents here).

    Raises
    ------
    DriveGainError
        Torque logs, different motions, or a payload too light to determine every gain.
    """
    _check_request(ingest, logs)
    ingest = replace(ingest, effort_kind=ingest.effort_kind or "current")
    n = model.n_dof
    base = find_base_parameters(model, options, rng=np.random.default_rng(seed))
    known = point_mass(np.array([config.payload_mass_kg, *config.payload_com_m]))
    free = _Accumulator(model, base, options, np.zeros(10))
    for path in logs:
        _accumulate(free, Path(path), states_of(Path(path), ingest))
    loaded = _Accumulator(model, base, options, known)
    _accumulate(loaded, Path(config.payload_log), states_of(Path(config.payload_log), ingest))
    _check_same_motion(model, free, loaded, Path(config.payload_log))
    x, _ = _solve(free, loaded, np.ones(n))
    # Refit with Gautier's weights, from each joint's residual σ of the unweighted fit.
    x, augmented = _solve(free, loaded, _gautier_weights(free, loaded, x))
    std, tau_c = _gain_std(free, loaded, x, augmented)
    com_x, com_y, com_z = config.payload_com_m
    result = DriveGains(
        model.joint_names,
        x[base.n_base :],
        std,
        str(config.payload_log),
        float(config.payload_mass_kg),
        (float(com_x), float(com_y), float(com_z)),
        float(tau_c),
        (free.rows, loaded.rows),
    )
    _check_determined(model, config, result)
    return result


def drive_gain_line(gains: DriveGains) -> str:
    """One line with the identified gains and their σ."""
    parts = [
        f"{j} {g:.5g} ± {s:.2g}" for j, g, s in zip(gains.joint_names, gains.gains, gains.std, strict=True)
    ]
    return "drive gains (N·m/A): " + ", ".join(parts)
