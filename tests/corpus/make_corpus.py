"""Generate the bad-input corpus: small awkward files and a manifest of what dynid must say about them.

Run from the repository root (deterministic: same bytes every run, no clock, seeded noise)::

    .venv/bin/python tests/corpus/make_corpus.py          # rewrite tests/corpus/cases/ and cases.toml
    .venv/bin/python tests/corpus/make_corpus.py --check  # exit 1 if the committed files differ

Each case is one file (or folder) under ``cases/`` named after the case id, and one ``[[case]]``
table in ``cases.toml``:

- ``id``, ``category``, ``description`` (one line);
- ``args``: the dynid command line. Placeholders: ``{cases}`` (this folder's ``cases/``),
  ``{robots}`` (``sample_data/robots``), ``{out}`` (an empty folder the test creates for outputs),
  and ``{good_model}``, ``{good_states}``, ``{good_stack}`` (made by the test from ``good_log.csv``
  with the real pipeline, so they always match the current file formats);
- ``exit_code``: 1 for bad input unless the case documents otherwise (2: click usage error;
  0: an awkward file dynid must read, e.g. an unchunked MCAP);
- ``message``: fragments (case-insensitive) the ``Error:`` line (or, for exit 0, stderr) must
  contain; ``names``: the file name the error line must name;
- ``output``: "absent" (no file may be left under ``{out}``) or "present" (exit-0 cases);
- ``forbid`` (optional): fragments the error line must not contain (wrong or unsafe advice).

Only numpy, the mcap writer, rosbags' ROS 1 writer and dynid's nominal inverse dynamics (for
consistent torques) are used to make the files, so they do not depend on the readers under test
(one Parquet file is kept as bytes: see `PARQUET_MISSING_COLUMN`).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
CASES_DIR = HERE / "cases"
MANIFEST = HERE / "cases.toml"
ROBOT = "{robots}/planar_2r.toml"
JOINTS = ("joint1", "joint2")


@dataclass
class Case:
    id: str
    category: str
    description: str
    args: list[str]
    exit_code: int = 1
    message: list[str] = field(default_factory=list)
    names: str | None = None
    output: str = "absent"
    forbid: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# signals


def motion(n: int, rate: float, *, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t (s), q, qd, qdd of a 2-joint sum of sines: persistently exciting, within ±3 rad, 3 rad/s."""
    t = np.arange(n) / rate
    freqs = np.array([0.23, 0.61, 1.07])
    rng = np.random.default_rng(seed)
    amp = np.array([[0.6, 0.35, 0.15], [0.7, 0.3, 0.2]])
    phase = rng.uniform(0, 2 * np.pi, size=amp.shape)
    w = 2 * np.pi * freqs
    arg = w[None, None, :] * t[:, None, None] + phase[None]
    q = (amp[None] * np.sin(arg)).sum(-1) + np.array([0.2, -0.3])
    qd = (amp[None] * w * np.cos(arg)).sum(-1)
    qdd = -(amp[None] * w**2 * np.sin(arg)).sum(-1)
    return t, q, qd, qdd


def torques(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *, seed: int = 11) -> np.ndarray:
    """Nominal torques of the shipped planar 2R plus 1 % seeded Gaussian noise."""
    from dynid.pipeline.dynamics.equations import inverse_dynamics
    from dynid.pipeline.model.load import load_robot

    model = load_robot(REPO / "sample_data" / "robots" / "planar_2r.toml")
    tau = inverse_dynamics(model, q, qd, qdd)
    rng = np.random.default_rng(seed)
    return tau + 0.01 * np.std(tau, axis=0) * rng.standard_normal(tau.shape)


