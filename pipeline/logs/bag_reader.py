"""Read `sensor_msgs/msg/JointState` from MCAP files and rosbag2 bags (directories, `.db3`).

Reading
-------
An MCAP file is read chunk by chunk. With a valid footer and summary, the chunk index says where
the chunks are and which hold the JointState channel (others, e.g. camera chunks, are skipped);
without one (a recorder killed mid-write, or an unchunked `fastwrite` file) the file is scanned
record by record and every *complete* chunk is used: a warning says how many messages were kept,
and the partly written last chunk is dropped. Every chunk's CRC is checked (the `mcap` package's
reader does not by default); a mismatch, or a chunk that cannot be decompressed, is an error
naming the byte offset. Chunk contents are walked with `struct` and the JointState payloads of a
whole batch are decoded at once by `pipeline/logs/cdr.py` (fixed layouts as numpy views;
per-message and schema-driven fallbacks).

A rosbag2 directory with MCAP storage (Iron and later) is read the same way, file by file; sqlite3
storage (`.db3`, Humble's default) and per-message compression go through `rosbags`.

A time window of an indexed file (one MCAP file with its chunk index) skips the chunks before it:
once the first piece is out (its first sample is the origin of relative windows), a bisection
over the chunks, decoding the stamps of a few, finds the first chunk whose latest stamp reaches a
second before the window (stamps, not the index's log times: a bag's clocks may differ).

Time and order
--------------
Sample time is `header.stamp` (the controller's update time); a zero stamp falls back to the MCAP
`log_time` (receive time), with a warning. Messages are sorted by stamp and repeated stamps are
dropped (the first one recorded is kept). Streaming (`chunk_rows` given) sorts within a reorder
window of `REORDER_WINDOW_NS` of stamps: a message more than that late is dropped with a warning.

Joints
------
Matched by name; foreign joints are ignored and messages naming none of the robot's joints (a
gripper's publisher on the same topic) are skipped. A robot joint that never appears is an error
naming it. Velocity or effort that no message fills completely is treated as absent: an info note
for velocity (empty arrays are how a JointState says "not measured"), a warning for effort (an
error with `require_effort`); one that is present but missing in some messages masks those samples.

Values
------
Absurd magnitudes and positions far outside the robot's joint limits (when given) are refused as
in `pipeline/logs/ingest.py` (`check_magnitudes`, `LimitChecker`), naming the joint and the time.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import logging
import struct
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.progress import track
from dynid.pipeline.common.suggest import did_you_mean, nearest, numbered_rename
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.cdr import (
    JOINTSTATE_TYPE,
    CdrError,
    GenericDecoder,
    JointStateBatch,
    JointStateMessage,
    concat_payloads,
    decode_jointstates,
    jointstate_schema_is_standard,
)
from dynid.pipeline.logs.checks import (
    LimitChecker,
    MaskTracker,
    check_magnitudes,
    convert_angles,
    log_warning,
    revolute_mask,
)
from dynid.pipeline.logs.config import DISABLED, MCAP_MAGIC, IngestConfig
from dynid.pipeline.logs.fields import (
    FieldDecoder,
    choose_topic,
    deserializer_for,
    effort_is_current,
    uses_fields,
)
from dynid.pipeline.logs.log import EffortKind, Log, LogStream, resolve_effort_kind
from dynid.pipeline.logs.mcap_writer import METADATA_NAME
from dynid.pipeline.logs.windows import WindowSpec, _seek_target_ns

logger = logging.getLogger("dynid.ingest")

REORDER_WINDOW_NS = 1_000_000_000
"""Streaming sorts stamps within this window (1 s, far above receive jitter of ms)."""

BATCH_MESSAGES = 65_536
"""Payloads decoded per vectorized batch."""

_SEEK_CHUNK_ROWS = 20_000
"""Samples per piece of a windowed `read_log` of an indexed MCAP file (read as a stream to seek;
the last piece may run this far past the window's end)."""

_HEAD_MESSAGES = 8_192
"""Messages read before a seek (their first piece fixes the origin of relative windows)."""

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQII")


@dataclass(frozen=True)
class ChannelInfo:
    """A topic as stored in the file."""

    topic: str
    msgtype: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


@dataclass
class RawBatch:
    """Undecoded payloads of one topic: `buffer[starts[k] : starts[k] + lengths[k]]`, with log times."""

    buffer: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    log_time: np.ndarray


@dataclass
class _Collector:
    """Accumulates payload spans from several chunk buffers into batches."""

    limit: int = BATCH_MESSAGES
    bufs: list[bytes] = field(default_factory=list)
    starts: list[np.ndarray] = field(default_factory=list)
    lengths: list[np.ndarray] = field(default_factory=list)
    times: list[np.ndarray] = field(default_factory=list)
    offset: int = 0
    count: int = 0

    def add(
        self,
        data: bytes,
        starts: np.ndarray | Sequence[int],
        lengths: np.ndarray | Sequence[int],
        times: np.ndarray | Sequence[int],
    ) -> None:
        if not len(starts):
            return
        self.bufs.append(data)
        self.starts.append(np.asarray(starts, dtype=np.int64) + self.offset)
        self.lengths.append(np.asarray(lengths, dtype=np.int64))
        self.times.append(np.asarray(times, dtype=np.uint64).astype(np.int64))
        self.offset += len(data)
        self.count += len(starts)

    def full(self) -> bool:
        return self.count >= self.limit

    def take(self) -> RawBatch | None:
        if not self.count:
            return None
        batch = RawBatch(
            buffer=np.frombuffer(b"".join(self.bufs), dtype=np.uint8),
            starts=np.concatenate(self.starts),
            lengths=np.concatenate(self.lengths),
            log_time=np.concatenate(self.times),
        )
        self.bufs, self.starts, self.lengths, self.times = [], [], [], []
        self.offset = self.count = 0
        return batch


def _field(body: bytes, off: int) -> tuple[bytes, int]:
    """A uint32-length-prefixed field at `off` and the offset after it; struct.error if it runs past."""
    (ln,) = struct.unpack_from("<I", body, off)
    end = off + 4 + ln
    if end > len(body):
        raise struct.error(f"a field of {ln} bytes runs past the end of its record")
    return bytes(body[off + 4 : end]), end


def _read_schema(body: bytes) -> tuple[int, str, str, bytes]:
    (sid,) = struct.unpack_from("<H", body, 0)
    name, off = _field(body, 2)
    enc, off = _field(body, off)
    data, _ = _field(body, off)
    return sid, name.decode("utf-8", "replace"), enc.decode("utf-8", "replace"), data


def _read_channel(body: bytes) -> tuple[int, int, str, str]:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, off = _field(body, 4)
    enc, _ = _field(body, off)
    return cid, sid, topic.decode("utf-8", "replace"), enc.decode("utf-8", "replace")


def _read_metadata(body: bytes) -> tuple[str, dict[str, str]]:
    name, off = _field(body, 0)
    (total,) = struct.unpack_from("<I", body, off)
    off += 4
    end = off + total
    if end > len(body):
        raise struct.error(f"a map of {total} bytes runs past the end of its record")
    out: dict[str, str] = {}
    while off < end:
        key, off = _field(body, off)
        value, off = _field(body, off)
        out[key.decode("utf-8", "replace")] = value.decode("utf-8", "replace")
    if off != end:
        raise struct.error("the map's entries overrun its length")
    return name.decode("utf-8", "replace"), out


def _message_run(arr: np.ndarray, off: int, ln: int) -> tuple[int, np.ndarray]:
    """How many records from `off` are messages of the same channel and length (≥ 1), and their
    first 23 bytes (opcode, length, channel id, sequence, log_time) as an (k, 23) array."""
    stride = 9 + ln
    kmax = (arr.shape[0] - off) // stride
    rec = np.lib.stride_tricks.as_strided(arr[off:], shape=(kmax, 23), strides=(stride, 1), writeable=False)
    if kmax <= 1:
        return 1, rec[:1]
    # Same opcode, record length and channel id as the first record (bytes 0-10).
    same = (rec[:, :11] == rec[0, :11]).all(axis=1)
    k = kmax if same.all() else int(np.argmin(same))
    return k, rec[:k]


class McapFile:
    """One MCAP file: its channels, and the raw JointState payloads of a topic, chunk by chunk."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self.truncated = False
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self._channels: dict[int, tuple[int, str, str]] = {}  # id -> (schema id, topic, message encoding)
        self.metadata: dict[str, dict[str, str]] = {}
        self._chunk_offsets: list[tuple[int, int, set[int]]] | None = None
        self.n_messages: dict[int, int] = {}
        try:
            with open(self.path, "rb") as fh:
                if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise LogFormatError("not an MCAP file (bad magic bytes)", path=self.path)
        except OSError as exc:
            raise LogFormatError(f"cannot read the file ({exc.strerror})", path=self.path) from None
        if not self._load_summary():
            # No usable index: one scan for channels and counts, complete chunks only.
            for _ in self._scan(None, None):
                pass

    # ----------------------------------------------------------------- structure

    def _load_summary(self) -> bool:
        from mcap.reader import make_reader

        try:
            with open(self.path, "rb") as fh:
                summary = make_reader(fh, validate_crcs=True).get_summary()
                if summary is None or not summary.chunk_indexes:
                    return False
                metadata = {}
                for index in summary.metadata_indexes:
                    fh.seek(index.offset)
                    head = fh.read(9)
                    op, ln = _REC.unpack(head)
                    if op == _OP_METADATA:
                        name, values = _read_metadata(fh.read(ln))
                        metadata[name] = values
        except Exception:  # a truncated or damaged footer/summary: fall back to scanning
            return False
        self.schemas = {s.id: (s.name, s.encoding, bytes(s.data)) for s in summary.schemas.values()}
        self._channels = {c.id: (c.schema_id, c.topic, c.message_encoding) for c in summary.channels.values()}
        self.metadata = metadata
        if summary.statistics is not None:
            self.n_messages = dict(summary.statistics.channel_message_counts)
        self._chunk_offsets = [
            (ci.chunk_start_offset, ci.chunk_length, set(ci.message_index_offsets))
            for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        ]
        return True

    @property
    def channels(self) -> dict[str, ChannelInfo]:
        """Topic → channel info (the last channel of a topic wins; rosbag2 writes one)."""
        out = {}
        for _cid, (sid, topic, enc) in sorted(self._channels.items()):
            name, s_enc, data = self.schemas.get(sid, ("", "", b""))
            out[topic] = ChannelInfo(topic, name, s_enc, data, enc)
        return out

    def channel_ids(self, topic: str) -> set[int]:
        return {cid for cid, (_, t, _) in self._channels.items() if t == topic}

    # ----------------------------------------------------------------- records

    def _corrupt(self, offset: int, what: str) -> LogFormatError:
        return LogFormatError(
            f"the chunk at byte {offset} {what}: the file is corrupted",
            path=self.path,
            hint="Re-copy the file or re-record it; dynid does not guess around damaged data",
        )

    def _chunk_data(self, body: bytes, offset: int) -> bytes:
        """Decompress a Chunk record body and check its CRC."""
        try:
            _start, _end, usize, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
            comp = body[32 : 32 + clen].decode("ascii")
            (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
            data = body[40 + clen : 40 + clen + dlen]
            if len(data) != dlen:
                raise ValueError("record shorter than its declared data")
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            raise self._corrupt(offset, f"has a malformed header ({exc})") from None
        try:
            if comp == "zstd":
                import zstandard

                data = zstandard.decompress(data, max_output_size=usize)
            elif comp == "lz4":
                import lz4.frame

                data = lz4.frame.decompress(data)
            elif comp != "":
                raise LogFormatError(
                    f"the chunk at byte {offset} uses unsupported compression {comp!r}", path=self.path
                )
        except LogFormatError:
            raise
        except Exception as exc:  # zstd/lz4 raise their own error types on damaged frames
            raise self._corrupt(offset, f"cannot be decompressed ({type(exc).__name__})") from None
        if len(data) != usize:
            raise self._corrupt(offset, f"decompresses to {len(data)} bytes instead of {usize}")
        if crc != 0 and zlib.crc32(data) != crc:
            raise self._corrupt(offset, "fails its CRC check")
        return data

    def _walk(
        self, data: bytes, wanted: set[int] | None, offset: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Walk the records of a chunk: note schemas/channels, return wanted messages' spans.

        A chunk is mostly a run of equal-length messages of one channel; such runs are found and
        read with numpy (`_message_run`) instead of record by record.
        """
        starts: list[np.ndarray] = []
        lengths: list[np.ndarray] = []
        times: list[np.ndarray] = []
        arr = np.frombuffer(data, dtype=np.uint8)
        off, n = 0, len(data)
        rec_unpack, msg_unpack = _REC.unpack_from, _MSG.unpack_from
        counts = self.n_messages
        try:
            while off + 9 <= n:
                op, ln = rec_unpack(data, off)
                body = off + 9
                if op == _OP_MESSAGE and ln >= 22:
                    cid = msg_unpack(data, body)[0]
                    k, rec = _message_run(arr, off, ln)
                    if wanted is None:
                        counts[cid] = counts.get(cid, 0) + k
                    elif cid in wanted:
                        starts.append(off + 31 + (9 + ln) * np.arange(k, dtype=np.int64))
                        lengths.append(np.full(k, ln - 22, dtype=np.int64))
                        times.append(np.ascontiguousarray(rec[:, 15:23]).view("<u8").ravel().astype(np.int64))
                    off += k * (9 + ln)
                    continue
                if op == _OP_MESSAGE:
                    raise struct.error("message record shorter than its header")
                if op == _OP_SCHEMA:
                    sid, name, enc, sdata = _read_schema(data[body : body + ln])
                    self.schemas[sid] = (name, enc, sdata)
                elif op == _OP_CHANNEL:
                    cid, sid, topic, enc = _read_channel(data[body : body + ln])
                    self._channels[cid] = (sid, topic, enc)
                off = body + ln
        except struct.error:
            raise self._corrupt(offset, "holds a malformed record") from None
        if off != n:
            raise self._corrupt(offset, "holds a malformed record")
        empty = np.zeros(0, dtype=np.int64)

        def cat(parts: list[np.ndarray]) -> np.ndarray:
            return np.concatenate(parts) if parts else empty

        return cat(starts), cat(lengths), cat(times)

    def _scan(self, wanted: set[int] | None, collector: _Collector | None) -> Iterator[RawBatch]:
        """Linear scan of the whole file (no usable index); stops cleanly at a truncation."""
        size = self.path.stat().st_size
        kept = 0
        with open(self.path, "rb", buffering=1 << 20) as fh:
            fh.seek(len(MCAP_MAGIC))
            pos = len(MCAP_MAGIC)
            complete = False
            while True:
                head = fh.read(9)
                if len(head) < 9:
                    break
                op, ln = _REC.unpack(head)
                if pos + 9 + ln > size:
                    break
                body = fh.read(ln)
                if op == _OP_CHUNK:
                    data = self._chunk_data(body, pos)
                    spans = self._walk(data, wanted, pos)
                    if collector is not None:
                        collector.add(data, *spans)
                        kept += len(spans[0])
                        if collector.full():
                            batch = collector.take()
                            assert batch is not None
                            yield batch
                elif op == _OP_MESSAGE:
                    try:
                        cid, _seq, log_time, _pub = _MSG.unpack_from(body, 0)
                    except struct.error:
                        break
                    if wanted is None:
                        self.n_messages[cid] = self.n_messages.get(cid, 0) + 1
                    elif cid in wanted and collector is not None:
                        collector.add(body, [22], [ln - 22], [log_time])
                        kept += 1
                        if collector.full():
                            batch = collector.take()
                            assert batch is not None
                            yield batch
                elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_METADATA):
                    self._top_level_record(op, body, pos)
                elif op in (_OP_DATA_END, _OP_FOOTER):
                    complete = True
                    break
                pos += 9 + ln
            self.truncated = not complete
        if collector is not None:
            batch = collector.take()
            if batch is not None:
                yield batch
            if self.truncated:
                # Only recorded: iter_bag logs the file's warnings once, with the others.
                self.warnings.append(
                    f"{self.path}: the file is truncated (no end of data); kept the {kept} messages of the "
                    "complete chunks, the partly written rest is lost"
                )

    def _top_level_record(self, op: int, body: bytes, pos: int) -> None:
        """Note a Schema, Channel or Metadata record met outside chunks by the linear scan."""
        kind = {_OP_SCHEMA: "Schema", _OP_CHANNEL: "Channel", _OP_METADATA: "Metadata"}[op]
        try:
            if op == _OP_SCHEMA:
                sid, name, enc, sdata = _read_schema(body)
                self.schemas[sid] = (name, enc, sdata)
            elif op == _OP_CHANNEL:
                cid, sid, topic, enc = _read_channel(body)
                self._channels[cid] = (sid, topic, enc)
            else:
                key, values = _read_metadata(body)
                self.metadata[key] = values
        except struct.error as exc:
            raise LogFormatError(
                f"the {kind} record at byte {pos} is malformed ({exc}): the file is corrupted",
                path=self.path,
                hint="Re-copy the file or re-record it; dynid does not guess around damaged data",
            ) from None

    def batches(
        self, topic: str, limit: int = BATCH_MESSAGES, seek: _ChunkSeek | None = None
    ) -> Iterator[RawBatch]:
        """Raw payload batches of `topic` (about `limit` messages each), in file order.

        `seek` (an indexed file only): the reader may set its ``to`` between batches, and the
        chunks before that one are not read.
        """
        wanted = self.channel_ids(topic)
        collector = _Collector(limit)
        if self._chunk_offsets is None:
            yield from self._scan(wanted, collector)
            return
        chunks = self._topic_chunks(wanted)
        size = self.path.stat().st_size
        if seek is not None:
            collector.limit = min(limit, seek.head)  # a short first batch: the reader seeks after it
        with open(self.path, "rb") as fh:
            k = 0
            while k < len(chunks):
                k = k if seek is None else max(k, seek.to)
                if k >= len(chunks):
                    break
                offset, length = chunks[k]
                data = self._read_chunk(fh, size, offset, length)
                collector.add(data, *self._walk(data, wanted, offset))
                k += 1
                if seek is not None:
                    seek.next = k
                if collector.full():
                    batch = collector.take()
                    assert batch is not None
                    collector.limit = limit
                    yield batch
        batch = collector.take()
        if batch is not None:
            yield batch

    def _topic_chunks(self, wanted: set[int]) -> list[tuple[int, int]]:
        """(offset, length) of the chunks that may hold the channels `wanted`, in file order."""
        assert self._chunk_offsets is not None
        return [(offset, length) for offset, length, ids in self._chunk_offsets if not ids or ids & wanted]

    def _read_chunk(self, fh: io.BufferedReader, size: int, offset: int, length: int) -> bytes:
        """The decompressed, CRC-checked data of the chunk the index puts at `offset`."""
        if offset < len(MCAP_MAGIC) or length < 9 or offset + length > size:
            # Checked before reading: a damaged index must not make us allocate its claim.
            raise self._corrupt(
                offset, f"is {length} bytes long by the chunk index, past the end of the file"
            )
        fh.seek(offset)
        record = fh.read(length)
        if len(record) != length:
            raise self._corrupt(offset, "is cut short")
        op, ln = _REC.unpack_from(record, 0)
        if op != _OP_CHUNK or 9 + ln != length:
            raise self._corrupt(offset, "is not where the index says")
        return self._chunk_data(record[9:], offset)

    def _chunk_batch(self, topic: str, k: int) -> RawBatch | None:
        """The payloads of `topic` in the k-th chunk of `_topic_chunks` (a probe of `_ChunkSeek`)."""
        wanted = self.channel_ids(topic)
        offset, length = self._topic_chunks(wanted)[k]
        with open(self.path, "rb") as fh:
            data = self._read_chunk(fh, self.path.stat().st_size, offset, length)
        collector = _Collector()
        collector.add(data, *self._walk(data, wanted, offset))
        return collector.take()


