"""`dynid physical`: physically consistent standard parameters for an identified model."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    echo_json,
    info,
    ingest_config_from_options,
    ingest_options,
    json_option,
    load_robot,
    max_misfit_option,
    output_option,
    robot_argument,
)

if TYPE_CHECKING:
    # Imported for the annotation only: the command imports the pipeline when it runs (fast --help).
    from dynid.pipeline.stages.physical import PhysicalResult


def physical_json(result: PhysicalResult, output: Path) -> dict[str, Any]:
    section = result.section.to_dict()
    section.pop("parameters", None)
    section["output"] = str(output)
    return section


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Examples:
  dynid physical ur5.urdf out/model.json -o out/model.json
  dynid physical ur5.urdf out/model.json -o out/model.json --validate validation_log.csv --json

\b
The robot file's inertial and drive values are the prior: they decide every combination the
data do not. Load the result with dynid.pipeline.stages.physical.identified_robot(model.json),
or export it with `dynid export`.
""",
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@output_option("Output model.json (may be MODEL.json itself; written atomically).")
@click.option(
    "--validate",
    "validation_log",
    type=click.Path(exists=True, path_type=Path),
    default=None,
    metavar="LOG",
    help="A log the model was not fitted on: report the per-joint torque error of the base and the "
    "consistent model on it (states made as in the fit).",
)
@max_misfit_option
@config_option
@ingest_options
@json_option
def physical(
    robot: Path,
    model: Path,
    output: Path,
    validation_log: Path | None,
    max_misfit: float,
    as_json: bool,
    **options: Any,
) -> None:
    """Find physically consistent standard parameters reproducing MODEL.json's base parameters.

    Per body m, m·c and the inertia with a positive-definite pseudo-inertia (m > 0, inertia about
    the COM satisfying the triangle inequalities), rotor inertia and friction ≥ 0; as close to
    the base parameters as their covariance allows (exactly when they are consistent), otherwise
    closest to ROBOT's own values. Writes OUTPUT: MODEL.json with a "consistent" section.
    """
    from dynid.pipeline.stages.physical import physical_lines, physical_stage

    robot_model = load_robot(robot)
    result = physical_stage(
        robot_model,
        robot,
        model,
        output,
        validation_log=validation_log,
        ingest=ingest_config_from_options(options) if validation_log is not None else None,
        max_misfit_sigma=max_misfit,
    )
    for line in physical_lines(result.section):
        info(line)
    info(f"wrote {output}")
    if as_json:
        echo_json(physical_json(result, output))
