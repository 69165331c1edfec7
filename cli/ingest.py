"""`dynid ingest`: any log (CSV, MCAP, rosbag2 bag) → the canonical CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.ingest_options import ingest_config_from_options, ingest_options
from dynid.cli.options import echo_json, info, json_option, load_robot, output_option


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("log", type=click.Path(exists=True, path_type=Path), metavar="LOG")
@click.option(
    "-r",
    "--robot",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Robot file (URDF or DH/TOML): its joint names select and order the log's joints.",
)
@output_option("Canonical CSV to write (t, q_<joint>, qd_<joint>, tau_<joint>; plus OUT.json).")
@ingest_options
@json_option
def ingest(log: Path, robot: Path, output: Path, as_json: bool, **options: Any) -> None:
    """Read LOG (CSV of any layout, .mcap, .db3 or a rosbag2 bag directory) into the canonical CSV.

    CSV columns are mapped with patterns taking {i} (1-based joint index), {i0} (0-based) or
    {joint} (joint name); without them the usual layouts are detected. Bags are read from the
    sensor_msgs/msg/JointState topic, joints matched by name; sample time is header.stamp.
    Empty or NaN values mask their sample (never zero); warnings go to stderr and OUT.json.
    Absurd values (|x| > 1e6 in SI units) and positions far outside the robot's joint limits
    (degrees read as radians: use --angle-unit deg) are refused, naming the column and row.

    \b
    Examples:
      dynid ingest kuka.csv -r kuka_lwr4.urdf --position 'q{i}' --velocity 'dq{i}' \\
          --effort 'tau{i}' -o log.csv
      dynid ingest rtde.csv -r ur5.urdf --time timestamp --position 'actual_q_{i0}' \\
          --effort 'actual_current_{i0}' --effort-kind current -o log.csv
      dynid ingest rosbag2_2024_05_01/ -r panda.urdf --topic /joint_states -o log.csv
      dynid ingest vendor.csv -r robot.urdf --config lab_mapping.toml -o log.csv
    """
    from dynid.pipeline.logs.checks import position_limits
    from dynid.pipeline.logs.ingest import read_log
    from dynid.pipeline.logs.log import write_log_csv

    if output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    config = ingest_config_from_options(**options)
    model = load_robot(robot)
    result = read_log(
        log,
        model.joint_names,
        config,
        revolute=tuple(bool(x) for x in model.revolute_mask),
        limits=position_limits(model),
    )
    write_log_csv(output, result)
    rec = result.meta.get("read", result.meta.get("ingest", {}))
    duration = (result.t_ns[-1] - result.t_ns[0]) * 1e-9
    rate = (result.n_samples - 1) / duration if duration > 0 else float("nan")
    signals = [
        name
        for name, arr in (
            ("q", result.position),
            ("qd", result.velocity),
            ("qdd", result.acceleration),
            ("tau", result.effort),
        )
        if arr is not None
    ]
    info(
        f"ingest: {result.n_samples} samples × {len(result.joint_names)} joints ({', '.join(signals)}), "
        f"{duration:.6g} s at {rate:.6g} Hz mean, effort = {result.effort_kind.value}, "
        f"{rec.get('n_masked', 0)} masked, {len(rec.get('warnings', []))} warning(s) → {output}",
    )
    if as_json:
        echo_json(
            {
                "schema_version": 1,
                "output": str(output),
                "n_samples": result.n_samples,
                "duration_s": duration,
                "joint_names": list(result.joint_names),
                "signals": signals,
                "effort_kind": result.effort_kind.value,
                "ingest": rec,
            }
        )
