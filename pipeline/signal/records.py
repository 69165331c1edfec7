"""`DifferentiationRecord`: how a state set was made from a log; `States`: the state set.

Written by `DifferentiationStream` (the resolved `FilterPlan` first, the counts once the log is
exhausted) into states sidecars (``differentiate``) and model.json (``differentiation.resolved``);
`predict` replays its `config` on new logs. `from_dict`/`to_dict` convert to and from those
documents exactly (keys written only for the filter they apply to stay absent otherwise).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.errors import DynidError, SignalError
from dynid.pipeline.logs.log import EffortKind, Log, write_log_csv
from dynid.pipeline.logs.records import IngestRecord, LogRecord
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import (
    STEP_SMEAR_ERROR,
    DifferentiationConfig,
    differentiate,
    step_smear_samples,
)
from dynid.pipeline.signal.iir import butterworth_sos

_REQUIRED = ("rate_hz", "method", "cutoff_hz", "config")


@dataclass(frozen=True, eq=False)
class DifferentiationRecord(ArrayValue):
    """The settings a differentiation resolved and what it did (times in s, rates in Hz).

    Attributes
    ----------
    config : the `DifferentiationConfig` as given (what `predict` replays)
    rate_hz, output_rate_hz : grid rate, and the rate after decimation
    rate_source : how the rate was chosen ("given", "median sampling interval", ...)
    method, filter, derivatives : the filter and how q̇, q̈ were obtained, in words for reports
    cutoff_hz : the cutoff actually used (the default resolved)
    order : Butterworth order, or the Savitzky–Golay degree
    savgol_window, savgol_polyorder : Savitzky–Golay window and degree (None for Butterworth)
    resample : "cubic" or "linear"
    velocity : "differentiate" or "logged", the q̇ source used
    decimate : K, every K-th sample kept
    trim_samples, trim_s : samples (and seconds) trimmed at each end
    trimmed_samples : (first, last) samples actually trimmed (None until the log is exhausted)
    max_gap_s : longest interval bridged by interpolation
    unwrapped_joints : continuous joints unwrapped before filtering
    t0_ns : the grid origin (the log's first sample, int ns)
    t_origin_ns : the zero of the source log's own time axis (states keep it as theirs)
    n_input_samples, n_grid_samples, n_output_samples, max_interval_s, n_long_intervals :
        counts (None until the log is exhausted)
    joint_cutoffs_hz : per-joint Butterworth cutoffs (None: one cutoff for all joints)
    cutoff_source : "spectrum of q per joint", "given per joint", "given" or "default"
    cutoff_choice : the spectrum and rule behind automatic cutoffs (`signal.cutoff.CutoffChoice.to_dict`)
    periods : the period averaging (`signal.periods.PeriodAverage.record`), None: none
    """

    config: DifferentiationConfig
    rate_hz: float
    method: str
    cutoff_hz: float
    order: int
    resample: str
    velocity: str
    decimate: int
    output_rate_hz: float
    trim_samples: int
    trim_s: float
    max_gap_s: float
    filter: str = ""
    derivatives: str = ""
    savgol_window: int | None = None
    savgol_polyorder: int | None = None
    rate_source: str = ""
    unwrapped_joints: tuple[str, ...] = ()
    t0_ns: int | None = None
    t_origin_ns: int | None = None
    trimmed_samples: tuple[int, int] | None = None
    n_input_samples: int | None = None
    n_grid_samples: int | None = None
    n_output_samples: int | None = None
    max_interval_s: float | None = None
    n_long_intervals: int | None = None
    joint_cutoffs_hz: tuple[float, ...] | None = None
    cutoff_source: str = ""
    cutoff_choice: dict[str, Any] | None = None
    periods: dict[str, Any] | None = None

    @classmethod
    def from_dict(cls, data: Mapping[str, object], *, source: str | None = None) -> DifferentiationRecord:
        """From a sidecar's ``differentiate`` or model.json's ``differentiation.resolved``.

        Raises DynidError (naming `source`) when a required key is missing or the config is invalid.
        """
        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise DynidError(f"differentiation record lacks {', '.join(missing)}", path=source)
        names = {f.name for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {k: v for k, v in data.items() if k in names}
        values["config"] = DifferentiationConfig.from_dict(
            dict(cast("Mapping[str, object]", data["config"])), source=source
        )
        values["unwrapped_joints"] = tuple(values.get("unwrapped_joints", ()))
        if values.get("joint_cutoffs_hz") is not None:
            values["joint_cutoffs_hz"] = tuple(float(v) for v in values["joint_cutoffs_hz"])
        if values.get("trimmed_samples") is not None:
            values["trimmed_samples"] = tuple(int(v) for v in values["trimmed_samples"])
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (optional keys absent when None)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "config":
                value = value.to_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


@dataclass(frozen=True, eq=False)
class States(ArrayValue):
    """Uniformly sampled states ready for the regressor, and how they were made.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (N,)
        Sample times (ns, on the clock of the log they came from), on a uniform grid.
    joint_names : tuple of str, length n
    position, velocity, acceleration : ndarray, shape (N, n)
        q (rad or m), q̇, q̈ (filtered / differentiated).
    effort : ndarray, shape (N, n), or None
        τ (N·m or N), filtered like q̈ (parallel filtering).
    effort_kind : EffortKind
    differentiation : DifferentiationRecord or None
        How they were made; None for states given ready-made (e.g. a simulator's).
    ingest : IngestRecord or None
        How the log they came from was read.
    source : str
        Where the log came from (file, topic).
    record : LogRecord
        The source log's records (how it was read, its sidecar's other sections), kept so the
        states file records everything its log did; its ``differentiate`` section is
        `differentiation`.
    """

    t_ns: np.ndarray
    joint_names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray | None
    effort_kind: EffortKind
    differentiation: DifferentiationRecord | None = None
    ingest: IngestRecord | None = None
    source: str = ""
    record: LogRecord = field(default_factory=LogRecord)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t_ns.shape[0])

    @property
    def t_origin_ns(self) -> int:
        """The zero of the time axis of the log the states came from (`log.log_time_origin_ns`)."""
        if self.differentiation is not None and self.differentiation.t_origin_ns is not None:
            return self.differentiation.t_origin_ns
        if self.ingest is not None and self.ingest.t_origin_ns is not None:
            return self.ingest.t_origin_ns
        return int(self.t_ns[0]) if self.n_samples else 0

    @property
    def t(self) -> np.ndarray:
        """Sample times in seconds on the source log's own time axis, float64 (N,)."""
        return (self.t_ns - self.t_origin_ns).astype(np.float64) * 1e-9

    @classmethod
    def from_log(cls, log: Log, *, path: str | Path | None = None) -> States:
        """The states a `Log` carries (a differentiation's output or a state file read back).

        Raises SignalError naming `path` when the log has no q̇ or q̈.
        """
        if log.velocity is None or log.acceleration is None:
            raise SignalError(
                "the log has no velocities and accelerations: not a state set",
                path=path,
                hint="Differentiate it first (dynid differentiate)",
            )
        record = log.record.sections.get("differentiate")
        return cls(
            t_ns=log.t_ns,
            joint_names=tuple(log.joint_names),
            position=log.position,
            velocity=log.velocity,
            acceleration=log.acceleration,
            effort=log.effort,
            effort_kind=log.effort_kind,
            differentiation=(
                DifferentiationRecord.from_dict(record, source=None if path is None else str(path))
                if isinstance(record, Mapping)
                else None
            ),
            ingest=log.record.read,
            source=log.source,
            record=log.record.without("differentiate"),
        )

    def to_log(self) -> Log:
        """The canonical `Log` form (for the writers and the regressor): the differentiation
        record becomes its record's ``differentiate`` section, as a state file's sidecar has it."""
        record = self.record
        if self.differentiation is not None:
            record = record.with_sections(differentiate=self.differentiation.to_dict())
        return Log(
            t_ns=self.t_ns,
            joint_names=self.joint_names,
            position=self.position,
            velocity=self.velocity,
            acceleration=self.acceleration,
            effort=self.effort,
            effort_kind=self.effort_kind,
            source=self.source,
            record=record,
        )


def differentiate_states(
    log: Log,
    config: DifferentiationConfig | None = None,
    *,
    continuous: Sequence[bool] | RobotModel | None = None,
    path: str | Path | None = None,
) -> States:
    """`differentiate` a whole log, as a typed `States` record (see `differentiate`)."""
    return States.from_log(differentiate(log, config, continuous=continuous, path=path), path=path)


def write_states_csv(path: str | Path, states: States) -> None:
    """Write states as a canonical CSV plus sidecar, on the time axis of the log they came from."""
    write_log_csv(path, states.to_log(), t0_ns=states.t_origin_ns)


def record_step_smear_s(record: DifferentiationRecord, n_joints: int) -> np.ndarray:
    """`FilterPlan.step_smear_s` of the filters a differentiation record describes (a states file's)."""
    if record.method != "butterworth":
        return np.full(n_joints, 0.5 * (record.savgol_window or 0) / record.rate_hz)
    cutoffs = record.joint_cutoffs_hz or (record.cutoff_hz,) * n_joints
    span = max(record.trim_samples, 8)
    return np.array(
        [
            step_smear_samples(butterworth_sos(record.order, fc, record.rate_hz), span, STEP_SMEAR_ERROR)
            / record.rate_hz
            for fc in cutoffs
        ]
    )
