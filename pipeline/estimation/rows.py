"""Which equation rows enter the fit: per joint, the samples where the joint really moves.

Near a velocity reversal the Coulomb term F_c·sign(q̇) of the model switches at the zero of the
*estimated* q̇, which a zero-phase filter places correctly only on average: within a few
milliseconds of the reversal (and wherever the true friction is in its pre-sliding/stiction
regime, which no sign or tanh model describes) the sign is wrong or the model is, and those rows
pull F_c down and the inertial parameters with it. Gautier's practice for friction identification
is to fit on samples whose speed is clearly above zero; row i of joint j's equation is kept when

    |q̇_j(t_i)| ≥ min_speed_j,

with the default `DEFAULT_MIN_SPEED` = 0.02 rad/s (0.02 m/s for prismatic joints), about 1° per
second: at 1 kHz a 2^20-count encoder's quantization, after a zero-phase filter at tens of Hz,
leaves velocity noise three orders of magnitude smaller, so the threshold is set by where the
sign is ill-defined (the filter smears a reversal over a few ms, during which a joint at the
typical 1–10 rad/s² of an excitation covers ≈ 0.01–0.05 rad/s), not by noise. The edge samples of
the filter are trimmed before the stack by the differentiation (`trim_s`). Other joints' equations
keep their rows: the mask is per joint equation, as the fit is (the stack holds one factor per
joint). `min_speed = 0` keeps every row.

A fixed threshold cannot follow the filter: τ is filtered (parallel filtering) while sign(q̇̂) in
the regressor switches sharply, so the filtered Coulomb step differs from the model's for about
`FilterPlan.step_smear_s` (≈ 1.2/f_c for the default Butterworth) on each side of a reversal,
and a joint reversing at |q̈| covers |q̈|·that time in speed. The rows *away from reversals*,
|q̇_j| ≥ |q̈_j|·smear_j as well, are free of that error; `estimate` compares the fit on them with
the fit on all kept rows to measure the bias the reversals leave (its σ includes it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_MIN_SPEED = 0.02
"""Rows of joint j with |q̇_j| below this (rad/s or m/s) are left out of joint j's equations."""


@dataclass(frozen=True, kw_only=True)
class RowSelection:
    """Per-joint row selection of the stack.

    min_speed : float, or tuple of one float per joint (rad/s or m/s), ≥ 0; 0 keeps every row.
    """

    min_speed: float | tuple[float, ...] = DEFAULT_MIN_SPEED

    def __post_init__(self) -> None:
        values = np.atleast_1d(np.asarray(self.min_speed, dtype=float))
        if values.size == 0 or not np.all(np.isfinite(values) & (values >= 0)):
            raise ValueError(f"min_speed must be finite and ≥ 0, not {self.min_speed!r}")

    def thresholds(self, n: int) -> np.ndarray:
        """The per-joint thresholds, shape (n,)."""
        values = np.atleast_1d(np.asarray(self.min_speed, dtype=float))
        if values.size == 1:
            return np.full(n, float(values[0]))
        if values.size != n:
            raise ValueError(f"{values.size} min_speed values for {n} joints")
        return values.copy()

    def keep(self, qd: np.ndarray) -> np.ndarray:
        """Boolean mask (m, n) of the rows kept, for velocities qd (m, n)."""
        qd = np.asarray(qd, dtype=float)
        return np.abs(qd) >= self.thresholds(qd.shape[1])[None, :]

    def away_from_reversals(self, qd: np.ndarray, qdd: np.ndarray, smear_s: np.ndarray) -> np.ndarray:
        """Mask (m, n) of the kept rows farther than joint j's filter smear `smear_s[j]` (s) from a
        velocity reversal, judged by the time |q̇/q̈| the joint needs to reach zero speed."""
        return self.keep(qd) & (np.abs(qd) >= np.abs(qdd) * np.asarray(smear_s, dtype=float)[None, :])

    def to_dict(self) -> dict[str, object]:
        """JSON-ready record."""
        value = self.min_speed
        return {"min_speed": list(value) if isinstance(value, tuple) else float(value)}
