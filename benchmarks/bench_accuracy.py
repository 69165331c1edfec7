"""Accuracy rehearsal: identify a closed-loop arm whose truth is hidden from dynid, predict a second run.

Run: `.venv/bin/python benchmarks/bench_accuracy.py [--duration 60] [--robots ur5,panda] [--mc 20]`.

Conditions (per robot, UR5 and Panda): `dynid trajectory` excitations (train: seed 1, validation:
seed 2, `--max-evals 300`), executed by `dynid simulate`'s closed loop at 1 kHz: PD with gravity
feedforward on the nominal (URDF) model, 10 Hz bandwidth; 2^20-count encoders; no velocity
channel; 1 % torque noise. The true robot is the URDF plus a payload on the last link (a 6 cm
cube of 1.2 kg on the UR5, 0.8 kg on the Panda, off-centre), rotor inertia, viscous and Coulomb
friction, all then perturbed by ±25 % (`--perturb 25`). The Coulomb friction is tanh(q̇/ε) with the
simulator's default ε = 0.01 rad/s (F_c·sign(q̇) within 0.1 % above 0.035 rad/s); a smaller ε makes
the RK4 step (and the run) ≥ 10× slower.

Score (the figure printed): the model is identified on the training log, the torques of the
validation log are predicted from its logged (quantized) positions with `dynid predict`, and
compared with the TRUE applied torques (noise-free, period-averaged, what the motor produced) on
the rows where the joint moves faster than 0.05 rad/s (true velocity); per joint the relative RMS
error, and the maximum over joints.

Rows printed: dynid defaults (`dynid identify ROBOT train.csv -o DIR`), the same with each
`--estimator`, and the textbook baseline (`--cutoff 10 --min-speed 0 --weighting none`: fixed 10 Hz,
all rows, OLS). Monte-Carlo: `--mc K` training logs with the same truth and motion and fresh
torque-noise draws; the fraction of (run, base parameter) pairs whose 95 % interval β̂ ± 1.96σ
holds the true base parameter (the truth mapped through the model's own base combination).
Everything is cached in `--workdir` (simulations are the slow part: ≈ 3 min per 60 s run).
`--iv` adds the `--estimator iv` row (IDIM-IV with the training trajectory as `--reference` and the
simulation's default controller); it is off by default because every IV iteration simulates the
training run again (1–5 simulations, ≈ 3 min each for 60 s runs).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import all_parameters, parameter_vector, read_parameters
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim import sensors as sens
from dynid.pipeline.sim.simulate import SimulationConfig, parse_truth_overrides, simulate

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
MIN_SPEED = 0.05
PAYLOAD_KG = {"ur5": 1.2, "panda": 0.8}
# (armature kg·m², viscous N·m·s/rad, Coulomb N·m) per joint, before the ±25 % perturbation.
DRIVES = {
    "ur5": [(0.4, 3.0, 5.0)] * 3 + [(0.08, 0.8, 1.5)] * 3,
    "panda": [(0.3, 0.6, 1.0)] * 4 + [(0.05, 0.15, 0.4)] * 3,
}
ESTIMATORS: tuple[str, ...] = ()
TEXTBOOK = ["--cutoff", "10", "--min-speed", "0", "--weighting", "none"]


def run(args: list[str]) -> str:
    res = CliRunner().invoke(cli, args)
    if res.exit_code not in (0, 3):
        detail = res.stderr or res.output or repr(res.exception)
        raise SystemExit(f"dynid {' '.join(args)} failed ({res.exit_code}): {detail}")
    return res.stderr


def prior_parameters(robot: str, model) -> dict[str, float]:
    """The robot file's parameters with the payload on the last link and the drive parameters."""
    names, values = all_parameters(model)
    p = {k: float(v) for k, v in zip(names, values, strict=True)}
    last, m = model.joint_names[-1], PAYLOAD_KG[robot]
    c = np.array([0.02, -0.015, 0.04])
    inertia = m * 0.06**2 / 6 * np.eye(3) + m * (c @ c * np.eye(3) - np.outer(c, c))
    p[f"{last}.m"] += m
    for k, ci in zip(("mx", "my", "mz"), c, strict=True):
        p[f"{last}.{k}"] += m * ci
    for k, (a, b) in zip(
        ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"),
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        strict=True,
    ):
        p[f"{last}.{k}"] += inertia[a, b]
    for j, (ia, fv, fc) in zip(model.joint_names, DRIVES[robot], strict=True):
        p[f"{j}.Ia"], p[f"{j}.Fv"], p[f"{j}.Fc"] = ia, fv, fc
    return p


