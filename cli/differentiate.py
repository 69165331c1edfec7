"""`dynid differentiate`: a canonical log → uniformly sampled, zero-phase filtered states."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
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
)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@robot_argument
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="LOG.csv")
@output_option("States CSV to write (t, q_, qd_, qdd_, tau_ per joint; plus OUT.json saying how).")
@config_option
@moved_robot_option
@differentiate_options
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
    OUT.json.

    \b
    Examples:
      dynid differentiate robot.urdf log.csv -o states.csv
      dynid differentiate robot.urdf log.csv -o states.csv --cutoff 8 --order 4 --decimate 5
      dynid differentiate robot.urdf log.csv -o states.csv --filter savgol --savgol-window 51
      dynid differentiate robot.urdf log.csv -o states.csv --velocity-source logged
    """
    from dynid.pipeline.stages.convert import differentiate_file

    if output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    summary = differentiate_file(load_robot(robot), log, output, differentiate_config_from_options(options))
    info(summary.line())
    if as_json:
        echo_json(summary.to_dict())
