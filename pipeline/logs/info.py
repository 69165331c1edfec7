"""`dynid info`: what a log holds, before anything is identified from it (like ``ros2 bag info``).

For one log (CSV, Parquet, MCAP, rosbag2, .db3, ROS 1 .bag): its topics and types (bags) or
columns (CSV), the joints read, the duration, the sampling rate and its jitter, gaps, which of
position / velocity / acceleration / effort are present, the *static* stretches (the robot at
rest: nothing to learn about inertia or friction there), the *saturated* stretches (an effort
stuck at its extreme value: a clipped or limited drive, whose torque is not the model's) and a
suggested ``--window`` that drops a static start and end.

Joints: the robot's when a robot file is given; else the log's own (a JointState's names, the
``q_<joint>``/``q{i}``/``actual_q_{i0}`` columns of a CSV). Everything is computed in one streamed
pass with memory independent of the log's length (per-block summaries of `BLOCK_S`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.suggest import did_you_mean
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.csv_reader import SIGNAL_CANDIDATES, _sniff_delimiter
from dynid.pipeline.logs.ingest import iter_log_chunks, log_format
from dynid.pipeline.logs.log import Log

BLOCK_S = 0.25
"""Static detection works on blocks of this length."""
STATIC_TOL_RAD = 2e-3
"""A block is static when no joint's position spans more than this (rad or m) within it."""
STATIC_MIN_S = 1.0
"""Shortest static segment reported."""
GAP_FACTOR = 3.0
"""A step longer than this many median periods is a gap."""
SATURATION_MIN_SAMPLES = 10
"""Shortest run of an effort held at its extreme value that counts as saturation."""
SATURATION_LEVEL = 0.95
"""A held effort counts as saturated when |τ| ≥ this fraction of the joint's peak |τ|."""
_MAX_LISTED = 20


@dataclass(frozen=True)
class Span:
    """A time span [start_s, end_s] in seconds from the log's first sample."""

    start_s: float
    end_s: float
    joint: str | None = None
    value: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"start_s": self.start_s, "end_s": self.end_s}
        if self.joint is not None:
            out["joint"] = self.joint
            out["value"] = self.value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Span:
        value = data.get("value")
        return cls(
            float(data["start_s"]),
            float(data["end_s"]),
            None if data.get("joint") is None else str(data["joint"]),
            None if value is None else float(value),
        )


@dataclass(frozen=True)
class StretchSummary:
    """The static and saturated stretches of one log (`StretchFinder`), and the window that
    drops a static start and end (None: nothing to drop)."""

    static: tuple[Span, ...] = ()
    saturated: tuple[Span, ...] = ()
    suggested_window: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "static": [g.to_dict() for g in self.static],
            "saturated": [g.to_dict() for g in self.saturated],
            "suggested_window": self.suggested_window,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StretchSummary:
        suggested = data.get("suggested_window")
        return cls(
            tuple(Span.from_dict(g) for g in data.get("static") or ()),
            tuple(Span.from_dict(g) for g in data.get("saturated") or ()),
            None if suggested is None else str(suggested),
        )


@dataclass(frozen=True)
class LogInfo:
    """What `log_info` found. Times in s from the first sample unless named `_ns`."""

    path: str
    format: str
    topics: list[dict[str, Any]]
    columns: list[str]
    joint_names: tuple[str, ...]
    n_samples: int
    t_first_ns: int
    duration_s: float
    rate_hz: float
    jitter_s: float
    max_step_s: float
    gaps: list[Span]
    n_gaps: int
    signals: dict[str, bool]
    effort_kind: str
    static: list[Span]
    saturated: list[Span]
    suggested_window: str | None
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "format": self.format,
            "topics": self.topics,
            "columns": self.columns,
            "joint_names": list(self.joint_names),
            "n_samples": self.n_samples,
            "t_first_ns": self.t_first_ns,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "jitter_s": self.jitter_s,
            "max_step_s": self.max_step_s,
            "n_gaps": self.n_gaps,
            "gaps": [g.to_dict() for g in self.gaps],
            "signals": self.signals,
            "effort_kind": self.effort_kind,
            "static": [s.to_dict() for s in self.static],
            "saturated": [s.to_dict() for s in self.saturated],
            "suggested_window": self.suggested_window,
            "warnings": self.warnings,
        }


