"""Ingest: any robot log (CSV, MCAP, rosbag2 bag) → the canonical `Log`.

`read_log(path, joint_names, config)` reads a whole log; `iter_log_chunks(...)` reads it as a
sequence of time-ordered pieces with flat memory, for hour-long recordings. Both dispatch on the
path:

- a directory → a rosbag2 bag (MCAP or sqlite3 storage, `pipeline/logs/bag_reader.py`);
- `.mcap` (or a file starting with the MCAP magic) and `.db3` → `pipeline/logs/bag_reader.py`;
- anything else → a CSV of any layout, mapped with patterns (`pipeline/logs/csv_reader.py`).

What every reader guarantees: times are int64 nanoseconds, strictly increasing; joints are the
robot's, in the robot's order, matched by name or by the mapping; missing values (empty cells, NaN,
empty ROS arrays) are *masked* — the sample is dropped, never filled with zero — and a run of masked
samples longer than `max_masked_gap_s` is refused with its location, rather than leaving a hole the
differentiator would have to bridge. Values no joint signal can have (|x| > `MAX_ABS_VALUE` in SI
units) are refused naming the column and row, and so are positions far outside the robot's joint
limits when the caller passes them (`limits=position_limits(model)`, see `LimitChecker`): the usual
cause is degrees read as radians. `Log.record` (`LogRecord.read`) records the file, the mapping actually used
and every warning.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.bag_reader import iter_bag
from dynid.pipeline.logs.config import MCAP_MAGIC, IngestConfig
from dynid.pipeline.logs.csv_reader import iter_csv
from dynid.pipeline.logs.log import Log, LogStream, canonical_joint_names, concat_logs
from dynid.pipeline.logs.ros1 import ROS1_MAGIC, Ros1Source
from dynid.pipeline.logs.windows import apply_windows

logger = logging.getLogger("dynid.ingest")

# --------------------------------------------------------------------------- dispatch


ROBOT_SUFFIXES = (".urdf", ".xacro", ".toml")
"""Robot files (`pipeline/model/load.py`): given where a log belongs, the arguments are swapped."""


def log_format(path: str | Path) -> str:
    """ "csv", "mcap", "rosbag2" (bag directory), "db3", "ros1" (.bag) or "parquet", from the path
    and the file's magic."""
    path = Path(path)
    if path.is_dir():
        return "rosbag2"
    if not path.exists():
        raise LogFormatError("no such file or directory", path=path, hint="Check the path")
    name = path.name.lower()
    if path.suffix.lower() in ROBOT_SUFFIXES:
        raise LogFormatError(
            "is a robot file, not a log",
            path=path,
            hint="Swapped arguments? The robot file comes first: dynid COMMAND ROBOT LOG ...",
        )
    if name.endswith((".mcap.zstd", ".mcap.zst", ".db3.zstd")):
        raise LogFormatError(
            "this bag file is compressed as a whole (rosbag2 --compression-mode file)",
            path=path,
            hint="Decompress it first (zstd -d FILE) or pass the bag directory",
        )
    if path.suffix.lower() == ".db3":
        return "db3"
    if path.suffix.lower() == ".mcap":
        return "mcap"
    if path.suffix.lower() == ".bag":
        return "ros1"
    if path.suffix.lower() == ".parquet":
        return "parquet"
    try:
        with open(path, "rb") as fh:
            head = fh.read(max(len(MCAP_MAGIC), len(ROS1_MAGIC)))
    except OSError as exc:
        raise LogFormatError(f"cannot read the file ({exc.strerror})", path=path) from None
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(b"PAR1"):
        return "parquet"
    return "ros1" if head.startswith(ROS1_MAGIC) else "csv"


def _open_stream(
    path: str | Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    chunk_rows: int | None,
    revolute: Sequence[bool] | np.ndarray | None,
    limits: tuple[np.ndarray, np.ndarray] | None,
    require_effort: bool,
    decoder: str,
) -> LogStream:
    """The reader for `path`'s format, with the config's time windows applied."""
    return apply_windows(
        _open_reader(path, joint_names, config, chunk_rows, revolute, limits, require_effort, decoder),
        config.windows,
        path,
    )


def _open_reader(
    path: str | Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    chunk_rows: int | None,
    revolute: Sequence[bool] | np.ndarray | None,
    limits: tuple[np.ndarray, np.ndarray] | None,
    require_effort: bool,
    decoder: str,
) -> LogStream:
    """The reader for `path`'s format (CSV, Parquet, or MCAP / rosbag2 / .db3 / ROS 1 .bag)."""
    fmt = log_format(path)
    if fmt == "parquet":
        from dynid.pipeline.logs.parquet import iter_parquet

        return iter_parquet(
            path, joint_names, chunk_rows=chunk_rows, require_effort=require_effort, windows=config.windows
        )
    if fmt == "csv":
        return iter_csv(
            path,
            joint_names,
            config,
            chunk_rows=chunk_rows,
            revolute=revolute,
            limits=limits,
            require_effort=require_effort,
        )

    return iter_bag(
        path,
        joint_names,
        config,
        chunk_rows=chunk_rows,
        revolute=revolute,
        fmt=fmt,
        decoder=decoder,
        limits=limits,
        require_effort=require_effort,
        source=Ros1Source(path) if fmt == "ros1" else None,
    )


