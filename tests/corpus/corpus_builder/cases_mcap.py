"""MCAP files and rosbag2 folders: cut, damaged, awkward but readable, or holding the wrong messages."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .mcap_files import (
    JOINTSTATE_IDL,
    JOINTSTATE_MSGDEF,
    STRING_MSGDEF,
    Topic,
    _encoder,
    arm_messages,
    jointstate,
    mcap_bytes,
    mcap_records,
)
from .registry import JOINTS, Case, Corpus, identify, ingest
from .signals import motion, torques


@dataclass(frozen=True)
class _Arm:
    """The 2R's 120 JointState messages, the good MCAP of them, and the arrays to write variants from."""

    msgs: list[tuple[str, int, bytes]]
    stamps: np.ndarray
    good: bytes
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    enc: Callable[[dict], bytes]


def _arm() -> _Arm:
    msgs, stamps, _ = arm_messages()
    good_mcap = mcap_bytes(msgs, [Topic("/joint_states")])
    enc = _encoder("sensor_msgs/msg/JointState", JOINTSTATE_MSGDEF)
    _, q_, qd_, qdd_ = motion(120, 100.0)
    tau_ = torques(q_, qd_, qdd_)
    return _Arm(msgs, stamps, good_mcap, q_, qd_, tau_, enc)


def add_mcap_cases(corpus: Corpus) -> None:
    """The MCAP cases (and the fuzzer's reproductions, and the rosbag2 folders), in manifest order."""
    arm = _arm()
    _truncated_cases(corpus, arm)
    _damaged_cases(corpus, arm)
    _readable_cases(corpus, arm)
    _publisher_cases(corpus, arm)
    _message_cases(corpus, arm)
    _payload_cases(corpus, arm)
    # MCAP damage the fuzzer found (tests/fuzz): minimal, constructed reproductions
    _record_cases(corpus, arm)
    _schema_cases(corpus, arm)
    _bag_folder_cases(corpus, arm)


def _truncated_cases(corpus: Corpus, arm: _Arm) -> None:
    """The good MCAP cut in each of its sections."""
    good_mcap = arm.good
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
        corpus.add(case, f"{cid}.mcap", good_mcap[:cut])


