"""`dynid solve`: OLS then WLS on a regressor .npz; write model.json.

Also home of the estimation options and quality gates shared with `identify`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from dynid.cli.options import echo_json, info, json_option, output_option


def solve_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Click options of the estimate: --weighting, --allow-rank-deficient, --max-cond, --max-rel-std."""
    func = click.option(
        "--max-rel-std",
        type=click.FloatRange(min=0, min_open=True),
        default=None,
        metavar="PCT",
        help="Quality gate: exit 3 if any base parameter's %σ exceeds PCT.",
    )(func)
    func = click.option(
        "--max-cond",
        type=click.FloatRange(min=1),
        default=None,
        help="Quality gate: exit 3 if the condition number of the column-scaled (weighted) base regressor "
        "exceeds this.",
    )(func)
    func = click.option(
        "--allow-rank-deficient",
        is_flag=True,
        help="Estimate only the base parameters the log excites (the others are reported, not estimated) "
        "instead of failing.",
    )(func)
    func = click.option(
        "--weighting",
        type=click.Choice(["joint", "none"]),
        default="joint",
        show_default=True,
        help="joint: WLS with per-joint weights 1/σᵢ from the OLS residuals (Gautier); none: OLS.",
    )(func)
    return func


def check_gates(model_file: Any, max_cond: float | None, max_rel_std: float | None) -> None:
    """Raise QualityGateFailed (exit 3) when a requested gate fails (the outputs are already written)."""
    from dynid.cli.main import QualityGateFailed

    failures = []
    cond = float(model_file.metrics.get("cond_scaled") or float("inf"))
    if max_cond is not None and not cond <= max_cond:
        failures.append(f"condition number {cond:.4g} (column-scaled) > --max-cond {max_cond:g}")
    rel = [float(v) for v in model_file.rel_std_pct]
    if max_rel_std is not None and rel:
        worst = max(range(len(rel)), key=lambda k: rel[k])
        if not rel[worst] <= max_rel_std:
            n_bad = sum(1 for v in rel if not v <= max_rel_std)
            failures.append(
                f"{n_bad} base parameter(s) with %σ > --max-rel-std {max_rel_std:g} "
                f"(worst {model_file.names[worst]}: {rel[worst]:.4g} %)"
            )
    if failures:
        raise QualityGateFailed("quality gate failed: " + "; ".join(failures))


def summary_json(model_file: Any) -> dict[str, Any]:
    """The --json summary of a model (identify and solve)."""
    m = model_file.metrics
    return {
        "n_samples": m.get("n_samples"),
        "n_columns": m.get("n_columns"),
        "rank": m.get("rank"),
        "data_rank": m.get("data_rank"),
        "cond": m.get("cond"),
        "cond_scaled": m.get("cond_scaled"),
        "sv_min": m.get("sv_min"),
        "relative_error": m.get("relative_error"),
        "weighting": model_file.weighting,
        "per_joint": [
            {"joint": r["joint"], "rms": r["rms"], "rel_rms": r["rel_rms"]} for r in m.get("per_joint", [])
        ],
        "parameters": [
            {
                "name": name,
                "value": float(model_file.values[k]),
                "std": float(model_file.std[k]),
                "rel_std_pct": float(model_file.rel_std_pct[k]),
                "flag": model_file.flags()[k],
            }
            for k, name in enumerate(model_file.names)
        ],
        "dropped": list(model_file.estimate_info.get("dropped", [])),
    }


def echo_summary(model_file: Any) -> None:
    """A short human summary on stderr (silenced by -q)."""
    m = model_file.metrics
    flags = model_file.flags()
    info(
        f"{len(model_file.names)} base parameters ({m.get('n_columns')} columns, "
        f"data rank {m.get('data_rank')}), "
        f"cond {m.get('cond_scaled'):.4g} (scaled), relative error {100 * m.get('relative_error'):.3g} %; "
        f"{flags.count('caution')} with 10 % < %σ ≤ 30 % (caution), "
        f"{flags.count('poor')} with %σ > 30 % (poor)"
    )


@click.command(
    epilog="""\b
Example:
  dynid solve reg.npz -o model.json --weighting joint --max-cond 500 --json
"""
)
@click.argument("stack", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="REG.npz")
@output_option("Output model.json (written atomically).")
@solve_options
@json_option
def solve(
    stack: Path,
    output: Path,
    weighting: str,
    allow_rank_deficient: bool,
    max_cond: float | None,
    max_rel_std: float | None,
    as_json: bool,
) -> None:
    """Weighted least squares on a regressor .npz: base parameters, %σ, conditioning → MODEL.json.

    OLS by pseudo-inverse, then (default) WLS with per-joint weights from the OLS residuals;
    covariance, σ and %σ of each base parameter, condition numbers, residuals per joint. The
    model is written even when a quality gate fails (exit status 3).
    """
    from dynid.pipeline.estimation.estimate import Weighting
    from dynid.pipeline.stages.identify import solve_stack_file

    model_file = solve_stack_file(
        stack, output, weighting=Weighting(weighting), allow_rank_deficient=allow_rank_deficient
    )
    for reason in model_file.estimate_info.get("data_rank_reasons", []):
        click.echo(f"warning: {reason}: estimated the other {len(model_file.names)} only", err=True)
    echo_summary(model_file)
    if as_json:
        echo_json(summary_json(model_file))
    check_gates(model_file, max_cond, max_rel_std)
