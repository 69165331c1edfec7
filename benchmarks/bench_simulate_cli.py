"""`dynid simulate` as a user runs it (its own process, start included) against a plain Pinocchio script.

Run: `.venv/bin/python benchmarks/bench_simulate_cli.py [--duration 60] [--repeat 3] [--format csv|mcap]`.

The trajectory is `dynid trajectory panda.urdf --duration D --seed 1`. Each command runs in its
own process, the sides alternating, each keeping its best of `--repeat`:

- warm: `dynid simulate panda.urdf TRAJ -o LOG` with numba's cache filled, against
  benchmarks/pinocchio_simulate.py (the same controller and RK4 in a Python loop over
  `pinocchio.aba`, reading the same CSV and writing a CSV log). Target: reference / dynid ≥ 2.
- first call after installing: a new NUMBA_CACHE_DIR each time, filled by the install step
  (`python -m dynid.pipeline.sim.warmup`, what `make` runs; not timed), then the command; and the
  same with the cache left empty (a plain `pip install` without that step), against warm.
  Target: first / warm ≤ 3.

Wall time and CPU time (user + system of the child) are printed: on a loaded machine the CPU
times are the steadier, the ratios of both come from the same run.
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


def timed(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU time (s) of one command in its own process."""
    start = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise SystemExit(f"{' '.join(args)} failed: {err}")
    return wall, usage.ru_utime + usage.ru_stime


def best(times: list[tuple[float, float]]) -> tuple[float, float]:
    """The smallest wall and the smallest CPU time of the repeats."""
    return min(t[0] for t in times), min(t[1] for t in times)


def row(label: str, wall: float, cpu: float, note: str = "") -> None:
    print(f"{label:<46} wall {wall:6.2f} s  cpu {cpu:6.2f} s  {note}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--format", choices=["csv", "mcap"], default="csv", help="dynid's log format")
    args = parser.parse_args()
    dynid = str(BIN / "dynid")
    print(f"load average before the run: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        traj = tmp / "traj.csv"
        duration = f"{args.duration:g}"
        make = [dynid, "-q", "trajectory", str(ROBOT), "-o", str(traj), "--duration", duration, "--seed", "1"]
        subprocess.run(make, check=True)
        simulate = [dynid, "simulate", str(ROBOT), str(traj), "-o", str(tmp / f"log.{args.format}")]
        reference = [sys.executable, str(HERE / "pinocchio_simulate.py"), str(ROBOT), str(traj)]
        reference += ["-o", str(tmp / "reference.csv")]
        warm_env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "warm-cache")}
        timed(simulate, warm_env)  # fills the warm cache (and the page cache)
        warm, ref, first, installed = [], [], [], []
        for k in range(args.repeat):
            warm.append(timed(simulate, warm_env))
            ref.append(timed(reference))
            first.append(timed(simulate, {**os.environ, "NUMBA_CACHE_DIR": str(tmp / f"cold-cache-{k}")}))
            fresh = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / f"installed-cache-{k}")}
            subprocess.run([sys.executable, "-m", "dynid.pipeline.sim.warmup"], env=fresh, check=True)
            installed.append(timed(simulate, fresh))
        (w_wall, w_cpu), (r_wall, r_cpu), (f_wall, f_cpu) = best(warm), best(ref), best(first)
        i_wall, i_cpu = best(installed)
        label = f"{args.duration:g} s Panda, best of {args.repeat}:"
        print(label)
        row("pinocchio_simulate.py (RK4 loop, CSV log)", r_wall, r_cpu)
        row(
            f"dynid simulate, warm ({args.format} log)",
            w_wall,
            w_cpu,
            f"reference / dynid: wall {r_wall / w_wall:.2f}x, cpu {r_cpu / w_cpu:.2f}x (target >= 2)",
        )
        row(
            "dynid simulate, first call after make's install",
            i_wall,
            i_cpu,
            f"first / warm: wall {i_wall / w_wall:.2f}x, cpu {i_cpu / w_cpu:.2f}x (target <= 3)",
        )
        row(
            "dynid simulate, first call (empty numba cache)",
            f_wall,
            f_cpu,
            f"first / warm: wall {f_wall / w_wall:.2f}x, cpu {f_cpu / w_cpu:.2f}x (target <= 3)",
        )
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
