"""The low-pass cutoff of a predicted log's states, chosen on that log's own torque.

Why: the identified parameters hardly depend on the cutoff of the fit (on a simulated Panda, the
parameters fitted at 20 and at 32 Hz predict a second run equally well when its states are
filtered alike), but the best filter for the states of a log depends on that log: on the same
robot, one excitation was best predicted at 32 Hz and another at 20 Hz, where 32 Hz was 2.5×
worse. The filter that serves a prediction is therefore chosen on the log predicted, when it has
torques: for each candidate c of the fit's cross-validation (`crossval.candidate_cutoffs`, one
cutoff for every joint, since each joint's torque depends on
the states of all) the model — not refitted — predicts the torque of the log's first
`cutoffs.MAX_SAMPLES` samples, scored per joint against the measured torque filtered at the
highest candidate (the same target for all), on the rows the fit's row selection keeps. The score of
a candidate is its worst joint's relative error (the figure a prediction is judged by), and the
smallest cutoff below the highest whose score is within `TOLERANCE` of the best wins: the highest
candidate is the target's own band and would track what the target holds there of the model's
blind spots (a sensor resonance). Measured on simulated closed loops (`benchmarks/bench_accuracy.py`):
the mean over joints of each joint's error relative to its best, or a grid twice as fine, chose
25–32 Hz on Panda logs best predicted at 20 Hz (1.45–2.2× worse against the true torque).

Only models whose cutoffs came from cross-validation get this (a cutoff given to `identify`, or
the spectrum rule, is replayed as given), and only logs with torques in the model's units (a log
without them, or with currents read as torques — the joints' median best gain from predicted to
measured torque outside `GAIN_RANGE` — has nothing to choose on: the fit's cutoffs are replayed).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.crossval import candidate_cutoffs
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.resample import median_period_ns
from dynid.pipeline.stages.cutoffs import candidate_states, first_segments, kept_samples, thinned_folds
from dynid.pipeline.stages.predict_rows import predicted_torque

TOLERANCE = 0.01
"""A smaller cutoff wins when its score is within this fraction of the best score."""
GAIN_RANGE = (0.5, 2.0)
"""Range of the median over joints of the gains from predicted to measured torque outside which the
efforts are not taken as the model's torques (and the fit's cutoffs are replayed)."""


@dataclass(frozen=True)
class PredictionCutoff:
    """The candidates, each joint's relative RMS error (%) at each, the score and the choice."""

    candidates_hz: tuple[float, ...]
    joint_errors_pct: tuple[tuple[float, ...], ...]
    scores: tuple[float, ...]
    chosen_hz: float

    def describe(self) -> str:
        """The words added to how the states were made."""
        return f", at {self.chosen_hz:.3g} Hz (the cutoff that best predicts the log's own torque)"

    def to_dict(self) -> dict[str, Any]:
        return {
            "rule": "the log's own torque, predicted by the model at each candidate",
            "candidates_hz": list(self.candidates_hz),
            "joint_errors_pct": [list(e) for e in self.joint_errors_pct],
            "scores": list(self.scores),
            "chosen_hz": self.chosen_hz,
        }


def applies(mf: ModelFile) -> bool:
    """Whether a prediction with `mf` chooses its cutoff on the log (cutoffs chosen by the fit's
    cross-validation, Butterworth states)."""
    config = mf.differentiation
    return mf.cutoff_selection is not None and config is not None and config.method == "butterworth"


