"""`dynid info`: describe logs (topics, joints, rate, gaps, static and saturated stretches)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    echo_json,
    ingest_config_from_options,
    ingest_options,
    json_option,
)


@click.command(cls=GroupedCommand)
@click.argument(
    "logs",
    nargs=-1,
    required=True,
    type=click.Path(exists=True, allow_dash=True, path_type=Path),
    metavar="LOG...",
)
@config_option
@ingest_options
@json_option
def info(logs: tuple[Path, ...], as_json: bool, **options: Any) -> None:
    """Describe each LOG (CSV, Parquet, .mcap, .db3, rosbag2 directory, ROS 1 .bag) like
    `ros2 bag info`: topics and types, joints, duration, rate and jitter, gaps, which of
    position/velocity/acceleration/effort are present, static stretches (every joint within
    2 mrad for ≥ 1 s), saturated efforts (held at ≥ 95 % of the joint's peak for ≥ 10 samples),
    and a --window that drops a static start and end. The joints are the log's own (a
    JointState's names, a CSV's q_<joint> / q{i} / actual_q_{i0} columns); the mapping options
    (--topic, --columns, --position-field, ...) say how to read it.

    \b
    Examples:
      dynid info recording.mcap
      dynid info ur10e.csv --columns @columns.txt --json
      dynid info lab.bag --topic /arm/controller_state --position-field feedback.positions
    """
    from dynid.cli.stdio import input_path
    from dynid.pipeline.logs.info import format_info, log_info

    config = ingest_config_from_options(options)
    results = []
    for path in logs:
        with input_path(path) as src:
            results.append(log_info(src, None, config))
    if as_json:
        echo_json({"schema_version": 1, "logs": [r.to_dict() for r in results]})
        return
    click.echo("\n\n".join(format_info(r) for r in results))
