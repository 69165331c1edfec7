"""Decoding `sensor_msgs/msg/JointState` CDR payloads, fast.

Two decoders give identical arrays (a test checks it):

- `parse_jointstate` walks one payload with `struct` (XCDR1, little or big endian). It handles any
  frame_id, any names in any order and empty arrays. It is the per-message fallback.
- `decode_jointstates` decodes a whole batch with numpy. Payloads are grouped by length; inside a
  group, every payload whose *layout bytes* equal those of a reference payload (the encapsulation
  kind, everything from the end of the stamp up to the position data — frame_id, the name list,
  the position count — and the velocity and effort counts) has its stamp and float64 arrays at the
  same offsets, so the whole group is read with one strided view. Payloads that match no reference
  go through `parse_jointstate`, and payloads it cannot read (parameter-list CDR, malformed data)
  go to the caller's generic decoder.

CDR layout (ros2/rosbag2 `message_definition_encoding.md`, Fast DDS / Cyclone XCDR1): a 4-byte
encapsulation header (`00 01` = CDR_LE, `00 00` = CDR_BE), then fields aligned to their size
counted from byte 4: `int32 sec`, `uint32 nanosec`, `string frame_id` (uint32 length including the
NUL, bytes), `string[] name` (uint32 count, then per string a 4-aligned uint32 length and bytes),
and three `float64[]` sequences (4-aligned uint32 count, data 8-aligned).

Joints are matched to the robot **by name**: a message's own order and foreign joints (a
gripper's) do not matter. An array that is empty, or whose length differs from the name list, is
missing for that message (NaN), never zero.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

JOINTSTATE_TYPE = "sensor_msgs/msg/JointState"

JOINTSTATE_MSGDEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
"""The ros2msg schema text rosbag2 stores for JointState (top-level definition first)."""

_TOP_FIELDS = (
    ("header",),
    ("string[]", "name"),
    ("float64[]", "position"),
    ("float64[]", "velocity"),
    ("float64[]", "effort"),
)
_HEADER_TYPES = ("std_msgs/Header", "std_msgs/msg/Header", "Header")
_NS = 1_000_000_000


_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


class CdrError(ValueError):
    """A payload this module cannot decode (unsupported encapsulation or malformed data)."""


def _definition_fields(text: str) -> list[tuple[str, str]]:
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in line:  # constants are not fields
            continue
        fields.append((parts[0], parts[1]))
    return fields


def jointstate_schema_is_standard(encoding: str, data: bytes | str) -> bool:
    """True when a stored schema is the standard ROS 2 JointState layout the fast path assumes.

    Only `ros2msg` text can be checked field by field; a `ros2idl` schema of the standard type is
    accepted as standard (its IDL is generated from the same .msg).
    """
    if encoding == "ros2idl":
        return True
    if encoding != "ros2msg":
        return False
    text = data.decode("utf-8", "replace") if isinstance(data, bytes) else data
    sections = text.split("=" * 80)
    top = _definition_fields(sections[0])
    if len(top) != 5 or top[0][0] not in _HEADER_TYPES or top[0][1] != "header":
        return False
    if [f for f in top[1:]] != [f for f in _TOP_FIELDS[1:]]:
        return False
    for section in sections[1:]:
        lines = section.strip().splitlines()
        if not lines:
            continue
        head = lines[0].strip()
        if head.startswith("MSG:") and head.split()[-1] in _HEADER_TYPES:
            fields = _definition_fields("\n".join(lines[1:]))
            # ROS 1's Header starts with `uint32 seq`; ROS 2's is (stamp, frame_id).
            if [name for _, name in fields] != ["stamp", "frame_id"]:
                return False
    return True


@dataclass(frozen=True)
class JointStateMessage:
    """One decoded JointState.

    Attributes
    ----------
    stamp_ns : int
        `header.stamp` in nanoseconds (sec·1e9 + nanosec, exact).
    frame_id : str
    names : tuple of str
    position, velocity, effort : ndarray of float64, shape (k,) (k may be 0)
    """

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class _Layout:
    big_endian: bool
    names: tuple[str, ...]
    pos: tuple[int, int, int]  # (count offset, data offset, count)
    vel: tuple[int, int, int]
    eff: tuple[int, int, int]
    end: int


def _align(offset: int, size: int) -> int:
    rel = offset - 4
    return offset + (-rel) % size


def _parse_layout(payload: bytes | memoryview) -> tuple[int, str, _Layout]:
    """Walk one payload; return (stamp_ns, frame_id, layout). Raises CdrError."""
    n = len(payload)
    if n < 4 or payload[0] != 0 or payload[1] not in (0, 1):
        raise CdrError("not plain CDR (encapsulation header is not CDR_LE/CDR_BE)")
    big = payload[1] == 0
    e = ">" if big else "<"
    try:
        sec, nsec, flen = struct.unpack_from(e + "iII", payload, 4)
        off = 16
        if off + flen > n:
            raise CdrError("frame_id runs past the end of the payload")
        frame_id = bytes(payload[off : off + max(flen - 1, 0)]).decode("utf-8", "replace")
        off += flen
        off = _align(off, 4)
        (count,) = struct.unpack_from(e + "I", payload, off)
        off += 4
        if count > n:
            raise CdrError("name count larger than the payload")
        names = []
        for _ in range(count):
            off = _align(off, 4)
            (slen,) = struct.unpack_from(e + "I", payload, off)
            off += 4
            if off + slen > n:
                raise CdrError("a joint name runs past the end of the payload")
            names.append(bytes(payload[off : off + max(slen - 1, 0)]).decode("utf-8", "replace"))
            off += slen
        seqs = []
        for _ in range(3):
            off = _align(off, 4)
            cnt_off = off
            (cnt,) = struct.unpack_from(e + "I", payload, off)
            off += 4
            if cnt:
                off = _align(off, 8)
            data_off = off
            off += 8 * cnt
            if off > n:
                raise CdrError("a float64 array runs past the end of the payload")
            seqs.append((cnt_off, data_off, cnt))
    except struct.error as exc:
        raise CdrError(f"payload too short ({exc})") from None
    layout = _Layout(big, tuple(names), seqs[0], seqs[1], seqs[2], off)
    return sec * _NS + nsec, frame_id, layout


def parse_jointstate(payload: bytes | memoryview) -> JointStateMessage:
    """Decode one JointState CDR payload with `struct` (the per-message path).

    Raises
    ------
    CdrError
        The encapsulation is not plain CDR, or the payload is malformed.
    """
    stamp, frame_id, lay = _parse_layout(payload)
    dt = ">f8" if lay.big_endian else "<f8"

    def arr(seq: tuple[int, int, int]) -> np.ndarray:
        _, start, cnt = seq
        return np.frombuffer(payload, dtype=dt, count=cnt, offset=start).astype(np.float64)

    return JointStateMessage(stamp, frame_id, lay.names, arr(lay.pos), arr(lay.vel), arr(lay.eff))


@dataclass(frozen=True)
class JointStateBatch:
    """Decoded messages mapped onto the robot's joints.

    Attributes
    ----------
    stamp_ns : ndarray of int64, shape (m,)
        `header.stamp` of each message.
    position, velocity, effort : ndarray of float64, shape (m, n)
        Values in the robot's joint order; NaN where the message lacks the joint or the array.
    has_velocity, has_effort : ndarray of bool, shape (m,)
        The message carried a velocity / effort array matching its name list.
    n_joints : ndarray of int64, shape (m,)
        How many of the robot's joints the message names.
    names_seen : frozenset of str
        Every joint name in the batch (for error messages).
    n_vectorized, n_struct, n_generic : int
        Messages decoded by each path.
    """

    stamp_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    has_velocity: np.ndarray
    has_effort: np.ndarray
    n_joints: np.ndarray
    names_seen: frozenset[str]
    n_vectorized: int = 0
    n_struct: int = 0
    n_generic: int = 0


GenericDecoder = Callable[[bytes], JointStateMessage]
"""Decode one payload with the schema stored in the file (mcap_ros2 or rosbags)."""


class _Output:
    """Preallocated output of a batch and the name → robot-column maps, cached per name list."""

    def __init__(self, m: int, joint_names: Sequence[str]) -> None:
        n = len(joint_names)
        self.index = {name: j for j, name in enumerate(joint_names)}
        self.stamp = np.zeros(m, dtype=np.int64)
        self.pos = np.full((m, n), np.nan)
        self.vel = np.full((m, n), np.nan)
        self.eff = np.full((m, n), np.nan)
        self.has_vel = np.zeros(m, dtype=bool)
        self.has_eff = np.zeros(m, dtype=bool)
        self.n_joints = np.zeros(m, dtype=np.int64)
        self.names_seen: set[str] = set()
        self._maps: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def columns(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(message indices, robot columns) of the robot joints a name list contains."""
        hit = self._maps.get(names)
        if hit is None:
            self.names_seen.update(names)
            src, dst = [], []
            taken: set[int] = set()
            for k, name in enumerate(names):
                j = self.index.get(name)
                if j is not None and j not in taken:  # a repeated name: the first one counts
                    taken.add(j)
                    src.append(k)
                    dst.append(j)
            hit = (np.array(src, dtype=np.intp), np.array(dst, dtype=np.intp))
            self._maps[names] = hit
        return hit

    def put_message(self, row: int, msg: JointStateMessage) -> None:
        src, dst = self.columns(msg.names)
        k = len(msg.names)
        if not _INT64_MIN <= msg.stamp_ns <= _INT64_MAX:
            raise CdrError(f"header.stamp of {msg.stamp_ns} ns is beyond int64 nanoseconds (year 2262)")
        self.stamp[row] = msg.stamp_ns
        self.n_joints[row] = len(dst)
        if msg.position.shape[0] == k:
            self.pos[row, dst] = msg.position[src]
        if msg.velocity.shape[0] == k and k:
            self.vel[row, dst] = msg.velocity[src]
            self.has_vel[row] = True
        if msg.effort.shape[0] == k and k:
            self.eff[row, dst] = msg.effort[src]
            self.has_eff[row] = True


