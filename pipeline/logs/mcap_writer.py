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
from dynid.pipeline.common.atomic import atomic_path
from dynid.pipeline.logs.cdr import JOINTSTATE_MSGDEF, JOINTSTATE_TYPE
from dynid.pipeline.logs.log import Log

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


def _write_chunks(
    fh: BinaryIO,
    builder: Any,
    records: _MessageRecords,
    prefix: bytes,
    compress: Callable[[bytes], bytes],
    label: str,
) -> list[Any]:
    """Write the messages in chunks as the mcap Writer cuts them; return their ChunkIndex records.

    The first chunk opens with `prefix` (the schema and channel records). No message: no chunk
    at all (the mcap Writer drops a chunk without messages).
    """
    chunk_indexes = []
    start = 0
    while start < records.n:
        # A chunk closes after the message that takes it past CHUNK_SIZE (the mcap Writer's rule).
        head = len(prefix) if start == 0 else 0
        stop = min(records.n, start + (CHUNK_SIZE - head) // records.size + 1)
        count = stop - start
        data = (prefix if start == 0 else b"") + records.block(start, stop)
        offsets = head + records.size * np.arange(count, dtype=np.uint64)
        chunk_indexes.append(
            _write_chunk(fh, builder, data, records.recv[start:stop], offsets, compress, label)
        )
        start = stop
    return chunk_indexes


def _write_summary(
    fh: BinaryIO,
    builder: Any,
    schema: Any,
    channel: Any,
    records: _MessageRecords,
    chunk_indexes: list[Any],
    metadata_index: Any,
) -> None:
    """Write the summary section (its groups and their SummaryOffsets) and the Footer."""
    from mcap.opcode import Opcode
    from mcap.records import Footer, Statistics, SummaryOffset

    n, recv = records.n, records.recv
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
        message_start_time=int(recv.min()) if n else 0,
        message_end_time=int(recv.max()) if n else 0,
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
    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel, DataEnd, Header, Metadata, MetadataIndex, Schema
    from mcap.well_known import SchemaEncoding
    from mcap.writer import MCAP0_MAGIC

    compress, label = _compressor(compression, zstd_level)
    records = _MessageRecords(log, frame_id, log_time_ns)
    schema = Schema(id=1, name=JOINTSTATE_TYPE, encoding=SchemaEncoding.ROS2, data=JOINTSTATE_MSGDEF.encode())
    channel = Channel(id=1, topic=topic, message_encoding="cdr", schema_id=1, metadata={})
    builder = RecordBuilder()
    schema.write(builder)
    channel.write(builder)
    prefix = builder.end()  # the first chunk opens with the schema and the channel
    metadata = Metadata(
        name=METADATA_NAME,
        metadata={
            "effort_kind": log.effort_kind.value,
            "source": log.source,
            "joint_names": ",".join(log.joint_names),
        },
    )

    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(MCAP0_MAGIC)
        Header("ros2", library_identifier()).write(builder)
        fh.write(builder.end())
        metadata_offset = fh.tell()
        metadata.write(builder)
        fh.write(builder.end())
        metadata_index = MetadataIndex(
            offset=metadata_offset, length=fh.tell() - metadata_offset, name=METADATA_NAME
        )
        chunk_indexes = _write_chunks(fh, builder, records, prefix, compress, label)
        DataEnd(0).write(builder)
        fh.write(builder.end())
        _write_summary(fh, builder, schema, channel, records, chunk_indexes, metadata_index)
        fh.write(MCAP0_MAGIC)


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
