"""The rows of a plain comma-separated log read by pyarrow's streaming CSV reader, when installed.

Why: pandas' import costs about 0.3 s a process on this workplace's machines, more than its parse
of a 60 s 7-joint 1 kHz trajectory (0.08 s); pyarrow's import and parse of the same file take
0.03 s and 0.05 s. `simulate` reads its trajectory this way: the process a user waits for is
shorter by most of pandas' import. pyarrow is an optional extra (``dynid[parquet]``); without it,
and for every file this reader does not take, `csv_reader` reads with pandas as before.

The contract is pandas' result, value for value: this reader only takes what it converts the same
way (a header row, ',' between cells, '.' decimals, no repeated name), every used column typed
float64 (the time column int64 when its first cell is an integer, as pandas types an integer
column), and blocks cut at exactly the rows pandas' chunks hold. At the first cell pyarrow cannot
convert, the rows left are read by pandas from that chunk on (`csv_reader._csv_frames`), which
reads them as it would have and raises the error that names the row.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DISABLE_ENV = "DYNID_NO_ARROW_CSV"
"""Set (to anything) to read every CSV with pandas (what a machine without pyarrow does)."""

_INTEGER = re.compile(r"^\s*[-+]?\d+\s*$")
_BLOCK_BYTES = 1 << 20
"""pyarrow's read unit: bounds the memory of a read whatever the chunk's row count. The streaming
reader keeps about 35 parsed blocks ahead of its consumer (measured: 138 MB of pyarrow's pool in use
reading a 600 s trajectory with 4 MiB blocks, 34 MB with 1 MiB, 17 MB with 512 KiB; the parse's
time is the same), which with 4 MiB blocks made `simulate --runs 8` of 600 s peak at 584 MB
against 450 MB when read by pandas."""


@dataclass(frozen=True)
class ColumnBlock:
    """A chunk's used columns (names as in the header, stripped) as numpy arrays of `n_rows` rows."""

    columns: dict[str, np.ndarray]
    n_rows: int


class ArrowUnavailable(Exception):
    """pyarrow cannot read this file (not installed, or a cell it converts otherwise than pandas)."""


def _pyarrow() -> Any:
    if os.environ.get(DISABLE_ENV):
        raise ArrowUnavailable(DISABLE_ENV)
    try:
        import pyarrow.csv as pacsv
    except ImportError as exc:
        raise ArrowUnavailable(str(exc)) from None
    return pacsv


def plain_header(path: Path, sep: str, decimal: str) -> list[str] | None:
    """The header's cells when this reader takes the file, else None (see the module docstring)."""
    if sep != "," or decimal != "." or os.environ.get(DISABLE_ENV):
        return None
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            names = next(csv.reader([fh.readline()]), None)
            first = next(csv.reader([fh.readline()]), None)
    except (OSError, UnicodeDecodeError):
        return None
    if not names or not first or len(first) != len(names):
        return None
    stripped = [n.strip() for n in names]
    if len(set(stripped)) != len(stripped) or any(not n for n in stripped):
        return None
    return names


def _first_row(path: Path) -> list[str]:
    with open(path, encoding="utf-8-sig", newline="") as fh:
        fh.readline()
        return next(csv.reader([fh.readline()]), [])


def blocks(
    path: Path, header: list[str], usecols: list[str], chunk_rows: int | None
) -> Iterator[ColumnBlock]:
    """The used columns in blocks of exactly `chunk_rows` rows (the last one shorter; all rows in
    one block when None). Raises ArrowUnavailable at a block pyarrow cannot convert: the blocks
    yielded before it hold every row up to there."""
    pacsv = _pyarrow()
    import pyarrow as pa

    first = dict(zip(header, _first_row(path), strict=False))
    time_col = usecols[0]
    types = {c: pa.float64() for c in usecols}
    if _INTEGER.match(first.get(time_col, "")):
        types[time_col] = pa.int64()
    try:
        reader = pacsv.open_csv(
            path,
            read_options=pacsv.ReadOptions(block_size=_BLOCK_BYTES),
            parse_options=pacsv.ParseOptions(delimiter=","),
            convert_options=pacsv.ConvertOptions(include_columns=usecols, column_types=types),
        )
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise ArrowUnavailable(str(exc)) from None
    yield from _rechunked(reader, usecols, chunk_rows, pa)


def _rechunked(reader: Any, usecols: list[str], chunk_rows: int | None, pa: Any) -> Iterator[ColumnBlock]:
    """pyarrow's record batches regrouped into blocks of `chunk_rows` rows."""
    pending: list[dict[str, np.ndarray]] = []
    held = 0
    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            break
        except (pa.ArrowException, ValueError) as exc:
            raise ArrowUnavailable(str(exc)) from None
        pending.append({c.strip(): _values(batch.column(c)) for c in usecols})
        held += batch.num_rows
        while chunk_rows is not None and held >= chunk_rows:
            block, pending, held = _take(pending, chunk_rows)
            yield block
    if held or chunk_rows is None:
        yield _take(pending, held)[0]


def _values(column: Any) -> np.ndarray:
    """A float64 or int64 column as numpy, its null cells NaN (an int column with one is float64,
    as pandas types it). Read from the column's buffers: pyarrow's `to_numpy` imports pandas."""
    dtype = np.int64 if str(column.type) == "int64" else np.float64
    validity, data = column.buffers()
    values = np.frombuffer(data, dtype=dtype, count=len(column), offset=column.offset * 8).copy()
    if column.null_count:
        bits = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), bitorder="little")
        valid = bits[column.offset : column.offset + len(column)].astype(bool)
        values = values.astype(np.float64)
        values[~valid] = np.nan
    return values


def _take(
    pending: list[dict[str, np.ndarray]], rows: int
) -> tuple[ColumnBlock, list[dict[str, np.ndarray]], int]:
    """The first `rows` rows of the pending batches as one block, and what is left."""
    if not pending:
        return ColumnBlock({}, 0), [], 0
    names = list(pending[0])
    whole = {n: np.concatenate([p[n] for p in pending]) if len(pending) > 1 else pending[0][n] for n in names}
    total = next(iter(whole.values())).shape[0]
    block = ColumnBlock({n: v[:rows] for n, v in whole.items()}, rows)
    rest = total - rows
    return block, ([{n: v[rows:] for n, v in whole.items()}] if rest else []), rest
