"""MCAP files and ROS bags written with the mcap writer and rosbags (never with dynid's readers)."""

from __future__ import annotations

import io
import struct
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .registry import JOINTS
from .signals import motion, torques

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

JOINTSTATE_IDL = """================================================================================
IDL: sensor_msgs/msg/JointState
module sensor_msgs {
  module msg {
    struct JointState {
      std_msgs::msg::Header header;
      sequence<string> name;
      sequence<double> position;
      sequence<double> velocity;
      sequence<double> effort;
    };
  };
};
================================================================================
IDL: std_msgs/msg/Header
module std_msgs {
  module msg {
    struct Header {
      builtin_interfaces::msg::Time stamp;
      string frame_id;
    };
  };
};
================================================================================
IDL: builtin_interfaces/msg/Time
module builtin_interfaces {
  module msg {
    struct Time {
      int32 sec;
      uint32 nanosec;
    };
  };
};
"""

STRING_MSGDEF = "string data\n"


ARM_STATE_MSGDEF = """std_msgs/Header header
string[] joint_names
corpus_msgs/Point feedback
================================================================================
MSG: corpus_msgs/Point
float64[] positions
float64[] velocities
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
"""A controller-state message (control_msgs JointTrajectoryControllerState-like) for field paths."""


def _encoder(name: str, msgdef: str) -> Callable[[dict], bytes]:
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic(name, msgdef)[name]


def jointstate(stamp_ns: int, names: list[str], pos, vel=(), eff=(), frame_id: str = "") -> dict:
    return {
        "header": {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame_id},
        "name": list(names),
        "position": [float(v) for v in pos],
        "velocity": [float(v) for v in vel],
        "effort": [float(v) for v in eff],
    }


@dataclass
class Topic:
    name: str
    schema: str = "sensor_msgs/msg/JointState"
    encoding: str = "ros2msg"
    text: str = JOINTSTATE_MSGDEF


def mcap_bytes(
    messages: list[tuple[str, int, bytes]],
    topics: list[Topic],
    *,
    chunked: bool = True,
    chunk_size: int = 4096,
    metadata: dict[str, str] | None = None,
) -> bytes:
    """An MCAP (ros2 profile, uncompressed chunks with CRCs) of (topic, log_time_ns, payload)."""
    from mcap.writer import CompressionType, Writer

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size, compression=CompressionType.NONE, use_chunking=chunked)
    writer.start(profile="ros2", library="dynid-corpus")
    ids = {}
    for topic in topics:
        sid = writer.register_schema(topic.schema, topic.encoding, topic.text.encode())
        ids[topic.name] = writer.register_channel(topic.name, "cdr", sid)
    if metadata is not None:
        writer.add_metadata("dynid", metadata)
    for seq, (name, log_time, payload) in enumerate(messages):
        writer.add_message(ids[name], log_time, payload, log_time, sequence=seq)
    writer.finish()
    return buf.getvalue()


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, body length) of each top-level record after the magic: where to cut or patch."""
    out, offset = [], 8
    while offset + 9 <= len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, offset)
        out.append((offset, op, length))
        offset += 9 + length
    return out


def arm_messages(
    n: int = 120, rate: float = 100.0, *, t0_ns: int = 1_700_000_000_000_000_000, **kw
) -> tuple[list[tuple[str, int, bytes]], np.ndarray, np.ndarray]:
    """JointState messages of the 2R motion (position, velocity, effort); returns the arrays too."""
    t, q, qd, qdd = motion(n, rate)
    tau = torques(q, qd, qdd)
    enc = _encoder("sensor_msgs/msg/JointState", JOINTSTATE_MSGDEF)
    stamps = t0_ns + np.round(t * 1e9).astype(np.int64)
    msgs = []
    for k in range(n):
        msg = jointstate(int(stamps[k]), list(JOINTS), q[k], qd[k], tau[k], **kw)
        msgs.append(("/joint_states", int(stamps[k]), enc(msg)))
    return msgs, stamps, q


def ros1_bag_bytes(t: np.ndarray, q: np.ndarray, tau: np.ndarray) -> bytes:
    """A ROS 1 bag (sensor_msgs/JointState) written by rosbags, independent of dynid's readers."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    js = store.types["sensor_msgs/msg/JointState"]
    header = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "arm.bag"
        with Writer(path) as writer:
            conn = writer.add_connection("/joint_states", js.__msgtype__, typestore=store)
            for k in range(t.shape[0]):
                s = 1_700_000_000_000_000_000 + round(t[k] * 1e9)
                msg = js(
                    header=header(seq=k, stamp=time_t(sec=s // 10**9, nanosec=s % 10**9), frame_id=""),
                    name=list(JOINTS),
                    position=q[k].copy(),
                    velocity=np.zeros(0),
                    effort=tau[k].copy(),
                )
                writer.write(conn, s, store.serialize_ros1(msg, js.__msgtype__))
        return path.read_bytes()