def csv_text(header: list[str], rows: np.ndarray, fmt: str = "%.9g", delimiter: str = ",") -> str:
    lines = [delimiter.join(header)]
    lines += [delimiter.join(fmt % v for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def canonical(t: np.ndarray, q: np.ndarray, tau: np.ndarray | None = None) -> tuple[list[str], np.ndarray]:
    header = ["t", *(f"q_{j}" for j in JOINTS)]
    cols = [t[:, None], q]
    if tau is not None:
        header += [f"tau_{j}" for j in JOINTS]
        cols.append(tau)
    return header, np.hstack(cols)


# ---------------------------------------------------------------------------------------------
# MCAP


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

PARQUET_MISSING_COLUMN = (
    "UEFSMRUEFaAGFaAGTBVkFQASAAAAACo2/pyXF4CWwjb+nJcXAC1bN/6clxeAw/M3/pyXFwBajDj+nJcXgPAkOf6clxcAh705"
    "/pyXF4AdVjr+nJcXALTuOv6clxeASoc7/pyXFwDhHzz+nJcXgHe4PP6clxcADlE9/pyXF4Ck6T3+nJcXADuCPv6clxeA0Ro/"
    "/pyXFwBosz/+nJcXgP5LQP6clxcAleRA/pyXF4ArfUH+nJcXAMIVQv6clxeAWK5C/pyXFwDvRkP+nJcXgIXfQ/6clxcAHHhE"
    "/pyXF4CyEEX+nJcXAEmpRf6clxeA30FG/pyXFwB22kb+nJcXgAxzR/6clxcAowtI/pyXF4A5pEj+nJcXANA8Sf6clxeAZtVJ"
    "/pyXFwD9bUr+nJcXgJMGS/6clxcAKp9L/pyXF4DAN0z+nJcXAFfQTP6clxeA7WhN/pyXFwCEAU7+nJcXgBqaTv6clxcAsTJP"
    "/pyXF4BHy0/+nJcXAN5jUP6clxeAdPxQ/pyXFwALlVH+nJcXgKEtUv6clxcAOMZS/pyXF4DOXlP+nJcXFQAVZBVkLBVkFRAV"
    "BhUGHBgIgM5eU/6clxcYCAAAKjb+nJcXFgAoCIDOXlP+nJcXGAgAACo2/pyXFxERAAAAAgAAAGQBBg9AIAxEYRxIoixM4zxQ"
    "JE1UZV1Ypm1c531gKI5kaZ5oqq5s675wDAAAAAAVBBWgBhWgBkwVZBUAEgAAAAAAAAAAAAB7FK5H4XqEP3sUrkfhepQ/uR6F"
    "61G4nj97FK5H4XqkP5qZmZmZmak/uR6F61G4rj/sUbgeheuxP3sUrkfherQ/C9ejcD0Ktz+amZmZmZm5Pylcj8L1KLw/uR6F"
    "61G4vj+kcD0K16PAP+xRuB6F68E/NDMzMzMzwz97FK5H4XrEP8P1KFyPwsU/C9ejcD0Kxz9SuB6F61HIP5qZmZmZmck/4noU"
    "rkfhyj8pXI/C9SjMP3E9CtejcM0/uR6F61G4zj8AAAAAAADQP6RwPQrXo9A/SOF6FK5H0T/sUbgehevRP5DC9Shcj9I/NDMz"
    "MzMz0z/Xo3A9CtfTP3sUrkfhetQ/H4XrUbge1T/D9Shcj8LVP2dmZmZmZtY/C9ejcD0K1z+uR+F6FK7XP1K4HoXrUdg/9ihc"
    "j8L12D+amZmZmZnZPz4K16NwPdo/4noUrkfh2j+G61G4HoXbPylcj8L1KNw/zczMzMzM3D9xPQrXo3DdPxWuR+F6FN4/uR6F"
    "61G43j9dj8L1KFzfPxUAFWQVZCwVZBUQFQYVBhwYCF2PwvUoXN8/GAgAAAAAAAAAgBYAKAhdj8L1KFzfPxgIAAAAAAAAAIAR"
    "EQAAAAIAAABkAQYPQCAMRGEcSKIsTOM8UCRNVGVdWKZtXOd9YCiOZGmeaKqubOu+cAwAAAAAFQQVoAYVoAZMFWQVABIAAAAA"
    "AAAAAAAALMuLy66OuT+80j0j/23JPzS6upXN6dI/a2cr6Trs2D/wBUt06K7eP1pBpReNEeI/uRlGaW6d5D/N/r/ClPTmP0Go"
    "XZgDEek/7gwJj1Tt6j84Yy1MxYTsP8VVGqJD0+0/Sx7F+XfV7j8D4UTfzYjvP4ttLJt66+8/xULgx4H87z+2mC/Xt7vvP/AV"
    "vYHCKe8/VzgaHxdI7j9GtNHq9hjtP/ty6z9pn+s/CNeq2TPf6T8iL1gt0dznP5jRw/VkneU/scrPDa8m4z+7haC7/H7gPwyn"
    "JCQxWts/wOVdI3Jw1T/TMEjWuJ/OP1vVtm04EMI/LhCYgg9KpT8yLeg5N+Otv5cMt8oCMcS/dEz/EMla0L8fYrp+O3PWv/HR"
    "8ENBUty/QRsu7Gr04L+gwOz/VpTjv86zHy0uAua/rh7c3bk36L+9yOJ6Uy/qv9gS0N/y4+u/JYoBOjtR7b/vKEUxhnPuv4BA"
    "xz3tR++/uuxdE1HM779S7DcPX//vv/89DJqU4O+/pOsidkBw778VABVkFWQsFWQVEBUGFQYcGAjFQuDHgfzvPxgIUuw3D1//"
    "778WACgIxULgx4H87z8YCFLsNw9f/++/EREAAAACAAAAZAEGD0AgDERhHEiiLEzjPFAkTVRlXVimbVznfWAojmRpnmiqrmzr"
    "vnAMAAAAABUEGUw1ABgGc2NoZW1hFQYAFQQlAhgEdF9ucwAVCiUCGAF0ABUKJQIYCHFfam9pbnQxABZkGRwZPCYAHBUEGTUA"
    "BhAZGAR0X25zFQAWZBaiCBaiCCbIBiYIHBgIgM5eU/6clxcYCAAAKjb+nJcXFgAoCIDOXlP+nJcXGAgAACo2/pyXFxERABks"
    "FQQVABUCABUAFRAVAgA8KQYZJgBkAAAAJgAcFQoZNQAGEBkYAXQVABZkFqIIFqIIJuoOJqoIHBgIXY/C9Shc3z8YCAAAAAAA"
    "AACAFgAoCF2PwvUoXN8/GAgAAAAAAAAAgBERABksFQQVABUCABUAFRAVAgA8KQYZJgBkAAAAJgAcFQoZNQAGEBkYCHFfam9p"
    "bnQxFQAWZBaiCBaiCCaMFybMEBwYCMVC4MeB/O8/GAhS7DcPX//vvxYAKAjFQuDHgfzvPxgIUuw3D1//778REQAZLBUEFQAV"
    "AgAVABUQFQIAPCkGGSYAZAAAABbmGBZkJggW5hgAGRwYDEFSUk9XOnNjaGVtYRi4Ai8vLy8vK0FBQUFBUUFBQUFBQUFLQUF3"
    "QUJnQUZBQWdBQ2dBQUFBQUJCQUFNQUFBQUNBQUlBQUFBQkFBSUFBQUFCQUFBQUFNQUFBQjRBQUFBT0FBQUFBUUFBQUNrLy8v"
    "L0FBQUJBeEFBQUFBY0FBQUFCQUFBQUFBQUFBQUlBQUFBY1Y5cWIybHVkREVBQUFBQTJ2Ly8vd0FBQWdEVS8vLy9BQUFCQXhB"
    "QUFBQVlBQUFBQkFBQUFBQUFBQUFCQUFBQWRBQUdBQWdBQmdBR0FBQUFBQUFDQUJBQUZBQUlBQVlBQndBTUFBQUFFQUFRQUFB"
    "QUFBQUJBaEFBQUFBZ0FBQUFCQUFBQUFBQUFBQUVBQUFBZEY5dWN3QUFBQUFJQUF3QUNBQUhBQWdBQUFBQUFBQUJRQUFBQUE9"
    "PQAYIHBhcnF1ZXQtY3BwLWFycm93IHZlcnNpb24gMjYuMC4xGTwcAAAcAAAcAAAA+QIAAFBBUjE="
)
"""A canonical Parquet log of the 2R arm with only q_joint1 (no q_joint2): base64 of the bytes
pyarrow 26.0.1 wrote (`pq.write_table(table, f, compression="none")`, columns t_ns, t, q_joint1).
Kept as bytes: pyarrow stamps its version into the file, which would make the corpus depend on it."""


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
    import struct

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
    import tempfile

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


# ---------------------------------------------------------------------------------------------
# robot files


def urdf(joints_xml: str, links_xml: str, *, doctype: str = "") -> str:
    return f'<?xml version="1.0"?>\n{doctype}<robot name="corpus">\n{links_xml}{joints_xml}</robot>\n'


def link(
    name: str, mass: str = "1.0", inertia: tuple[str, ...] = ("0.01", "0", "0", "0.01", "0", "0.01")
) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (
        f'  <link name="{name}">\n    <inertial>\n      <origin xyz="0.1 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{mass}"/>\n'
        f'      <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>\n'
        "    </inertial>\n  </link>\n"
    )


def joint(name: str, parent: str, child: str, jtype: str = "revolute", extra: str = "") -> str:
    return (
        f'  <joint name="{name}" type="{jtype}">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        '    <origin xyz="0.3 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
        '    <limit lower="-3" upper="3" velocity="3" effort="50"/>\n'
        f"{extra}  </joint>\n"
    )


BASE_LINK = '  <link name="base"/>\n'
TWO_LINKS = BASE_LINK + link("link1") + link("link2")
TWO_JOINTS = joint("joint1", "base", "link1") + joint("joint2", "link1", "link2")


def toml_robot(drop: str | None = None, override: dict[str, str] | None = None) -> str:
    """The shipped 2R as a TOML, with one key of joint 2 dropped or overridden."""
    text = (REPO / "sample_data" / "robots" / "planar_2r.toml").read_text(encoding="utf-8")
    head, _, second = text.rpartition("[[joint]]")
    lines = []
    for line in second.splitlines():
        key = line.split("=", 1)[0].strip()
        if key == drop:
            continue
        if override and key in override:
            line = f"{key} = {override[key]}"
        lines.append(line)
    return head + "[[joint]]" + "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# the cases


def build() -> tuple[list[Case], dict[str, bytes]]:
    """Every case and the files it needs (relative path under cases/ → bytes)."""
    cases: list[Case] = []
    files: dict[str, bytes] = {}

    def add(case: Case, *named: bytes | str) -> None:
        """Register a case and its files, given as alternating name (under cases/), contents."""
        assert case.id not in {c.id for c in cases}, case.id
        assert len(named) % 2 == 0, case.id
        cases.append(case)
        for name, data in zip(named[::2], named[1::2], strict=True):
            assert isinstance(name, str)
            files[name] = data.encode() if isinstance(data, str) else data

    def ingest(src: str, *extra: str) -> list[str]:
        return ["ingest", ROBOT, f"{{cases}}/{src}", "-o", "{out}/log.csv", *extra]

    def identify(src: str, *extra: str, robot: str = ROBOT) -> list[str]:
        return ["identify", robot, f"{{cases}}/{src}", "-o", "{out}/run", *extra]

    # ---- a good log: the base of the data cases and of the test's good model/states/stack
    n, rate = 800, 100.0
    t, q, qd, qdd = motion(n, rate)
    tau = torques(q, qd, qdd)
    header, rows = canonical(t, q, tau)
    good = csv_text(header, rows)
    files["good_log.csv"] = good.encode()

    short_t, short_q = t[:200], q[:200]
    short_tau = tau[:200]
    sh, srows = canonical(short_t, short_q, short_tau)

    def with_rows(mutate: Callable[[np.ndarray], np.ndarray], h: list[str] = sh) -> str:
        return csv_text(h, mutate(srows.copy()))

    # ---- CSV
    add(
        Case("csv_empty", "csv", "an empty (0-byte) CSV", ingest("csv_empty.csv"), message=["empty"]),
        "csv_empty.csv",
        "",
    )
    add(
        Case(
            "csv_header_only",
            "csv",
            "a CSV with a header and no samples",
            ingest("csv_header_only.csv"),
            message=["no data"],
        ),
        "csv_header_only.csv",
        ",".join(sh) + "\n",
    )
    add(
        Case(
            "csv_missing_column",
            "csv",
            "the position column of joint2 is missing",
            ingest("csv_missing_column.csv"),
            message=["joint2"],
        ),
        "csv_missing_column.csv",
        csv_text([sh[0], sh[1], sh[3], sh[4]], srows[:, [0, 1, 3, 4]]),
    )
    add(
        Case(
            "csv_duplicated_column",
            "csv",
            "q_joint1 appears twice in the header",
            ingest("csv_duplicated_column.csv"),
            message=["q_joint1"],
        ),
        "csv_duplicated_column.csv",
        csv_text([*sh, "q_joint1"], np.hstack([srows, srows[:, 1:2] + 0.1])),
    )

    def cell(row: int, col: int, value: str, base: str | None = None) -> str:
        lines = (base or csv_text(sh, srows)).splitlines()
        parts = lines[row].split(",")
        parts[col] = value
        lines[row] = ",".join(parts)
        return "\n".join(lines) + "\n"

    add(
        Case(
            "csv_non_numeric",
            "csv",
            "a cell holds 'abc' instead of a number",
            ingest("csv_non_numeric.csv"),
            message=["q_joint2"],
        ),
        "csv_non_numeric.csv",
        cell(57, 2, "abc"),
    )
    add(
        Case(
            "csv_non_numeric_time",
            "csv",
            "a time cell holds '12:00:01'",
            ingest("csv_non_numeric_time.csv"),
            message=["t"],
        ),
        "csv_non_numeric_time.csv",
        cell(90, 0, "12:00:01"),
    )

    def nan_run(a: np.ndarray) -> np.ndarray:
        a[40:140, 1] = np.nan
        return a

    add(
        Case(
            "csv_nan_run",
            "csv",
            "one second of NaN in q_joint1 (longer than the masked-gap limit)",
            ingest("csv_nan_run.csv"),
            message=["gap"],
        ),
        "csv_nan_run.csv",
        with_rows(nan_run),
    )
    add(
        Case(
            "csv_inf",
            "csv",
            "an inf torque: the sample is masked, with a warning",
            ingest("csv_inf.csv"),
            exit_code=0,
            message=["dropped"],
            output="present",
        ),
        "csv_inf.csv",
        cell(33, 3, "inf"),
    )

    def backwards(a: np.ndarray) -> np.ndarray:
        a[100:, 0] -= 0.5
        return a

    add(
        Case(
            "csv_time_backwards",
            "csv",
            "time jumps back by 0.5 s at row 101",
            ingest("csv_time_backwards.csv"),
            message=["time"],
        ),
        "csv_time_backwards.csv",
        with_rows(backwards),
    )

    def duplicated(a: np.ndarray) -> np.ndarray:
        a[51, 0] = a[50, 0]
        return a

    add(
        Case(
            "csv_time_duplicated",
            "csv",
            "two samples share a time stamp",
            ingest("csv_time_duplicated.csv"),
            message=["time"],
        ),
        "csv_time_duplicated.csv",
        with_rows(duplicated),
    )

    def all_same_time(a: np.ndarray) -> np.ndarray:
        a[:, 0] = 3.0
        return a

    add(
        Case(
            "csv_time_constant",
            "csv",
            "every sample has the same time",
            ingest("csv_time_constant.csv"),
            message=["time"],
        ),
        "csv_time_constant.csv",
        with_rows(all_same_time),
    )

    def deg(a: np.ndarray) -> np.ndarray:
        a[:, 1:3] = np.degrees(a[:, 1:3])
        return a

    add(
        Case(
            "csv_degrees",
            "csv",
            "positions in degrees read as radians (far outside the joint limits)",
            ingest("csv_degrees.csv"),
            message=["limit"],
        ),
        "csv_degrees.csv",
        with_rows(deg),
    )

    def huge(a: np.ndarray) -> np.ndarray:
        a[60, 3] = 1e100
        return a

    add(
        Case(
            "csv_huge_value", "csv", "a torque of 1e100", ingest("csv_huge_value.csv"), message=["tau_joint1"]
        ),
        "csv_huge_value.csv",
        with_rows(huge),
    )
    add(
        Case(
            "csv_garbage_first_line",
            "csv",
            "a garbage line before the header",
            ingest("csv_garbage_first_line.csv"),
            message=["column"],
        ),
        "csv_garbage_first_line.csv",
        "#!@ exported by LabTool v2 ;;; \x7f\n" + csv_text(sh, srows),
    )
    truncated = csv_text(sh, srows)
    add(
        Case(
            "csv_truncated_last_line",
            "csv",
            "the last line is cut mid-number (a killed logger): that row is masked, with a warning",
            ingest("csv_truncated_last_line.csv"),
            exit_code=0,
            message=["dropped"],
            output="present",
        ),
        "csv_truncated_last_line.csv",
        truncated[: truncated.rstrip("\n").rfind(",") - 3],
    )
    add(
        Case("csv_binary", "csv", "random bytes with a .csv name", ingest("csv_binary.csv")),
        "csv_binary.csv",
        np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8).tobytes(),
    )
    add(
        Case(
            "csv_unknown_joints",
            "csv",
            "columns for joints the robot does not have (q_a, q_b)",
            ingest("csv_unknown_joints.csv"),
            message=["joint1"],
        ),
        "csv_unknown_joints.csv",
        csv_text(["t", "q_a", "q_b", "tau_a", "tau_b"], srows),
    )
    add(
        Case(
            "csv_wrong_delimiter",
            "csv",
            "--delimiter ';' on a comma-separated file",
            ingest("csv_wrong_delimiter.csv", "--delimiter", ";"),
            message=["column"],
        ),
        "csv_wrong_delimiter.csv",
        csv_text(sh, srows),
    )
    add(
        Case(
            "csv_pattern_no_placeholder",
            "csv",
            "--position 'q' has no {i}/{i0}/{joint} placeholder",
            ingest("csv_pattern_no_placeholder.csv", "--position", "q"),
            message=["{i}"],
        ),
        "csv_pattern_no_placeholder.csv",
        csv_text(["t", "q1", "q2"], srows[:, :3]),
    )
    add(
        Case(
            "csv_config_unknown_key",
            "csv",
            "a --config TOML with a misspelt setting",
            ingest("csv_good_short.csv", "--config", "{cases}/csv_config_unknown_key.toml"),
            message=["postion"],
            names="csv_config_unknown_key.toml",
        ),
        "csv_config_unknown_key.toml",
        '[ingest]\npostion = "q{i}"\n',
        "csv_good_short.csv",
        csv_text(sh, srows),
    )
    add(
        Case(
            "csv_config_syntax_error",
            "csv",
            "a --config TOML that is not valid TOML",
            ingest("csv_good_short.csv", "--config", "{cases}/csv_config_syntax_error.toml"),
            names="csv_config_syntax_error.toml",
        ),
        "csv_config_syntax_error.toml",
        '[ingest\nposition = "q{i}\n',
    )
    add(
        Case(
            "csv_bad_time_unit_option",
            "csv",
            "--time-unit fortnight is not a unit (usage error, exit 2)",
            ingest("csv_good_short.csv", "--time-unit", "fortnight"),
            exit_code=2,
            message=["fortnight"],
            names="--time-unit",
        )
    )

    # ---- MCAP
    msgs, stamps, _ = arm_messages()
    good_mcap = mcap_bytes(msgs, [Topic("/joint_states")])
    data_start = 8
    layout = mcap_records(good_mcap)
    chunks = [(o, n) for (o, op, n) in layout if op == 0x06]
    data_end = next(o for (o, op, _) in layout if op == 0x0F)
    cuts = [
        (
            "first_chunk",
            chunks[0][0] + chunks[0][1] // 2,
            "in the middle of its first chunk (nothing complete)",
        ),
        ("mid_data", chunks[3][0] + chunks[3][1] // 2, "in the middle of its fourth chunk"),
        ("last_chunk", chunks[-1][0] + chunks[-1][1] // 2, "in the middle of its last chunk"),
        ("summary", data_end + 200, "in the summary section (every chunk complete)"),
        ("footer", len(good_mcap) - 12, "in the footer"),
    ]
    for name, cut, where in cuts:
        cid = f"mcap_truncated_{name}"
        if name == "first_chunk":
            case = Case(cid, "mcap", f"an MCAP cut {where}", ingest(f"{cid}.mcap"), message=["truncated"])
        elif name in ("mid_data", "last_chunk"):
            case = Case(
                cid,
                "mcap",
                f"an MCAP cut {where}: the complete chunks are recovered, with a warning saying how many",
                ingest(f"{cid}.mcap"),
                exit_code=0,
                message=["truncated", "messages"],
                output="present",
            )
        else:
            case = Case(
                cid,
                "mcap",
                f"an MCAP cut {where}: every message is read",
                ingest(f"{cid}.mcap"),
                exit_code=0,
                output="present",
            )
        add(case, f"{cid}.mcap", good_mcap[:cut])
    add(
        Case("mcap_magic_only", "mcap", "only the 8-byte MCAP magic", ingest("mcap_magic_only.mcap")),
        "mcap_magic_only.mcap",
        good_mcap[:data_start],
    )
    flipped = bytearray(good_mcap)
    # a byte well inside the first chunk's records (a message payload float), not in a length field
    pos = good_mcap.find(msgs[3][2]) + 30
    flipped[pos] ^= 0x40
    add(
        Case(
            "mcap_flipped_byte",
            "mcap",
            "one flipped byte inside a chunk (CRC mismatch)",
            ingest("mcap_flipped_byte.mcap"),
            message=["crc"],
        ),
        "mcap_flipped_byte.mcap",
        bytes(flipped),
    )
    add(
        Case("mcap_garbage", "mcap", "random bytes with an .mcap name", ingest("mcap_garbage.mcap")),
        "mcap_garbage.mcap",
        np.random.default_rng(5).integers(0, 256, 4000, dtype=np.uint8).tobytes(),
    )
    add(
        Case(
            "mcap_bad_after_magic",
            "mcap",
            "the MCAP magic followed by garbage",
            ingest("mcap_bad_after_magic.mcap"),
        ),
        "mcap_bad_after_magic.mcap",
        good_mcap[:8] + np.random.default_rng(6).integers(0, 256, 600, dtype=np.uint8).tobytes(),
    )
    add(
        Case(
            "mcap_unchunked",
            "mcap",
            "an unchunked MCAP (rosbag2 fastwrite): must be read",
            ingest("mcap_unchunked.mcap"),
            exit_code=0,
            output="present",
        ),
        "mcap_unchunked.mcap",
        mcap_bytes(msgs, [Topic("/joint_states")], chunked=False),
    )
    add(
        Case(
            "mcap_ros2idl",
            "mcap",
            "the JointState schema stored as ros2idl: must be read (rosbags)",
            ingest("mcap_ros2idl.mcap"),
            exit_code=0,
            output="present",
        ),
        "mcap_ros2idl.mcap",
        mcap_bytes(msgs, [Topic("/joint_states", encoding="ros2idl", text=JOINTSTATE_IDL)]),
    )
    str_enc = _encoder("std_msgs/msg/String", STRING_MSGDEF)
    str_msgs = [("/chatter", int(s), str_enc({"data": f"hello {k}"})) for k, s in enumerate(stamps[:50])]
    add(
        Case(
            "mcap_not_jointstate",
            "mcap",
            "the only topic is a std_msgs/msg/String",
            ingest("mcap_not_jointstate.mcap"),
            message=["/chatter"],
        ),
        "mcap_not_jointstate.mcap",
        mcap_bytes(str_msgs, [Topic("/chatter", schema="std_msgs/msg/String", text=STRING_MSGDEF)]),
    )
    add(
        Case(
            "mcap_wrong_topic",
            "mcap",
            "--topic names a topic the file does not have",
            ingest("mcap_good.mcap", "--topic", "/arm/joint_states"),
            message=["/joint_states"],
        ),
        "mcap_good.mcap",
        good_mcap,
    )
    two = [(name, lt, p) for (_, lt, p) in msgs for name in ("/left/joint_states", "/right/joint_states")]
    add(
        Case(
            "mcap_two_jointstate_topics",
            "mcap",
            "two JointState topics and no --topic",
            ingest("mcap_two_jointstate_topics.mcap"),
            message=["--topic"],
        ),
        "mcap_two_jointstate_topics.mcap",
        mcap_bytes(two, [Topic("/left/joint_states"), Topic("/right/joint_states")]),
    )
    enc = _encoder("sensor_msgs/msg/JointState", JOINTSTATE_MSGDEF)
    _, q_, qd_, qdd_ = motion(120, 100.0)
    tau_ = torques(q_, qd_, qdd_)
    mixed = []
    for k, s in enumerate(stamps):
        mixed.append(("/joint_states", int(s), enc(jointstate(int(s), list(JOINTS), q_[k], qd_[k], tau_[k]))))
        if k % 2 == 0:
            gs = int(s) + 3_000_000
            mixed.append(("/joint_states", gs, enc(jointstate(gs, ["finger_joint"], [0.01], [0.0], [1.0]))))
    add(
        Case(
            "mcap_mixed_publishers",
            "mcap",
            "an arm and a gripper publishing on one topic: the gripper messages are ignored",
            ingest("mcap_mixed_publishers.mcap"),
            exit_code=0,
            output="present",
        ),
        "mcap_mixed_publishers.mcap",
        mcap_bytes(mixed, [Topic("/joint_states")]),
    )
    swapped = []
    for k, s in enumerate(stamps):
        order = [0, 1] if k % 3 else [1, 0]
        swapped.append(
            (
                "/joint_states",
                int(s),
                enc(
                    jointstate(
                        int(s), [JOINTS[i] for i in order], q_[k, order], qd_[k, order], tau_[k, order]
                    )
                ),
            )
        )
    add(
        Case(
            "mcap_joint_order_changes",
            "mcap",
            "the joint order changes every third message",
            ingest("mcap_joint_order_changes.mcap"),
            exit_code=0,
            output="present",
        ),
        "mcap_joint_order_changes.mcap",
        mcap_bytes(swapped, [Topic("/joint_states")]),
    )
    no_eff = [
        ("/joint_states", int(s), enc(jointstate(int(s), list(JOINTS), q_[k], qd_[k], ())))
        for k, s in enumerate(stamps)
    ]
    add(
        Case(
            "mcap_empty_effort",
            "mcap",
            "every effort array is empty: identify has no torque to fit",
            identify("mcap_empty_effort.mcap"),
            forbid=["dynid differentiate"],
            message=["effort"],
        ),
        "mcap_empty_effort.mcap",
        mcap_bytes(no_eff, [Topic("/joint_states")]),
    )
    add(
        Case(
            "mcap_no_messages",
            "mcap",
            "a JointState channel without a single message",
            ingest("mcap_no_messages.mcap"),
            message=["no messages"],
        ),
        "mcap_no_messages.mcap",
        mcap_bytes([], [Topic("/joint_states")]),
    )
    one_joint = [
        ("/joint_states", int(s), enc(jointstate(int(s), ["joint1"], q_[k, :1], qd_[k, :1], tau_[k, :1])))
        for k, s in enumerate(stamps)
    ]
    add(
        Case(
            "mcap_missing_joint",
            "mcap",
            "the messages never name joint2",
            ingest("mcap_missing_joint.mcap"),
            message=["joint2"],
        ),
        "mcap_missing_joint.mcap",
        mcap_bytes(one_joint, [Topic("/joint_states")]),
    )
    nan_pos = []
    for k, s in enumerate(stamps):
        pos_k = q_[k].copy()
        if 30 <= k < 100:
            pos_k[1] = np.nan
        nan_pos.append(
            ("/joint_states", int(s), enc(jointstate(int(s), list(JOINTS), pos_k, qd_[k], tau_[k])))
        )
    add(
        Case(
            "mcap_nan_run",
            "mcap",
            "one second of NaN positions (longer than the masked-gap limit)",
            ingest("mcap_nan_run.mcap"),
            message=["gap"],
        ),
        "mcap_nan_run.mcap",
        mcap_bytes(nan_pos, [Topic("/joint_states")]),
    )
    bad_cdr = [(tp, lt, p[: len(p) // 2]) for (tp, lt, p) in msgs]
    add(
        Case(
            "mcap_truncated_payloads",
            "mcap",
            "every CDR payload is cut in half",
            ingest("mcap_truncated_payloads.mcap"),
        ),
        "mcap_truncated_payloads.mcap",
        mcap_bytes(bad_cdr, [Topic("/joint_states")]),
    )
    zero = [
        ("/joint_states", int(s), enc(jointstate(0, list(JOINTS), q_[k], qd_[k], tau_[k])))
        for k, s in enumerate(stamps)
    ]
    add(
        Case(
            "mcap_zero_stamps",
            "mcap",
            "header.stamp is zero: log_time is used, with a warning",
            ingest("mcap_zero_stamps.mcap"),
            exit_code=0,
            message=["log_time"],
            output="present",
        ),
        "mcap_zero_stamps.mcap",
        mcap_bytes(zero, [Topic("/joint_states")]),
    )
    dup = [m for m in msgs for _ in range(2)]
    add(
        Case(
            "mcap_duplicated_messages",
            "mcap",
            "every message recorded twice: duplicates dropped",
            ingest("mcap_duplicated_messages.mcap"),
            exit_code=0,
            output="present",
        ),
        "mcap_duplicated_messages.mcap",
        mcap_bytes(dup, [Topic("/joint_states")]),
    )

    # ---- MCAP damage the fuzzer found (tests/fuzz): minimal, constructed reproductions
    def patched(data: bytes, opcode: int, field_offset: int, value: bytes, *, nth: int = 0) -> bytes:
        """`data` with bytes at `field_offset` of the body of the nth top-level record `opcode` replaced."""
        offset = [o for (o, op, _) in mcap_records(data) if op == opcode][nth]
        out = bytearray(data)
        start = offset + 9 + field_offset
        out[start : start + len(value)] = value
        return bytes(out)

    def without_summary_crc(data: bytes) -> bytes:
        # Footer = opcode, length, summary_start, summary_offset_start, summary_crc; crc 0 = "not computed".
        out = bytearray(data)
        out[-8 - 4 : -8] = bytes(4)
        return bytes(out)

    unchunked = mcap_bytes(
        msgs[:20], [Topic("/joint_states")], chunked=False, metadata={"effort_kind": "torque"}
    )
    huge = (0x7FFFFF00).to_bytes(4, "little")
    for cid, opcode, field_offset, what in (
        ("mcap_schema_record_cut", 0x03, 2, "a Schema record whose name length runs past the record"),
        ("mcap_channel_record_cut", 0x04, 4, "a Channel record whose topic length runs past the record"),
        ("mcap_metadata_record_cut", 0x0C, 0, "a Metadata record whose name length runs past the record"),
    ):
        add(
            Case(cid, "mcap", what, ingest(f"{cid}.mcap")),
            f"{cid}.mcap",
            patched(unchunked, opcode, field_offset, huge),
        )
    # ChunkIndex body: message_start_time, message_end_time, chunk_start_offset, chunk_length (u64 each), ...
    add(
        Case(
            "mcap_index_huge_chunk_length",
            "mcap",
            "the summary's chunk index claims a 2**62-byte chunk (a reader must not allocate it)",
            ingest("mcap_index_huge_chunk_length.mcap"),
        ),
        "mcap_index_huge_chunk_length.mcap",
        without_summary_crc(patched(good_mcap, 0x08, 24, (2**62).to_bytes(8, "little"))),
    )
    bad_schema = JOINTSTATE_MSGDEF.replace("uint32 nanosec", "uint32na nosec")
    add(
        Case(
            "mcap_bad_schema_text",
            "mcap",
            "the stored JointState schema text does not parse ('uint32na nosec')",
            ingest("mcap_bad_schema_text.mcap"),
            message=["schema"],
        ),
        "mcap_bad_schema_text.mcap",
        mcap_bytes(msgs[:20], [Topic("/joint_states", text=bad_schema)]),
    )
    wide = JOINTSTATE_MSGDEF.replace("int32 sec", "int64 sec")
    wide_enc = _encoder("sensor_msgs/msg/JointState", wide)
    overflow = [
        ("/joint_states", int(s), wide_enc(jointstate(int(s), list(JOINTS), q_[k], qd_[k], tau_[k])))
        for k, s in enumerate(stamps[:20])
    ]
    for k, (tp, lt, _) in enumerate(overflow):
        msg = jointstate(0, list(JOINTS), q_[k], qd_[k], tau_[k])
        msg["header"]["stamp"]["sec"] = 2**40 + k  # ns no longer fit in int64
        overflow[k] = (tp, lt, wide_enc(msg))
    add(
        Case(
            "mcap_stamp_overflow",
            "mcap",
            "a JointState variant with int64 sec whose stamps overflow int64 nanoseconds",
            ingest("mcap_stamp_overflow.mcap"),
            message=["stamp"],
        ),
        "mcap_stamp_overflow.mcap",
        mcap_bytes(overflow, [Topic("/joint_states", text=wide)]),
    )
    add(
        Case(
            "bag_no_metadata",
            "mcap",
            "a folder that is not a rosbag2 bag (no metadata.yaml, no .mcap)",
            ingest("bag_no_metadata"),
            message=["metadata.yaml"],
        ),
        "bag_no_metadata/README.txt",
        "not a bag\n",
    )
    add(
        Case(
            "bag_db3_garbage",
            "mcap",
            "random bytes named .db3 (a rosbag2 sqlite3 file)",
            ingest("bag_db3_garbage.db3"),
        ),
        "bag_db3_garbage.db3",
        np.random.default_rng(8).integers(0, 256, 2048, dtype=np.uint8).tobytes(),
    )
    add(
        Case(
            "bag_bad_metadata",
            "mcap",
            "a rosbag2 folder whose metadata.yaml is not YAML",
            ingest("bag_bad_metadata"),
            names="bag_bad_metadata",
        ),
        "bag_bad_metadata/metadata.yaml",
        "rosbag2_bagfile_information: [unclosed\n  - {\n",
        "bag_bad_metadata/bag_bad_metadata_0.mcap",
        good_mcap,
    )

    # ---- robot files (the robot is the first thing every command reads)
    def robot_case(
        cid: str, desc: str, ext: str, text: str, message: list[str], command: str = "trajectory"
    ) -> None:
        path = f"{{cases}}/{cid}.{ext}"
        if command == "trajectory":
            args = ["trajectory", path, "-o", "{out}/traj.csv", "--duration", "4"]
        elif command == "ingest":
            args = ["ingest", path, "{cases}/good_log.csv", "-o", "{out}/log.csv"]
        else:
            args = identify("good_log.csv", robot=path)
        add(Case(cid, "robot", desc, args, message=message, names=f"{cid}.{ext}"), f"{cid}.{ext}", text)

    bomb = "".join(f'  <!ENTITY lol{k} "{f"&lol{k - 1};" * 10}">\n' for k in range(1, 10))
    robot_case(
        "urdf_entity_bomb",
        "billion laughs: nested entity expansion in a URDF",
        "urdf",
        urdf(
            TWO_JOINTS,
            TWO_LINKS.replace('name="base"', 'name="&lol9;"'),
            doctype=f'<!DOCTYPE robot [\n  <!ENTITY lol0 "lol">\n{bomb}]>\n',
        ),
        ["entit"],
        command="ingest",
    )
    robot_case(
        "urdf_external_entity",
        "an external entity pointing at /etc/passwd",
        "urdf",
        urdf(
            TWO_JOINTS.replace('name="joint1"', 'name="&xxe;"'),
            TWO_LINKS,
            doctype='<!DOCTYPE robot [\n  <!ENTITY xxe SYSTEM "file:///etc/passwd">\n]>\n',
        ),
        ["entit"],
        command="ingest",
    )
    robot_case(
        "urdf_parameter_entity",
        "an external parameter entity (out-of-band XXE)",
        "urdf",
        urdf(
            TWO_JOINTS,
            TWO_LINKS,
            doctype="<!DOCTYPE robot [\n  <!ENTITY % ext SYSTEM "
            '"http://127.0.0.1:9/evil.dtd">\n  %ext;\n]>\n',
        ),
        ["DTD"],
    )
    robot_case(
        "urdf_floating_joint",
        "a floating joint",
        "urdf",
        urdf(joint("joint1", "base", "link1", "floating") + joint("joint2", "link1", "link2"), TWO_LINKS),
        ["floating"],
    )
    robot_case(
        "urdf_mimic_joint",
        "joint2 mimics joint1",
        "urdf",
        urdf(
            joint("joint1", "base", "link1")
            + joint("joint2", "link1", "link2", extra='    <mimic joint="joint1" multiplier="1"/>\n'),
            TWO_LINKS,
        ),
        ["mimic"],
    )
    robot_case(
        "urdf_zero_mass",
        "a moving link with zero mass",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1") + link("link2", mass="0")),
        ["mass"],
    )
    robot_case(
        "urdf_negative_mass",
        "a link with mass -1",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1", mass="-1") + link("link2")),
        ["mass"],
    )
    robot_case(
        "urdf_nan_mass",
        "a link with mass 'nan'",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1") + link("link2", mass="nan")),
        ["mass"],
    )
    robot_case(
        "urdf_non_positive_inertia",
        "an inertia tensor with a negative moment",
        "urdf",
        urdf(
            TWO_JOINTS,
            BASE_LINK + link("link1", inertia=("0.01", "0", "0", "-0.01", "0", "0.01")) + link("link2"),
        ),
        ["inertia"],
    )
    robot_case(
        "urdf_disconnected_link",
        "a link no joint connects to the tree",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS + link("orphan")),
        ["orphan"],
    )
    robot_case(
        "urdf_duplicate_joint",
        "two joints named joint1",
        "urdf",
        urdf(joint("joint1", "base", "link1") + joint("joint1", "link1", "link2"), TWO_LINKS),
        ["joint1"],
    )
    robot_case(
        "urdf_malformed",
        "a URDF cut in the middle of a tag",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS)[:300],
        ["xml"],
    )
    robot_case("urdf_empty", "an empty URDF file", "urdf", "", ["xml"])
    robot_case(
        "urdf_not_robot",
        "an XML file whose root is not <robot>",
        "urdf",
        '<?xml version="1.0"?>\n<launch><node pkg="x" type="y"/></launch>\n',
        ["robot"],
    )
    robot_case(
        "toml_missing_field",
        "a DH TOML whose second joint has no mass",
        "toml",
        toml_robot(drop="mass"),
        ["mass"],
    )
    robot_case(
        "toml_syntax_error",
        "a DH TOML that is not valid TOML",
        "toml",
        toml_robot().replace('name = "joint2"', 'name = "joint2'),
        ["toml"],
        command="identify",
    )
    robot_case(
        "toml_negative_inertia",
        "a DH TOML with a negative principal moment",
        "toml",
        toml_robot(override={"inertia": "[0.001125, 0.0, 0.0, -0.033896, 0.0, 0.033896]"}),
        ["inertia"],
    )
    robot_case(
        "toml_string_mass",
        'a DH TOML with mass = "heavy"',
        "toml",
        toml_robot(override={"mass": '"heavy"'}),
        ["mass"],
    )
    robot_case(
        "urdf_unknown_encoding",
        "an XML declaration naming an unknown encoding (found by the fuzzer)",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS).replace('version="1.0"?>', 'version="1.0" encoding="utf-4"?>'),
        ["encoding"],
    )
    robot_case(
        "urdf_multibyte_encoding",
        "a URDF declared as shift_jis, which expat cannot read (found by the fuzzer)",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS).replace('version="1.0"?>', 'version="1.0" encoding="shift_jis"?>'),
        ["encoding"],
    )
    robot_case(
        "robot_unknown_extension", "a robot file with a .yaml extension", "yaml", "name: arm\n", ["yaml"]
    )

    # ---- data that cannot identify the model (identify on the shipped 2R)
    def log_of(qq: np.ndarray, tt: np.ndarray = t) -> str:
        qd_n = np.gradient(qq, tt, axis=0)
        qdd_n = np.gradient(qd_n, tt, axis=0)
        h, r = canonical(tt, qq, torques(qq, qd_n, qdd_n))
        return csv_text(h, r)

    frozen = q.copy()
    frozen[:, 1] = 0.4
    add(
        Case(
            "data_joint_never_moves",
            "data",
            "joint2 never moves: its parameters are not excited",
            identify("data_joint_never_moves.csv"),
            message=["joint2"],
        ),
        "data_joint_never_moves.csv",
        log_of(frozen),
    )
    static = np.tile(np.array([[0.2, -0.3]]), (n, 1))
    add(
        Case(
            "data_static_log",
            "data",
            "a log where nothing moves",
            identify("data_static_log.csv"),
            message=["excit"],
        ),
        "data_static_log.csv",
        log_of(static),
    )
    add(
        Case(
            "data_shorter_than_filter",
            "data",
            "12 samples, shorter than the filter needs",
            identify("data_shorter_than_filter.csv"),
            message=["short"],
        ),
        "data_shorter_than_filter.csv",
        csv_text(header, rows[:12]),
    )
    mono = q.copy()
    mono[:, 1] = -2.5 + 5.0 * t / t[-1]
    add(
        Case(
            "data_one_direction",
            "data",
            "joint2 only ever turns one way: its Coulomb and offset columns coincide (rank-deficient)",
            identify("data_one_direction.csv"),
            message=["joint2"],
        ),
        "data_one_direction.csv",
        log_of(mono),
    )
    add(
        Case(
            "data_no_torque",
            "data",
            "a log with positions only: nothing to fit",
            identify("data_no_torque.csv"),
            forbid=["dynid differentiate"],
            message=["effort"],
        ),
        "data_no_torque.csv",
        csv_text(header[:3], rows[:, :3]),
    )
    gap = rows.copy()
    gap[400:, 0] += 5.0
    add(
        Case(
            "data_huge_gap",
            "data",
            "a 5 s hole in the middle of the log (refused, not interpolated)",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/data_huge_gap.csv",
                "-o",
                "{out}/states.csv",
            ],
            message=["gap"],
        ),
        "data_huge_gap.csv",
        csv_text(header, gap),
    )
    add(
        Case(
            "data_differentiate_short",
            "data",
            "differentiate a 12-sample log",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/data_shorter_than_filter.csv",
                "-o",
                "{out}/states.csv",
            ],
            message=["short"],
            names="data_shorter_than_filter.csv",
        )
    )
    add(
        Case(
            "data_cutoff_above_nyquist",
            "data",
            "--cutoff 80 Hz on a 100 Hz log",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/good_log.csv",
                "-o",
                "{out}/states.csv",
                "--cutoff",
                "80",
            ],
            message=["cutoff"],
            names="",
        )
    )

    # ---- stage files (regressor .npz, model.json, trajectory CSV)
    add(
        Case(
            "regressor_not_states",
            "stage",
            "a raw log (no qd_/qdd_) given to regressor",
            ["regressor", ROBOT, "{cases}/good_log.csv", "-o", "{out}/reg.npz"],
            message=["velocity"],
            names="good_log.csv",
        )
    )
    obj = np.empty(2, dtype=object)
    obj[:] = [{"a": 1}, "b"]
    buf = io.BytesIO()
    np.savez(buf, header=np.array('{"format": "dynid-stack"}'), r_factors=obj)
    add(
        Case(
            "solve_pickled_npz",
            "stage",
            "an .npz with a pickled object array (never unpickled)",
            ["solve", "{cases}/solve_pickled_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_pickled_npz.npz",
        buf.getvalue(),
    )
    add(
        Case(
            "solve_text_npz",
            "stage",
            "a text file named .npz",
            ["solve", "{cases}/solve_text_npz.npz", "-o", "{out}/model.json"],
            forbid=["allow_pickle"],
            message=["npz"],
        ),
        "solve_text_npz.npz",
        "this is not a numpy archive\n",
    )
    zbuf = io.BytesIO()
    with zipfile.ZipFile(zbuf, "w") as zf:
        zf.writestr(zipfile.ZipInfo("hello.txt", date_time=(1980, 1, 1, 0, 0, 0)), "not an array")
    add(
        Case(
            "solve_zip_not_npz",
            "stage",
            "a zip archive without arrays",
            ["solve", "{cases}/solve_zip_not_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_zip_not_npz.npz",
        zbuf.getvalue(),
    )
    abuf = io.BytesIO()
    np.savez(abuf, a=np.arange(3.0))
    add(
        Case(
            "solve_foreign_npz",
            "stage",
            "somebody else's .npz (arrays, no dynid header)",
            ["solve", "{cases}/solve_foreign_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_foreign_npz.npz",
        abuf.getvalue(),
    )
    tbuf = abuf.getvalue()
    add(
        Case(
            "solve_truncated_npz",
            "stage",
            "an .npz cut in half",
            ["solve", "{cases}/solve_truncated_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_truncated_npz.npz",
        tbuf[: len(tbuf) // 2],
    )
    add(
        Case(
            "report_not_json",
            "stage",
            "a model.json that is not JSON",
            ["report", "{cases}/report_not_json.json", "-o", "{out}/report.md"],
            message=["json"],
        ),
        "report_not_json.json",
        "{'parameters': [1, 2,\n",
    )
    add(
        Case(
            "report_foreign_json",
            "stage",
            "valid JSON that is not a dynid model",
            ["report", "{cases}/report_foreign_json.json", "-o", "{out}/report.html"],
            message=["model"],
        ),
        "report_foreign_json.json",
        json.dumps({"parameters": [1, 2, 3]}) + "\n",
    )
    add(
        Case(
            "predict_other_robot",
            "stage",
            "a 2R model.json used with the PR robot",
            ["predict", "{robots}/pr.toml", "{good_model}", "{cases}/good_log.csv", "-o", "{out}/pred.csv"],
            message=["joint"],
            names="model.json",
        )
    )
    add(
        Case(
            "validate_log_other_robot",
            "stage",
            "validate on a log whose joints are not the robot's",
            ["validate", ROBOT, "{good_model}", "{cases}/csv_unknown_joints.csv"],
            message=["joint1"],
            names="csv_unknown_joints.csv",
        )
    )
    traj_t, traj_q, traj_qd, traj_qdd = motion(300, 100.0)
    th = ["t", *(f"{p}_{j}" for p in ("q", "qd", "qdd") for j in JOINTS)]
    traj = np.hstack([traj_t[:, None], traj_q, traj_qd, traj_qdd])
    add(
        Case(
            "simulate_traj_other_robot",
            "stage",
            "a 2R trajectory given to the PR robot",
            ["simulate", "{robots}/pr.toml", "{cases}/simulate_traj_2r.csv", "-o", "{out}/log.csv"],
            message=["rail"],
            names="simulate_traj_2r.csv",
        ),
        "simulate_traj_2r.csv",
        csv_text(th, traj),
    )
    bad_traj = traj.copy()
    bad_traj[120:, 2] = np.nan
    add(
        Case(
            "simulate_traj_nan",
            "stage",
            "a trajectory with NaN positions",
            ["simulate", ROBOT, "{cases}/simulate_traj_nan.csv", "-o", "{out}/log.mcap"],
            message=["q_joint2"],
        ),
        "simulate_traj_nan.csv",
        csv_text(th, bad_traj),
    )
    add(
        Case(
            "trajectory_start_outside_limits",
            "stage",
            "--start 5,0 is outside joint1's limits [-3, 3]",
            ["trajectory", ROBOT, "-o", "{out}/traj.csv", "--duration", "4", "--start", "5,0"],
            message=["joint1"],
            names="",
        )
    )
    add(
        Case(
            "trajectory_limits_too_tight",
            "stage",
            "a 1e-4 rad/s velocity limit cannot excite anything",
            ["trajectory", ROBOT, "-o", "{out}/traj.csv", "--duration", "4", "--velocity-limit", "1e-4"],
            message=["limit"],
            names="",
        )
    )
    # ---- readers of issue-14 inputs: field paths, ROS 1, Parquet, windows, headerless, time units
    js_msgs, _, _ = arm_messages(60)
    add(
        Case(
            "bag_unknown_field_path",
            "bag",
            "--position-field names a field the JointState does not have",
            ingest(
                "bag_unknown_field_path.mcap", "--topic", "/joint_states", "--position-field", "positionz"
            ),
            message=["no field 'positionz'", "position"],
            names="bag_unknown_field_path.mcap",
        ),
        "bag_unknown_field_path.mcap",
        mcap_bytes(js_msgs, [Topic("/joint_states")]),
    )
    arm_enc = _encoder("corpus_msgs/msg/ArmState", ARM_STATE_MSGDEF)
    t_arm, q_arm, _, _ = motion(40, 100.0)
    arm_msgs = []
    for k in range(40):
        stamp = 1_700_000_000_000_000_000 + round(t_arm[k] * 1e9)
        payload = arm_enc(
            {
                "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": ""},
                "joint_names": list(JOINTS),
                # One value too many: a driver that appends a gripper to the arm's array.
                "feedback": {"positions": [float(q_arm[k, 0]), float(q_arm[k, 1]), 0.0], "velocities": []},
            }
        )
        arm_msgs.append(("/arm/controller_state", stamp, payload))
    add(
        Case(
            "bag_field_wrong_length",
            "bag",
            "feedback.positions has 3 values for 2 joint_names",
            ingest(
                "bag_field_wrong_length.mcap",
                "--topic",
                "/arm/controller_state",
                "--position-field",
                "feedback.positions",
            ),
            message=["feedback.positions", "3 values", "2 names"],
            names="bag_field_wrong_length.mcap",
        ),
        "bag_field_wrong_length.mcap",
        mcap_bytes(
            arm_msgs,
            [Topic("/arm/controller_state", schema="corpus_msgs/msg/ArmState", text=ARM_STATE_MSGDEF)],
        ),
    )
    ros1 = ros1_bag_bytes(t[:60], q[:60], tau[:60])
    add(
        Case(
            "ros1_truncated",
            "bag",
            "a ROS 1 bag cut at half its length (recorder killed: no index)",
            ingest("ros1_truncated.bag"),
            message=["ROS 1 bag", "truncated", "rosbag reindex"],
            names="ros1_truncated.bag",
        ),
        "ros1_truncated.bag",
        ros1[: len(ros1) // 2],
    )
    import base64

    add(
        Case(
            "parquet_missing_columns",
            "parquet",
            "a canonical Parquet log without the q_joint2 column",
            ingest("parquet_missing_columns.parquet"),
            message=["missing column", "q_joint2"],
            names="parquet_missing_columns.parquet",
        ),
        "parquet_missing_columns.parquet",
        base64.b64decode("".join(PARQUET_MISSING_COLUMN)),
    )
    add(
        Case(
            "window_empty",
            "window",
            "--window 100:200 on a log of 8 s",
            ingest("good_log.csv", "--window", "100:200"),
            message=["--window 100:200 holds no sample", "lasts"],
            names="good_log.csv",
        )
    )
    add(
        Case(
            "csv_headerless",
            "csv",
            "a CSV without a header row, read without --columns",
            ingest("csv_headerless.csv"),
            message=["no header row", "--columns"],
            names="csv_headerless.csv",
        ),
        "csv_headerless.csv",
        good.split("\n", 1)[1],
    )
    # 10 001 rows: the 10 kHz reading must last 1 s to be as plausible as the 10 Hz one.
    amb_t = np.arange(10_001) * 100
    amb = np.column_stack([amb_t, np.outer(np.arange(10_001) % 100, [1e-2, 2e-2])])
    add(
        Case(
            "csv_time_unit_ambiguous",
            "csv",
            "time column 'time' stepping by 100: 10 Hz in ms or 10 kHz in µs",
            ingest("csv_time_unit_ambiguous.csv", "--time", "time", "--position", "q_{joint}"),
            message=["cannot tell the unit", "--time-unit"],
            names="csv_time_unit_ambiguous.csv",
        ),
        "csv_time_unit_ambiguous.csv",
        csv_text(["time", "q_joint1", "q_joint2"], amb, fmt="%.6g"),
    )
    # ---- output paths that cannot be written
    add(
        Case(
            "output_parent_is_a_file",
            "output",
            "-o under a path that is a regular file (good_log.csv/log.csv)",
            ["ingest", ROBOT, "{cases}/good_log.csv", "-o", "{cases}/good_log.csv/log.csv"],
            message=["good_log.csv"],
            names="",
        )
    )
    add(
        Case(
            "output_is_a_directory",
            "output",
            "-o names an existing folder (usage error, exit 2)",
            ["ingest", ROBOT, "{cases}/good_log.csv", "-o", "{out}"],
            exit_code=2,
            message=["directory"],
            names="",
        )
    )
    add(
        Case(
            "identify_output_is_a_file",
            "output",
            "identify -o names an existing file, not a folder (usage error, exit 2)",
            ["identify", ROBOT, "{cases}/good_log.csv", "-o", "{cases}/good_log.csv"],
            exit_code=2,
            message=["file"],
            names="good_log.csv",
        )
    )
    return cases, files


# ---------------------------------------------------------------------------------------------
# manifest


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(value)


def manifest_text(cases: list[Case]) -> str:
    lines = [
        "# The bad-input corpus: generated by tests/corpus/make_corpus.py — do not edit by hand.",
        "# Run by tests/test_bad_input_corpus.py; see make_corpus.py for the fields and placeholders.",
        "",
    ]
    for c in cases:
        lines.append("[[case]]")
        for key in (
            "id",
            "category",
            "description",
            "args",
            "exit_code",
            "message",
            "names",
            "output",
            "forbid",
        ):
            value = getattr(c, key)
            if value is None or (key == "forbid" and not value):
                continue
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def expected_files() -> dict[Path, bytes]:
    cases, files = build()
    out = {CASES_DIR / name: data for name, data in files.items()}
    out[MANIFEST] = manifest_text(cases).encode()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed corpus differs")
    args = parser.parse_args(argv)
    want = expected_files()
    have = {p: p.read_bytes() for p in CASES_DIR.rglob("*") if p.is_file()} if CASES_DIR.exists() else {}
    if MANIFEST.exists():
        have[MANIFEST] = MANIFEST.read_bytes()
    stale = sorted(str(p.relative_to(HERE)) for p in set(want) | set(have) if want.get(p) != have.get(p))
    if args.check:
        if stale:
            print(
                f"tests/corpus: {len(stale)} file(s) stale ({', '.join(stale[:5])}); "
                "run tests/corpus/make_corpus.py",
                file=sys.stderr,
            )
            return 1
        return 0
    for p in set(have) - set(want):
        p.unlink()
    for p, data in want.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        if have.get(p) != data:
            p.write_bytes(data)
    print(
        f"tests/corpus: {len(want) - 1} files, {manifest_text(build()[0]).count('[[case]]')} cases; "
        f"{len(stale)} rewritten",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
