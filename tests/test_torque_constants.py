"""Current efforts: converted to joint torques with --torque-constants, refused raw by identification."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import SignalError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import read_log, read_log_csv
from dynid.pipeline.logs.log import EffortKind, Log, write_log_csv

JOINTS = ("joint1", "joint2")


def _current_log(tmp_path):
    t_ns = np.arange(400, dtype=np.int64) * 5_000_000
    t = t_ns * 1e-9
    q = np.column_stack([np.sin(t), 0.5 * np.cos(2 * t)])
    current = np.column_stack([1.0 + 0.1 * t, -2.0 + 0.2 * t])
    log = Log(t_ns=t_ns, joint_names=JOINTS, position=q, effort=current, effort_kind=EffortKind.CURRENT)
    path = tmp_path / "current.csv"
    write_log_csv(path, log)
    return path, current


def test_per_joint_constants_scale_each_joint_and_mark_torque(tmp_path):
    path, current = _current_log(tmp_path)
    log = read_log(path, JOINTS, IngestConfig(torque_constants="2.5,0.5"))
    assert log.effort_kind is EffortKind.TORQUE
    np.testing.assert_allclose(log.effort, current * np.array([2.5, 0.5]), rtol=1e-15)


def test_one_constant_serves_all_joints(tmp_path):
    path, current = _current_log(tmp_path)
    log = read_log(path, JOINTS, IngestConfig(torque_constants=(3.0,)))
    np.testing.assert_allclose(log.effort, 3.0 * current, rtol=1e-15)


@pytest.mark.parametrize("bad", ["0,1", "-1", "a,b", ""])
def test_bad_constants_are_refused(bad):
    with pytest.raises(ValueError, match="torque_constants"):
        IngestConfig(torque_constants=bad)


def test_wrong_count_names_the_file(tmp_path):
    path, _ = _current_log(tmp_path)
    with pytest.raises(Exception, match="3 torque constants for 2 joints"):
        read_log(path, JOINTS, IngestConfig(torque_constants="1,2,3"))


def test_ingest_cli_converts_currents(tmp_path):
    path, current = _current_log(tmp_path)
    robot = "sample_data/robots/planar_2r.toml"
    out = tmp_path / "log.csv"
    result = CliRunner().invoke(
        cli, ["ingest", robot, str(path), "--torque-constants", "2,4", "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    log = read_log_csv(out)
    assert log.effort_kind is EffortKind.TORQUE
    np.testing.assert_allclose(log.effort, current * np.array([2.0, 4.0]), rtol=1e-15)


def test_stack_refuses_raw_currents():
    from dynid.pipeline.dynamics.regressor import RegressorOptions
    from dynid.pipeline.estimation.base_params import find_base_parameters
    from dynid.pipeline.estimation.stack import StackBuilder
    from dynid.pipeline.model.load import load_robot

    model = load_robot("sample_data/robots/planar_2r.toml")
    options = RegressorOptions()
    base = find_base_parameters(model, options, rng=np.random.default_rng(0))
    n = 50
    states = Log(
        t_ns=np.arange(n, dtype=np.int64) * 1_000_000,
        joint_names=model.joint_names,
        position=np.zeros((n, 2)),
        velocity=np.ones((n, 2)),
        acceleration=np.zeros((n, 2)),
        effort=np.ones((n, 2)),
        effort_kind=EffortKind.CURRENT,
    )
    builder = StackBuilder(model, options, base)
    with pytest.raises(SignalError, match="motor currents"):
        builder.add(states)
