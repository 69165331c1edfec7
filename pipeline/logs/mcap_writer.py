"""Write a `Log` as a ROS 2 MCAP bag of `sensor_msgs/msg/JointState` (what rosbag2 would record).

The CDR encoding is mcap-ros2-support's own encoder (independent of dynid's decoder, so reading
our files back is a real test of the decoder). One message per sample: `header.stamp` = the
sample time, `name` = the log's joint names, `position`, `velocity`, `effort` (empty arrays for a
signal the log does not have). The log's effort kind and source go into an MCAP metadata record
named ``dynid``, which `dynid ingest` reads back (a ROS JointState has no field for units).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dynid.pipeline.common.atomic import atomic_path
from dynid.pipeline.common.progress import track
from dynid.pipeline.logs.cdr import JOINTSTATE_MSGDEF, JOINTSTATE_TYPE
from dynid.pipeline.logs.log import Log

METADATA_NAME = "dynid"
_NS = 1_000_000_000


def write_jointstate_mcap(
    path: str | Path,
    log: Log,
    topic: str = "/joint_states",
    *,
    frame_id: str = "",
    log_time_ns: np.ndarray | None = None,
    compression: str = "zstd",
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
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    n = log.n_samples
    t_ns = np.asarray(log.t_ns, dtype=np.int64)
    recv = t_ns if log_time_ns is None else np.asarray(log_time_ns, dtype=np.int64)
    if recv.shape != t_ns.shape:
        raise ValueError(f"log_time_ns has shape {recv.shape}, expected {t_ns.shape}")
    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        compression
    ]
    names = list(log.joint_names)
    pos_arr = np.asarray(log.position, dtype=np.float64)
    vel_arr = None if log.velocity is None else np.asarray(log.velocity, dtype=np.float64)
    eff_arr = None if log.effort is None else np.asarray(log.effort, dtype=np.float64)
    block = 4096
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh, compression=kind)
        schema = writer.register_msgdef(JOINTSTATE_TYPE, JOINTSTATE_MSGDEF)
        writer.add_metadata(
            METADATA_NAME,
            {"effort_kind": log.effort_kind.value, "source": log.source, "joint_names": ",".join(names)},
        )
        for start in track(range(0, n, block), total=-(-n // block), desc="write mcap", unit="block"):
            stop = min(start + block, n)
            # mcap_ros2 rejects numpy arrays for sequence fields: hand it Python lists, a block at a
            # time so memory stays flat for long logs.
            pos = pos_arr[start:stop].tolist()
            empty: list[list[float]] = [[] for _ in range(stop - start)]
            vel = vel_arr[start:stop].tolist() if vel_arr is not None else empty
            eff = eff_arr[start:stop].tolist() if eff_arr is not None else empty
            stamps = t_ns[start:stop].tolist()
            recv_list = recv[start:stop].tolist()
            for i, s in enumerate(stamps):
                message = {
                    "header": {"stamp": {"sec": s // _NS, "nanosec": s % _NS}, "frame_id": frame_id},
                    "name": names,
                    "position": pos[i],
                    "velocity": vel[i],
                    "effort": eff[i],
                }
                writer.write_message(
                    topic=topic,
                    schema=schema,
                    message=message,
                    log_time=recv_list[i],
                    publish_time=recv_list[i],
                )
        writer.finish()
