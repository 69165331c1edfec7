"""Column sums fed piece by piece that equal numpy's sum of the whole array bit for bit.

A streamed simulation reduces its run (RMS torques, tracking errors, the relative noise level)
without holding it, and its outputs must equal those of the whole-run reductions they replace.
Floating-point addition is not associative, so the order matters; numpy's ``np.sum(a, axis=0)``
of an (N, n) float64 array uses one of two orders, decided by the memory layout:

- C order (rows contiguous): the rows are added one after the other into the result
  (``SEQUENTIAL``);
- Fortran order (columns contiguous): each column is summed by numpy's pairwise summation
  (``pairwise_sum`` in numpy's ``loops_utils.h.src``): blocks of at most 128 values are each
  summed by eight interleaved accumulators combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) +
  (r6 + r7)) plus the remainder in order; longer runs split at n/2 rounded down to a multiple of
  8 and add the two halves' sums (``PAIRWISE``). The reduction starts from 0.

`ColumnSums` reproduces either order for a total N known in advance: the blocks' boundaries
depend on N only, so each block is summed when its rows have arrived (tests/test_simulate_stream.py
compares with ``np.sum`` for many N).
"""

from __future__ import annotations

import enum

import numpy as np

_BLOCK = 128
"""numpy's PW_BLOCKSIZE: the longest run summed without splitting."""


class SumOrder(enum.Enum):
    """The order of numpy's reduction of an array over its first axis (see the module docstring)."""

    SEQUENTIAL = "sequential"
    PAIRWISE = "pairwise"


def _blocks(start: int, n: int, out: list[tuple[int, int]]) -> None:
    """The (start, length) of the leaves of numpy's pairwise summation of n values, in order."""
    if n <= _BLOCK:
        out.append((start, n))
        return
    half = n // 2
    half -= half % 8
    _blocks(start, half, out)
    _blocks(start + half, n - half, out)


def _block_sums(rows: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """numpy's sum of each block rows[s : s + length] (s in `starts`), per column; (len(starts), n)."""
    values = rows[starts[:, None] + np.arange(length)[None, :]]  # (B, length, n)
    if length < 8:
        result = np.zeros((starts.size, rows.shape[1]))
        for i in range(length):
            result = result + values[:, i]
        return result
    acc = values[:, :8].copy()
    full = length - length % 8
    for i in range(8, full, 8):
        acc += values[:, i : i + 8]
    result = ((acc[:, 0] + acc[:, 1]) + (acc[:, 2] + acc[:, 3])) + (
        (acc[:, 4] + acc[:, 5]) + (acc[:, 6] + acc[:, 7])
    )
    for i in range(full, length):
        result = result + values[:, i]
    return result


class ColumnSums:
    """``np.sum(a, axis=0)`` of a (total, n) float64 array given as consecutive row pieces.

    Parameters
    ----------
    total : int
        The number of rows all pieces will have together.
    width : int
        Columns n.
    order : SumOrder
        The order of the whole-array sum to reproduce (the array's layout, module docstring).
    """

    def __init__(self, total: int, width: int, order: SumOrder) -> None:
        self.total = total
        self.order = order
        self._seen = 0
        self._sum = np.zeros(width)
        blocks: list[tuple[int, int]] = []
        if order is SumOrder.PAIRWISE:
            _blocks(0, total, blocks)
        self._starts = np.array([s for s, _ in blocks], dtype=np.int64)
        self._lengths = np.array([m for _, m in blocks], dtype=np.int64)
        self._leaf = np.zeros((len(blocks), width))
        self._done = 0  # leaves summed so far
        self._pending = np.zeros((0, width))  # rows of the leaf not yet complete

    def add(self, rows: np.ndarray) -> None:
        """Add the next rows (m, n), in order."""
        rows = np.asarray(rows, dtype=np.float64)
        if self.order is SumOrder.SEQUENTIAL:
            # One reduction over [running sum; rows] of a C-order array adds them in order.
            self._sum = np.sum(np.vstack([self._sum[None, :], rows]), axis=0)
            self._seen += rows.shape[0]
            return
        offset = self._seen - self._pending.shape[0]  # global index of the first pending row
        pending = np.vstack([self._pending, rows])
        self._seen += rows.shape[0]
        ends = self._starts + self._lengths
        ready = int(np.searchsorted(ends, self._seen, side="right"))
        leaves = np.arange(self._done, ready)
        for length in np.unique(self._lengths[leaves]):
            pick = leaves[self._lengths[leaves] == length]
            self._leaf[pick] = _block_sums(pending, self._starts[pick] - offset, int(length))
        if ready > self._done:
            cut = int(ends[ready - 1]) - offset
            pending = pending[cut:]
        self._done = ready
        self._pending = pending.copy()

    def result(self) -> np.ndarray:
        """The sum, once `total` rows have been added."""
        if self._seen != self.total:
            raise ValueError(f"{self._seen} rows added, expected {self.total}")
        if self.order is SumOrder.SEQUENTIAL:
            return self._sum
        if not self.total:
            return self._sum
        index = {int(s): i for i, s in enumerate(self._starts)}

        def tree(start: int, n: int) -> np.ndarray:
            if n <= _BLOCK:
                return self._leaf[index[start]]
            half = n // 2
            half -= half % 8
            return tree(start, half) + tree(start + half, n - half)

        return np.zeros(self._sum.shape) + tree(0, self.total)
