"""Rehearsals with known truth (`dynid simulate --perturb`) for issue-12 figures, through the CLI.

1. Consistency cost: trajectory → simulate (true robot = ROBOT perturbed ±10 %, 1 % torque
   noise) → identify → physical --validate on a second simulated run of the same true robot:
   per-joint relative RMS torque error of the base and the consistent model, and each link's
   source (data / data+prior / prior).
2. Payload: the same true arm with a box payload (0.5–3 kg, COM 2–10 cm off the flange) on a
   third trajectory; `dynid payload` (full and --mass-com-only): mass error %, COM error mm, σ.
3. Drive gains: simulate --current-gain on the fit trajectory without and with a 3 kg payload;
   identify --effort-kind current --drive-gains identify: gain errors %.

Usage: python benchmarks/bench_physical.py [--robot sample_data/robots/ur5.urdf] [--duration 10]
       [--workdir DIR]
Runs every stage as a `dynid` subprocess, prints one block of figures per part.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import INERTIAL_NAMES, inertial_vector

DYNID = str(Path(sys.executable).with_name("dynid"))


def run(*args: object) -> str:
    cmd = [DYNID, *map(str, args)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{done.stderr}")
    return done.stdout


def payload_truth(truth: Path, out: Path, last: str, mass: float, com: np.ndarray, box: tuple) -> np.ndarray:
    """A truth file with a solid-box payload added to the last body; returns the payload's 10 parameters."""
    doc = json.loads(truth.read_text(encoding="utf-8"))
    a, b, c = box
    pi = inertial_vector(mass, com, mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b]))
    params = doc["parameters"]
    for k, name in enumerate(INERTIAL_NAMES):
        params[f"{last}.{name}"] += float(pi[k])
    out.write_text(json.dumps({"parameters": params}), encoding="utf-8")
    return pi


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robot", type=Path, default=Path(__file__).parents[1] / "sample_data/robots/ur5.urdf"
    )
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--workdir", type=Path, default=None)
    args = parser.parse_args()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="dynid-physical-"))
    work.mkdir(parents=True, exist_ok=True)
    robot = args.robot
    print(f"robot {robot.name}, {args.duration:g} s trajectories, work folder {work}")
    traj = {}
    for name, seed in (("fit", 1), ("val", 2), ("pay", 3)):
        traj[name] = work / f"{name}_traj.csv"
        run(
            "trajectory",
            robot,
            "-o",
            traj[name],
            "--duration",
            args.duration,
            "--seed",
            seed,
            "--max-evals",
            100,
        )
    run("simulate", robot, traj["fit"], "-o", work / "fit.csv", "--perturb", 10, "--seed", 1)
    truth = work / "fit.truth.json"
    run("simulate", robot, traj["val"], "-o", work / "val.csv", "--truth", truth, "--seed", 2)
    run("identify", robot, work / "fit.csv", "-o", work / "id", "--coulomb", "tanh:0.01")
    model = work / "id" / "model.json"
    doc = json.loads(run("physical", robot, model, "-o", model, "--validate", work / "val.csv", "--json"))

    print("\n1. consistency cost (validation log, relative RMS torque error)")
    print(f"   misfit {doc['misfit']['rms_sigma']:.3g} σ RMS, worst {doc['misfit']['max_abs_z']:.3g} σ")
    for row in doc["cost"][0]["per_joint"]:
        print(
            f"   {row['joint']:<22} base {100 * row['base_rel_rms']:.3f} %  consistent "
            f"{100 * row['consistent_rel_rms']:.3f} %  ({row['increase_pct']:+.2f} %)"
        )
    print("   links: " + ", ".join(f"{link['joint']} {link['source']}" for link in doc["links"]))
    run("export", robot, model, "-o", work / "identified.urdf")

    print("\n2. payload (1 % torque noise)")
    last = load_robot(robot).joint_names[-1]
    cases = [
        (0.5, (0.02, 0.0, 0.01), (0.06, 0.05, 0.04)),
        (1.5, (0.03, -0.02, 0.06), (0.10, 0.08, 0.06)),
        (3.0, (-0.04, 0.05, 0.06), (0.12, 0.10, 0.08)),
    ]
    for k, (mass, com, box) in enumerate(cases):
        com = np.array(com)
        loaded_truth = work / f"payload{k}.truth.json"
        payload_truth(truth, loaded_truth, last, mass, com, box)
        log = work / f"payload{k}.csv"
        run("simulate", robot, traj["pay"], "-o", log, "--truth", loaded_truth, "--seed", 10 + k)
        for mode in ((), ("--mass-com-only",)):
            est = json.loads(
                run("payload", robot, model, log, "-o", work / f"payload{k}.json", *mode, "--json")
            )
            m, sm = est["mass"]["value"], est["mass"]["std"]
            c, sc = np.array(est["com"]["value"]), np.array(est["com"]["std"])
            print(
                f"   {mass:g} kg, |c| {100 * np.linalg.norm(com):.1f} cm, {est['mode']:<8}: mass error "
                f"{100 * (m - mass) / mass:+.3f} % (σ {100 * sm / mass:.3f} %), COM error "
                f"{1000 * np.linalg.norm(c - com):.3f} mm (per axis in σ: "
                f"{', '.join(f'{v:.2g}' for v in np.abs(c - com) / sc)})"
            )

    print("\n3. drive gains (simulate --current-gain, 3 kg payload at (5, 5, 10) cm)")
    n = load_robot(robot).n_dof
    gains = np.array([12.0, 15.0, 9.0, 3.5, 3.0, 2.5, 2.0, 1.5][:n])
    text = ",".join(f"{g:g}" for g in gains)
    run(
        "simulate",
        robot,
        traj["fit"],
        "-o",
        work / "cur.csv",
        "--truth",
        truth,
        "--seed",
        21,
        "--current-gain",
        text,
    )
    loaded_truth = work / "gain_payload.truth.json"
    payload_truth(truth, loaded_truth, last, 3.0, np.array([0.05, 0.05, 0.10]), (0.001, 0.001, 0.001))
    run(
        "simulate",
        robot,
        traj["fit"],
        "-o",
        work / "cur_loaded.csv",
        "--truth",
        loaded_truth,
        "--seed",
        22,
        "--current-gain",
        text,
    )
    summary = json.loads(
        run(
            "identify",
            robot,
            work / "cur.csv",
            "-o",
            work / "gains",
            "--coulomb",
            "tanh:0.01",
            "--effort-kind",
            "current",
            "--drive-gains",
            "identify",
            "--payload-log",
            work / "cur_loaded.csv",
            "--payload-mass",
            3.0,
            "--payload-com",
            "0.05,0.05,0.10",
            "--json",
        )
    )
    for row, true in zip(summary["drive_gains"]["per_joint"], gains, strict=True):
        print(
            f"   {row['joint']:<22} {row['gain']:.5g} ± {row['std']:.2g} (true {true:g}): error "
            f"{100 * (row['gain'] - true) / true:+.3f} %, {abs(row['gain'] - true) / row['std']:.2g} σ"
        )


if __name__ == "__main__":
    main()
