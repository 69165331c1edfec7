"""`dynid torques`: feedforward joint torques of a desired trajectory."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    fail_gates,
    info,
    json_option,
    model_option,
    output_option,
    robot_argument,
    warn,
)


@click.command(
    epilog="""\b
Example:
  dynid torques ur5.urdf traj.csv --model out/model.json -o tau.csv --check-torques
"""
)
@robot_argument
@click.argument(
    "trajectory", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="TRAJ.csv"
)
@model_option
@output_option("Output CSV: the trajectory's t, q_, qd_, qdd_ and tau_<joint> (N·m or N) per joint.")
@click.option(
    "--check-torques",
    "check_torques",
    is_flag=True,
    help="Exit with status 3 when a torque exceeds its joint's effort limit (else only a warning).",
)
@config_option
@json_option
def torques(
    robot: Path, trajectory: Path, model_path: Path | None, output: Path, check_torques: bool, as_json: bool
) -> None:
    """Torques u_d = (B + B_m) q̈_d + c + g + friction that execute TRAJ.csv (its q̇_d, q̈_d).

    The output keeps the trajectory's time axis; each torque is checked against the
    robot's effort limits.
    """
    from dynid.pipeline.stages.use import feedforward_torques

    result = feedforward_torques(robot, trajectory, output, model_path)
    worst = int(result.peak.argmax()) if len(result.joints) else 0
    info(
        f"{output}: {result.n_samples} samples ({result.parameters} parameters); largest torque "
        f"{result.peak[worst]:.4g} ({result.joints[worst]} at t = {result.peak_t_s[worst]:.4g} s)"
    )
    if as_json:
        echo_json(result.to_dict())
    messages = result.limit_messages()
    if check_torques:
        fail_gates(messages)
    for message in messages:
        warn(message)
