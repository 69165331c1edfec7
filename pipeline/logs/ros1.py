"""ROS 1 bags (``.bag``, format 2.0) through rosbags.

A ROS 1 bag stores each connection's full message definition (the ``.msg`` text with its
dependencies), so any message type is decoded with the definition it was recorded with: a
``sensor_msgs/JointState`` topic as in ROS 2 (rosbags names it ``sensor_msgs/msg/JointState``;
its ``header.seq`` is ignored, ``header.stamp`` is the sample time) and any other type through the
field paths of `pipeline/logs/fields.py`. The payloads are ROS 1 serialization, not CDR, so the
vectorized JointState path does not apply: every message goes through rosbags' deserializer.

`Ros1Source` offers the interface `pipeline/logs/bag_reader.iter_bag` reads sources through.
A bag whose index is missing (a recorder killed mid-write: ``rosbag reindex`` repairs it) or
whose chunks are damaged is refused naming the file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.bag_reader import BATCH_MESSAGES, ChannelInfo, RawBatch
from dynid.pipeline.logs.cdr import JOINTSTATE_TYPE, JointStateMessage, concat_payloads
from dynid.pipeline.logs.fields import rosbags_deserializer

ROS1_MAGIC = b"#ROSBAG V2.0\n"
ROS1_ENCODING = "ros1"
ROS1_SCHEMA = "ros1msg"

_HINT = "If the recorder was killed, repair it with `rosbag reindex FILE.bag`; else re-copy the file"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


class Ros1Source:
    """One ROS 1 bag, with the source interface of `iter_bag`."""

    kind = "ros1"

    def __init__(self, path: str | Path) -> None:
        from rosbags.rosbag1 import Reader

        self.path = Path(path)
        self.warnings: list[str] = []
        self.files: list[Any] = []
        try:
            self.reader = Reader(self.path)
            self.reader.open()
        except Exception as exc:  # rosbags raises ReaderError, struct errors, ...
            raise LogFormatError(
                f"cannot open the ROS 1 bag: it is truncated, unindexed or damaged ({_first_line(exc)})",
                path=self.path,
                hint=_HINT,
            ) from None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.reader.close()

    def topics(self) -> dict[str, ChannelInfo]:
        out = {}
        for conn in self.reader.connections:
            out[conn.topic] = ChannelInfo(
                conn.topic, conn.msgtype, ROS1_SCHEMA, conn.msgdef.data.encode(), ROS1_ENCODING
            )
        return out

    def message_count(self) -> int | None:
        return int(self.reader.message_count)

    def topic_count(self, topic: str) -> int | None:
        return sum(c.msgcount for c in self.reader.connections if c.topic == topic)

    def metadata(self) -> dict[str, dict[str, str]]:
        return {}

    def generic(self, info: ChannelInfo) -> Any:
        """A JointState decoder (payload → JointStateMessage) for a JointState topic."""
        deserialize = self.deserializer(info)

        def decode(payload: bytes) -> JointStateMessage:
            m = deserialize(payload)
            st = m.header.stamp
            return JointStateMessage(
                int(st.sec) * 1_000_000_000 + int(st.nanosec),
                str(m.header.frame_id),
                tuple(m.name),
                np.asarray(m.position, dtype=np.float64).reshape(-1),
                np.asarray(m.velocity, dtype=np.float64).reshape(-1),
                np.asarray(m.effort, dtype=np.float64).reshape(-1),
            )

        return decode

    def deserializer(self, info: ChannelInfo) -> Any:
        try:
            return rosbags_deserializer(
                info.msgtype, info.schema_data.decode("utf-8", "replace"), ROS1_SCHEMA
            )
        except Exception as exc:  # rosbags' parser raises its own error types
            raise LogFormatError(
                f"the stored {info.msgtype} definition of topic {info.topic} cannot be used "
                f"({_first_line(exc)})",
                path=self.path,
                hint=_HINT,
            ) from None

    def batches(self, topic: str, limit: int = BATCH_MESSAGES) -> Iterator[RawBatch]:
        conns = [c for c in self.reader.connections if c.topic == topic]
        payloads: list[bytes] = []
        times: list[int] = []
        try:
            for _conn, stamp, raw in self.reader.messages(connections=conns):
                payloads.append(bytes(raw))
                times.append(int(stamp))
                if len(payloads) >= limit:
                    yield _batch(payloads, times)
                    payloads, times = [], []
        except LogFormatError:
            raise
        except Exception as exc:
            raise LogFormatError(
                f"cannot read the ROS 1 bag: a chunk is truncated or damaged ({_first_line(exc)})",
                path=self.path,
                hint=_HINT,
            ) from None
        if payloads:
            yield _batch(payloads, times)


def _batch(payloads: list[bytes], times: list[int]) -> RawBatch:
    buf, starts, lengths = concat_payloads(payloads)
    return RawBatch(buf, starts, lengths, np.asarray(times, dtype=np.int64))


__all__ = ["JOINTSTATE_TYPE", "ROS1_MAGIC", "Ros1Source"]
