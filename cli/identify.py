"""`dynid identify`: the whole chain, log(s) → OUTDIR/{model.json, report.md, report.html, states.csv}."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.ingest_options import (
    differentiate_config_from_options,
    differentiate_options,
    ingest_config_from_options,
    ingest_options,
)
from dynid.cli.options import echo_json, info, json_option, load_robot, robot_argument, seed_option
from dynid.cli.regressor import regressor_options, regressor_options_from
from dynid.cli.solve import check_gates, echo_summary, solve_options, summary_json


def describe_settings(
    options: Any, weighting: str, diff: Any, friction_given: bool, coulomb: str, velocity_auto: bool
) -> str:
    """One line with the settings in effect, defaults marked."""
    fr = "+".join(options.friction) or "none"
    d = diff
    cutoff = f"{d.cutoff_hz:g} Hz" if d.cutoff_hz is not None else "min(10 Hz, 0.8·Nyquist) (default)"
    rate = f"{d.rate_hz:g} Hz" if d.rate_hz is not None else "median rate (default)"
    return (
        f"identify: friction {fr}{'' if friction_given else ' (default)'}, Coulomb {coulomb}, "
        f"armature {'on' if options.armature else 'off'}, weighting {weighting}; "
        f"differentiation {d.method} order {d.order}, cutoff {cutoff}, rate {rate}, "
        f"q̇ {'logged' if d.velocity == 'logged' else 'from positions'}"
        f"{' (default: the log has velocities)' if velocity_auto and d.velocity == 'logged' else ''}"
        f"{' (default: the log has no velocities)' if velocity_auto and d.velocity != 'logged' else ''}"
        f", decimate {d.decimate}"
    )


def _velocity_source_unset(options: dict[str, Any]) -> bool:
    """True when neither --velocity-source nor the --config file chooses where q̇ comes from."""
    if options.get("velocity_source") is not None:
        return False
    path = options.get("config_path")
    if path is None:
        return True
    from dynid.pipeline.stages.config import read_config_file

    return "velocity" not in read_config_file(path)["differentiate"]


@click.command(
    epilog="""\b
Examples:
  dynid identify ur5.urdf log.mcap -o out/ --json
  dynid identify kuka_lwr4.urdf measurements_2.csv measurements_3.csv -o out/ \\
      --time t --position 'q{i}' --velocity 'dq{i}' --effort 'tau{i}' --cutoff 8 --max-cond 1000

\b
Defaults: friction viscous+coulomb+offset, Coulomb sign(q̇), armature on (use --no-armature
for link-side torque sensors), WLS with per-joint weights (Gautier), zero-phase Butterworth
order 4 at min(10 Hz, 0.8·Nyquist) on the log's median rate (τ filtered the same way), q̇ from
the log's velocities when it has them (filtered), else from the positions; q̈ differentiated.
"""
)
@robot_argument
@click.argument(
    "logs", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path), metavar="LOG..."
)
@click.option(
    "-o",
    "--output",
    "outdir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Output folder (created): model.json, report.md, report.html, states.csv.",
)
@ingest_options
@differentiate_options
@regressor_options
@solve_options
@seed_option
@json_option
def identify(
    robot: Path,
    logs: tuple[Path, ...],
    outdir: Path,
    friction: tuple[str, ...],
    coulomb: str,
    armature: bool,
    weighting: str,
    allow_rank_deficient: bool,
    max_cond: float | None,
    max_rel_std: float | None,
    seed: int,
    as_json: bool,
    **options: Any,
) -> None:
    """Identify the base parameters of ROBOT from one or more logs (CSV, MCAP, rosbag2).

    Each LOG is ingested and differentiated on its own (edge transients trimmed per log) and
    all are stacked into one least-squares problem: structural base parameters (pivoted QR at
    random states within the joint limits), a data-rank check naming unexcited parameters,
    OLS then WLS, covariance and %σ, condition numbers, residuals per joint. Writes
    OUTDIR/model.json, OUTDIR/report.md, OUTDIR/report.html and OUTDIR/states.csv. Quality
    gates (--max-cond, --max-rel-std) exit with status 3 after writing the outputs.
    """
    from dynid.pipeline.estimation.estimate import Weighting
    from dynid.pipeline.stages.identify import IdentifyConfig
    from dynid.pipeline.stages.identify import identify as run

    ingest = ingest_config_from_options(**options)
    diff = differentiate_config_from_options(**options)
    reg = regressor_options_from(friction, coulomb, armature)
    model = load_robot(robot)
    config = IdentifyConfig(
        options=reg,
        weighting=Weighting(weighting),
        seed=seed,
        allow_rank_deficient=allow_rank_deficient,
        velocity_auto=_velocity_source_unset(options),
    )
    result = run(model, robot, list(logs), outdir, ingest=ingest, differentiation=diff, config=config)
    info(
        describe_settings(
            reg, weighting, result.differentiation, bool(friction), coulomb, config.velocity_auto
        )
    )
    for reason in result.estimate.data_rank.reasons:
        click.echo(f"warning: {reason}: estimated the other {len(result.estimate.names)} only", err=True)
    echo_summary(result.model_file)
    info(f"wrote {', '.join(str(p) for p in result.outputs.values())}")
    if as_json:
        summary = summary_json(result.model_file)
        summary["outputs"] = {k: str(v) for k, v in result.outputs.items()}
        echo_json(summary)
    check_gates(result.model_file, max_cond, max_rel_std)
