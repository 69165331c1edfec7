"""Helpers to synthesize logs and write them as CSV, MCAP and rosbag2 bags in tests.

Test modules import it as ``helpers.logs`` (pytest's ``pythonpath = ["tests"]``).

Writers here are deliberately independent of dynid's readers: CSV through the `csv` module with
`repr` floats, MCAP through mcap-ros2-support's own CDR encoder, bags through `rosbags`.
"""

from __future__ import annotations

import csv
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.logs.cdr import JOINTSTATE_MSGDEF, JOINTSTATE_TYPE
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.model.robot import Drive, Joint, JointKind, JointLimits, RobotModel

NS = 1_000_000_000
T0_NS = 1_700_000_000_123_456_789
"""An epoch-like start time (ns) that float seconds could not hold exactly."""


@dataclass(frozen=True)
class SineMotion:
    """q_j(t) = Σ_k a_jk sin(ω_jk t + φ_jk), with its exact derivatives.

    Attributes
    ----------
    amp, omega, phase : ndarray, shape (n, K)
    """

    amp: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    @classmethod
    def random(cls, n: int, rng: np.random.Generator, *, k: int = 3, f_max: float = 2.0) -> SineMotion:
        f = rng.uniform(0.1, f_max, size=(n, k))
        return cls(rng.uniform(0.2, 1.0, size=(n, k)), 2 * np.pi * f, rng.uniform(0, 2 * np.pi, size=(n, k)))

    def _eval(self, t: np.ndarray, deriv: int) -> np.ndarray:
        arg = self.omega[None] * t[:, None, None] + self.phase[None]
        w = self.omega[None] ** deriv
        trig = [np.sin, np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x), np.sin][deriv](arg)
        return (self.amp[None] * w * trig).sum(axis=2)

    def q(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 0)

    def qd(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 1)

    def qdd(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 2)

    def qdddd(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 4)

    @property
    def f_max(self) -> float:
        return float(self.omega.max() / (2 * np.pi))


def jittered_times(
    n: int, rate_hz: float, rng: np.random.Generator | None = None, *, jitter: float = 0.0, t0_ns: int = T0_NS
) -> np.ndarray:
    """int64 ns times t0 + k/rate + U(-jitter, jitter)/rate (strictly increasing for jitter < 0.5)."""
    period = NS / rate_hz
    t = np.arange(n) * period
    if jitter:
        assert rng is not None
        t = t + rng.uniform(-jitter, jitter, n) * period
    return t0_ns + np.round(t).astype(np.int64)


def joint_names(n: int, prefix: str = "joint") -> tuple[str, ...]:
    return tuple(f"{prefix}_{i + 1}" for i in range(n))


def sine_log(
    motion: SineMotion,
    t_ns: np.ndarray,
    names: Sequence[str] | None = None,
    *,
    velocity: bool = True,
    effort: bool = True,
    effort_kind: EffortKind = EffortKind.TORQUE,
    source: str = "synthetic",
) -> Log:
    """A Log sampling `motion` at `t_ns` (effort = 2 q̈ + q, an arbitrary smooth signal)."""
    t = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    n = motion.amp.shape[0]
    names = tuple(names) if names is not None else joint_names(n)
    q = motion.q(t)
    return Log(
        t_ns=np.asarray(t_ns, dtype=np.int64),
        joint_names=names,
        position=q,
        velocity=motion.qd(t) if velocity else None,
        effort=(2 * motion.qdd(t) + q) if effort else None,
        effort_kind=effort_kind,
        source=source,
    )


def make_robot(names: Sequence[str], continuous: Sequence[bool] | None = None) -> RobotModel:
    """A serial chain of revolute z-joints with unit-ish bodies (enough for name/continuous tests)."""
    n = len(names)
    cont = list(continuous) if continuous is not None else [False] * n
    joints = []
    for i, name in enumerate(names):
        origin = np.eye(4)
        origin[2, 3] = 0.1
        joints.append(
            Joint(
                name=name,
                kind=JointKind.REVOLUTE,
                parent=i - 1,
                origin=origin,
                axis=np.array([0.0, 0.0, 1.0]),
                limits=JointLimits(),
                continuous=bool(cont[i]),
                child_link=f"link_{i + 1}",
            )
        )
    inertials = np.tile(np.array([1.0, 0, 0, 0.05, 0.01, 0, 0, 0.01, 0, 0.01]), (n, 1))
    return RobotModel(
        name="test", joints=tuple(joints), inertials=inertials, drives=tuple(Drive() for _ in names)
    )