def iter_log_chunks(
    path: str | Path,
    joint_names: Sequence[str],
    config: IngestConfig | None = None,
    *,
    chunk_rows: int = 200_000,
    revolute: Sequence[bool] | np.ndarray | None = None,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    require_effort: bool = False,
) -> LogStream:
    """Read a log as time-ordered pieces of about `chunk_rows` samples, with flat memory.

    CSV files are read with pandas' `chunksize`; MCAP files chunk by chunk, with a reorder window
    of `mcaplog.REORDER_WINDOW_NS` of stamps (messages arriving later than that behind newer ones
    are dropped with a warning; `read_log` sorts everything instead). `.db3` bags go through
    rosbags message by message.

    Parameters
    ----------
    path : CSV file, `.mcap` file, `.db3` file or rosbag2 bag directory
    joint_names : the robot's joint names, in model order
    config : IngestConfig, optional
    chunk_rows : int
        Samples per piece (approximate for MCAP).
    revolute : sequence or array of bool, optional
        Which joints are revolute (for `angle_unit="deg"`); default all.
    limits : (lower, upper) arrays, each shape (n,), optional
        Joint position limits in rad/m (`position_limits(model)`): positions far outside them
        (degrees read as radians, a wrong mapping) are refused, see `LimitChecker`. None: no check.
    require_effort : bool
        Fail, naming the file, when the log has no efforts (identification needs them) instead
        of returning pieces without `effort`.

    Returns
    -------
    LogStream
        Iterate it for `Log` pieces; `stream.record` holds the ingest record once exhausted.
    """
    config = config or IngestConfig()
    stream = _open_stream(
        path, tuple(joint_names), config, chunk_rows, revolute, limits, require_effort, "fast"
    )
    if config.torque_constants is None:
        return stream
    return LogStream((config.to_torque(piece) for piece in stream), stream.document)


def read_log(
    path: str | Path,
    joint_names: Sequence[str],
    config: IngestConfig | None = None,
    *,
    revolute: Sequence[bool] | np.ndarray | None = None,
    decoder: str = "fast",
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    require_effort: bool = False,
) -> Log:
    """Read a whole log (CSV, MCAP, rosbag2 bag) into a canonical `Log`.

    Parameters
    ----------
    path : CSV file, `.mcap` file, `.db3` file or rosbag2 bag directory
    joint_names : the robot's joint names, in model order; the log's joints are matched to them
    config : IngestConfig, optional
        The mapping; the default reads canonical CSVs (`write_log_csv`) and JointState bags.
    revolute : sequence or array of bool, optional
        Which joints are revolute (for `angle_unit="deg"`); default all.
    decoder : {"fast", "generic"}
        JointState decoding path for bags; "generic" uses the schema-driven decoder for every
        message (the reference for tests and the benchmark).
    limits : (lower, upper) arrays, each shape (n,), optional
        Joint position limits (`position_limits(model)`); see `iter_log_chunks`.
    require_effort : bool
        Fail when the log has no efforts; see `iter_log_chunks`.

    Returns
    -------
    Log
        Times int64 ns strictly increasing; `record` says how it was read.

    Raises
    ------
    LogFormatError
        The file cannot be read or mapped (missing column, non-numeric cell, unknown joints,
        truncated/corrupted bag, wrong topic, ...).
    SignalError
        Time going backwards or repeated (CSV), masked holes longer than allowed, absurd values
        (|x| > `MAX_ABS_VALUE`), positions far outside `limits`.
    """
    config = config or IngestConfig()
    stream = _open_stream(path, tuple(joint_names), config, None, revolute, limits, require_effort, decoder)
    pieces = [config.to_torque(piece) for piece in stream]
    if not pieces:
        raise LogFormatError("no usable samples", path=path)
    return concat_logs(pieces, stream.record)


def read_log_csv(
    path: str | Path, joint_names: tuple[str, ...] | None = None, *, refuse_missing: bool = False
) -> Log:
    """Read a canonical CSV (and its sidecar) whole: `read_log` with the canonical mapping.

    The one canonical-CSV reader, so canonical files follow the ingest contract: rows with an
    empty or NaN cell are masked (with a warning; a masked hole longer than the
    `IngestConfig.max_masked_gap_s` default is refused), times must increase.

    Parameters
    ----------
    path : path to the CSV
    joint_names : the robot's joint names; when given, the file must have a `q_<joint>`
        column for each, and only those joints are read, in that order. None: the joints of the
        file's ``q_<joint>`` columns (`canonical_joint_names`).
    refuse_missing : an empty or NaN cell is an error naming its column and row instead of a
        masked row (for a file that must be complete, such as a trajectory to execute).

    Raises
    ------
    LogFormatError, SignalError
        Missing `t` or joint columns, non-numeric cells, time not increasing, nothing left.
    """
    path = Path(path)
    if not path.is_file():
        raise LogFormatError("no such file", path=path, hint="Check the path")
    if joint_names is None:
        joint_names = canonical_joint_names(path)
    names = tuple(joint_names)
    stream = iter_csv(
        path, names, IngestConfig(time_unit="s"), chunk_rows=None, refuse_missing=refuse_missing
    )
    pieces = [p for p in stream if p.n_samples]
    if not pieces:
        raise LogFormatError("no usable samples", path=path)
    return concat_logs(pieces, stream.record)
