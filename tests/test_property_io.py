"""Property tests for the log readers: the CSV mapping and the MCAP / JointState decoders.

Two kinds of property:

- round trips: what a writer (dynid's own, or an independent one: hand-formatted vendor CSV
  text, mcap-ros2-support's CDR encoder) puts in a file is exactly what the reader returns;
- robustness: on arbitrary or damaged input a reader either succeeds or raises dynid's own
  error type (`DynidError` for files; `CdrError` for the payload-level decoder, which the MCAP
  reader turns into a `LogFormatError`) — never another exception.
"""

from __future__ import annotations

import contextlib
import math
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import DynidError
from dynid.pipeline.logs.cdr import (
    JOINTSTATE_MSGDEF,
    CdrError,
    concat_payloads,
    decode_jointstates,
    parse_jointstate,
)
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import read_log, read_log_csv
from dynid.pipeline.logs.log import EffortKind, Log, write_log_csv
from helpers.logs import assert_same_log
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)

# ---------------------------------------------------------------------------------------------
# strategies

joint_name = st.text(alphabet=string.ascii_letters + string.digits + "_", min_size=1, max_size=12).filter(
    lambda s: not s[0].isdigit()
)
joint_names = st.lists(joint_name, min_size=1, max_size=4, unique=True).map(tuple)
# Physical magnitudes: ingest refuses |x| > 1e6 (SI) as a corrupt cell, so stay well inside.
finite = st.floats(
    min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False, allow_subnormal=False
)


@st.composite
def logs(draw: st.DrawFn, *, min_samples: int = 1, max_samples: int = 30) -> Log:
    """A log: strictly increasing int64 ns times, finite values, optional velocity/effort."""
    names = draw(joint_names)
    n = len(names)
    m = draw(st.integers(min_samples, max_samples))
    t0 = draw(st.integers(0, 2_000_000_000_000_000_000))
    steps = draw(st.lists(st.integers(1, 50_000_000_000), min_size=m - 1, max_size=m - 1))
    t_ns = np.array([t0, *(t0 + np.cumsum(steps, dtype=np.int64))], dtype=np.int64)[:m]

    def block() -> np.ndarray:
        return np.array(draw(st.lists(finite, min_size=m * n, max_size=m * n)), dtype=np.float64).reshape(
            m, n
        )

    return Log(
        t_ns=t_ns,
        joint_names=names,
        position=block(),
        velocity=block() if draw(st.booleans()) else None,
        effort=block() if draw(st.booleans()) else None,
        effort_kind=draw(st.sampled_from(list(EffortKind))),
        source="hypothesis",
    )


# ---------------------------------------------------------------------------------------------
# CSV


