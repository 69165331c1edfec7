"""Atomic file output: a file dynid writes appears whole or not at all.

Make takes any existing target for done, so a stage must never leave a partial file.
Every writer goes through `atomic_path`: it hands out a temporary name in the target's
own folder (so `os.replace` is a rename on one file system) and renames it over the
target only when the body finished without an exception.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


@contextlib.contextmanager
def atomic_path(target: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to `target`; rename it over `target` on success.

    The temporary keeps the target's suffix (or `suffix`) so libraries that pick a
    format from the extension (matplotlib, numpy) behave the same.
    """
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        dir=folder,
        prefix=f".{target.name}.",
        suffix=(suffix if suffix is not None else target.suffix) + ".part",
    )
    os.close(fd)
    tmp = Path(tmp_name)
    # mkstemp creates 0600 files; give outputs the mode a plain open() would (umask applied).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        # np.savez and friends append their own suffix when it is missing: accept that file too.
        if not tmp.exists() or tmp.stat().st_size == 0:
            for alt in (Path(str(tmp) + ".npz"),):
                if alt.exists():
                    alt.replace(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text(target: str | Path, text: str) -> None:
    """Write `text` (UTF-8, LF newlines) to `target` atomically."""
    with atomic_path(target) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, paths and tuples to plain JSON values; NaN/inf become null."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Path):
        return str(value)
    return value


def dumps_json(data: Any) -> str:
    """Deterministic JSON: sorted keys, two-space indent, shortest round-trip floats, trailing newline."""
    return json.dumps(to_jsonable(data), sort_keys=True, indent=2, allow_nan=False) + "\n"


def write_json(target: str | Path, data: Any) -> None:
    """Write `data` as deterministic JSON to `target` atomically."""
    write_text(target, dumps_json(data))