# --------------------------------------------------------------------------- what the file holds


def _bag_topics(path: Path, fmt: str) -> tuple[list[dict[str, Any]], Any]:
    from dynid.pipeline.logs.bag_reader import _bag_directory, _McapSource, _RosbagsSource
    from dynid.pipeline.logs.ros1 import Ros1Source

    if fmt == "mcap":
        source: Any = _McapSource(path, [path])
    elif fmt == "rosbag2":
        source = _bag_directory(path)
    elif fmt == "ros1":
        source = Ros1Source(path)
    else:
        source = _RosbagsSource(path)
    topics = [
        {"topic": t, "type": info.msgtype, "messages": source.topic_count(t)}
        for t, info in sorted(source.topics().items())
    ]
    return topics, source


def _bag_joint_names(source: Any, topic: dict[str, Any], config: IngestConfig, path: Path) -> tuple[str, ...]:
    """The joint names of the first message of a topic."""
    from dynid.pipeline.logs.fields import FieldDecoder, deserializer_for, uses_fields

    info = source.topics()[topic["topic"]]
    kind = getattr(source, "kind", "mcap" if hasattr(source, "files") and source.files else "rosbags")
    if uses_fields(info.msgtype, config.field_paths):
        deserialize = source.deserializer(info) if kind == "ros1" else deserializer_for(info, kind, path)
        decode: Any = FieldDecoder(deserialize, info.msgtype, config.field_paths, ())
    else:
        decode = source.generic(info)
    for batch in source.batches(info.topic, 16):
        for k in range(batch.starts.shape[0]):
            payload = batch.buffer[batch.starts[k] : batch.starts[k] + batch.lengths[k]].tobytes()
            try:
                names = decode(payload).names
            except Exception:  # a message the field paths do not fit: the real read says why
                continue
            if names:
                return tuple(names)
        break
    raise LogFormatError(
        f"no message on {info.topic} names its joints",
        path=path,
        hint="Name the joints' field with --name-field PATH",
    )


def _pick_topic(topics: list[dict[str, Any]], config: IngestConfig, path: Path) -> dict[str, Any]:
    from dynid.pipeline.logs.cdr import JOINTSTATE_TYPE
    from dynid.pipeline.logs.fields import DYNAMIC_JOINT_STATE

    if config.topic is not None:
        for t in topics:
            if t["topic"] == config.topic:
                return t
        names = [t["topic"] for t in topics]
        suggestion = did_you_mean(config.topic, names)
        raise LogFormatError(
            f"no topic {config.topic!r} in the bag (topics: {', '.join(names) or 'none'})",
            path=path,
            hint=f"{suggestion[:1].upper()}{suggestion[1:]} Pick it with --topic"
            if suggestion
            else "Pick one with --topic",
        )
    joint = [t for t in topics if t["type"] in (JOINTSTATE_TYPE, DYNAMIC_JOINT_STATE)]
    js = [t for t in joint if t["type"] == JOINTSTATE_TYPE] or joint
    if len(js) == 1:
        return js[0]
    raise LogFormatError(
        "choose the topic to describe with --topic"
        if js
        else "no JointState topic in the bag: name one with --topic and its fields with --position-field",
        path=path,
        hint=f"Topics: {', '.join(t['topic'] + ' (' + t['type'] + ')' for t in topics) or 'none'}",
    )