@dataclass
class _ChunkSeek:
    """Where `McapFile.batches` reads next in an indexed file's chunks of one topic, and where the
    reader wants it to go on (`to`, set between batches: the chunks before it are skipped)."""

    file: McapFile
    topic: str
    n_chunks: int
    next: int = 0
    to: int = 0
    head: int = _HEAD_MESSAGES


# --------------------------------------------------------------------------- generic decoders


def _from_decoded(obj: Any) -> JointStateMessage:
    stamp = obj.header.stamp
    return JointStateMessage(
        stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        frame_id=str(obj.header.frame_id),
        names=tuple(obj.name),
        position=np.asarray(obj.position, dtype=np.float64).reshape(-1),
        velocity=np.asarray(obj.velocity, dtype=np.float64).reshape(-1),
        effort=np.asarray(obj.effort, dtype=np.float64).reshape(-1),
    )


def mcap_ros2_decoder(info: ChannelInfo, path: str | Path | None = None) -> GenericDecoder | None:
    """mcap-ros2-support's schema-driven decoder for a `ros2msg` channel (None otherwise).

    Raises LogFormatError (naming `path`) when the stored schema text does not parse.
    """
    if info.schema_encoding != "ros2msg" or info.message_encoding != "cdr":
        return None
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    try:
        # Its parser prints each error to stderr before raising: the message below says it once.
        with contextlib.redirect_stderr(io.StringIO()):
            fn = DecoderFactory().decoder_for(
                "cdr", Schema(id=1, name=info.msgtype, encoding="ros2msg", data=info.schema_data)
            )
    except Exception as exc:  # mcap_ros2's message parser raises its own error types
        raise LogFormatError(
            f"the stored {info.msgtype} schema of topic {info.topic} does not parse ({_first_line(exc)})",
            path=path,
            hint="The recording's schema record is damaged; re-record or re-copy the file",
        ) from None
    if fn is None:
        return None
    return lambda payload: _from_decoded(fn(payload))


