"""`dynid simulate --runs K`: one log and one truth file per run, independent seeds, reproducible."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.simulate import ENGINES, cosine_trajectory

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
UR5 = ROBOTS / "ur5.urdf"


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("traj") / "traj.csv"
    write_log_csv(path, cosine_trajectory(load_robot(UR5), 0.5, seed=3))
    return path


@pytest.mark.parametrize("engine", ENGINES)
def test_runs_write_one_log_and_truth_each(traj: Path, tmp_path: Path, engine: str) -> None:
    out = tmp_path / "LOG.mcap"
    args = ["simulate", str(UR5), str(traj), "-o", str(out), "--runs", "3", "--perturb", "10"]
    res = CliRunner().invoke(cli, ["-q", *args, "--engine", engine, "--seed", "5", "--json"])
    assert res.exit_code == 0, res.output
    assert not out.exists()
    payload = json.loads(res.stdout)
    assert [p["run"] for p in payload["runs"]] == [0, 1, 2]
    masses, efforts = [], []
    for k in range(3):
        log = tmp_path / f"LOG_{k:03d}.mcap"
        truth = json.loads((tmp_path / f"LOG_{k:03d}.truth.json").read_text())
        assert truth["simulation"]["run"] == k
        masses.append(truth["parameters"]["shoulder_pan_joint.m"])
        efforts.append(read_log(log, load_robot(UR5).joint_names).effort)
    # Each run has its own perturbed truth and its own motion.
    assert len(set(masses)) == 3
    assert not np.allclose(efforts[0], efforts[1])
    # Reproducible: the same seed gives byte-identical logs.
    again = tmp_path / "again"
    again.mkdir()
    res = CliRunner().invoke(
        cli, ["-q", *args[:4], str(again / "LOG.mcap"), *args[5:], "--engine", engine, "--seed", "5"]
    )
    assert res.exit_code == 0, res.output
    for k in range(3):
        assert (again / f"LOG_{k:03d}.mcap").read_bytes() == (tmp_path / f"LOG_{k:03d}.mcap").read_bytes()


def test_compiled_engine_without_numba_is_a_clear_error(traj: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("DYNID_NO_JIT", "1")
    out = tmp_path / "log.csv"
    res = CliRunner().invoke(cli, ["simulate", str(UR5), str(traj), "-o", str(out), "--engine", "compiled"])
    assert res.exit_code == 1
    assert "the compiled engine needs numba" in res.stderr
    assert not out.exists()


def test_compiled_engine_refuses_a_closed_chain(tmp_path: Path) -> None:
    """The kernel integrates trees only; auto falls back to numpy, compiled says why it cannot."""
    robot = ROBOTS / "parallelogram.toml"
    traj = tmp_path / "traj.csv"
    write_log_csv(traj, cosine_trajectory(load_robot(robot), 0.2, seed=1))
    out = tmp_path / "log.csv"
    res = CliRunner().invoke(cli, ["simulate", str(robot), str(traj), "-o", str(out), "--engine", "compiled"])
    assert res.exit_code == 1
    assert "the compiled engine does not simulate closed chains" in res.stderr
    assert not out.exists()
    res = CliRunner().invoke(cli, ["-q", "simulate", str(robot), str(traj), "-o", str(out)])
    assert res.exit_code == 0, res.stderr
    assert out.exists()
