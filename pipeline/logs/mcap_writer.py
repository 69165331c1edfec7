"""Write a `Log` as a ROS 2 MCAP bag of `sensor_msgs/msg/JointState` (what rosbag2 would record).

One message per sample: `header.stamp` = the sample time, `name` = the log's joint names,
`position`, `velocity`, `effort` (empty arrays for a signal the log does not have). The log's
effort kind and source go into an MCAP metadata record named ``dynid``, which `dynid ingest`
reads back (a ROS JointState has no field for units).

Every message of a log has the same CDR layout (the same names, frame id and array lengths), so
the messages are encoded together: a byte template of one message record, copied for a chunk
of samples, with the stamps and the float64 arrays written into their fixed offsets by numpy
(CDR: little-endian, each primitive aligned to its size from the end of the 4-byte
encapsulation header; OMG "Common Object Request Broker Architecture", ch. 9.3, as ROS 2 uses
it). The records around them (header, schema, channel, chunks, indexes, summary, footer) are
written with the `mcap` package's record classes, in the order and with the chunking of its
`Writer` at its default 1 MiB chunk size: the file is byte for byte the one mcap-ros2-support's
per-message writer produces (tests/test_mcap_writer.py), in a small fraction of the time.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from dynid.pipeline.logs.cdr import JOINTSTATE_MSGDEF, JOINTSTATE_TYPE
from dynid.pipeline.logs.log import AtomicLogWriter, Log

METADATA_NAME = "dynid"
_NS = 1_000_000_000
CHUNK_SIZE = 1024 * 1024
"""Bytes of message records after which a chunk is closed (the `mcap` Writer's default)."""

ZSTD_LEVEL = 1
"""zstd level of the chunks: on JointState records level 1 compresses as well as the mcap
Writer's level 3 (7.0 MB of 19.4 MB for 60 s of a 7-joint arm at 1 kHz) in half the time
(0.037 s against 0.073 s)."""


def library_identifier() -> str:
    """The MCAP header's library string: that of mcap-ros2-support's writer, whose files these are."""
    from mcap.writer import LIBRARY_IDENTIFIER
    from mcap_ros2 import __version__

    return f"{LIBRARY_IDENTIFIER} mcap-ros2-support/{__version__}"


class _Layout:
    """The CDR bytes of one JointState with zero numbers, and where the numbers go."""

    def __init__(self, names: list[str], frame_id: str, sizes: tuple[int, int, int]) -> None:
        buf = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation

        def align(size: int) -> None:
            buf.extend(b"\x00" * (-(len(buf) - 4) % size))

        def uint32(value: int) -> None:
            align(4)
            buf.extend(int(value).to_bytes(4, "little"))

        def string(text: str) -> None:
            data = text.encode("utf-8")
            uint32(len(data) + 1)
            buf.extend(data + b"\x00")

        align(4)
        self.sec = len(buf)
        buf.extend(bytes(8))  # stamp.sec (int32), stamp.nanosec (uint32)
        string(frame_id)
        uint32(len(names))
        for name in names:
            string(name)
        self.arrays: list[int] = []
        for size in sizes:
            uint32(size)
            if size:
                align(8)
            self.arrays.append(len(buf))
            buf.extend(bytes(8 * size))
        self.payload = bytes(buf)


_HEAD = 1 + 8 + 2 + 4 + 8 + 8
"""Bytes of a Message record before its data: opcode, length, channel, sequence, log/publish time."""


def _message_dtype(payload: int, layout: _Layout, sizes: tuple[int, int, int]) -> np.dtype:
    """A Message record (opcode, length, channel, sequence, log and publish time, data) as a dtype."""
    head = _HEAD
    names = ["opcode", "length", "channel", "sequence", "log_time", "publish_time", "sec", "nanosec"]
    formats: list[str | tuple[str, tuple[int]]] = ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", "<i4", "<u4"]
    offsets = [0, 1, 9, 11, 15, 23, head + layout.sec, head + layout.sec + 4]
    for field, size, at in zip(("position", "velocity", "effort"), sizes, layout.arrays, strict=True):
        if size:
            names.append(field)
            formats.append(("<f8", (size,)))
            offsets.append(head + at)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": head + payload})


class _MessageRecords:
    """The Message records of a log's samples: a byte template of one record, copied per sample,
    with the stamps, receive times and float64 arrays written into their fixed offsets by numpy."""

    def __init__(self, log: Log, frame_id: str, log_time_ns: np.ndarray | None) -> None:
        from mcap.opcode import Opcode

        self.n = log.n_samples
        self.t_ns = np.asarray(log.t_ns, dtype=np.int64)
        self.recv = self.t_ns if log_time_ns is None else np.asarray(log_time_ns, dtype=np.int64)
        if self.recv.shape != self.t_ns.shape:
            raise ValueError(f"log_time_ns has shape {self.recv.shape}, expected {self.t_ns.shape}")
        signals = [log.position, log.velocity, log.effort]
        self.arrays = [None if a is None else np.asarray(a, dtype=np.float64) for a in signals]
        n_pos, n_vel, n_eff = (0 if a is None else a.shape[1] for a in self.arrays)
        sizes = (n_pos, n_vel, n_eff)
        layout = _Layout(list(log.joint_names), frame_id, sizes)
        self.dtype = _message_dtype(len(layout.payload), layout, sizes)
        self.size = self.dtype.itemsize
        template = np.frombuffer(bytes(_HEAD) + layout.payload, dtype=np.uint8).copy()
        template[0] = Opcode.MESSAGE
        template[1:9] = np.frombuffer(int(self.size - 9).to_bytes(8, "little"), dtype=np.uint8)
        template[9:11] = (1, 0)  # channel 1
        self.template = template

    def block(self, start: int, stop: int) -> bytes:
        """The records of samples `start:stop`, back to back."""
        count = stop - start
        messages = np.empty(count, dtype=self.dtype)
        messages.view(np.uint8).reshape(count, self.size)[:] = self.template
        stamps = self.t_ns[start:stop]
        messages["sec"] = stamps // _NS
        messages["nanosec"] = stamps % _NS
        messages["log_time"] = self.recv[start:stop]
        messages["publish_time"] = self.recv[start:stop]
        for field, values in zip(("position", "velocity", "effort"), self.arrays, strict=True):
            if values is not None and values.shape[1]:
                messages[field] = values[start:stop]
        return messages.tobytes()


def _write_chunk(
    fh: BinaryIO,
    builder: Any,
    data: bytes,
    times: np.ndarray,
    offsets: np.ndarray,
    compress: Callable[[bytes], bytes],
    label: str,
) -> Any:
    """Write one Chunk of message records `data` and its MessageIndex; return its ChunkIndex."""
    from mcap.records import Chunk, ChunkIndex

    first, last = int(times.min()), int(times.max())
    packed = compress(data)
    chunk_start = fh.tell()
    Chunk(
        message_start_time=first,
        message_end_time=last,
        uncompressed_size=len(data),
        uncompressed_crc=zlib.crc32(data),
        compression=label,
        data=packed,
    ).write(builder)
    fh.write(builder.end())
    index_start = fh.tell()
    fh.write(_message_index(times, offsets))
    return ChunkIndex(
        message_start_time=first,
        message_end_time=last,
        chunk_start_offset=chunk_start,
        chunk_length=index_start - chunk_start,
        message_index_offsets={1: index_start},
        message_index_length=fh.tell() - index_start,
        compression=label,
        compressed_size=len(packed),
        uncompressed_size=len(data),
    )


def _write_summary(
    fh: BinaryIO,
    builder: Any,
    schema: Any,
    channel: Any,
    times: tuple[int, int, int],
    chunk_indexes: list[Any],
    metadata_index: Any,
) -> None:
    """Write the summary section (its groups and their SummaryOffsets) and the Footer.

    `times`: the number of messages and their earliest and latest log times.
    """
    from mcap.opcode import Opcode
    from mcap.records import Footer, Statistics, SummaryOffset

    n, first, last = times
    summary_start = fh.tell()
    offsets = []

    def group(opcode: int, items: list) -> None:
        begin = builder.count
        for rec in items:
            rec.write(builder)
        offsets.append(
            SummaryOffset(
                group_opcode=opcode, group_start=summary_start + begin, group_length=builder.count - begin
            )
        )

    stats = Statistics(
        message_count=n,
        schema_count=1,
        channel_count=1 if n else 0,
        attachment_count=0,
        metadata_count=1,
        chunk_count=len(chunk_indexes),
        message_start_time=first if n else 0,
        message_end_time=last if n else 0,
        channel_message_counts={1: n} if n else {},
    )
    group(Opcode.SCHEMA, [schema])
    group(Opcode.CHANNEL, [channel] if n else [])
    group(Opcode.STATISTICS, [stats])
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.ATTACHMENT_INDEX, [])
    group(Opcode.METADATA_INDEX, [metadata_index])
    summary_offset_start = summary_start + builder.count
    for offset in offsets:
        offset.write(builder)
    summary = builder.end()
    footer_head = (
        bytes([Opcode.FOOTER])
        + (20).to_bytes(8, "little")
        + summary_start.to_bytes(8, "little")
        + summary_offset_start.to_bytes(8, "little")
    )
    crc = zlib.crc32(footer_head, zlib.crc32(summary))
    fh.write(summary)
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(
        builder
    )
    fh.write(builder.end())