def rosbags_decoder(msgdef: str = "", fmt: str = "") -> GenericDecoder:
    """rosbags' CDR deserializer (types from the stored definition, else the stock JointState)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    if msgdef:
        try:
            from rosbags.typesys import get_types_from_idl, get_types_from_msg

            store = get_typestore(Stores.EMPTY)
            types = (
                get_types_from_idl(msgdef)
                if fmt == "ros2idl"
                else get_types_from_msg(msgdef, JOINTSTATE_TYPE)
            )
            store.register(types)
        except Exception:  # a definition rosbags cannot parse: use the stock type
            store = get_typestore(Stores.ROS2_HUMBLE)
    return lambda payload: _from_decoded(store.deserialize_cdr(payload, JOINTSTATE_TYPE))


# --------------------------------------------------------------------------- sources


class _McapSource:
    """One or several MCAP files of one recording (a rosbag2 directory is split into files)."""

    def __init__(self, path: Path, files: Sequence[Path]) -> None:
        self.path = path
        self.files = [McapFile(f) for f in files]
        self.warnings: list[str] = []

    def topics(self) -> dict[str, ChannelInfo]:
        out: dict[str, ChannelInfo] = {}
        for f in self.files:
            out.update(f.channels)
        return out

    def message_count(self) -> int | None:
        return sum(sum(f.n_messages.values()) for f in self.files)

    def topic_count(self, topic: str) -> int | None:
        total = 0
        for f in self.files:
            total += sum(f.n_messages.get(cid, 0) for cid in f.channel_ids(topic))
        return total

    def metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for f in self.files:
            out.update(f.metadata)
        return out

    def generic(self, info: ChannelInfo) -> GenericDecoder:
        dec = mcap_ros2_decoder(info, self.path)
        if dec is not None:
            return dec
        text = info.schema_data.decode("utf-8", "replace")
        return rosbags_decoder(text, info.schema_encoding)

    def batches(
        self, topic: str, limit: int = BATCH_MESSAGES, seek: _ChunkSeek | None = None
    ) -> Iterator[RawBatch]:
        for f in self.files:
            yield from f.batches(topic, limit, seek if seek is not None and seek.file is f else None)
            self.warnings.extend(f.warnings)
            f.warnings = []

    def chunk_seek(self, topic: str) -> _ChunkSeek | None:
        """A seek over the chunks of `topic`: one indexed file only (None otherwise)."""
        if len(self.files) != 1 or self.files[0]._chunk_offsets is None:
            return None
        f = self.files[0]
        return _ChunkSeek(f, topic, len(f._topic_chunks(f.channel_ids(topic))))


class _RosbagsSource:
    """A rosbag2 bag read through rosbags (sqlite3 storage, per-message compression)."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader

        self.path = path
        self.warnings: list[str] = []
        try:
            self.reader = Reader(path)
            self.reader.open()
        except Exception as exc:  # rosbags raises ReaderError, KeyError, sqlite errors, ...
            raise LogFormatError(f"cannot open the bag ({_first_line(exc)})", path=path) from None

    def close(self) -> None:
        # Closing a reader that failed mid-way may raise again; the first error is the one to report.
        with contextlib.suppress(Exception):
            self.reader.close()

    def topics(self) -> dict[str, ChannelInfo]:
        out = {}
        for conn in self.reader.connections:
            fmt = {1: "ros2msg", 2: "ros2idl"}.get(conn.msgdef.format.value, "")
            enc = getattr(conn.ext, "serialization_format", "cdr")
            out[conn.topic] = ChannelInfo(conn.topic, conn.msgtype, fmt, conn.msgdef.data.encode(), enc)
        return out

    def message_count(self) -> int | None:
        return int(self.reader.message_count)

    def topic_count(self, topic: str) -> int | None:
        return sum(c.msgcount for c in self.reader.connections if c.topic == topic)

    def metadata(self) -> dict[str, dict[str, str]]:
        return {}

    def generic(self, info: ChannelInfo) -> GenericDecoder:
        return rosbags_decoder(info.schema_data.decode("utf-8", "replace"), info.schema_encoding)

    def batches(self, topic: str, limit: int = BATCH_MESSAGES) -> Iterator[RawBatch]:
        conns = [c for c in self.reader.connections if c.topic == topic]
        payloads: list[bytes] = []
        times: list[int] = []
        try:
            for _conn, stamp, raw in self.reader.messages(connections=conns):
                payloads.append(bytes(raw))
                times.append(int(stamp))
                if len(payloads) >= limit:
                    yield self._batch(payloads, times)
                    payloads, times = [], []
        except LogFormatError:
            raise
        except Exception as exc:
            raise LogFormatError(f"cannot read the bag ({_first_line(exc)})", path=self.path) from None
        if payloads:
            yield self._batch(payloads, times)

    @staticmethod
    def _batch(payloads: list[bytes], times: list[int]) -> RawBatch:
        buf, starts, lengths = concat_payloads(payloads)
        return RawBatch(buf, starts, lengths, np.asarray(times, dtype=np.int64))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _bag_directory(path: Path) -> _McapSource | _RosbagsSource:
    meta = path / "metadata.yaml"
    if not meta.is_file():
        raise LogFormatError(
            "not a rosbag2 bag directory (no metadata.yaml)",
            path=path,
            hint="Pass the bag directory that `ros2 bag record` made, or one .mcap/.db3 file",
        )
    try:
        from ruamel.yaml import YAML

        info = YAML(typ="safe").load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        storage = str(info.get("storage_identifier", ""))
        mode = str(info.get("compression_mode", "") or "").lower()
        files = [path / Path(p).name for p in info.get("relative_file_paths", [])]
    except Exception as exc:
        raise LogFormatError(f"cannot read metadata.yaml ({_first_line(exc)})", path=meta) from None
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise LogFormatError(
            f"bag files listed in metadata.yaml are missing: {', '.join(missing)}", path=path
        )
    if storage == "mcap" and mode in ("", "none") and files:
        return _McapSource(path, files)
    return _RosbagsSource(path)