def choose_prediction_cutoff(
    model: RobotModel, mf: ModelFile, log_path: str | Path, ingest: IngestConfig, *, chunk_rows: int = 100_000
) -> PredictionCutoff | None:
    """The cutoff for the states of `log_path` (module docstring); None when the log has no torques
    in the model's units, is a states file (predicted on its own q̇, q̈), or is too short for the
    candidates' filters."""
    if not applies(mf):
        return None
    segments = first_segments(model, [Path(log_path)], ingest, chunk_rows)
    if not segments or segments[0].record.is_states:
        return None  # a states file is predicted on its own q̇, q̈
    assert mf.differentiation is not None
    config = _candidate_config(mf.differentiation)
    rate = config.rate_hz or 1e9 / median_period_ns(segments[0].t_ns)
    candidates = candidate_cutoffs(rate / mf.differentiation.decimate)
    try:
        made = candidate_states(model, segments, config, candidates, torque_of_highest_only=True)
    except (DynidError, ValueError):  # a log the lowest candidate cannot filter replays the fit's cutoffs
        return None
    keep, _ = thinned_folds([st.t_ns for st in made[0]])
    if sum(k.size for k in keep) < 100:
        return None
    states = [kept_samples(per, keep) for per in made]
    predicted = [predicted_torque(model, mf, st) for st in states]
    reference = states[-1].effort
    assert reference is not None
    if not _efforts_are_the_models(predicted[-1], reference):
        return None
    return _choice(candidates, _joint_errors(mf, states, predicted, reference))


def _efforts_are_the_models(predicted: np.ndarray, effort: np.ndarray) -> bool:
    """Whether the log's efforts are in the model's torque units: the median over joints of the gain
    that best maps the predicted torque onto them is within `GAIN_RANGE` (currents read as torques
    are not, and their errors would choose nonsense; one badly modelled joint does not decide)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.sum(predicted * effort, axis=0) / np.sum(predicted * predicted, axis=0)
    lo, hi = GAIN_RANGE
    typical = float(np.nanmedian(gain)) if np.any(np.isfinite(gain)) else float("nan")
    return lo < typical < hi


def _candidate_config(config: DifferentiationConfig) -> DifferentiationConfig:
    """The fit's differentiation as the candidates run it: as recorded, every grid sample kept."""
    return dataclasses.replace(config, periods=1, period_s=None, period_start_s=None, decimate=1)


def _joint_errors(
    mf: ModelFile, states: list[Log], predicted: list[np.ndarray], reference: np.ndarray
) -> np.ndarray:
    """(candidates, joints) relative RMS error of each candidate's predicted torque against the
    reference (the measured torque filtered at the highest candidate) on the rows the fit's
    selection keeps at that candidate's velocities."""
    speed = mf.data.row_selection.min_speed if mf.data.row_selection is not None else 0.0
    rows = RowSelection(min_speed=speed)
    out = np.empty((len(states), reference.shape[1]))
    for k, (st, pred) in enumerate(zip(states, predicted, strict=True)):
        assert st.velocity is not None
        mask = rows.keep(st.velocity)
        err = (pred - reference) * mask
        ref = reference * mask
        with np.errstate(divide="ignore", invalid="ignore"):
            out[k] = np.sqrt(np.sum(err**2, axis=0) / np.sum(ref**2, axis=0))
    return out


def _choice(candidates: tuple[float, ...], errors: np.ndarray) -> PredictionCutoff:
    """The smallest candidate (below the highest) whose worst joint's error is within `TOLERANCE` of
    the best such score."""
    finite = np.all(np.isfinite(errors), axis=0)
    scores = errors[:, finite].max(axis=1) if finite.any() else np.ones(errors.shape[0])
    # The highest candidate is the target's own band: it tracks what the target holds of the
    # model's blind spots there (a sensor resonance), so it scores, but is not chosen.
    eligible = scores[:-1] if scores.size > 1 else scores
    chosen = int(np.flatnonzero(eligible <= (1.0 + TOLERANCE) * eligible.min())[0])
    return PredictionCutoff(
        candidates_hz=tuple(float(c) for c in candidates),
        joint_errors_pct=tuple(tuple(float(v) for v in 100 * row) for row in errors),
        scores=tuple(float(s) for s in scores),
        chosen_hz=float(candidates[chosen]),
    )
