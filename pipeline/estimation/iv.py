"""Instrumental-variable estimation of the base parameters (IDIM-IV).

Least squares on closed-loop data is biased: the controller feeds the measurement noise back into
the states, so the filtered regressor Y is correlated with the torque error. IDIM-IV (Janot,
Vandanjon & Gautier, "A generic instrumental variable approach for industrial robot identification",
IEEE TCST 22(1), 2014) replaces Yᵀ by the transpose of an *instrument* matrix Z: the base regressor
evaluated on the states of a noise-free simulation of the current estimate under the same
controller and reference. Z is correlated with Y but not with the noise, so

    β_{k+1} = (Zᵀ W Y)⁻¹ Zᵀ W τ,     W = diag(1/σᵢ²) per joint equation (Gautier's weights),

iterated from the (W)LS estimate until the relative change of β is below a tolerance. The
covariance is the standard IV one (Söderström & Stoica, "Instrumental variable methods for system
identification", 1983):

    Cov(β) = A⁻¹ (Σᵢ wᵢ² sᵢ² Zᵢᵀ Zᵢ) A⁻ᵀ,   A = Σᵢ wᵢ Zᵢᵀ Yᵢ,

with sᵢ² the variance of joint i's IV residual τᵢ − Yᵢβ.

This module holds the algebra on two aligned state sequences (measured and simulated); the
simulation itself is `dynid.pipeline.stages.iv`'s. Sums are accumulated chunk by chunk, so the
memory does not depend on the log's length.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.model.robot import RobotModel

MAX_ITERATIONS = 5
"""IDIM-IV converges in a few iterations (Janot et al. 2014 report 3–5)."""
RTOL = 1e-3
"""Stop when ‖β_{k+1} − β_k‖ ≤ RTOL · ‖β_k‖."""
CHUNK = 2048
"""Samples per regressor evaluation (bounded temporaries)."""


@dataclass(frozen=True, eq=False)
class IVSums(ArrayValue):
    """Per-joint cross products of the measured (Y, τ) and instrument (Z) rows that were kept.

    Attributes
    ----------
    zy, zz, yy : ndarray (n, p, p)
        Zᵢᵀ Yᵢ, Zᵢᵀ Zᵢ, Yᵢᵀ Yᵢ over joint i's rows (p estimated base columns).
    zt, yt : ndarray (n, p)
        Zᵢᵀ τᵢ, Yᵢᵀ τᵢ.
    tt : ndarray (n,)
        τᵢᵀ τᵢ (N·m² or N²).
    rows : ndarray of int (n,)
        Rows of each joint.
    """

    zy: np.ndarray
    zz: np.ndarray
    yy: np.ndarray
    zt: np.ndarray
    yt: np.ndarray
    tt: np.ndarray
    rows: np.ndarray


@dataclass(frozen=True, eq=False)
class IVEstimate(ArrayValue):
    """One IV solution.

    Attributes
    ----------
    values, std : ndarray (p,)
        β and its σ (the IV covariance's diagonal).
    covariance : ndarray (p, p)
    residual_rms : ndarray (n,)
        RMS of τᵢ − Yᵢβ per joint (N·m or N).
    torque_rms : ndarray (n,)
        RMS of τᵢ over the same rows.
    """

    values: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    residual_rms: np.ndarray
    torque_rms: np.ndarray


def iv_sums(
    model: RobotModel,
    options: RegressorOptions,
    columns: np.ndarray,
    measured: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    instruments: tuple[np.ndarray, np.ndarray, np.ndarray],
    *,
    rows: RowSelection | None = None,
) -> IVSums:
    """Accumulate `IVSums` from aligned samples.

    measured : (q, q̇, q̈, τ), each (N, n), the experiment's states
    instruments : (q, q̇, q̈), each (N, n), the simulated states at the same instants
    columns : indices of the estimated base parameters among the regressor's columns
    rows : which rows enter each joint's equation, decided on the measured q̇ like the LS fit
    """
    q, qd, qdd, tau = measured
    qs, qds, qdds = instruments
    n, p = model.n_dof, columns.size
    zy, zz, yy = np.zeros((n, p, p)), np.zeros((n, p, p)), np.zeros((n, p, p))
    zt, yt, tt = np.zeros((n, p)), np.zeros((n, p)), np.zeros(n)
    count = np.zeros(n, dtype=np.int64)
    for lo in range(0, q.shape[0], CHUNK):
        sl = slice(lo, lo + CHUNK)
        m = q[sl].shape[0]
        y = regressor(model, q[sl], qd[sl], qdd[sl], options).reshape(m, n, -1)[:, :, columns]
        z = regressor(model, qs[sl], qds[sl], qdds[sl], options).reshape(m, n, -1)[:, :, columns]
        keep = np.ones((m, n), dtype=bool) if rows is None else rows.keep(qd[sl])
        for i in range(n):
            yi, zi, ti = y[keep[:, i], i], z[keep[:, i], i], tau[sl][keep[:, i], i]
            zy[i] += zi.T @ yi
            zz[i] += zi.T @ zi
            yy[i] += yi.T @ yi
            zt[i] += zi.T @ ti
            yt[i] += yi.T @ ti
            tt[i] += ti @ ti
            count[i] += ti.shape[0]
    return IVSums(zy, zz, yy, zt, yt, tt, count)


def iv_solve(sums: IVSums, weights: np.ndarray) -> IVEstimate:
    """β = (Σ wᵢ Zᵢᵀ Yᵢ)⁻¹ Σ wᵢ Zᵢᵀ τᵢ and its IV covariance (module docstring).

    weights : (n,) normal-equation weight wᵢ of each joint's rows (1/σᵢ² for Gautier's WLS)

    Raises
    ------
    DynidError
        Zᵀ W Y is singular: the simulated motion does not excite the parameters.
    """
    w = np.asarray(weights, dtype=float)
    a = np.einsum("i,ijk->jk", w, sums.zy)
    b = np.einsum("i,ij->j", w, sums.zt)
    try:
        beta = np.linalg.solve(a, b)
        a_inv = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        raise DynidError(
            "the instruments do not excite the base parameters (Zᵀ W Y is singular)",
            hint="Check that --reference is the trajectory the log executed, or use --estimator ls",
        ) from None
    # ‖τᵢ − Yᵢβ‖² from the sums; clipped at 0 against rounding.
    sq = sums.tt - 2.0 * sums.yt @ beta + np.einsum("j,ijk,k->i", beta, sums.yy, beta)
    sq = np.maximum(sq, 0.0)
    p = beta.size
    # Each joint's residual variance, with its share of the p degrees of freedom.
    dof = np.maximum(sums.rows - p * sums.rows / max(int(sums.rows.sum()), 1), 1.0)
    s2 = sq / dof
    middle = np.einsum("i,ijk->jk", w * w * s2, sums.zz)
    cov = a_inv @ middle @ a_inv.T
    cov = 0.5 * (cov + cov.T)
    rows = np.maximum(sums.rows, 1)
    return IVEstimate(
        values=beta,
        std=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        covariance=cov,
        residual_rms=np.sqrt(sq / rows),
        torque_rms=np.sqrt(sums.tt / rows),
    )


@dataclass(frozen=True, eq=False)
class IVResult(ArrayValue):
    """The iterated IDIM-IV estimate.

    Attributes
    ----------
    estimate : IVEstimate
        The last iteration's.
    iterations : int
        Simulations run.
    changes : tuple of float
        ‖β_{k+1} − β_k‖ / ‖β_k‖ of each iteration.
    converged : bool
        The last change is below the tolerance.
    """

    estimate: IVEstimate
    iterations: int
    changes: tuple[float, ...]
    converged: bool

    def to_dict(self) -> dict[str, object]:
        return {
            "estimator": "iv",
            "iterations": self.iterations,
            "relative_changes": list(self.changes),
            "converged": self.converged,
        }


def iterate_iv(
    beta0: np.ndarray,
    weights: np.ndarray,
    sums_of: Callable[[np.ndarray], IVSums],
    *,
    max_iterations: int = MAX_ITERATIONS,
    rtol: float = RTOL,
) -> IVResult:
    """β_{k+1} = IV solution with instruments from a simulation of β_k (`sums_of(β_k)`), from β₀."""
    beta = np.asarray(beta0, dtype=float)
    changes: list[float] = []
    est: IVEstimate | None = None
    for _ in range(max_iterations):
        est = iv_solve(sums_of(beta), weights)
        change = float(np.linalg.norm(est.values - beta) / max(float(np.linalg.norm(beta)), 1e-300))
        changes.append(change)
        beta = est.values
        if change <= rtol:
            break
    assert est is not None
    return IVResult(est, len(changes), tuple(changes), changes[-1] <= rtol)