# --------------------------------------------------------------------------- the stream


class _Assembler:
    """Decoded batches → sorted, de-duplicated, masked `Log` pieces."""

    def __init__(
        self,
        path: Path,
        topic: str,
        joint_names: tuple[str, ...],
        config: IngestConfig,
        revolute: np.ndarray,
        kind: EffortKind,
        window_ns: float,
        chunk_rows: int | None,
        warnings: list[str],
        notes: list[str],
        meta: dict[str, object],
        limits: tuple[np.ndarray, np.ndarray] | None = None,
        require_effort: bool = False,
    ) -> None:
        self.path, self.topic, self.joint_names, self.config = path, topic, joint_names, config
        self.revolute, self.kind, self.window, self.chunk_rows = revolute, kind, window_ns, chunk_rows
        self.warnings, self.notes, self.meta = warnings, notes, meta
        self.require_effort = require_effort
        self.limit_checker = (
            LimitChecker(
                path,
                limits,
                joint_names,
                [f"the position of {j} on {topic}" for j in joint_names],
                revolute,
                config.angle_unit,
            )
            if limits is not None and config.check_limits
            else None
        )
        self.t0: int | None = None
        self.buf: list[dict[str, np.ndarray]] = []
        self.n_buf = 0
        self.max_stamp = -(2**63)
        self.last_emitted: int | None = None
        self.names_seen: set[str] = set()
        self.n_zero_stamp = 0
        self.n_foreign = 0
        self.n_duplicate = 0
        self.n_late = 0
        self.has_vel: bool | None = None
        self.has_eff: bool | None = None
        self.tracker = MaskTracker(path, config.max_masked_gap_s, what="messages")
        self.skipped_to_ns: int | None = None
        self.seeks = False  # set by a read that may skip chunks (`_bag_pieces`)

    def push(self, batch: RawBatch, dec: JointStateBatch) -> Iterator[Log]:
        self.names_seen |= set(self.config.joint_mapping.robot_names(dec.names_seen))
        stamp = dec.stamp_ns.copy()
        zero = stamp == 0
        if zero.any():
            stamp[zero] = batch.log_time[zero]
            self.n_zero_stamp += int(zero.sum())
        ours = dec.n_joints > 0
        self.n_foreign += int((~ours).sum())
        if ours.any():
            part = {
                "t": stamp[ours],
                "pos": dec.position[ours],
                "vel": np.where(dec.has_velocity[ours, None], dec.velocity[ours], np.nan),
                "eff": np.where(dec.has_effort[ours, None], dec.effort[ours], np.nan),
            }
            self.buf.append(part)
            self.n_buf += part["t"].shape[0]
            self.max_stamp = max(self.max_stamp, int(part["t"].max()))
        threshold = self.chunk_rows if self.last_emitted is not None or not self.seeks else 1
        if threshold is not None and self.n_buf >= threshold:
            # A read that seeks emits its first piece at once: it tells where the window starts.
            yield from self._emit(final=False)

    def finish(self) -> Iterator[Log]:
        yield from self._emit(final=True)

    def skip(self, resume_ns: int) -> Iterator[Log]:
        """The reader skips chunks before a window: what is buffered is emitted, no masked run
        is bridged across the skip, and the record says from when messages were read."""
        yield from self._emit(final=True)
        self.tracker._forget_last_kept()
        self.skipped_to_ns = resume_ns

    def check_joints(self) -> None:
        """Raise naming the robot joints no message has carried so far."""
        missing = [j for j in self.joint_names if j not in self.names_seen]
        if missing:
            seen = sorted(self.names_seen)
            raise LogFormatError(
                f"robot joint(s) {', '.join(missing)} never appear on {self.topic} "
                f"(names there: {', '.join(seen[:12]) or 'none'}{', …' if len(seen) > 12 else ''})",
                path=self.path,
                hint=_joint_names_hint(missing, seen, len(self.joint_names)),
            )

    def _decide(self, vel: np.ndarray, eff: np.ndarray) -> None:
        """Whether velocity and effort are present, from the first messages emitted."""
        self.check_joints()
        for attr, arr, sig in (("has_vel", vel, "velocity"), ("has_eff", eff, "effort")):
            pattern = getattr(self.config, sig)
            disabled = pattern is not None and pattern.strip().lower() in ("", DISABLED)
            complete = not disabled and (bool(np.isfinite(arr).all(axis=1).any()) if arr.shape[0] else False)
            setattr(self, attr, complete)
            if complete:
                continue
            if sig == "effort" and self.require_effort:
                why = (
                    "effort is disabled (--effort none)"
                    if disabled
                    else f"no message on {self.topic} has efforts for all the robot's joints "
                    "(the effort arrays are empty or NaN)"
                )
                raise LogFormatError(
                    f"{why}: the bag has no joint torques, which identification needs",
                    path=self.path,
                    hint="Record the joints' effort interface, or identify from a log with torques",
                )
            if disabled:
                continue
            text = (
                f"{self.path}: no message on {self.topic} has a complete {sig} for the robot's joints; "
                f"{sig} ignored"
            )
            if sig == "velocity":
                # Empty velocity arrays are how a JointState says "not measured": q̇ comes from
                # differentiating positions anyway, so this is a note, not a warning.
                self.notes.append(text)
                logger.info(text)
            else:
                log_warning(self.warnings, text)

    def _emit(self, final: bool) -> Iterator[Log]:
        if not self.buf:
            return
        cat = {k: np.concatenate([b[k] for b in self.buf]) for k in self.buf[0]}
        order = np.argsort(cat["t"], kind="stable")
        t = cat["t"][order]
        cut = t.shape[0] if final else int(np.searchsorted(t, self.max_stamp - self.window, side="right"))
        if cut == 0:
            return
        rest = order[cut:]
        take = order[:cut]
        t = t[:cut]
        first = np.ones(cut, dtype=bool)
        first[1:] = t[1:] != t[:-1]
        self.n_duplicate += int((~first).sum())
        if self.last_emitted is not None:
            again = first & (t == self.last_emitted)
            late = first & (t < self.last_emitted)
            self.n_duplicate += int(again.sum())
            self.n_late += int(late.sum())
            first &= ~(again | late)
        take = take[first]
        t = t[first]
        self.buf = [{k: v[rest] for k, v in cat.items()}] if rest.shape[0] else []
        self.n_buf = int(rest.shape[0])
        if not take.shape[0]:
            return
        pos, vel, eff = cat["pos"][take], cat["vel"][take], cat["eff"][take]
        if self.has_vel is None:
            self._decide(vel, eff)
        if self.t0 is None:
            self.t0 = int(t[0])
        convert_angles([pos, vel], self.revolute, self.config.angle_unit)
        t0 = self.t0

        def at(k: int) -> str:
            return f"t = {(int(t[k]) - t0) * 1e-9:.6g} s"

        for sig, arr, used in (
            ("position", pos, True),
            ("velocity", vel, self.has_vel),
            ("effort", eff, self.has_eff),
        ):
            if used:
                check_magnitudes(
                    self.path, arr, [f"the {sig} of {j} on {self.topic}" for j in self.joint_names], at
                )
        keep = np.isfinite(pos).all(axis=1)
        if self.has_vel:
            keep &= np.isfinite(vel).all(axis=1)
        if self.has_eff:
            keep &= np.isfinite(eff).all(axis=1)
        idx = self.tracker.select(t, keep)
        self.last_emitted = int(t[-1])
        if not idx.shape[0]:
            return
        position = np.ascontiguousarray(pos[idx])
        velocity = np.ascontiguousarray(vel[idx]) if self.has_vel else None
        effort = np.ascontiguousarray(eff[idx]) if self.has_eff else None
        if self.limit_checker is not None:
            self.limit_checker.check(position, lambda k: at(int(idx[k])))
        yield Log(
            t_ns=t[idx],
            joint_names=self.joint_names,
            position=position,
            velocity=velocity,
            effort=effort,
            effort_kind=self.kind,
            source=f"{self.path}:{self.topic}",
        )


