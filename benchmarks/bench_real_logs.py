"""Accuracy on the real logs of the workplace, with the defaults a new user gets and with fixed cutoffs.

Run: `.venv/bin/python benchmarks/bench_real_logs.py [--shared ../shared]`.

Rows (each the per-joint and overall relative RMS error `dynid validate` prints, on a log or a
part of a log the model was not fitted on):

- KUKA LWR4+ (FloBaRoID's measurements, link-side torque sensors, ≈ 200 Hz): identify on
  measurements 2 + 3, validate on measurement 1 — the README's commands — with the default cutoff
  (cross-validation), the spectrum rule (`--cutoff spectrum`) and fixed cutoffs of 2, 5 and 10 Hz;
  the cross-validation's choice and curve within 2 + 3 are printed too;
- Franka FER (a real ROS 2 bag, 30 Hz, `fer_joint{i}` names mapped onto the Panda URDF): identify
  on the first 12 s, validate on the rest.

`validate` filters the measured torque like the fit (parallel filtering), so a row's error is
against the torque as the model's own filter sees it; the fixed-cutoff rows show how much that
choice moves the figure.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

from click.testing import CliRunner
from dynid.cli.main import cli

HERE = Path(__file__).resolve().parent
ROBOTS = HERE.parent / "sample_data" / "robots"
KUKA_COLUMNS = ["--time", "t", "--position", "q{i}", "--velocity", "dq{i}", "--effort", "tau{i}"]
FER_MAP = ["--joint-map", "fer_joint{i}=panda_joint{i}"]


def _run(args: list[str]) -> str:
    result = CliRunner().invoke(cli, ["-q", *args], catch_exceptions=False)
    if result.exit_code != 0:
        raise SystemExit(f"dynid {' '.join(args)} failed: {result.stderr.strip()}")
    return result.stdout


def _validated(robot: Path, model: Path, log: Path, extra: list[str]) -> dict:
    return json.loads(_run(["validate", str(robot), str(model), str(log), "--json", *extra]))


def _row(label: str, doc: dict) -> str:
    joints = " ".join(f"{100 * r['rel_rms']:6.2f}" for r in doc["per_joint"])
    return f"  {label:<28} overall {100 * doc['relative_error']:6.3f} %   per joint {joints}"


def kuka(shared: Path, work: Path) -> None:
    folder = shared / "data" / "kuka_lwr4"
    robot = folder / "kuka_lwr4.urdf"
    fit = [str(folder / "measurements_2.csv"), str(folder / "measurements_3.csv")]
    print("KUKA LWR4+: identify on measurements 2+3, validate on measurement 1")
    for label, extra in (
        ("default (cross-validation)", []),
        ("--cutoff spectrum", ["--cutoff", "spectrum"]),
        ("--cutoff 2", ["--cutoff", "2"]),
        ("--cutoff 5", ["--cutoff", "5"]),
        ("--cutoff 10", ["--cutoff", "10"]),
    ):
        out = work / re.sub(r"\W+", "_", label)
        _run(["identify", str(robot), *fit, "-o", str(out), "--states", "none", *KUKA_COLUMNS, *extra])
        print(_row(label, _validated(robot, out / "model.json", folder / "measurements_1.csv", KUKA_COLUMNS)))
        doc = json.loads((out / "model.json").read_text())
        if "cutoff_selection" in doc:
            sel = doc["cutoff_selection"]
            print(f"    chosen {sel['chosen_hz']} Hz of {sel['candidates_hz']} ({sel['n_samples']} samples)")


def franka(shared: Path, work: Path) -> None:
    bag = shared / "data" / "franka_fer_bag" / "panda_exciting_trajectory.db3"
    robot = ROBOTS / "panda.urdf"
    print("Franka FER bag (30 Hz): identify on 0–12 s, validate on 12 s–end")
    for label, extra in (("default (cross-validation)", []), ("--cutoff spectrum", ["--cutoff", "spectrum"])):
        out = work / ("fer_" + re.sub(r"\W+", "_", label))
        _run(
            [
                "identify",
                str(robot),
                str(bag),
                "-o",
                str(out),
                "--states",
                "none",
                "--window",
                ":12",
                *FER_MAP,
                *extra,
            ]
        )
        print(_row(label, _validated(robot, out / "model.json", bag, ["--window", "12:", *FER_MAP])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=HERE.parent.parent / "shared")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        kuka(args.shared, Path(tmp))
        franka(args.shared, Path(tmp))


if __name__ == "__main__":
    main()
