"""Where to start reading a CSV for a time window: bisection on byte offsets.

A CSV log's times increase row after row, so the row where a window starts can be found the way
one finds a word in a dictionary: seek to the middle of the file, skip to the next line, read its
time; keep the half that holds the window's start; stop when the remaining stretch is a few
tens of kilobytes. The reader (`csv_reader.iter_csv`) then reads from the line found, a margin
before the window (`windows._seek_target_ns`), instead of parsing every row before it.

Nothing here guesses: a line whose time cell does not parse, times that do not increase between
the probes, a compressed file or a delimiter that is not one character give None, and the reader
reads the file from its start as it always did.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

_STOP_BYTES = 1 << 16
"""Bisection stops when the stretch left is this short (a few hundred rows: parsed, not skipped)."""

_COMPRESSED = (".gz", ".bz2", ".zip", ".xz", ".zst", ".zstd", ".tar")
"""Suffixes pandas decompresses: such a file has no byte offsets of rows to seek to."""


@dataclass(frozen=True)
class _TimeProbe:
    """Reads the time (approximate ns on the reader's axis) of one data line.

    Attributes
    ----------
    sep : the delimiter (one character), or None for runs of whitespace
    decimal : the decimal mark of the numbers
    index : the time column's position in a line
    to_ns : a time cell's value → ns (the reader's converter, in float: the bisection needs no
        exactness, the reader converts the rows it reads itself)
    """

    sep: str | None
    decimal: str
    index: int
    to_ns: Callable[[float], float]

    def __call__(self, line: bytes) -> float | None:
        text = line.decode("utf-8", "replace")
        cells = text.split() if self.sep is None else text.split(self.sep)
        if self.index >= len(cells):
            return None
        cell = cells[self.index].strip().strip('"')
        if self.decimal != ".":
            cell = cell.replace(self.decimal, ".")
        try:
            return self.to_ns(float(cell))
        except ValueError:
            return None


def _seekable(path: Path, sep: str) -> bool:
    """A plain file whose rows sit at byte offsets, split by a delimiter a probe can split on."""
    return path.is_file() and not path.name.lower().endswith(_COMPRESSED) and (len(sep) == 1 or sep == r"\s+")


def _line_at_or_after(fh: BinaryIO, offset: int) -> tuple[int, bytes] | None:
    """The first non-blank line that starts at or after byte `offset`: (its offset, its bytes)."""
    if offset > 0:
        fh.seek(offset - 1)
        fh.readline()  # the rest of the line holding byte offset - 1
    else:
        fh.seek(0)
    while True:
        start = fh.tell()
        line = fh.readline()
        if not line:
            return None
        if line.strip():
            return start, line


def _seek_offset(path: Path, probe: _TimeProbe, data_start: int, target_ns: int, after_ns: int) -> int | None:
    """Byte offset of a data line whose time is below `target_ns` and above `after_ns` (the last
    time already read), such that every line before it is earlier; None when there is none or
    the file does not allow it (a time that does not parse, times not increasing between probes).
    """
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        lo, hi = data_start, size
        probes: list[tuple[int, float]] = []
        while hi - lo > _STOP_BYTES:
            mid = (lo + hi) // 2
            found = _line_at_or_after(fh, mid)
            if found is None:
                hi = mid
                continue
            t = probe(found[1])
            if t is None:
                return None
            probes.append((found[0], t))
            if t < target_ns:
                lo = mid
            else:
                hi = mid
        start = _line_at_or_after(fh, lo)
    if start is None or not _increasing(probes):
        return None
    t_start = probe(start[1])
    if t_start is None or not after_ns < t_start < target_ns:
        return None
    return start[0]


def _increasing(probes: list[tuple[int, float]]) -> bool:
    """Whether the probed times increase with the offset (the bisection's premise)."""
    ordered = sorted(dict(probes).items())
    return all(a[1] < b[1] for a, b in itertools.pairwise(ordered))
