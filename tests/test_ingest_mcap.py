"""MCAP and rosbag2 ingest: identical arrays from CSV / mcap-ros2-support / rosbags, the fast decoder
against the generic one, messy recordings, and damaged files."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.logs.bag_reader import ChannelInfo, mcap_ros2_decoder
from dynid.pipeline.logs.cdr import (
    JOINTSTATE_MSGDEF,
    concat_payloads,
    decode_jointstates,
    jointstate_schema_is_standard,
    parse_jointstate,
)
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import iter_log_chunks, read_log
from dynid.pipeline.logs.log import EffortKind, write_log_csv
from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap
from helpers.cli import assert_fails_cleanly
from helpers.logs import (
    NS,
    JsMessage,
    SineMotion,
    assert_same_log,
    cdr_jointstate,
    chunk_spans,
    flip_byte,
    jittered_times,
    joint_names,
    messages_from_log,
    sine_log,
    truncate_copy,
    write_messages_mcap,
    write_rosbags_bag,
    write_urdf,
)

ARM = joint_names(6, "arm")


@pytest.fixture(scope="module")
def base_log():
    rng = np.random.default_rng(11)
    motion = SineMotion.random(6, rng)
    return sine_log(motion, jittered_times(3000, 1000.0, rng, jitter=0.2), ARM)


def _equal_nan(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_array_equal(np.nan_to_num(a, nan=0.0), np.nan_to_num(b, nan=0.0))


# --------------------------------------------------------------------------- same motion, four files


def test_csv_mcap_and_rosbags_bags_give_identical_arrays(tmp_path, base_log):
    """The same motion as a canonical CSV, an MCAP by mcap-ros2-support, and rosbag2 bags written by the
    independent `rosbags` writer (MCAP and sqlite3 storage) ingests to identical arrays."""
    csv = tmp_path / "log.csv"
    write_log_csv(csv, base_log)
    mcap = tmp_path / "log.mcap"
    write_jointstate_mcap(mcap, base_log, frame_id="base_link")
    bag_mcap = write_rosbags_bag(tmp_path / "bag_mcap", base_log, storage="mcap")
    bag_db3 = write_rosbags_bag(tmp_path / "bag_db3", base_log, storage="sqlite3")
    logs = {
        "csv": read_log(csv, ARM),
        "mcap": read_log(mcap, ARM),
        "bag_mcap": read_log(bag_mcap, ARM),
        "bag_db3": read_log(bag_db3, ARM),
        "db3_file": read_log(bag_db3 / "bag_db3.db3", ARM),
    }
    for name, log in logs.items():
        assert_same_log(log, base_log)
        assert log.n_samples == 3000, name
    assert logs["bag_mcap"].record.to_document()["ingest"]["decoder"] == "vectorized"
    assert logs["mcap"].record.to_document()["ingest"]["decoded"]["vectorized"] == 3000


def test_effort_kind_round_trips_through_mcap_metadata(tmp_path, base_log):
    path = tmp_path / "cur.mcap"
    write_jointstate_mcap(path, base_log.replace(effort_kind=EffortKind.CURRENT))
    assert read_log(path, ARM).effort_kind is EffortKind.CURRENT
    assert read_log(path, ARM, IngestConfig(effort_kind="torque")).effort_kind is EffortKind.TORQUE


# --------------------------------------------------------------------------- decoders


def test_schema_check():
    assert jointstate_schema_is_standard("ros2msg", JOINTSTATE_MSGDEF.encode())
    ros1 = JOINTSTATE_MSGDEF.replace(
        "builtin_interfaces/Time stamp", "uint32 seq\nbuiltin_interfaces/Time stamp"
    )
    assert not jointstate_schema_is_standard("ros2msg", ros1.encode())
    assert not jointstate_schema_is_standard(
        "ros2msg", b"std_msgs/Header header\nstring[] name\nfloat32[] position"
    )


def test_vectorized_decoder_equals_generic_on_every_layout():
    """Mixed layouts in one batch: LE and big-endian CDR, other frame_ids, reversed and foreign names,
    empty and mismatched arrays. The numpy path, the struct path and mcap-ros2-support's generic
    decoder give identical arrays."""
    rng = np.random.default_rng(3)
    names = ["a", "b", "c"]
    payloads = []
    for k in range(400):
        pos, vel, eff = rng.normal(size=(3, 3))
        kind = k % 8
        if kind == 0:
            payloads.append(cdr_jointstate(k * NS // 1000, names, pos, vel, eff))
        elif kind == 1:
            payloads.append(cdr_jointstate(k * NS // 1000, names, pos, vel, eff, big_endian=True))
        elif kind == 2:
            payloads.append(cdr_jointstate(k * NS // 1000, names[::-1], pos, vel, eff, frame_id="base_link"))
        elif kind == 3:
            payloads.append(cdr_jointstate(k * NS // 1000, ["finger_joint"], [0.1], [], [0.2]))
        elif kind == 4:
            payloads.append(cdr_jointstate(k * NS // 1000, names, pos, vel, []))  # no effort
        elif kind == 5:
            payloads.append(cdr_jointstate(k * NS // 1000, [*names, "extra"], [*pos, 9.0], [], [*eff, 1.0]))
        elif kind == 6:
            payloads.append(cdr_jointstate(k * NS // 1000, names, pos, vel[:2], eff))  # length mismatch
        else:
            v = vel.copy()
            v[1] = np.nan
            payloads.append(cdr_jointstate(k * NS // 1000, ["c", "a", "b"], pos, v, eff))
    buf, starts, lengths = concat_payloads(payloads)
    info = ChannelInfo("/js", "sensor_msgs/msg/JointState", "ros2msg", JOINTSTATE_MSGDEF.encode(), "cdr")
    generic = mcap_ros2_decoder(info)
    assert generic is not None
    fast = decode_jointstates(buf, starts, lengths, ("b", "a", "c"), generic=generic)
    ref = decode_jointstates(buf, starts, lengths, ("b", "a", "c"), generic=generic, vectorized=False)
    assert ref.n_generic == 400
    assert fast.n_vectorized == 400  # every layout here is a fixed layout of its own
    np.testing.assert_array_equal(fast.stamp_ns, ref.stamp_ns)
    for attr in ("position", "velocity", "effort"):
        _equal_nan(getattr(fast, attr), getattr(ref, attr))
    for attr in ("has_velocity", "has_effort", "n_joints"):
        np.testing.assert_array_equal(getattr(fast, attr), getattr(ref, attr))
    assert fast.names_seen == ref.names_seen == {"a", "b", "c", "finger_joint", "extra"}
    # The per-message struct parser agrees too.
    for p in payloads[:16]:
        m = parse_jointstate(p)
        g = generic(p)
        assert (m.names, m.stamp_ns) == (g.names, g.stamp_ns)
        _equal_nan(m.position, g.position)
        _equal_nan(m.effort, g.effort)


def _messy_messages(base) -> tuple[list[JsMessage], np.ndarray]:
    """A real-recording mess: receive jitter (stamps go backwards in file order), a gripper publisher on
    the same topic, a run of reversed joint order, empty effort arrays, NaN values, a repeated
    message, a second frame_id. Returns the messages in file order and the expected kept rows."""
    rng = np.random.default_rng(5)
    msgs = messages_from_log(base)
    keep = np.ones(base.n_samples, dtype=bool)
    for i in range(1000, 1100):
        m = msgs[i]
        m.names, m.position, m.velocity, m.effort = (
            m.names[::-1],
            m.position[::-1],
            m.velocity[::-1],
            m.effort[::-1],
        )
    for i in range(1500, 2400, 3):
        msgs[i].effort = []
        keep[i] = False
    for i in (200, 201, 2600):
        msgs[i].velocity = list(msgs[i].velocity)
        msgs[i].velocity[2] = float("nan")
        keep[i] = False
    for i in range(2000, 2100):
        msgs[i].frame_id = "world"
    for m in msgs:
        m.log_time_ns = m.stamp_ns + int(rng.uniform(0, 3e6))
    gripper = [
        JsMessage(
            int(base.t_ns[i]) + 500_000, ["finger_joint"], [0.01], [], [0.0], int(base.t_ns[i]) + 600_000
        )
        for i in range(0, base.n_samples, 10)
    ]
    dup = JsMessage(**{**msgs[500].__dict__})
    allm = [*msgs, *gripper, dup]
    allm.sort(key=lambda m: m.log_time_ns)
    return allm, keep


@pytest.fixture(scope="module")
def messy_bag(tmp_path_factory, base_log):
    msgs, keep = _messy_messages(base_log)
    path = write_messages_mcap(tmp_path_factory.mktemp("messy") / "messy.mcap", msgs, chunk_size=64 * 1024)
    return path, keep


def test_messy_bag_is_cleaned(messy_bag, base_log):
    path, keep = messy_bag
    log = read_log(path, ARM)
    rec = log.record.to_document()["ingest"]
    assert np.all(np.diff(log.t_ns) > 0)
    np.testing.assert_array_equal(log.t_ns, base_log.t_ns[keep])
    np.testing.assert_array_equal(log.position, base_log.position[keep])
    np.testing.assert_array_equal(log.velocity, base_log.velocity[keep])
    np.testing.assert_array_equal(log.effort, base_log.effort[keep])
    assert rec["n_foreign"] == 300
    assert rec["n_duplicate_stamps"] == 1
    assert rec["n_masked"] == int((~keep).sum())
    assert any("naming none of the robot's joints" in w for w in rec["warnings"])


def test_messy_bag_fast_equals_generic(messy_bag):
    path, _ = messy_bag
    fast = read_log(path, ARM)
    generic = read_log(path, ARM, decoder="generic")
    assert (
        generic.record.to_document()["ingest"]["decoded"]["generic"]
        == generic.record.to_document()["ingest"]["n_messages"]
    )
    assert_same_log(fast, generic)


def test_messy_bag_streamed_equals_whole(messy_bag):
    path, _ = messy_bag
    whole = read_log(path, ARM)
    stream = iter_log_chunks(path, ARM, chunk_rows=400)
    pieces = list(stream)
    assert len(pieces) > 3
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in pieces]), whole.t_ns)
    np.testing.assert_array_equal(np.concatenate([p.effort for p in pieces]), whole.effort)
    assert stream.document["ingest"]["n_late"] == 0


def test_robot_subset_and_missing_joint(messy_bag):
    path, _ = messy_bag
    sub = read_log(path, ("arm_3", "arm_1"))
    assert sub.position.shape[1] == 2
    with pytest.raises(
        LogFormatError, match=r"robot joint\(s\) elbow never appear on /joint_states \(names there: "
    ):
        read_log(path, ("arm_1", "elbow"))


def test_zero_stamps_fall_back_to_log_time(tmp_path, base_log):
    msgs = messages_from_log(base_log)
    for m in msgs:
        m.log_time_ns, m.stamp_ns = m.stamp_ns, 0
    path = write_messages_mcap(tmp_path / "zero.mcap", msgs)
    log = read_log(path, ARM)
    np.testing.assert_array_equal(log.t_ns, base_log.t_ns)
    assert (
        "3000 messages on /joint_states have header.stamp = 0"
        in log.record.to_document()["ingest"]["warnings"][0]
    )


def test_velocity_never_filled_is_dropped_and_effort_can_be_skipped(tmp_path, base_log):
    msgs = messages_from_log(base_log)
    for m in msgs:
        m.velocity = [float("nan")] * 6  # joint_state_broadcaster fills NaN for a missing interface
    path = write_messages_mcap(tmp_path / "novel.mcap", msgs)
    log = read_log(path, ARM)
    assert log.velocity is None
    assert log.n_samples == 3000
    # A JointState without velocity is normal (q̇ is differentiated anyway): a note, not a warning.
    assert log.record.to_document()["ingest"]["warnings"] == []
    assert "velocity ignored" in log.record.to_document()["ingest"]["notes"][0]
    assert read_log(path, ARM, IngestConfig(effort="none")).effort is None


# --------------------------------------------------------------------------- damaged and wrong files


def _run(args):
    return CliRunner().invoke(cli, args)


@pytest.fixture(scope="module")
def plain_bag(tmp_path_factory, base_log):
    folder = tmp_path_factory.mktemp("plain")
    path = write_messages_mcap(
        folder / "plain.mcap", messages_from_log(base_log), chunk_size=32 * 1024, compression="none"
    )
    return path


def test_truncated_mcap_recovers_complete_chunks(tmp_path, plain_bag, base_log):
    spans = chunk_spans(plain_bag)
    assert len(spans) > 8
    cut = plain_bag.stat().st_size // 2
    complete = [s for s in spans if s[0] + s[1] <= cut]
    expected = sum(int(((base_log.t_ns >= a) & (base_log.t_ns <= b)).sum()) for _, _, a, b in complete)
    cut_file = truncate_copy(plain_bag, tmp_path / "cut.mcap", cut)
    log = read_log(cut_file, ARM)
    assert log.n_samples == expected
    np.testing.assert_array_equal(log.position, base_log.position[:expected])
    assert (
        f"kept the {expected} messages of the complete chunks"
        in log.record.to_document()["ingest"]["warnings"][0]
    )
    robot = write_urdf(tmp_path / "r.urdf", ARM)
    res = _run(["ingest", str(robot), str(cut_file), "-o", str(tmp_path / "o.csv")])
    assert res.exit_code == 0
    # Said once (it was logged both where it was found and where the file's warnings are collected).
    assert res.stderr.count("the file is truncated") == 1, res.stderr
    assert sum("truncated" in w for w in log.record.to_document()["ingest"]["warnings"]) == 1


def _bad_bags(tmp_path: Path, plain_bag: Path, base_log) -> dict[str, tuple[Path, list[str], str]]:
    spans = chunk_spans(plain_bag)
    cases: dict[str, tuple[Path, list[str], str]] = {}
    first_end = spans[0][0] + spans[0][1]
    cases["truncated to nothing"] = (
        truncate_copy(plain_bag, tmp_path / "stub.mcap", first_end - 10),
        [],
        "the file is truncated and holds no complete chunk",
    )
    off = spans[3][0] + spans[3][1] // 2
    cases["flipped byte"] = (
        flip_byte(plain_bag, tmp_path / "flip.mcap", off),
        [],
        f"the chunk at byte {spans[3][0]} fails its CRC check: the file is corrupted",
    )
    zpath = tmp_path / "z.mcap"
    write_messages_mcap(zpath, messages_from_log(base_log), chunk_size=32 * 1024, compression="zstd")
    zspan = chunk_spans(zpath)[2]
    cases["flipped byte zstd"] = (
        flip_byte(zpath, tmp_path / "zflip.mcap", zspan[0] + zspan[1] // 2),
        [],
        f"the chunk at byte {zspan[0]} ",
    )
    other = tmp_path / "other.mcap"
    write_messages_mcap(other, messages_from_log(base_log)[:10], other_topics=["/chatter"])
    cases["topic not JointState"] = (
        other,
        ["--topic", "/chatter"],
        "topic /chatter carries std_msgs/msg/String, not sensor_msgs/msg/JointState",
    )
    cases["unknown topic"] = (
        other,
        ["--topic", "/js"],
        "no topic '/js' in the bag (topics: /chatter (std_msgs/msg/String), ",
    )
    two = tmp_path / "two.mcap"
    write_messages_mcap(two, messages_from_log(base_log)[:10], jointstate_topics=["/gripper/joint_states"])
    cases["two JointState topics"] = (
        two,
        [],
        "several JointState topics: /gripper/joint_states, /joint_states",
    )
    only = tmp_path / "only.mcap"
    write_messages_mcap(only, [], other_topics=["/chatter"])
    cases["no JointState topic"] = (
        only,
        [],
        "no sensor_msgs/msg/JointState topic in the bag (topics: /chatter",
    )
    empty = tmp_path / "empty.mcap"
    write_messages_mcap(empty, [])
    cases["empty bag"] = (empty, [], "the bag is empty")
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    cases["not mcap"] = (garbage, [], "not an MCAP file (bad magic bytes)")
    nodir = tmp_path / "nobag"
    nodir.mkdir()
    cases["directory without metadata"] = (nodir, [], "not a rosbag2 bag directory (no metadata.yaml)")
    return cases


@pytest.mark.parametrize(
    "case",
    [
        "truncated to nothing",
        "flipped byte",
        "flipped byte zstd",
        "topic not JointState",
        "unknown topic",
        "two JointState topics",
        "no JointState topic",
        "empty bag",
        "not mcap",
        "directory without metadata",
    ],
)
def test_bad_bags_fail_cleanly(tmp_path, plain_bag, base_log, case):
    src, extra, message = _bad_bags(tmp_path, plain_bag, base_log)[case]
    robot = write_urdf(tmp_path / "r.urdf", ARM)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    res = _run(["ingest", str(robot), str(src), "-o", str(out_dir / "log.csv"), *extra])
    assert_fails_cleanly(res, src, message, out_dir)


def test_unknown_robot_joints_cli(tmp_path, plain_bag):
    robot = write_urdf(tmp_path / "r.urdf", ("shoulder", "elbow"))
    res = _run(["ingest", str(robot), str(plain_bag), "-o", str(tmp_path / "o.csv")])
    assert res.exit_code == 1
    assert (
        "robot joint(s) shoulder, elbow never appear on /joint_states (names there: arm_1, arm_2"
        in res.stderr
    )
    assert not (tmp_path / "o.csv").exists()


IDL = """================================================================================
IDL: sensor_msgs/msg/JointState
module sensor_msgs { module msg { struct JointState {
  std_msgs::msg::Header header; sequence<string> name;
  sequence<double> position; sequence<double> velocity; sequence<double> effort; }; }; };
