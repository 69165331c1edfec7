"""The `simulate` stage, file to file: trajectory CSV → sensor log (CSV or MCAP) + its truth JSON."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.common.atomic import atomic_batch, write_json
from dynid.pipeline.common.parallel import map_threads, worker_count
from dynid.pipeline.errors import LogFormatError, OutputError
from dynid.pipeline.logs.log import AtomicLogWriter, LogCsvWriter
from dynid.pipeline.logs.mcap_writer import JointStateMcapWriter
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.sim.simulate import (
    SimulationConfig,
    SimulationSummary,
    run_truth_document,
    truth_base_parameters,
)
from dynid.pipeline.sim.stream import StreamedRun, TrajectoryFile, stream_runs

LOG_FORMATS: tuple[str, ...] = ("csv", "mcap")
"""Formats of a simulated log: the canonical CSV, or a ROS 2 bag of sensor_msgs/msg/JointState."""


def truth_path(log_path: str | Path) -> Path:
    """LOG.truth.json next to LOG (log.mcap → log.truth.json)."""
    path = Path(log_path)
    return path.with_name(path.stem + ".truth.json")


def log_format(output: str | Path, fmt: str | None) -> str:
    """The format to write: `fmt` when given, else from the output's extension.

    Raises
    ------
    LogFormatError
        Neither says csv or mcap.
    """
    kind = fmt or Path(output).suffix.lower().lstrip(".")
    if kind not in LOG_FORMATS:
        raise LogFormatError(
            "cannot tell the log format from the file name",
            path=output,
            hint="Use a .csv or .mcap name, or --format",
        )
    return kind


@dataclass(frozen=True)
class SimulationFiles:
    """What `simulate_to_files` wrote: the log, its truth file, its format, and the run's summary.

    The run is streamed to the files (`dynid.pipeline.sim.stream`), so its log and states are
    not held: read the log back, or call `simulate` for them in memory.
    """

    log: Path
    truth: Path
    fmt: str
    summary: SimulationSummary


def simulate_to_files(
    model: RobotModel,
    trajectory_path: str | Path,
    output: str | Path,
    config: SimulationConfig,
    *,
    seed: int,
    fmt: str | None = None,
) -> SimulationFiles:
    """Run the trajectory file on the simulated robot and write the log and LOG.truth.json.

    The run is streamed (memory flat in its duration; the files are those of `simulate`'s
    result, byte for byte). The truth is written first: Make takes the log for the target, so
    the log comes last and a failed run never leaves a log without its truth.
    """
    kind = log_format(output, fmt)
    output = Path(output)
    spill = _spill_dir(output)
    trajectory = TrajectoryFile(trajectory_path, model.joint_names, spill_dir=spill)
    try:
        (run,) = stream_runs(model, trajectory, config, rngs=[np.random.default_rng(seed)], spill_dir=spill)
    finally:
        trajectory.close()
    document = run_truth_document(run.truth, run.summary)
    document["simulation"]["seed"] = seed
    write_json(truth_path(output), document)
    _write_log(output, run, kind)
    return SimulationFiles(output, truth_path(output), kind, run.summary)


def _spill_dir(output: Path) -> Path | None:
    """The output's folder for the spill files when it exists (the same disk), else the system's."""
    return output.parent if output.parent.is_dir() else None


def _write_log(path: Path, run: StreamedRun, kind: str) -> None:
    """Stream a run's log into `path` (CSV and its sidecar, or MCAP), atomically."""
    writer: AtomicLogWriter
    if kind == "csv":
        writer = LogCsvWriter(path, run.joint_names, run.signals)
    else:
        writer = JointStateMcapWriter(
            path, run.joint_names, run.signals, effort_kind=run.effort_kind.value, source=run.source
        )
    with writer:
        for piece in run.pieces():
            writer.add(piece)
        # `write_log_csv`'s sidecar: the log's records, its effort kind and its source.
        writer.commit(
            {**run.record.to_document(), "effort_kind": run.effort_kind.value, "source": run.source}
        )


def run_path(log_path: str | Path, k: int, runs: int) -> Path:
    """LOG_000.mcap … for run k of `runs` (at least three digits)."""
    path = Path(log_path)
    width = max(3, len(str(runs - 1)))
    return path.with_name(f"{path.stem}_{k:0{width}d}{path.suffix}")


def simulate_runs_to_files(
    model: RobotModel,
    trajectory_path: str | Path,
    output: str | Path,
    config: SimulationConfig,
    *,
    seed: int,
    runs: int = 1,
    fmt: str | None = None,
    workers: int | None = None,
) -> list[SimulationFiles]:
    """`simulate_to_files` for `runs` Monte-Carlo runs: LOG_000.mcap … and a truth file each.

    One run is exactly `simulate_to_files` (output name and seed stream unchanged); K runs draw
    K independent streams spawned from `seed` (own truth perturbation, noise and drops) and are
    simulated together, streamed (`dynid.pipeline.sim.stream.stream_runs`: memory flat in the
    duration). The per-run work after the closed loop (truth documents, noise, encoding and
    writing the files) runs on `workers` threads (default: the available cores, at most `runs`);
    the files do not depend on their number.

    All or nothing (`dynid.pipeline.common.atomic.atomic_batch`): the files are renamed into
    place only when every run was simulated and every file written, the truth files (and CSV
    sidecars) before the logs. A failure leaves no new file behind and the previous ones as they were.

    Raises
    ------
    OutputError
        A file cannot be written (the folder is not writable, the disk is full, …).
    """
    if runs == 1:
        return [simulate_to_files(model, trajectory_path, output, config, seed=seed, fmt=fmt)]
    kind = log_format(output, fmt)
    workers = worker_count(runs) if workers is None else workers
    rngs = np.random.default_rng(seed).spawn(runs)
    logs = [run_path(output, k, runs) for k in range(runs)]
    spill = _spill_dir(logs[0])
    trajectory = TrajectoryFile(trajectory_path, model.joint_names, spill_dir=spill)
    try:
        streamed = stream_runs(model, trajectory, config, rngs=rngs, spill_dir=spill)
    finally:
        trajectory.close()
    # Every truth of the batch has the robot file's kinematics: one set of base parameters.
    base = truth_base_parameters(streamed[0].truth, config.coulomb_eps)

    def write(k: int, staging: Path) -> None:
        run, log = streamed[k], logs[k]
        document = run_truth_document(run.truth, run.summary, base=base)
        document["simulation"]["seed"] = seed
        document["simulation"]["run"] = k
        with _output_error(truth_path(log)):
            write_json(staging / truth_path(log).name, document)
        with _output_error(log):
            _write_log(staging / log.name, run, kind)

    # Every file goes to one temporary folder next to the outputs and is renamed into place only
    # when all are written, the logs last (Make takes the logs for the targets).
    try:
        with _output_error(logs[0]), atomic_batch(logs[0].parent, last=[log.name for log in logs]) as staging:
            map_threads(lambda k: write(k, staging), range(runs), workers=workers)
    finally:
        for run in streamed:
            run.close()
    return [
        SimulationFiles(log, truth_path(log), kind, r.summary) for log, r in zip(logs, streamed, strict=True)
    ]


@contextlib.contextmanager
def _output_error(target: Path) -> Iterator[None]:
    """Report a file system refusal while writing `target` as an OutputError naming it."""
    try:
        yield
    except OSError as exc:
        folder = target.parent
        reason = f"its folder {folder} is not a folder" if folder.exists() and not folder.is_dir() else None
        raise OutputError(
            f"cannot write this file ({reason or exc.strerror or exc})",
            path=target,
            hint="Check that the output folder is a writable directory with free space",
        ) from None
