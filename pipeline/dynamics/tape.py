"""A recorder of straight-line numpy programs (`Tape`) and a cache of recorded programs."""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")

Scalar = float | np.ndarray
"""A matrix entry that is either a constant or one value per sample."""


# --- Recorded body-frame recursion -----------------------------------------------------------
#
# For blocks of a few hundred samples, numpy's per-call cost (~0.5 µs) is as large as the
# arithmetic, and the recursion over joints is a long chain of small operations whose shape
# never changes. So it is recorded once per model and block size as a `Tape` of numpy calls on
# preallocated buffers, with the model's exact zeros and unit factors folded away while
# recording, and replayed for every block.
class Tape:
    """A straight-line program of numpy calls on fixed buffers, recorded once and replayed.

    Parameters
    ----------
    temps : ndarray, shape (k, m)
        Scratch rows handed out by `temp` (one block of m samples each) until `release_temps`.

    Values while recording are `Scalar`: a Python float is a constant known at recording time
    (it costs nothing at replay), an array is a buffer filled at replay.
    """

    def __init__(self, temps: np.ndarray) -> None:
        self.steps: list[tuple[Callable[..., object], tuple[object, ...]]] = []
        self._temps = temps
        self._next = 0

    def run(self) -> None:
        """Replay every recorded call."""
        for func, args in self.steps:
            func(*args)

    def emit(self, func: Callable[..., object], *args: object) -> None:
        """Record `func(*args)` (numpy ufuncs take their output as the last positional argument)."""
        self.steps.append((func, args))

    def temp(self) -> np.ndarray:
        """A scratch row, valid until `release_temps`."""
        if self._next == self._temps.shape[0]:
            raise RuntimeError("tape scratch exhausted")  # a recording bug, not a user error
        row = self._temps[self._next]
        self._next += 1
        return row

    def release_temps(self) -> None:
        """Make every scratch row available again: later steps may overwrite what temps held."""
        self._next = 0

    def lin(
        self,
        terms: Sequence[tuple[float, Scalar] | tuple[float, Scalar, Scalar]],
        out: np.ndarray | None = None,
        scratch: np.ndarray | None = None,
    ) -> Scalar:
        """Record Σ coef·x·factor over `terms` ((coef, x) or (coef, x, factor)) with few calls.

        Constant parts are summed now; unit coefficients become add/subtract; the first product
        is computed straight into the result. The result goes to `out` if given (which may be
        the first term's own buffer, for accumulation), else to a temp, else, for a lone unit
        term, it is that term itself. Later non-trivial products use `scratch` (default: a temp).
        """
        const, arrays = _fold_constants(terms)
        if not arrays:
            if out is None:
                return const
            self.emit(out.fill, const)
            return out
        if out is None and const == 0.0 and len(arrays) == 1 and arrays[0][0] == 1.0 and arrays[0][2] is None:
            return arrays[0][1]
        if out is None or out.shape == self._temps.shape[1:]:
            arrays = self._group(arrays)
        arrays.sort(key=lambda t: t[0] < 0)  # stable: an accumulated `out` given first stays first
        negate = arrays[0][0] < 0
        if negate:  # all terms negative: sum their magnitudes, then flip once
            arrays = [(-c, x, f) for c, x, f in arrays]
            const = -const
        dst = out if out is not None else self.temp()
        pending: np.ndarray | None = None  # a plain first term, added to the second in one call
        written = False
        for coef, x, factor in arrays:
            operand = x
            if factor is not None or abs(coef) != 1.0:
                if not written and pending is None:
                    operand = dst
                else:
                    operand = self.temp() if scratch is None else scratch
                self.emit(np.multiply, x, abs(coef) if factor is None else factor, operand)
                if factor is not None and abs(coef) != 1.0:
                    self.emit(np.multiply, operand, abs(coef), operand)
            if written:
                self.emit(np.add if coef > 0 else np.subtract, dst, operand, dst)
            elif pending is not None:
                self.emit(np.add if coef > 0 else np.subtract, pending, operand, dst)
                pending, written = None, True
            elif operand is dst:
                written = True
            else:
                pending = operand
        if pending is not None:
            self.emit(np.copyto, dst, pending)
        if const != 0.0:
            self.emit(np.add, dst, const, dst)
        if negate:
            self.emit(np.negative, dst, dst)
        return dst

    def _group(
        self, arrays: list[tuple[float, np.ndarray, np.ndarray | None]]
    ) -> list[tuple[float, np.ndarray, np.ndarray | None]]:
        """Fold plain terms sharing a non-unit |coef| into one: c·x + c·y costs 3 calls, not 4."""
        groups: dict[float, list[tuple[float, np.ndarray]]] = {}
        for coef, x, factor in arrays:
            if factor is None and abs(coef) != 1.0:
                groups.setdefault(abs(coef), []).append((coef, x))
        folded = []
        for coef, x, factor in arrays:
            members = groups.get(abs(coef), []) if factor is None else []
            if len(members) < 2:
                folded.append((coef, x, factor))
            elif members[0][1] is x:  # the group's first member stands for all of them
                sign = 1.0 if coef > 0 else -1.0
                total = self.lin([(sign * c / abs(c), y) for c, y in members])
                assert isinstance(total, np.ndarray)  # a sum of several buffers is a buffer
                folded.append((coef, total, None))
        return folded

    def mul(self, a: Scalar, b: Scalar, out: np.ndarray | None = None) -> Scalar:
        """Record a·b."""
        return self.lin([(1.0, a, b)], out)

    @staticmethod
    def cross_terms(a: Sequence[Scalar], b: Sequence[Scalar]) -> list[list[tuple[float, Scalar, Scalar]]]:
        """a × b as `lin` terms per component (nothing recorded: the caller sums them in)."""
        return [
            [(1.0, a[1], b[2]), (-1.0, a[2], b[1])],
            [(1.0, a[2], b[0]), (-1.0, a[0], b[2])],
            [(1.0, a[0], b[1]), (-1.0, a[1], b[0])],
        ]


