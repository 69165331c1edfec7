"""Shared by the fuzz targets: which escaping exceptions are already-reported defects.

A known defect would stop the fuzzer at the first input reaching it, every run. Skipping it (the
input is kept as an xfail case of the bad-input corpus instead) lets the fuzzer keep looking for
new ones. With DYNID_FUZZ_STRICT=1 the targets stop on known defects too.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable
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


def guarded(check: Callable[[bytes], None], known: dict[tuple[str, str], str]) -> Callable[[bytes], None]:
    """The fuzz entry point: `check(data)`, letting through only the exceptions of known defects."""

    def fuzz_one_input(data: bytes) -> None:
        try:
            check(data)
        except Exception as exc:
            if not is_known(exc, known):
                raise

    return fuzz_one_input


def fuzz(check: Callable[[bytes], None], known: dict[tuple[str, str], str]) -> None:
    """Run libFuzzer (atheris) on `check` with the command line's libFuzzer flags."""
    import atheris

    atheris.Setup(sys.argv, guarded(check, known))
    atheris.Fuzz()
