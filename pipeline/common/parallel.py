"""Independent tasks on the machine's cores, with the results and errors of a plain loop.

Threads, not processes: the per-task work this is used for (zstd compression, CRC, file
writes, large numpy operations) releases the GIL, and threads share the inputs without
copying or pickling them.
"""

from __future__ import annotations

import contextvars
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def worker_count(tasks: int) -> int:
    """Threads for `tasks` independent tasks: the available cores, at most `tasks`, at least 1."""
    return max(1, min(tasks, available_cores()))


def map_threads(fn: Callable[[T], R], items: Iterable[T], *, workers: int | None = None) -> list[R]:
    """`[fn(x) for x in items]`, run on `workers` threads (default `worker_count`).

    The results are in the order of `items`, and an error is that of the first failing item
    in that order, as the loop would raise it. When an item fails, items not yet started are
    cancelled, and the call returns only after every started one has finished, so no task is
    still running (or writing) when the caller handles the error.
    """
    items = list(items)
    workers = worker_count(len(items)) if workers is None else max(1, min(workers, len(items)))
    if workers == 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        # Each task runs in a copy of the caller's context, so context variables (such as the
        # CLI's silenced progress bars) hold in it as they would in the loop.
        futures = [pool.submit(contextvars.copy_context().run, fn, x) for x in items]
        try:
            return [f.result() for f in futures]
        except BaseException:
            for f in futures:
                f.cancel()
            raise