"""


def test_ros2idl_schema_uses_fast_path_and_generic_fallback(tmp_path, base_log):
    """A channel whose schema is `ros2idl` (mcap-ros2-support cannot decode it): the CDR layout is the
    standard one, so the fast path reads it; the generic path goes through rosbags."""
    from mcap.writer import Writer

    path = tmp_path / "idl.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2idl", IDL.encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        for i in range(base_log.n_samples):
            s = int(base_log.t_ns[i])
            data = cdr_jointstate(s, ARM, base_log.position[i], base_log.velocity[i], base_log.effort[i])
            w.add_message(cid, log_time=s, data=data, publish_time=s)
        w.finish()
    fast = read_log(path, ARM)
    generic = read_log(path, ARM, decoder="generic")
    assert fast.record.to_document()["ingest"]["schema_encoding"] == "ros2idl"
    assert_same_log(fast, base_log)
    assert_same_log(generic, base_log)


def test_db3_bag_streams_like_it_reads(tmp_path, base_log):
    bag = write_rosbags_bag(tmp_path / "bag", base_log, storage="sqlite3")
    whole = read_log(bag, ARM)
    pieces = list(iter_log_chunks(bag, ARM, chunk_rows=500))
    assert len(pieces) > 1
    np.testing.assert_array_equal(np.concatenate([p.position for p in pieces]), whole.position)
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in pieces]), base_log.t_ns)


# --------------------------------------------------------------- absent signals, values, damaged records


def _planar_bag(path: Path, *, velocity: bool, effort: bool) -> Path:
    """A 10 s, 200 Hz exciting motion of sample_data's planar 2R arm as a JointState MCAP (torques from
    the nominal inverse dynamics), with empty velocity and/or effort arrays when asked."""
    from dynid.pipeline.dynamics.equations import inverse_dynamics
    from dynid.pipeline.model.load import load_robot

    model = load_robot(PLANAR)
    motion = SineMotion.random(2, np.random.default_rng(21), f_max=1.0)
    t_ns = jittered_times(2000, 200.0)
    t = (t_ns - t_ns[0]) * 1e-9
    q, qd, qdd = motion.q(t) * 0.8, motion.qd(t) * 0.8, motion.qdd(t) * 0.8
    log = sine_log(motion, t_ns, model.joint_names).replace(
        position=q,
        velocity=qd if velocity else None,
        effort=inverse_dynamics(model, q, qd, qdd) if effort else None,
    )
    return write_messages_mcap(path, messages_from_log(log))


PLANAR = Path(__file__).resolve().parent.parent / "sample_data" / "robots" / "planar_2r.toml"


def test_empty_velocity_arrays_are_an_info_note_said_once(tmp_path):
    """Empty velocity arrays are how a JointState says "not measured": no warning; at -v one INFO line,
    also through `identify`, which reads the log twice (a peek for velocities, then the real read)."""
    bag = _planar_bag(tmp_path / "novel.mcap", velocity=False, effort=True)
    res = _run(["ingest", str(PLANAR), str(bag), "-o", str(tmp_path / "log.csv")])
    assert res.exit_code == 0, res.output
    assert "velocity ignored" not in res.stderr, res.stderr
    assert "WARNING" not in res.stderr, res.stderr
    res = _run(["-v", "ingest", str(PLANAR), str(bag), "-o", str(tmp_path / "log.csv")])
    assert res.exit_code == 0, res.output
    assert res.stderr.count("velocity ignored") == 1, res.stderr
    assert "INFO: " in res.stderr
    res = _run(["-v", "identify", str(PLANAR), str(bag), "-o", str(tmp_path / "run")])
    assert res.exit_code == 0, res.output
    assert res.stderr.count("velocity ignored") == 1, res.stderr
    assert "WARNING" not in res.stderr, res.stderr


def test_empty_effort_arrays_ingest_with_a_warning_but_cannot_be_identified(tmp_path):
    bag = _planar_bag(tmp_path / "noeff.mcap", velocity=True, effort=False)
    out = tmp_path / "log.csv"
    res = _run(["ingest", str(PLANAR), str(bag), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert res.stderr.count("has a complete effort for the robot's joints; effort ignored") == 1, res.stderr
    assert "tau_" not in out.read_text().splitlines()[0]
    names = ("joint1", "joint2")
    for read in (
        lambda: read_log(bag, names, require_effort=True),
        lambda: list(iter_log_chunks(bag, names, chunk_rows=300, require_effort=True)),
    ):
        with pytest.raises(LogFormatError) as err:
            read()
        assert str(err.value).startswith(
            f"{bag}: no message on /joint_states has efforts for all the robot's joints (the effort arrays "
            "are empty or NaN): the bag has no joint torques, which identification needs"
        )
    run = tmp_path / "run"
    res = _run(["identify", str(PLANAR), str(bag), "-o", str(run)])
    assert res.exit_code == 1, res.output
    (error,) = [line for line in res.stderr.splitlines() if line.startswith("Error:")]
    assert str(bag) in error
    assert "effort" in error
    assert not run.exists() or not any(run.iterdir())


def test_degrees_and_absurd_values_in_a_bag_are_refused(tmp_path, base_log):
    deg = base_log.replace(position=base_log.position * 180 / np.pi, velocity=base_log.velocity * 180 / np.pi)
    path = write_messages_mcap(tmp_path / "deg.mcap", messages_from_log(deg))
    limits = (np.full(6, -3.0), np.full(6, 3.0))
    with pytest.raises(SignalError) as err:
        read_log(path, ARM, limits=limits)
    text = str(err.value)
    assert text.startswith(f"{path}: the position of arm_1 on /joint_states holds "), text
    assert "outside arm_1's limits [-3, 3] rad by more than 0.6 rad" in text
    assert "add --angle-unit deg" in text
    back = read_log(path, ARM, IngestConfig(angle_unit="deg"), limits=limits)
    np.testing.assert_allclose(back.position, base_log.position, rtol=1e-14, atol=1e-14)
    # One torque of 1e100 N·m, in message 1234 (its time from the first stamp names it).
    msgs = messages_from_log(base_log)
    msgs[1234].effort[1] = 1e100
    path = write_messages_mcap(tmp_path / "huge.mcap", msgs)
    t_rel = (base_log.t_ns[1234] - base_log.t_ns[0]) * 1e-9
    with pytest.raises(SignalError) as err:
        read_log(path, ARM)
    assert str(err.value).startswith(
        f"{path}: the effort of arm_2 on /joint_states holds 1e+100 at t = {t_rel:.6g} s: no joint signal"
    )


def test_damaged_records_and_schemas_fail_cleanly(tmp_path, base_log):
    """Lengths inside records that run past them, a chunk index claiming an impossible chunk, and a schema
    text that does not parse: each one LogFormatError naming the file (never struct.error, MemoryError or
    the schema parser's own exception)."""
    from mcap.writer import Writer

    # An unchunked file keeps its Schema record at top level, where the linear scan meets it.
    flat = tmp_path / "flat.mcap"
    with open(flat, "wb") as fh:
        w = Writer(fh, use_chunking=False)
        w.start(profile="ros2")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", JOINTSTATE_MSGDEF.encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        for i in range(50):
            s = int(base_log.t_ns[i])
            data = cdr_jointstate(s, ARM, base_log.position[i], base_log.velocity[i], base_log.effort[i])
            w.add_message(cid, log_time=s, data=data, publish_time=s)
        w.finish()
    raw = bytearray(flat.read_bytes())
    name = b"sensor_msgs/msg/JointState"
    at = raw.index(struct.pack("<I", len(name)) + name)  # the Schema record's name length field
    raw[at : at + 4] = struct.pack("<I", 2**31)
    cut = tmp_path / "cut_schema.mcap"
    cut.write_bytes(bytes(raw))
    with pytest.raises(
        LogFormatError, match=r"the Schema record at byte \d+ is malformed .*corrupted"
    ) as err:
        read_log(cut, ARM)
    assert str(err.value).startswith(f"{cut}: ")

    spans = chunk_spans(
        plain_bag_path := write_messages_mcap(tmp_path / "p.mcap", messages_from_log(base_log))
    )
    start, length, t_first, t_last = spans[0]
    raw = bytearray(plain_bag_path.read_bytes())
    at = raw.index(struct.pack("<QQQ", t_first, t_last, start)) + 24  # ChunkIndex.chunk_length
    assert struct.unpack_from("<Q", raw, at)[0] == length
    raw[at : at + 8] = struct.pack("<Q", 2**62)
    huge = tmp_path / "huge_index.mcap"
    huge.write_bytes(bytes(raw))
    with pytest.raises(
        LogFormatError, match=f"the chunk at byte {start} is {2**62} bytes long by the chunk index"
    ):
        read_log(huge, ARM)

    bad = tmp_path / "bad_schema.mcap"
    with open(bad, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        text = JOINTSTATE_MSGDEF.replace("uint32 nanosec", "uint32na nosec")
        assert text != JOINTSTATE_MSGDEF
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", text.encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        s = int(base_log.t_ns[0])
        w.add_message(cid, log_time=s, data=cdr_jointstate(s, ARM, base_log.position[0]), publish_time=s)
        w.finish()
    with pytest.raises(LogFormatError, match="schema of topic /joint_states does not parse") as err:
        read_log(bad, ARM)
    assert str(err.value).startswith(f"{bad}: ")