def _csv_joints(path: Path, config: IngestConfig) -> tuple[tuple[str, ...], IngestConfig, list[str]]:
    """Joint names and a position pattern from a CSV header (or --columns)."""
    import pandas as pd

    sep, _ = _sniff_delimiter(path, config.delimiter, config.decimal)
    if config.columns is not None:
        columns = list(config.columns)
    else:
        columns = [
            str(c).strip()
            for c in pd.read_csv(path, sep=sep, nrows=0, engine="c", encoding="utf-8-sig").columns
        ]
    if config.position is not None:
        patterns: Sequence[str] = (config.position,)
    else:
        patterns = SIGNAL_CANDIDATES["position"]
    best: tuple[int, str, tuple[str, ...]] | None = None
    for pattern in patterns:
        regex = (
            re.escape(pattern)
            .replace(r"\{joint\}", "(.+)")
            .replace(r"\{i0\}", r"(\d+)")
            .replace(r"\{i\}", r"(\d+)")
        )
        hits = [m for c in columns if (m := re.fullmatch(regex, c))]
        if not hits:
            continue
        if "{joint}" in pattern:
            names = tuple(m.group(1) for m in hits)
        else:
            idx = sorted(int(m.group(1)) for m in hits)
            base = 0 if "{i0}" in pattern else 1
            if idx != list(range(base, base + len(idx))):
                continue
            names = tuple(f"joint{k + 1}" for k in range(len(idx)))
        if best is None or len(names) > best[0]:
            best = (len(names), pattern, names)
    if best is None:
        raise LogFormatError(
            "no position columns found (q_<joint>, q{i}, actual_q_{i0}, …)",
            path=path,
            hint="Map the position columns with --position PATTERN (e.g. 'q{i}', 'pos_{joint}')",
        )
    _, pattern, names = best
    from dataclasses import replace

    cfg = config if "{joint}" in pattern and config.position is None else replace(config, position=pattern)
    return names, cfg, columns


# --------------------------------------------------------------------------- streamed statistics


