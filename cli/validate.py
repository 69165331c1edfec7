"""`dynid validate`: per-joint torque errors of a model on a log it was not fitted on."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.ingest_options import ingest_config_from_options, ingest_options
from dynid.cli.options import echo_json, json_option, load_robot, robot_argument

derivatives_option = click.option(
    "--derivatives",
    type=click.Choice(["auto", "model", "log"]),
    default="auto",
    show_default=True,
    help="auto: a dynid state file as it is, any other log differentiated like identify did (settings "
    "in MODEL.json; τ filtered the same way as in the fit); model: always differentiate like identify; "
    "log: the log's own q̇, q̈.",
)


@click.command(
    epilog="""\b
Examples:
  dynid validate ur5.urdf out/model.json second_log.mcap
  dynid validate kuka_lwr4.urdf out/model.json measurements_1.csv --time t --position 'q{i}' \\
      --velocity 'dq{i}' --effort 'tau{i}' --derivatives model --json
"""
)
@robot_argument
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="MODEL.json")
@click.argument("log", type=click.Path(exists=True, path_type=Path), metavar="LOG")
@ingest_options
@derivatives_option
@click.option(
    "--max-rel-error",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="PCT",
    help="Quality gate: exit 3 if any joint's relative RMS error exceeds PCT.",
)
@json_option
def validate(
    robot: Path,
    model: Path,
    log: Path,
    derivatives: str,
    max_rel_error: float | None,
    as_json: bool,
    **options: Any,
) -> None:
    """Print the per-joint torque error table of MODEL.json on LOG (the report's table).

    Errors are τ_measured − τ_predicted; the relative RMS is the error's RMS over the measured
    torque's RMS.
    """
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.report.render import JOINT_ERROR_HEADER, joint_error_rows, text_table
    from dynid.pipeline.stages.predict import Derivatives, check_model_matches
    from dynid.pipeline.stages.predict import validate as run

    robot_model = load_robot(robot)
    mf = read_model(model)
    check_model_matches(robot_model, mf, robot, model)
    result = run(
        robot_model,
        mf,
        log,
        ingest_config_from_options(**options),
        derivatives=Derivatives("as-fit" if derivatives == "auto" else derivatives),
        model_path=model,
    )
    e = result.errors
    if as_json:
        echo_json(
            {
                "log": str(log),
                "n_samples": e.n_samples,
                "relative_error": e.relative_error,
                "states": result.states.get("derivatives"),
                "per_joint": e.table(),
            }
        )
    else:
        click.echo(text_table(JOINT_ERROR_HEADER, joint_error_rows(e)), nl=False)
        click.echo(
            f"overall relative error {100 * e.relative_error:.3g} % over {e.n_samples} samples "
            f"(states {result.states.get('derivatives')})"
        )
    if max_rel_error is not None:
        worst = max(range(len(e.rel_rms)), key=lambda k: float(e.rel_rms[k]))
        if not 100 * float(e.rel_rms[worst]) <= max_rel_error:
            from dynid.cli.main import QualityGateFailed

            raise QualityGateFailed(
                f"quality gate failed: {e.joint_names[worst]} relative RMS error "
                f"{100 * float(e.rel_rms[worst]):.4g} % > --max-rel-error {max_rel_error:g}"
            )
