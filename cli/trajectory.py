"""`dynid trajectory`: generate an exciting, limit-respecting periodic trajectory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    choice,
    config_option,
    echo_json,
    info,
    json_option,
    load_robot,
    output_option,
    regressor_options,
    regressor_options_from,
    robot_argument,
    seed_option,
)
from dynid.trajectories.api import TrajectoryMode
from dynid.trajectories.criterion import CriterionKind

EPILOG = """\b
Examples:
  dynid trajectory ur5.urdf -o traj.csv --duration 20 --json
  dynid trajectory panda.urdf -o traj.csv --base-frequency 0.1 --periods 3 --margin 0.2
  dynid trajectory arm.toml -o traj.csv --mode spline --waypoints 5 --velocity-limit joint1=1.5

\b
Output: TRAJ.csv with t, q_<joint>, qd_<joint>, qdd_<joint> on a uniform grid at --rate,
starting and ending at rest at --start; TRAJ.csv.json (and stdout with --json) holds the
summary: criterion value and the best of the random baseline, cond and rank of the base
regressor over every sample, limit usage per joint (max |q - mid|/half-range, |qd|, |qdd|,
|tau| as fractions of the limits), duration, seed and every setting.

\b
Timing (fourier): ramp, K periods, ramp; duration = (K + 2*RAMP) / base-frequency. Give
--duration or --base-frequency (default 0.1 Hz); --duration alone repeats periods of about
10 s (0.1 Hz) to fill it. Timing (spline): K loops of a closed
spline, each toppra's time-optimal loop, or duration/K with --duration.
Stopping: --max-evals is the budget (deterministic for a seed); --max-time is a safety cap
that, when it stops the run, makes the result machine-dependent (stopped_by: max_time).
"""


def _parse_override(kind: str, text: str) -> Any:
    from dynid.trajectories.limits import LimitOverride

    joint, sep, value = text.rpartition("=")
    joint_name = joint.strip() if sep else None
    try:
        if kind == "position":
            lo, colon, hi = value.partition(":")
            if not colon:
                raise ValueError
            parsed: float | tuple[float, float] = (float(lo), float(hi))
        else:
            parsed = float(value)
    except ValueError:
        example = "LO:HI, e.g. -1.5:1.5" if kind == "position" else "VALUE, e.g. 2.0"
        raise click.BadParameter(f"{text!r}: use [JOINT=]{example}", param_hint=f"--{kind}-limit") from None
    return LimitOverride(kind, joint_name or None, parsed)


def _parse_start(text: str | None) -> tuple[float, ...] | None:
    if text is None or text.strip().lower() in ("mid", "middle"):
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(
            f"{text!r}: use 'mid' or comma-separated joint values", param_hint="--start"
        ) from None


def _limit_option(kind: str, unit: str) -> Any:
    metavar = "[JOINT=]LO:HI" if kind == "position" else "[JOINT=]VALUE"
    return click.option(
        f"--{kind}-limit",
        f"{kind}_limits",
        multiple=True,
        metavar=metavar,
        help=f"Override the {kind} limit ({unit}) of one joint or, without JOINT=, of all (repeatable).",
    )


@click.command(epilog=EPILOG, context_settings={"help_option_names": ["-h", "--help"]})
@robot_argument
@output_option("Output trajectory CSV (its summary goes to <file>.json).")
@config_option
@click.option(
    "--mode",
    type=choice(TrajectoryMode),
    default="fourier",
    show_default=True,
    help="Fourier series per joint, or a closed spline through optimized waypoints.",
)
@click.option(
    "--rate",
    type=click.FloatRange(min=0, min_open=True),
    default=1000.0,
    show_default=True,
    help="Output sample rate (Hz).",
)
@click.option(
    "--duration", type=click.FloatRange(min=0, min_open=True), default=None, help="Total duration (s)."
)
@click.option(
    "--base-frequency",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Fourier base frequency f (Hz); the period is 1/f.  [default: 0.1]",
)
@click.option(
    "--periods",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Number of periods (fourier) or loops (spline), for averaging.",
)
@click.option(
    "--harmonics", type=click.IntRange(min=1), default=5, show_default=True, help="Harmonics per joint."
)
@click.option(
    "--ramp",
    type=click.FloatRange(min=0, min_open=True),
    default=0.5,
    show_default=True,
    help="Length of each rest-to-motion ramp, in periods (fourier).",
)
@click.option(
    "--waypoints",
    type=click.IntRange(min=1),
    default=4,
    show_default=True,
    help="Optimized waypoints of the closed spline (spline).",
)
@click.option(
    "--start",
    default=None,
    metavar="mid|Q1,Q2,...",
    help="Rest pose at both ends (rad or m, joint order).  [default: middle of the limits]",
)
@click.option(
    "--criterion",
    type=choice(CriterionKind),
    default="cond",
    show_default=True,
    help="cond: condition number of the column-scaled base regressor; logdet: regularized D-optimality.",
)
@seed_option
@click.option(
    "--max-evals",
    type=click.IntRange(min=1),
    default=None,
    help="Evaluation budget of the optimizer.  [default: 3000 fourier, 1200 spline]",
)
@click.option(
    "--max-time",
    type=click.FloatRange(min=0, min_open=True),
    default=45.0,
    show_default=True,
    help="Safety cap on optimization time (s).",
)
@click.option(
    "--starts",
    type=click.IntRange(min=1),
    default=2,
    show_default=True,
    help="Optimizer starts (the best random trajectories).",
)
@click.option(
    "--random",
    "n_random",
    type=click.IntRange(min=1),
    default=20,
    show_default=True,
    help="Random feasible trajectories in the baseline.",
)
@click.option(
    "--margin",
    type=click.FloatRange(min=0, max=1, max_open=True),
    default=0.1,
    show_default=True,
    help="Fraction of every limit kept free (0.1: use 90 %).",
)
@click.option(
    "--accel-time",
    type=click.FloatRange(min=0, min_open=True),
    default=0.2,
    show_default=True,
    help="For joints without an acceleration limit: limit = velocity limit / this (s).",
)
@_limit_option("position", "rad or m")
@_limit_option("velocity", "rad/s or m/s")
@_limit_option("acceleration", "rad/s² or m/s²")
@_limit_option("effort", "N·m or N")
@regressor_options
@json_option
def trajectory(robot: Path, output: Path, as_json: bool, **kw: Any) -> None:
    """Generate an exciting trajectory of ROBOT within every joint limit.

    The trajectory is optimized so the base regressor stacked over it is well conditioned,
    time-parametrized with toppra, and checked sample by sample against the position,
    velocity, acceleration and torque limits (torque by the robot's nominal model).
    """
    from dynid.pipeline.logs.log import write_log_csv
    from dynid.trajectories.api import TrajectoryConfig, generate_trajectory

    filled = _fill_duration(kw)

    if kw["n_random"] < kw["starts"]:
        raise click.BadParameter("must be at least --starts", param_hint="--random")
    overrides = tuple(
        _parse_override(kind, text)
        for kind in ("position", "velocity", "acceleration", "effort")
        for text in kw[f"{kind}_limits"]
    )
    config = TrajectoryConfig(
        mode=TrajectoryMode(kw["mode"]),
        rate_hz=kw["rate"],
        duration_s=kw["duration"],
        base_frequency_hz=kw["base_frequency"],
        periods=kw["periods"],
        harmonics=kw["harmonics"],
        ramp_fraction=kw["ramp"],
        waypoints=kw["waypoints"],
        start=_parse_start(kw["start"]),
        criterion=CriterionKind(kw["criterion"]),
        seed=kw["seed"],
        max_evaluations=kw["max_evals"],
        max_time_s=kw["max_time"],
        starts=kw["starts"],
        random_trajectories=kw["n_random"],
        margin=kw["margin"],
        accel_time_s=kw["accel_time"],
        limit_overrides=overrides,
        regressor=regressor_options_from(kw),
    )
    result = generate_trajectory(load_robot(robot), config)
    write_log_csv(output, result.log)
    s = result.summary
    crit = s["criterion"]
    info(
        f"wrote {output}: {s['samples']} samples, {s['duration_s']:.6g} s; "
        f"{crit['kind']} {crit['value']:.4g} "
        f"(best of {config.random_trajectories} random: {crit['random_best']:.4g}); cond {s['cond']:.4g}, "
        f"rank {s['rank']}/{s['n_base_parameters']}; {s['optimization']['evaluations']} evaluations "
        f"({s['optimization']['stopped_by']}) in {result.elapsed_s:.1f} s",
    )
    if filled:
        period_s = kw["duration"] / (kw["periods"] + 2 * kw["ramp"])
        info(
            f"--duration {kw['duration']:g} s alone: {kw['periods']} periods of {period_s:.6g} s "
            "(the default base frequency, 0.1 Hz, repeated to fill it; --periods or --base-frequency "
            "choose otherwise)"
        )
    if as_json:
        echo_json(s)


def _fill_duration(kw: dict[str, Any]) -> bool:
    """--duration alone (fourier): repeat periods of the default base frequency to fill it."""
    from dynid.trajectories.api import periods_filling

    ctx = click.get_current_context()
    chosen = ctx.get_parameter_source("periods") not in (click.core.ParameterSource.DEFAULT, None)
    if kw["mode"] != "fourier" or kw["duration"] is None or kw["base_frequency"] is not None or chosen:
        return False
    kw["periods"] = periods_filling(kw["duration"], kw["ramp"])
    return kw["periods"] > 1
