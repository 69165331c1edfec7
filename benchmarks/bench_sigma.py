"""Are dynid's 95 % intervals honest on closed loops? Coverage and median |z| against the truth.

Run: `.venv/bin/python benchmarks/bench_sigma.py [--sets 3r,3r-sign,ur5,panda] [--runs K] [--workdir DIR]`.

Each set is a handful of `dynid simulate` closed loops (PD + gravity feedforward, 1 kHz, 2^20-count
encoders, 1 % torque noise) of one excitation, each run with its own perturbed truth and noise,
identified with `dynid identify` defaults. For every (run, base parameter) pair
z = (β̂ − β)/σ̂, β the truth mapped through the model's own base combination. Printed per set:
the coverage of β̂ ± 1.96σ̂ (target 85–98 %) and the median |z| (0.67 for calibrated Gaussian
errors; target ≤ 1.0), with the reported σ and with its noise term only (σ without the reversal
bias, `Estimate.reversal_bias`), and the textbook white-residual σ.

Sets: `3r` — the articulated 3R arm, 30 s, 8 runs ±10 %, Coulomb tanh(q̇/0.001); `3r-sign` —
the same with ε = 1e-4 (a sign function to the integrator; ≈ 10× slower to simulate); `ur5`,
`panda` — 60 s, 8 runs, the URDF with a payload and drives of `bench_accuracy.prior_parameters`
perturbed ±25 %, ε = 0.001. Simulations are cached in `--workdir`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.model.load import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_accuracy

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
SETS = {
    "3r": ("articulated_3r.toml", 30, 8, "10", "0.001", False),
    "3r-sign": ("articulated_3r.toml", 30, 8, "10", "0.0001", False),
    "ur5": ("ur5.urdf", 60, 8, "25", "0.001", True),
    "panda": ("panda.urdf", 60, 8, "25", "0.001", True),
}


def _dynid(*args: str) -> None:
    res = CliRunner().invoke(cli, ["-q", *args])
    if res.exit_code != 0:
        raise SystemExit(f"dynid {' '.join(args)} failed: {res.output}")


def _runs(name: str, work: Path, runs: int | None) -> list[Path]:
    """The set's logs (simulated once, then cached); `runs` overrides the set's count (run k is
    the same whatever the count: its seed is the k-th spawned from the set's)."""
    robot_file, duration, set_runs, perturb, eps, prior = SETS[name]
    runs = set_runs if runs is None else runs
    robot = ROBOTS / robot_file
    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    traj = folder / "traj.csv"
    if not traj.exists():
        _dynid("trajectory", str(robot), "-o", str(traj), "--duration", str(duration), "--seed", "1")
    logs = [folder / f"run_{k:03d}.mcap" for k in range(runs)]
    if not all(p.exists() for p in logs):
        extra = []
        if prior:
            key = robot_file.split(".")[0]
            truth = folder / "prior.json"
            truth.write_text(json.dumps(bench_accuracy.prior_parameters(key, load_robot(robot))))
            extra = ["--truth", str(truth)]
        _dynid(
            "simulate", str(robot), str(traj), "-o", str(folder / "run.mcap"), "--runs", str(runs),
            "--seed", "3", "--perturb", perturb, "--coulomb-eps", eps, *extra,
        )  # fmt: skip
    return logs


def _z_scores(robot: Path, log: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """z with the reported σ, with its noise term only, and with the white-residual σ."""
    out = log.with_suffix("")
    _dynid("identify", str(robot), str(log), "-o", str(out), "--states", "none")
    mf = read_model(out / "model.json")
    truth = json.loads(log.with_suffix(".truth.json").read_text())["parameters"]
    pi = np.array([truth.get(c, 0.0) for c in mf.base.column_names])
    err = mf.values - (mf.base.combination @ pi)[list(mf.columns)]
    bias = mf.estimation.reversal_bias
    noise = mf.std if bias is None else np.sqrt(np.clip(mf.std**2 - bias**2, 0.0, None))
    return err / mf.std, err / noise, err / mf.estimation.std_white


def _line(label: str, z: list[np.ndarray]) -> str:
    """Coverage with its standard error between runs (a run's parameters share its noise and
    truth, so the runs, not the pairs, are the independent draws) and the median |z|."""
    covered = [np.mean(np.abs(zk) < 1.96) for zk in z]
    se = np.std(covered, ddof=1) / np.sqrt(len(covered)) if len(covered) > 1 else float("nan")
    every = np.concatenate(z)
    cover, median = 100 * np.mean(np.abs(every) < 1.96), np.median(np.abs(every))
    return f"{label} coverage {cover:5.1f} % (± {100 * se:.1f} between runs), median |z| {median:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="3r,3r-sign,ur5,panda")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/dynid_bench_sigma"))
    ap.add_argument("--runs", type=int, default=None, help="runs per set (default: the set's own)")
    args = ap.parse_args()
    for name in args.sets.split(","):
        robot = ROBOTS / SETS[name][0]
        parts = [_z_scores(robot, log) for log in _runs(name, args.workdir, args.runs)]
        reported, noise, white = (list(p) for p in zip(*parts, strict=True))
        print(f"== {name}: {len(parts)} runs, {sum(z.size for z in reported)} (run, parameter) pairs")
        print("  " + _line("reported σ:          ", reported))
        print("  " + _line("noise term only:     ", noise))
        print("  " + _line("white-residual σ:    ", white))


if __name__ == "__main__":
    main()
