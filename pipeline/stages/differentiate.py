"""The `differentiate` stage, file to file: a canonical log → a states CSV (+ sidecar)."""

from __future__ import annotations

from pathlib import Path

from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import canonical_joint_names
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.records import States, differentiate_states, write_states_csv


def differentiate_file(
    log_path: str | Path,
    output: str | Path,
    config: DifferentiationConfig,
    *,
    model: RobotModel | None = None,
) -> States:
    """Read a canonical log, differentiate it, write the states (atomically); return them.

    Parameters
    ----------
    log_path : canonical CSV (``dynid ingest`` output, or any ``t, q_<joint>...`` file)
    output : the states CSV to write (its sidecar ``OUTPUT.json`` says how they were made)
    config : DifferentiationConfig
    model : the robot: its joint names and order, continuous joints to unwrap, position limits;
        None: the joints of the file's ``q_<joint>`` columns, nothing unwrapped

    Returns
    -------
    States
        With `differentiation` (the settings actually used: rate, cutoff, trim, ...). The file's
        `t` is the log's own time axis.
    """
    if model is not None:
        names = model.joint_names
        raw = read_log(
            log_path,
            names,
            IngestConfig(),
            revolute=tuple(bool(x) for x in model.revolute_mask),
            limits=position_limits(model),
        )
    else:
        raw = read_log(log_path, canonical_joint_names(log_path), IngestConfig())
    states = differentiate_states(raw, config, continuous=model, path=log_path)
    write_states_csv(output, states)
    return states