def _joint_names_hint(missing: list[str], seen: list[str], n_robot: int) -> str:
    """What to type when the robot's joints are not the bag's: a --joint-map, or the joint counts."""
    rename = numbered_rename(missing, seen)
    if rename is not None:
        return f"The bag names them otherwise: add --joint-map '{rename[0]}={rename[1]}'"
    close = [(j, nearest(j, seen)) for j in missing]
    pairs = ",".join(f"{theirs}={ours}" for ours, theirs in close if theirs is not None)
    if pairs and len(seen) >= n_robot:
        return f"If the bag names them otherwise, map them: --joint-map '{pairs}'"
    if len(seen) < n_robot:
        return (
            f"The bag has {len(seen)} joints and the robot file {n_robot}: use the robot file this bag "
            "was recorded with (or --joint-map FROM=TO for names that differ)"
        )
    return "Use the robot file this bag was recorded with, or map the names with --joint-map FROM=TO"


def _choose_topic(path: Path, topics: dict[str, ChannelInfo], wanted: str | None) -> ChannelInfo:
    js = sorted(t for t, info in topics.items() if info.msgtype == JOINTSTATE_TYPE)
    listing = ", ".join(f"{t} ({topics[t].msgtype or 'no schema'})" for t in sorted(topics)) or "none"
    if wanted is not None:
        if wanted not in topics:
            suggestion = did_you_mean(wanted, topics)
            raise LogFormatError(
                f"no topic {wanted!r} in the bag (topics: {listing})",
                path=path,
                hint=f"{suggestion[:1].upper()}{suggestion[1:]} Pick it with --topic"
                if suggestion
                else "Pick one with --topic",
            )
        info = topics[wanted]
        if info.msgtype != JOINTSTATE_TYPE:
            raise LogFormatError(
                f"topic {wanted} carries {info.msgtype or 'messages without a schema'}, "
                f"not {JOINTSTATE_TYPE}",
                path=path,
                hint="Read it with field paths, e.g. --position-field feedback.positions "
                f"(JointState topics here: {', '.join(js) or 'none'})",
            )
        return info
    if not topics:
        raise LogFormatError("the bag is empty (no topics)", path=path, hint="Record /joint_states into it")
    if not js:
        raise LogFormatError(
            f"no {JOINTSTATE_TYPE} topic in the bag (topics: {listing})",
            path=path,
            hint="Record the joint_state_broadcaster's /joint_states",
        )
    if len(js) > 1:
        raise LogFormatError(
            f"several JointState topics: {', '.join(js)}", path=path, hint="Choose one with --topic"
        )
    return topics[js[0]]


