"""`batch`: many logs of one robot, mapped ingest → differentiate → regressor, reduced by merging stacks.

Each log is reduced to its `Stack` on its own (in this process, or as a task on a Dask
cluster), so the logs of a fleet never meet in one memory; the stacks are then merged pairwise
(`dynid.pipeline.estimation.merge`, associative), on the cluster as a tree of tasks, and the
merged stack is solved once. The estimate equals that of one `identify` of all the logs
(each log differentiated on its own, as `identify` does).

Dask's distributed scheduler (the ``dynid[dask]`` extra) is imported only when a cluster is
asked for; ``serial`` needs nothing beyond dynid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import DATA_RTOL, Weighting
from dynid.pipeline.estimation.merge import merge_stacks
from dynid.pipeline.estimation.model_file import ModelFile, robot_record, write_model
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import Stack, StackBuilder, write_stack
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.stages.cutoffs import FitSettings, choose_fit_cutoffs
from dynid.pipeline.stages.identify import model_of_stack
from dynid.pipeline.stages.states import fit_recipe, log_states


@dataclass(frozen=True, kw_only=True)
class BatchConfig:
    """Settings of `batch` (everything a worker needs is in here, so it pickles to a cluster).

    options : regressor drive columns; seed : seed of the structural base parameters;
    ingest : IngestConfig; differentiation : DifferentiationConfig;
    velocity_auto : q̇ from each log's velocities when it has them (as `identify`);
    chunk_rows : samples per piece read; weighting, data_rtol, allow_rank_deficient : the solve;
    rows : which rows enter each joint's equations (as `identify`; None: all);
    cutoff_rule : "cv" (cross-validation on the logs, before the tasks: `stages.cutoffs`) or
        "spectrum" (each task's logs choose their own), when no cutoff is given.
    """

    options: RegressorOptions
    ingest: IngestConfig
    differentiation: DifferentiationConfig
    seed: int = 0
    velocity_auto: bool = False
    chunk_rows: int = 100_000
    weighting: Weighting = Weighting.JOINT
    data_rtol: float = DATA_RTOL
    allow_rank_deficient: bool = False
    rows: RowSelection | None = field(default_factory=RowSelection)
    cutoff_rule: str = "cv"


@dataclass(frozen=True)
class BatchResult:
    """What `batch` wrote: one .npz per log, the merged .npz, model.json; and the model."""

    stacks: list[Path]
    merged: Path
    model: Path
    model_file: ModelFile
    scheduler: str


def log_stack(robot_path: str, log_path: str, config: BatchConfig) -> Stack:
    """ingest → differentiate → regressor stack of one raw log (a task: plain arguments in)."""
    model = load_robot(robot_path)
    recipe = fit_recipe(
        config.differentiation, chunk_rows=config.chunk_rows, velocity_auto=config.velocity_auto
    )
    base = find_base_parameters(model, config.options, rng=np.random.default_rng(config.seed))
    builder = StackBuilder(model, config.options, base, rows=config.rows)
    entries = []
    for segment in log_states(model, log_path, config.ingest, recipe):
        n_before = builder.n_samples
        for piece in segment:
            if piece.n_samples:
                builder.add(piece)
        entries.append(segment.entry(builder.n_samples - n_before))
    stack = builder.finish()
    summary = replace(
        stack.summary, robot=robot_record(model.name, robot_path), seed=config.seed, logs=tuple(entries)
    )
    return replace(stack, summary=summary)


def _with_chosen_cutoffs(robot_path: str, logs: list[str], config: BatchConfig) -> BatchConfig:
    """The config with the cutoffs cross-validation chooses on the logs (`stages.cutoffs`), so
    every task differentiates with the same filters; as given when a cutoff or the spectrum rule
    was asked for."""
    if config.cutoff_rule != "cv":
        return config
    model = load_robot(robot_path)
    base = find_base_parameters(model, config.options, rng=np.random.default_rng(config.seed))
    fit = FitSettings(
        options=config.options,
        base=base,
        rows=config.rows,
        weighting=config.weighting is Weighting.JOINT,
        velocity_auto=config.velocity_auto,
        chunk_rows=config.chunk_rows,
    )
    chosen, _selection = choose_fit_cutoffs(
        model, [Path(p) for p in logs], config.ingest, config.differentiation, fit
    )
    return replace(config, differentiation=chosen)


def _merge_pair(a: Stack, b: Stack) -> Stack:
    return merge_stacks([a, b])


def _tree_reduce(items: list[Any], merge: Callable[[Any, Any], Any]) -> Any:
    """Pairwise reduction in log order, log₂(k) levels deep (a merge tree)."""
    while len(items) > 1:
        nxt = [merge(items[k], items[k + 1]) for k in range(0, len(items) - 1, 2)]
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _map_serial(robot: str, logs: list[str], config: BatchConfig) -> tuple[list[Stack], Stack]:
    stacks = [log_stack(robot, log, config) for log in logs]
    return stacks, _tree_reduce(list(stacks), _merge_pair)


def _map_dask(
    robot: str, logs: list[str], config: BatchConfig, scheduler: str, workers: int
) -> tuple[list[Stack], Stack]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise DynidError(
            "--scheduler local or ADDRESS needs Dask's distributed scheduler",
            hint="pip install 'dynid[dask]', or use --scheduler serial",
        ) from None
    if scheduler == "local":
        # Loopback only, no dashboard: a private cluster for this command.
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        client = Client(cluster)
    else:
        cluster = None
        try:
            client = Client(scheduler, timeout="5s")
        except OSError as exc:
            raise DynidError(
                f"cannot reach the Dask scheduler at {scheduler}: {exc}",
                hint="Start one with `dask scheduler` and workers with `dask worker ADDRESS`, "
                "or use --scheduler local",
            ) from None
    try:
        futures = client.map(log_stack, [robot] * len(logs), logs, [config] * len(logs), pure=False)
        merged = _tree_reduce(list(futures), lambda a, b: client.submit(_merge_pair, a, b, pure=False))
        stacks = client.gather(futures)
        return stacks, merged.result() if hasattr(merged, "result") else merged
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def batch(
    robot_path: str | Path,
    logs: Sequence[str | Path],
    outdir: str | Path,
    config: BatchConfig,
    *,
    scheduler: str = "serial",
    workers: int = 2,
) -> BatchResult:
    """Map ingest → differentiate → regressor over `logs`, merge, solve; write OUTDIR's files.

    Parameters
    ----------
    robot_path : the robot file (read by every worker: it must be at the same path there)
    logs : raw logs (CSV, MCAP, rosbag2); each becomes OUTDIR/<n>_<stem>.npz
    outdir : folder for the per-log stacks, merged.npz and model.json
    config : BatchConfig
    scheduler : "serial" (this process), "local" (a Dask LocalCluster of `workers` processes
        on this machine) or a Dask scheduler address such as tcp://10.0.0.5:8786
    workers : processes of the local cluster

    Raises
    ------
    DynidError
        A log's stage error (the first one, as raised by its task), an unreachable scheduler,
        Dask not installed.
    """
    robot, names = str(robot_path), [str(p) for p in logs]
    config = _with_chosen_cutoffs(robot, names, config)
    if scheduler == "serial":
        stacks, merged = _map_serial(robot, names, config)
    else:
        stacks, merged = _map_dask(robot, names, config, scheduler, workers)
    outdir = Path(outdir)
    width = max(3, len(str(len(stacks) - 1)))
    paths = [outdir / f"{k:0{width}d}_{Path(name).stem}.npz" for k, name in enumerate(names)]
    merged_path = outdir / "merged.npz"
    model_path = outdir / "model.json"
    # Estimate before writing anything: a failed solve leaves OUTDIR as it was.
    model_file = model_of_stack(
        merged,
        str(merged_path),
        weighting=config.weighting,
        allow_rank_deficient=config.allow_rank_deficient,
        data_rtol=config.data_rtol,
    )
    outdir.mkdir(parents=True, exist_ok=True)
    for path, stack in zip(paths, stacks, strict=True):
        write_stack(path, stack)
    write_stack(merged_path, merged)
    # model.json last: it stands for the whole folder (e.g. as a Make target).
    write_model(model_path, model_file)
    return BatchResult(paths, merged_path, model_path, model_file, scheduler)
