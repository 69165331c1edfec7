"""Readers of issue-14 inputs: field paths, ROS 1, Parquet, windows, headerless CSV, time units."""

from __future__ import annotations

import base64

import numpy as np

from .mcap_files import ARM_STATE_MSGDEF, Topic, _encoder, arm_messages, mcap_bytes, ros1_bag_bytes
from .registry import JOINTS, Case, Corpus, ingest
from .signals import GoodLog, csv_text, motion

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


def add_reader_cases(corpus: Corpus, log: GoodLog) -> None:
    """The reader cases, in manifest order."""
    _field_path_cases(corpus)
    _container_cases(corpus, log)
    _time_axis_cases(corpus, log)


def _field_path_cases(corpus: Corpus) -> None:
    """--position-field paths the messages do not have, or whose arrays do not fit the names."""
    js_msgs, _, _ = arm_messages(60)
    corpus.add(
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
    corpus.add(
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


def _container_cases(corpus: Corpus, log: GoodLog) -> None:
    """A cut ROS 1 bag, a Parquet log missing a column."""
    t, q, tau = log.t, log.q, log.tau
    ros1 = ros1_bag_bytes(t[:60], q[:60], tau[:60])
    corpus.add(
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
    corpus.add(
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


def _time_axis_cases(corpus: Corpus, log: GoodLog) -> None:
    """A window with no sample, a CSV without a header, a time column of unclear unit."""
    good = log.text
    corpus.add(
        Case(
            "window_empty",
            "window",
            "--window 100:200 on a log of 8 s",
            ingest("good_log.csv", "--window", "100:200"),
            message=["--window 100:200 holds no sample", "lasts"],
            names="good_log.csv",
        )
    )
    corpus.add(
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
    corpus.add(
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