def _open_source(path: Path, fmt: str, source: Any) -> Any:
    """The bag's source: `source` when already opened, else an MCAP or rosbags reader of `path`."""
    if source is not None:
        return source
    if fmt == "mcap":
        return _McapSource(path, [path])
    if fmt == "rosbag2":
        return _bag_directory(path)
    return _RosbagsSource(path)


def _check_not_empty(path: Path, source: Any, topics: dict[str, ChannelInfo]) -> None:
    """Refuse a bag with neither topics nor messages (a truncated one says so)."""
    total = source.message_count()
    if topics or total:
        return
    if any(f.truncated for f in getattr(source, "files", [])):
        raise LogFormatError(
            "the file is truncated and holds no complete chunk",
            path=path,
            hint="Nothing can be recovered; re-record",
        )
    raise LogFormatError("the bag is empty (no messages)", path=path, hint="Record /joint_states into it")


@dataclass(frozen=True)
class _BagPlan:
    """What to read from a bag: the topic, how its payloads are decoded, and what the pieces carry."""

    path: Path
    joint_names: tuple[str, ...]
    config: IngestConfig
    revolute: np.ndarray
    info: ChannelInfo
    format: str  # "mcap", "rosbag2" or "ros1": the record's ``format``
    field_decoder: FieldDecoder | None  # a topic read through field paths; None: a JointState topic
    generic: GenericDecoder | None
    vectorized: bool
    kind: EffortKind

    @property
    def topic(self) -> str:
        return self.info.topic


def _payload_decoders(
    path: Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    source: Any,
    source_kind: str,
    info: ChannelInfo,
    decoder: str,
) -> tuple[FieldDecoder | None, GenericDecoder | None, bool]:
    """(field decoder or None, generic decoder, vectorized) for the topic's payloads."""
    paths = config.field_paths
    if uses_fields(info.msgtype, paths):
        deserialize = (
            source.deserializer(info) if source_kind == "ros1" else deserializer_for(info, source_kind, path)
        )
        try:
            field_decoder = FieldDecoder(deserialize, info.msgtype, paths, joint_names)
        except LogFormatError as exc:
            raise LogFormatError(exc.problem, path=path, hint=exc.hint) from None
        return field_decoder, field_decoder, False
    standard = jointstate_schema_is_standard(info.schema_encoding, info.schema_data) or (
        isinstance(source, _RosbagsSource) and not info.schema_data
    )
    return None, source.generic(info), decoder == "fast" and standard


