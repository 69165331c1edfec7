"""`dynid regressor`: stack the regressor and torques of a state file into an .npz."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    info,
    json_option,
    load_robot,
    min_speed_option,
    output_option,
    regressor_options,
    regressor_options_from,
    robot_argument,
    row_selection_from,
    seed_option,
)


@click.command(
    epilog="""\b
Example:
  dynid regressor ur5.urdf states.csv -o reg.npz --friction viscous,coulomb
"""
)
@robot_argument
@click.argument("states", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="STATES.csv")
@output_option("Output .npz (the per-joint R factors of [Ȳᵢ ūᵢ], base parameters, a trace for plots).")
@config_option
@regressor_options
@min_speed_option
@seed_option
@json_option
def regressor(robot: Path, states: Path, output: Path, seed: int, as_json: bool, **options: Any) -> None:
    """Stack the regressor Ȳ and torques ū of STATES.csv into a regressor .npz.

    STATES.csv is a canonical state file (`dynid differentiate` output: t, q_*, qd_*,
    qdd_*, tau_*). The structural base parameters are found first (pivoted QR at random
    states within the joint limits, seeded by --seed); the stack is then reduced chunk by
    chunk to one triangular factor per joint, so memory does not grow with the log.
    """
    from dynid.pipeline.estimation.stack import write_stack
    from dynid.pipeline.stages.identify import stack_states_file

    reg = regressor_options_from(options)
    model = load_robot(robot)
    stack = stack_states_file(model, robot, states, reg, seed=seed, rows=row_selection_from(options))
    write_stack(output, stack)
    b = stack.base
    info(
        f"{output}: {stack.n_samples} samples × {stack.n_dof} joints, {b.n_columns} columns, "
        f"{b.rank} base parameters ({len(b.unidentifiable)} columns with no effect)"
    )
    if as_json:
        echo_json(
            {
                "output": str(output),
                "n_samples": stack.n_samples,
                "n_joints": stack.n_dof,
                "n_columns": b.n_columns,
                "rank": b.rank,
                "unidentifiable": list(b.unidentifiable),
            }
        )
