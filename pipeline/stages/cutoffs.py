"""`identify`'s default low-pass cutoffs: chosen by cross-validation on the logs being fitted.

The logs are read once, up to `MAX_SAMPLES` samples in all (each log, or each window of it, a
segment of its own, as the fit treats them); every candidate cutoff of
`estimation.crossval.candidate_cutoffs` differentiates those samples as the fit would, and
`estimation.crossval.select_cutoff` scores the candidates on blocked time folds and chooses
per joint. The fit then runs with the chosen cutoffs (`DifferentiationConfig.joint_cutoffs_hz`),
and `predict` replays them.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import DynidError, SignalError
from dynid.pipeline.estimation.base_params import BaseParameters
from dynid.pipeline.estimation.crossval import (
    FOLDS,
    MAX_ROWS,
    CutoffSelection,
    FoldStates,
    candidate_cutoffs,
    select_cutoff,
)
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import iter_log_chunks
from dynid.pipeline.logs.log import Log, concat_logs
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from dynid.pipeline.signal.resample import grid_count, grid_times_ns, median_period_ns, resample_block
from dynid.pipeline.stages.states import choose_velocity_source

logger = logging.getLogger("dynid.cutoffs")

CROSS_VALIDATION = "cross-validation on held-out torque"
"""The `cutoff_source` of a fit's differentiation records when the cutoffs were chosen here."""

MAX_SAMPLES = 30_000
"""Raw samples read for the cross-validation, in all (30 s at 1 kHz): enough for blocked folds of
an exciting motion, and a bounded cost whatever the logs' length."""


def cross_validation_applies(config: DifferentiationConfig) -> bool:
    """The data choose the cutoffs: Butterworth with neither `cutoff_hz` nor per-joint cutoffs given."""
    return config.method == "butterworth" and config.cutoff_hz is None and config.joint_cutoffs_hz is None


def first_segments(
    model: RobotModel, logs: Sequence[Path], ingest: IngestConfig, chunk_rows: int
) -> list[Log]:
    """The first `MAX_SAMPLES` raw samples of the logs, one `Log` per log or window."""
    out: list[Log] = []
    budget = MAX_SAMPLES
    # The fit reads the logs again and says what the readers noticed; said once is enough.
    reader_log = logging.getLogger("dynid.ingest")
    level = reader_log.level
    reader_log.setLevel(logging.ERROR)
    try:
        return _read_segments(model, logs, ingest, chunk_rows, out, budget)
    finally:
        reader_log.setLevel(level)


def _read_segments(
    model: RobotModel,
    logs: Sequence[Path],
    ingest: IngestConfig,
    chunk_rows: int,
    out: list[Log],
    budget: int,
) -> list[Log]:
    for path in logs:
        for window in ingest.per_window():
            try:
                pieces, budget = _first_samples(model, path, window, chunk_rows, budget)
            except DynidError:
                # A log that does not read is the fit's to refuse, naming it (or batch's
                # --keep-going to leave out): the cutoffs are chosen on the others.
                break
            if pieces:
                out.append(concat_logs(pieces))
            if budget <= 0:
                return out
    return out


def _first_samples(
    model: RobotModel, path: Path, window: IngestConfig, chunk_rows: int, budget: int
) -> tuple[list[Log], int]:
    """Up to `budget` samples of one log or window, and the budget left."""
    pieces: list[Log] = []
    stream = iter_log_chunks(
        path,
        model.joint_names,
        window,
        chunk_rows=min(chunk_rows, budget),
        revolute=model.revolute_mask,
        limits=position_limits(model),
        require_effort=True,
    )
    for piece in stream:
        if piece.n_samples:
            pieces.append(piece)
            budget -= piece.n_samples
        if budget <= 0:
            break
    return pieces, budget