def _bag_plan(
    path: Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    revolute: np.ndarray,
    source: Any,
    fmt: str,
    decoder: str,
) -> _BagPlan:
    """Choose the topic of an opened source and how to decode and label its messages."""
    topics = source.topics()
    _check_not_empty(path, source, topics)
    paths = config.field_paths
    info = choose_topic(path, topics, config.topic, paths) or _choose_topic(path, topics, config.topic)
    source_kind = getattr(source, "kind", "mcap" if isinstance(source, _McapSource) else "rosbags")
    if info.message_encoding not in ("cdr", "ros1"):
        raise LogFormatError(
            f"topic {info.topic} is encoded as {info.message_encoding!r}, not CDR", path=path
        )
    field_decoder, generic, vectorized = _payload_decoders(
        path, joint_names, config, source, source_kind, info, decoder
    )
    file_meta = source.metadata().get(METADATA_NAME, {})
    # A DynamicJointState's `current` interface is motor current, unless the user or file says.
    recorded = file_meta.get("effort_kind") or ("current" if effort_is_current(info.msgtype, paths) else None)
    kind = resolve_effort_kind(config.effort_kind, recorded)
    if source_kind == "ros1":
        format_name = "ros1"
    else:
        format_name = "mcap" if isinstance(source, _McapSource) and fmt == "mcap" else "rosbag2"
    return _BagPlan(
        path, joint_names, config, revolute, info, format_name, field_decoder, generic, vectorized, kind
    )


