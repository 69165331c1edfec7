"""Least-squares estimation of the base parameters from a `Stack`, with honest quality figures.

1. **Data rank.** The base columns are structurally independent, but a log may still not
   excite some of them (a joint that never moves, too little motion). The columns of the
   stacked base regressor are normalized by their reference magnitude at random states
   (`BaseParameters.column_rms`, so the test is unit-free and compares "how much the log
   excites a column" with "how much it can be excited"), and QR with column pivoting gives
   the numerical rank with the relative tolerance `DATA_RTOL`. Parameters beyond the rank
   (and those of joints that never move, see `dynid.pipeline.estimation.stack`) are named in a
   `RankDeficientError`, or dropped from the estimate on request.
2. **OLS** by the pseudo-inverse Ȳ⁺ū, computed from the triangular factor (R⁻¹Qᵀū, the same
   vector for a full-column-rank Ȳ, without squaring the condition number).
3. **WLS** (Gautier): joint i's rows are weighted by 1/σᵢ, with σᵢ² = ‖ρᵢ‖²/(Nᵢ − r) from
   the OLS residuals ρᵢ, so every joint counts by its own noise level, not by its torque
   scale. `Weighting.NONE` keeps OLS. σᵢ is measured on the rows away from velocity reversals
   (item 5) when the stack has them: near a reversal the residual is a misfit of the filtered
   friction step, the same every time, which is bias (item 5's term), not noise.
4. **Uncertainty**: covariance C = (ȲᵀΣ⁻¹Ȳ)⁻¹ with Σ = diag(σᵢ²) (WLS), or σ²(ȲᵀȲ)⁻¹ with
   σ² = ‖ρ‖²/(N·n − r) (OLS): the textbook figures, which assume white residuals
   (`std_white`). Residuals of filtered, oversampled logs — and model errors — are correlated
   in time, which makes those figures optimistic by about √τ, τ the residuals' integrated
   autocorrelation time in samples (Gautier decimates for this reason). τᵢ of each joint is
   measured on contiguous runs of samples kept by the stack (Geyer's initial positive sequence,
   lags < 128 samples), and the reported covariance is the sandwich
   C = A⁻¹(Σᵢ τᵢ wᵢ² ȲᵢᵀȲᵢ)A⁻¹, A = Σᵢ wᵢ² ȲᵢᵀȲᵢ (exact when the regressor varies slowly over
   τ samples; equal to the textbook C for white residuals, τᵢ = 1).
5. **Reversal bias** (a state-estimation error that no residual statistic shows): τ is filtered
   while the regressor's sign(q̇̂) switches sharply, so on the rows within the filter's smear of a
   velocity reversal the model and the filtered torque disagree by a share of F_c, the same way
   in every reversal: on closed loops it pulls F_v low and F_c high by many σ. The stack also
   reduces the rows away from reversals (`rows.RowSelection.away_from_reversals`); the same
   weighted fit on them gives β_a, and with no bias β_a − β has covariance C_a − C (β is the
   efficient one, Hausman), so b² = (β_a − β)² − (C_a − C)ₖₖ estimates the squared bias of each
   parameter where that parameter's Hausman test, (β_a − β)²/(C_a − C)ₖₖ against χ²₁, rejects at
   5 % (`REVERSAL_TEST_CHI2`), and b = 0 elsewhere; C + b bᵀ is reported
   (`Estimate.reversal_bias` = b). The test keeps the noise of the difference out of the σ of
   parameters the reversals do not bias (b² floored at 0 alone added it to them).
   σ = √diag C, %σ = 100·σ/|β|.
6. **Metrics**: condition number of the (weighted) base regressor raw and with unit-norm
   columns, its smallest singular value, residual RMS and relative RMS per joint, and the
   overall relative error ‖ū − Ȳβ‖/‖ū‖.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
from dynid.pipeline.common.blas import blas_single_threaded
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.errors import RankDeficientError
from dynid.pipeline.estimation.stack import BLOCK_LEN, MIN_MOTION, Stack

DATA_RTOL = float(np.sqrt(np.finfo(float).eps))
"""Relative tolerance of the data-rank check on the reference-normalized base regressor."""

CAUTION_PCT = 10.0
"""%σ above this: identified with caution."""

POOR_PCT = 30.0
"""%σ above this: poorly identified."""


class Weighting(enum.Enum):
    """How the joints' rows are weighted in least squares."""

    NONE = "none"
    JOINT = "joint"


NAMES_BUDGET = 110
"""Characters of parameter names a message lists before it abbreviates ("a, b and N more")."""