def thinned_folds(times: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per segment, the sample indices scored (thinned to `MAX_ROWS` in all) and their folds
    (`FOLDS` contiguous blocks of each segment)."""
    total = sum(t.size for t in times)
    stride = max(1, int(np.ceil(total / MAX_ROWS)))
    keep, folds = [], []
    for t in times:
        idx = np.arange(0, t.size, stride)
        keep.append(idx)
        folds.append(np.minimum((np.arange(idx.size) * FOLDS) // max(idx.size, 1), FOLDS - 1))
    return keep, folds


def _uniform(model: RobotModel, log: Log, config: DifferentiationConfig) -> Log:
    """The log resampled once onto its grid (what every candidate's differentiation would do
    first), continuous joints unwrapped: the candidates then filter the same uniform samples."""
    period = 1e9 / config.rate_hz if config.rate_hz else median_period_ns(log.t_ns)
    q = log.position
    if config.unwrap:
        cont = np.array([j.continuous for j in model.joints], dtype=bool)
        if cont.any():
            q = q.copy()
            q[:, cont] = np.unwrap(q[:, cont], axis=0)
    t0 = int(log.t_ns[0])
    count = grid_count(t0, int(log.t_ns[-1]), period)
    velocity = log.velocity if config.velocity == "logged" else None
    qg, vg, tg = resample_block(log.t_ns, [q, velocity, log.effort], t0, period, 0, count, config.resample)
    assert qg is not None
    k = np.arange(count)
    return log.replace(t_ns=grid_times_ns(t0, period, k), position=qg, velocity=vg, effort=tg)


def candidate_states(
    model: RobotModel,
    segments: list[Log],
    config: DifferentiationConfig,
    candidates: Sequence[float],
    *,
    torque_of_highest_only: bool = False,
) -> list[list[Log]]:
    """Per candidate, the states of every segment, on the grid samples all candidates share.

    `torque_of_highest_only`: the torque is filtered for the highest candidate alone (the others'
    states carry none): a prediction scores every candidate against that one torque.
    """
    uniform = [_uniform(model, seg, config) for seg in segments]
    bare = [seg.replace(effort=None) for seg in uniform] if torque_of_highest_only else uniform
    made = [
        [
            differentiate(
                seg,
                dataclasses.replace(
                    config,
                    cutoff_hz=c,
                    joint_cutoffs_hz=None,
                    rate_hz=1e9 / median_period_ns(seg.t_ns),
                    resample="linear",
                ),
                continuous=model,
            )
            for seg in (uniform if k == len(candidates) - 1 else bare)
        ]
        for k, c in enumerate(candidates)
    ]
    for s in range(len(segments)):
        # The lowest cutoff trims the most: every candidate is scored on the samples it kept.
        common = made[0][s].t_ns
        for per in made[1:]:
            common = np.intersect1d(common, per[s].t_ns, assume_unique=True)
        for per in made:
            sel = np.isin(per[s].t_ns, common, assume_unique=True)
            st = per[s]
            assert st.velocity is not None
            assert st.acceleration is not None
            per[s] = st.replace(
                t_ns=st.t_ns[sel],
                position=st.position[sel],
                velocity=st.velocity[sel],
                acceleration=st.acceleration[sel],
                effort=None if st.effort is None else st.effort[sel],
            )
    return made


def kept_samples(per_segment: list[Log], keep: list[np.ndarray]) -> Log:
    """The kept (thinned) samples of every segment's states, one after the other; t_ns numbers them."""

    def cat(attr: str) -> np.ndarray | None:
        if any(getattr(st, attr) is None for st in per_segment):
            return None
        return np.concatenate([getattr(st, attr)[k] for st, k in zip(per_segment, keep, strict=True)])

    position = cat("position")
    assert position is not None
    return per_segment[0].replace(
        t_ns=np.arange(sum(k.size for k in keep), dtype=np.int64),
        position=position,
        velocity=cat("velocity"),
        acceleration=cat("acceleration"),
        effort=cat("effort"),
    )


def _fold_states(per_segment: list[Log], keep: list[np.ndarray], folds: list[np.ndarray]) -> FoldStates:
    st = kept_samples(per_segment, keep)
    assert st.velocity is not None
    assert st.acceleration is not None
    assert st.effort is not None
    return FoldStates(st.position, st.velocity, st.acceleration, st.effort, np.concatenate(folds))


@dataclass(frozen=True, kw_only=True)
class FitSettings:
    """What the cross-validation fits the way the fit does: the regressor's drive columns, the
    structural base parameters, the rows each joint's equations keep, WLS or OLS, whether q̇
    comes from the log's velocities when it has them, samples per piece read."""

    options: RegressorOptions
    base: BaseParameters
    rows: RowSelection | None
    weighting: bool
    velocity_auto: bool = False
    chunk_rows: int = 100_000


def cross_validated_cutoffs(
    model: RobotModel,
    logs: Sequence[Path],
    ingest: IngestConfig,
    config: DifferentiationConfig,
    fit: FitSettings,
) -> CutoffSelection | None:
    """The cutoffs of `identify`'s default (see the module docstring); None when no log reads.

    Raises SignalError when the logs are too short for the filters or the folds.
    """
    segments = first_segments(model, logs, ingest, fit.chunk_rows)
    if not segments:
        return None  # no log reads: the fit refuses them, naming each
    config = choose_velocity_source(config, segments[0], auto=fit.velocity_auto)
    # Periods are averaged by the fit; the cutoff is chosen on the log as recorded.
    config = dataclasses.replace(config, periods=1, period_s=None, period_start_s=None)
    rate = config.rate_hz or 1e9 / median_period_ns(segments[0].t_ns)
    # Decimated states must keep the cutoffs below their own Nyquist frequency; the folds are
    # scored on every grid sample (decimation only thins the states the filter made).
    candidates = candidate_cutoffs(rate / config.decimate)
    config = dataclasses.replace(config, decimate=1)
    made = candidate_states(model, segments, config, candidates)
    keep, folds = thinned_folds([st.t_ns for st in made[0]])
    if sum(k.size for k in keep) < FOLDS * 20:
        raise SignalError(
            "too few samples to choose the cutoff by cross-validation",
            path=", ".join(str(p) for p in logs),
            hint="Record a longer log, or give --cutoff HZ",
        )
    states = [_fold_states(per, keep, folds) for per in made]
    return select_cutoff(
        model, fit.options, fit.base, candidates, states, rows=fit.rows, weighting=fit.weighting
    )


def choose_fit_cutoffs(
    model: RobotModel,
    logs: Sequence[Path],
    ingest: IngestConfig,
    config: DifferentiationConfig,
    fit: FitSettings,
) -> tuple[DifferentiationConfig, CutoffSelection | None]:
    """The fit's differentiation with the cutoffs cross-validation chooses, and the selection;
    `config` unchanged (and None) when a cutoff is given or the method is not Butterworth. Logs too
    short for the candidates' filters keep the spectrum rule, with a warning."""
    if not cross_validation_applies(config):
        return config, None
    try:
        selection = cross_validated_cutoffs(model, logs, ingest, config, fit)
    except SignalError as exc:
        logger.warning("cutoff: cross-validation not possible (%s); the spectrum of q chooses", exc.problem)
        return config, None
    if selection is None:
        return config, None
    return dataclasses.replace(config, joint_cutoffs_hz=selection.chosen_hz), selection