@SETTINGS
@given(log=logs())
def test_canonical_csv_round_trip_is_exact(log: Log) -> None:
    """write_log_csv → read_log_csv and → ingest's read_log give back the same bits."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.csv"
        write_log_csv(path, log)
        assert_same_log(read_log_csv(path, log.joint_names), log)
        assert_same_log(read_log(path, log.joint_names), log)


@SETTINGS
@given(log=logs())
def test_canonical_csv_is_byte_stable(log: Log) -> None:
    """Writing the log read back gives the same bytes (stable float formatting)."""
    with tempfile.TemporaryDirectory() as d:
        first, second = Path(d) / "a.csv", Path(d) / "b.csv"
        write_log_csv(first, log)
        write_log_csv(second, read_log_csv(first, log.joint_names))
        assert first.read_bytes() == second.read_bytes()


PATTERNS = {
    "q{i}": lambda names, k: f"q{k + 1}",
    "actual_q_{i0}": lambda names, k: f"actual_q_{k}",
    "pos_{joint}": lambda names, k: f"pos_{names[k]}",
}
DELIMITERS = {",": ",", ";": ";", "\t": "tab", " ": "space"}
UNIT_NS = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}


@SETTINGS
@given(
    log=logs(min_samples=2),
    pattern=st.sampled_from(sorted(PATTERNS)),
    delimiter=st.sampled_from(sorted(DELIMITERS)),
    unit=st.sampled_from(sorted(UNIT_NS)),
    degrees=st.booleans(),
    extra=st.integers(0, 2),
    data=st.data(),
)
def test_vendor_csv_mapping_round_trip(
    log: Log, pattern: str, delimiter: str, unit: str, degrees: bool, extra: int, data: st.DataObject
) -> None:
    """A vendor CSV written by hand (any pattern, delimiter, time unit, degrees, shuffled and extra
    columns) maps onto the robot's joints with the given options, value for value."""
    names = log.joint_names
    n = len(names)
    # Integer times in the file's unit, so the expected nanoseconds are exact.
    ticks = np.cumsum(
        data.draw(st.lists(st.integers(1, 10**6), min_size=log.n_samples, max_size=log.n_samples))
    )
    t_ns = ticks.astype(np.int64) * UNIT_NS[unit]
    position = log.position
    file_pos = np.degrees(position) if degrees else position
    columns = {"stamp": [str(int(v)) for v in ticks]}
    for k in range(n):
        columns[PATTERNS[pattern](names, k)] = [repr(float(v)) for v in file_pos[:, k]]
    for e in range(extra):
        columns[f"unused{e}"] = ["1.5"] * log.n_samples
    order = data.draw(st.permutations(list(columns)))
    text = delimiter.join(order) + "\n"
    text += "".join(delimiter.join(columns[c][r] for c in order) + "\n" for r in range(log.n_samples))
    config = IngestConfig(
        time="stamp",
        time_unit=unit,
        position=pattern,
        velocity="none",
        acceleration="none",
        effort="none",
        angle_unit="deg" if degrees else "rad",
        delimiter=DELIMITERS[delimiter] if data.draw(st.booleans()) else None,
    )
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "vendor.csv"
        path.write_text(text, encoding="utf-8")
        got = read_log(path, names, config)
    assert got.joint_names == names
    np.testing.assert_array_equal(got.t_ns, t_ns)
    if degrees:
        np.testing.assert_allclose(got.position, position, rtol=4 * np.finfo(float).eps, atol=1e-300)
    else:
        np.testing.assert_array_equal(got.position, position)


CSV_ALPHABET = string.digits + ".,;-+eE \t\nabnqtu_:\"'#"


@SETTINGS
@given(text=st.text(alphabet=CSV_ALPHABET, max_size=400))
def test_csv_reader_raises_only_dynid_errors_on_text(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.csv"
        path.write_text(text, encoding="utf-8")
        with contextlib.suppress(DynidError):
            read_log(path, ("a", "b"))


@st.composite
def damaged_csv(draw: st.DrawFn) -> bytes:
    """A valid canonical CSV of joints a, b with a few bytes replaced, inserted or deleted."""
    m = draw(st.integers(1, 12))
    rows = ["t,q_a,q_b,tau_a,tau_b"] + [f"{k * 0.01!r},{0.1 * k!r},{-0.2 * k!r},1.5,-2.5" for k in range(m)]
    data = bytearray(("\n".join(rows) + "\n").encode())
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, len(data)))
        op = draw(st.sampled_from(["replace", "insert", "delete"]))
        byte = draw(st.sampled_from(list(b',;\n\t .-e0123456789nNaI\x00\xff"')))
        if op == "insert" or pos == len(data):
            data.insert(pos, byte)
        elif op == "replace":
            data[pos] = byte
        else:
            del data[pos]
    return bytes(data)


