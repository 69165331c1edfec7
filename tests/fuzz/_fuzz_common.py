"""Shared by the fuzz targets: which escaping exceptions are already-reported defects.

A known defect would stop the fuzzer at the first input reaching it, every run. Skipping it (the
input is kept as an xfail case of the bad-input corpus instead) lets the fuzzer keep looking for
new ones. With DYNID_FUZZ_STRICT=1 the targets stop on known defects too.
"""

from __future__ import annotations

import os
import traceback
from pathlib import Path

PIPELINE = str(Path(__file__).resolve().parents[2] / "pipeline")
STRICT = os.environ.get("DYNID_FUZZ_STRICT") == "1"
# For exploring past several defects in one session: DYNID_FUZZ_SKIP="error:_read_schema,*:_walk".
EXTRA = {
    tuple(item.split(":", 1)) for item in os.environ.get("DYNID_FUZZ_SKIP", "").split(",") if ":" in item
}


def escaped_from(exc: BaseException) -> str:
    """Name of the innermost dynid function the exception passed through."""
    name = "?"
    for frame in traceback.extract_tb(exc.__traceback__):
        if frame.filename.startswith(PIPELINE):
            name = frame.name
    return name


def is_known(exc: BaseException, known: dict[tuple[str, str], str]) -> bool:
    """True when (exception type, escaping dynid function) is a reported defect (`*` matches any type)."""
    if STRICT:
        return False
    where = escaped_from(exc)
    keys = {(type(exc).__name__, where), ("*", where)}
    return bool(keys & (set(known) | EXTRA))
