"""The stacked regressor, reduced chunk by chunk to what the estimate needs.

For a log of N samples the stacked base regressor Ȳ has N·n rows; a 60-minute 1 kHz log
of a 7-joint arm would need gigabytes. The least-squares problems of `estimate` only need,
for each joint i, the triangular factor Rᵢ of the joint's own rows ``[Ȳᵢ ūᵢ]`` (Ȳᵢ: the
rows of joint i, ūᵢ its torques), because

    ‖ūᵢ − Ȳᵢ β‖² = ‖Rᵢ [β; −1]‖²  and  [Ȳᵢ ūᵢ]ᵀ[Ȳᵢ ūᵢ] = RᵢᵀRᵢ.

Per-joint factors make per-joint weights (Gautier's WLS) and per-joint residuals exact
without the rows. Each chunk updates Rᵢ by a Householder QR of ``[Rᵢ; new rows]``, which
is backward stable (no squared condition number, unlike summing normal equations). Only
the columns that can be non-zero on joint i's rows enter its QR (the torque of joint i
depends on the bodies it carries and its own drive only), which cuts the work by about 3×
on a 6-joint chain.

A `Stack` also keeps a decimated trace of samples (at most `TRACE_MAX` samples spread
over the whole log) for the report's plots, per-joint motion statistics for the
excitation check, and a summary of the data (duration, rate, how the states were made).
"""

from __future__ import annotations

import json
import struct
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from dynid.pipeline.common.atomic import atomic_path, to_jsonable
from dynid.pipeline.common.blas import blas_single_threaded, single_threaded_blas
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.regressor import RegressorOptions, column_names, regressor
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.base_params import (
    BaseParameters,
    base_parameters_from_matrix,
    find_base_parameters,
    joint_supports,
    random_states,
)
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.sections import DataSummary, LogEntry, RowSelectionSummary, entry_of_states
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.robot import RobotModel
from scipy.linalg import lapack

TRACE_MAX = 1024
"""The decimated trace holds between TRACE_MAX/2 and TRACE_MAX samples, evenly strided."""

BLOCK_LEN = 256
"""Samples per contiguous block kept to estimate the residuals' autocorrelation."""

BLOCK_MAX = 8
"""At most this many contiguous blocks, spread over the log (stride doubling, like the trace)."""

MIN_MOTION = 1e-3
"""A joint whose position range is below this (rad or m) is taken as never moving."""

NPZ_FORMAT = "dynid-stack"
NPZ_VERSION = 1


@dataclass(frozen=True, eq=False)
class JointMotion(ArrayValue):
    """Per-joint motion statistics of a log (arrays of shape (n,)).

    q_min, q_max : position range (rad or m)
    qd_rms, qd_max_abs : velocity RMS and peak magnitude (rad/s or m/s)
    qd_min, qd_max : smallest and largest velocity (rad/s or m/s); NaN when unknown (a
        regressor .npz written before they were recorded)
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_rms: np.ndarray
    qd_max_abs: np.ndarray
    qd_min: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qd_max: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def q_range(self) -> np.ndarray:
        """max − min of each joint's position."""
        return self.q_max - self.q_min

    def one_way(self, rtol: float = 0.01) -> np.ndarray:
        """(n,) bool: joints that move but (nearly) only in one direction.

        The velocity never goes beyond `rtol`·max|q̇| the other way, so sign(q̇) is (nearly)
        constant and the Coulomb column (nearly) equals the offset column. False when the
        extremes are unknown.
        """
        if self.qd_min.shape != self.q_min.shape or self.qd_max.shape != self.q_min.shape:
            return np.zeros(self.q_min.shape, dtype=bool)
        moving = self.q_range >= MIN_MOTION
        slack = rtol * self.qd_max_abs
        with np.errstate(invalid="ignore"):
            return moving & ((self.qd_min >= -slack) | (self.qd_max <= slack))


