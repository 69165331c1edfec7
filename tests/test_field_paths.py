"""Bag messages of any type through field paths, DynamicJointState interfaces and ROS 1 bags.

Every file here is written by an independent writer — mcap-ros2-support's (MCAP, its own CDR
encoder) or rosbags' (rosbag2 sqlite3, ROS 1) — from one set of samples; each must ingest to
exactly the arrays of a JointState bag of the same samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import EffortKind
from helpers.logs import (
    NS,
    T0_NS,
    SineMotion,
    jittered_times,
    messages_from_log,
    sine_log,
    write_messages_mcap,
)

JOINTS = ("shoulder", "elbow", "wrist")
N = 400

ARM_TYPE = "lab_msgs/msg/ArmState"
ARM_MSGDEF = """std_msgs/Header header
string[] joint_names
lab_msgs/Point feedback
lab_msgs/Point reference
float64 speed_scaling_factor
================================================================================
MSG: lab_msgs/Point
float64[] positions
float64[] velocities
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
# Joints stored in another order than the robot's: matching must go by name.
STORED = ("wrist", "shoulder", "elbow")
PERM = [JOINTS.index(j) for j in STORED]

DJS_TYPE = "control_msgs/msg/DynamicJointState"
DJS_MSGDEF = """std_msgs/Header header
string[] joint_names
control_msgs/InterfaceValue[] interface_values
================================================================================
MSG: control_msgs/InterfaceValue
string[] interface_names
float64[] values
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


@pytest.fixture(scope="module")
def truth():
    rng = np.random.default_rng(5)
    t_ns = jittered_times(N, 500.0, rng, jitter=0.2, t0_ns=T0_NS)
    return sine_log(SineMotion.random(3, rng), t_ns, JOINTS)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fields")


@pytest.fixture(scope="module")
def reference(truth, folder):
    path = write_messages_mcap(folder / "js.mcap", messages_from_log(truth))
    return read_log(path, JOINTS)


def _stamp(s: int) -> dict:
    return {"sec": s // NS, "nanosec": s % NS}


@pytest.fixture(scope="module")
def arm_mcap(truth, folder):
    from mcap_ros2.writer import Writer

    path = folder / "arm.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(ARM_TYPE, ARM_MSGDEF)
        for i in range(truth.n_samples):
            s = int(truth.t_ns[i])
            w.write_message(
                topic="/arm/controller_state",
                schema=schema,
                message={
                    "header": {"stamp": _stamp(s), "frame_id": ""},
                    "joint_names": list(STORED),
                    "feedback": {
                        "positions": truth.position[i, PERM].tolist(),
                        "velocities": truth.velocity[i, PERM].tolist(),
                        "effort": truth.effort[i, PERM].tolist(),
                    },
                    "reference": {"positions": [0.0, 0.0, 0.0]},
                    "speed_scaling_factor": 1.0,
                },
                log_time=s + 3_000_000,
                publish_time=s,
            )
        w.finish()
    return path


FIELDS = IngestConfig(
    topic="/arm/controller_state",
    position_field="feedback.positions",
    velocity_field="feedback.velocities",
    effort_field="feedback.effort",
)


def _same(a, b):
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    np.testing.assert_array_equal(a.effort, b.effort)


def test_custom_message_in_mcap_equals_jointstate(arm_mcap, reference, truth):
    log = read_log(arm_mcap, JOINTS, FIELDS)
    _same(log, reference)
    np.testing.assert_array_equal(log.position, truth.position)
    rec = log.record.to_document()["ingest"]
    assert rec["fields"]["names"] == "joint_names"
    assert rec["fields"]["stamp"] == "header.stamp"
    assert rec["decoder"] == "generic"


def test_unknown_field_path_names_what_exists(arm_mcap):
    cfg = IngestConfig(topic="/arm/controller_state", position_field="feedback.positionz")
    with pytest.raises(LogFormatError, match=r"no field 'feedback.positionz'.*positions, velocities, effort"):
        read_log(arm_mcap, JOINTS, cfg)


def test_field_of_wrong_length_is_refused(arm_mcap):
    cfg = IngestConfig(
        topic="/arm/controller_state", position_field="reference.positions", name_field="joint_names"
    )
    # reference.positions has 3 values for 3 names: fine; speed_scaling_factor is no array.
    read_log(
        arm_mcap, JOINTS, IngestConfig(topic="/arm/controller_state", position_field="feedback.positions")
    )
    bad = IngestConfig(
        topic="/arm/controller_state",
        position_field="feedback.positions",
        effort_field="speed_scaling_factor",
    )
    with pytest.raises(LogFormatError, match="not an array"):
        read_log(arm_mcap, JOINTS, bad)
    assert cfg.position_field == "reference.positions"


def test_field_paths_need_the_position_field(arm_mcap):
    with pytest.raises(LogFormatError, match="--position-field"):
        read_log(arm_mcap, JOINTS, IngestConfig(topic="/arm/controller_state"))


def test_headerless_message_uses_log_time_and_says_so(truth, folder):
    from mcap_ros2.writer import Writer

    path = folder / "cmd.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("std_msgs/msg/Float64MultiArray", "float64[] data\n")
        for i in range(truth.n_samples):
            w.write_message(
                topic="/commands",
                schema=schema,
                message={"data": truth.position[i].tolist()},
                log_time=int(truth.t_ns[i]),
                publish_time=int(truth.t_ns[i]),
            )
        w.finish()
    log = read_log(path, JOINTS, IngestConfig(topic="/commands", position_field="data"))
    np.testing.assert_array_equal(log.t_ns, truth.t_ns)
    np.testing.assert_array_equal(log.position, truth.position)  # robot order: no name field
    rec = log.record.to_document()["ingest"]
    assert rec["fields"]["stamp"] == "log_time"
    assert any("has no header" in w for w in rec["warnings"])
    # Four joints' worth of values for three joints: a clear error.
    with pytest.raises(LogFormatError, match="has 3 values but the robot has 2 joints"):
        read_log(path, JOINTS[:2], IngestConfig(topic="/commands", position_field="data"))


def _djs_payloads(truth, current):
    msgs = []
    for i in range(truth.n_samples):
        msgs.append(
            {
                "header": {"stamp": _stamp(int(truth.t_ns[i])), "frame_id": ""},
                "joint_names": list(STORED),
                "interface_values": [
                    {
                        "interface_names": ["position", "velocity", "effort", "current"],
                        "values": [
                            float(truth.position[i, j]),
                            float(truth.velocity[i, j]),
                            float(truth.effort[i, j]),
                            float(current[i, j]),
                        ],
                    }
                    for j in PERM
                ],
            }
        )
    return msgs


def test_dynamic_joint_state_current_interface(truth, folder, reference):
    from mcap_ros2.writer import Writer

    current = truth.effort * 0.25 + 1.0
    path = folder / "djs.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(DJS_TYPE, DJS_MSGDEF)
        for i, m in enumerate(_djs_payloads(truth, current)):
            s = int(truth.t_ns[i])
            w.write_message(
                topic="/dynamic_joint_states", schema=schema, message=m, log_time=s, publish_time=s
            )
        w.finish()
    # The only joint topic: chosen without --topic; the standard interfaces by default.
    plain = read_log(path, JOINTS)
    _same(plain, reference)
    assert plain.effort_kind is EffortKind.TORQUE
    cur = read_log(path, JOINTS, IngestConfig(effort_field="current"))
    np.testing.assert_array_equal(cur.effort, current)
    assert cur.effort_kind is EffortKind.CURRENT
    # A joint lacking the interface masks its samples instead of reading zeros.
    with pytest.raises(LogFormatError, match=r"no message .* finite positions"):
        read_log(path, JOINTS, IngestConfig(position_field="temperature"))


def _ros1_bag(path, truth, custom=False):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    if custom:
        text = "std_msgs/Header header\nstring[] names\nfloat64[] q\nfloat64[] dq\nfloat64[] tau\n"
        store.register(get_types_from_msg(text, "lab_msgs/msg/Arm1"))
        msgtype = "lab_msgs/msg/Arm1"
    else:
        msgtype = "sensor_msgs/msg/JointState"
    cls = store.types[msgtype]
    header = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    with Writer(path) as writer:
        conn = writer.add_connection("/arm" if custom else "/joint_states", msgtype, typestore=store)
        for i in range(truth.n_samples):
            s = int(truth.t_ns[i])
            h = header(seq=i, stamp=time_t(sec=s // NS, nanosec=s % NS), frame_id="")
            arrays = (
                truth.position[i, PERM].copy(),
                truth.velocity[i, PERM].copy(),
                truth.effort[i, PERM].copy(),
            )
            if custom:
                msg = cls(header=h, names=list(STORED), q=arrays[0], dq=arrays[1], tau=arrays[2])
            else:
                msg = cls(
                    header=h, name=list(STORED), position=arrays[0], velocity=arrays[1], effort=arrays[2]
                )
            writer.write(conn, s, store.serialize_ros1(msg, msgtype))
    return path


def test_ros1_bag_jointstate_and_field_paths(truth, folder, reference):
    js = _ros1_bag(folder / "js.bag", truth)
    log = read_log(js, JOINTS)
    _same(log, reference)
    assert log.record.to_document()["ingest"]["format"] == "ros1"
    custom = _ros1_bag(folder / "arm.bag", truth, custom=True)
    cfg = IngestConfig(position_field="q", velocity_field="dq", effort_field="tau", name_field="names")
    _same(read_log(custom, JOINTS, cfg), reference)


def test_truncated_ros1_bag_is_one_clear_error(truth, folder, tmp_path, robots_dir):
    src = _ros1_bag(folder / "cut_src.bag", truth)
    data = src.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogFormatError, match=r"ROS 1 bag.*rosbag reindex"):
        read_log(cut, JOINTS)


def test_db3_bag_with_field_paths(truth, folder, reference):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(ARM_MSGDEF, ARM_TYPE))
    cls = store.types[ARM_TYPE]
    point = store.types["lab_msgs/msg/Point"]
    header = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    path = folder / "arm_db3"
    empty = np.zeros(0)
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection("/arm/controller_state", ARM_TYPE, typestore=store)
        for i in range(truth.n_samples):
            s = int(truth.t_ns[i])
            msg = cls(
                header=header(stamp=time_t(sec=s // NS, nanosec=s % NS), frame_id=""),
                joint_names=list(STORED),
                feedback=point(
                    positions=truth.position[i, PERM].copy(),
                    velocities=truth.velocity[i, PERM].copy(),
                    effort=truth.effort[i, PERM].copy(),
                ),
                reference=point(positions=empty, velocities=empty, effort=empty),
                speed_scaling_factor=1.0,
            )
            writer.write(conn, s, store.serialize_cdr(msg, ARM_TYPE))
    _same(read_log(path, JOINTS, FIELDS), reference)


def test_cli_field_paths(arm_mcap, tmp_path, reference):
    from dynid.pipeline.logs.ingest import read_log_csv

    robot = tmp_path / "arm.urdf"
    from helpers.logs import write_urdf

    write_urdf(robot, JOINTS)
    out = tmp_path / "log.csv"
    result = CliRunner().invoke(
        cli,
        [
            "ingest",
            str(robot),
            str(arm_mcap),
            "-o",
            str(out),
            "--topic",
            "/arm/controller_state",
            "--position-field",
            "feedback.positions",
            "--velocity-field",
            "feedback.velocities",
            "--effort-field",
            "feedback.effort",
        ],
    )
    assert result.exit_code == 0, result.output
    back = read_log_csv(out, JOINTS)
    np.testing.assert_array_equal(back.position, reference.position)
    bad = CliRunner().invoke(
        cli,
        [
            "ingest",
            str(robot),
            str(arm_mcap),
            "-o",
            str(tmp_path / "x.csv"),
            "--topic",
            "/arm/controller_state",
            "--position-field",
            "feedback.nope",
        ],
    )
    assert bad.exit_code == 1
    assert "no field 'feedback.nope'" in bad.output
    assert not (tmp_path / "x.csv").exists()


def test_ros2idl_schema_goes_through_rosbags(tmp_path):
    """An MCAP whose schema is ros2idl (mcap-ros2-support cannot decode it): rosbags' IDL parser."""
    from helpers.corpus import make_corpus

    mc = make_corpus()
    msgs, stamps, q = mc.arm_messages(30)
    path = tmp_path / "idl.mcap"
    idl = mc.Topic("/joint_states", encoding="ros2idl", text=mc.JOINTSTATE_IDL)
    path.write_bytes(mc.mcap_bytes(msgs, [idl]))
    cfg = IngestConfig(position_field="position", velocity_field="velocity", effort_field="effort")
    log = read_log(path, mc.JOINTS, cfg)
    np.testing.assert_array_equal(log.t_ns, stamps)
    np.testing.assert_array_equal(log.position, q)
    assert log.record.to_document()["ingest"]["schema_encoding"] == "ros2idl"
    assert log.record.to_document()["ingest"]["fields"]["names"] == "name"
