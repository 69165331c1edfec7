"""`dynid identify`: the whole chain, log(s) → OUTDIR/{model.json, report.md, report.html, states.csv}."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from dynid.cli.estimator_options import estimator_options, iv_config_from_options
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    cutoff_rule_from_options,
    differentiate_config_from_options,
    differentiate_options,
    drive_gain_config_from_options,
    drive_gain_options,
    echo_json,
    effort_check_option,
    fail_gates,
    friction_given,
    info,
    ingest_config_from_options,
    ingest_options,
    json_option,
    load_robot,
    max_misfit_option,
    min_speed_option,
    regressor_options,
    regressor_options_from,
    robot_argument,
    row_selection_from,
    seed_option,
    solve_options,
    warn,
)

if TYPE_CHECKING:
    from dynid.pipeline.signal.differentiate import DifferentiationConfig
    from dynid.pipeline.stages.identify import IdentifyConfig, IdentifyResult


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Examples:
  dynid identify ur5.urdf log.mcap -o out/ --json
  dynid identify kuka_lwr4.urdf measurements_2.csv measurements_3.csv -o out/ \\
      --time t --position 'q{i}' --velocity 'dq{i}' --effort 'tau{i}' --cutoff 8 --max-cond 1000

\b
Defaults: friction viscous+coulomb+offset, Coulomb sign(q̇), armature on (use --no-armature
for link-side torque sensors), WLS with per-joint weights (Gautier), zero-phase Butterworth
order 4 on the log's median rate with a cutoff per joint chosen by cross-validation on held-out
torque (--cutoff spectrum: where the spectrum of q meets its noise floor), τ filtered the same
way, q̇ from the log's velocities when it has them (filtered), else from the positions; q̈
differentiated; per joint equation only rows with |q̇| ≥ 0.02 rad/s.
""",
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
@click.option(
    "--states",
    "states",
    metavar="PATH|none",
    default="auto",
    help="Where the states go (.csv or .parquet), or 'none' [OUTDIR/states.csv up to 600 000 "
    "samples (10 min at 1 kHz); longer logs: not written].",
)
@config_option
@ingest_options
@differentiate_options
@click.option(
    "--validate",
    "validate_logs",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    metavar="LOG",
    help="Also validate the model on LOG (repeatable; same column mapping, not fitted): per-joint "
    "errors in model.json and the report.",
)
@regressor_options
@min_speed_option
@solve_options
@estimator_options
@click.option(
    "--consistent",
    is_flag=True,
    help="Also find physically consistent standard parameters (as `dynid physical`) into model.json.",
)
@max_misfit_option
@drive_gain_options
@effort_check_option
@seed_option
@json_option
def identify(
    robot: Path, logs: tuple[Path, ...], outdir: Path, seed: int, as_json: bool, **options: Any
) -> None:
    """Identify the base parameters of ROBOT from one or more logs (CSV, MCAP, rosbag2).

    Each LOG is ingested and differentiated on its own (edge transients trimmed per log) and
    all are stacked into one least-squares problem: structural base parameters (pivoted QR at
    random states within the joint limits), a data-rank check naming unexcited parameters,
    OLS then WLS, covariance and %σ, condition numbers, residuals per joint. Writes
    OUTDIR/model.json, OUTDIR/report.md, OUTDIR/report.html and OUTDIR/states.csv. Quality
    gates (--max-cond, --max-rel-std) exit with status 3 after writing the outputs.
    """
    from dynid.pipeline.estimation.drive_gains import drive_gain_line
    from dynid.pipeline.estimation.summary import (
        model_gate_failures,
        model_summary,
        rank_warnings,
        summary_line,
    )
    from dynid.pipeline.stages.physical import consistency_summary, physical_lines
    from dynid.pipeline.stages.settings import identify_settings_line

    result, diff, config = run_identify(robot, logs, outdir, seed, options)
    reg, iv = config.options, config.iv
    info(
        identify_settings_line(
            reg,
            config.weighting,
            result.model_file.differentiation_record(),
            diff,
            friction_given=friction_given(options),
            velocity_chosen=not config.velocity_auto,
            rows=result.stack.summary.row_selection,
        )
    )
    for warning in rank_warnings(result.model_file):
        warn(warning)
    if iv is not None:
        rec = result.model_file.estimation.iv
        assert rec is not None
        info(
            f"estimator iv: {rec.iterations} simulation(s), relative change "
            + " → ".join(f"{c:.2g}" for c in rec.relative_changes)
            + ("" if rec.converged else " (not converged: the last iterate is kept)")
        )
    info(summary_line(result.model_file))
    if result.model_file.drive_gains is not None:
        info(drive_gain_line(result.model_file.drive_gains))
    if result.model_file.consistent is not None:
        for line in physical_lines(result.model_file.consistent):
            info(line)
    for note in result.notes:
        info(f"identify: {note}")
    for v in result.model_file.validation:
        worst = max(v.per_joint, key=lambda r: r.rel_rms)
        info(
            f"validation on {v.log}: overall relative error {100 * v.relative_error:.3g} %, "
            f"worst joint {worst.joint} {100 * worst.rel_rms:.3g} %"
        )
    info(f"wrote {', '.join(str(p) for p in result.outputs.values())}")
    if as_json:
        summary = model_summary(result.model_file)
        summary["outputs"] = {k: str(v) for k, v in result.outputs.items()}
        summary.update(consistency_summary(result.model_file))
        if result.model_file.validation:
            summary["validation"] = [v.to_dict() for v in result.model_file.validation]
        echo_json(summary)
    fail_gates(model_gate_failures(result.model_file, options["max_cond"], options["max_rel_std"]))


def run_identify(
    robot: Path, logs: tuple[Path, ...], outdir: Path, seed: int, options: dict[str, Any]
) -> tuple[IdentifyResult, DifferentiationConfig, IdentifyConfig]:
    """The identification the command's parsed options ask for (also `dynid.identify`'s)."""
    from dynid.pipeline.estimation.estimate import Weighting
    from dynid.pipeline.stages.identify import IdentifyConfig
    from dynid.pipeline.stages.identify import identify as run

    ingest = ingest_config_from_options(options)
    diff = differentiate_config_from_options(options, allow_cv=True)
    reg = regressor_options_from(options)
    iv = iv_config_from_options(options, reg.coulomb_eps)
    model = load_robot(robot)
    config = IdentifyConfig(
        options=reg,
        weighting=Weighting(options["weighting"]),
        seed=seed,
        allow_rank_deficient=options["allow_rank_deficient"],
        velocity_auto=options.get("velocity_source") is None,
        consistent=options["consistent"],
        max_misfit_sigma=options["max_misfit"],
        drive_gains=drive_gain_config_from_options(options),
        states=options.get("states") or "auto",
        rows=row_selection_from(options),
        validate_logs=tuple(options.get("validate_logs") or ()),
        iv=iv,
        cutoff_rule=cutoff_rule_from_options(options),
        effort_check=options["effort_check"],
    )
    result = run(model, robot, list(logs), outdir, ingest=ingest, differentiation=diff, config=config)
    return result, diff, config
