"""Benchmark: JointState ingest from MCAP, dynid's fast path against the generic ROS 2 decoder.

Generates a 6-joint, 1 kHz ROS 2 bag (sensor_msgs/msg/JointState, zstd chunks, receive-time
jitter so stamps are not in file order) with mcap-ros2-support, then times, best of `--repeat`:

- ``fast``: `dynid.pipeline.logs.ingest.read_log` — chunk walk + vectorized CDR decode + sort/dedupe/mask
  into a `Log` (everything `dynid ingest` does before writing);
- ``fast decode only``: the same without building the Log (chunk walk + `decode_jointstates`);
- ``generic (mcap)``: `mcap.reader.make_reader(validate_crcs=True).iter_decoded_messages()` with
  mcap-ros2-support's `DecoderFactory`, collecting stamps and arrays into lists (the reference);
- ``generic (dynid)``: `read_log(..., decoder="generic")` — dynid's pipeline with the generic decoder.

Usage: python benchmarks/bench_ingest.py [--seconds 100] [--repeat 3]
Target: fast ≥ 200,000 messages/s; the ratio to the generic decoder is printed in the same run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from dynid.pipeline.logs.bag_reader import McapFile
from dynid.pipeline.logs.cdr import decode_jointstates
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import Log
from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap

NAMES = tuple(f"joint_{i + 1}" for i in range(6))


def make_bag(path: Path, seconds: float) -> int:
    rng = np.random.default_rng(0)
    n = int(seconds * 1000)
    t_ns = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    t = np.arange(n) * 1e-3
    w = 2 * np.pi * rng.uniform(0.1, 2.0, 6)
    q = np.sin(w * t[:, None])
    log = Log(t_ns=t_ns, joint_names=NAMES, position=q, velocity=w * np.cos(w * t[:, None]), effort=-q)
    recv = t_ns + rng.integers(0, 3_000_000, n)
    order = np.argsort(recv, kind="stable")  # record in receive order, like rosbag2
    log = Log(
        t_ns=t_ns[order],
        joint_names=NAMES,
        position=log.position[order],
        velocity=log.velocity[order],
        effort=log.effort[order],
    )
    write_jointstate_mcap(path, log, log_time_ns=recv[order], frame_id="base_link")
    return n


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def fast_read(path: Path) -> None:
    log = read_log(path, NAMES)
    assert log.n_samples > 0


def fast_decode(path: Path) -> None:
    f = McapFile(path)
    for batch in f.batches("/joint_states"):
        decode_jointstates(batch.buffer, batch.starts, batch.lengths, NAMES)


def generic_mcap(path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    stamps, pos, vel, eff = [], [], [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _s, _c, _m, msg in reader.iter_decoded_messages(topics=["/joint_states"]):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            pos.append(msg.position)
            vel.append(msg.velocity)
            eff.append(msg.effort)
    np.asarray(pos)


def generic_dynid(path: Path) -> None:
    read_log(path, NAMES, decoder="generic")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=100.0, help="bag length at 1 kHz [100]")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        n = make_bag(path, args.seconds)
        print(
            f"bag: {n} JointState messages, 6 joints, 1 kHz, {path.stat().st_size / 1e6:.1f} MB "
            f"(written in {time.perf_counter() - t0:.1f} s)"
        )
        # Same arrays from both paths (the test suite checks this in detail).
        a = read_log(path, NAMES)
        b = read_log(path, NAMES, decoder="generic")
        assert np.array_equal(a.position, b.position)
        assert np.array_equal(a.t_ns, b.t_ns)
        rows = [
            ("fast (read_log)", best(lambda: fast_read(path), args.repeat)),
            ("fast decode only", best(lambda: fast_decode(path), args.repeat)),
            ("generic (mcap + mcap_ros2)", best(lambda: generic_mcap(path), max(1, args.repeat - 1))),
            (
                "generic (read_log decoder=generic)",
                best(lambda: generic_dynid(path), max(1, args.repeat - 1)),
            ),
        ]
    ref = rows[2][1]
    for name, sec in rows:
        print(f"{name:36s} {sec:7.3f} s  {n / sec:10,.0f} msg/s  ×{ref / sec:5.2f} vs generic (mcap)")
    fast = n / rows[0][1]
    print(
        f"target ≥ 200,000 msg/s for the fast path: {'met' if fast >= 200_000 else 'NOT met'} ({fast:,.0f})"
    )


if __name__ == "__main__":
    main()
