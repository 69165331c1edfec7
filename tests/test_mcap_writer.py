"""The vectorized MCAP writer: byte for byte the file of mcap-ros2-support's per-message writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.logs.cdr import JOINTSTATE_MSGDEF, JOINTSTATE_TYPE
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.mcap_writer import CHUNK_SIZE, METADATA_NAME, write_jointstate_mcap

_NS = 1_000_000_000


def _reference(path: Path, log: Log, *, frame_id: str, log_time_ns: np.ndarray, compression: str) -> None:
    """The same bag through mcap-ros2-support's own CDR encoder and writer, one message at a time."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        compression
    ]
    with open(path, "wb") as fh:
        writer = Writer(fh, compression=kind)
        schema = writer.register_msgdef(JOINTSTATE_TYPE, JOINTSTATE_MSGDEF)
        names = list(log.joint_names)
        writer.add_metadata(
            METADATA_NAME,
            {"effort_kind": log.effort_kind.value, "source": log.source, "joint_names": ",".join(names)},
        )
        for i, s in enumerate(log.t_ns.tolist()):
            message = {
                "header": {"stamp": {"sec": s // _NS, "nanosec": s % _NS}, "frame_id": frame_id},
                "name": names,
                "position": log.position[i].tolist(),
                "velocity": [] if log.velocity is None else log.velocity[i].tolist(),
                "effort": [] if log.effort is None else log.effort[i].tolist(),
            }
            t = int(log_time_ns[i])
            writer.write_message(
                topic="/joint_states", schema=schema, message=message, log_time=t, publish_time=t
            )
        writer.finish()


def _log(samples: int, joints: int, *, velocity: bool, effort: bool, seed: int, nan: bool = True) -> Log:
    rng = np.random.default_rng(seed)
    t_ns = 1_700_000_000 * _NS + np.cumsum(rng.integers(900_000, 1_100_000, samples))
    position = rng.normal(size=(samples, joints))
    if samples and nan:
        position[samples // 2, 0] = np.nan
    return Log(
        t_ns=t_ns.astype(np.int64),
        joint_names=tuple(f"joint_{k}" if k % 2 else f"j{k}_long_name" for k in range(joints)),
        position=position,
        velocity=rng.normal(size=(samples, joints)) if velocity else None,
        effort=rng.normal(size=(samples, joints)) if effort else None,
        effort_kind=EffortKind.CURRENT if seed % 2 else EffortKind.TORQUE,
        source="test ünïcode",
    )


@pytest.mark.parametrize(
    ("samples", "joints", "velocity", "effort", "compression", "frame_id"),
    [
        (9000, 7, False, True, "zstd", ""),  # several chunks
        (4000, 6, True, True, "lz4", "base_link"),
        (3, 2, False, False, "none", "odd"),
        (1, 1, True, False, "zstd", ""),
        (0, 3, False, True, "zstd", ""),
    ],
)
def test_bytes_equal_the_per_message_writer(
    tmp_path, samples, joints, velocity, effort, compression, frame_id
):
    log = _log(samples, joints, velocity=velocity, effort=effort, seed=samples + joints)
    # Received out of order by up to 3 ms: the chunk times are minima and maxima, not ends.
    recv = log.t_ns + np.random.default_rng(1).integers(0, 3_000_000, samples)
    ours, ref = tmp_path / "ours.mcap", tmp_path / "ref.mcap"
    # At the mcap Writer's zstd level (dynid's default is faster, see the next test).
    write_jointstate_mcap(
        ours, log, frame_id=frame_id, log_time_ns=recv, compression=compression, zstd_level=3
    )
    _reference(ref, log, frame_id=frame_id, log_time_ns=recv, compression=compression)
    assert ours.read_bytes() == ref.read_bytes()


def test_chunking_and_read_back(tmp_path):
    """Several 1 MiB chunks at the default zstd level, read back by dynid's own reader and by
    the mcap library's bit for bit."""
    log = _log(20000, 7, velocity=True, effort=True, seed=3, nan=False)
    path = tmp_path / "log.mcap"
    write_jointstate_mcap(path, log)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    # 20000 messages of more than 3 · 7 float64 each: over 3 MiB of records, so at least 4 chunks.
    assert 3 * CHUNK_SIZE < 20000 * 3 * 7 * 8
    assert len(summary.chunk_indexes) >= 4
    assert summary.statistics.message_count == 20000
    back = read_log(path, log.joint_names)
    np.testing.assert_array_equal(back.t_ns, log.t_ns)
    np.testing.assert_array_equal(back.position, log.position)
    np.testing.assert_array_equal(back.velocity, log.velocity)
    np.testing.assert_array_equal(back.effort, log.effort)
    assert back.effort_kind is log.effort_kind
    # The same records as at the mcap Writer's level (whose bytes the test above pins down).
    ref = tmp_path / "level3.mcap"
    write_jointstate_mcap(ref, log, zstd_level=3)

    def records(p):
        with open(p, "rb") as fh:
            return [
                (m.channel_id, m.log_time, m.publish_time, m.data)
                for _, _, m in make_reader(fh).iter_messages()
            ]

    assert records(path) == records(ref)
    assert path.read_bytes() != ref.read_bytes()
