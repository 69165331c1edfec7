"""Progress bars for long work, on stderr only.

The library reports progress through `track`, which the CLI enables or silences once
(`-q`, or stderr not being a terminal, silences it). Bars never go to stdout: stdout
carries data.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from contextvars import ContextVar
from typing import TypeVar

T = TypeVar("T")

_enabled: ContextVar[bool] = ContextVar("dynid_progress_enabled", default=True)


def set_enabled(enabled: bool) -> None:
    """Enable or silence every progress bar in this context (the CLI's `-q`)."""
    _enabled.set(enabled)


def track(
    iterable: Iterable[T], *, total: int | None = None, desc: str = "", unit: str = "it"
) -> Iterator[T]:
    """Iterate with a tqdm bar on stderr, shown only when enabled and stderr is a terminal."""
    if not _enabled.get():
        yield from iterable
        return
    from tqdm import tqdm

    yield from tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, disable=None, leave=False)