@dataclass(frozen=True, eq=False)
class DataRank(ArrayValue):
    """The rank of the data's base regressor.

    rank : numerical rank of the reference-normalized base regressor
    rtol : the relative tolerance used
    relative_singular_values : (r,) singular values of the normalized regressor over the largest
    unexcited : base-parameter indices the data do not excite (beyond the rank, or of joints
        that never move), the `left_out` ones included
    reasons : () when every base parameter is excited, else one sentence per cause: first
        which are not excited and why (the same text as `problem`), then the friction
        columns left out
    hint : how to excite them (empty when nothing is missing)
    left_out : indices of the offset columns of joints that move one way only, left out of
        every fit: such a column equals the joint's Coulomb column on all its rows
        (`unexcitable_friction`), so no log of that motion can tell them apart
    """

    rank: int
    rtol: float
    relative_singular_values: np.ndarray
    unexcited: tuple[int, ...]
    reasons: tuple[str, ...] = ()
    hint: str = ""
    left_out: tuple[int, ...] = ()

    @property
    def refused(self) -> tuple[int, ...]:
        """The unexcited base parameters a fit must refuse (or drop on request): all but `left_out`."""
        return tuple(k for k in self.unexcited if k not in set(self.left_out))

    @property
    def problem(self) -> str:
        """The one-sentence diagnosis ('' when the data excite every base parameter not left out)."""
        return self.reasons[0] if self.refused else ""


def name_list(names: list[str], budget: int = NAMES_BUDGET) -> str:
    """'a, b, c', or for a list longer than `budget` characters the first few and 'and N more'."""
    if len(", ".join(names)) <= budget:
        return ", ".join(names)
    shown = 1
    while len(", ".join(names[: shown + 1])) <= budget - len(" and 999 more"):
        shown += 1
    return f"{', '.join(names[:shown])} and {len(names) - shown} more"


def _joint_of(name: str, joint_names: tuple[str, ...]) -> str | None:
    """The joint a '<joint>.<param>' name belongs to (the longest matching joint name)."""
    owners = [j for j in joint_names if name.startswith(j + ".")]
    return max(owners, key=len) if owners else None


def _joint_list(joints: list[str]) -> str:
    return joints[0] if len(joints) == 1 else f"{', '.join(joints[:-1])} and {joints[-1]}"


def _diagnose(stack: Stack, unexcited: set[int]) -> tuple[str, str]:
    """(problem, hint) for unexcited base parameters: which, why (still / one-way joints), what to do."""
    joints = stack.joint_names
    names = [stack.base.names[k] for k in sorted(unexcited)]
    owners = {_joint_of(name, joints) for name in names}
    still = [j for j, rng in zip(joints, stack.motion.q_range, strict=True) if rng < MIN_MOTION]
    one_way = [j for j, w in zip(joints, stack.motion.one_way(), strict=True) if w and j in owners]
    others = [j for j in joints if j in owners and j not in still and j not in one_way]
    causes = []
    everything_still = len(still) == len(joints)
    if everything_still:
        causes.append("no joint moves")
    elif still:
        causes.append(f"{_joint_list(still)} never {'moves' if len(still) == 1 else 'move'}")
    if one_way:
        causes.append(
            f"{_joint_list(one_way)} {'moves' if len(one_way) == 1 else 'move'} in one direction only"
        )
    problem = f"the log does not excite {len(names)} of {stack.n_base} base parameters ({name_list(names)})"
    if causes:
        problem += "; " + "; ".join(causes)
    todo = []
    if everything_still:
        todo.append("moves every joint")
    elif still:
        todo.append(f"moves {_joint_list(still)}")
    if one_way:
        todo.append(f"moves {_joint_list(one_way)} in both directions")
    if others:
        todo.append(f"excites {_joint_list(others)} more (varied speeds and directions)")
    fixes = []
    if todo:
        fixes.append(f"Record a trajectory that {' and '.join(todo)} (see `dynid trajectory`)")
    else:  # the deficiency is not tied to a joint (a combination the motion cannot separate)
        fixes.append("Record a richer trajectory (see `dynid trajectory`)")
    coulomb_offset_only = all(n.endswith((".Fc", ".Fo")) for n in names)
    if one_way and not still and not others and coulomb_offset_only and "offset" in stack.options.friction:
        fixes.append("leave out the offset column (--friction viscous --friction coulomb)")
    fixes.append("pass --allow-rank-deficient to estimate the others")
    hint = ", ".join(fixes[:-1]) + ", or " + fixes[-1]
    return problem, hint


