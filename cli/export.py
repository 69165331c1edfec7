"""`dynid export`: a physically consistent model as a URDF or as params.yaml / params.json."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    info,
    json_option,
    load_robot,
    output_option,
    robot_argument,
)


@click.command(
    epilog="""\b
Examples:
  dynid export ur5.urdf out/model.json -o ur5_identified.urdf
  dynid export ur5.urdf out/model.json -o params.yaml
  dynid export ur5.urdf out/model.json -o ur5_with_tool.urdf --payload payload.json

\b
URDF: ROBOT's URDF with each moving link's <inertial> replaced by the identified body (origin =
COM, rpy 0, mass, inertia about the COM; links fixed to it lose their inertial, already merged
in), <dynamics damping friction> = viscous and Coulomb friction, the rotor inertia in the joint's
<transmission> actuator as <rotor_inertia> (what dynid reads back), the offset as a comment.
params.yaml/.json: per joint Ia, Fv, Fc, Fo (and drive gains), per link mass, COM and inertia
about the COM as flat names, and dynid's standard parameters.
"""
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@output_option("Output .urdf, .yaml/.yml or .json (by the extension; written atomically).")
@click.option(
    "--payload",
    "payload_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    metavar="PAYLOAD.json",
    help="Fold a payload identified by `dynid payload` into the last link.",
)
@config_option
@json_option
def export(robot: Path, model: Path, output: Path, payload_path: Path | None, as_json: bool) -> None:
    """Export MODEL.json's physically consistent parameters for simulators and controllers.

    Refuses a model without physically consistent parameters (run `dynid physical` first).
    """
    from dynid.pipeline.stages.export import export_stage

    result = export_stage(load_robot(robot), robot, model, output, payload_path=payload_path)
    info(f"wrote {output} ({result.format})")
    if as_json:
        echo_json(
            {
                "output": str(output),
                "format": result.format,
                "payload": str(payload_path) if payload_path else None,
            }
        )
