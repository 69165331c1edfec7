"""Merge regressor stacks of several logs of one robot into one stack (a fleet, a cluster, `make -j`).

A stack keeps, for each joint i, a triangular Rᵢ with RᵢᵀRᵢ = [Ȳᵢ ūᵢ]ᵀ[Ȳᵢ ūᵢ] (see
`dynid.pipeline.estimation.stack`). Stacking the rows of two logs adds their Gram matrices,
and the QR factor of the two factors stacked on each other,

    qr([R_a; R_b]) = R  with  RᵀR = R_aᵀR_a + R_bᵀR_b,

is the factor of all the rows together (Golub & Van Loan, "Matrix Computations", §5.2, the
updating of a QR factorization by a block of rows). The merge is therefore associative and
commutative up to rounding, never forms the normal equations, and gives the estimate of
one stack of all the data: each log can be reduced on its own machine and the factors
reduced in any order (a tree, as Dask does).

The motion statistics combine exactly (min, max, sample-weighted RMS); the plot trace and
the residual blocks of the parts are concatenated on one time axis (each log after the
previous one) and thinned to the same budget as one stack's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.sections import LogEntry
from dynid.pipeline.estimation.stack import (
    BLOCK_LEN,
    BLOCK_MAX,
    MIN_MOTION,
    TRACE_MAX,
    JointMotion,
    RowSubset,
    Stack,
    Trace,
)


def merge_factors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-joint factors R (n, k, k) with RᵢᵀRᵢ = aᵢᵀaᵢ + bᵢᵀbᵢ, for a, b of shape (n, ·, k)."""
    n, k = a.shape[0], a.shape[2]
    out = np.zeros((n, k, k))
    for i in range(n):
        r: np.ndarray = np.linalg.qr(np.vstack([a[i], b[i]]), mode="r")  # type: ignore[assignment]  # stub: QRResult; "r" gives R
        out[i, : r.shape[0]] = r
    return out


def _mismatch(label: str, path: str | Path | None, what: str, first: str | Path | None) -> ModelFileError:
    ref = f" ({first})" if first is not None else ""
    return ModelFileError(
        f"{label} differ from the first regressor file's{ref}: {what}",
        path=path,
        hint="Merge only regressor files of the same robot file, built with the same --friction, "
        "--coulomb, --armature and --seed",
    )


def check_compatible(stacks: Sequence[Stack], paths: Sequence[str | Path | None] | None = None) -> None:
    """Raise ModelFileError naming the file when a stack cannot be merged with the first one."""
    if not stacks:
        raise ModelFileError("no regressor files to merge")
    names = list(paths) if paths is not None else [None] * len(stacks)
    first, first_path = stacks[0], names[0]
    robot0 = first.summary.robot
    for stack, path in zip(stacks[1:], names[1:], strict=True):
        if stack.joint_names != first.joint_names:
            raise _mismatch(
                "the joints", path, f"{list(stack.joint_names)} vs {list(first.joint_names)}", first_path
            )
        if stack.options.to_dict() != first.options.to_dict():
            raise _mismatch(
                "the regressor options",
                path,
                f"{stack.options.to_dict()} vs {first.options.to_dict()}",
                first_path,
            )
        if stack.base.to_dict() != first.base.to_dict():
            raise _mismatch(
                "the base parameters",
                path,
                "another robot, other drive columns or another --seed",
                first_path,
            )
        robot = stack.summary.robot
        sha, sha0 = (robot.sha256 if robot else ""), (robot0.sha256 if robot0 else "")
        if sha and sha0 and sha != sha0:
            raise _mismatch("the robot files", path, f"sha256 {sha[:12]}… vs {sha0[:12]}…", first_path)
        kind, kind0 = stack.summary.effort_kind, first.summary.effort_kind
        if kind and kind0 and kind != kind0:
            raise _mismatch("the effort kinds", path, f"{kind} vs {kind0}", first_path)


def _thin(t: np.ndarray, tau: np.ndarray, rows: np.ndarray, capacity: int) -> Trace:
    step = 1
    while t.size > capacity * step:
        step *= 2
    return Trace(t[::step].copy(), tau[::step].copy(), rows[::step].copy())


def _thin_blocks(blocks: list[Trace]) -> Trace | None:
    if not blocks:
        return None
    t = np.concatenate([b.t for b in blocks]).reshape(-1, BLOCK_LEN)
    tau = np.concatenate([b.tau for b in blocks])
    rows = np.concatenate([b.rows for b in blocks])
    kept = np.concatenate([np.ones(b.tau.shape, dtype=bool) if b.kept is None else b.kept for b in blocks])
    n, r = rows.shape[1], rows.shape[2]
    tau, rows = tau.reshape(t.shape[0], BLOCK_LEN, n), rows.reshape(t.shape[0], BLOCK_LEN, n, r)
    kept = kept.reshape(t.shape[0], BLOCK_LEN, n)
    step = 1
    while t.shape[0] > BLOCK_MAX * step:
        step *= 2
    return Trace(
        t[::step].reshape(-1),
        tau[::step].reshape(-1, n),
        rows[::step].reshape(-1, n, r),
        kept[::step].reshape(-1, n),
    )