@dataclass(frozen=True, eq=False)
class Trace(ArrayValue):
    """A strided subset of samples kept for plots.

    t : (k,) seconds from the first sample; tau : (k, n) measured torques;
    rows : (k, n, r) base-regressor rows, so predicted torques are ``rows @ β``;
    kept : (k, n) whether each sample is in joint j's equations (`RowSelection`), None: all.
    """

    t: np.ndarray
    tau: np.ndarray
    rows: np.ndarray
    kept: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class RowSubset(ArrayValue):
    """Per-joint factors (n, r + 1, r + 1) and row counts (n,) of a subset of a stack's rows."""

    r_factors: np.ndarray
    rows: np.ndarray


@dataclass(frozen=True, eq=False)
class Stack(ArrayValue):
    """The stacked base regressor and torques of one log, reduced for least squares.

    Attributes
    ----------
    joint_names : tuple of str, length n
    options : RegressorOptions
        Drive columns of the regressor.
    base : BaseParameters
        Structural base parameters; the stack's columns are ``base.independent``.
    r_factors : ndarray, shape (n, r + 1, r + 1)
        Rᵢ with ``RᵢᵀRᵢ = [Ȳᵢ ūᵢ]ᵀ[Ȳᵢ ūᵢ]`` (base columns, then the torque column).
    rows : ndarray of int, shape (n,)
        Number of rows (equations: samples kept, see `RowSelection`) of each joint.
    motion : JointMotion
    trace : Trace
        Strided samples over the whole log, for plots.
    summary : DataSummary
        What the stack was made of: samples, duration, rate, source, effort kind, per log how
        it was read and its states made, the rows kept per joint.
    unexcited : dict
        Joint name → base parameters that cannot be identified because the joint never
        moves (empty when every joint moves).
    blocks : Trace or None
        Contiguous runs of `BLOCK_LEN` samples (t, tau and rows of shape (k·BLOCK_LEN, ...)),
        spread over the log: `estimate` measures the residuals' autocorrelation on them.
    away_from_reversals : RowSubset or None
        The factors of the kept rows away from velocity reversals (`RowSelection.away_from_reversals`),
        when the filters' smear was known: `estimate` measures the bias of the reversals with them.
    """

    joint_names: tuple[str, ...]
    options: RegressorOptions
    base: BaseParameters
    r_factors: np.ndarray
    rows: np.ndarray
    motion: JointMotion
    trace: Trace
    summary: DataSummary
    unexcited: dict[str, list[str]] = field(default_factory=dict)
    blocks: Trace | None = None
    away_from_reversals: RowSubset | None = None

    @property
    def n_dof(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def n_base(self) -> int:
        """Number of base columns r."""
        return self.base.n_base

    @property
    def n_samples(self) -> int:
        """Number of samples N (a joint's equations may hold fewer: `rows`)."""
        return self.summary.n_samples


class _TraceBuffer:
    """Keep every `stride`-th sample; when full, drop every other kept one and double the stride."""

    def __init__(self, n: int, r: int, capacity: int = TRACE_MAX) -> None:
        self.capacity = capacity
        self.stride = 1
        self.t = np.empty(capacity)
        self.tau = np.empty((capacity, n))
        self.rows = np.empty((capacity, n, r))
        self.count = 0

    def add(self, start: int, t: np.ndarray, tau: np.ndarray, y: np.ndarray, columns: np.ndarray) -> None:
        """Offer samples start, start+1, ... (global indices); y is (m, n, p), columns the base ones."""
        m = t.shape[0]
        while True:
            first = (-start) % self.stride
            idx = np.arange(first, m, self.stride)
            if self.count + idx.size <= self.capacity:
                break
            keep = np.arange(0, self.count, 2)
            self.t[: keep.size] = self.t[keep]
            self.tau[: keep.size] = self.tau[keep]
            self.rows[: keep.size] = self.rows[keep]
            self.count = keep.size
            self.stride *= 2
        k = self.count
        self.t[k : k + idx.size] = t[idx]
        self.tau[k : k + idx.size] = tau[idx]
        self.rows[k : k + idx.size] = y[idx][:, :, columns]
        self.count += idx.size

    def freeze(self) -> Trace:
        k = self.count
        return Trace(self.t[:k].copy(), self.tau[:k].copy(), self.rows[:k].copy())


class _BlockBuffer:
    """Keep contiguous blocks of `length` samples, every `stride`-th block; thin out when full."""

    def __init__(self, n: int, r: int, length: int = BLOCK_LEN, capacity: int = BLOCK_MAX) -> None:
        self.length, self.capacity, self.stride = length, capacity, 1
        self.t = np.empty((capacity, length))
        self.tau = np.empty((capacity, length, n))
        self.rows = np.empty((capacity, length, n, r))
        self.kept = np.ones((capacity, length, n), dtype=bool)
        self.count = 0
        self.fill = 0  # samples already in the open block (index `count`), 0 when none is open
        self.open_index = -1

    def add(
        self,
        start: int,
        t: np.ndarray,
        tau: np.ndarray,
        y: np.ndarray,
        columns: np.ndarray,
        kept: np.ndarray | None = None,
    ) -> None:
        m = t.shape[0]
        pos = 0
        while pos < m:
            g = start + pos
            block = g // self.length
            within = g % self.length
            take = min(self.length - within, m - pos)
            if block % self.stride == 0:
                if within == 0:
                    if self.count == self.capacity:
                        keep = np.arange(0, self.count, 2)
                        for arr in (self.t, self.tau, self.rows, self.kept):
                            arr[: keep.size] = arr[keep]
                        self.count = keep.size
                        self.stride *= 2
                        continue
                    self.open_index = block
                if self.open_index == block and block % self.stride == 0:
                    sl = slice(pos, pos + take)
                    self.t[self.count, within : within + take] = t[sl]
                    self.tau[self.count, within : within + take] = tau[sl]
                    self.rows[self.count, within : within + take] = y[sl][:, :, columns]
                    self.kept[self.count, within : within + take] = True if kept is None else kept[sl]
                    if within + take == self.length:
                        self.count += 1
                        self.open_index = -1
            pos += take

    def freeze(self) -> Trace | None:
        k = self.count
        if k == 0:
            return None
        n, r = self.rows.shape[2], self.rows.shape[3]
        return Trace(
            self.t[:k].reshape(-1).copy(),
            self.tau[:k].reshape(-1, n).copy(),
            self.rows[:k].reshape(-1, n, r).copy(),
            self.kept[:k].reshape(-1, n).copy(),
        )


class StackBuilder:
    """Accumulate a `Stack` from chunks of states (streaming: memory independent of N).

    Parameters
    ----------
    model : RobotModel
    options : RegressorOptions
    base : BaseParameters
        Structural base parameters of (model, options).
    chunk : int
        Samples per regressor evaluation (bounded temporaries).
    rows : RowSelection, optional
        Which samples enter each joint's equations (`dynid.pipeline.estimation.rows`); None keeps
        every row. The trace and the blocks keep every sample (plots, residual correlation).
    """

    def __init__(
        self,
        model: RobotModel,
        options: RegressorOptions,
        base: BaseParameters,
        *,
        chunk: int = 2048,
        rows: RowSelection | None = None,
    ) -> None:
        if tuple(base.column_names) != column_names(model, options):
            raise ValueError("base parameters were computed for other regressor columns")
        self.model, self.options, self.base, self.chunk = model, options, base, chunk
        n, r = model.n_dof, base.n_base
        self.supports = joint_supports(model, options, base)
        self._cols = [np.asarray(base.independent)[s] for s in self.supports]
        self._r = [np.zeros((0, s.size + 1)) for s in self.supports]
        self.rows = np.zeros(n, dtype=np.int64)
        self.selection = rows
        self._smear_s: np.ndarray | None = None
        self._r_away = [np.zeros((0, s.size + 1)) for s in self.supports]
        # With a filter smear set, the kept rows are factored in two parts, away from reversals and
        # near them, merged at the end: each row is reduced once, not once more for the subset.
        self._r_near = [np.zeros((0, s.size + 1)) for s in self.supports]
        self._rows_away = np.zeros(n, dtype=np.int64)
        self.n_samples = 0
        self._q_min = np.full(n, np.inf)
        self._q_max = np.full(n, -np.inf)
        self._qd_sq = np.zeros(n)
        self._qd_max = np.zeros(n)
        self._qd_min = np.full(n, np.inf)
        self._qd_max_signed = np.full(n, -np.inf)
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._pending_n = 0
        self._done = 0
        self._trace = _TraceBuffer(n, r)
        self._blocks = _BlockBuffer(n, r)
        self._t0_ns: int | None = None
        self._t_last_ns = 0
        self._first_record = LogRecord()
        self._source = ""
        self._effort_kind = "torque"
        self._base_index = np.asarray(base.independent)

    def set_filter_smear(self, smear_s: np.ndarray | None) -> None:
        """How long each joint's filter smears a step (s, `FilterPlan.step_smear_s`), for the rows
        processed from now on; None (the default) keeps no rows away from reversals apart."""
        self._smear_s = None if smear_s is None else np.asarray(smear_s, dtype=float).copy()

    @blas_single_threaded
    def add(self, log: Log) -> None:
        """Add a chunk of states (q, q̇, q̈ and τ all present, joints in model order)."""
        if log.effort is None:
            # Checked first: differentiating cannot make torques, so that advice would not help.
            raise SignalError(
                "the log has no joint torques (effort) to fit",
                path=log.source or None,
                hint="Map its effort columns (--effort PATTERN of identify or ingest, e.g. 'tau{i}'); "
                "motor currents work too, with --effort-kind current --torque-constants",
            )
        if log.velocity is None or log.acceleration is None:
            missing = [
                n for n, a in (("velocity", log.velocity), ("acceleration", log.acceleration)) if a is None
            ]
            raise SignalError(
                f"the states have no {' or '.join(missing)}",
                path=log.source or None,
                hint="Run `dynid differentiate` first, or `dynid identify` on the raw log",
            )
        if tuple(log.joint_names) != self.model.joint_names:
            raise SignalError(
                f"joints {list(log.joint_names)} do not match the robot's {list(self.model.joint_names)}",
                path=log.source or None,
            )
        if log.effort_kind is EffortKind.CURRENT:
            # One parameter vector serves every joint only in torque units: currents scale each
            # joint's rows by its own unknown k_t·n_r, so a fit on them would be silently wrong.
            raise SignalError(
                "the efforts are motor currents, not joint torques",
                path=log.source or None,
                hint="Give --torque-constants K1,...,Kn (k_t·n_r in N·m/A per joint) to convert them",
            )
        m = log.n_samples
        if m == 0:
            return
        if self._t0_ns is None:
            self._t0_ns = int(log.t_ns[0])
            self._first_record = log.record
            self._source = log.source
            self._effort_kind = log.effort_kind.value
        elif int(log.t_ns[0]) <= self._t_last_ns:
            raise SignalError("chunks overlap or go back in time", path=log.source or None)
        self._t_last_ns = int(log.t_ns[-1])
        t_rel = (log.t_ns - self._t0_ns).astype(np.float64) * 1e-9
        signals = (t_rel, log.position, log.velocity, log.acceleration, log.effort)
        pos = 0
        if self._pending_n:
            take = min(self.chunk - self._pending_n, m)
            self._pending.append(tuple(a[:take].copy() for a in signals))
            self._pending_n += take
            pos = take
            if self._pending_n == self.chunk:
                self._flush()
        while m - pos >= self.chunk:
            self._process(*(a[pos : pos + self.chunk] for a in signals))
            pos += self.chunk
        if pos < m:
            # A copy, so a view does not keep the caller's whole piece alive.
            self._pending.append(tuple(a[pos:].copy() for a in signals))
            self._pending_n += m - pos
        self.n_samples += m

    def _flush(self) -> None:
        if self._pending_n:
            joined = [np.concatenate(parts) for parts in zip(*self._pending, strict=True)]
            self._pending, self._pending_n = [], 0
            self._process(*joined)

    def _process(
        self, t_rel: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray
    ) -> None:
        """Reduce one block of samples that starts at global sample `self._done`.

        Blocks are cut at multiples of `chunk` samples from the first sample, whatever the
        pieces the caller adds: the same samples give bit-identical factors however the log
        was split (a streamed `identify` and `regressor` on its states.csv agree exactly).
        """
        start = self._done
        self._q_min = np.minimum(self._q_min, q.min(axis=0))
        self._q_max = np.maximum(self._q_max, q.max(axis=0))
        self._qd_sq += np.einsum("ij,ij->j", qd, qd)
        self._qd_max = np.maximum(self._qd_max, np.abs(qd).max(axis=0))
        self._qd_min = np.minimum(self._qd_min, qd.min(axis=0))
        self._qd_max_signed = np.maximum(self._qd_max_signed, qd.max(axis=0))
        y = regressor(self.model, q, qd, qdd, self.options).reshape(q.shape[0], self.model.n_dof, -1)
        keep = None if self.selection is None else self.selection.keep(qd)
        self.rows += q.shape[0] if keep is None else keep.sum(axis=0)
        if self._smear_s is None:
            self._update(y, tau, [(self._r, keep)])
        else:
            away = (self.selection or RowSelection(min_speed=0.0)).away_from_reversals(qd, qdd, self._smear_s)
            self._rows_away += away.sum(axis=0)
            kept = np.ones(away.shape, dtype=bool) if keep is None else keep
            self._update(y, tau, [(self._r_away, away), (self._r_near, kept & ~away)])
        self._trace.add(start, t_rel, tau, y, self._base_index)
        self._blocks.add(start, t_rel, tau, y, self._base_index, keep)
        self._done += q.shape[0]

    def _update(
        self, y: np.ndarray, tau: np.ndarray, parts: list[tuple[list[np.ndarray], np.ndarray | None]]
    ) -> None:
        """Reduce the block's rows into each part's factors: the rows its mask (m, n) selects, all
        rows where the mask is None."""
        for i, cols in enumerate(self._cols):
            y_i, tau_i = y[:, i, cols], tau[:, i]  # joint i's columns on its support, contiguous
            for factors, selected in parts:
                if selected is None:
                    factors[i] = _reduced(factors[i], y_i, tau_i)
                else:
                    rows = selected[:, i]
                    factors[i] = _reduced(factors[i], y_i[rows], tau_i[rows])

    def _first_entry(self) -> tuple[LogEntry, ...]:
        """The log the first piece came from, as far as its records tell (the stages that read
        the logs replace it with one entry per log)."""
        return entry_of_states(self._first_record.to_document(), self._source, int(self.n_samples))

    def _row_selection(self) -> RowSelectionSummary | None:
        if self.selection is None:
            return None
        speed = self.selection.min_speed
        return RowSelectionSummary(
            min_speed=tuple(float(v) for v in speed) if isinstance(speed, tuple) else float(speed),
            rows_kept=tuple(int(v) for v in self.rows),
            fraction_kept=tuple(float(v) / self.n_samples for v in self.rows),
        )

    def finish(self) -> Stack:
        """The accumulated stack (raises SignalError when no samples were added)."""
        if self.n_samples == 0:
            raise SignalError("the log has no samples")
        with single_threaded_blas():
            self._flush()
            merged = [
                _reduced(r, np.vstack([a[:, :-1], b[:, :-1]]), np.concatenate([a[:, -1], b[:, -1]]))
                for r, a, b in zip(self._r, self._r_away, self._r_near, strict=True)
            ]
        factors = self._full_factors(merged)
        away = None
        if self._smear_s is not None:
            away = RowSubset(self._full_factors(self._r_away), self._rows_away.copy())
        motion = JointMotion(
            self._q_min.copy(),
            self._q_max.copy(),
            np.sqrt(self._qd_sq / self.n_samples),
            self._qd_max.copy(),
            self._qd_min.copy(),
            self._qd_max_signed.copy(),
        )
        duration = (self._t_last_ns - (self._t0_ns or 0)) * 1e-9
        summary = DataSummary(
            n_samples=int(self.n_samples),
            duration_s=duration,
            rate_hz=(self.n_samples - 1) / duration if duration > 0 else None,
            source=self._source,
            effort_kind=self._effort_kind,
            logs=self._first_entry(),
            row_selection=self._row_selection(),
        )
        unexcited = unexcited_parameters(self.model, self.options, self.base, motion)
        return Stack(
            self.model.joint_names,
            self.options,
            self.base,
            factors,
            self.rows.copy(),
            motion,
            self._trace.freeze(),
            summary,
            unexcited,
            self._blocks.freeze(),
            away,
        )

    def _full_factors(self, parts: list[np.ndarray]) -> np.ndarray:
        """The per-joint factors on their supports placed in the (n, r + 1, r + 1) layout."""
        n, r = self.model.n_dof, self.base.n_base
        factors = np.zeros((n, r + 1, r + 1))
        for i, sup in enumerate(self.supports):
            cols = np.append(sup, r)
            rf = parts[i]
            # Mixed basic/advanced indexing puts the advanced axis first: the value is rf transposed.
            factors[i, : rf.shape[0], cols] = rf.T
        return factors


def _reduced(r_old: np.ndarray, y: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The triangular factor R of [r_old; [y τ]] (the rows' QR, Q dropped): what the rows add to the
    normal equations and to the residual, in (k + 1) rows at most."""
    m, k = y.shape
    if m == 0:
        return r_old
    top = r_old.shape[0]
    # Fortran order: LAPACK works in place without a transposed copy.
    a = np.empty((top + m, k + 1), order="F")
    a[:top] = r_old
    a[top:, :k] = y
    a[top:, k] = tau
    # geqrt (blocked Householder, compact WY) is several times faster than geqrf on these
    # tall, narrow blocks; R is its upper triangle.
    out, _t, info = lapack.dgeqrt(max(1, min(32, k + 1, a.shape[0])), a, overwrite_a=1)
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise RuntimeError(f"dgeqrt failed with info={info}")
    return np.triu(out[: min(out.shape[0], k + 1)])


def unexcited_parameters(
    model: RobotModel, options: RegressorOptions, base: BaseParameters, motion: JointMotion
) -> dict[str, list[str]]:
    """Base parameters lost because some joints never move.

    For the joints whose position range is below `MIN_MOTION`, the structural analysis is
    repeated with those joints locked; the base parameters whose columns become dependent
    (or vanish) are the ones the log cannot identify.
    """
    still = tuple(int(j) for j in np.flatnonzero(motion.q_range < MIN_MOTION))
    if not still:
        return {}
    rng = np.random.default_rng(2024)
    n_states = max(200, int(np.ceil(4 * base.n_columns / model.n_dof)))
    q, qd, qdd = random_states(model, n_states, rng)
    for j in still:
        q[:, j] = 0.5 * (motion.q_min[j] + motion.q_max[j])
        qd[:, j] = 0.0
        qdd[:, j] = 0.0
    y = regressor(model, q, qd, qdd, options)[:, list(base.independent)]
    # The base columns are already in priority order: keep that order for the locked analysis.
    locked = base_parameters_from_matrix(y, base.names, priority=list(range(base.n_base)))
    lost = sorted(set(range(base.n_base)) - set(locked.independent))
    label = ", ".join(model.joint_names[j] for j in still)
    return {label: [base.names[k] for k in lost]}


def stack_chunks(
    model: RobotModel,
    chunks: Iterable[Log],
    options: RegressorOptions,
    base: BaseParameters | None = None,
    *,
    rng: np.random.Generator | None = None,
    chunk: int = 2048,
    rows: RowSelection | None = None,
    filter_smear_s: np.ndarray | None = None,
) -> Stack:
    """Build a `Stack` from an iterable of state chunks (e.g. a streaming differentiator); `rows`:
    which samples enter each joint's equations (None: all); `filter_smear_s`: see
    `StackBuilder.set_filter_smear`."""
    if base is None:
        base = find_base_parameters(model, options, rng=rng if rng is not None else np.random.default_rng(0))
    builder = StackBuilder(model, options, base, chunk=chunk, rows=rows)
    builder.set_filter_smear(filter_smear_s)
    for piece in chunks:
        builder.add(piece)
    return builder.finish()


def stack_log(
    model: RobotModel,
    log: Log,
    options: RegressorOptions,
    base: BaseParameters | None = None,
    *,
    rng: np.random.Generator | None = None,
    chunk: int = 2048,
) -> Stack:
    """Build a `Stack` from one in-memory state log."""
    return stack_chunks(model, [log], options, base, rng=rng, chunk=chunk)


def split_log(log: Log, size: int) -> Iterator[Log]:
    """Cut a log into consecutive pieces of at most `size` samples (views, no copies)."""

    def part(arr: np.ndarray | None, sl: slice) -> np.ndarray | None:
        return None if arr is None else arr[sl]

    for start in range(0, log.n_samples, size):
        sl = slice(start, min(start + size, log.n_samples))
        yield log.replace(
            t_ns=log.t_ns[sl],
            position=log.position[sl],
            velocity=part(log.velocity, sl),
            acceleration=part(log.acceleration, sl),
            effort=part(log.effort, sl),
        )


# ---------------------------------------------------------------------------------------------
# .npz file form (no pickles: arrays plus one JSON string)


def write_stack(path: str | Path, stack: Stack) -> None:
    """Write a stack as `.npz` atomically (arrays + a JSON header; loadable with allow_pickle=False)."""
    header = {
        "format": NPZ_FORMAT,
        "version": NPZ_VERSION,
        "joint_names": list(stack.joint_names),
        "options": stack.options.to_dict(),
        "base": stack.base.to_dict(),
        "summary": stack.summary.to_dict(),
        "unexcited": stack.unexcited,
    }
    arrays = {
        "header": np.array(json.dumps(to_jsonable(header), sort_keys=True)),
        "r_factors": stack.r_factors,
        "rows": stack.rows,
        "motion_q_min": stack.motion.q_min,
        "motion_q_max": stack.motion.q_max,
        "motion_qd_rms": stack.motion.qd_rms,
        "motion_qd_max_abs": stack.motion.qd_max_abs,
        "motion_qd_min": stack.motion.qd_min,
        "motion_qd_max": stack.motion.qd_max,
        "trace_t": stack.trace.t,
        "trace_tau": stack.trace.tau,
        "trace_rows": stack.trace.rows,
    }
    if stack.blocks is not None:
        arrays.update(
            {"blocks_t": stack.blocks.t, "blocks_tau": stack.blocks.tau, "blocks_rows": stack.blocks.rows}
        )
        if stack.blocks.kept is not None:
            arrays["blocks_kept"] = stack.blocks.kept
    if stack.away_from_reversals is not None:
        arrays.update(
            {
                "away_r_factors": stack.away_from_reversals.r_factors,
                "away_rows": stack.away_from_reversals.rows,
            }
        )
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]  # the stub matches **arrays to allow_pickle: bool


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else ""


_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
"""An .npz is a zip archive: a local file header, or the end record of an empty archive."""


def _why_unreadable(path: Path, exc: BaseException) -> str:
    """What is wrong with an .npz numpy or zipfile refused, in dynid's words.

    numpy's own messages are not passed on as they are: for a file that is not an archive, or
    that holds object arrays, they advise loading it with pickles, which must never be done
    with a file from elsewhere.
    """
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic not in _ZIP_MAGIC:
        return "not a zip archive (an .npz starts with the bytes PK)"
    text = _first_line(exc)
    if "pickle" in text.lower():
        return "it holds pickled Python objects, which dynid never loads"
    if isinstance(exc, zipfile.BadZipFile | EOFError):
        return "the archive is truncated or damaged"
    if isinstance(exc, zlib.error | NotImplementedError | struct.error):
        return "the archive is damaged (its compressed data cannot be read)"
    if isinstance(exc, MemoryError):
        return "an array in it claims an impossible size"
    if isinstance(exc, KeyError):
        return "it lacks the header dynid writes (somebody else's .npz)"
    return f"{type(exc).__name__}: {text}"


# What a damaged or foreign .npz raises from numpy/zipfile/zlib while it is read: a cut file
# (BadZipFile, EOFError), corrupt compressed data (zlib.error), a mangled local header (an
# "unsupported compression method": NotImplementedError; struct.error), an encrypted member
# (RuntimeError), an array header claiming a huge shape (MemoryError).
_UNREADABLE = (
    OSError,
    ValueError,
    KeyError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    NotImplementedError,
    RuntimeError,
    MemoryError,
)


def read_stack(path: str | Path) -> Stack:
    """Read a stack written by `write_stack` (ModelFileError when it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError("no such file", path=path)
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"][()]))
            arrays = {k: np.array(data[k]) for k in data.files if k != "header"}
    except _UNREADABLE as exc:
        raise ModelFileError(
            f"not a dynid regressor .npz: {_why_unreadable(path, exc)}",
            path=path,
            hint="Create it with `dynid regressor`",
        ) from None
    if not isinstance(header, dict) or header.get("format") != NPZ_FORMAT:
        raise ModelFileError("not a dynid regressor .npz", path=path, hint="Create it with `dynid regressor`")
    try:
        base = BaseParameters.from_dict(header["base"])
        options = RegressorOptions.from_dict(header["options"])
        joint_names = tuple(str(s) for s in header["joint_names"])
        n, r = len(joint_names), base.n_base
        factors = arrays["r_factors"].astype(float)
        rows = arrays["rows"].astype(np.int64)
        if factors.shape != (n, r + 1, r + 1) or rows.shape != (n,):
            raise ValueError(
                f"r_factors shape {factors.shape} does not match {n} joints and {r} base columns"
            )
        if not np.all(np.isfinite(factors)):
            raise ValueError("non-finite values in r_factors")
        motion = JointMotion(
            arrays["motion_q_min"],
            arrays["motion_q_max"],
            arrays["motion_qd_rms"],
            arrays["motion_qd_max_abs"],
            arrays.get("motion_qd_min", np.full(n, np.nan)),
            arrays.get("motion_qd_max", np.full(n, np.nan)),
        )
        for name, arr in vars(motion).items():
            if arr.shape != (n,):
                raise ValueError(f"motion {name} has shape {arr.shape}, expected ({n},)")
        trace = Trace(arrays["trace_t"], arrays["trace_tau"], arrays["trace_rows"])
        if trace.rows.ndim != 3 or trace.rows.shape[1:] != (n, r):
            raise ValueError("trace rows have the wrong shape")
        blocks = None
        if "blocks_rows" in arrays:
            kept = arrays["blocks_kept"].astype(bool) if "blocks_kept" in arrays else None
            blocks = Trace(arrays["blocks_t"], arrays["blocks_tau"], arrays["blocks_rows"], kept)
            if blocks.rows.ndim != 3 or blocks.rows.shape[1:] != (n, r) or blocks.rows.shape[0] % BLOCK_LEN:
                raise ValueError("block rows have the wrong shape")
            if kept is not None and kept.shape != blocks.tau.shape:
                raise ValueError("the blocks' kept rows have the wrong shape")
        away = None
        if "away_r_factors" in arrays:
            away = RowSubset(arrays["away_r_factors"].astype(float), arrays["away_rows"].astype(np.int64))
            if away.r_factors.shape != factors.shape or away.rows.shape != (n,):
                raise ValueError("the factors away from reversals have the wrong shape")
            if not np.all(np.isfinite(away.r_factors)):
                raise ValueError("non-finite values in away_r_factors")
    except (KeyError, ValueError, TypeError) as exc:
        raise ModelFileError(f"malformed regressor .npz ({exc})", path=path) from None
    return Stack(
        joint_names,
        options,
        base,
        factors,
        rows,
        motion,
        trace,
        DataSummary.from_dict(dict(header.get("summary", {})), source=path),
        {str(k): list(v) for k, v in dict(header.get("unexcited", {})).items()},
        blocks,
        away,
    )
