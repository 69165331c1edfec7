"""`dynid ingest`: any log (CSV, MCAP, rosbag2 bag) → the canonical CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    info,
    ingest_config_from_options,
    ingest_options,
    json_option,
    load_robot,
    moved_robot_option,
    output_option,
    robot_argument,
)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@robot_argument
@click.argument("log", type=click.Path(exists=True, path_type=Path), metavar="LOG")
@output_option("Canonical CSV to write (t, q_<joint>, qd_<joint>, tau_<joint>; plus OUT.json).")
@config_option
@moved_robot_option
@ingest_options
@json_option
def ingest(robot: Path, log: Path, output: Path, as_json: bool, **options: Any) -> None:
    """Read LOG (CSV of any layout, .mcap, .db3 or a rosbag2 bag directory) into the canonical CSV.

    ROBOT's joint names select and order the log's joints. CSV columns are mapped with patterns
    taking {i} (1-based joint index), {i0} (0-based) or {joint} (joint name); without them the
    usual layouts are detected. Bags are read from the sensor_msgs/msg/JointState topic, joints
    matched by name; sample time is header.stamp. Empty or NaN values mask their sample (never
    zero); warnings go to stderr and OUT.json. Absurd values (|x| > 1e6 in SI units) and
    positions far outside the robot's joint limits (degrees read as radians: use --angle-unit
    deg) are refused, naming the column and row.

    \b
    Examples:
      dynid ingest kuka_lwr4.urdf kuka.csv --position 'q{i}' --velocity 'dq{i}' \\
          --effort 'tau{i}' -o log.csv
      dynid ingest ur5.urdf rtde.csv --time timestamp --position 'actual_q_{i0}' \\
          --effort 'actual_current_{i0}' --effort-kind current -o log.csv
      dynid ingest panda.urdf rosbag2_2024_05_01/ --topic /joint_states -o log.csv
      dynid ingest robot.urdf vendor.csv --config lab_mapping.toml -o log.csv
    """
    from dynid.pipeline.stages.convert import ingest_file

    if output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    summary = ingest_file(load_robot(robot), log, output, ingest_config_from_options(options))
    info(summary.line())
    if as_json:
        echo_json(summary.to_dict())
