"""The canonical log as Parquet (pyarrow), chosen by the ``.parquet`` extension.

Columns: ``t_ns`` (int64, the log's own clock in ns: exact), ``t`` (float64 seconds from the
first sample, as in the CSV form), then ``q_<joint>``, ``qd_<joint>``, ``qdd_<joint>``,
``tau_<joint>`` for the signals present (float64, bit-exact). What the CSV form keeps in its
sidecar JSON (source, effort kind, how the file was made) is stored in the file itself, as the
schema metadata key ``dynid`` (JSON), so one file travels alone.

Parquet is columnar and compressed (zstd here): an hour of 1 kHz 7-joint states is read several
times faster than the CSV, and a reader takes only the columns it needs. pyarrow is an optional
dependency (``pip install 'dynid[parquet]'``); without it a ``.parquet`` path is refused with that
hint, and everything else works. Row groups hold at most `_ROW_GROUP_ROWS` rows, and a time
window's read skips those whose ``t_ns`` statistics end before it.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import to_jsonable
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.log import SIGNALS, AtomicLogWriter, EffortKind, Log, LogStream
from dynid.pipeline.logs.windows import WindowSpec, _seek_target_ns

META_KEY = b"dynid"
INSTALL_HINT = "Install pyarrow (pip install 'dynid[parquet]'), or use a .csv path"
_RESERVED = ("joint_names", "effort_kind", "source", "t0_ns")
_SEEK_BATCH_ROWS = 20_000
"""Rows per batch of a windowed `read_log` (its last batch may run this far past the window)."""
_ROW_GROUP_ROWS = 65_536
"""Rows per row group written at most: a window's read skips the groups before it."""


def is_parquet(path: str | Path) -> bool:
    return str(path).lower().endswith(".parquet")


def _pyarrow(path: str | Path) -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise LogFormatError(
            "Parquet files need the pyarrow package, which is not installed", path=path, hint=INSTALL_HINT
        ) from None
    return pa, pq


class LogParquetWriter(AtomicLogWriter):
    """Stream the pieces of one log into a canonical Parquet file, atomically.

    The interface of `pipeline.logs.log.LogCsvWriter`: `add` pieces, then `commit(meta)`, or
    `abort`; row groups of one piece each, split at `_ROW_GROUP_ROWS` rows (a window's read
    skips the groups before it); memory that of one piece; the metadata goes into the file's
    key-value metadata.
    """

    def _open(self, tmp: Path) -> None:
        self.pa, self.pq = _pyarrow(self.path)
        pa = self.pa
        self.schema = pa.schema(
            [("t_ns", pa.int64()), ("t", pa.float64())] + [(c, pa.float64()) for c in self.columns]
        )
        self._writer = self.pq.ParquetWriter(str(tmp), self.schema, compression="zstd")

    def _write(self, piece: Log, t: np.ndarray, values: list[np.ndarray]) -> None:
        arrays = [self.pa.array(np.asarray(piece.t_ns, dtype=np.int64)), self.pa.array(t)]
        for arr in values:
            arrays.extend(self.pa.array(np.ascontiguousarray(arr[:, k])) for k in range(arr.shape[1]))
        table = self.pa.Table.from_arrays(arrays, schema=self.schema)
        self._writer.write_table(table, row_group_size=_ROW_GROUP_ROWS)

    def _finish(self, meta: dict[str, object]) -> None:
        self._writer.add_key_value_metadata(
            {META_KEY.decode(): json.dumps(to_jsonable(meta), sort_keys=True, allow_nan=False)}
        )
        self._writer.close()

    def _close(self) -> None:
        self._writer.close()


def parquet_columns(path: str | Path) -> list[str]:
    """The column names of a Parquet file."""
    _, pq = _pyarrow(path)
    read_parquet_meta(path)  # a clear error for a file that is not Parquet
    return list(pq.read_schema(str(path)).names)


def read_parquet_meta(path: str | Path) -> dict[str, Any]:
    """The ``dynid`` metadata of a canonical Parquet file ({} when absent)."""
    _, pq = _pyarrow(path)
    try:
        schema = pq.read_schema(str(path))
    except Exception as exc:  # pyarrow raises ArrowInvalid, OSError, ...
        raise LogFormatError(
            f"not a readable Parquet file ({type(exc).__name__}"
            f"{': ' + str(exc).splitlines()[0] if str(exc) else ''})",
            path=path,
        ) from None
    raw = (schema.metadata or {}).get(META_KEY)
    if raw is None:
        return {}
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise LogFormatError("the file's dynid metadata is not valid JSON", path=path) from None
    return meta if isinstance(meta, dict) else {}