def _fold_constants(
    terms: Sequence[tuple[float, Scalar] | tuple[float, Scalar, Scalar]],
) -> tuple[float, list[tuple[float, np.ndarray, np.ndarray | None]]]:
    """Split `Tape.lin`'s terms into their constant sum and (coef, x, factor or None) array terms.

    Constants known at recording time are multiplied in now; a zero coefficient drops its term.
    """
    const = 0.0
    arrays: list[tuple[float, np.ndarray, np.ndarray | None]] = []
    for term in terms:
        coef, x = term[0], term[1]
        factor: Scalar | None = term[2] if len(term) == 3 else 1.0
        if isinstance(factor, float):
            coef, factor = coef * factor, None
        if isinstance(x, float):
            if factor is None:
                const += coef * x
                continue
            coef, x, factor = coef * x, factor, None
        if coef != 0.0:
            arrays.append((coef, x, factor))
    return const, arrays


class ProgramCache(Generic[T]):
    """Recorded programs kept between calls, keyed by (fingerprint, block size).

    `take` lends a program to one user at a time (concurrent users get their own), so the
    buffers of a program are never shared between threads.
    """

    def __init__(self, max_keys: int = 8, per_key: int = 2) -> None:
        self._free: dict[Hashable, list[T]] = {}
        self._lock = threading.Lock()
        self._max_keys, self._per_key = max_keys, per_key

    @contextmanager
    def take(self, key: Hashable, build: Callable[[], T]) -> Iterator[T]:
        """A program for `key`, built by `build()` if none is free, returned to the cache after use."""
        with self._lock:
            free = self._free.get(key)
            program = free.pop() if free else None
        if program is None:
            program = build()
        try:
            yield program
        finally:
            with self._lock:
                if key not in self._free and len(self._free) >= self._max_keys:
                    self._free.pop(next(iter(self._free)))  # the oldest key goes
                free = self._free.setdefault(key, [])
                if len(free) < self._per_key:
                    free.append(program)

    def clear(self) -> None:
        """Drop every kept program (their buffers are freed once no call uses them)."""
        with self._lock:
            self._free.clear()