def _layout_columns(lay: _Layout) -> np.ndarray:
    """Byte offsets that fix a payload's layout (everything but the stamp and the float data)."""
    cols = [np.arange(0, 2), np.arange(12, lay.pos[1])]
    for cnt_off, _, _ in (lay.vel, lay.eff):
        cols.append(np.arange(cnt_off, cnt_off + 4))
    return np.concatenate(cols)


def _view(raw: np.ndarray, start: int, count: int, dtype: str) -> np.ndarray:
    width = np.dtype(dtype).itemsize
    block = np.ascontiguousarray(raw[:, start : start + width * count])
    return block.view(dtype).reshape(raw.shape[0], count)


def _decode_group(raw: np.ndarray, rows: np.ndarray, lay: _Layout, out: _Output) -> None:
    """Vectorized decode of payloads `raw` (m, L) that share layout `lay`, into output `rows`."""
    big = lay.big_endian
    i4, u4, f8 = (">i4", ">u4", ">f8") if big else ("<i4", "<u4", "<f8")
    sec = _view(raw, 4, 1, i4)[:, 0].astype(np.int64)
    nsec = _view(raw, 8, 1, u4)[:, 0].astype(np.int64)
    out.stamp[rows] = sec * _NS + nsec
    k = len(lay.names)
    src, dst = out.columns(lay.names)
    out.n_joints[rows] = len(dst)
    sel = np.ix_(rows, dst)
    for (_, start, cnt), target, flag in (
        (lay.pos, out.pos, None),
        (lay.vel, out.vel, out.has_vel),
        (lay.eff, out.eff, out.has_eff),
    ):
        if cnt != k or cnt == 0:
            continue
        if flag is not None:
            flag[rows] = True
        if len(dst):
            target[sel] = _view(raw, start, cnt, f8)[:, src]