def _unexcited(stacks: Sequence[Stack], motion: JointMotion) -> dict[str, list[str]]:
    """Joints still in every part and in the merged motion keep the parts' verdict; else none."""
    still = tuple(np.flatnonzero(motion.q_range < MIN_MOTION))
    if not still:
        return {}
    verdicts = [s.unexcited for s in stacks]
    if all(v == verdicts[0] for v in verdicts):
        return dict(verdicts[0])
    # Parts disagree (each still on other joints): a parameter is lost only if lost in every part.
    lost = set.intersection(*({name for names in v.values() for name in names} for v in verdicts))
    label = ", ".join(stacks[0].joint_names[j] for j in still)
    return {label: sorted(lost)} if lost else {}


def merge_stacks(stacks: Sequence[Stack], paths: Sequence[str | Path | None] | None = None) -> Stack:
    """One stack equivalent to stacking all the parts' samples (see the module docstring).

    Parameters
    ----------
    stacks : the parts, in log order (the trace's time axis follows it)
    paths : their files, for error messages and the summary (optional)

    Raises
    ------
    ModelFileError
        No stacks, or a part of another robot, other joints, options or base parameters.
    """
    check_compatible(stacks, paths)
    names = [str(p) for p in paths] if paths is not None else [s.summary.source for s in stacks]
    if len(stacks) == 1:
        return stacks[0]
    factors = stacks[0].r_factors
    for s in stacks[1:]:
        factors = merge_factors(factors, s.r_factors)
    counts = np.array([s.n_samples for s in stacks], dtype=float)
    total = float(counts.sum())
    motions = [s.motion for s in stacks]
    motion = JointMotion(
        np.min([m.q_min for m in motions], axis=0),
        np.max([m.q_max for m in motions], axis=0),
        np.sqrt(np.sum([c * m.qd_rms**2 for c, m in zip(counts, motions, strict=True)], axis=0) / total),
        np.max([m.qd_max_abs for m in motions], axis=0),
        np.min([m.qd_min for m in motions], axis=0),
        np.max([m.qd_max for m in motions], axis=0),
    )
    # One time axis: each part's trace after the previous part's end (one median period later).
    offset = 0.0
    ts, taus, rows, blocks = [], [], [], []
    for s in stacks:
        dur = s.summary.duration_s or (float(s.trace.t[-1]) if s.trace.t.size else 0.0)
        rate = s.summary.rate_hz
        gap = 1.0 / float(rate) if rate else 0.0
        ts.append(s.trace.t + offset)
        taus.append(s.trace.tau)
        rows.append(s.trace.rows)
        if s.blocks is not None:
            blocks.append(Trace(s.blocks.t + offset, s.blocks.tau, s.blocks.rows, s.blocks.kept))
        offset += dur + gap
    trace = _thin(np.concatenate(ts), np.concatenate(taus), np.concatenate(rows), TRACE_MAX)
    duration = sum(s.summary.duration_s for s in stacks)
    logs: list[LogEntry] = []
    for s, name in zip(stacks, names, strict=True):
        logs += s.summary.logs or [LogEntry(name, int(s.n_samples))]
    merged_rows = np.sum([s.rows for s in stacks], axis=0)
    selection = stacks[0].summary.row_selection
    summary = replace(
        stacks[0].summary,
        n_samples=int(total),
        duration_s=duration,
        rate_hz=(total - len(stacks)) / duration if duration > 0 else None,
        source=", ".join(s.summary.source or name for s, name in zip(stacks, names, strict=True)),
        logs=tuple(logs),
        merged=tuple(names),
        # The rows kept are those of all the parts together.
        row_selection=None
        if selection is None
        else replace(
            selection,
            rows_kept=tuple(int(v) for v in merged_rows),
            fraction_kept=tuple(float(v) / total for v in merged_rows),
        ),
    )
    return replace(
        stacks[0],
        r_factors=factors,
        rows=merged_rows,
        motion=motion,
        trace=trace,
        summary=summary,
        unexcited=_unexcited(stacks, motion),
        blocks=_thin_blocks(blocks),
        away_from_reversals=_merged_subsets([s.away_from_reversals for s in stacks]),
    )


def _merged_subsets(parts: Sequence[RowSubset | None]) -> RowSubset | None:
    """The rows away from reversals of all the parts (None unless every part has them)."""
    if any(p is None for p in parts):
        return None
    subsets = [p for p in parts if p is not None]
    factors = subsets[0].r_factors
    for p in subsets[1:]:
        factors = merge_factors(factors, p.r_factors)
    return RowSubset(factors, np.sum([p.rows for p in subsets], axis=0))
