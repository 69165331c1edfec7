"""Scale: time and peak memory of the commands against the duration, as a user runs them.

Run: `.venv/bin/python benchmarks/bench_scale.py [--durations 60 600 3600] [--runs 8]
[--reference-max 600] [--cold]`.

One process per command (process start and imports included, as a new user meets them), each
timed by wall clock and measured by its own peak resident memory (``os.wait4``'s rusage of
that child: ``ru_maxrss``). Per duration of a 7-joint Panda multi-sine at 1 kHz (the
trajectory of benchmarks/bench_simulate.py, written as a trajectory CSV):

- ``dynid simulate`` (one run, MCAP) and ``dynid simulate --runs K``;
- ``dynid identify`` of the simulated log, whole and with ``--window 0:60``;
- the reference: a plain Pinocchio RK4 script (bench_simulate.pinocchio_rk4 on the same
  trajectory file, its own process), up to ``--reference-max`` seconds (it runs at about 25 µs
  per RK4 stage: an hour takes minutes);

and, with ``--cold``, the first ``dynid simulate`` of the shortest duration with an empty numba
cache (NUMBA_CACHE_DIR), against the same command warm. The ratios printed (reference / dynid
time, cold / warm) come from the same run. Targets (issue 25): simulate ≥ 2× the reference;
peak memory ≤ 500 MB at 3600 s, with and without --runs 8; cold ≤ 3× warm.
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

REFERENCE = """
import sys, time
sys.path.insert(0, {here!r})
import numpy as np
from bench_simulate import pinocchio_rk4
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim.simulate import SimulationConfig
model = load_robot({robot!r})
traj = read_log_csv({traj!r}, joint_names=model.joint_names)
pinocchio_rk4({robot_path!r}, model, traj, SimulationConfig(), 1)
"""


def measured(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall time (s) and peak resident memory (MB) of one command in its own process."""
    start = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {err}")
    return wall, usage.ru_maxrss / 1024.0  # Linux: kilobytes


def write_trajectory(path: Path, duration: float) -> None:
    """The multi-sine of bench_simulate as a CSV, written by a child process: this process stays
    small, so a command's child (forked from it, then exec'd) does not start with its pages."""
    subprocess.run([sys.executable, __file__, "--write-trajectory", str(path), str(duration)], check=True)


def _write_trajectory_here(path: Path, duration: float) -> None:
    """The multi-sine of bench_simulate (three harmonics per joint, within the limits) as a CSV."""
    sys.path.insert(0, str(HERE))
    from bench_simulate import multisine
    from dynid.pipeline.logs.log import write_log_csv
    from dynid.pipeline.model.load import load_robot

    write_log_csv(path, multisine(load_robot(ROBOT), duration, 1000.0))


def row(label: str, duration: float, wall: float, rss: float, note: str = "") -> None:
    print(f"{label:<34} {duration:>7g} s  {wall:8.2f} s  {rss:8.0f} MB  {note}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0, 3600.0])
    parser.add_argument("--runs", type=int, default=8, help="Monte-Carlo runs of the --runs row")
    parser.add_argument("--reference-max", type=float, default=600.0, help="longest reference run (s)")
    parser.add_argument(
        "--cold", action="store_true", help="also time a first call with an empty numba cache"
    )
    parser.add_argument("--no-identify", action="store_true", help="skip the identify rows")
    parser.add_argument("--write-trajectory", nargs=2, metavar=("PATH", "DURATION"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.write_trajectory:
        _write_trajectory_here(Path(args.write_trajectory[0]), float(args.write_trajectory[1]))
        return
    dynid = str(BIN / "dynid")
    print(f"load average before the run: {os.getloadavg()[0]:.2f}")
    print(f"{'command':<34} {'duration':>9}  {'wall':>9}  {'peak RSS':>11}")
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        for duration in args.durations:
            traj = tmp / f"traj{duration:g}.csv"
            write_trajectory(traj, duration)
            log = tmp / f"log{duration:g}.mcap"
            simulate = [dynid, "simulate", str(ROBOT), str(traj), "-o", str(log)]
            measured(simulate)  # warm-up: numba's cache loaded (or compiled) once, the page cache filled
            wall, rss = measured(simulate)
            reference = None
            if duration <= args.reference_max:
                script = REFERENCE.format(
                    here=str(HERE), robot=str(ROBOT), traj=str(traj), robot_path=str(ROBOT)
                )
                reference, ref_rss = measured([sys.executable, "-c", script])
                row("pinocchio RK4 script", duration, reference, ref_rss)
            note = f"reference / dynid {reference / wall:.2f}x" if reference else ""
            row("dynid simulate", duration, wall, rss, note)
            runs = tmp / f"runs{duration:g}.mcap"
            wall_k, rss_k = measured([*simulate[:-1], str(runs), "--runs", str(args.runs)])
            row(
                f"dynid simulate --runs {args.runs}", duration, wall_k, rss_k, f"{wall_k / wall:.2f}x one run"
            )
            if args.no_identify:
                traj.unlink()
                continue
            out = tmp / f"id{duration:g}"
            wall_i, rss_i = measured([dynid, "-q", "identify", str(ROBOT), str(log), "-o", str(out)])
            row("dynid identify", duration, wall_i, rss_i)
            wall_w, rss_w = measured(
                [dynid, "-q", "identify", str(ROBOT), str(log), "-o", str(out), "--window", "0:60"]
            )
            row("dynid identify --window 0:60", duration, wall_w, rss_w)
            for path in tmp.glob(f"runs{duration:g}_*"):
                path.unlink()
            traj.unlink()
        if args.cold:
            duration = min(args.durations)
            traj = tmp / "cold.csv"
            write_trajectory(traj, duration)
            simulate = [dynid, "simulate", str(ROBOT), str(traj), "-o", str(tmp / "cold.mcap")]
            env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba-cache")}
            cold, cold_rss = measured(simulate, env)
            warm, _ = measured(simulate, env)
            row(
                "dynid simulate, cold numba cache",
                duration,
                cold,
                cold_rss,
                f"{cold / warm:.2f}x warm ({warm:.2f} s)",
            )
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
