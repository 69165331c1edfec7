"""Time windows: keep only the parts of a log that are to be identified.

A real recording usually has the robot at rest before and after the excitation; those samples
carry no information on inertia and friction but do weigh in the least-squares fit (gravity
and offsets only), and their start/stop transients excite nothing useful. A window
``T0:T1`` keeps the samples with ``T0 ≤ t ≤ T1``:

- relative windows (``--window``) are in seconds from the log's first sample (after ingest
  masking), so the same numbers work for any clock the file uses;
- absolute windows (``--window-abs``) are in seconds of the log's own clock (a CSV's time column
  in seconds, a bag's ``header.stamp`` as seconds since the epoch).

Either side may be empty (``:30`` up to 30 s, ``5:`` from 5 s). Several windows are several
segments: a command that differentiates (identify, predict) treats each as a log of its own, so
no filter or derivative ever runs across the junction; `dynid ingest` writes their samples
one after the other with the gap left in the time axis.

`WindowSpec` is what a user wrote; `apply_windows` filters a stream of pieces; the record of
what each window kept (its absolute start and end in ns, sample count) goes into the ingest
record, hence into model.json.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.log import Log, LogStream

_NS = 1_000_000_000


@dataclass(frozen=True)
class WindowSpec:
    """One window as written.

    Attributes
    ----------
    start_s, end_s : float or None
        Bounds in seconds (None: open on that side).
    absolute : bool
        False: seconds from the log's first sample; True: seconds of the log's own clock.
    text : str
        The spelling the user gave (``"5:35"``), for records and messages.
    """

    start_s: float | None
    end_s: float | None
    absolute: bool
    text: str

    @property
    def option(self) -> str:
        return "--window-abs" if self.absolute else "--window"

    def describe(self) -> str:
        return f"{self.option} {self.text}"

    def bounds_ns(self, t_first_ns: int) -> tuple[int | None, int | None]:
        """The window's bounds on the log's int64 ns axis."""
        origin = 0 if self.absolute else t_first_ns

        def conv(v: float | None) -> int | None:
            return None if v is None else origin + round(v * _NS)

        return conv(self.start_s), conv(self.end_s)


def parse_window(text: str, *, absolute: bool = False) -> WindowSpec:
    """Parse ``T0:T1`` (seconds; either side may be empty).

    Raises
    ------
    ValueError
        Not two numbers around one colon, a non-finite bound, a relative bound below zero, or
        T1 ≤ T0. The message says what was expected.
    """
    option = "--window-abs" if absolute else "--window"
    raw = str(text).strip()
    if raw.count(":") != 1:
        raise ValueError(f"{option} {raw!r}: write START:END in seconds, e.g. 5:35, 5: or :35")
    left, right = (part.strip() for part in raw.split(":"))

    def num(part: str) -> float | None:
        if part == "":
            return None
        try:
            value = float(part)
        except ValueError:
            raise ValueError(f"{option} {raw!r}: {part!r} is not a number of seconds") from None
        if not math.isfinite(value):
            raise ValueError(f"{option} {raw!r}: bounds must be finite")
        return value

    start, end = num(left), num(right)
    if not absolute and any(v is not None and v < 0 for v in (start, end)):
        raise ValueError(f"{option} {raw!r}: seconds from the log's first sample cannot be negative")
    if start is not None and end is not None and end <= start:
        raise ValueError(f"{option} {raw!r}: the end must be after the start")
    return WindowSpec(start, end, absolute, raw)


def parse_windows(relative: tuple[str, ...] = (), absolute: tuple[str, ...] = ()) -> tuple[WindowSpec, ...]:
    """All windows, relative ones first, each in the order given.

    Raises
    ------
    ValueError
        A bad spelling (`parse_window`), or two windows of the same clock that overlap.
    """
    specs = tuple(parse_window(t) for t in relative) + tuple(parse_window(t, absolute=True) for t in absolute)
    for clock in (False, True):
        _refuse_overlap([w for w in specs if w.absolute is clock])
    return specs


def _refuse_overlap(specs: list[WindowSpec]) -> None:
    """Windows on one clock must be disjoint (each is one segment): the one rule of every command.

    Checked here, where the windows are parsed, because identify, differentiate and predict
    read each window as a config of its own (`IngestConfig.per_window`); the check on the log
    (`apply_windows`) sees them together only in `ingest`, and is still needed for a relative
    window against an absolute one.
    """
    order = sorted(specs, key=lambda w: -math.inf if w.start_s is None else w.start_s)
    for a, b in itertools.pairwise(order):
        if a.end_s is None or b.start_s is None or b.start_s <= a.end_s:
            raise ValueError(
                f"windows {a.describe()} and {b.describe()} overlap: give disjoint windows "
                "(each is one segment, and a sample must not count twice)"
            )


def _span(t_first: int, t_last: int, spec: WindowSpec) -> str:
    if spec.absolute:
        return f"the log spans {t_first / _NS:.9g} s to {t_last / _NS:.9g} s of its own clock"
    return f"the log lasts {(t_last - t_first) / _NS:.6g} s"


def _past_every_window(bounds: list[tuple[int | None, int | None]], t_ns: int | None) -> bool:
    """Whether `t_ns` lies after the end of every window (never for a window open at its end)."""
    if t_ns is None or not bounds or any(hi is None for _, hi in bounds):
        return False
    return t_ns > max(hi for _, hi in bounds if hi is not None)


_SEEK_MARGIN_NS = _NS
"""Readers that seek start this long before the earliest window (bags: the reorder window)."""


def _seek_target_ns(windows: tuple[WindowSpec, ...], t_first_ns: int) -> int | None:
    """Where a reader may start, given the log's first sample: a margin before the earliest window.

    None when nothing can be skipped (no window, or one open at its start). Everything before
    the target lies before every window (times only increase), so `apply_windows` would drop it.
    """
    starts = [w.bounds_ns(t_first_ns)[0] for w in windows]
    if not starts or any(lo is None for lo in starts):
        return None
    return min(lo for lo in starts if lo is not None) - _SEEK_MARGIN_NS


def apply_windows(stream: LogStream, windows: tuple[WindowSpec, ...], path: str | Path) -> LogStream:
    """Keep the samples inside any of `windows` (all of them when there is none).

    The first sample of the unfiltered stream is the origin of relative windows; once the stream
    is past the end of every window the log is not read further. The readers of indexed files
    also skip what lies before the earliest window (`_seek_target_ns`), so this filter sees
    the file's first piece, then pieces from a little before the window. The ingest
    record (the stream's ``ingest`` or ``read`` document) gains ``"windows"``: per window its
    spelling, its absolute bounds in ns and the samples it kept.

    Raises
    ------
    LogFormatError
        A window keeps no sample (names the window and the log's span), or windows overlap.
    """
    if not windows:
        return stream
    meta = stream.document
    kept = [0] * len(windows)
    first_last: list[int | None] = [None, None]
    bounds: list[tuple[int | None, int | None]] = []

    def pieces() -> Iterator[Log]:
        for piece in stream:
            if piece.n_samples == 0:
                continue
            if first_last[0] is None:
                first_ns = first_last[0] = int(piece.t_ns[0])
                bounds.extend(w.bounds_ns(first_ns) for w in windows)
                _check_overlap(windows, bounds, path)
            first_last[1] = int(piece.t_ns[-1])
            t = piece.t_ns
            keep = np.zeros(t.shape[0], dtype=bool)
            for k, (lo, hi) in enumerate(bounds):
                inside = np.ones(t.shape[0], dtype=bool)
                if lo is not None:
                    inside &= t >= lo
                if hi is not None:
                    inside &= t <= hi
                kept[k] += int(inside.sum())
                keep |= inside
            if keep.all():
                yield piece
            elif keep.any():
                yield _select(piece, keep)
            if _past_every_window(bounds, first_last[1]):
                # Times only increase: nothing later in the file falls in a window, so it is
                # not read (a window at the start of an hour-long log costs its own length).
                break
        _finish()

    def _finish() -> None:
        record = meta.get("read") or meta.get("ingest")
        t_first, t_last = first_last
        if t_first is None or t_last is None:
            return  # the reader already refused an empty log
        for spec, n in zip(windows, kept, strict=True):
            if n == 0:
                raise LogFormatError(
                    f"{spec.describe()} holds no sample ({_span(t_first, t_last, spec)})",
                    path=path,
                    hint="Run `dynid info` on the log for its span and a suggested --window",
                )
        if isinstance(record, dict):
            record["windows"] = [
                {
                    "window": spec.text,
                    "absolute": spec.absolute,
                    "start_ns": max(lo, t_first) if lo is not None else t_first,
                    "end_ns": min(hi, t_last) if hi is not None else t_last,
                    "start_s": ((max(lo, t_first) if lo is not None else t_first) - t_first) / _NS,
                    "end_s": ((min(hi, t_last) if hi is not None else t_last) - t_first) / _NS,
                    "n_samples": n,
                }
                for spec, (lo, hi), n in zip(windows, bounds, kept, strict=True)
            ]

    return LogStream(pieces(), meta)


def _check_overlap(
    windows: tuple[WindowSpec, ...], bounds: list[tuple[int | None, int | None]], path: str | Path
) -> None:
    def start(k: int) -> int:
        lo = bounds[k][0]
        return -(2**63) if lo is None else lo

    order = sorted(range(len(bounds)), key=start)
    for a, b in itertools.pairwise(order):
        hi_a, lo_b = bounds[a][1], bounds[b][0]
        if hi_a is None or lo_b is None or lo_b <= hi_a:
            raise LogFormatError(
                f"windows {windows[a].describe()} and {windows[b].describe()} overlap",
                path=path,
                hint="Give disjoint windows: each is one segment",
            )


def _select(piece: Log, keep: np.ndarray) -> Log:
    def sel(arr: np.ndarray | None) -> np.ndarray | None:
        return None if arr is None else np.ascontiguousarray(arr[keep])

    position = sel(piece.position)
    assert position is not None
    return piece.replace(
        t_ns=piece.t_ns[keep],
        position=position,
        velocity=sel(piece.velocity),
        acceleration=sel(piece.acceleration),
        effort=sel(piece.effort),
    )
