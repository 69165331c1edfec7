"""Quality figures of an estimate that say what each parameter's uncertainty does to the torque.

%σ = 100·σ_k/|β_k| is the textbook figure, but it paints red every parameter whose true value is
(near) zero — a symmetric link's first moment, a joint's friction offset — however well the data
pin it down. What matters for a model used to compute torques is how much torque the uncertainty
moves: parameter k contributes Ȳ_jk·β_k to joint j's torque, so σ_k·rms(Ȳ_jk) is the RMS torque
its standard deviation is worth on joint j's rows, and over the joint's torque RMS

    ρ_k = max_j σ_k·rms(Ȳ_jk) / rms(τ_j)

is the torque-relative figure (Swevers et al.'s argument for judging an excitation by the torque
prediction, applied parameter by parameter). Both RMS are over the rows that entered the fit; the
column norms come from the stack's per-joint triangular factors (‖Ȳ_j e_k‖ = ‖R_j e_k‖), so no row
is needed again.

Flags: ρ ≤ `CAUTION_PCT` % ok; ≤ `POOR_PCT` % caution; above: poor (its uncertainty alone is a
visible part of the torque).
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.estimation.estimate import Estimate
from dynid.pipeline.estimation.stack import Stack

CAUTION_PCT = 1.0
"""ρ above this (% of a joint's torque RMS): caution."""
POOR_PCT = 5.0
"""ρ above this: poor."""


def torque_relative_pct(stack: Stack, estimate: Estimate) -> np.ndarray:
    """ρ_k in percent for each estimated parameter, shape (r',) (see the module docstring)."""
    cols = list(estimate.columns)
    rows = np.maximum(stack.rows.astype(float), 1.0)
    col_norm = np.linalg.norm(stack.r_factors[:, :, cols], axis=1)  # (n, r')
    tau_norm = np.linalg.norm(stack.r_factors[:, :, -1], axis=1)  # (n,)
    col_rms = col_norm / np.sqrt(rows)[:, None]
    tau_rms = tau_norm / np.sqrt(rows)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(tau_rms[:, None] > 0, estimate.std[None, :] * col_rms / tau_rms[:, None], 0.0)
    return 100.0 * share.max(axis=0)


def torque_flag(torque_rel_pct: float) -> str:
    """'ok', 'caution' (ρ > 1 %) or 'poor' (ρ > 5 %, or not finite)."""
    if not np.isfinite(torque_rel_pct) or torque_rel_pct > POOR_PCT:
        return "poor"
    if torque_rel_pct > CAUTION_PCT:
        return "caution"
    return "ok"