def write_jointstate_mcap(
    path: str | Path,
    log: Log,
    topic: str = "/joint_states",
    *,
    frame_id: str = "",
    log_time_ns: np.ndarray | None = None,
    compression: str = "zstd",
    zstd_level: int = ZSTD_LEVEL,
) -> None:
    """Write `log` to `path` as an MCAP file of JointState messages, atomically.

    Parameters
    ----------
    path : output `.mcap` file (overwritten; never left half-written).
    log : Log
        `t_ns` becomes `header.stamp`; position, velocity and effort are written per sample
        (velocity/effort as empty arrays when None). NaN values are written as NaN.
    topic : str
    frame_id : str
        `header.frame_id` of every message.
    log_time_ns : ndarray of int64, shape (N,), optional
        MCAP `log_time` (when the recorder received each message); default `log.t_ns`. Pass
        jittered values to mimic a real recording. `publish_time` is set equal to it, as
        rosbag2 does before Jazzy.
    compression : "zstd", "lz4" or "none"
    zstd_level : int
        zstd's compression level (`ZSTD_LEVEL`; the mcap library's own Writer uses 3).
    """
    signals = tuple(attr for attr in ("position", "velocity", "effort") if getattr(log, attr) is not None)
    writer = JointStateMcapWriter(
        path,
        log.joint_names,
        signals,
        effort_kind=log.effort_kind.value,
        source=log.source,
        topic=topic,
        frame_id=frame_id,
        compression=compression,
        zstd_level=zstd_level,
    )
    with writer:
        writer.add_messages(log, log_time_ns)
        writer.commit({})


