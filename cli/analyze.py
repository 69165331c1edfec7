"""`dynid analyze`: inertial coupling and gravity over the workspace."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    info,
    json_option,
    model_option,
    robot_argument,
    seed_option,
)


@click.command(
    epilog="""\b
Examples:
  dynid analyze panda.urdf -o analysis.html
  dynid analyze parallelogram.toml --json
"""
)
@robot_argument
@config_option
@model_option
@click.option(
    "--samples",
    type=click.IntRange(min=2),
    default=500,
    show_default=True,
    help="Configurations drawn uniformly within the joint limits.",
)
@seed_option
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Report: .md (tables) or .html (tables and plots).",
)
@json_option
def analyze(
    robot: Path, model_path: Path | None, samples: int, seed: int, output: Path | None, as_json: bool
) -> None:
    """Coupling and gravity of ROBOT over its workspace.

    Per joint: the range of B_ii + B_m,ii, the rotors' share of it, the largest |g_i| against the
    effort limit; per pair, the largest |M_ij| / √(M_ii M_jj) and where; which entries of B are
    zero, constant or varying and on which joints they depend. For the parallelogram arm, whether
    the decoupling condition m3·l2·lc3 = m4·l1·lc4 holds.
    """
    from dynid.pipeline.analysis.report import analysis_format
    from dynid.pipeline.stages.use import coupling_analysis

    if output is None and not as_json:
        raise click.UsageError("give -o/--output analysis.md|.html, --json, or both")
    if output is not None:
        analysis_format(output)  # refuse a bad extension before the work
    result = coupling_analysis(robot, n_samples=samples, seed=seed, output=output, model_path=model_path)
    for line in result.statements():
        info(line)
    if output is not None:
        info(f"{output}: analysis of {samples} configurations")
    if as_json:
        echo_json(result.to_dict())
