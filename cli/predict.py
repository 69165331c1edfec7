"""`dynid predict`: torques predicted by an identified model for a log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    derivatives_option,
    echo_json,
    info,
    ingest_config_from_options,
    ingest_options,
    json_option,
    load_robot,
    output_option,
    robot_argument,
)
from dynid.cli.stdio import input_path, output_path


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Example:
  dynid predict ur5.urdf out/model.json other_log.mcap -o pred.csv
""",
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@click.argument("log", type=click.Path(exists=True, allow_dash=True, path_type=Path), metavar="LOG")
@output_option(
    "Output CSV: t, tau_<joint> (N·m or N); t in s on LOG's own time axis (a CSV's time column; an MCAP's "
    "first message is 0); '-' for stdout."
)
@config_option
@ingest_options
@derivatives_option
@json_option
def predict(
    robot: Path, model: Path, log: Path, output: Path, derivatives: str, as_json: bool, **options: Any
) -> None:
    """Predict the joint torques of LOG with the model identified in MODEL.json.

    PRED.csv's t (s) is LOG's own time axis: for a CSV, its time column at each predicted
    sample (a dynid CSV's own t); for an MCAP/rosbag2 log, seconds from its first message (the
    t that `dynid ingest` writes). Samples the differentiation trims at the ends are left out,
    the others keep their times, so PRED.csv and LOG line up by t.
    """
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.stages.predict import Derivatives, check_model_matches, predict_to_csv

    if as_json and str(output) == "-":
        raise click.UsageError("--json and -o - both write to stdout: give -o a file")
    ingest = ingest_config_from_options(options)  # a usage error before any file is read
    robot_model = load_robot(robot)
    mf = read_model(model)
    check_model_matches(robot_model, mf, robot, model)
    with input_path(log) as src, output_path(output) as dst:
        record = predict_to_csv(
            robot_model,
            mf,
            src,
            dst,
            ingest,
            derivatives=Derivatives(derivatives),
            model_path=model,
        )
    info(f"{output}: {record['n_samples']} samples, states {record['derivatives']}")
    if as_json:
        echo_json(
            {"output": str(output), "n_samples": record["n_samples"], "derivatives": record["derivatives"]}
        )
