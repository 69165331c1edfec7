"""`dynid batch`: logs → one regressor stack each (optionally on a Dask cluster) → merged → model.json."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    GroupedCommand,
    config_option,
    cutoff_rule_from_options,
    differentiate_config_from_options,
    differentiate_options,
    echo_json,
    fail_gates,
    info,
    ingest_config_from_options,
    ingest_options,
    json_option,
    min_speed_option,
    regressor_options,
    regressor_options_from,
    robot_argument,
    row_selection_from,
    seed_option,
    solve_options,
    warn,
)


@click.command(
    cls=GroupedCommand,
    epilog="""\b
Examples:
  dynid batch ur5.urdf runs/*.mcap -o fleet/                     # in this process
  dynid batch ur5.urdf runs/*.mcap -o fleet/ --scheduler local --workers 4
  dynid batch ur5.urdf /shared/runs/*.mcap -o fleet/ --scheduler tcp://10.0.0.5:8786

\b
A cluster: `dask scheduler` on one machine (it prints tcp://HOST:8786), `dask worker
tcp://HOST:8786` on each of the others, with dynid installed and ROBOT and the logs at the same
paths on every machine (a shared file system); then pass --scheduler tcp://HOST:8786. A
scheduler runs whatever its clients send (Dask's trust model): point --scheduler at your own
cluster only. A worker that dies mid-task is replaced and its task retried; a scheduler lost
mid-batch ends it (exit 1) with OUTDIR as it was.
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
    help="Output folder (created): NNN_<log>.npz per log, merged.npz, model.json.",
)
@click.option(
    "--scheduler",
    default="serial",
    show_default=True,
    metavar="serial|local|ADDRESS",
    help="serial: this process; local: a Dask cluster of --workers processes on this machine "
    "(loopback only); ADDRESS: a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (extra dynid[dask]).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=2,
    show_default=True,
    help="Processes of --scheduler local.",
)
@click.option(
    "--keep-going",
    is_flag=True,
    help="A log that fails is listed (stderr, --json) and left out; the others are merged and solved.",
)
@config_option
@ingest_options
@differentiate_options
@regressor_options
@min_speed_option
@solve_options
@seed_option
@json_option
def batch(
    robot: Path,
    logs: tuple[Path, ...],
    outdir: Path,
    scheduler: str,
    workers: int,
    keep_going: bool,
    seed: int,
    as_json: bool,
    **options: Any,
) -> None:
    """Reduce each LOG of ROBOT to its regressor stack, merge them exactly and solve once.

    Each LOG goes ingest → differentiate → regressor on its own (a task on the cluster); the
    per-joint R factors are merged pairwise (associative: the estimate equals one stack of all
    the data) and solved as `dynid solve` does. The same settings as `identify`.
    """
    from dynid.pipeline.estimation.estimate import Weighting
    from dynid.pipeline.estimation.summary import (
        model_gate_failures,
        model_summary,
        rank_warnings,
        summary_line,
    )
    from dynid.pipeline.stages.batch import BatchConfig
    from dynid.pipeline.stages.batch import batch as run

    config = BatchConfig(
        options=regressor_options_from(options),
        ingest=ingest_config_from_options(options),
        differentiation=differentiate_config_from_options(options, allow_cv=True),
        cutoff_rule=cutoff_rule_from_options(options),
        seed=seed,
        velocity_auto=options.get("velocity_source") is None,
        weighting=Weighting(options["weighting"]),
        allow_rank_deficient=options["allow_rank_deficient"],
        rows=row_selection_from(options),
    )
    result = run(
        robot, list(logs), outdir, config, scheduler=scheduler, workers=workers, keep_going=keep_going
    )
    for failure in result.failed:
        warn(f"left out {failure.line()}")
    for warning in rank_warnings(result.model_file):
        warn(warning)
    info(summary_line(result.model_file))
    info(f"wrote {len(result.stacks)} stacks, {result.merged} and {result.model} ({result.scheduler})")
    if as_json:
        summary = model_summary(result.model_file)
        summary["outputs"] = {
            "stacks": [str(p) for p in result.stacks],
            "merged": str(result.merged),
            "model": str(result.model),
        }
        summary["failed"] = [{"log": f.log, "reason": f.reason} for f in result.failed]
        echo_json(summary)
    fail_gates(model_gate_failures(result.model_file, options["max_cond"], options["max_rel_std"]))