def _bag_ingest_record(
    plan: _BagPlan, warnings: list[str], notes: list[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ingest record of a bag read and the log's meta that holds it.

    The record is filled in further as the messages are read: the counts (`_record_bag_counts`)
    and the time origin (`_with_origin`); `warnings` and `notes` are the lists the reader appends to.
    """
    info = plan.info
    record: dict[str, Any] = {
        "format": plan.format,
        "path": str(plan.path),
        "topic": info.topic,
        "schema_encoding": info.schema_encoding,
        "msgtype": info.msgtype,
        "decoder": "vectorized" if plan.vectorized else "generic",
        "effort_kind": plan.kind.value,
        "angle_unit": plan.config.angle_unit,
        "config": plan.config.to_dict(),
        "warnings": warnings,
        "notes": notes,
    }
    return record, {"ingest": record}


def _record_bag_counts(
    record: dict[str, Any], plan: _BagPlan, stats: dict[str, int], asm: _Assembler
) -> None:
    """Once the bag is read: what was decoded how, kept, masked and dropped, into the record."""
    if plan.field_decoder is not None:
        record["fields"] = plan.field_decoder.describe()
    record.update(asm.tracker.summary())
    if asm.skipped_to_ns is not None:
        # The chunks before the window were not read: the counts are of the messages read.
        record["skipped_to_ns"] = asm.skipped_to_ns
    record.update(
        {
            "n_messages": stats["messages"],
            "decoded": {k: stats[k] for k in ("vectorized", "struct", "generic")},
        }
    )
    record.update(
        {
            "n_foreign": asm.n_foreign,
            "n_duplicate_stamps": asm.n_duplicate,
            "n_late": asm.n_late,
            "n_zero_stamps": asm.n_zero_stamp,
        }
    )


class _BagDecoder:
    """Raw payload batches of the plan's topic → decoded batches, counting which decoder read what."""

    def __init__(self, plan: _BagPlan) -> None:
        self.plan = plan
        self.stats = {"vectorized": 0, "struct": 0, "generic": 0, "messages": 0}

    def decode(self, batch: RawBatch) -> JointStateBatch:
        plan = self.plan
        try:
            dec = decode_jointstates(
                batch.buffer,
                batch.starts,
                batch.lengths,
                plan.joint_names,
                generic=plan.generic,
                vectorized=plan.vectorized,
            )
        except CdrError as exc:
            if plan.field_decoder is not None:
                raise LogFormatError(
                    f"topic {plan.topic}: {exc}",
                    path=plan.path,
                    hint="Check the field paths (--position-field, ...) against the message type",
                ) from None
            raise LogFormatError(
                f"a message on {plan.topic} is not a valid JointState ({exc})",
                path=plan.path,
                hint="The bag may be damaged, or the topic's type is not the standard JointState",
            ) from None
        self.stats["vectorized"] += dec.n_vectorized
        self.stats["struct"] += dec.n_struct
        self.stats["generic"] += dec.n_generic
        self.stats["messages"] += int(batch.starts.shape[0])
        return dec


def _check_read_any(plan: _BagPlan, source: Any, n_messages: int) -> None:
    """Refuse a topic of which no message was read (a truncated file says so)."""
    if n_messages:
        return
    if any(getattr(f, "truncated", False) for f in getattr(source, "files", [])):
        raise LogFormatError(
            f"the file is truncated and holds no complete chunk of {plan.topic}",
            path=plan.path,
            hint="Nothing can be recovered; re-record",
        )
    raise LogFormatError(
        f"topic {plan.topic} has no messages", path=plan.path, hint="Record /joint_states into it"
    )


def _closing_warnings(plan: _BagPlan, asm: _Assembler) -> None:
    """Once the bag is read: the warnings about what was dropped or replaced, and the last refusal."""
    path, topic, warnings, field_decoder = plan.path, plan.topic, asm.warnings, plan.field_decoder
    if asm.n_zero_stamp and field_decoder is not None and field_decoder.stamp_source == "log_time":
        log_warning(
            warnings,
            f"{path}: {plan.info.msgtype} has no header: sample times on {topic} are the bag's "
            "log_time (receive time, with transport jitter)",
        )
    elif asm.n_zero_stamp:
        log_warning(
            warnings,
            f"{path}: {asm.n_zero_stamp} messages on {topic} have header.stamp = 0; "
            "used their log_time "
            "(receive time, with transport jitter) instead",
        )
    if asm.n_foreign:
        log_warning(warnings, f"{path}: skipped {asm.n_foreign} messages naming none of the robot's joints")
    if asm.n_duplicate:
        log_warning(warnings, f"{path}: dropped {asm.n_duplicate} messages repeating an earlier header.stamp")
    if asm.n_late:
        log_warning(
            warnings,
            f"{path}: dropped {asm.n_late} messages arriving more than {REORDER_WINDOW_NS * 1e-9:g} s late",
        )
    if asm.limit_checker is not None:
        asm.limit_checker.finish(warnings)
    summary = asm.tracker.summary()
    if summary["n_masked"]:
        log_warning(
            warnings,
            f"{path}: masked {summary['n_masked']} of {summary['n_read']} samples with empty or NaN arrays",
        )
    if summary["n_kept"] == 0:
        raise LogFormatError(
            f"no message on {topic} has finite positions (and efforts) for all robot joints",
            path=path,
            hint="Skip effort with --effort none if the driver does not fill it",
        )


def _bag_pieces(
    plan: _BagPlan,
    source: Any,
    asm: _Assembler,
    record: dict[str, Any],
    chunk_rows: int | None,
    windows: tuple[WindowSpec, ...] = (),
) -> Iterator[Log]:
    """Decode the topic batch by batch into `asm`'s pieces; close the source; record and warn.

    With `windows` and an indexed MCAP file, once the first piece is out (the log's first sample
    is the origin of relative windows) the chunks before the earliest window are skipped.
    """
    decoder = _BagDecoder(plan)
    seek = source.chunk_seek(plan.topic) if windows and isinstance(source, _McapSource) else None
    asm.seeks = seek is not None
    try:
        limit = BATCH_MESSAGES if chunk_rows is None else max(256, min(BATCH_MESSAGES, chunk_rows))
        batches = (
            source.batches(plan.topic, limit) if seek is None else source.batches(plan.topic, limit, seek)
        )
        for batch in track(batches, desc="read bag", unit="batch"):
            dec = decoder.decode(batch)
            for piece in list(asm.push(batch, dec)):
                yield piece
                if seek is not None:
                    yield from _skip_to_window(seek, plan, asm, windows, int(piece.t_ns[0]))
                    seek = None
        for text in source.warnings:
            log_warning(asm.warnings, text)
        _check_read_any(plan, source, decoder.stats["messages"])
        if asm.n_foreign and asm.n_foreign == decoder.stats["messages"]:
            asm.check_joints()
        yield from asm.finish()
    finally:
        if hasattr(source, "close"):
            source.close()
    _record_bag_counts(record, plan, decoder.stats, asm)
    _closing_warnings(plan, asm)


def _skip_to_window(
    seek: _ChunkSeek, plan: _BagPlan, asm: _Assembler, windows: tuple[WindowSpec, ...], t_first: int
) -> Iterator[Log]:
    """Skip the chunks that end before the earliest window (given the log's first sample)."""
    target = _seek_target_ns(windows, t_first)
    found = None if target is None else _chunk_at(seek, plan, target)
    if found is not None:
        yield from asm.skip(found[1])
        seek.to = found[0]


def _chunk_at(seek: _ChunkSeek, plan: _BagPlan, target: int) -> tuple[int, int] | None:
    """(index, earliest stamp) of the first chunk not yet read whose latest stamp reaches
    `target`, by bisection; the last chunk is always read (the log's end stays known). None when
    nothing is skipped, or the probed stamps do not increase from chunk to chunk."""
    decoder = _BagDecoder(plan)  # its own counts: the probes are not the read
    spans: dict[int, tuple[int, int] | None] = {}

    def span(k: int) -> tuple[int, int] | None:
        if k not in spans:
            batch = seek.file._chunk_batch(seek.topic, k)
            if batch is None:
                spans[k] = None
            else:
                dec = decoder.decode(batch)
                stamp = np.where(dec.stamp_ns == 0, batch.log_time, dec.stamp_ns)
                spans[k] = (int(stamp.min()), int(stamp.max()))
        return spans[k]

    lo, hi = seek.next, seek.n_chunks - 1
    nearest = span(lo) if lo < hi else None
    if nearest is None or nearest[1] >= target:
        return None  # the window starts in the next chunk already (the usual case: a window at the start)
    while lo < hi:
        mid = (lo + hi) // 2
        probed = span(mid)
        if probed is not None and probed[1] < target:
            lo = mid + 1
        else:
            hi = mid
    known = sorted((k, v) for k, v in spans.items() if v is not None)
    first = span(lo)
    if lo <= seek.next or first is None or any(a[1][1] > b[1][1] for a, b in itertools.pairwise(known)):
        return None
    return lo, first[0]


def _with_origin(pieces: Iterator[Log], record: dict[str, Any]) -> Iterator[Log]:
    """The pieces, recording the zero of the log's own time axis: its first message (see
    `log.log_time_origin_ns`)."""
    for piece in pieces:
        if piece.n_samples and "t_origin_ns" not in record:
            record["t_origin_ns"] = int(piece.t_ns[0])
        yield piece


def iter_bag(
    path: str | Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    *,
    chunk_rows: int | None,
    revolute: Sequence[bool] | np.ndarray | None,
    fmt: str,
    decoder: str = "fast",
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    require_effort: bool = False,
    source: Any = None,
) -> LogStream:
    """Read JointState samples from an MCAP file / rosbag2 bag as time-ordered `Log` pieces.

    `chunk_rows=None` reads everything and sorts it globally (one piece). A topic of another
    type is read through the config's field paths (`pipeline/logs/fields.py`). `source` is an
    already opened source of another bag format (`pipeline/logs/ros1.Ros1Source`). See the
    module docstring and `dynid.pipeline.logs.ingest.iter_log_chunks`.
    """
    if decoder not in ("fast", "generic"):
        raise ValueError(f"decoder must be 'fast' or 'generic', not {decoder!r}")
    path = Path(path)
    rev = revolute_mask(joint_names, revolute)
    source = _open_source(path, fmt, source)
    # Messages are matched by the log's names of the robot joints (--joint-map); pieces carry the robot's.
    plan = _bag_plan(path, config.joint_mapping.log_names(joint_names), config, rev, source, fmt, decoder)
    warnings: list[str] = []
    notes: list[str] = []
    record, meta = _bag_ingest_record(plan, warnings, notes)
    seekable = isinstance(source, _McapSource) and source.chunk_seek(plan.topic) is not None
    windows = config.windows if seekable and all(w.start_s is not None for w in config.windows) else ()
    if chunk_rows is None and windows:
        # A window that may start late is read as a stream (sorted within the reorder window),
        # so that its first piece, which fixes the window's origin, comes before the log's end.
        chunk_rows = _SEEK_CHUNK_ROWS
    window = float("inf") if chunk_rows is None else float(REORDER_WINDOW_NS)
    asm = _Assembler(
        path,
        plan.topic,
        joint_names,
        config,
        rev,
        plan.kind,
        window,
        chunk_rows,
        warnings,
        notes,
        meta,
        limits=limits,
        require_effort=require_effort,
    )
    return LogStream(_with_origin(_bag_pieces(plan, source, asm, record, chunk_rows, windows), record), meta)


__all__ = ["REORDER_WINDOW_NS", "ChannelInfo", "McapFile", "iter_bag", "mcap_ros2_decoder", "rosbags_decoder"]