@dataclass(frozen=True, eq=False)
class Estimate(ArrayValue):
    """Identified base parameters and quality figures.

    Attributes
    ----------
    names : tuple of str, length r'
        Base parameters estimated (r' < r when unexcited ones were dropped).
    columns : tuple of int, length r'
        Their indices among the stack's r base columns.
    values, std, rel_std_pct : ndarray, shape (r',)
        β, σ and %σ = 100·σ/|β| (inf when β = 0).
    covariance : ndarray, shape (r', r')
    ols_values : ndarray, shape (r',)
        The OLS estimate (equal to `values` with `Weighting.NONE`).
    weighting : Weighting
    joint_sigma : ndarray, shape (n,)
        Residual standard deviation of each joint after OLS (N·m or N); the WLS weights are 1/σᵢ.
    weights : ndarray, shape (n,)
        Row weight of each joint used in the final fit (1 for OLS).
    residual_rms, relative_rms : ndarray, shape (n,)
        Per-joint RMS of ū − Ȳβ and that RMS over the RMS of ū.
    relative_error : float
        ‖ū − Ȳβ‖ / ‖ū‖ over all rows.
    cond, cond_scaled : float
        Condition number of the (weighted) base regressor, raw and with unit-norm columns.
    sv_min, sv_min_scaled : float
        Its smallest singular value (raw, and with unit-norm columns).
    singular_values : ndarray
        Of the (weighted) base regressor, largest first.
    n_rows : int
        N·n.
    data_rank : DataRank
    dropped : tuple of str
        Base parameters not estimated because the data do not excite them.
    std_white : ndarray, shape (r',)
        σ under the white-residual assumption (the textbook figure).
    residual_tau : ndarray, shape (n,)
        Integrated autocorrelation time (samples) of each joint's residuals (1 = white).
    reversal_bias : ndarray, shape (r',), or None
        The bias the rows near velocity reversals leave, as measured by the fit on the rows away
        from them (module docstring, 5); in `covariance` and `std`. None: not measured.
    """

    names: tuple[str, ...]
    columns: tuple[int, ...]
    values: np.ndarray
    std: np.ndarray
    rel_std_pct: np.ndarray
    covariance: np.ndarray
    ols_values: np.ndarray
    weighting: Weighting
    joint_sigma: np.ndarray
    weights: np.ndarray
    residual_rms: np.ndarray
    relative_rms: np.ndarray
    torque_rms: np.ndarray
    relative_error: float
    cond: float
    cond_scaled: float
    sv_min: float
    sv_min_scaled: float
    singular_values: np.ndarray
    n_rows: int
    data_rank: DataRank
    dropped: tuple[str, ...] = field(default_factory=tuple)
    std_white: np.ndarray = field(default_factory=lambda: np.zeros(0))
    residual_tau: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reversal_bias: np.ndarray | None = None

    def flag(self, k: int) -> str:
        """'ok', 'caution' (%σ > 10) or 'poor' (%σ > 30) for parameter k."""
        return quality_flag(float(self.rel_std_pct[k]))


def quality_flag(rel_std_pct: float) -> str:
    """Flag of one %σ value: 'ok', 'caution' (> 10 %) or 'poor' (> 30 %, or not finite)."""
    if not np.isfinite(rel_std_pct) or rel_std_pct > POOR_PCT:
        return "poor"
    if rel_std_pct > CAUTION_PCT:
        return "caution"
    return "ok"


