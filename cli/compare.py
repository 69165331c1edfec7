"""`dynid compare`: models of one robot side by side, and what changed beyond noise."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import config_option, echo_json, info, json_option, output_option


@click.command(
    epilog="""\b
Examples:
  dynid compare before/model.json after/model.json -o compare.html
  dynid compare monday/model.json friday/model.json loaded/model.json -o compare.html --json

\b
z = (v_k − v_1)/√(σ_k² + σ_1²) per base parameter, against the first model; |z| > 3 is a change
beyond noise, reported as payload (last link's inertial parameters), friction (Fv, Fc, Fo) or
other. The predicted torques are compared on states drawn uniformly within the joint limits
(seeded, so the same models give the same page). Models of different robot files (SHA-256 or
joint names) or base parameters are refused (exit 1).
"""
)
@click.argument(
    "models",
    nargs=-1,
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    metavar="MODEL.json MODEL.json...",
)
@output_option("Output HTML page: verdict, torque difference per joint, parameter table.")
@click.option(
    "--states",
    "n_states",
    type=click.IntRange(min=10),
    default=2000,
    show_default=True,
    help="Common random states the predicted torques are compared on.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the common states.")
@config_option
@json_option
def compare(models: tuple[Path, ...], output: Path, n_states: int, seed: int, as_json: bool) -> None:
    """Compare models of the same robot: per base parameter the values, σ and z of each
    difference, the predicted-torque difference per joint, and a plain verdict."""
    from dynid.pipeline.errors import ModelFileError
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.report.compare import compare_models, write_comparison

    if len(models) < 2:
        raise ModelFileError("needs at least two models to compare", path=models[0])
    paths = [str(m) for m in models]
    comparison = compare_models([read_model(m) for m in models], paths, n_states=n_states, seed=seed)
    write_comparison(output, comparison)
    for line in comparison.verdict():
        info(line)
    info(f"wrote {output}")
    if as_json:
        echo_json({**comparison.to_dict(), "output": str(output)})
