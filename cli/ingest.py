"""`dynid ingest`: any log (CSV, MCAP, rosbag2 bag) → the canonical CSV."""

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
    moved_robot_option,
    output_option,
    robot_argument,
)
from dynid.cli.stdio import input_path, output_path


@click.command(cls=GroupedCommand)
@robot_argument
@click.argument("log", type=click.Path(exists=True, allow_dash=True, path_type=Path), metavar="LOG")
@output_option(
    "Canonical log to write: CSV (t, q_<joint>, qd_<joint>, tau_<joint>; plus OUT.json), Parquet for "
    "a .parquet name, '-' for CSV on stdout."
)
@config_option
@moved_robot_option
@ingest_options
@json_option
def ingest(robot: Path, log: Path, output: Path, as_json: bool, **options: Any) -> None:
    """Read LOG (CSV of any layout, .mcap, .db3, a rosbag2 bag directory, a ROS 1 .bag, a canonical
    .parquet; '-' for stdin) into the canonical CSV (or Parquet).

    ROBOT's joint names select and order the log's joints. CSV columns are mapped with patterns
    taking {i} (1-based joint index), {i0} (0-based) or {joint} (joint name); without them the
    usual layouts are detected. Bags are read from the sensor_msgs/msg/JointState topic, joints
    matched by name; sample time is header.stamp. Any other message type is read through field
    paths (--position-field feedback.positions ...); control_msgs/msg/DynamicJointState by
    interface name (--effort-field current). A CSV without a header row needs --columns;
    --window T0:T1 keeps a time window. Empty or NaN values mask their sample (never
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
      dynid ingest ur10e.urdf ur10e.csv --columns @columns.txt --time-unit s \\
          --effort 'actual_current_{i0}' --effort-kind current --window 12:44 -o log.parquet
      dynid ingest panda.urdf lab.bag --topic /franka_robot_state_broadcaster/robot_state \\
          --position-field measured_joint_state.position \\
          --effort-field measured_joint_state.effort -o log.csv
    """
    from dynid.pipeline.stages.convert import ingest_file

    if str(output) != "-" and str(log) != "-" and output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    if str(output) == "-" and as_json:
        raise click.UsageError("-o - writes the log to stdout: drop --json")
    config = ingest_config_from_options(options)
    model = load_robot(robot)
    with input_path(log) as src, output_path(output) as dst:
        summary = ingest_file(model, src, dst, config)
    info(summary.line().replace(str(dst), str(output)))
    if as_json:
        echo_json(summary.to_dict())
