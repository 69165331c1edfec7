"""Windows: a time window of a long log costs about its own length, early or late in the file.

Run: `.venv/bin/python benchmarks/bench_windows.py [--duration 3600] [--window 60]
[--formats csv mcap parquet]`.

Writes one long 7-joint Panda log at 1 kHz (the multi-sine of benchmarks/bench_simulate.py with
its exact inverse-dynamics torques, streamed piece by piece) as a canonical CSV, an MCAP bag and
a Parquet file, then times ``dynid -q identify ROBOT LOG --window 0:W`` against a window of the
same length five sixths into the log (``--window 3000:3060`` of an hour), each in its own process
(process start and imports included, as a user runs it), best of ``--repeat``. Target (issue 25):
late / early ≈ 1, i.e. the cost is that of the window, not of its distance from the start (a
read from the start costs about D / W times more). Ratios of the same run only: the machine
may be loaded.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROBOT = HERE.parent / "sample_data" / "robots" / "panda.urdf"
BIN = Path(sys.executable).parent
PIECE_S = 60.0


def write_logs(folder: Path, duration: float, formats: list[str]) -> dict[str, Path]:
    """The log in each format, streamed in pieces of PIECE_S (memory flat in the duration)."""
    sys.path.insert(0, str(HERE))
    import numpy as np
    from bench_simulate import multisine
    from dynid.pipeline.dynamics.equations import inverse_dynamics
    from dynid.pipeline.logs.files import open_log_writer
    from dynid.pipeline.logs.log import Log
    from dynid.pipeline.logs.mcap_writer import JointStateMcapWriter
    from dynid.pipeline.model.load import load_robot

    model = load_robot(ROBOT)
    full = multisine(model, duration, 1000.0)
    paths = {fmt: folder / f"log.{fmt}" for fmt in formats}
    signals = ("position", "velocity", "effort")
    writers = {
        fmt: JointStateMcapWriter(path, model.joint_names, signals, effort_kind="torque", source="bench")
        if fmt == "mcap"
        else open_log_writer(path, model.joint_names, signals)
        for fmt, path in paths.items()
    }
    step = int(PIECE_S * 1000)
    for start in range(0, full.n_samples, step):
        sl = slice(start, min(start + step, full.n_samples))
        q, qd, qdd = full.position[sl], full.velocity[sl], full.acceleration[sl]
        tau = inverse_dynamics(model, q, qd, qdd)
        piece = Log(full.t_ns[sl], model.joint_names, np.ascontiguousarray(q), velocity=qd, effort=tau)
        for writer in writers.values():
            writer.add(piece)
    for writer in writers.values():
        writer.commit({"source": "bench"})
    return paths


def timed(args: list[str]) -> float:
    """Wall time (s) of one command in its own process."""
    start = time.perf_counter()
    proc = subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr}")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="log length (s)")
    parser.add_argument("--window", type=float, default=60.0, help="window length (s)")
    parser.add_argument("--repeat", type=int, default=2, help="best of this many runs")
    parser.add_argument("--formats", nargs="+", default=["csv", "mcap", "parquet"])
    args = parser.parse_args()
    dynid = str(BIN / "dynid")
    d, w = args.duration, args.window
    windows = {"early": f"0:{w:g}", "late": f"{d * 5 / 6:g}:{d * 5 / 6 + w:g}"}
    print(f"load average before the run: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        start = time.perf_counter()
        paths = write_logs(tmp, d, args.formats)
        sizes = ", ".join(f"{fmt} {p.stat().st_size / 1e6:.0f} MB" for fmt, p in paths.items())
        print(f"{d:g} s 7-joint 1 kHz log written in {time.perf_counter() - start:.0f} s ({sizes})")
        print(f"{'format':<8} {'window':>16} {'wall':>8}")
        for fmt, path in paths.items():
            walls = {}
            for name, window in windows.items():
                cmd = [
                    dynid,
                    "-q",
                    "identify",
                    str(ROBOT),
                    str(path),
                    "-o",
                    str(tmp / "out"),
                    "--window",
                    window,
                ]
                walls[name] = min(timed(cmd) for _ in range(args.repeat))
                print(f"{fmt:<8} {'--window ' + window:>16} {walls[name]:7.2f} s", flush=True)
            print(f"{fmt:<8} {'late / early':>16} {walls['late'] / walls['early']:7.2f}x", flush=True)
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