def rehearsal(robot: str, work: Path, duration: float) -> dict[str, Path]:
    """Trajectories, the perturbed truth, the training and validation logs (cached)."""
    urdf = ROBOTS / f"{robot}.urdf"
    model = load_robot(urdf)
    files = {}
    for role, seed in (("train", 1), ("val", 2)):
        traj = work / f"{robot}_traj_{role}.csv"
        if not traj.exists():
            run(
                [
                    "trajectory",
                    str(urdf),
                    "-o",
                    str(traj),
                    "--duration",
                    f"{duration:g}",
                    "--seed",
                    str(seed),
                    "--max-evals",
                    "300",
                ]
            )
        files[f"traj_{role}"] = traj
    prior = work / f"{robot}_prior.json"
    prior.write_text(json.dumps(prior_parameters(robot, model)))
    truth_json = work / f"{robot}_truth.json"
    for role, seed in (("train", 1), ("val", 2)):
        log_path, clean_path = work / f"{robot}_{role}.csv", work / f"{robot}_{role}_clean.csv"
        files[role], files[f"{role}_clean"] = log_path, clean_path
        if log_path.exists() and clean_path.exists():
            continue
        traj = read_log_csv(files[f"traj_{role}"], joint_names=model.joint_names)
        if role == "train":
            overrides, perturb = parse_truth_overrides(read_parameters(prior)), 25.0
        else:  # the same true robot as the training run
            overrides, perturb = parse_truth_overrides(read_parameters(truth_json)), 0.0
        config = SimulationConfig(truth_parameters=overrides, perturb_pct=perturb)
        result = simulate(model, traj, config, rng=np.random.default_rng(seed))
        if role == "train":
            names, values = all_parameters(result.truth)
            truth_json.write_text(json.dumps({k: float(v) for k, v in zip(names, values, strict=True)}))
        write_log_csv(log_path, result.log)
        st = result.states
        clean = sens.sampled_torque(st.t_ns - st.t_ns[0], st.command, sens.TorqueSampling.AVERAGE)
        write_log_csv(
            clean_path,
            Log(
                t_ns=result.log.t_ns,
                joint_names=model.joint_names,
                position=st.q,
                velocity=st.qd,
                effort=clean,
            ),
        )
    files["truth"] = truth_json
    files["urdf"] = urdf
    return files


def score(files: dict[str, Path], model_json: Path, work: Path, tag: str) -> np.ndarray:
    """Per-joint relative RMS error of the predicted validation torques against the true ones."""
    pred_path = work / f"{tag}_pred.csv"
    run(["predict", str(files["urdf"]), str(model_json), str(files["val"]), "-o", str(pred_path)])
    names = load_robot(files["urdf"]).joint_names
    clean = read_log_csv(files["val_clean"], joint_names=names)
    pred = np.loadtxt(pred_path, delimiter=",", skiprows=1, ndmin=2)
    rate = 1e9 / float(np.median(np.diff(clean.t_ns)))
    t0 = clean.t[0]
    idx = np.round((pred[:, 0] - t0) * rate).astype(int)
    true_tau, qd = clean.effort[idx], clean.velocity[idx]
    err = np.empty(len(names))
    for j in range(len(names)):
        m = np.abs(qd[:, j]) > MIN_SPEED
        e = pred[m, 1 + j] - true_tau[m, j]
        err[j] = np.sqrt(np.mean(e**2) / np.mean(true_tau[m, j] ** 2))
    return err


