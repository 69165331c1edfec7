"""`dynid batch`: serial and on a local Dask cluster of 2 workers, equal to one stack of all the logs."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.estimation.model_file import read_model
from helpers.identify import fleet_logs

HAS_DASK = importlib.util.find_spec("distributed") is not None


@pytest.fixture(scope="module")
def robot(robots_dir):
    return robots_dir / "articulated_3r.toml"


@pytest.fixture(scope="module")
def logs(tmp_path_factory, robot):
    """Three raw logs (positions and noisy torques) of the same arm, different motions."""
    return fleet_logs(robot, tmp_path_factory.mktemp("fleet"), (0, 1, 2))


@pytest.fixture(scope="module")
def serial(tmp_path_factory, robot, logs):
    out = tmp_path_factory.mktemp("serial")
    res = CliRunner().invoke(cli, ["-q", "batch", str(robot), *map(str, logs), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def _close(a, b, rtol):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.abs(b).max())


def test_serial_batch_equals_identify_of_all_logs(tmp_path, robot, logs, serial):
    out, summary = serial
    assert summary["outputs"]["model"] == str(out / "model.json")
    assert sorted(p.name for p in out.iterdir()) == [
        "000_run0.npz",
        "001_run1.npz",
        "002_run2.npz",
        "merged.npz",
        "model.json",
    ]
    res = CliRunner().invoke(cli, ["-q", "identify", str(robot), *map(str, logs), "-o", str(tmp_path / "id")])
    assert res.exit_code == 0, res.output
    merged, whole = read_model(out / "model.json"), read_model(tmp_path / "id" / "model.json")
    assert merged.names == whole.names
    _close(merged.values, whole.values, 1e-9)
    assert merged.metrics.n_samples == whole.metrics.n_samples


def test_solve_of_the_per_log_stacks_equals_the_batch(tmp_path, serial):
    out, _ = serial
    stacks = sorted(str(p) for p in out.glob("0*.npz"))
    res = CliRunner().invoke(cli, ["-q", "solve", *stacks, "-o", str(tmp_path / "m.json")])
    assert res.exit_code == 0, res.output
    _close(read_model(tmp_path / "m.json").values, read_model(out / "model.json").values, 1e-10)


@pytest.mark.skipif(not HAS_DASK, reason="Dask distributed is not installed (extra dynid[dask])")
def test_local_dask_cluster_of_two_workers_equals_serial(tmp_path, robot, logs, serial):
    out, _ = serial
    args = ["-q", "batch", str(robot), *map(str, logs), "-o", str(tmp_path), "--scheduler", "local"]
    res = CliRunner().invoke(cli, [*args, "--workers", "2"])
    assert res.exit_code == 0, res.output
    _close(read_model(tmp_path / "model.json").values, read_model(out / "model.json").values, 1e-10)
    for name in ("000_run0.npz", "002_run2.npz"):
        with np.load(tmp_path / name) as a, np.load(out / name) as b:
            np.testing.assert_array_equal(a["r_factors"], b["r_factors"])


@pytest.mark.skipif(not HAS_DASK, reason="Dask distributed is not installed (extra dynid[dask])")
def test_unreachable_scheduler_is_one_line_exit_1(tmp_path, robot, logs):
    res = CliRunner().invoke(
        cli,
        ["batch", str(robot), str(logs[0]), "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"],
    )
    assert res.exit_code == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in res.stderr
    assert "Traceback" not in res.output
    assert not (tmp_path / "o" / "model.json").exists()
