"""`dynid differentiate`: a canonical log → uniformly sampled, zero-phase filtered states."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.ingest_options import differentiate_config_from_options, make_differentiate_options
from dynid.cli.options import echo_json, info, json_option, load_robot, output_option


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="LOG.csv")
@output_option("States CSV to write (t, q_, qd_, qdd_, tau_ per joint; plus OUT.json saying how).")
@click.option(
    "-r",
    "--robot",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Robot file: joint names and continuous joints to unwrap (default: joints from the header).",
)
@make_differentiate_options(velocity_alias=True, with_config=True)
@json_option
def differentiate(log: Path, output: Path, robot: Path | None, as_json: bool, **options: Any) -> None:
    """Resample LOG.csv to a uniform grid, low-pass it zero-phase and differentiate it.

    Positions are interpolated with a not-a-knot cubic spline onto t0 + k/rate (gaps longer than
    --max-gap are refused, with their times). A Butterworth low-pass runs forward and backward
    (second-order sections); q̇ and q̈ are central differences of the filtered positions
    (or Savitzky–Golay fits with --filter savgol). τ gets the same filter, then every signal is
    decimated by --decimate and the filter's edge transients are trimmed. The summary goes to
    stderr and to OUT.json. A --config TOML file may hold these settings under [differentiate].

    \b
    Examples:
      dynid differentiate log.csv -o states.csv
      dynid differentiate log.csv -o states.csv --cutoff 8 --order 4 --decimate 5
      dynid differentiate log.csv -o states.csv --filter savgol --savgol-window 51 -r robot.urdf
      dynid differentiate log.csv -o states.csv --velocity logged
    """
    from dynid.pipeline.logs.checks import position_limits
    from dynid.pipeline.logs.config import IngestConfig
    from dynid.pipeline.logs.ingest import read_log
    from dynid.pipeline.logs.log import write_log_csv
    from dynid.pipeline.signal.differentiate import differentiate as run

    if output.resolve() == log.resolve():
        raise click.BadParameter("the output would overwrite the input log", param_hint="-o/--output")
    config = differentiate_config_from_options(**options)
    continuous = None
    limits = revolute = None
    if robot is not None:
        model = load_robot(robot)
        names = model.joint_names
        continuous = tuple(bool(j.continuous) for j in model.joints)
        limits = position_limits(model)
        revolute = tuple(bool(x) for x in model.revolute_mask)
    else:
        names = _header_joints(log)
    raw = read_log(log, names, IngestConfig(), revolute=revolute, limits=limits)
    states = run(raw, config, continuous=continuous, path=log)
    write_log_csv(output, states)
    d = states.meta["differentiate"]
    filt = d["filter"]
    info(
        f"differentiate: {d['n_input_samples']} samples → {d['n_output_samples']} states at "
        f"{d['output_rate_hz']:.6g} Hz (grid {d['rate_hz']:.6g} Hz, {d['rate_source']}; "
        f"{d['resample']} resampling; "
        f"{d['n_long_intervals']} intervals > 1.5 periods bridged, "
        f"longest {d['max_interval_s'] * 1e3:.3g} ms); "
        f"{filt}; q̇ {'logged, filtered' if d['velocity'] == 'logged' else 'from positions'}; "
        f"trimmed {d['trimmed_samples'][0]}+{d['trimmed_samples'][1]} samples "
        f"({d['trim_s']:.3g} s each end); "
        f"decimate {d['decimate']} → {output}",
    )
    if as_json:
        echo_json({"schema_version": 1, "output": str(output), "differentiate": d})


def _header_joints(path: Path) -> tuple[str, ...]:
    """Joint names of a canonical CSV, from its q_<joint> columns."""
    from dynid.pipeline.errors import LogFormatError

    try:
        with open(path, encoding="utf-8-sig") as fh:
            header = fh.readline()
    except (OSError, UnicodeDecodeError):
        raise LogFormatError("cannot read the header line", path=path) from None
    names = tuple(c.strip()[2:] for c in header.strip().split(",") if c.strip().startswith("q_"))
    if not names:
        raise LogFormatError(
            "no q_<joint> columns: not a canonical log",
            path=path,
            hint="Run dynid ingest on it first, or pass -r ROBOT",
        )
    return names
