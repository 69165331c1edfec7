"""Benchmark: JointState ingest from MCAP, dynid's fast path against the generic ROS 2 decoder.

Generates a 6-joint, 1 kHz ROS 2 bag (sensor_msgs/msg/JointState, zstd chunks, receive-time
jitter so stamps are not in file order) with mcap-ros2-support, then times, best of `--repeat`:

- ``fast``: `dynid.pipeline.logs.ingest.read_log` — chunk walk + vectorized CDR decode + sort/dedupe/mask
  into a `Log` (everything `dynid ingest` does before writing);
- ``fast decode only``: the same without building the Log (chunk walk + `decode_jointstates`);
- ``generic (mcap)``: `mcap.reader.make_reader(validate_crcs=True).iter_decoded_messages()` with
  mcap-ros2-support's `DecoderFactory`, collecting stamps and arrays into lists (the reference);
- ``generic (dynid)``: `read_log(..., decoder="generic")` — dynid's pipeline with the generic decoder.

Then, in the same run:

- **intermediates** (the log as a 6-joint state file, t + q, q̇, q̈, τ = 25 columns): CSV write by
  dynid (`write_log_csv`, vectorized exact ``%+.16e``) next to ``np.savetxt("%.17g")`` (dynid's
  former writer) and ``pandas.DataFrame.to_csv``; Parquet write and read (`write_log_file`,
  `read_log` on ``.parquet``) next to the CSV read (`read_log` on the CSV) — rows/s;
- **generic messages**: a custom controller-state type (``feedback.positions`` …) read through
  field paths (`read_log` with ``position_field=...``) next to the plain mcap-ros2-support
  decoder loop collecting the same fields — msg/s.

Usage: python benchmarks/bench_ingest.py [--seconds 100] [--generic-seconds 20] [--repeat 3]
Targets: fast ≥ 200,000 messages/s; CSV write ≥ 5× ``np.savetxt``; ratios printed in the same run.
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


ARM_TYPE = "bench_msgs/msg/ArmState"
ARM_MSGDEF = """std_msgs/Header header
string[] joint_names
bench_msgs/Point feedback
================================================================================
MSG: bench_msgs/Point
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


def make_arm_bag(path: Path, seconds: float) -> int:
    from mcap_ros2.writer import Writer

    n = int(seconds * 1000)
    rng = np.random.default_rng(1)
    q = rng.standard_normal((n, 6))
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(ARM_TYPE, ARM_MSGDEF)
        for i in range(n):
            s = 1_700_000_000_000_000_000 + i * 1_000_000
            row = q[i].tolist()
            w.write_message(
                topic="/arm/controller_state",
                schema=schema,
                message={
                    "header": {"stamp": {"sec": s // 1_000_000_000, "nanosec": s % 1_000_000_000}},
                    "joint_names": list(NAMES),
                    "feedback": {"positions": row, "velocities": row, "effort": row},
                },
                log_time=s,
                publish_time=s,
            )
        w.finish()
    return n


def arm_fields(path: Path) -> None:
    from dynid.pipeline.logs.config import IngestConfig

    cfg = IngestConfig(
        topic="/arm/controller_state",
        position_field="feedback.positions",
        velocity_field="feedback.velocities",
        effort_field="feedback.effort",
    )
    read_log(path, NAMES, cfg)


def arm_generic_loop(path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    stamps, pos, vel, eff = [], [], [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _s, _c, _m, msg in reader.iter_decoded_messages(topics=["/arm/controller_state"]):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            pos.append(msg.feedback.positions)
            vel.append(msg.feedback.velocities)
            eff.append(msg.feedback.effort)
    np.asarray(pos)


def intermediates(log: Log, folder: Path, repeat: int) -> list[tuple[str, float]]:
    import pandas as pd
    from dynid.pipeline.logs.files import write_log_file
    from dynid.pipeline.logs.log import write_log_csv

    states = log.replace(acceleration=-log.position)
    t = (states.t_ns - states.t_ns[0]) * 1e-9
    table = np.hstack([t[:, None], states.position, states.velocity, states.acceleration, states.effort])
    columns = ["t"] + [f"{p}_{j}" for p in ("q", "qd", "qdd", "tau") for j in NAMES]
    frame = pd.DataFrame(table, columns=columns)
    csv, pq = folder / "states.csv", folder / "states.parquet"

    def savetxt() -> None:
        with open(folder / "savetxt.csv", "w") as fh:
            fh.write(",".join(columns) + "\n")
            np.savetxt(fh, table, fmt="%.17g", delimiter=",")

    rows = [
        ("CSV write: dynid (exact %+.16e)", best(lambda: write_log_csv(csv, states), repeat)),
        ("CSV write: np.savetxt %.17g (before)", best(savetxt, max(1, repeat - 1))),
        (
            "CSV write: pandas.to_csv",
            best(lambda: frame.to_csv(folder / "pd.csv", index=False), max(1, repeat - 1)),
        ),
    ]
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        print("pyarrow not installed: Parquet rows skipped (pip install 'dynid[parquet]')")
        rows.append(("CSV read: dynid read_log", best(lambda: read_log(csv, NAMES), repeat)))
        return rows
    rows += [
        ("Parquet write: dynid", best(lambda: write_log_file(pq, states), repeat)),
        ("Parquet read: dynid read_log", best(lambda: read_log(pq, NAMES), repeat)),
        ("CSV read: dynid read_log", best(lambda: read_log(csv, NAMES), repeat)),
        ("CSV read: pandas.read_csv (C engine)", best(lambda: pd.read_csv(csv, engine="c"), repeat)),
    ]
    back = read_log(pq, NAMES)
    assert np.array_equal(back.position, states.position)
    assert np.array_equal(read_log(csv, NAMES).effort, states.effort)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=100.0, help="bag length at 1 kHz [100]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--generic-seconds", type=float, default=20.0, help="custom-message bag length [20]")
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
        inter = intermediates(a, Path(tmp), args.repeat)
        arm = Path(tmp) / "arm.mcap"
        n_arm = make_arm_bag(arm, args.generic_seconds)
        generic_rows = [
            ("field paths: dynid read_log", best(lambda: arm_fields(arm), args.repeat)),
            ("field paths: mcap_ros2 decoder loop", best(lambda: arm_generic_loop(arm), args.repeat)),
        ]
    ref = rows[2][1]
    for name, sec in rows:
        print(f"{name:36s} {sec:7.3f} s  {n / sec:10,.0f} msg/s  ×{ref / sec:5.2f} vs generic (mcap)")
    fast = n / rows[0][1]
    print(
        f"target ≥ 200,000 msg/s for the fast path: {'met' if fast >= 200_000 else 'NOT met'} ({fast:,.0f})"
    )
    print(f"\nintermediates: {n} rows × 25 columns (t, q, q̇, q̈, τ of 6 joints)")
    ref = inter[1][1]
    for name, sec in inter:
        print(f"{name:36s} {sec:7.3f} s  {n / sec:10,.0f} rows/s  ×{ref / sec:5.2f} vs np.savetxt")
    speedup = inter[1][1] / inter[0][1]
    print(f"target CSV write ≥ 5× np.savetxt: {'met' if speedup >= 5 else 'NOT met'} (×{speedup:.2f})")
    print(f"\ngeneric messages: {n_arm} {ARM_TYPE} messages (feedback.positions/velocities/effort)")
    ref = generic_rows[1][1]
    for name, sec in generic_rows:
        print(f"{name:36s} {sec:7.3f} s  {n_arm / sec:10,.0f} msg/s  ×{ref / sec:5.2f} vs decoder loop")


if __name__ == "__main__":
    main()
