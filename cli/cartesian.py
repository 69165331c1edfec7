"""`dynid cartesian`: the operational-space model of a frame."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import config_option, echo_json, float_list, json_option, model_option, robot_argument


@click.command(
    epilog="""\b
Examples:
  dynid cartesian ur5.urdf --at 0,-1.2,1.5,-1.8,-1.6,0.3 --qd 0.1,0,0,0,0,0 --json
  dynid cartesian ur5.urdf --at 0,-1.2,1.5,-1.8,-1.6,0.3 --frame tool0 --json
  dynid cartesian planar_2r.toml --at 0.3,1.0 --point 0.4,0,0 --task x,y --json
"""
)
@robot_argument
@click.option(
    "--at", "at", required=True, metavar="Q1,...,Qn", help="Configuration (rad or m), one value per joint."
)
@click.option(
    "--qd", "qd", metavar="QD1,...,QDn", help="Joint velocities q̇ for μ (rad/s or m/s).  [default: 0]"
)
@click.option(
    "--frame",
    metavar="FRAME",
    help="The frame whose origin is the task point: a moving link, or a fixed frame of the robot file "
    "(tool0, flange, TCP).  [default: the last link]",
)
@click.option(
    "--point",
    metavar="X,Y,Z",
    help="A point fixed in the frame (m, frame axes) to use instead of its origin, e.g. a tool tip.",
)
@click.option(
    "--task",
    default="x,y,z,rx,ry,rz",
    show_default=True,
    metavar="ROWS",
    help="Rows of J the task uses (x, y, z linear; rx, ry, rz angular), e.g. x,y for a planar arm.",
)
@click.option(
    "--dls-damping",
    "dls_damping",
    type=click.FloatRange(min=0.0),
    default=0.0,
    show_default=True,
    metavar="λ",
    help="Damped inverse Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹, usable at singularities (0: exact, refused there).",
)
@click.option(
    "--singular-tol",
    type=click.FloatRange(min=0.0, min_open=True),
    default=1e-4,
    show_default=True,
    help="Refuse (without --dls-damping) when J's smallest singular value is below this fraction of its "
    "largest.",
)
@config_option
@model_option
@json_option
def cartesian(
    robot: Path,
    at: str,
    qd: str | None,
    frame: str | None,
    point: str | None,
    task: str,
    dls_damping: float,
    singular_tol: float,
    model_path: Path | None,
    as_json: bool,
) -> None:
    """Operational-space model Λ ẍ + μ + g_p = F of a frame of ROBOT at a configuration.

    J is the 6×n geometric Jacobian of the frame's origin, linear rows first, in base-aligned
    axes (Pinocchio's LOCAL_WORLD_ALIGNED); --json adds the frame's placement (position, rotation
    in the base frame); Λ = (J M⁻¹ Jᵀ)⁻¹, μ = Λ (J M⁻¹ c − J̇ q̇), g_p = Λ J M⁻¹ g with M = B(q) + B_m.
    """
    from dynid.pipeline.stages.use import cartesian_model

    result = cartesian_model(
        robot,
        float_list(at, "--at"),
        float_list(qd, "--qd"),
        frame=frame,
        point=float_list(point, "--point"),
        rows=tuple(r.strip() for r in task.split(",")),
        damping=dls_damping,
        singular_rtol=singular_tol,
        model_path=model_path,
    )
    data = result.to_dict()
    if as_json:
        echo_json(data)
        return
    click.echo(
        f"frame {result.frame}, task rows {','.join(result.rows)}"
        + (f", damping {dls_damping:g}" if dls_damping else "")
    )
    click.echo("Lambda =")
    for row in result.Lambda:
        click.echo("  " + "  ".join(f"{v:11.5g}" for v in row))
    click.echo("mu  = " + ", ".join(f"{v:.5g}" for v in result.mu))
    click.echo("g_p = " + ", ".join(f"{v:.5g}" for v in result.g_p))
