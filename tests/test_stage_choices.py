"""Choices the pipeline makes from what it already read: q̇ source, no extra read of the log."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.stages import identify as stage
from dynid.pipeline.stages import states
from helpers.identify import sines, with_friction


def _log(model, *, velocity: bool) -> Log:
    t, q, qd, qdd = sines(model, 6.0, 200.0, seed=4)
    tau = inverse_dynamics(model, q, qd, qdd)
    return Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd if velocity else None, effort=tau)


def test_choose_velocity_source(robots_dir):
    model = load_robot(robots_dir / "planar_2r.toml")
    given = DifferentiationConfig(velocity="differentiate", cutoff_hz=8.0)
    with_v, without_v = _log(model, velocity=True), _log(model, velocity=False)
    assert states.choose_velocity_source(given, with_v, auto=True).velocity == "logged"
    assert states.choose_velocity_source(given, without_v, auto=True).velocity == "differentiate"
    assert states.choose_velocity_source(given, with_v, auto=False) is given
    # Only the velocity source changes.
    assert states.choose_velocity_source(given, with_v, auto=True).cutoff_hz == 8.0


def test_identify_reads_each_log_once_and_picks_logged_velocities(tmp_path, robots_dir, monkeypatch):
    robot = robots_dir / "planar_2r.toml"
    model = with_friction(load_robot(robot))
    path = tmp_path / "log.csv"
    write_log_csv(path, _log(model, velocity=True))
    opened = []
    real = states.iter_log_chunks

    def counting(*args, **kw):
        opened.append(args[0])
        return real(*args, **kw)

    monkeypatch.setattr(states, "iter_log_chunks", counting)
    result = stage.identify(
        model,
        robot,
        [path],
        tmp_path / "out",
        ingest=IngestConfig(),
        differentiation=DifferentiationConfig(),
        config=stage.IdentifyConfig(
            options=RegressorOptions(friction=("viscous", "coulomb", "offset")), velocity_auto=True
        ),
    )
    assert opened == [path]
    assert result.differentiation.velocity == "logged"
    assert result.model_file.differentiation is not None
    assert result.model_file.differentiation.velocity == "logged"
