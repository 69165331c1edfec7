"""`dynid validate`: per-joint torque errors of a model on a log it was not fitted on."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    derivatives_option,
    echo_json,
    fail_gates,
    ingest_config_from_options,
    ingest_options,
    json_option,
    load_robot,
    robot_argument,
)


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Examples:
  dynid validate ur5.urdf out/model.json second_log.mcap
  dynid validate kuka_lwr4.urdf out/model.json measurements_1.csv --time t --position 'q{i}' \\
      --velocity 'dq{i}' --effort 'tau{i}' --derivatives model --json
""",
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@click.argument("log", type=click.Path(exists=True, path_type=Path), metavar="LOG")
@config_option
@ingest_options
@derivatives_option
@click.option(
    "--max-rel-error",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="PCT",
    help="Quality gate: exit 3 if any joint's relative RMS error exceeds PCT.",
)
@json_option
def validate(
    robot: Path,
    model: Path,
    log: Path,
    derivatives: str,
    max_rel_error: float | None,
    as_json: bool,
    **options: Any,
) -> None:
    """Print the per-joint torque error table of MODEL.json on LOG (the report's table).

    Errors are τ_measured − τ_predicted; the relative RMS is the error's RMS over the measured
    torque's RMS.
    """
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.estimation.summary import validation_gate_failures
    from dynid.pipeline.stages.predict import Derivatives, check_model_matches
    from dynid.pipeline.stages.predict import validate as run

    robot_model = load_robot(robot)
    mf = read_model(model)
    check_model_matches(robot_model, mf, robot, model)
    result = run(
        robot_model,
        mf,
        log,
        ingest_config_from_options(options),
        derivatives=Derivatives(derivatives),
        model_path=model,
    )
    if as_json:
        echo_json(result.to_dict(log))
    else:
        click.echo(result.text(), nl=False)
    fail_gates(validation_gate_failures(result.errors, max_rel_error))
