"""Benchmark: a default `dynid trajectory` optimization of the 6-DOF UR5 (and the 7-DOF Panda).

Runs `generate_trajectory` with the CLI's default settings (Fourier mode, 5 harmonics,
0.1 Hz, one period between two half-period ramps, 1 kHz, criterion cond, evaluation budget
3000, the CLI's regressor options) and prints, per robot, the wall-clock time, the
criterion reached against the best of the 20 random feasible trajectories, the exact cond
and rank of the base regressor over every output sample, and why the optimizer stopped.

Target: the 6-DOF run finishes within 60 s on the project's 2-core machine.

Usage: python benchmarks/bench_trajectory.py [--robots ur5 panda] [--seed 0] [--mode fourier]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.model.load import load_robot
from dynid.trajectories.api import TrajectoryConfig, TrajectoryMode, generate_trajectory

ROBOTS = Path(__file__).resolve().parent.parent / "sample_data" / "robots"
FILES = {"ur5": "ur5.urdf", "panda": "panda.urdf", "3r": "articulated_3r.toml", "2r": "planar_2r.toml"}
CLI_REGRESSOR = RegressorOptions(friction=("viscous", "coulomb", "offset"))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"], choices=sorted(FILES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", choices=["fourier", "spline"], default="fourier")
    args = parser.parse_args()
    for name in args.robots:
        model = load_robot(ROBOTS / FILES[name])
        config = TrajectoryConfig(mode=TrajectoryMode(args.mode), seed=args.seed, regressor=CLI_REGRESSOR)
        t0 = time.perf_counter()
        result = generate_trajectory(model, config)
        elapsed = time.perf_counter() - t0
        s = result.summary
        crit = s["criterion"]
        opt = s["optimization"]
        ratio = crit["random_best"] / crit["value"]
        print(
            f"{name:6s} {model.n_dof}-DOF {args.mode}: {elapsed:6.1f} s | {crit['kind']} {crit['value']:.4g} "
            f"vs best of {len(crit['random_values'])} random {crit['random_best']:.4g} "
            f"(median {crit['random_median']:.4g}, ratio {ratio:.2f}x) | cond over all {s['samples']} "
            f"samples {s['cond']:.4g}, rank {s['rank']}/{s['n_base_parameters']} | {opt['evaluations']} "
            f"evaluations, stopped by {opt['stopped_by']} | max limit use {result.usage.worst():.3f}"
        )
        if model.n_dof == 6 and args.mode == "fourier":
            print(f"       6-DOF target 60 s: {'met' if elapsed <= 60.0 else 'MISSED'}")


if __name__ == "__main__":
    main()