def _damaged_cases(corpus: Corpus, arm: _Arm) -> None:
    """The magic alone, a flipped byte, random bytes."""
    msgs, good_mcap = arm.msgs, arm.good
    data_start = 8
    corpus.add(
        Case("mcap_magic_only", "mcap", "only the 8-byte MCAP magic", ingest("mcap_magic_only.mcap")),
        "mcap_magic_only.mcap",
        good_mcap[:data_start],
    )
    flipped = bytearray(good_mcap)
    # a byte well inside the first chunk's records (a message payload float), not in a length field
    pos = good_mcap.find(msgs[3][2]) + 30
    flipped[pos] ^= 0x40
    corpus.add(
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
    corpus.add(
        Case("mcap_garbage", "mcap", "random bytes with an .mcap name", ingest("mcap_garbage.mcap")),
        "mcap_garbage.mcap",
        np.random.default_rng(5).integers(0, 256, 4000, dtype=np.uint8).tobytes(),
    )
    corpus.add(
        Case(
            "mcap_bad_after_magic",
            "mcap",
            "the MCAP magic followed by garbage",
            ingest("mcap_bad_after_magic.mcap"),
        ),
        "mcap_bad_after_magic.mcap",
        good_mcap[:8] + np.random.default_rng(6).integers(0, 256, 600, dtype=np.uint8).tobytes(),
    )
    corpus.add(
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


def _readable_cases(corpus: Corpus, arm: _Arm) -> None:
    """Unchunked and ros2idl files dynid must read; topics that are not the arm's JointState."""
    msgs, stamps, good_mcap = arm.msgs, arm.stamps, arm.good
    corpus.add(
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
    corpus.add(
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
    corpus.add(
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
    corpus.add(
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


def _publisher_cases(corpus: Corpus, arm: _Arm) -> None:
    """Two publishers on one topic, a changing joint order, no effort."""
    stamps, enc, q_, qd_, tau_ = arm.stamps, arm.enc, arm.q, arm.qd, arm.tau
    mixed = []
    for k, s in enumerate(stamps):
        mixed.append(("/joint_states", int(s), enc(jointstate(int(s), list(JOINTS), q_[k], qd_[k], tau_[k]))))
        if k % 2 == 0:
            gs = int(s) + 3_000_000
            mixed.append(("/joint_states", gs, enc(jointstate(gs, ["finger_joint"], [0.01], [0.0], [1.0]))))
    corpus.add(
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
    corpus.add(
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
    corpus.add(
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


def _message_cases(corpus: Corpus, arm: _Arm) -> None:
    """No message, a joint never named, a run of NaN positions."""
    stamps, enc, q_, qd_, tau_ = arm.stamps, arm.enc, arm.q, arm.qd, arm.tau
    corpus.add(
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
    corpus.add(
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
    corpus.add(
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


def _payload_cases(corpus: Corpus, arm: _Arm) -> None:
    """Cut payloads, zero header stamps, every message twice."""
    msgs, stamps, enc, q_, qd_, tau_ = arm.msgs, arm.stamps, arm.enc, arm.q, arm.qd, arm.tau
    bad_cdr = [(tp, lt, p[: len(p) // 2]) for (tp, lt, p) in msgs]
    corpus.add(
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
    corpus.add(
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
    corpus.add(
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


def _patched(data: bytes, opcode: int, field_offset: int, value: bytes, *, nth: int = 0) -> bytes:
    """`data` with bytes at `field_offset` of the body of the nth top-level record `opcode` replaced."""
    offset = [o for (o, op, _) in mcap_records(data) if op == opcode][nth]
    out = bytearray(data)
    start = offset + 9 + field_offset
    out[start : start + len(value)] = value
    return bytes(out)


def _without_summary_crc(data: bytes) -> bytes:
    # Footer = opcode, length, summary_start, summary_offset_start, summary_crc; crc 0 = "not computed".
    out = bytearray(data)
    out[-8 - 4 : -8] = bytes(4)
    return bytes(out)


def _record_cases(corpus: Corpus, arm: _Arm) -> None:
    """Record lengths that run past their record, a chunk index claiming a huge chunk."""
    msgs, good_mcap = arm.msgs, arm.good
    unchunked = mcap_bytes(
        msgs[:20], [Topic("/joint_states")], chunked=False, metadata={"effort_kind": "torque"}
    )
    huge = (0x7FFFFF00).to_bytes(4, "little")
    for cid, opcode, field_offset, what in (
        ("mcap_schema_record_cut", 0x03, 2, "a Schema record whose name length runs past the record"),
        ("mcap_channel_record_cut", 0x04, 4, "a Channel record whose topic length runs past the record"),
        ("mcap_metadata_record_cut", 0x0C, 0, "a Metadata record whose name length runs past the record"),
    ):
        corpus.add(
            Case(cid, "mcap", what, ingest(f"{cid}.mcap")),
            f"{cid}.mcap",
            _patched(unchunked, opcode, field_offset, huge),
        )
    # ChunkIndex body: message_start_time, message_end_time, chunk_start_offset, chunk_length (u64 each), ...
    corpus.add(
        Case(
            "mcap_index_huge_chunk_length",
            "mcap",
            "the summary's chunk index claims a 2**62-byte chunk (a reader must not allocate it)",
            ingest("mcap_index_huge_chunk_length.mcap"),
        ),
        "mcap_index_huge_chunk_length.mcap",
        _without_summary_crc(_patched(good_mcap, 0x08, 24, (2**62).to_bytes(8, "little"))),
    )


def _schema_cases(corpus: Corpus, arm: _Arm) -> None:
    """A schema text that does not parse, stamps that overflow int64 nanoseconds."""
    msgs, stamps, q_, qd_, tau_ = arm.msgs, arm.stamps, arm.q, arm.qd, arm.tau
    bad_schema = JOINTSTATE_MSGDEF.replace("uint32 nanosec", "uint32na nosec")
    corpus.add(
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
    corpus.add(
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


def _bag_folder_cases(corpus: Corpus, arm: _Arm) -> None:
    """rosbag2 folders and files that are not bags."""
    good_mcap = arm.good
    corpus.add(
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
    corpus.add(
        Case(
            "bag_db3_garbage",
            "mcap",
            "random bytes named .db3 (a rosbag2 sqlite3 file)",
            ingest("bag_db3_garbage.db3"),
        ),
        "bag_db3_garbage.db3",
        np.random.default_rng(8).integers(0, 256, 2048, dtype=np.uint8).tobytes(),
    )
    corpus.add(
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
