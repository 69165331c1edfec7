"""`dynid solve`: OLS then WLS on a regressor .npz; write model.json."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    config_option,
    echo_json,
    fail_gates,
    info,
    json_option,
    output_option,
    solve_options,
    warn,
)


@click.command(
    epilog="""\b
Example:
  dynid solve reg.npz -o model.json --weighting joint --max-cond 500 --json
  dynid solve run1.npz run2.npz run3.npz -o model.json
"""
)
@click.argument(
    "stacks",
    nargs=-1,
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    metavar="REG.npz...",
)
@output_option("Output model.json (written atomically).")
@config_option
@solve_options
@json_option
def solve(stacks: tuple[Path, ...], output: Path, as_json: bool, **options: Any) -> None:
    """Weighted least squares on regressor .npz file(s): base parameters, %σ, conditioning → MODEL.json.

    Several files (one per log, of the same robot file and regressor options) are merged
    exactly: the estimate equals that of one stack of all their data.

    OLS by pseudo-inverse, then (default) WLS with per-joint weights from the OLS residuals;
    covariance, σ and %σ of each base parameter, condition numbers, residuals per joint. The
    model is written even when a quality gate fails (exit status 3).
    """
    from dynid.pipeline.estimation.estimate import Weighting
    from dynid.pipeline.estimation.summary import (
        model_gate_failures,
        model_summary,
        rank_warnings,
        summary_line,
    )
    from dynid.pipeline.stages.identify import solve_stack_file

    model_file = solve_stack_file(
        list(stacks),
        output,
        weighting=Weighting(options["weighting"]),
        allow_rank_deficient=options["allow_rank_deficient"],
    )
    for warning in rank_warnings(model_file):
        warn(warning)
    info(summary_line(model_file))
    if as_json:
        echo_json(model_summary(model_file))
    fail_gates(model_gate_failures(model_file, options["max_cond"], options["max_rel_std"]))
