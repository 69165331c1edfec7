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
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.errors import OutputError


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


@contextlib.contextmanager
def atomic_batch(folder: str | Path, last: Sequence[str] = ()) -> Iterator[Path]:
    """Files that appear together or not at all: yield an empty temporary folder inside `folder`.

    When the block finishes without an exception, every file written in the temporary folder
    (by any writer, with its own side files) is renamed into `folder` under the same name, the
    names in `last` after all others and in that order; otherwise they are all deleted, and
    the files already in `folder` stay as they were. The renames are checked beforehand (no
    name may be taken by a folder), so a failure cannot stop the commit half-way.

    Raises
    ------
    OutputError
        A folder in `folder` has the name of a file to commit (nothing is renamed then).
    """
    folder = Path(folder) if str(folder) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=folder, prefix=".dynid-", suffix=".part"))
    try:
        yield staging
        names = sorted(p.name for p in staging.iterdir())
        order = [name for name in names if name not in last] + [name for name in last if name in names]
        for name in order:
            if (folder / name).is_dir():
                raise OutputError(
                    "is a folder, so the output file of this name cannot replace it",
                    path=folder / name,
                    hint="Rename or remove that folder, or write the outputs elsewhere",
                )
        for name in order:
            os.replace(staging / name, folder / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_text(target: str | Path, text: str) -> None:
    """Write `text` (UTF-8, LF newlines) to `target` atomically."""
    with atomic_path(target) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def to_jsonable(value: Any, inline: list[str] | None = None) -> Any:
    """Convert numpy scalars/arrays, paths and tuples to plain JSON values; NaN/inf become null.

    With `inline`, each flat list of numbers is replaced by a placeholder for its one-line JSON
    text, appended to `inline` (see `dumps_json`).
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, inline) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        if inline is None and (
            value.dtype.kind in "iub" or (value.dtype.kind == "f" and np.isfinite(value).all())
        ):
            return value.tolist()  # already plain numbers: no need to visit each one
        value = value.tolist()
    if isinstance(value, list | tuple):
        if inline is not None and value:
            # One C-encoder call decides: it refuses NaN/inf and numpy integers (the slow path
            # maps them), and a text without strings or nesting is a flat list of numbers.
            try:
                text = json.dumps(value, allow_nan=False)
            except (TypeError, ValueError):
                text = ""
            if text and '"' not in text and "{" not in text and "[" not in text[1:]:
                inline.append(text)
                return f"\x00{len(inline) - 1}\x00"
        return [to_jsonable(v, inline) for v in value]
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
    """Deterministic JSON: sorted keys, two-space indent, shortest round-trip floats, trailing newline.

    A list of numbers (a vector, a spectrum, a matrix row) goes on one line: readable in a diff,
    and written by json's C encoder, where the indenting encoder is pure Python and took 0.2 s
    for a model.json with a 7-joint spectrum and torque trace.
    """
    texts: list[str] = []
    # The placeholders are NUL-delimited strings, which no value here can be: names come from
    # URDF/XML and paths from the file system, neither of which allows NUL.
    body = json.dumps(to_jsonable(data, texts), sort_keys=True, indent=2, allow_nan=False)
    if texts:
        body = re.sub(r'"\\u0000(\d+)\\u0000"', lambda m: texts[int(m.group(1))], body)
    return body + "\n"


SCHEMA_VERSION = 1
"""The layout version of dynid's JSON documents (files and ``--json``) that set none of their own."""


def with_schema_version(data: Any) -> Any:
    """`data` with a ``schema_version`` key (`SCHEMA_VERSION` unless it has one): every JSON object
    dynid writes carries it, so a script can tell layouts apart."""
    if isinstance(data, Mapping) and "schema_version" not in data:
        return {"schema_version": SCHEMA_VERSION, **data}
    return data


def write_json(target: str | Path, data: Any) -> None:
    """Write `data` as deterministic JSON to `target` atomically (an object gets its ``schema_version``)."""
    write_text(target, dumps_json(with_schema_version(data)))
