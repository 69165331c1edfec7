"""Keep BLAS/LAPACK on one thread where the matrices are narrow (least squares, base parameters)."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from threadpoolctl import ThreadpoolController

T = TypeVar("T")
_CONTROLLER: ThreadpoolController | None = None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run BLAS/LAPACK on one thread inside the block.

    The least-squares work here is on narrow matrices (≤ ~100 columns), where threads gain
    little; on a busy 2-core machine OpenBLAS's threaded QR was measured 10–100× slower than
    its single-threaded one (threads spinning against other processes).
    """
    global _CONTROLLER
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        yield
        return
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        yield


def blas_single_threaded(func: Callable[..., T]) -> Callable[..., T]:
    """Decorator: run `func` inside `single_threaded_blas()`."""

    @functools.wraps(func)
    def wrapper(*args: object, **kwargs: object) -> T:
        with single_threaded_blas():
            return func(*args, **kwargs)

    return wrapper