def write_urdf(path: Path, names: Sequence[str], continuous: Sequence[bool] | None = None) -> Path:
    """A URDF serial chain of z-axis joints named `names` (for CLI tests)."""
    cont = list(continuous) if continuous is not None else [False] * len(names)
    links = ['<link name="base_link"/>']
    joints = []
    parent = "base_link"
    for i, name in enumerate(names):
        child = f"link_{i + 1}"
        links.append(
            f'<link name="{child}"><inertial><origin xyz="0 0 0.05"/><mass value="1.0"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
        kind = "continuous" if cont[i] else "revolute"
        limit = (
            '<limit effort="100" velocity="3"/>'
            if cont[i]
            else '<limit lower="-3" upper="3" effort="100" velocity="3"/>'
        )
        joints.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{limit}</joint>'
        )
        parent = child
    path.write_text('<robot name="test">' + "".join(links + joints) + "</robot>\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- CSV


def write_vendor_csv(
    path: Path,
    log: Log,
    *,
    time: str = "t",
    time_unit: str = "s",
    position: str = "q{i}",
    velocity: str | None = "dq{i}",
    effort: str | None = "tau{i}",
    delimiter: str = ",",
    angle_scale: float = 1.0,
    extra_columns: dict[str, np.ndarray] | None = None,
    relative_time: bool = True,
) -> Path:
    """Write `log` in a vendor-like layout with the `csv` module (repr floats, exact)."""
    names = log.joint_names

    def cols(pattern: str) -> list[str]:
        return [
            pattern.replace("{i0}", str(k)).replace("{i}", str(k + 1)).replace("{joint}", j)
            for k, j in enumerate(names)
        ]

    t_ns = log.t_ns - (log.t_ns[0] if relative_time else 0)
    if time_unit == "ns":
        t_col: list[object] = [int(x) for x in t_ns]
    elif time_unit == "ms" and np.all(t_ns % 1_000_000 == 0):
        t_col = [int(x) // 1_000_000 for x in t_ns]
    else:
        scale = {"s": 1e-9, "ms": 1e-6, "us": 1e-3}[time_unit]
        t_col = [repr(float(x) * scale) for x in t_ns]
    header = [time]
    blocks = []
    header += cols(position)
    blocks.append(log.position * angle_scale)
    if velocity is not None and log.velocity is not None:
        header += cols(velocity)
        blocks.append(log.velocity * angle_scale)
    if effort is not None and log.effort is not None:
        header += cols(effort)
        blocks.append(log.effort)
    extra = extra_columns or {}
    header += list(extra)
    data = np.hstack(blocks + [np.asarray(v, dtype=float).reshape(-1, 1) for v in extra.values()])
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, delimiter=delimiter, lineterminator="\n")
        w.writerow(header)
        for tc, row in zip(t_col, data, strict=True):
            w.writerow([tc] + ["" if np.isnan(x) else repr(float(x)) for x in row])
    return path


# --------------------------------------------------------------------------- MCAP / bags


@dataclass
class JsMessage:
    """One JointState to write: stamp, names and arrays (lists), receive time."""

    stamp_ns: int
    names: list[str]
    position: list[float]
    velocity: list[float]
    effort: list[float]
    log_time_ns: int
    frame_id: str = ""


def set_cells(path: Path, cells: dict[tuple[int, int], str]) -> Path:
    """Rewrite a comma CSV with the cells {(line, column): text} replaced (line 0 is the header,
    so line k is data row k)."""
    lines = path.read_text().splitlines()
    for (row, col), text in cells.items():
        fields = lines[row].split(",")
        fields[col] = text
        lines[row] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return path


def messages_from_log(log: Log, log_time_ns: np.ndarray | None = None) -> list[JsMessage]:
    recv = log.t_ns if log_time_ns is None else log_time_ns
    out = []
    for i in range(log.n_samples):
        out.append(
            JsMessage(
                int(log.t_ns[i]),
                list(log.joint_names),
                log.position[i].tolist(),
                [] if log.velocity is None else log.velocity[i].tolist(),
                [] if log.effort is None else log.effort[i].tolist(),
                int(recv[i]),
            )
        )
    return out


def write_messages_mcap(
    path: Path,
    messages: Sequence[JsMessage],
    topic: str = "/joint_states",
    *,
    chunk_size: int = 1024 * 1024,
    compression: str = "zstd",
    other_topics: Sequence[str] = (),
    jointstate_topics: Sequence[str] = (),
) -> Path:
    """Write JointState messages with mcap-ros2-support (its own encoder), plus optional extra topics.

    `other_topics` get one std_msgs/msg/String message each; `jointstate_topics` one JointState.
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    kind = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE, "lz4": CompressionType.LZ4}[
        compression
    ]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=kind)
        schema = w.register_msgdef(JOINTSTATE_TYPE, JOINTSTATE_MSGDEF)
        for m in messages:
            w.write_message(
                topic=topic,
                schema=schema,
                message={
                    "header": {
                        "stamp": {"sec": m.stamp_ns // NS, "nanosec": m.stamp_ns % NS},
                        "frame_id": m.frame_id,
                    },
                    "name": m.names,
                    "position": m.position,
                    "velocity": m.velocity,
                    "effort": m.effort,
                },
                log_time=m.log_time_ns,
                publish_time=m.log_time_ns,
            )
        if other_topics:
            s = w.register_msgdef("std_msgs/msg/String", "string data\n")
            for t in other_topics:
                w.write_message(topic=t, schema=s, message={"data": "hello"}, log_time=1, publish_time=1)
        for t in jointstate_topics:
            w.write_message(
                topic=t,
                schema=schema,
                message={"header": {"stamp": {"sec": 1, "nanosec": 0}}, "name": ["x"], "position": [0.0]},
                log_time=1,
                publish_time=1,
            )
        w.finish()
    return path


def write_rosbags_bag(path: Path, log: Log, topic: str = "/joint_states", *, storage: str = "mcap") -> Path:
    """Write `log` as a rosbag2 bag directory with the independent `rosbags` writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    js = store.types[JOINTSTATE_TYPE]
    header = store.types["std_msgs/msg/Header"]
    stamp_t = store.types["builtin_interfaces/msg/Time"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    empty = np.zeros(0)
    with Writer(path, version=9 if storage == "mcap" else 8, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, js.__msgtype__, typestore=store)
        for i in range(log.n_samples):
            s = int(log.t_ns[i])
            msg = js(
                header=header(stamp=stamp_t(sec=s // NS, nanosec=s % NS), frame_id=""),
                name=list(log.joint_names),
                position=log.position[i].copy(),
                velocity=empty if log.velocity is None else log.velocity[i].copy(),
                effort=empty if log.effort is None else log.effort[i].copy(),
            )
            writer.write(conn, s, store.serialize_cdr(msg, js.__msgtype__))
    return path


def cdr_jointstate(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float] = (),
    effort: Sequence[float] = (),
    *,
    frame_id: str = "",
    big_endian: bool = False,
) -> bytes:
    """Encode one JointState as XCDR1 by hand (for big-endian and odd-layout payloads)."""
    e = ">" if big_endian else "<"
    out = bytearray(b"\x00\x00\x00\x00" if big_endian else b"\x00\x01\x00\x00")

    def align(n: int) -> None:
        while (len(out) - 4) % n:
            out.append(0)

    def string(s: str) -> None:
        align(4)
        b = s.encode() + b"\x00"
        out.extend(struct.pack(e + "I", len(b)))
        out.extend(b)

    out.extend(struct.pack(e + "iI", stamp_ns // NS, stamp_ns % NS))
    string(frame_id)
    align(4)
    out.extend(struct.pack(e + "I", len(names)))
    for name in names:
        string(name)
    for arr in (position, velocity, effort):
        align(4)
        out.extend(struct.pack(e + "I", len(arr)))
        if len(arr):
            align(8)
            out.extend(struct.pack(e + f"{len(arr)}d", *arr))
    return bytes(out)


def chunk_spans(path: Path) -> list[tuple[int, int, int, int]]:
    """(chunk start offset, chunk length, first log_time, last log_time) of an MCAP file's chunks."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return sorted(
        (c.chunk_start_offset, c.chunk_length, c.message_start_time, c.message_end_time)
        for c in summary.chunk_indexes
    )


def truncate_copy(src: Path, dst: Path, size: int) -> Path:
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def flip_byte(src: Path, dst: Path, offset: int) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def assert_same_log(got: Log, want: Log) -> None:
    """Same joints, the same integer times, bit-identical channels and the same effort kind."""
    assert got.joint_names == want.joint_names
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    for attr in ("position", "velocity", "effort"):
        a, b = getattr(got, attr), getattr(want, attr)
        assert (a is None) == (b is None), attr
        if b is not None:
            np.testing.assert_array_equal(a, b, err_msg=attr)
    assert got.effort_kind == want.effort_kind