class StretchFinder:
    """Streamed statistics of a log's pieces: rate, gaps, static and saturated stretches."""

    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self.joint_names = joint_names
        self.n = 0
        self.t_first: int | None = None
        self.t_last: int | None = None
        self.median_dt: float | None = None
        self.sum_dt = 0.0
        self.sum_dt2 = 0.0
        self.n_dt = 0
        self.max_dt = 0
        self.gaps: list[Span] = []
        self.n_gaps = 0
        self.signals: dict[str, bool] = {}
        self.block_ns: int | None = None
        self.blocks: list[tuple[float, float, bool]] = []  # (start_s, end_s, static)
        self.carry: Log | None = None
        self.peak = np.zeros(len(joint_names))
        self.runs: list[tuple[int, float, float, float]] = []  # (joint, start_s, end_s, value)
        self.open_runs: dict[
            int, tuple[float, int, int, int]
        ] = {}  # joint -> (value, start_ns, count, last_ns)

    def add(self, piece: Log) -> None:
        if piece.n_samples == 0:
            return
        t = piece.t_ns
        if self.t_first is None:
            self.t_first = int(t[0])
            self.signals = {
                "position": True,
                "velocity": piece.velocity is not None,
                "acceleration": piece.acceleration is not None,
                "effort": piece.effort is not None,
            }
            if t.shape[0] > 1:
                self.median_dt = float(np.median(np.diff(t)))
                self.block_ns = max(int(BLOCK_S * 1e9), int(2 * self.median_dt))
        full = t if self.t_last is None else np.concatenate(([self.t_last], t))
        dt = np.diff(full).astype(np.float64)
        if dt.shape[0]:
            self.sum_dt += float(dt.sum())
            self.sum_dt2 += float((dt * dt).sum())
            self.n_dt += dt.shape[0]
            self.max_dt = max(self.max_dt, int(dt.max()))
            if self.median_dt:
                big = np.flatnonzero(dt > GAP_FACTOR * self.median_dt)
                self.n_gaps += big.shape[0]
                for k in big[: max(0, _MAX_LISTED - len(self.gaps))]:
                    self.gaps.append(Span(self._s(int(full[k])), self._s(int(full[k + 1]))))
        self.t_last = int(t[-1])
        self.n += piece.n_samples
        self._blocks(piece)
        if piece.effort is not None:
            self._saturation(piece)

    def _s(self, t_ns: int) -> float:
        assert self.t_first is not None
        return (t_ns - self.t_first) * 1e-9

    def _blocks(self, piece: Log) -> None:
        if self.block_ns is None:
            return
        if self.carry is not None:
            piece = Log(
                t_ns=np.concatenate([self.carry.t_ns, piece.t_ns]),
                joint_names=piece.joint_names,
                position=np.concatenate([self.carry.position, piece.position]),
            )
        assert self.t_first is not None
        idx = (piece.t_ns - self.t_first) // self.block_ns
        last = int(idx[-1])
        done = idx < last
        if done.any():
            k_end = int(np.flatnonzero(done)[-1]) + 1
            ids = idx[:k_end]
            starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
            q = piece.position[:k_end]
            span = np.maximum.reduceat(q, starts, axis=0) - np.minimum.reduceat(q, starts, axis=0)
            static = np.asarray((span <= STATIC_TOL_RAD).all(axis=1))  # an array: the stub says bool too
            for s, st in zip(starts, static, strict=True):
                b = int(ids[s])
                self.blocks.append((b * self.block_ns * 1e-9, (b + 1) * self.block_ns * 1e-9, bool(st)))
        rest = ~done
        self.carry = Log(t_ns=piece.t_ns[rest], joint_names=piece.joint_names, position=piece.position[rest])

    def _saturation(self, piece: Log) -> None:
        eff = piece.effort
        assert eff is not None
        t = piece.t_ns
        self.peak = np.maximum(self.peak, np.abs(eff).max(axis=0))
        for j in range(eff.shape[1]):
            x = eff[:, j]
            bounds = np.r_[np.flatnonzero(np.r_[True, x[1:] != x[:-1]]), x.shape[0]]
            starts, ends = bounds[:-1], bounds[1:]
            # The first run may continue the one left open by the previous piece.
            value = float(x[0])
            run = self.open_runs.get(j)
            if run is not None and run[0] == value:
                self.open_runs[j] = (value, run[1], run[2] + int(ends[0]), int(t[ends[0] - 1]))
            else:
                self._close(j)
                self.open_runs[j] = (value, int(t[0]), int(ends[0]), int(t[ends[0] - 1]))
            if starts.shape[0] == 1:
                continue
            self._close(j)
            inner = np.arange(1, starts.shape[0] - 1)
            long = inner[(ends[inner] - starts[inner]) >= SATURATION_MIN_SAMPLES]
            long = long[x[starts[long]] != 0.0]
            for k in long[:1000]:  # held values only (not per sample)
                self.runs.append(
                    (j, self._s(int(t[starts[k]])), self._s(int(t[ends[k] - 1])), float(x[starts[k]]))
                )
            k = starts.shape[0] - 1
            self.open_runs[j] = (float(x[starts[k]]), int(t[starts[k]]), int(ends[k] - starts[k]), int(t[-1]))
            self._trim()

    def _close(self, j: int) -> None:
        run = self.open_runs.pop(j, None)
        if run is not None and run[2] >= SATURATION_MIN_SAMPLES and run[0] != 0.0:
            self.runs.append((j, self._s(run[1]), self._s(run[3]), run[0]))
            self._trim()

    def _trim(self) -> None:
        if len(self.runs) > 50_000:  # keep the largest held values only: memory stays bounded
            self.runs.sort(key=lambda r: -abs(r[3]))
            del self.runs[10_000:]

    def finish(self) -> None:
        if self.carry is not None and self.carry.n_samples and self.block_ns is not None:
            q = self.carry.position
            assert self.t_first is not None
            b = int((self.carry.t_ns[0] - self.t_first) // self.block_ns)
            static = bool(((q.max(axis=0) - q.min(axis=0)) <= STATIC_TOL_RAD).all())
            self.blocks.append((b * self.block_ns * 1e-9, self._s(int(self.carry.t_ns[-1])), static))
        for j in list(self.open_runs):
            self._close(j)

    def static_stretches(self) -> list[Span]:
        out: list[Span] = []
        cur: list[float] | None = None
        for start, end, static in self.blocks:
            if static and cur is not None and abs(cur[1] - start) < 1e-9:
                cur[1] = end
            elif static:
                if cur is not None:
                    out.append(Span(cur[0], cur[1]))
                cur = [start, end]
            elif cur is not None:
                out.append(Span(cur[0], cur[1]))
                cur = None
        if cur is not None:
            out.append(Span(cur[0], cur[1]))
        duration = self._s(self.t_last) if self.t_last is not None else 0.0
        return [
            Span(max(0.0, s.start_s), min(duration, s.end_s))
            for s in out
            if s.end_s - s.start_s >= STATIC_MIN_S
        ]

    def saturated_stretches(self) -> list[Span]:
        out = [
            Span(s, e, self.joint_names[j], v)
            for j, s, e, v in self.runs
            if self.peak[j] > 0 and abs(v) >= SATURATION_LEVEL * self.peak[j]
        ]
        return sorted(out, key=lambda g: (g.start_s, g.joint or ""))

    def summary(self) -> StretchSummary:
        """The static and saturated stretches (times in s from the first sample seen)."""
        duration = self._s(self.t_last) if self.t_last is not None else 0.0
        static = self.static_stretches()
        return StretchSummary(
            tuple(static), tuple(self.saturated_stretches()[:_MAX_LISTED]), _suggest(static, duration)
        )


def _suggest(static: list[Span], duration: float) -> str | None:
    if not static or duration <= 0:
        return None
    start, end = 0.0, duration
    eps = 1e-6 + BLOCK_S
    if static[0].start_s <= eps:
        start = static[0].end_s
    if static[-1].end_s >= duration - eps and static[-1].start_s > start:
        end = static[-1].start_s
    if (start == 0.0 and end == duration) or end <= start:
        return None
    return f"{start:.6g}:{end:.6g}"


def _describe_layout(
    path: Path, fmt: str, joint_names: Sequence[str] | None, config: IngestConfig
) -> tuple[list[dict[str, Any]], list[str], Sequence[str], IngestConfig]:
    """What the file holds before it is read: (topics of a bag, columns of a table, the joints
    (the log's own when `joint_names` is None), the config with the topic described)."""
    topics: list[dict[str, Any]] = []
    columns: list[str] = []
    source = None
    own_names = joint_names is None
    try:
        if fmt in ("mcap", "rosbag2", "db3", "ros1"):
            topics, source = _bag_topics(path, fmt)
            if joint_names is None:
                chosen = _pick_topic(topics, config, path)
                joint_names = _bag_joint_names(source, chosen, config, path)
                if config.topic is None:
                    from dataclasses import replace

                    config = replace(config, topic=chosen["topic"])
        elif fmt == "parquet":
            from dynid.pipeline.logs.parquet import _pyarrow

            _, pq = _pyarrow(path)
            columns = list(pq.read_schema(str(path)).names)
            if joint_names is None:
                joint_names = tuple(c[2:] for c in columns if c.startswith("q_"))
        elif joint_names is None:
            joint_names, config, columns = _csv_joints(path, config)
    finally:
        if source is not None and hasattr(source, "close"):
            source.close()
    if own_names and joint_names is not None:
        # The log's own names, shown as the robot's under --joint-map (the readers map them back).
        joint_names = config.joint_mapping.robot_names(joint_names)
    return topics, columns, joint_names, config


def log_info(
    path: str | Path, joint_names: Sequence[str] | None = None, config: IngestConfig | None = None
) -> LogInfo:
    """Describe one log (see the module docstring); streamed, memory flat in the log's length.

    Parameters
    ----------
    path : any log dynid reads
    joint_names : the robot's joints; None: the log's own
    config : the mapping options (topic, columns, field paths, time unit, …)

    Raises
    ------
    LogFormatError, SignalError
        As the readers do.
    """
    path = Path(path)
    fmt = log_format(path)
    topics, columns, joint_names, config = _describe_layout(path, fmt, joint_names, config or IngestConfig())
    names = tuple(joint_names)
    stats = StretchFinder(names)
    stream = iter_log_chunks(path, names, config, chunk_rows=200_000)
    for piece in stream:
        stats.add(piece)
    stats.finish()
    record = stream.document.get("read") or stream.document.get("ingest") or {}
    assert stats.t_first is not None
    assert stats.t_last is not None
    duration = (stats.t_last - stats.t_first) * 1e-9
    mean = stats.sum_dt / stats.n_dt if stats.n_dt else float("nan")
    jitter = (
        float(np.sqrt(max(stats.sum_dt2 / stats.n_dt - mean * mean, 0.0))) * 1e-9
        if stats.n_dt
        else float("nan")
    )
    static = stats.static_stretches()
    return LogInfo(
        path=str(path),
        format=fmt,
        topics=topics,
        columns=columns,
        joint_names=names,
        n_samples=stats.n,
        t_first_ns=stats.t_first,
        duration_s=duration,
        rate_hz=1e9 / stats.median_dt if stats.median_dt else float("nan"),
        jitter_s=jitter,
        max_step_s=stats.max_dt * 1e-9,
        gaps=stats.gaps,
        n_gaps=stats.n_gaps,
        signals=stats.signals,
        effort_kind=str(record.get("effort_kind", "torque")) if isinstance(record, dict) else "torque",
        static=static,
        saturated=stats.saturated_stretches()[:_MAX_LISTED],
        suggested_window=_suggest(static, duration),
        warnings=list(record.get("warnings", [])) if isinstance(record, dict) else [],
    )


def format_info(info: LogInfo) -> str:
    """The human-readable summary `dynid info` prints."""
    lines = [f"{info.path} ({info.format})"]
    for t in info.topics:
        lines.append(f"  topic {t['topic']}: {t['type']}, {t['messages']} messages")
    if info.columns:
        shown = ", ".join(info.columns[:12]) + (
            f", … ({len(info.columns)} in all)" if len(info.columns) > 12 else ""
        )
        lines.append(f"  columns: {shown}")
    lines.append(f"  joints ({len(info.joint_names)}): {', '.join(info.joint_names)}")
    present = [k for k, v in info.signals.items() if v]
    absent = [k for k, v in info.signals.items() if not v]
    lines.append(
        f"  signals: {', '.join(present)}"
        + (f" (absent: {', '.join(absent)})" if absent else "")
        + f"; effort = {info.effort_kind}"
    )
    lines.append(
        f"  {info.n_samples} samples, {info.duration_s:.6g} s, {info.rate_hz:.6g} Hz (median), "
        f"jitter {info.jitter_s * 1e3:.3g} ms (std), longest step {info.max_step_s * 1e3:.4g} ms"
    )
    lines.append(
        f"  gaps (> {GAP_FACTOR:g} periods): {info.n_gaps}"
        + "".join(f"\n    {g.start_s:.6g} s → {g.end_s:.6g} s" for g in info.gaps[:5])
    )
    lines.append(
        f"  static stretches (≥ {STATIC_MIN_S:g} s, every joint within {STATIC_TOL_RAD:g}): "
        f"{len(info.static)}" + "".join(f"\n    {s.start_s:.6g} s → {s.end_s:.6g} s" for s in info.static)
    )
    lines.append(
        f"  saturated efforts (held at ≥ {SATURATION_LEVEL:.0%} of peak for ≥ "
        f"{SATURATION_MIN_SAMPLES} samples): "
        f"{len(info.saturated)}"
        + "".join(
            f"\n    {s.joint}: {s.start_s:.6g} s → {s.end_s:.6g} s at {s.value:.6g}" for s in info.saturated
        )
    )
    if info.suggested_window:
        lines.append(f"  suggested: --window {info.suggested_window}")
    return "\n".join(lines)
