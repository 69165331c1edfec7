"""Same inputs and seed → byte-identical outputs (CSV, JSON, MCAP, reports), across processes.

Each command runs twice: once in this process and once in a fresh interpreter with a different
PYTHONHASHSEED and working directory (so set/dict ordering, the clock or the current folder
leaking into a file would show). A different --seed must change the outputs, so the comparison
is not vacuous. Floating-point cells of every CSV are written by a pure function of the value
(shortest round-trip repr or %.17g), so the bytes depend on nothing else.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from helpers.oracles import DYNID, dynid_script

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
TRAJ_ARGS = ["--duration", "4", "--rate", "250", "--max-evals", "60", "--random", "3", "--starts", "1"]
SIM_ARGS = [
    "--control-rate",
    "250",
    "--torque-noise",
    "2%",
    "--jitter",
    "2e-5",
    "--drop",
    "0.01",
    "--perturb",
    "5",
]


def same_json(a: str, b: str, folders: tuple[Path, Path]) -> bool:
    """The two --json summaries are equal once each run's own output folder is masked."""
    return a.replace(str(folders[0]), "OUT") == b.replace(str(folders[1]), "OUT")


def in_process(args: list) -> str:
    result = CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    return result.stdout


def in_subprocess(args: list, cwd: Path, hash_seed: str) -> str:
    dynid_script()
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    proc = subprocess.run(
        [DYNID, "-q", *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_same_files(a: Path, b: Path) -> None:
    fa, fb = files(a), files(b)
    assert sorted(fa) == sorted(fb)
    differing = [name for name in fa if fa[name] != fb[name]]
    assert not differing, f"outputs differ between two runs with the same seed: {differing}"


def assert_stable_float_cells(path: Path) -> None:
    """Every numeric cell is repr(x), '%.17g' % x or (dynid's vectorized canonical CSV writer)
    '%+.16e' % x of its own value x (no locale, no precision drift)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) > 1
    for row in rows[1:]:
        for cell in row:
            x = float(cell)
            assert cell in (repr(x), f"{x:.17g}", f"{x:+.16e}"), (
                f"{path.name}: {cell!r} is not a canonical float"
            )


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short trajectory (seed 5), the input of the simulate tests."""
    out = tmp_path_factory.mktemp("traj")
    in_process(["trajectory", ROBOT, "-o", out / "traj.csv", "--seed", "5", *TRAJ_ARGS])
    return out / "traj.csv"


def test_trajectory_is_deterministic(tmp_path: Path, trajectory: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d in (a, b, c):
        d.mkdir()
    json_a = in_process(["trajectory", ROBOT, "-o", a / "traj.csv", "--seed", "5", "--json", *TRAJ_ARGS])
    json_b = in_subprocess(
        ["trajectory", ROBOT, "-o", b / "traj.csv", "--seed", "5", "--json", *TRAJ_ARGS], b, "1"
    )
    assert_same_files(a, b)
    assert same_json(json_a, json_b, (a, b))
    assert (a / "traj.csv").read_bytes() == trajectory.read_bytes()
    assert_stable_float_cells(a / "traj.csv")
    json.loads(json_a)
    in_process(["trajectory", ROBOT, "-o", c / "traj.csv", "--seed", "6", *TRAJ_ARGS])
    assert (c / "traj.csv").read_bytes() != (a / "traj.csv").read_bytes(), "--seed has no effect"


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_simulate_is_deterministic(suffix: str, tmp_path: Path, trajectory: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d in (a, b, c):
        d.mkdir()
    name = "log" + suffix
    in_process(["simulate", ROBOT, trajectory, "-o", a / name, "--seed", "3", *SIM_ARGS])
    in_subprocess(["simulate", ROBOT, trajectory, "-o", b / name, "--seed", "3", *SIM_ARGS], b, "2")
    assert_same_files(a, b)
    if suffix == ".csv":
        assert_stable_float_cells(a / name)
        in_process(["simulate", ROBOT, trajectory, "-o", c / name, "--seed", "4", *SIM_ARGS])
        assert (c / name).read_bytes() != (a / name).read_bytes(), "--seed has no effect"


def test_identify_is_deterministic(tmp_path: Path, trajectory: Path) -> None:
    """identify on a simulated MCAP bag: model.json, states, both reports identical."""
    log = tmp_path / "log.mcap"
    in_process(["simulate", ROBOT, trajectory, "-o", log, "--seed", "3", *SIM_ARGS])
    a, b = tmp_path / "a", tmp_path / "b"
    b.mkdir()
    json_a = in_process(["identify", ROBOT, log, "-o", a, "--json"])
    json_b = in_subprocess(["identify", ROBOT, log, "-o", b, "--json"], b, "3")
    assert_same_files(a, b)
    assert same_json(json_a, json_b, (a, b))
    assert {"model.json", "states.csv", "report.md", "report.html"} <= set(files(a))
    assert_stable_float_cells(a / "states.csv")
