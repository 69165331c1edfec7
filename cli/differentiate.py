"""`dynid differentiate`: a canonical log → uniformly sampled, zero-phase filtered states."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    differentiate_config_from_options,
    differentiate_options,
    echo_json,
    info,
    json_option,
    load_robot,
    moved_robot_option,
    output_option,
    robot_argument,
    window_options,
)
from dynid.cli.stdio import input_path, output_path


@click.command(cls=GroupedCommand)
@robot_argument
@click.argument(
    "log", type=click.Path(exists=True, dir_okay=False, allow_dash=True, path_type=Path), metavar="LOG.csv"
)
@output_option(
    "States to write: CSV (t, q_, qd_, qdd_, tau_ per joint; plus OUT.json saying how), Parquet for a "
    ".parquet name, '-' for CSV on stdout."
)
@config_option
@moved_robot_option
@differentiate_options
@window_options
@json_option
def differentiate(robot: Path, log: Path, output: Path, as_json: bool, **options: Any) -> None:
    """Resample LOG.csv to a uniform grid, low-pass it zero-phase and differentiate it.

    LOG.csv is a canonical log (`dynid ingest` or `dynid simulate` output) of ROBOT, whose
    joint names pick its columns and whose continuous joints are unwrapped. Positions are
    interpolated with a not-a-knot cubic spline onto t0 + k/rate (gaps longer than --max-gap are
    refused, with their times). A Butterworth low-pass runs forward and backward (second-order
    sections); q̇ and q̈ are central differences of the filtered positions (or Savitzky–Golay
    fits with --filter savgol). τ gets the same filter, then every signal is decimated by
    --decimate and the filter's edge transients are trimmed. The summary goes to stderr and to
    OUT.json. With --window (repeatable) each window is differentiated on its own. LOG.csv may
    be a canonical .parquet, or '-' for stdin.

    \b
    Examples:
      dynid differentiate robot.urdf log.csv -o states.csv
      dynid differentiate robot.urdf log.csv -o states.csv --cutoff 8 --order 4 --decimate 5
      dynid differentiate robot.urdf log.csv -o states.csv --filter savgol --savgol-window 51
      dynid differentiate robot.urdf log.csv -o states.csv --velocity-source logged
    """
    from dynid.pipeline.logs.config import IngestConfig
    from dynid.pipeline.stages.convert import differentiate_file

    if str(output) != "-" and str(log) != "-" and output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    if str(output) == "-" and as_json:
        raise click.UsageError("-o - writes the states to stdout: drop --json")
    try:
        windows = IngestConfig(window=options.get("window") or (), window_abs=options.get("window_abs") or ())
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    config = differentiate_config_from_options(options)
    model = load_robot(robot)
    with input_path(log) as src, output_path(output) as dst:
        summary = differentiate_file(model, src, dst, config, windows=windows)
    info(summary.line().replace(str(dst), str(output)))
    if as_json:
        echo_json(summary.to_dict())