def _combine(factors: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The (r+1, r+1) triangular factor of the weighted stack of all joints' rows."""
    stacked = (factors * weights[:, None, None]).reshape(-1, factors.shape[2])
    r = scipy.linalg.qr(stacked, mode="r", check_finite=False)[0]
    return np.triu(r[: factors.shape[2]])


def _joint_sumsq(factors: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """‖ūᵢ − Ȳᵢβ‖² for every joint from the factors: ‖Rᵢ[β; −1]‖²."""
    x = np.append(beta, -1.0)
    res = factors @ x
    return np.einsum("ij,ij->i", res, res)


@blas_single_threaded
@dataclass(frozen=True, eq=False)
class Conditioning(ArrayValue):
    """How well a base regressor W determines its parameters: κ and numerical rank.

    Computed from any factor R with RᵀR = WᵀW (e.g. the R factor of W), so a long log's W is
    never formed. D scales every column of W to unit norm (the scaled figures do not depend
    on the parameters' units).

    Attributes
    ----------
    cond : float
        κ(W D), column-scaled (inf when W is rank-deficient).
    rank : int
        Numerical rank of W D, with the `numpy.linalg.matrix_rank` rule: singular values above
        σ_max · max(rows, r) · eps count (`rank_tol`).
    n_base : int
        r, the number of columns.
    singular_values : ndarray, shape (r,)
        Of W D, largest first.
    rows : int
        Rows of W.
    cond_unscaled : float
        κ(W) (inf when rank-deficient).
    singular_values_unscaled : ndarray, shape (r,)
        Of W, largest first.
    rank_tol : float
        The singular-value threshold of `rank`.
    """

    cond: float
    rank: int
    n_base: int
    singular_values: np.ndarray
    rows: int
    cond_unscaled: float = float("nan")
    singular_values_unscaled: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rank_tol: float = 0.0


def conditioning(factor: np.ndarray, rows: int) -> Conditioning:
    """κ and rank of the base regressor W whose factor is `factor` (k, r), RᵀR = WᵀW.

    The one conditioning routine: `solve` reports it for the fit, `trajectory` for the
    excitation it designs (Gautier & Khalil's criterion κ of the base regressor).
    """
    factor = np.asarray(factor, dtype=float)
    r = factor.shape[1]
    if r == 0:
        return Conditioning(float("nan"), 0, 0, np.zeros(0), rows)
    sv_unscaled = scipy.linalg.svdvals(factor)
    col_norm = np.linalg.norm(factor, axis=0)
    # A column that is zero over the data scales to zero and drops out of the rank.
    sv = scipy.linalg.svdvals(factor / np.where(col_norm > 0, col_norm, 1.0))
    tol = float(sv[0]) * max(rows, r) * np.finfo(float).eps
    rank = int(np.sum(sv > tol))
    full = rank == r

    def kappa(values: np.ndarray) -> float:
        return float(values[0] / values[-1]) if full and values[-1] > 0 else float("inf")

    return Conditioning(
        cond=kappa(sv),
        rank=rank,
        n_base=r,
        singular_values=sv,
        rows=rows,
        cond_unscaled=float(sv_unscaled[0] / sv_unscaled[-1])
        if full and sv_unscaled[-1] > 0
        else float("inf"),
        singular_values_unscaled=sv_unscaled,
        rank_tol=tol,
    )


def data_rank(stack: Stack, *, rtol: float = DATA_RTOL) -> DataRank:
    """Check which base parameters the data excite (see the module docstring)."""
    r = stack.n_base
    comb = _combine(stack.r_factors, np.ones(stack.n_dof))[:r, :r]
    total_rows = int(stack.rows.sum())
    ref = stack.base.column_rms[list(stack.base.independent)] * np.sqrt(total_rows)
    ref = np.where(ref > 0, ref, 1.0)
    normalized = comb / ref[None, :]
    sv = scipy.linalg.svdvals(normalized)
    rel = sv / sv[0] if sv.size and sv[0] > 0 else np.zeros_like(sv)
    rank, unexcited = _beyond_rank(normalized, rtol, list(range(r)))
    left_out = unexcitable_friction(stack, normalized, rtol) if unexcited else {}
    if left_out:
        # The offset columns go whatever else is missing; the rest is judged without them.
        _, unexcited = _beyond_rank(normalized, rtol, [k for k in range(r) if k not in left_out])
    index = {name: k for k, name in enumerate(stack.base.names)}
    for lost in stack.unexcited.values():
        unexcited |= {index[name] for name in lost if name in index}
    unexcited -= set(left_out)
    if not unexcited and not left_out:
        return DataRank(rank, rtol, rel, ())
    reasons: list[str] = []
    hint = ""
    if unexcited:
        problem, hint = _diagnose(stack, unexcited)
        reasons.append(problem)
    if left_out:
        reasons.append(_left_out_reason(stack, left_out))
    everything = tuple(sorted(unexcited | set(left_out)))
    return DataRank(rank, rtol, rel, everything, tuple(reasons), hint, tuple(sorted(left_out)))


def _beyond_rank(normalized: np.ndarray, rtol: float, columns: list[int]) -> tuple[int, set[int]]:
    """(numerical rank, the indices of `columns` beyond it) by QR with column pivoting."""
    _, rr, piv = scipy.linalg.qr(normalized[:, columns], mode="economic", pivoting=True)
    diag = np.abs(np.diag(rr))
    rank = int(np.sum(diag > rtol * (diag[0] if diag.size else 0.0)))
    return rank, {columns[int(k)] for k in piv[rank:]}


def unexcitable_friction(stack: Stack, normalized: np.ndarray, rtol: float) -> dict[int, str]:
    """The offset columns that equal their joint's Coulomb column on the data: index → joint.

    A joint that moves one way only (`JointMotion.one_way`) has sign(q̇) = ±1 on every row it
    enters, so its Coulomb column is ± its offset column and no estimator can split F_c from
    F_o. The offset column is the one left out: the Coulomb column then carries F_c ± F_o,
    which reproduces the log exactly, and it is zero at rest, where the offset would predict
    a torque the joint was never seen to need. `normalized` is the reference-normalized data
    factor of `data_rank`; the pair counts as equal when its smaller singular value is below
    `rtol` times the larger one.
    """
    index = {name: k for k, name in enumerate(stack.base.names)}
    found: dict[int, str] = {}
    for joint, one_way in zip(stack.joint_names, stack.motion.one_way(), strict=True):
        coulomb, offset = index.get(f"{joint}.Fc"), index.get(f"{joint}.Fo")
        if not one_way or coulomb is None or offset is None:
            continue
        sv = scipy.linalg.svdvals(normalized[:, [coulomb, offset]])
        if sv[0] > 0 and sv[-1] <= rtol * sv[0]:
            found[offset] = joint
    return found


def _left_out_reason(stack: Stack, left_out: dict[int, str]) -> str:
    """The sentence model.json and the warnings give for the offset columns left out."""
    joints = list(dict.fromkeys(left_out.values()))
    names = [stack.base.names[k] for k in sorted(left_out)]
    verb = "moves" if len(joints) == 1 else "move"
    return (
        f"{_joint_list(joints)} {verb} in one direction only, where the offset and Coulomb columns "
        f"coincide: left out {', '.join(names)} (the Coulomb term holds F_c ± F_o for the direction moved)"
    )


def correlation_time(e: np.ndarray, max_lag: int, kept: np.ndarray | None = None) -> float:
    """Integrated autocorrelation time of residual runs e (k, L) (samples; ≥ 1).

    τ = 1 + 2 Σ ρ_l with ρ pooled over the runs, summed by Geyer's initial positive sequence
    (pairs ρ_{2m} + ρ_{2m+1} while they stay positive), up to `max_lag`. With `kept` (k, L), only
    the samples in the fit count: ρ_l is the mean product over the pairs both kept, over the mean
    square of the kept samples, tapered by (1 − l/L) as the usual estimator is (the same value when
    every sample is kept).
    """
    e = np.asarray(e, dtype=float)
    m = np.ones(e.shape) if kept is None else np.asarray(kept, dtype=float)
    e = e * m
    n_kept = float(m.sum())
    denom = float(np.einsum("ij,ij->", e, e))
    if denom <= 0 or e.shape[1] < 4 or n_kept < 4:
        return 1.0
    length = e.shape[1]
    max_lag = min(max_lag, length - 1)
    rho = [1.0]
    for k in range(1, max_lag + 1):
        pairs = float(np.einsum("ij,ij->", m[:, :-k], m[:, k:]))
        if pairs <= 0:
            break
        product = float(np.einsum("ij,ij->", e[:, :-k], e[:, k:]))
        rho.append(product / pairs / (denom / n_kept) * (1.0 - k / length))
    total = -1.0
    for i in range(0, len(rho) // 2):
        pair = rho[2 * i] + rho[2 * i + 1]
        if pair <= 0:
            break
        total += 2.0 * pair
    return float(max(total, 1.0))


def residual_correlation_times(stack: Stack, columns: list[int], beta: np.ndarray) -> np.ndarray:
    """τᵢ per joint from the stack's contiguous blocks, on the samples in joint i's equations (ones
    when the stack has no blocks)."""
    n = stack.n_dof
    blocks = stack.blocks
    if blocks is None or blocks.t.size < BLOCK_LEN:
        return np.ones(n)
    k = blocks.t.size // BLOCK_LEN
    res = blocks.tau - blocks.rows[:, :, columns] @ beta  # (k·L, n)
    res = res.reshape(k, BLOCK_LEN, n)
    kept = None if blocks.kept is None else blocks.kept.reshape(k, BLOCK_LEN, n)
    # Each block's own mean is not removed: an offset is part of the model, a residual mean is error.
    return np.array(
        [
            correlation_time(res[:, :, i], BLOCK_LEN // 2, None if kept is None else kept[:, :, i])
            for i in range(n)
        ]
    )


def _check_row_count(stack: Stack, n_rows: int, data_rtol: float, source: str | None) -> None:
    """Raise when the stack has no more equations than base parameters, saying why."""
    n, r = stack.n_dof, stack.n_base
    selection = stack.summary.row_selection
    if n_rows <= r and selection:
        # Joints that never move say more than "too few rows": name them first.
        early = data_rank(stack, rtol=data_rtol)
        if early.refused:
            raise RankDeficientError(early.problem, path=source, hint=early.hint)
        raise RankDeficientError(
            f"{n_rows} equations for {r} base parameters: the joints are not excited, they move faster "
            f"than --min-speed {selection.min_speed} in only {n_rows} of {stack.n_samples * n} "
            "samples × joints",
            path=source,
            hint="Record an exciting trajectory, or lower --min-speed",
        )
    if n_rows <= r:
        raise RankDeficientError(
            f"{stack.n_samples} samples × {n} joints give {n_rows} equations for {r} base parameters",
            path=source,
            hint="Record a longer log",
        )


@dataclass(frozen=True, eq=False)
class _Fit:
    """`solve`'s least-squares fit of the kept base columns, before its uncertainty.

    factors (n, b+1, b+1): per-joint triangular factors of [Ȳᵢ ūᵢ] on the kept columns;
    u_norm_sq, rows, joint_sigma, w, ss (n,): ‖ūᵢ‖², rows (at least 1), OLS residual σᵢ, the
    final fit's row weights and its ‖ūᵢ − Ȳᵢβ‖²; weighted: whether the final fit is weighted;
    r_top (b, b): its triangular factor.
    """

    keep: list[int]
    factors: np.ndarray
    u_norm_sq: np.ndarray
    rows: np.ndarray
    beta_ols: np.ndarray
    joint_sigma: np.ndarray
    w: np.ndarray
    weighted: bool
    r_top: np.ndarray
    beta: np.ndarray
    ss: np.ndarray


def _row_weights(
    stack: Stack,
    weighting: Weighting,
    weights: np.ndarray | None,
    joint_sigma: np.ndarray,
    u_norm_sq: np.ndarray,
    rows: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """(per-joint row weights, whether they weight the fit): explicit, Gautier's 1/σᵢ or none."""
    n = stack.n_dof
    if weights is not None:
        return np.asarray(weights, dtype=float).reshape(n), True
    if weighting is Weighting.JOINT:
        # Noise-free data leave σᵢ at round-off: floor it relative to the joint's torque so the
        # weights stay finite (the solution is then exact whatever the weights).
        floor = 1e-12 * np.sqrt(u_norm_sq / rows) + np.finfo(float).tiny
        w = 1.0 / np.maximum(joint_sigma, floor)
        w = np.where(stack.rows > 0, w, 1.0)  # a joint without rows: any weight, keep it finite
        return w, True
    return np.ones(n), False


def _noise_sigma(stack: Stack, cols: list[int], beta_ols: np.ndarray, every_row: np.ndarray) -> np.ndarray:
    """Each joint's noise σᵢ: its OLS residuals' RMS on the rows away from velocity reversals.

    Within the filter's smear of a reversal the model and the filtered torque disagree by a
    share of F_c the same way every time (module docstring, 5): a bias, not noise, and on
    closed loops it made up most of some joints' residual RMS (UR5 shoulder: 0.072 N·m on the
    rows the fit uses, 0.042 on |q̇| ≥ 0.1 rad/s). `every_row` (the RMS on all the fit's rows)
    where the stack has no such subset or a joint has too few rows in it (fewer than twice the
    parameters).
    """
    subset = stack.away_from_reversals
    if subset is None:
        return every_row
    b = len(cols) - 1
    away_ss = _joint_sumsq(subset.r_factors[:, :, cols], beta_ols)
    away = np.sqrt(away_ss / np.maximum(subset.rows - b, 1.0))
    return np.where(subset.rows >= 2 * b, away, every_row)


def _fit(stack: Stack, keep: list[int], weighting: Weighting, weights: np.ndarray | None) -> _Fit:
    """OLS on the kept base columns, then the weighted fit (Gautier's weights or explicit ones)."""
    n, r = stack.n_dof, stack.n_base
    cols = [*keep, r]
    factors = stack.r_factors[:, :, cols]
    b = len(keep)
    u_sq = factors[:, :, -1] ** 2
    u_norm_sq = u_sq.sum(axis=1)
    # A joint whose equations kept no row (it never moved faster than the row threshold) has zero
    # factors; count it as one row so its figures stay finite (zero) instead of 0/0.
    rows = np.maximum(stack.rows.astype(float), 1.0)

    r_ols = _combine(factors, np.ones(n))
    beta_ols = scipy.linalg.solve_triangular(r_ols[:b, :b], r_ols[:b, b])
    ss_ols = _joint_sumsq(factors, beta_ols)
    joint_sigma = _noise_sigma(stack, cols, beta_ols, np.sqrt(ss_ols / np.maximum(rows - b, 1.0)))

    w, weighted = _row_weights(stack, weighting, weights, joint_sigma, u_norm_sq, rows)
    if weighted:
        r_fit = _combine(factors, w)
        beta = scipy.linalg.solve_triangular(r_fit[:b, :b], r_fit[:b, b])
    else:
        r_fit, beta = r_ols, beta_ols
    ss = _joint_sumsq(factors, beta)
    return _Fit(keep, factors, u_norm_sq, rows, beta_ols, joint_sigma, w, weighted, r_fit[:b, :b], beta, ss)


def _covariances(fit: _Fit, tau: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(sandwich covariance, white-residual covariance) of the fit's β (module docstring, 4)."""
    b = len(fit.keep)
    r_inv = scipy.linalg.solve_triangular(fit.r_top, np.eye(b))
    a_inv = r_inv @ r_inv.T
    cov_white = 0.5 * (a_inv + a_inv.T) * scale
    # Sandwich A⁻¹ (Σ τᵢ wᵢ² GᵢᵀGᵢ) A⁻¹ through triangular factors: C = MᵀM, M = R_τ A⁻¹.
    r_tau = _combine(fit.factors, fit.w * np.sqrt(tau))[:b, :b]
    m_mat = r_tau @ a_inv
    covariance = m_mat.T @ m_mat * scale
    covariance = 0.5 * (covariance + covariance.T)
    return covariance, cov_white


REVERSAL_TEST_CHI2 = 3.841
"""χ²₁'s 95 % quantile: a parameter's reversal bias counts when its Hausman statistic exceeds it."""


def _reversal_bias(
    stack: Stack, fit: _Fit, tau: np.ndarray, scale: float, covariance: np.ndarray
) -> np.ndarray | None:
    """The bias of β that the rows near velocity reversals leave (module docstring, 5).

    The same weighted fit on the rows away from reversals, β_a, is free of it; with β efficient
    on all rows, β_a − β has covariance C_a − C when there is no bias (Hausman), so the squared
    bias is estimated by (β_a − β)² − (C_a − C) on the diagonal where the difference is
    significant (`REVERSAL_TEST_CHI2`), else 0. None when the stack has no such rows or they do
    not determine β.
    """
    subset = stack.away_from_reversals
    if subset is None:
        return None
    b = len(fit.keep)
    factors = subset.r_factors[:, :, [*fit.keep, stack.n_base]]
    r_away = _combine(factors, fit.w)
    top = r_away[:b, :b]
    if np.any(np.abs(np.diag(top)) <= 1e-6 * np.abs(np.diag(fit.r_top))):
        return None
    beta_away = scipy.linalg.solve_triangular(top, r_away[:b, b])
    cov_away, _ = _covariances(replace(fit, factors=factors, r_top=top), tau, scale)
    diff = beta_away - fit.beta
    spread = np.diag(cov_away) - np.diag(covariance)
    excess = np.where(diff**2 > REVERSAL_TEST_CHI2 * spread, diff**2 - spread, 0.0)
    return np.sign(diff) * np.sqrt(np.clip(excess, 0.0, None))


def _estimate(
    stack: Stack, fit: _Fit, rank_info: DataRank, weighting: Weighting, explicit_weights: bool, n_rows: int
) -> Estimate:
    """The `Estimate` of a fit: its covariance, %σ and quality figures."""
    beta, ss, w, rows, u_norm_sq = fit.beta, fit.ss, fit.w, fit.rows, fit.u_norm_sq
    scale = 1.0
    if explicit_weights or not fit.weighted:
        # Common variance of the (weighted) residuals, estimated from the fit itself.
        scale = float(np.sum(ss * w**2) / max(n_rows - len(fit.keep), 1))
    tau = residual_correlation_times(stack, fit.keep, beta)
    covariance, cov_white = _covariances(fit, tau, scale)
    bias = _reversal_bias(stack, fit, tau, scale, covariance)
    if bias is not None:
        covariance = covariance + np.outer(bias, bias)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    std_white = np.sqrt(np.clip(np.diag(cov_white), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(beta != 0, 100.0 * std / np.abs(beta), np.inf)

    cond_info = conditioning(fit.r_top, n_rows)
    sv, sv_scaled = cond_info.singular_values_unscaled, cond_info.singular_values
    torque_rms = np.sqrt(u_norm_sq / rows)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative_rms = np.where(u_norm_sq > 0, np.sqrt(ss / u_norm_sq), np.inf)
    total_u = float(u_norm_sq.sum())
    return Estimate(
        names=tuple(stack.base.names[k] for k in fit.keep),
        columns=tuple(fit.keep),
        values=beta,
        std=std,
        rel_std_pct=rel,
        covariance=covariance,
        ols_values=fit.beta_ols,
        weighting=Weighting.JOINT if explicit_weights else weighting,
        joint_sigma=fit.joint_sigma,
        weights=w,
        residual_rms=np.sqrt(ss / rows),
        relative_rms=relative_rms,
        torque_rms=torque_rms,
        relative_error=float(np.sqrt(ss.sum() / total_u)) if total_u > 0 else float("inf"),
        cond=cond_info.cond_unscaled,
        cond_scaled=cond_info.cond,
        sv_min=float(sv[-1]),
        sv_min_scaled=float(sv_scaled[-1]),
        singular_values=sv,
        n_rows=n_rows,
        data_rank=rank_info,
        dropped=tuple(stack.base.names[k] for k in rank_info.unexcited),
        std_white=std_white,
        residual_tau=tau,
        reversal_bias=bias,
    )


@blas_single_threaded
def solve(
    stack: Stack,
    *,
    weighting: Weighting = Weighting.JOINT,
    data_rtol: float = DATA_RTOL,
    allow_rank_deficient: bool = False,
    weights: np.ndarray | None = None,
    source: str | None = None,
) -> Estimate:
    """OLS then (optionally) WLS on a stack; covariance, %σ and metrics.

    Parameters
    ----------
    stack : Stack
    weighting : Weighting
        `JOINT` (Gautier's per-joint weights from the OLS residuals) or `NONE` (OLS).
    data_rtol : float
        Relative tolerance of the data-rank check.
    allow_rank_deficient : bool
        Drop the base parameters the data do not excite instead of raising. The offset columns
        of joints that move one way only are dropped in any case (`DataRank.left_out`).
    weights : ndarray, shape (n,), optional
        Explicit per-joint row weights (overrides `weighting`'s choice of 1/σᵢ); the
        covariance then assumes the weighted residuals have a common variance.
    source : str, optional
        The file(s) the data came from, named in errors.

    Raises
    ------
    RankDeficientError
        The data do not excite every base parameter (and `allow_rank_deficient` is False),
        or there are fewer rows than parameters.
    """
    n_rows = int(stack.rows.sum())
    _check_row_count(stack, n_rows, data_rtol, source)
    rank_info = data_rank(stack, rtol=data_rtol)
    if rank_info.refused and not allow_rank_deficient:
        raise RankDeficientError(rank_info.problem, path=source, hint=rank_info.hint)
    keep = [k for k in range(stack.n_base) if k not in set(rank_info.unexcited)]
    fit = _fit(stack, keep, weighting, weights)
    return _estimate(stack, fit, rank_info, weighting, weights is not None, n_rows)


@dataclass(frozen=True, eq=False)
class JointErrors(ArrayValue):
    """Per-joint torque errors of a model on a log (arrays of shape (n,)).

    rms : RMS of τ_measured − τ_predicted; rel_rms : that over the RMS of τ_measured;
    max_abs : largest |error|; torque_rms : RMS of τ_measured. relative_error: over all joints.
    """

    joint_names: tuple[str, ...]
    rms: np.ndarray
    rel_rms: np.ndarray
    max_abs: np.ndarray
    torque_rms: np.ndarray
    relative_error: float
    n_samples: int

    def table(self) -> list[dict[str, object]]:
        """Rows {joint, rms, rel_rms, max_abs, torque_rms} for JSON and reports."""
        return [
            {"joint": j, "rms": float(a), "rel_rms": float(b), "max_abs": float(c), "torque_rms": float(d)}
            for j, a, b, c, d in zip(
                self.joint_names, self.rms, self.rel_rms, self.max_abs, self.torque_rms, strict=True
            )
        ]


class JointErrorSums:
    """Accumulates the sums behind `JointErrors` piece by piece (flat memory in log length)."""

    def __init__(self, joint_names: tuple[str, ...]) -> None:
        n = len(joint_names)
        self.joint_names = tuple(joint_names)
        self.ss = np.zeros(n)
        self.uu = np.zeros(n)
        self.peak = np.zeros(n)
        self.rows = 0

    def add(self, measured: np.ndarray, predicted: np.ndarray) -> None:
        """Add a piece of measured and predicted torques, each (m, n)."""
        meas = np.asarray(measured, float)
        err = meas - np.asarray(predicted, float)
        if err.shape[0] == 0:
            return
        self.ss += np.einsum("ij,ij->j", err, err)
        self.uu += np.einsum("ij,ij->j", meas, meas)
        self.peak = np.maximum(self.peak, np.abs(err).max(axis=0))
        self.rows += err.shape[0]

    def result(self) -> JointErrors:
        """The figures over every piece added (at least one row)."""
        ss, uu, rows = self.ss, self.uu, self.rows
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(uu > 0, np.sqrt(ss / uu), np.inf)
        return JointErrors(
            self.joint_names,
            np.sqrt(ss / rows),
            rel,
            self.peak.copy(),
            np.sqrt(uu / rows),
            float(np.sqrt(ss.sum() / uu.sum())) if uu.sum() > 0 else float("inf"),
            rows,
        )


def joint_errors(joint_names: tuple[str, ...], measured: np.ndarray, predicted: np.ndarray) -> JointErrors:
    """Torque error figures per joint; `measured`, `predicted` of shape (N, n)."""
    sums = JointErrorSums(joint_names)
    sums.add(measured, predicted)
    return sums.result()
