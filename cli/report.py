"""`dynid report`: a Markdown or HTML report of an identified model."""

from __future__ import annotations

from pathlib import Path

import click
from dynid.cli.options import choice, config_option, echo_json, info, json_option, output_option


def _formats() -> click.Choice:
    from dynid.pipeline.report.render import REPORT_FORMATS

    return choice(REPORT_FORMATS)


@click.command(
    epilog="""\b
Examples:
  dynid report model.json -o report.html
  dynid report model.json -o report.md
"""
)
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@output_option("Output report; .md (tables) or .html (tables and embedded plots).")
@config_option
@click.option(
    "--format",
    "fmt",
    type=_formats(),
    default=None,
    help="Report format (default: from the output's extension).",
)
@json_option
def report(model: Path, output: Path, fmt: str | None, as_json: bool) -> None:
    """Write a human report of MODEL.json: data, rank and condition, parameters with %σ and flags,
    residuals per joint, and (HTML) torque and residual plots."""
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.report.render import write_report

    kind = write_report(output, read_model(model), fmt, model_path=str(model))
    info(f"wrote {output} ({kind})")
    if as_json:
        echo_json({"output": str(output), "format": kind, "model": str(model)})
