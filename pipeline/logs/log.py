"""The canonical log: one in-memory type and one file form shared by every stage.

File form (CSV, comma-separated, one header line)::

    t, q_<joint>..., [qd_<joint>...], [qdd_<joint>...], [tau_<joint>...]

`t` is in seconds (float, 17 significant digits: exact round trip); joint columns use the robot's
joint names. A sidecar JSON `<file>.json` (e.g. `states.csv.json`) records how the file
was made (source, effort kind, filter settings), so later stages and reports can say so.

In memory, times stay int64 nanoseconds (`Log.t_ns`) until differentiation; a float
copy in seconds is `Log.t`.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import atomic_path, write_json
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.effort import EffortKind as EffortKind  # a field of Log: importable with it
from dynid.pipeline.logs.effort import resolve_effort_kind as resolve_effort_kind
from dynid.pipeline.logs.fastcsv import format_rows
from dynid.pipeline.logs.records import LogRecord

SIGNALS: tuple[tuple[str, str], ...] = (
    ("position", "q"),
    ("velocity", "qd"),
    ("acceleration", "qdd"),
    ("effort", "tau"),
)
"""(Log attribute, CSV column prefix) of each per-joint signal, in file column order."""


@dataclass(frozen=True, eq=False)
class Log(ArrayValue):
    """A recording or a state set.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (N,)
        Sample times in nanoseconds, strictly increasing once ingested.
    joint_names : tuple of str, length n
    position : ndarray, shape (N, n)
    velocity, acceleration, effort : ndarray, shape (N, n), or None when absent
    effort_kind : EffortKind
    source : str
        Where the samples came from (file, topic), for messages and reports.
    record : LogRecord
        How the samples were read, and the other records of the file they came from.
    """

    t_ns: np.ndarray
    joint_names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    effort: np.ndarray | None = None
    effort_kind: EffortKind = EffortKind.TORQUE
    source: str = ""
    record: LogRecord = field(default_factory=LogRecord)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t_ns.shape[0])

    @property
    def t(self) -> np.ndarray:
        """Sample times in seconds from the first sample, float64 (N,)."""
        return (self.t_ns - self.t_ns[0]).astype(np.float64) * 1e-9 if self.n_samples else np.zeros(0)

    def replace(self, **changes: Any) -> Log:
        """A copy with some fields changed."""
        return replace(self, **changes)


def sidecar_path(path: str | Path) -> Path:
    """The metadata JSON that goes with a canonical CSV."""
    return Path(str(path) + ".json")


class AtomicLogWriter:
    """What every streamed log writer shares: the signals it has columns for, the origin of
    its `t`, and the atomic lifecycle: pieces go to a temporary file, `commit(meta)` puts it in
    place, `abort` (or an exception inside a ``with`` block) leaves nothing behind.

    Subclasses open their file in `_open(tmp)`, write a piece's arrays in `_write`, store the
    metadata and close in `_finish(meta)` and close without it in `_close`.
    """

    def __init__(
        self,
        path: str | Path,
        joint_names: tuple[str, ...],
        signals: tuple[str, ...],
        *,
        t0_ns: int | None = None,
    ) -> None:
        self.path = Path(path)
        self.joint_names = tuple(joint_names)
        self.signals = tuple(attr for attr, _ in SIGNALS if attr in signals)
        prefix = dict(SIGNALS)
        self.columns = [f"{prefix[attr]}_{j}" for attr in self.signals for j in self.joint_names]
        self.t0_ns: int | None = None if t0_ns is None else int(t0_ns)
        self._done = False
        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        try:
            self._open(tmp)
        except BaseException as exc:  # e.g. pyarrow missing: no temporary file left behind
            self._done = True
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def add(self, piece: Log, *, t0_ns: int | None = None) -> None:
        """Append a time-ordered piece (times after the previous piece's).

        `t0_ns` sets the time origin when none is set yet (None: this piece's first sample).
        """
        if piece.n_samples == 0:
            return
        if self.t0_ns is None:
            self.t0_ns = int(piece.t_ns[0]) if t0_ns is None else int(t0_ns)
        values = []
        for attr in self.signals:
            arr = getattr(piece, attr)
            if arr is None:
                raise ValueError(f"piece has no {attr}, which {self.path} has columns for")
            values.append(np.asarray(arr, dtype=np.float64))
        self._write(piece, (piece.t_ns - self.t0_ns).astype(np.float64) * 1e-9, values)

    def commit(self, meta: Mapping[str, object]) -> None:
        """Store `meta` (with `joint_names` and `t0_ns` added), then put the file in place."""
        full = dict(meta)
        full.update({"joint_names": list(self.joint_names), "t0_ns": self.t0_ns or 0})
        try:
            self._finish(full)
        except BaseException as exc:
            self._done = True
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._done = True
        self._ctx.__exit__(None, None, None)

    def abort(self) -> None:
        """Discard everything written so far."""
        if self._done:
            return
        self._done = True
        try:
            self._close()
        finally:
            self._ctx.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __enter__(self) -> AtomicLogWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None or not self._done:
            self.abort()

    def _open(self, tmp: Path) -> None:
        raise NotImplementedError

    def _write(self, piece: Log, t: np.ndarray, values: list[np.ndarray]) -> None:
        raise NotImplementedError

    def _finish(self, meta: dict[str, object]) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError


class LogCsvWriter(AtomicLogWriter):
    """Stream the pieces of one log into a canonical CSV and its sidecar, atomically.

    Memory stays that of one piece, whatever the log's length. Values are written as C's
    ``%+.16e`` (17 significant digits, `pipeline/logs/fastcsv.py`, vectorized), which round-trips
    float64 exactly and is deterministic. On `commit`
    the sidecar is written first and the CSV renamed into place last, so a CSV never exists
    without the record of how it was made; on `abort` (or an exception inside a ``with``
    block) nothing is left behind.

    Parameters
    ----------
    path : the CSV to write
    joint_names : joint order of the columns
    signals : which per-joint signals the file has, among "position", "velocity",
        "acceleration", "effort" (every piece must carry them)
    t0_ns : the zero of the file's time axis (int ns on the clock of `Log.t_ns`), written to the
        sidecar as ``t0_ns``; None: the first sample's time. States pass the origin of the log
        they came from, so a log and its states line up by `t` when read as plain CSV.
    """

    def _open(self, tmp: Path) -> None:
        self._fh = open(tmp, "wb")  # noqa: SIM115 - closed in commit/abort
        self._fh.write((",".join(["t", *self.columns]) + "\n").encode("utf-8"))

    def _write(self, piece: Log, t: np.ndarray, values: list[np.ndarray]) -> None:
        self._fh.write(format_rows(np.hstack([t[:, None], *values])))

    def _finish(self, meta: dict[str, object]) -> None:
        self._fh.close()
        write_json(sidecar_path(self.path), meta)

    def _close(self) -> None:
        self._fh.close()


def sidecar_document(log: Log, sections: Mapping[str, object] | None = None) -> dict[str, Any]:
    """The sidecar of a canonical file written from `log`: its records, any extra `sections`
    (e.g. a state set's ``differentiate``), its effort kind and source."""
    meta = log.record.to_document()
    meta.update(sections or {})
    meta.update({"effort_kind": log.effort_kind.value, "source": log.source})
    return meta


def write_log_csv(
    path: str | Path, log: Log, *, t0_ns: int | None = None, sections: Mapping[str, object] | None = None
) -> None:
    """Write `log` in the canonical CSV form plus its sidecar JSON, both atomically.

    Values are written with 17 significant digits, so reading the file back gives
    bit-identical arrays and two runs give byte-identical files. `t0_ns` is the zero of the
    file's `t` (see `LogCsvWriter`); None: the origin of the log the states came from
    (`states_time_origin_ns`) for states, else the first sample. `sections` are added to the
    sidecar (`sidecar_document`).
    """
    signals = tuple(attr for attr, _ in SIGNALS if getattr(log, attr) is not None)
    meta = sidecar_document(log, sections)
    if t0_ns is None:
        t0_ns = states_time_origin_ns(meta)
    with LogCsvWriter(path, log.joint_names, signals, t0_ns=t0_ns) as writer:
        writer.add(log)
        writer.commit(meta)


def log_time_origin_ns(record: LogRecord, first_t_ns: int) -> int:
    """The zero (int ns, on the clock of `Log.t_ns`) of a log's own time axis.

    The readers record it as ``t_origin_ns`` (`LogRecord.read`): a dynid canonical CSV's
    sidecar ``t0_ns`` (times are the file's own ``t``); 0 for any other CSV (times are its time
    column, in seconds); an MCAP/rosbag2 log's first message (the ``t`` that `dynid ingest`
    writes). An in-memory log without a record: its first sample, `first_t_ns`.
    """
    origin = record.t_origin_ns
    return origin if isinstance(origin, int) and not isinstance(origin, bool) else int(first_t_ns)


def states_time_origin_ns(document: Mapping[str, object]) -> int | None:
    """The time origin of the log a state set came from (its sidecar document's ``differentiate``
    record), or None."""
    record = document.get("differentiate")
    origin = record.get("t_origin_ns") if isinstance(record, Mapping) else None
    return origin if isinstance(origin, int) and not isinstance(origin, bool) else None


def read_sidecar(path: str | Path) -> dict[str, Any]:
    """The sidecar JSON of a canonical CSV (`sidecar_path`), {} when there is none.

    The one reader of sidecars. Raises LogFormatError (naming the sidecar) when it is not
    valid JSON or not a JSON object.
    """
    side = sidecar_path(path)
    if not side.is_file():
        return {}
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise LogFormatError("sidecar JSON is not valid JSON", path=side, hint="Delete or fix it") from None
    if not isinstance(meta, dict):
        raise LogFormatError("sidecar JSON is not an object", path=side, hint="Delete or fix it")
    return meta


def canonical_joint_names(path: str | Path) -> tuple[str, ...]:
    """Joint names of a canonical CSV, from the ``q_<joint>`` columns of its header line."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8-sig") as fh:
            header = fh.readline()
    except (OSError, UnicodeDecodeError):
        raise LogFormatError("cannot read the header line", path=path) from None
    names = tuple(c.strip()[2:] for c in header.strip().split(",") if c.strip().startswith("q_"))
    if not names:
        raise LogFormatError(
            "no q_<joint> columns: not a canonical log",
            path=path,
            hint="Run dynid ingest on it first, or pass -r ROBOT",
        )
    return names


def concat_logs(pieces: Sequence[Log], record: LogRecord | None = None) -> Log:
    """Join time-ordered pieces of one log (`record`: the whole log's, default the first piece's)."""
    if not pieces:
        raise ValueError("no pieces")
    first = pieces[0]

    def cat(attr: str) -> np.ndarray | None:
        arrs = [getattr(p, attr) for p in pieces]
        if any(a is None for a in arrs):
            return None
        return np.concatenate(arrs, axis=0) if len(arrs) > 1 else arrs[0]

    t_ns = cat("t_ns")
    position = cat("position")
    assert t_ns is not None
    assert position is not None
    return Log(
        t_ns=t_ns,
        joint_names=first.joint_names,
        position=position,
        velocity=cat("velocity"),
        acceleration=cat("acceleration"),
        effort=cat("effort"),
        effort_kind=first.effort_kind,
        source=first.source,
        record=first.record if record is None else record,
    )


class LogStream:
    """An iterable of time-ordered `Log` pieces from a reader, and its records.

    `document` is the reader's record as it fills it (the mapping first, the counts and
    warnings once the log is exhausted), in its sidecar form; the readers and the stream
    filters of `logs/` (windows, torque constants) write into it. Every piece yielded carries the
    typed `LogRecord` of the moment, and `record` is complete once the stream is exhausted.
    """

    def __init__(self, pieces: Iterator[Log], document: dict[str, object]) -> None:
        self._pieces = pieces
        self.document = document

    @property
    def record(self) -> LogRecord:
        """The log's records (complete once the stream is exhausted)."""
        return LogRecord.from_document(self.document)

    def __iter__(self) -> Iterator[Log]:
        for piece in self._pieces:
            yield replace(piece, record=self.record)
