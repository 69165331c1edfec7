"""Every canonical file keeps the time axis of the log it came from.

A log, the states `differentiate` and `identify` make of it, and the torques `predict` gives for
it are read here as plain CSV (no dynid reader, no sidecar): a sample present in two files has
the same `t` in both, although the filter trims the first samples of the states.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.identify import sines, with_friction

RATE = 200.0


def _run(*args: object) -> None:
    result = CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr


def _t_column(path: Path) -> list[str]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "t"
    return [row[0] for row in rows[1:]]


@pytest.fixture(scope="module")
def chain(tmp_path_factory, robots_dir):
    """log.csv (uniform 200 Hz, first sample at an epoch-like clock) and what the stages make of it."""
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    folder = tmp_path_factory.mktemp("time_axis")
    t, q, qd, qdd = sines(model, 10.0, RATE, seed=2)
    tau = inverse_dynamics(model, q, qd, qdd)
    # 5 ms exactly in ns: the differentiation grid falls on the log's own samples.
    t_ns = 1_700_000_000_000_000_000 + np.arange(t.shape[0], dtype=np.int64) * 5_000_000
    log = folder / "log.csv"
    write_log_csv(log, Log(t_ns, model.joint_names, q, effort=tau, source="test"))
    states = folder / "states.csv"
    _run("differentiate", robot, log, "-o", states)
    # A cutoff given to identify: predict replays it (a cross-validated fit lets predict choose the
    # cutoff on the predicted log's own torque, `stages.prediction_cutoff`).
    _run("identify", robot, log, "-o", folder / "id", "--cutoff", "10")
    _run("predict", robot, folder / "id" / "model.json", log, "-o", folder / "pred.csv")
    _run("predict", robot, folder / "id" / "model.json", states, "-o", folder / "pred_states.csv")
    return folder


@pytest.mark.parametrize("name", ["states.csv", "id/states.csv", "pred.csv", "pred_states.csv"])
def test_files_of_one_log_share_its_time_axis(chain, name):
    log_t = _t_column(chain / "log.csv")
    other_t = _t_column(chain / name)
    # Each file's filter: the differentiate command's, or identify's (which predict replays).
    made_by = {"states.csv": "states.csv", "pred_states.csv": "states.csv"}.get(name, "id/states.csv")
    trim = json.loads((chain / f"{made_by}.json").read_text())["differentiate"]["trimmed_samples"]
    # The filter trims samples at both ends; every remaining row is the log's row `trim[0] + i`,
    # with the log's own t (the same text: both are %.17g of the same float).
    assert trim[0] > 0
    assert len(other_t) == len(log_t) - trim[0] - trim[1]
    assert other_t == log_t[trim[0] : trim[0] + len(other_t)]
    assert float(other_t[0]) == pytest.approx(trim[0] / RATE, abs=1e-12)


def test_states_sidecar_origin_is_the_logs(chain):
    log_side = json.loads((chain / "log.csv.json").read_text())
    for name in ("states.csv.json", "id/states.csv.json"):
        side = json.loads((chain / name).read_text())
        assert side["t0_ns"] == log_side["t0_ns"]
