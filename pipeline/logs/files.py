"""Canonical log files by extension: ``.parquet`` → Parquet (pyarrow), anything else → CSV.

`open_log_writer` and `write_log_file` are what the stages call to write a canonical log or a
state file; reading goes through `pipeline/logs/ingest.read_log`, which dispatches the same way.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from dynid.pipeline.logs.log import (
    SIGNALS,
    Log,
    LogCsvWriter,
    sidecar_document,
    states_time_origin_ns,
    write_log_csv,
)
from dynid.pipeline.logs.parquet import LogParquetWriter, is_parquet


def open_log_writer(
    path: str | Path, joint_names: tuple[str, ...], signals: tuple[str, ...], *, t0_ns: int | None = None
) -> LogCsvWriter | LogParquetWriter:
    """A streaming writer (`add`, `commit`, `abort`) for the format of `path`'s extension."""
    if is_parquet(path):
        return LogParquetWriter(path, joint_names, signals, t0_ns=t0_ns)
    return LogCsvWriter(path, joint_names, signals, t0_ns=t0_ns)


def write_log_file(
    path: str | Path, log: Log, *, t0_ns: int | None = None, sections: Mapping[str, object] | None = None
) -> None:
    """Write `log` in the canonical form of `path`'s extension (CSV + sidecar, or Parquet), atomically.

    `t0_ns`: the zero of the file's `t`, as in `write_log_csv` (None: a states file's source-log
    origin, else the first sample).
    """
    if not is_parquet(path):
        write_log_csv(path, log, t0_ns=t0_ns, sections=sections)
        return
    meta = sidecar_document(log, sections)
    if t0_ns is None:
        t0_ns = states_time_origin_ns(meta)
    signals = tuple(attr for attr, _ in SIGNALS if getattr(log, attr) is not None)
    with LogParquetWriter(path, log.joint_names, signals, t0_ns=t0_ns) as writer:
        writer.add(log)
        writer.commit(meta)
