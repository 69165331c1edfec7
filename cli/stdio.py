"""``-`` for standard input / output where a command reads or writes a single file.

The readers need a seekable file (an MCAP's summary is at its end) and the writers an atomic
rename, so stdin is spooled to a temporary file first and a ``-o -`` output is written to a
temporary file and then copied to stdout. Messages name ``<stdin>``/``<stdout>``, not the
temporary path. A CSV written to stdout has no sidecar JSON (its record of how it was made).
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from dynid.pipeline.errors import DynidError

DASH = "-"


def _kind(head: bytes) -> str:
    if head.startswith(b"\x89MCAP0\r\n"):
        return ".mcap"
    if head.startswith(b"#ROSBAG V2.0"):
        return ".bag"
    if head.startswith(b"PAR1"):
        return ".parquet"
    return ".csv"


def _renamed(exc: DynidError, tmp: Path, name: str) -> DynidError:
    path = name if exc.path == str(tmp) else exc.path
    return type(exc)(exc.problem.replace(str(tmp), name), path=path, hint=exc.hint)


@contextlib.contextmanager
def input_path(path: Path | str) -> Iterator[Path]:
    """`path` itself, or for ``-`` a temporary copy of stdin (suffix from its first bytes)."""
    if str(path) != DASH:
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix="dynid-stdin-") as folder:
        data = sys.stdin.buffer.read()
        tmp = Path(folder) / ("stdin" + _kind(data[:16]))
        tmp.write_bytes(data)
        try:
            yield tmp
        except DynidError as exc:
            raise _renamed(exc, tmp, "<stdin>") from None


@contextlib.contextmanager
def output_path(path: Path | str, suffix: str = ".csv") -> Iterator[Path]:
    """`path` itself, or for ``-`` a temporary file copied to stdout when the body succeeds."""
    if str(path) != DASH:
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix="dynid-stdout-") as folder:
        tmp = Path(folder) / ("stdout" + suffix)
        try:
            yield tmp
        except DynidError as exc:
            raise _renamed(exc, tmp, "<stdout>") from None
        out = sys.stdout.buffer
        with open(tmp, "rb") as fh:
            shutil.copyfileobj(fh, out)
        out.flush()
