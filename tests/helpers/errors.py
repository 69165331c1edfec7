"""The library side of the bad-input contract: one typed error, one line, starting with the file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


def assert_one_line_error(
    call: Callable[[Path], object], path: Path, problem: str, error: type[Exception]
) -> None:
    """`call(path)` raises `error` whose message is one line "{path}: ...{problem}..."."""
    with pytest.raises(error) as info:
        call(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert problem in message
    assert "\n" not in message