@SETTINGS
@given(blob=damaged_csv())
def test_csv_reader_raises_only_dynid_errors_on_damaged_files(blob: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.csv"
        path.write_bytes(blob)
        try:
            log = read_log(path, ("a", "b"))
        except DynidError:
            return
    assert np.all(np.diff(log.t_ns) > 0)
    assert np.all(np.isfinite(log.position))


# ---------------------------------------------------------------------------------------------
# JointState CDR


def _encoder():
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic("sensor_msgs/msg/JointState", JOINTSTATE_MSGDEF)["sensor_msgs/msg/JointState"]


ENCODE = _encoder()
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
ros_name = st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\x00"), max_size=10)


@st.composite
def jointstates(draw: st.DrawFn) -> dict:
    """A JointState as mcap-ros2-support takes it: any names, arrays of the names' length or any length."""
    names = draw(st.lists(ros_name, max_size=6))
    k = len(names)

    def arr() -> list[float]:
        size = draw(st.sampled_from([k, k, 0, draw(st.integers(0, 8))]))
        return draw(st.lists(any_float, min_size=size, max_size=size))

    return {
        "header": {
            "stamp": {"sec": draw(st.integers(0, 2**31 - 1)), "nanosec": draw(st.integers(0, 999_999_999))},
            "frame_id": draw(ros_name),
        },
        "name": names,
        "position": arr(),
        "velocity": arr(),
        "effort": arr(),
    }


def _same_floats(got: np.ndarray, want: list[float]) -> bool:
    want_arr = np.array(want, dtype=np.float64)
    return got.shape == want_arr.shape and bool(np.all(got.view(np.uint64) == want_arr.view(np.uint64)))


@SETTINGS
@given(msg=jointstates())
def test_parse_jointstate_round_trips_the_reference_encoder(msg: dict) -> None:
    payload = ENCODE(msg)
    got = parse_jointstate(payload)
    stamp = msg["header"]["stamp"]
    assert got.stamp_ns == stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
    assert got.frame_id == msg["header"]["frame_id"]
    assert got.names == tuple(msg["name"])
    for field in ("position", "velocity", "effort"):
        assert _same_floats(getattr(got, field), msg[field]), field


@SETTINGS
@given(
    robot=st.lists(st.sampled_from(["a", "b", "c", "d"]), min_size=1, max_size=4, unique=True),
    msgs=st.lists(
        st.builds(
            lambda names, vals, stamp: (names, vals, stamp),
            st.permutations(["a", "b", "c", "d"]).flatmap(lambda p: st.integers(0, 4).map(lambda k: p[:k])),
            st.lists(st.floats(allow_nan=False, width=64), min_size=12, max_size=12),
            st.integers(0, 10**12),
        ),
        min_size=1,
        max_size=30,
    ),
    empty_velocity=st.booleans(),
)
def test_batch_decoder_equals_message_by_message(robot: list[str], msgs: list, empty_velocity: bool) -> None:
    """The vectorized batch path maps every message onto the robot's joints exactly as a per-message
    walk with `parse_jointstate` does (joint order, missing joints and missing arrays → NaN)."""
    payloads = []
    expected_pos = np.full((len(msgs), len(robot)), np.nan)
    expected_vel = np.full((len(msgs), len(robot)), np.nan)
    for row, (names, vals, stamp) in enumerate(msgs):
        k = len(names)
        pos, vel = vals[:k], ([] if empty_velocity else vals[4 : 4 + k])
        msg = {
            "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "base"},
            "name": names,
            "position": pos,
            "velocity": vel,
            "effort": vals[8 : 8 + k],
        }
        payloads.append(ENCODE(msg))
        for j, name in enumerate(names):
            if name in robot:
                expected_pos[row, robot.index(name)] = pos[j]
                if not empty_velocity:
                    expected_vel[row, robot.index(name)] = vel[j]
    buf, starts, lengths = concat_payloads(payloads)
    batch = decode_jointstates(buf, starts, lengths, robot)
    np.testing.assert_array_equal(batch.stamp_ns, [s for (_, _, s) in msgs])
    np.testing.assert_array_equal(batch.position, expected_pos)
    np.testing.assert_array_equal(batch.velocity, expected_vel)
    np.testing.assert_array_equal(batch.n_joints, [len(set(n) & set(robot)) for (n, _, _) in msgs])


@SETTINGS
@given(blob=st.binary(max_size=200))
def test_parse_jointstate_raises_only_cdr_error_on_bytes(blob: bytes) -> None:
    with contextlib.suppress(CdrError):
        parse_jointstate(blob)


@SETTINGS
@given(msg=jointstates(), data=st.data())
def test_decoders_raise_only_cdr_error_on_damaged_payloads(msg: dict, data: st.DataObject) -> None:
    payload = bytearray(ENCODE(msg))
    cut = data.draw(st.integers(0, len(payload)))
    flips = data.draw(st.lists(st.tuples(st.integers(0, len(payload) - 1), st.integers(1, 255)), max_size=3))
    for pos, mask in flips:
        payload[pos] ^= mask
    damaged = bytes(payload[: max(cut, 0)] if data.draw(st.booleans()) else payload)
    with contextlib.suppress(CdrError):
        parse_jointstate(damaged)
    buf, starts, lengths = concat_payloads([damaged, ENCODE(msg)])
    with contextlib.suppress(CdrError):
        decode_jointstates(buf, starts, lengths, ["a", "b"])


# ---------------------------------------------------------------------------------------------
# MCAP files


@SETTINGS
@given(log=logs(max_samples=25), decoder=st.sampled_from(["fast", "generic"]))
def test_mcap_round_trip_is_exact(log: Log, decoder: str) -> None:
    """write_jointstate_mcap (mcap-ros2-support's encoder) → read_log gives back the same bits."""
    from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.mcap"
        write_jointstate_mcap(path, log, compression="none")
        got = read_log(path, log.joint_names, decoder=decoder)
    assert_same_log(got, log)


def _valid_mcap() -> bytes:
    from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap

    m = 40
    t = np.arange(m, dtype=np.int64) * 10_000_000 + 10**18
    q = np.column_stack([np.sin(np.arange(m) * 0.1), np.cos(np.arange(m) * 0.1)])
    log = Log(t_ns=t, joint_names=("a", "b"), position=q, velocity=q * 2, effort=q * 3)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "v.mcap"
        write_jointstate_mcap(path, log, compression="none")
        return path.read_bytes()


VALID_MCAP = _valid_mcap()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mcap_reader_raises_only_dynid_errors_on_damaged_files(data: st.DataObject) -> None:
    blob = bytearray(VALID_MCAP)
    for _ in range(data.draw(st.integers(1, 3))):
        pos = data.draw(st.integers(0, len(blob) - 1))
        kind = data.draw(st.sampled_from(["flip", "cut", "insert", "zero"]))
        if kind == "flip":
            blob[pos] ^= data.draw(st.integers(1, 255))
        elif kind == "cut":
            del blob[pos:]
        elif kind == "insert":
            blob[pos:pos] = data.draw(st.binary(min_size=1, max_size=16))
        else:
            blob[pos : pos + 8] = bytes(8)
        if not blob:
            break
    assume(bytes(blob) != VALID_MCAP)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.mcap"
        path.write_bytes(bytes(blob))
        try:
            log = read_log(path, ("a", "b"))
        except DynidError:
            return
    assert np.all(np.diff(log.t_ns) > 0)
    assert log.position.shape[1] == 2


@pytest.mark.parametrize("n_messages", [1, 3])
def test_tiny_mcap_round_trip(tmp_path: Path, n_messages: int) -> None:
    """The smallest logs (one and three messages) survive the round trip too."""
    from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap

    t = np.arange(n_messages, dtype=np.int64) * 1_000_000 + 5
    log = Log(t_ns=t, joint_names=("j",), position=np.full((n_messages, 1), math.pi))
    write_jointstate_mcap(tmp_path / "x.mcap", log)
    assert_same_log(read_log(tmp_path / "x.mcap", ("j",)), log)