def _gather(buf: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """Copy equal-length payloads into an (m, length) array.

    Payloads of one MCAP chunk follow each other at a fixed stride, so each run of equally spaced
    starts is read as one strided view (a memcpy) instead of a per-byte fancy index.
    """
    m = starts.shape[0]
    if m == 0:
        return np.zeros((0, length), dtype=np.uint8)
    d = np.diff(starts)
    breaks = np.flatnonzero(d[1:] != d[:-1]) + 1 if m > 2 else np.zeros(0, dtype=np.intp)
    edges = np.concatenate(([0], breaks + 1, [m])) if m > 2 else np.array([0, m])
    if edges.shape[0] > 2 + m // 16:  # interleaved publishers: short runs, one fancy index is cheaper
        return buf[starts[:, None] + np.arange(length)]
    parts = []
    a = 0
    for b in edges[1:]:
        b = int(b)
        if b <= a:
            continue
        stride = int(starts[a + 1] - starts[a]) if b - a > 1 else length
        if stride < length or int(starts[b - 1]) + length > buf.shape[0]:
            parts.append(buf[starts[a:b][:, None] + np.arange(length)])
        else:
            parts.append(
                np.lib.stride_tricks.as_strided(
                    buf[int(starts[a]) :], shape=(b - a, length), strides=(stride, 1), writeable=False
                )
            )
        a = b
    return np.concatenate(parts) if len(parts) > 1 else np.array(parts[0])


_MAX_LAYOUTS_PER_LENGTH = 8


def _reference_layout(payload: np.ndarray, length: np.integer) -> _Layout | None:
    """The layout of a payload to match others against; None when it has none to share."""
    try:
        _, _, lay = _parse_layout(payload.tobytes())
    except CdrError:
        return None
    if lay.end > length:  # cannot happen for a parsed payload; guard the views
        return None
    return lay


class _BatchDecoder:
    """The payloads of one batch → rows of an `_Output`, each by the fastest decoder that reads it
    (one strided view per layout, else `parse_jointstate`, else the generic decoder), counted."""

    def __init__(
        self,
        buf: np.ndarray,
        starts: np.ndarray,
        lengths: np.ndarray,
        joint_names: Sequence[str],
        generic: GenericDecoder | None,
        vectorized: bool,
    ) -> None:
        self.buf, self.starts, self.lengths = buf, starts, lengths
        self.generic, self.vectorized = generic, vectorized
        self.out = _Output(starts.shape[0], joint_names)
        self.counts = {"vectorized": 0, "struct": 0, "generic": 0}

    def one(self, row: int) -> None:
        """Decode payload `row` on its own: `parse_jointstate` (when vectorized), else generic."""
        payload = self.buf[self.starts[row] : self.starts[row] + self.lengths[row]].tobytes()
        generic = self.generic
        if self.vectorized:
            try:
                self.out.put_message(row, parse_jointstate(payload))
                self.counts["struct"] += 1
                return
            except CdrError:
                if generic is None:
                    raise CdrError(
                        f"message {row} of the batch is not a readable JointState payload"
                    ) from None
        if generic is None:
            raise CdrError("no generic decoder given")
        try:
            msg = generic(payload)
        except CdrError:
            raise  # says what is wrong with the message (a field-path decoder's own checks)
        except Exception as exc:  # the generic decoders raise many types on bad bytes
            raise CdrError(f"message {row} of the batch cannot be decoded ({type(exc).__name__})") from None
        self.out.put_message(row, msg)
        self.counts["generic"] += 1

    def length_group(self, length: np.integer) -> None:
        """Decode the payloads of one length: by layout groups, the rest one by one."""
        group = np.flatnonzero(self.lengths == length)
        if length < 4:
            for row in group:
                self.one(int(row))
            return
        raw = _gather(self.buf, self.starts[group], int(length))
        pending = np.arange(group.shape[0])
        layouts = 0
        while pending.shape[0] and layouts < _MAX_LAYOUTS_PER_LENGTH:
            ref = int(pending[0])
            lay = _reference_layout(raw[ref], length)
            if lay is None:
                self.one(int(group[ref]))
                pending = pending[1:]
                continue
            layouts += 1
            cols = _layout_columns(lay)
            match = (raw[np.ix_(pending, cols)] == raw[ref, cols]).all(axis=1)
            hit = pending[match]
            _decode_group(raw[hit], group[hit], lay, self.out)
            self.counts["vectorized"] += int(hit.shape[0])
            pending = pending[~match]
        for idx in pending:
            self.one(int(group[idx]))

    def result(self) -> JointStateBatch:
        out, counts = self.out, self.counts
        return JointStateBatch(
            stamp_ns=out.stamp,
            position=out.pos,
            velocity=out.vel,
            effort=out.eff,
            has_velocity=out.has_vel,
            has_effort=out.has_eff,
            n_joints=out.n_joints,
            names_seen=frozenset(out.names_seen),
            n_vectorized=counts["vectorized"],
            n_struct=counts["struct"],
            n_generic=counts["generic"],
        )


def decode_jointstates(
    buffer: np.ndarray | bytes,
    starts: np.ndarray,
    lengths: np.ndarray,
    joint_names: Sequence[str],
    *,
    generic: GenericDecoder | None = None,
    vectorized: bool = True,
) -> JointStateBatch:
    """Decode many JointState payloads stored in one buffer.

    Parameters
    ----------
    buffer : bytes or ndarray of uint8
        Holds the payloads (e.g. a decompressed MCAP chunk).
    starts, lengths : ndarray of int, shape (m,)
        Offset and length of each payload in `buffer`.
    joint_names : sequence of str, length n
        The robot's joints; output columns follow this order.
    generic : callable, optional
        Decoder for payloads the CDR parsers cannot read (e.g. parameter-list CDR); without
        it such payloads raise `CdrError`.
    vectorized : bool
        False decodes every payload with `generic` (the reference path used by tests and the
        benchmark); `generic` is then required.

    Returns
    -------
    JointStateBatch

    Raises
    ------
    CdrError
        A payload no decoder can read; the message says which (its index in the batch).
    """
    buf = (
        np.frombuffer(buffer, dtype=np.uint8)
        if isinstance(buffer, bytes | bytearray | memoryview)
        else buffer
    )
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    decoder = _BatchDecoder(buf, starts, lengths, joint_names, generic, vectorized)
    if not vectorized:
        for row in range(starts.shape[0]):
            decoder.one(row)
    else:
        for length in np.unique(lengths):
            decoder.length_group(length)
    return decoder.result()


def concat_payloads(payloads: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Join separate payloads into (buffer, starts, lengths) for `decode_jointstates`."""
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    starts = np.zeros_like(lengths)
    if lengths.shape[0]:
        np.cumsum(lengths[:-1], out=starts[1:])
    return np.frombuffer(b"".join(payloads), dtype=np.uint8), starts, lengths
