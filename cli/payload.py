"""`dynid payload`: identify a payload's mass, COM and inertia with the arm's model fixed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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
    output_option,
    robot_argument,
)


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Examples:
  dynid payload ur5.urdf out/model.json loaded_log.csv -o payload.json
  dynid payload ur5.urdf out/model.json loaded_log.csv -o payload.json --mass-com-only --json
  dynid payload ur5.urdf out/model.json loaded_log.csv -o payload.json --frame tool0
  dynid export ur5.urdf out/model.json -o ur5_with_tool.urdf --payload payload.json

\b
The flange frame is the frame of the last moving joint's child link in ROBOT. With --frame, the
payload is also reported in a frame fixed to it (tool0, TCP, a sensor frame of the robot file):
COM there, inertia in its axes, standard parameters about its origin ("in_frame" in the file).
LOG is processed like the arm's fit (the differentiation settings in MODEL.json).
""",
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@click.argument("log", type=click.Path(exists=True, path_type=Path), metavar="LOG")
@output_option("Output payload.json (written atomically).")
@click.option(
    "--mass-com-only",
    is_flag=True,
    help="Identify mass and center of mass only (a point mass): fewer directions to excite.",
)
@click.option(
    "--frame",
    metavar="FRAME",
    default=None,
    help="Also report the payload in this frame fixed to the flange (e.g. tool0).",
)
@config_option
@ingest_options
@json_option
def payload(
    robot: Path,
    model: Path,
    log: Path,
    output: Path,
    mass_com_only: bool,
    frame: str | None,
    as_json: bool,
    **options: Any,
) -> None:
    """Identify the payload of LOG in the flange frame: mass, COM, inertia about the COM, with σ.

    The arm's identified model (MODEL.json) predicts the torques without the payload; the rest
    is the payload's, linear in its 10 inertial parameters (mass, first moments, inertia). A
    rank check names the payload parameters LOG does not excite.
    """
    from dynid.pipeline.stages.payload import payload_stage

    robot_model = load_robot(robot)
    est, doc = payload_stage(
        robot_model,
        robot,
        model,
        log,
        output,
        ingest=ingest_config_from_options(options),
        mass_com_only=mass_com_only,
        frame=frame,
    )
    com = ", ".join(f"{1000 * c:.4g} ± {1000 * s:.2g}" for c, s in zip(est.com, est.com_std, strict=True))
    info(
        f"payload ({est.mode}) in the {est.link} frame: mass {est.mass:.5g} ± {est.mass_std:.2g} kg, "
        f"COM ({com}) mm"
    )
    if est.inertia_com is not None and est.inertia_com_std is not None:
        diag = ", ".join(f"{est.inertia_com[k, k]:.3g} ± {est.inertia_com_std[k, k]:.2g}" for k in range(3))
        info(f"  inertia about the COM (diagonal): {diag} kg·m²")
    if "in_frame" in doc:
        in_frame = doc["in_frame"]["com"]
        com = ", ".join(
            f"{1000 * c:.4g} ± {1000 * s:.2g}"
            for c, s in zip(in_frame["value"], in_frame["std"], strict=True)
        )
        info(f"  COM in the {frame} frame: ({com}) mm")
    info(f"wrote {output}")
    if as_json:
        echo_json(doc)