def identify(files: dict[str, Path], log: Path, out: Path, extra: list[str]) -> tuple[Path, str]:
    stderr = run(["identify", str(files["urdf"]), str(log), "-o", str(out), *extra])
    settings = next((line for line in stderr.splitlines() if line.startswith("identify:")), "")
    return out / "model.json", settings


def coverage(files: dict[str, Path], work: Path, robot: str, k: int, extra: list[str]) -> tuple[int, int]:
    """(covered, total) over K noise redraws of the training log, same truth and motion."""
    names = load_robot(files["urdf"]).joint_names
    noisy = read_log_csv(files["train"], joint_names=names)
    clean = read_log_csv(files["train_clean"], joint_names=names)
    std = np.std(noisy.effort - clean.effort, axis=0)
    truth_model = None
    covered = total = 0
    for i in range(k):
        rng = np.random.default_rng(1000 + i)
        log = noisy.replace(effort=clean.effort + rng.standard_normal(clean.effort.shape) * std)
        path = work / f"{robot}_mc.csv"
        write_log_csv(path, log)
        model_json, _ = identify(files, path, work / f"{robot}_mc", extra)
        mf = read_model(model_json)
        if truth_model is None:
            from dynid.pipeline.dynamics.regressor import model_with_parameters

            p = read_parameters(files["truth"])
            robot_model = load_robot(files["urdf"])
            truth_model = model_with_parameters(robot_model, tuple(p), np.array(list(p.values())))
        beta_true = (mf.base.combination @ parameter_vector(truth_model, mf.options))[list(mf.columns)]
        inside = np.abs(mf.values - beta_true) <= 1.96 * mf.std
        covered += int(inside.sum())
        total += inside.size
    return covered, total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--robots", default="ur5,panda")
    ap.add_argument("--mc", type=int, default=10, help="Monte-Carlo noise redraws (0: skip)")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/dynid_bench_accuracy"))
    ap.add_argument("--iv", action="store_true", help="Also the --estimator iv row (slow: see above)")
    args = ap.parse_args()
    work = args.workdir / f"{args.duration:g}s"
    work.mkdir(parents=True, exist_ok=True)
    pipelines = [("dynid defaults", [])]
    pipelines += [(f"--estimator {e}", ["--estimator", e]) for e in ESTIMATORS]
    if args.iv:
        # The reference is robot-specific: filled in per robot below.
        pipelines.insert(1, ("--estimator iv", ["--estimator", "iv", "--reference", "TRAJ"]))
    pipelines += [("textbook: " + " ".join(TEXTBOOK), TEXTBOOK)]
    for robot in args.robots.split(","):
        t0 = time.perf_counter()
        files = rehearsal(robot, work, args.duration)
        print(f"== {robot}: {args.duration:g} s runs (simulated/cached in {time.perf_counter() - t0:.0f} s)")
        if not args.iv:
            print("(--estimator iv not run: pass --iv)")
        for k, (label, extra) in enumerate(pipelines):
            extra = [str(files["traj_train"]) if a == "TRAJ" else a for a in extra]
            t1 = time.perf_counter()
            tag = f"{robot}_pipeline{k}"
            model_json, settings = identify(files, files["train"], work / tag, extra)
            err = score(files, model_json, work, tag)
            per_joint = np.round(100 * err, 3).tolist()
            took = time.perf_counter() - t1
            print(f"{label:48s} max {100 * err.max():6.3f} %  per joint {per_joint}  ({took:.0f} s)")
            print(f"    {settings}")
        if args.mc:
            c, tot = coverage(files, work, robot, args.mc, [])
            print(
                f"Monte-Carlo coverage of the 95 % intervals (defaults, {args.mc} noise draws): "
                f"{c}/{tot} = {100 * c / tot:.1f} %"
            )


if __name__ == "__main__":
    main()
