"""The `ingest` and `differentiate` stages, file to file.

`ingest_file`: any log (CSV, Parquet, MCAP, rosbag2, ROS 1) → the canonical log (CSV + sidecar,
or Parquet for a ``.parquet`` output); `differentiate_file`: a canonical log → the states (same
forms, with the record of how they were made).
Each returns the log or states it wrote and a summary for people and for ``--json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.files import write_log_file
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import Log, concat_logs
from dynid.pipeline.logs.records import IngestRecord
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from dynid.pipeline.signal.records import DifferentiationRecord, States


def _refuse_overwrite(output: Path, log_path: Path) -> None:
    if output.resolve() == log_path.resolve():
        raise LogFormatError(
            "the output would overwrite the input log", path=output, hint="Write to another file with -o"
        )


@dataclass(frozen=True)
class IngestSummary:
    """What `ingest_file` read and wrote."""

    output: Path
    log: Log

    @property
    def record(self) -> IngestRecord | None:
        """How the log was read (None only for a log no reader produced)."""
        return self.log.record.read

    @property
    def duration_s(self) -> float:
        return float((self.log.t_ns[-1] - self.log.t_ns[0]) * 1e-9) if self.log.n_samples else 0.0

    @property
    def signals(self) -> list[str]:
        log = self.log
        pairs = (("q", log.position), ("qd", log.velocity), ("qdd", log.acceleration), ("tau", log.effort))
        return [name for name, arr in pairs if arr is not None]

    def line(self) -> str:
        log, rec = self.log, self.record
        duration = self.duration_s
        rate = (log.n_samples - 1) / duration if duration > 0 else float("nan")
        masked = rec.details.get("n_masked", 0) if rec is not None else 0
        warnings = len(rec.warnings) if rec is not None else 0
        return (
            f"ingest: {log.n_samples} samples × {len(log.joint_names)} joints ({', '.join(self.signals)}), "
            f"{duration:.6g} s at {rate:.6g} Hz mean, effort = {log.effort_kind.value}, "
            f"{masked} masked, {warnings} warning(s) → {self.output}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": 1,
            "output": str(self.output),
            "n_samples": self.log.n_samples,
            "duration_s": self.duration_s,
            "joint_names": list(self.log.joint_names),
            "signals": self.signals,
            "effort_kind": self.log.effort_kind.value,
            "ingest": self.record.to_dict() if self.record is not None else {},
        }


def ingest_file(model: RobotModel, log_path: Path, output: Path, config: IngestConfig) -> IngestSummary:
    """Read LOG with the robot's joints (by name or mapping) and write the canonical log."""
    _refuse_overwrite(output, log_path)
    log = read_log(
        log_path,
        model.joint_names,
        config,
        revolute=tuple(bool(x) for x in model.revolute_mask),
        limits=position_limits(model),
    )
    write_log_file(output, log)
    return IngestSummary(output, log)


@dataclass(frozen=True)
class DifferentiateSummary:
    """What `differentiate_file` wrote: the states and the record of how they were made."""

    output: Path
    states: States

    @property
    def record(self) -> DifferentiationRecord:
        """How the states were made."""
        assert self.states.differentiation is not None  # differentiate_states always records it
        return self.states.differentiation

    def line(self) -> str:
        d = self.record.to_dict()
        return (
            f"differentiate: {d['n_input_samples']} samples → {d['n_output_samples']} states at "
            f"{d['output_rate_hz']:.6g} Hz (grid {d['rate_hz']:.6g} Hz, {d['rate_source']}; "
            f"{d['resample']} resampling; "
            f"{d['n_long_intervals']} intervals > 1.5 periods bridged, "
            f"longest {d['max_interval_s'] * 1e3:.3g} ms); "
            f"{d['filter']}; q̇ {'logged, filtered' if d['velocity'] == 'logged' else 'from positions'}; "
            f"trimmed {d['trimmed_samples'][0]}+{d['trimmed_samples'][1]} samples "
            f"({d['trim_s']:.3g} s each end); "
            f"decimate {d['decimate']} → {self.output}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {"schema_version": 1, "output": str(self.output), "differentiate": self.record.to_dict()}


def differentiate_file(
    model: RobotModel,
    log_path: Path,
    output: Path,
    config: DifferentiationConfig,
    *,
    windows: IngestConfig | None = None,
) -> DifferentiateSummary:
    """Resample, zero-phase filter and differentiate a canonical log of the robot into states.

    `windows` (an IngestConfig's ``window``/``window_abs``): each window is differentiated on
    its own and the states of all are written one after the other.
    """
    _refuse_overwrite(output, log_path)
    continuous = tuple(bool(j.continuous) for j in model.joints)
    pieces = []
    for segment in (windows or IngestConfig()).per_window():
        raw = read_log(
            log_path,
            model.joint_names,
            segment,
            revolute=tuple(bool(x) for x in model.revolute_mask),
            limits=position_limits(model),
        )
        pieces.append(differentiate(raw, config, continuous=continuous, path=log_path))
    joined = pieces[0] if len(pieces) == 1 else concat_logs(pieces)
    states = States.from_log(joined, path=log_path)
    # CSV + sidecar (`write_states_csv`'s form) or Parquet, on the source log's time axis.
    write_log_file(output, states.to_log(), t0_ns=states.t_origin_ns)
    return DifferentiateSummary(output, states)