def _signal_columns(
    path: Path, names: set[str], joint_names: tuple[str, ...], require_effort: bool
) -> tuple[dict[str, list[str]], dict[str, bool]]:
    """The columns of each signal for the robot's joints, and which signals the file has all of."""
    prefix = dict(SIGNALS)
    wanted = {a: [f"{prefix[a]}_{j}" for j in joint_names] for a, _ in SIGNALS}
    if "t_ns" not in names:
        raise LogFormatError(
            "missing the t_ns column",
            path=path,
            hint="A canonical Parquet log has t_ns, t, q_<joint>, ...: write it with dynid (-o FILE.parquet)",
        )
    missing = [c for c in wanted["position"] if c not in names]
    if missing:
        raise LogFormatError(
            f"missing column(s) {', '.join(missing[:6])} for the robot's joints",
            path=path,
            hint=f"The file has: {', '.join(sorted(names)[:12])}; use the robot file it was written for",
        )
    present = {a: all(c in names for c in cols) for a, cols in wanted.items()}
    if require_effort and not present["effort"]:
        raise LogFormatError(
            "the log has no effort columns (tau_<joint>), which identification needs", path=path
        )
    return wanted, present


def _parquet_ingest_record(path: Path, meta_file: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ingest record of a Parquet read and the log's meta that holds it.

    The record is filled in further as the rows are read (`_ParquetBatches`): the time origin
    when the file records none, and the counts.
    """
    t0 = meta_file.get("t0_ns")
    record: dict[str, Any] = {
        "format": "parquet",
        "path": str(path),
        "warnings": [],
        # The file's own time axis: `t` is relative to its t0_ns (as a canonical CSV's).
        "t_origin_ns": t0 if isinstance(t0, int) and not isinstance(t0, bool) else None,
    }
    meta: dict[str, Any] = {k: v for k, v in meta_file.items() if k not in _RESERVED}
    if "ingest" in meta:
        meta["read"] = record
    else:
        meta["ingest"] = record
    return record, meta


@dataclass(frozen=True)
class _ParquetPlan:
    """What to read from a canonical Parquet log: the columns of each signal present, and what the
    pieces carry."""

    path: Path
    joint_names: tuple[str, ...]
    wanted: dict[str, list[str]]
    present: dict[str, bool]
    kind: EffortKind
    source: str
    meta: dict[str, Any]

    @property
    def columns(self) -> list[str]:
        return ["t_ns"] + [c for a, cols in self.wanted.items() if self.present[a] for c in cols]


class _ParquetBatches:
    """Record batches, in file order → checked `Log` pieces; the count and time origin into the record."""

    def __init__(self, plan: _ParquetPlan, record: dict[str, Any]) -> None:
        self.plan = plan
        self.record = record
        self.last: int | None = None
        self.first: int | None = None
        self.row0 = 0
        self.n = 0
        self.skipped = 0

    def skip(self, rows: int) -> None:
        """`rows` rows of the file are not read (a row group before the windows)."""
        self.row0 += rows
        self.skipped += rows

    def piece(self, batch: Any) -> Log | None:
        """One batch's piece (None for an empty batch)."""
        plan = self.plan
        t_ns = batch.column("t_ns").to_numpy(zero_copy_only=False).astype(np.int64)
        m = t_ns.shape[0]
        if m == 0:
            return None
        full = t_ns if self.last is None else np.concatenate(([self.last], t_ns))
        d = np.diff(full)
        if d.shape[0] and d.min() <= 0:
            k = int(np.argmax(d <= 0)) + (0 if self.last is None else -1)
            raise LogFormatError(f"time does not increase at row {self.row0 + k + 2}", path=plan.path)
        self.last = int(t_ns[-1])
        if self.first is None:
            self.first = int(t_ns[0])
        if self.record["t_origin_ns"] is None:
            self.record["t_origin_ns"] = int(t_ns[0])
        arrays = {
            a: self._signal(batch, cols) if plan.present[a] else None for a, cols in plan.wanted.items()
        }
        self.row0 += m
        self.n += m
        position = arrays["position"]
        assert position is not None
        return Log(
            t_ns=t_ns,
            joint_names=tuple(plan.joint_names),
            position=position,
            velocity=arrays["velocity"],
            acceleration=arrays["acceleration"],
            effort=arrays["effort"],
            effort_kind=plan.kind,
            source=plan.source,
        )

    def _signal(self, batch: Any, cols: list[str]) -> np.ndarray:
        """One signal's columns as a float64 (rows, joints) array, refused when not finite."""
        arr = np.column_stack([batch.column(c).to_numpy(zero_copy_only=False) for c in cols]).astype(
            np.float64
        )
        if not np.isfinite(arr).all():
            r, c = np.argwhere(~np.isfinite(arr))[0]
            raise LogFormatError(
                f"non-finite value in column {cols[c]} at row {self.row0 + r + 1}", path=self.plan.path
            )
        return arr

    def finish(self) -> None:
        """After the last batch: refuse an empty file, record the counts."""
        if self.n == 0:
            raise LogFormatError("the file has no rows", path=self.plan.path)
        # Skipped row groups are counted from their metadata: the counts are the file's.
        n = self.n + self.skipped
        self.record.update({"n_read": n, "n_kept": n, "n_masked": 0})


def _parquet_pieces(
    pq: Any,
    plan: _ParquetPlan,
    batches: _ParquetBatches,
    chunk_rows: int | None,
    windows: tuple[WindowSpec, ...] = (),
) -> Iterator[Log]:
    """Read the file batch by batch through `batches`, then close the record.

    With `windows`, the first row group is read (the log's first sample is the origin of
    relative windows), then the row groups whose last time stamp lies before the earliest window
    are skipped: their statistics say so without reading them.
    """
    path = plan.path
    try:
        source = pq.ParquetFile(str(path))
        # `read_log` reads the file in one batch, but a read that seeks stops after the window.
        whole = _SEEK_BATCH_ROWS if windows else 1_000_000
        kw = {"batch_size": chunk_rows or whole, "columns": plan.columns}
        groups = list(range(source.num_row_groups))
        if windows and len(groups) > 1:
            for batch in source.iter_batches(row_groups=groups[:1], **kw):
                piece = batches.piece(batch)
                if piece is not None:
                    yield piece
            groups = _groups_from(source, groups[1:], batches, windows)
        for batch in source.iter_batches(row_groups=groups, **kw):
            piece = batches.piece(batch)
            if piece is not None:
                yield piece
    except LogFormatError:
        raise
    except Exception as exc:  # pyarrow's errors on a damaged file
        raise LogFormatError(f"cannot read the Parquet file ({type(exc).__name__})", path=path) from None
    batches.finish()


def _groups_from(
    source: Any, groups: list[int], batches: _ParquetBatches, windows: tuple[WindowSpec, ...]
) -> list[int]:
    """The row groups from the first one that may hold the earliest window; the rows of those
    skipped are counted into `batches` (row numbers in messages and the counts stay the file's)."""
    target = None if batches.first is None else _seek_target_ns(windows, batches.first)
    if target is None:
        return groups
    meta = source.metadata
    column = meta.schema.names.index("t_ns")
    for k, group in enumerate(groups[:-1]):  # the last one is always read: the log's end stays known
        stats = meta.row_group(group).column(column).statistics
        if stats is None or not stats.has_min_max or int(stats.max) >= target:
            return groups[k:]
        batches.skip(meta.row_group(group).num_rows)
    return groups[-1:]


def iter_parquet(
    path: str | Path,
    joint_names: tuple[str, ...],
    *,
    chunk_rows: int | None = 200_000,
    require_effort: bool = False,
    windows: tuple[WindowSpec, ...] = (),
) -> LogStream:
    """Read a canonical Parquet log (see the module docstring) as time-ordered pieces.

    `windows`: the time windows that will be kept (`windows.apply_windows` filters them);
    row groups that end before the earliest one are not read.

    Raises
    ------
    LogFormatError
        pyarrow missing, not a Parquet file, missing `t_ns`/`q_<joint>` columns, non-finite
        values, time not increasing.
    """
    _, pq = _pyarrow(path)
    path = Path(path)
    meta_file = read_parquet_meta(path)
    names = set(pq.read_schema(str(path)).names)
    wanted, present = _signal_columns(path, names, joint_names, require_effort)
    kind = (
        EffortKind(meta_file["effort_kind"])
        if meta_file.get("effort_kind") in ("torque", "current")
        else EffortKind.TORQUE
    )
    record, meta = _parquet_ingest_record(path, meta_file)
    source = str(meta_file.get("source") or path)
    plan = _ParquetPlan(path, joint_names, wanted, present, kind, source, meta)
    return LogStream(_parquet_pieces(pq, plan, _ParquetBatches(plan, record), chunk_rows, windows), meta)
