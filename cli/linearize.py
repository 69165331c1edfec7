"""`dynid linearize`: the linear model at an equilibrium or along a trajectory."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    float_list,
    info,
    json_option,
    model_option,
    robot_argument,
)


@click.command(
    epilog="""\b
Examples:
  dynid linearize planar_2r.toml --at 0.3,-0.5 --json
  dynid linearize ur5.urdf --along traj.csv -o lin.npz
  dynid linearize ur5.urdf --at 0,-1.2,1.5,-1.8,-1.6,0.3 --frame tool0 --json
"""
)
@robot_argument
@click.option(
    "--at", "at", metavar="Q1,...,Qn", help="Equilibrium configuration (rad or m), one value per joint."
)
@click.option(
    "--along",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    metavar="TRAJ.csv",
    help="Desired trajectory (t, q_, qd_, qdd_ per joint) to linearize along.",
)
@click.option(
    "--frame",
    metavar="FRAME",
    default=None,
    help="Add the output equation Δy = C Δx of this frame's pose (a link or a fixed frame such as tool0): "
    "C = [J, 0], rows x, y, z, rx, ry, rz in base-aligned axes.",
)
@config_option
@model_option
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="With --along: the .npz to write (t, q, u, A (N, 2n, 2n), B (N, 2n, n), joints; "
    "with --frame, C (N, 6, 2n) and frame).",
)
@json_option
def linearize(
    robot: Path,
    at: str | None,
    along: Path | None,
    frame: str | None,
    model_path: Path | None,
    output: Path | None,
    as_json: bool,
) -> None:
    """Linearize ROBOT's dynamics: Δẋ = A Δx + B Δu with Δx = (Δq, Δq̇).

    At an equilibrium (--at): A = [[0, I], [−M⁻¹G, −M⁻¹F_v]], B = [[0], [M⁻¹]], M = B(q) + B_m,
    G = ∂g/∂q, u = g(q). Along a trajectory (--along): A(t) = [[0, I], [−M⁻¹D, −M⁻¹(C₂ + F_v)]],
    D = ∂τ/∂q, C₂ = ∂c/∂q̇. Derivatives are exact (complex step of dynid's own dynamics).
    """
    from dynid.pipeline.stages.use import linearize_equilibrium, linearize_trajectory

    if (at is None) == (along is None):
        raise click.UsageError("give exactly one of --at Q1,...,Qn or --along TRAJ.csv")
    if along is not None:
        if output is None:
            raise click.UsageError("--along needs -o/--output LIN.npz")
        result = linearize_trajectory(robot, along, output, model_path, frame=frame)
        info(
            f"{output}: A(t), B(t) at {result.n_samples} samples; "
            f"largest Re(eig A) {result.max_real_eigenvalue:.4g}"
        )
        if as_json:
            echo_json(result.to_dict())
        return
    if output is not None:
        raise click.UsageError("-o/--output goes with --along; --at prints its result (use --json)")
    lin = linearize_equilibrium(robot, float_list(at, "--at"), model_path, frame=frame)
    data = lin.to_dict()
    if as_json:
        echo_json(data)
        return
    u = cast("list[float]", data["u"])  # the JSON form just built by `to_dict`
    eigenvalues = cast("list[list[float]]", data["eigenvalues"])
    click.echo(f"u = {', '.join(f'{v:.6g}' for v in u)}")
    click.echo("eigenvalues of A: " + ", ".join(f"{re:.6g}{im:+.6g}j" for re, im in eigenvalues))
