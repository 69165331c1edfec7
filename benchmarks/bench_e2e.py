"""Benchmark: `dynid identify` + `dynid predict` end to end against a peer script, in one run.

Workload: two 60 s runs of the 7-joint Panda at 1 kHz, simulated by dynid (PD + gravity
compensation on a multi-sine, 10 % perturbed truth, default sensors), each written as a
ROS 2 bag (MCAP, sensor_msgs/JointState) for dynid and as the same data in CSV for the peer.

- dynid: `dynid -q identify panda.urdf RUN1.mcap -o OUT` (report included) then
  `dynid -q predict panda.urdf OUT/model.json RUN2.mcap -o PRED.csv`, as two processes;
- peer: `benchmarks/peer_identify.py` (pandas read, filtfilt, Pinocchio regressor loop,
  pivoted QR, lstsq OLS + WLS, predict), one process.

Both sides run as fresh processes (imports count: the user waits for them), alternating
`--repeat` times; each keeps its best. Also prints `dynid --help` (best of 5, a fresh
process each), and identify without states.csv (`--states none`; before that option existed,
the command with its states writer replaced by one that drops the rows).

Usage: python benchmarks/bench_e2e.py [--repeat 3] [--data DIR]
Target: peer / dynid ≥ 3.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROBOTS = HERE.parent / "sample_data" / "robots"
PANDA = ROBOTS / "panda.urdf"
DYNID = [sys.executable, "-c", "from dynid.cli.main import cli; cli()"]
# Until `identify --states none` exists: the same command with states.csv not written (its writer
# replaced by one that drops the rows), to show what the command costs without that file.
NO_STATES = [
    sys.executable,
    "-c",
    "import dynid.pipeline.stages.identify as s\n"
    "class W:\n"
    "    def __init__(self, *a, **k): pass\n"
    "    def add(self, *a, **k): pass\n"
    "    def commit(self, *a, **k): pass\n"
    "    def abort(self): pass\n"
    "s.LogCsvWriter = W\n"
    "from dynid.cli.main import cli; cli()",
]


def exciting(model, duration: float, rate: float, seed: int):
    """Five harmonics of 0.1 Hz per joint with random phases, within 90 % of every limit."""
    from dynid.pipeline.logs.log import Log

    rng = np.random.default_rng(seed)
    n = model.n_dof
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    vel, acc = model.limit_array("velocity"), model.limit_array("acceleration")
    t = np.arange(round(duration * rate) + 1) / rate
    q = np.tile(mid, (t.size, 1))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    for k in range(1, 6):
        w = 2 * np.pi * 0.1 * k
        scale = 0.9 * np.minimum.reduce([0.5 * half / 5, vel / (5 * w), acc / (5 * w**2)])
        a = rng.uniform(0.3, 1.0, n) * scale * rng.choice([-1, 1], n)
        # 1 − cos: starts at rest at mid-range.
        q += a * (1 - np.cos(w * t[:, None]))
        qd += a * w * np.sin(w * t[:, None])
        qdd += a * w**2 * np.cos(w * t[:, None])
    return Log(
        t_ns=np.round(t * 1e9).astype(np.int64),
        joint_names=model.joint_names,
        position=q,
        velocity=qd,
        acceleration=qdd,
    )


def make_data(folder: Path, duration: float) -> tuple[Path, Path, Path, Path]:
    """RUN1/RUN2 as .mcap and .csv (simulated once; reused when present)."""
    from dynid.pipeline.logs.log import write_log_csv
    from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap
    from dynid.pipeline.model.load import load_robot
    from dynid.pipeline.sim.simulate import SimulationConfig, simulate

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    model = load_robot(PANDA)
    for k in (1, 2):
        mcap, csv = folder / f"run{k}.mcap", folder / f"run{k}.csv"
        if not (mcap.is_file() and csv.is_file()):
            traj = exciting(model, duration, 1000.0, seed=k)
            res = simulate(model, traj, SimulationConfig(perturb_pct=10.0), rng=np.random.default_rng(0))
            write_jointstate_mcap(mcap, res.log)
            # Same data; the CSV's t in s from the first sample (what pandas users read).
            log = res.log.replace(t_ns=res.log.t_ns - res.log.t_ns[0])
            write_log_csv(csv, log)
        out += [mcap, csv]
    return out[0], out[1], out[2], out[3]


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall


def has_option(command: str, option: str) -> bool:
    proc = subprocess.run([*DYNID, command, "--help"], capture_output=True, text=True)
    return option in proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--data", type=Path, default=None, help="folder to keep the simulated logs in")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp) / "data"
        mcap1, csv1, mcap2, csv2 = make_data(data, args.duration)
        out = Path(tmp) / "out"
        has_states = has_option("identify", "--states")
        identify = [*DYNID, "-q", "identify", str(PANDA), str(mcap1), "-o", str(out)]
        predict = [
            *DYNID,
            "-q",
            "predict",
            str(PANDA),
            str(out / "model.json"),
            str(mcap2),
            "-o",
            str(out / "p.csv"),
        ]
        peer = [
            sys.executable,
            str(HERE / "peer_identify.py"),
            str(PANDA),
            str(csv1),
            str(csv2),
            str(out / "peer"),
        ]
        print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine)")
        print("identify as a user runs it (writes OUTDIR/states.csv), and without states.csv")
        # Without states.csv: `--states none`, or (before that option) the writer replaced.
        no_states = [*identify, "--states", "none"] if has_states else [*NO_STATES, *identify[len(DYNID) :]]
        best_d, best_p, best_n = np.inf, np.inf, np.inf
        for k in range(args.repeat):
            t_id = timed(identify)
            t_pr = timed(predict)
            t_peer = timed(peer)
            best_d, best_p = min(best_d, t_id + t_pr), min(best_p, t_peer)
            line = (
                f"  run {k + 1}: dynid identify {t_id:.2f} s + predict {t_pr:.2f} s = {t_id + t_pr:.2f} s, "
                f"peer {t_peer:.2f} s, ratio {t_peer / (t_id + t_pr):.2f}x"
            )
            t_ns = timed(no_states)
            best_n = min(best_n, t_ns + t_pr)
            line += f"; identify without states.csv {t_ns:.2f} s, ratio {t_peer / (t_ns + t_pr):.2f}x"
            print(line)
        print(f"best: dynid {best_d:.2f} s, peer {best_p:.2f} s, ratio {best_p / best_d:.2f}x (target >= 3x)")
        print(f"best without states.csv: dynid {best_n:.2f} s, ratio {best_p / best_n:.2f}x")
        helps = [timed([sys.executable, "-m", "dynid.cli.main", "--help"]) for _ in range(5)]
        print(f"dynid --help: best {min(helps):.3f} s of 5 fresh processes (target < 0.3 s)")


if __name__ == "__main__":
    main()
