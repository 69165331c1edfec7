"""One way from a log to states, for every command that needs them.

`log_states` opens a log of any format (CSV, Parquet, MCAP, rosbag2, a dynid state file),
applies the time windows and the column or field mapping of an `IngestConfig`, and yields one
`StateSegment` per window (the whole log without a window): an iterator of state pieces
(q, q̇, q̈, τ), differentiated on its own, never across a junction, and once exhausted the
`LogEntry` that records how the log was read and its states made.

A `StatesRecipe` says how the states are made. `identify`, `batch`, IV and the drive-gain
identification fit on them (`fit_recipe`); `predict`, `validate`, `payload` and `physical
--validate` replay the fit (`replay_recipe`), where `Derivatives` decides between the log's own
q̇, q̈ and a differentiation exactly like the fit's:

- ``AUTO`` (default): a dynid state file (its sidecar records a differentiation) as it is; any
  other log differentiated as `identify` did (τ filtered the same way), so measured and predicted
  torques see the processing of the fit; the log's own q̇, q̈ when the model was fitted on
  ready-made states;
- ``MODEL``: always differentiate like `identify` did, even when the log has q̇, q̈;
- ``LOG``: the log's own q̇, q̈ (an error when they are missing).

Everything streams: memory does not depend on the log's length.
"""

from __future__ import annotations

import enum
import itertools
import logging
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.sections import LogEntry
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.info import StretchFinder
from dynid.pipeline.logs.ingest import iter_log_chunks
from dynid.pipeline.logs.log import Log, LogStream, log_time_origin_ns
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import (
    DifferentiationConfig,
    DifferentiationStream,
    differentiate_stream,
)
from dynid.pipeline.signal.records import DifferentiationRecord

logger = logging.getLogger("dynid.states")


class Derivatives(enum.Enum):
    """Where the q̇, q̈ of replayed states come from (see the module docstring)."""

    AUTO = "auto"
    MODEL = "model"
    LOG = "log"


@dataclass(frozen=True, kw_only=True)
class StatesRecipe:
    """How `log_states` makes states.

    differentiation : the filter and differentiation; None: the log's own q̇, q̈ only (a model
        fitted on ready-made states)
    derivatives : `Derivatives` (MODEL: always differentiate)
    replay : the states replay a fit (a prediction): periods are not averaged (torques are
        predicted sample by sample on the log as recorded) and a log without the velocities the
        fit used has them differentiated, with a warning
    velocity_auto : q̇ from the log's velocities when its first piece has them (filtered like τ),
        else from the positions (`choose_velocity_source`)
    require_effort : refuse a log without efforts
    find_stretches : look for static and saturated stretches (`LogEntry.stretches`)
    chunk_rows : samples per piece read from the log
    model_path : the model.json replayed, named when it lacks the settings
    """

    differentiation: DifferentiationConfig | None
    derivatives: Derivatives = Derivatives.MODEL
    replay: bool = False
    velocity_auto: bool = False
    require_effort: bool = False
    find_stretches: bool = False
    chunk_rows: int = 100_000
    model_path: str | Path = "model.json"


def fit_recipe(
    differentiation: DifferentiationConfig,
    *,
    chunk_rows: int = 100_000,
    velocity_auto: bool = False,
    find_stretches: bool = False,
) -> StatesRecipe:
    """The states a fit is made on: always differentiated, efforts required."""
    return StatesRecipe(
        differentiation=differentiation,
        chunk_rows=chunk_rows,
        velocity_auto=velocity_auto,
        require_effort=True,
        find_stretches=find_stretches,
    )


def replay_recipe(
    differentiation: DifferentiationConfig | None,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
    chunk_rows: int = 100_000,
) -> StatesRecipe:
    """The states of a prediction with a model whose fit used `differentiation`."""
    return StatesRecipe(
        differentiation=differentiation,
        derivatives=derivatives,
        replay=True,
        chunk_rows=chunk_rows,
        model_path=model_path,
    )


def choose_velocity_source(
    differentiation: DifferentiationConfig, first: Log, *, auto: bool
) -> DifferentiationConfig:
    """Where q̇ comes from: with `auto` (neither an option nor the config chose), the log's own
    velocities when its first piece has them (filtered like τ), else the positions; otherwise
    `differentiation` as given."""
    if not auto:
        return differentiation
    return replace(differentiation, velocity="logged" if first.velocity is not None else "differentiate")


