"""`dynid export`: a consistent model as URDF, MJCF, params.yaml / params.json or ROS 2 parameters."""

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
  dynid export ur5.urdf out/model.json -o ur5_identified.xml
  dynid export ur5.urdf out/model.json -o params.yaml
  dynid export ur5.urdf out/model.json -o controller.yaml --ros2-node my_controller
  dynid export ur5.urdf out/model.json -o ur5_with_tool.urdf --payload payload.json

\b
URDF: ROBOT's URDF with each moving link's <inertial> replaced by the identified body (origin =
COM, rpy 0, mass, inertia about the COM; links fixed to it lose their inertial, already merged
in), <dynamics damping friction> = viscous and Coulomb friction, the rotor inertia in the joint's
<transmission> actuator as <rotor_inertia> (what dynid reads back) and as Drake's
<drake:rotor_inertia>/<drake:gear_ratio>, the offset as a comment; the source's comments are
kept, and one more says what was identified, by which dynid, from which logs.
MJCF (.xml, .mjcf; needs dynid[mujoco]): written by MuJoCo's MjSpec, each body's identified
inertial, joint armature, damping and frictionloss, a motor per joint with the effort limit,
a site per fixed frame (tool0, flange, TCP).
params.yaml/.json: per joint Ia, Fv, Fc, Fo (and drive gains), per link mass, COM and inertia
about the COM as flat names, dynid's standard parameters, and the fixed frames.
--ros2-node NAME: the .yaml is a ROS 2 parameter file, NAME: {ros__parameters: {...}}.
"""
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@output_option("Output .urdf, .xml/.mjcf (MJCF), .yaml/.yml or .json (by the extension; written atomically).")
@click.option(
    "--payload",
    "payload_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    metavar="PAYLOAD.json",
    help="Fold a payload identified by `dynid payload` into the last link.",
)
@click.option(
    "--ros2-node",
    metavar="NAME",
    default=None,
    help="Write the .yaml as a ROS 2 parameter file for node NAME (ros2 param load, launch parameters).",
)
@config_option
@json_option
def export(
    robot: Path, model: Path, output: Path, payload_path: Path | None, ros2_node: str | None, as_json: bool
) -> None:
    """Export MODEL.json's physically consistent parameters for simulators and controllers.

    Refuses a model without physically consistent parameters (run `dynid physical` first).
    """
    from dynid.pipeline.stages.export import export_stage

    result = export_stage(
        load_robot(robot), robot, model, output, payload_path=payload_path, ros2_node=ros2_node
    )
    info(f"wrote {output} ({result.format})")
    if as_json:
        echo_json(
            {
                "output": str(output),
                "format": result.format,
                "payload": str(payload_path) if payload_path else None,
            }
        )