class JointStateMcapWriter(AtomicLogWriter):
    """Stream the pieces of one log into an MCAP file of JointState messages, atomically.

    The file is byte for byte the one `write_jointstate_mcap` writes for the whole log: the
    messages are cut into chunks by the same rule (a chunk closes after the message that takes
    it past `CHUNK_SIZE`), whatever the pieces' sizes; memory is that of a piece and a chunk.
    Every piece has the signals given here (see `AtomicLogWriter`); `commit` writes the summary
    (its `meta` is not stored: the file's metadata record holds the effort kind and source).
    """

    def __init__(
        self,
        path: str | Path,
        joint_names: tuple[str, ...],
        signals: tuple[str, ...],
        *,
        effort_kind: str,
        source: str,
        topic: str = "/joint_states",
        frame_id: str = "",
        compression: str = "zstd",
        zstd_level: int = ZSTD_LEVEL,
    ) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import Channel, Metadata, Schema
        from mcap.well_known import SchemaEncoding

        self._compress, self._label = _compressor(compression, zstd_level)
        self._frame_id = frame_id
        self._schema = Schema(
            id=1, name=JOINTSTATE_TYPE, encoding=SchemaEncoding.ROS2, data=JOINTSTATE_MSGDEF.encode()
        )
        self._channel = Channel(id=1, topic=topic, message_encoding="cdr", schema_id=1, metadata={})
        self._builder = RecordBuilder()
        self._metadata = Metadata(
            name=METADATA_NAME,
            metadata={"effort_kind": effort_kind, "source": source, "joint_names": ",".join(joint_names)},
        )
        self._chunk_indexes: list[Any] = []
        self._pending = b""  # message records not yet in a chunk, and their log times
        self._pending_times = np.empty(0, dtype=np.int64)
        self._count, self._first, self._last = 0, 0, 0
        self._size = 0
        super().__init__(path, joint_names, signals)

    def _open(self, tmp: Path) -> None:
        from mcap.records import Header, MetadataIndex
        from mcap.writer import MCAP0_MAGIC

        builder = self._builder
        self._schema.write(builder)
        self._channel.write(builder)
        self._prefix = builder.end()  # the first chunk opens with the schema and the channel
        self._fh = open(tmp, "wb")  # noqa: SIM115 - closed in commit/abort
        fh = self._fh
        fh.write(MCAP0_MAGIC)
        Header("ros2", library_identifier()).write(builder)
        fh.write(builder.end())
        metadata_offset = fh.tell()
        self._metadata.write(builder)
        fh.write(builder.end())
        self._metadata_index = MetadataIndex(
            offset=metadata_offset, length=fh.tell() - metadata_offset, name=METADATA_NAME
        )

    def _write(self, piece: Log, t: np.ndarray, values: list[np.ndarray]) -> None:
        self.add_messages(piece, None)

    def add_messages(self, piece: Log, log_time_ns: np.ndarray | None) -> None:
        """Append a piece's messages, with their receive times (None: their stamps)."""
        if piece.n_samples == 0:
            return
        records = _MessageRecords(piece, self._frame_id, log_time_ns)
        recv = records.recv
        self._size = records.size
        self._first = int(recv.min()) if not self._count else min(self._first, int(recv.min()))
        self._last = int(recv.max()) if not self._count else max(self._last, int(recv.max()))
        self._count += records.n
        self._pending = self._pending + records.block(0, records.n)
        self._pending_times = np.concatenate([self._pending_times, recv])
        done = 0
        while self._pending_times.size - done >= self._chunk_messages():
            done = self._flush(done, self._chunk_messages())
        self._pending = self._pending[done * self._size :]
        self._pending_times = self._pending_times[done:]

    def _chunk_messages(self) -> int:
        """Messages in the next chunk, by the mcap Writer's rule (the first one opens with the prefix)."""
        head = len(self._prefix) if not self._chunk_indexes else 0
        return (CHUNK_SIZE - head) // self._size + 1

    def _flush(self, start: int, count: int) -> int:
        """Write pending messages start..start+count−1 as one chunk; return where the rest begins."""
        head = len(self._prefix) if not self._chunk_indexes else 0
        stop = start + count
        data = (self._prefix if head else b"") + self._pending[start * self._size : stop * self._size]
        offsets = head + self._size * np.arange(count, dtype=np.uint64)
        times = self._pending_times[start:stop]
        self._chunk_indexes.append(
            _write_chunk(self._fh, self._builder, data, times, offsets, self._compress, self._label)
        )
        return stop

    def _finish(self, meta: dict[str, object]) -> None:
        from mcap.records import DataEnd
        from mcap.writer import MCAP0_MAGIC

        if self._pending_times.size:
            self._flush(0, self._pending_times.size)
        fh, builder = self._fh, self._builder
        DataEnd(0).write(builder)
        fh.write(builder.end())
        times = (self._count, self._first, self._last)
        _write_summary(
            fh, builder, self._schema, self._channel, times, self._chunk_indexes, self._metadata_index
        )
        fh.write(MCAP0_MAGIC)
        fh.close()

    def _close(self) -> None:
        self._fh.close()


def _message_index(times: np.ndarray, offsets: np.ndarray) -> bytes:
    """A MessageIndex record of channel 1: (log time, offset in the chunk) per message."""
    pairs = np.empty((times.size, 2), dtype="<u8")
    pairs[:, 0] = times
    pairs[:, 1] = offsets
    body = pairs.tobytes()
    head = bytes([0x07]) + (2 + 4 + len(body)).to_bytes(8, "little") + (1).to_bytes(2, "little")
    return head + len(body).to_bytes(4, "little") + body


def _compressor(compression: str, zstd_level: int) -> tuple[Callable[[bytes], bytes], str]:
    """A chunk compressor for one file and its MCAP name (at zstd level 3, the mcap Writer's bytes)."""
    if compression == "zstd":
        import zstandard

        # The mcap Writer calls zstandard.compress per chunk, which is documented as
        # ZstdCompressor(level=3).compress: one compressor per file gives the same bytes
        # without setting up a compression context per chunk (not shared: not thread-safe).
        return zstandard.ZstdCompressor(level=zstd_level).compress, "zstd"
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress, "lz4"
    if compression == "none":
        return (lambda data: data), ""
    raise ValueError(f"unknown compression {compression!r}: use zstd, lz4 or none")