class StateSegment:
    """The states of one log, or of one window of it: iterate for the pieces; `entry` once exhausted.

    Attributes
    ----------
    path : the log
    window : the window's text (None: the whole log)
    config : the differentiation that runs (None: the log's own q̇, q̈)
    derivatives : how q̇, q̈ were obtained, in words ("log", "differentiated like identify",
        "differentiated")
    t_origin_ns : the zero of the log's own time axis (`log.log_time_origin_ns`)
    """

    def __init__(self, model: RobotModel, path: Path, ingest: IngestConfig, recipe: StatesRecipe) -> None:
        self.path = path
        self.window = (ingest.window + ingest.window_abs)[0] if ingest.window or ingest.window_abs else None
        self._raw: LogStream = iter_log_chunks(
            path,
            model.joint_names,
            ingest,
            chunk_rows=recipe.chunk_rows,
            revolute=model.revolute_mask,
            limits=position_limits(model),
            require_effort=recipe.require_effort,
        )
        self._finder = StretchFinder(model.joint_names) if recipe.find_stretches else None
        pieces = iter(self._raw)
        if self._finder is not None:
            pieces = (self._tap(piece) for piece in pieces)
        first = next((p for p in pieces if p.n_samples), None)
        if first is None and recipe.replay:
            raise SignalError("the log has no samples", path=path)
        head = [] if first is None else [first]
        self.t_origin_ns = 0 if first is None else log_time_origin_ns(first.record, int(first.t_ns[0]))
        self.config = self._choose_config(recipe, first)
        self._stream: DifferentiationStream | None = None
        chained = itertools.chain(head, pieces)
        if self.config is None:
            self.derivatives = "log"
            self._pieces: Iterator[Log] = chained
        else:
            self._stream = differentiate_stream(chained, self.config, continuous=model, path=path)
            self.derivatives = "differentiated like identify" if recipe.replay else "differentiated"
            self._pieces = iter(self._stream)

    def _tap(self, piece: Log) -> Log:
        assert self._finder is not None
        self._finder.add(piece)
        return piece

    def _choose_config(self, recipe: StatesRecipe, first: Log | None) -> DifferentiationConfig | None:
        """The differentiation to run on this log, None for its own q̇, q̈."""
        if not recipe.replay:
            assert recipe.differentiation is not None
            if first is None or not recipe.velocity_auto:
                return recipe.differentiation
            return choose_velocity_source(recipe.differentiation, first, auto=True)
        assert first is not None
        if _use_log_derivatives(recipe, first, self.path):
            return None
        return _replayed(recipe, first, self.path)

    def __iter__(self) -> Iterator[Log]:
        return self._pieces

    def filter_smear_s(self, n_joints: int) -> np.ndarray | None:
        """How long each joint's filter smears a step (s, known once a piece came out), None
        when the log's own derivatives are used (no filter) or before the first piece."""
        plan = None if self._stream is None else self._stream.plan
        return None if plan is None else plan.step_smear_s(n_joints)

    @property
    def differentiation(self) -> DifferentiationRecord | None:
        """How the states were made (complete once the pieces are exhausted), None: the log's own."""
        if self._stream is None:
            return None
        record = self._stream.document
        return DifferentiationRecord.from_dict(record, source=str(self.path)) if record else None

    def entry(self, n_samples: int) -> LogEntry:
        """The record of this segment in a stack (once its pieces are exhausted)."""
        record = self._raw.record
        # The first ingest of the data (a vendor file's mapping) when this read a canonical file.
        ingest = record.origin or record.read
        stretches = None
        if self._finder is not None:
            self._finder.finish()
            stretches = self._finder.summary()
        return LogEntry(
            path=str(self.path),
            n_samples=n_samples,
            ingest=ingest,
            differentiation=self.differentiation,
            window=self.window,
            stretches=stretches,
        )


def _use_log_derivatives(recipe: StatesRecipe, first: Log, path: Path) -> bool:
    """Whether a replay uses the log's own q̇, q̈ (`Derivatives`)."""
    has_derivatives = first.velocity is not None and first.acceleration is not None
    if recipe.derivatives is Derivatives.AUTO:
        is_states = first.record.is_states
        use_log = has_derivatives and (is_states or recipe.differentiation is None)
    else:
        use_log = recipe.derivatives is Derivatives.LOG
    if use_log and not has_derivatives:
        raise SignalError(
            "the log has no velocities and accelerations",
            path=path,
            hint="Use --derivatives model to differentiate it like identify did",
        )
    return use_log


def _replayed(recipe: StatesRecipe, first: Log, path: Path) -> DifferentiationConfig:
    """The fit's differentiation as a prediction runs it on `path`."""
    config = recipe.differentiation
    if config is None:
        raise ModelFileError(
            "records no differentiation settings (it was fitted on ready-made states)",
            path=recipe.model_path,
            hint="Give a state file (t, q_*, qd_*, qdd_*, tau_*), e.g. from `dynid differentiate`",
        )
    if config.periods > 1:
        # Torques are predicted sample by sample on the log as recorded, not on an averaged period.
        config = replace(config, periods=1, period_s=None, period_start_s=None)
    if config.velocity == "logged" and first.velocity is None:
        logger.warning(
            "%s has no velocities: q̇ is differentiated from the positions (the fit used logged velocities)",
            path,
        )
        config = replace(config, velocity="differentiate")
    return config


def log_states(
    model: RobotModel, path: str | Path, ingest: IngestConfig, recipe: StatesRecipe
) -> Iterator[StateSegment]:
    """The states of a log, one `StateSegment` per time window of `ingest` (see the module docstring).

    Each segment opens the log when it is reached, so windows are read one after the other.
    """
    for window in ingest.per_window():
        segment = StateSegment(model, Path(path), window, recipe)
        yield segment
        if recipe.velocity_auto and segment.config is not None:
            # The first window decides where q̇ comes from; the others follow it.
            recipe = replace(recipe, differentiation=segment.config, velocity_auto=False)


def state_pieces(
    model: RobotModel, path: str | Path, ingest: IngestConfig, recipe: StatesRecipe
) -> Iterator[Log]:
    """Every state piece of a log, window after window (the records are not needed)."""
    for segment in log_states(model, path, ingest, recipe):
        yield from segment
