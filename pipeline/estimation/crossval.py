"""The low-pass cutoff chosen by how well the model predicts torques it was not fitted on.

Why: the cutoff that serves identification is where the rigid-body model stops explaining the
torque, not where the positions meet their noise floor. On a real arm with link-side torque
sensors q is clean to high frequency while τ carries content the model does not explain
(elasticity, sensor resonances); on a motor-current log the floor is reached early. Only the data
can say, and the honest judge is the error on torque the fit has not seen.

The procedure, for each candidate cutoff c (the same for every joint):

1. the states of the cross-validation samples are made with cutoff c (τ filtered the same way,
   parallel filtering, as the fit does);
2. the samples are cut into `FOLDS` contiguous blocks in time (blocked folds: neighbouring samples
   are correlated, so random folds would let the fit see its test data);
3. for each fold, the base parameters are fitted on the other folds exactly as `estimate.solve`
   fits them (the rows the fit uses, OLS, then WLS with per-joint weights 1/σⱼ from the OLS
   residuals), and the held-out fold's torque is predicted;
4. the prediction is scored against the *reference* torque: the measured torque filtered at the
   highest candidate, the same for every candidate (a candidate cannot score better by smoothing
   its own target), on the rows the fit uses; per joint, the relative RMS error over the held-out
   rows of all folds, and its standard error from the spread between folds.

The rule (per joint, documented in the README): the smallest cutoff whose error exceeds the
joint's best by at most one standard error of that excess, measured fold by fold (Breiman's
one-standard-error rule on paired differences, toward the smoother filter: among cutoffs the
data cannot tell apart, the one that passes the least noise). The mix of those per-joint cutoffs is
then scored the same way; when it predicts worse than the best single cutoff for every joint
(mean over joints, beyond one paired standard error and 1 %), every joint gets one cutoff, chosen
by the same rule on that mean (`_mix_holds`).

Everything is accumulated as per-fold, per-joint Gram matrices of the base regressor with the two
torque columns, so a candidate costs one regressor evaluation of the (thinned) samples.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from dynid.pipeline.common.blas import blas_single_threaded
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.errors import SignalError
from dynid.pipeline.estimation.base_params import BaseParameters, joint_supports
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.model.robot import RobotModel

FOLDS = 4
"""Contiguous blocks in time the cross-validation samples are cut into."""
MAX_ROWS = 6000
"""Samples per candidate the folds are scored on (the states are thinned to at most this many)."""
MIN_HZ = 2.0
"""Lowest candidate: above the fundamental and first harmonics of any excitation."""
STEP = 2.0 ** (2 / 3)
"""Ratio between neighbouring candidates (three per octave pair: 2, 3.2, 5, 8, 12.7, 20, 32 Hz)."""
MAX_HZ = 64.0
"""Highest candidate at any rate (1 kHz logs: the rigid-body content of an arm's torque ends below)."""
MAX_NYQUIST_FRACTION = 0.8
"""Highest candidate as a fraction of the Nyquist frequency."""
MIX_TOLERANCE = 0.01
"""A per-joint mix gives way to one cutoff only when it predicts worse by more than this fraction
(as well as by more than one standard error): on flat curves (the KUKA logs, whose positions the
robot's controller already smoothed) every candidate is within 0.01 % of the others."""


def candidate_cutoffs(rate_hz: float) -> tuple[float, ...]:
    """The candidate cutoffs for a log sampled at `rate_hz`, `STEP` apart: `MIN_HZ`·`STEP`^k up to
    `MAX_HZ` where that is the bound, else down from `MAX_NYQUIST_FRACTION` of the Nyquist frequency.

    Why anchored at the Nyquist bound on slow logs: the highest candidate is the reference the
    others are scored against (and not chosen by `predict`), so the grid's top step decides what
    the choice can reach. On a 100 Hz current log the old grid from 2 Hz stopped at 20 and 32 Hz
    (the reference); the model predicted best at 25–28 Hz, 1.20× better than at 20 Hz
    (`benchmarks/bench_accuracy.py`). From 40 Hz down, 25.2 Hz is a candidate, and that log is
    predicted within 1 % of its best fixed cutoff. At 1 kHz the grid stays as it was: with a
    candidate near 40 Hz, `predict` chose it on the UR5 logs, 1.22–1.30× worse than 32 Hz.
    """
    cap = MAX_NYQUIST_FRACTION * rate_hz / 2.0
    top = min(MAX_HZ, cap)
    if top < MIN_HZ:
        raise SignalError(f"a {rate_hz:g} Hz log is too slow to choose a cutoff above {MIN_HZ:g} Hz")
    down = cap < MAX_HZ
    out = []
    c = cap if down else MIN_HZ
    while MIN_HZ * (1 - 1e-9) <= c <= top * (1 + 1e-9):
        out.append(float(f"{c:.4g}"))
        c = c / STEP if down else c * STEP
    return tuple(sorted(out))


@dataclass(frozen=True)
class FoldStates:
    """One candidate's states on the cross-validation samples (thinned), in fold order.

    q, qd, qdd : (m, n) states made with the candidate cutoff; tau : (m, n) the torque filtered
    the same way (what the fit is made on); fold : (m,) int, the block each sample belongs to.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    fold: np.ndarray


@dataclass(frozen=True)
class _Grams:
    """Per fold and joint: YᵀY (F, n, r, r), Yᵀτ_fit and Yᵀτ_ref (F, n, r), τ_fitᵀτ_fit,
    τ_refᵀτ_ref and τ_fitᵀτ_ref (F, n), and the row counts (F, n)."""

    yy: np.ndarray
    yt: np.ndarray
    yr: np.ndarray
    tt: np.ndarray
    rr: np.ndarray
    tr: np.ndarray
    rows: np.ndarray


def _grams(
    model: RobotModel,
    options: RegressorOptions,
    base: BaseParameters,
    states: FoldStates,
    reference: np.ndarray,
    rows: RowSelection | None,
    folds: int,
    supports: Sequence[np.ndarray],
) -> _Grams:
    """The Grams of `states`; `supports`: per joint, the base columns its rows can have non-zero
    (`joint_supports`): the others are zero on its rows, and so in its Grams."""
    m, n = states.q.shape
    y = regressor(model, states.q, states.qd, states.qdd, options).reshape(m, n, -1)
    columns = np.asarray(base.independent)
    keep = np.ones((m, n), dtype=bool) if rows is None else rows.keep(states.qd)
    r = columns.size
    shape = (folds, n)
    g = _Grams(
        np.zeros((*shape, r, r)),
        np.zeros((*shape, r)),
        np.zeros((*shape, r)),
        np.zeros(shape),
        np.zeros(shape),
        np.zeros(shape),
        np.zeros(shape, dtype=np.int64),
    )
    for j in range(n):
        sup = supports[j]
        yj = y[:, j, columns[sup]]  # one joint's base columns on its support, contiguous
        for k in range(folds):
            # Only the fold's rows that joint j's equations keep; `yk.T @ yk` of one array is
            # numpy's symmetric rank-k update (half the products of a general one).
            sel = np.flatnonzero((states.fold == k) & keep[:, j])
            yk = yj[sel]
            tj, rj = states.tau[sel, j], reference[sel, j]
            g.yy[k, j][np.ix_(sup, sup)] = yk.T @ yk
            g.yt[k, j, sup] = tj @ yk
            g.yr[k, j, sup] = rj @ yk
            g.tt[k, j] = tj @ tj
            g.rr[k, j] = rj @ rj
            g.tr[k, j] = tj @ rj
            g.rows[k, j] = sel.size
    return g


def _weighted_solve(yy: np.ndarray, yt: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """β minimising Σⱼ wⱼ² ‖Yⱼβ − τⱼ‖² from the per-joint Grams (n, r, r), (n, r)."""
    w2 = weights**2
    a = np.einsum("j,jab->ab", w2, yy)
    b = np.einsum("j,ja->a", w2, yt)
    # Column scaling keeps the normal equations as well conditioned as the columns allow.
    scale = np.sqrt(np.clip(np.diag(a), 1e-300, None))
    beta, *_ = np.linalg.lstsq(a / np.outer(scale, scale), b / scale, rcond=None)
    return np.asarray(beta / scale)


def _sse(yy: np.ndarray, yt: np.ndarray, tt: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Per joint ‖Yⱼβ − τⱼ‖² from the Grams (n, r, r), (n, r), (n,)."""
    return np.asarray(np.einsum("a,jab,b->j", beta, yy, beta) - 2 * yt @ beta + tt)


def fold_errors(g: _Grams, *, weighting: bool) -> tuple[np.ndarray, np.ndarray]:
    """Held-out squared errors against the reference torque and the reference's energy, per fold
    and joint (F, n) each: each fold predicted with parameters fitted on the others."""
    folds, n = g.tt.shape
    sse = np.zeros((folds, n))
    energy = np.zeros((folds, n))
    for k in range(folds):
        train = [f for f in range(folds) if f != k]
        yy, yt, tt = g.yy[train].sum(0), g.yt[train].sum(0), g.tt[train].sum(0)
        rows = np.maximum(g.rows[train].sum(0), 1)
        beta = _weighted_solve(yy, yt, np.ones(n))
        if weighting:
            sigma = np.sqrt(np.clip(_sse(yy, yt, tt, beta), 0.0, None) / rows)
            weights = 1.0 / np.where(sigma > 0, sigma, np.inf)
            if np.all(np.isfinite(weights)) and np.any(weights > 0):
                beta = _weighted_solve(yy, yt, weights)
        sse[k] = np.clip(_sse(g.yy[k], g.yr[k], g.rr[k], beta), 0.0, None)
        energy[k] = g.rr[k]
    return sse, energy


@dataclass(frozen=True)
class CutoffSelection:
    """The cross-validation curve and the cutoffs chosen from it.

    candidates_hz : (K,) the cutoffs tried; error : (K, n) held-out relative RMS error per joint
    (against the reference torque, on the rows the fit uses); std_error : (K, n) the standard
    error of each candidate's excess over the joint's best, fold by fold; chosen_hz : (n,) per
    joint, the smallest cutoff whose excess is within one standard error, unless the mix of those
    cutoffs predicts worse than one cutoff for every joint (`_mix_holds`): then that one cutoff;
    best_hz : (n,) the minimum of each joint's curve; mix_error : (n,) the held-out error of the
    per-joint mix; per_joint_hz : (n,) the mix itself (equal to chosen_hz when it holds);
    folds : blocks in time; n_samples : cross-validation samples scored per candidate;
    reference_hz : the cutoff of the reference torque; rule : the rule in words.
    """

    candidates_hz: tuple[float, ...]
    error: np.ndarray
    std_error: np.ndarray
    chosen_hz: tuple[float, ...]
    best_hz: tuple[float, ...]
    folds: int
    n_samples: int
    reference_hz: float
    rule: str = (
        "per joint, the smallest cutoff within one paired standard error of the best held-out error; "
        "one cutoff for every joint when that mix predicts worse than one cutoff does"
    )
    mix_error: tuple[float, ...] | None = None
    per_joint_hz: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "rule": self.rule,
            "candidates_hz": list(self.candidates_hz),
            "error": self.error.tolist(),
            "std_error": self.std_error.tolist(),
            "chosen_hz": list(self.chosen_hz),
            "best_hz": list(self.best_hz),
            "folds": self.folds,
            "n_samples": self.n_samples,
            "reference_hz": self.reference_hz,
            "mix_error": None if self.mix_error is None else list(self.mix_error),
            "per_joint_hz": None if self.per_joint_hz is None else list(self.per_joint_hz),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CutoffSelection:
        """Raises KeyError, TypeError or ValueError when malformed (the reader names the file)."""
        return cls(
            candidates_hz=tuple(float(c) for c in data["candidates_hz"]),
            error=np.asarray(data["error"], dtype=float),
            std_error=np.asarray(data["std_error"], dtype=float),
            chosen_hz=tuple(float(c) for c in data["chosen_hz"]),
            best_hz=tuple(float(c) for c in data["best_hz"]),
            folds=int(data["folds"]),
            n_samples=int(data["n_samples"]),
            reference_hz=float(data["reference_hz"]),
            rule=str(data.get("rule", "")),
            mix_error=_floats(data.get("mix_error")),
            per_joint_hz=_floats(data.get("per_joint_hz")),
        )


def _floats(values: Any) -> tuple[float, ...] | None:
    return None if values is None else tuple(float(v) for v in values)


def one_standard_error_choice(
    candidates: Sequence[float], per_fold: np.ndarray
) -> tuple[tuple[float, ...], tuple[float, ...], np.ndarray]:
    """Per joint: the smallest candidate whose held-out error exceeds the joint's best by at most
    the standard error of that excess, the best candidate, and the excess's standard errors (K, n).

    `per_fold` (K, F, n) holds each candidate's relative error on each fold. The excess of a
    candidate over the best is compared fold by fold (paired): what the folds share (a hard stretch
    of motion, an unmodelled effect) cancels, so the rule tells candidates apart that the spread of
    the errors themselves would call equal.
    """
    cands = np.asarray(candidates, dtype=float)
    mean = per_fold.mean(axis=1)
    folds = per_fold.shape[1]
    chosen, best = [], []
    se = np.zeros_like(mean)
    for j in range(mean.shape[1]):
        k = int(np.nanargmin(mean[:, j]))
        excess = per_fold[:, :, j] - per_fold[k, :, j]
        se[:, j] = excess.std(axis=1, ddof=1) / np.sqrt(folds)
        within = np.flatnonzero(excess.mean(axis=1) <= se[:, j])
        chosen.append(float(cands[within.min()]))
        best.append(float(cands[k]))
    return tuple(chosen), tuple(best), se


@blas_single_threaded
def select_cutoff(
    model: RobotModel,
    options: RegressorOptions,
    base: BaseParameters,
    candidates: Sequence[float],
    states: Sequence[FoldStates],
    *,
    rows: RowSelection | None,
    weighting: bool,
) -> CutoffSelection:
    """Score every candidate's states (same samples, same folds, in `candidates` order; the last,
    highest, candidate's torque is the reference) and choose per joint (see the module docstring)."""
    reference = states[-1].tau
    folds = int(states[-1].fold.max()) + 1
    supports = joint_supports(model, options, base)

    def scored(st: FoldStates) -> tuple[np.ndarray, np.ndarray]:
        """(n,) held-out relative error over all folds and (F, n) per fold."""
        sse, energy = fold_errors(
            _grams(model, options, base, st, reference, rows, folds, supports), weighting=weighting
        )
        return np.sqrt(sse.sum(0) / np.maximum(energy.sum(0), 1e-300)), np.sqrt(
            sse / np.maximum(energy, 1e-300)
        )

    totals, per_folds = zip(*(scored(st) for st in states), strict=True)
    error, per_fold = np.array(totals), np.array(per_folds)
    mix, best, std_error = one_standard_error_choice(candidates, per_fold)
    cands = tuple(float(c) for c in candidates)
    chosen = mix
    mix_total = None
    if len(set(mix)) > 1:
        mix_total, mix_per_fold = scored(_mixed_states(states, [cands.index(c) for c in mix]))
        if not _mix_holds(mix_per_fold, per_fold):
            chosen = (_common_choice(cands, per_fold),) * len(mix)
    return CutoffSelection(
        candidates_hz=cands,
        error=error,
        std_error=std_error,
        chosen_hz=chosen,
        best_hz=best,
        folds=folds,
        n_samples=int(states[-1].q.shape[0]),
        reference_hz=float(candidates[-1]),
        mix_error=None if mix_total is None else tuple(float(v) for v in mix_total),
        per_joint_hz=mix,
    )


def _mixed_states(states: Sequence[FoldStates], index: Sequence[int]) -> FoldStates:
    """Every joint's states (and torque) from its own candidate: what the fit with per-joint cutoffs
    sees (each joint's signals are filtered on their own)."""

    def column(attr: str) -> np.ndarray:
        return np.column_stack([getattr(states[k], attr)[:, j] for j, k in enumerate(index)])

    return FoldStates(column("q"), column("qd"), column("qdd"), column("tau"), states[0].fold)


def _mean_over_joints(per_fold: np.ndarray) -> np.ndarray:
    """(..., F, n) relative errors → (..., F): each joint counts alike (the errors are relative)."""
    return np.asarray(np.nanmean(per_fold, axis=-1))


def _mix_holds(mix_per_fold: np.ndarray, per_fold: np.ndarray) -> bool:
    """Whether the per-joint mix predicts held-out torque no worse than the best single cutoff for
    every joint, beyond one paired standard error of the difference (mean over joints, fold by fold)
    or `MIX_TOLERANCE` of that cutoff's error, whichever is larger.

    Why: each joint's cutoff is chosen on curves where every joint had the same candidate, but a
    joint's rows also fit the parameters the others depend on (the links beyond it), so a mix was
    never scored. On a simulated Panda 100 Hz current log the mix 15.9/4/15.9/15.9/25.2/25.2/25.2 Hz
    scored 1.70 % pooled against 1.59 % for 15.9 Hz on every joint, and predicted 1.09× worse
    than the best fixed cutoff (`benchmarks/bench_accuracy.py`).
    """
    common = _mean_over_joints(per_fold)  # (K, F)
    best = common[int(np.argmin(common.mean(axis=1)))]
    excess = _mean_over_joints(mix_per_fold) - best
    se = excess.std(ddof=1) / np.sqrt(excess.size)
    return bool(excess.mean() <= max(se, MIX_TOLERANCE * best.mean()))


def _common_choice(candidates: Sequence[float], per_fold: np.ndarray) -> float:
    """One cutoff for every joint: the smallest within one paired standard error of the best, on
    the mean over joints of the relative errors."""
    (choice,), _, _ = one_standard_error_choice(candidates, _mean_over_joints(per_fold)[:, :, None])
    return choice
