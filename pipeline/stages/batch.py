"""`batch`: many logs of one robot, mapped ingest → differentiate → regressor, reduced by merging stacks.

Each log is reduced to its `Stack` on its own (in this process, or as a task on a Dask
cluster), so the logs of a fleet never meet in one memory; the stacks are then merged pairwise
(`dynid.pipeline.estimation.merge`, associative) in log order in this process (they are
gathered anyway, to be written), and the merged stack is solved once. The estimate equals that
of one `identify` of all the logs (each log differentiated on its own, as `identify` does).

Dask's distributed scheduler (the ``dynid[dask]`` extra) is imported only when a cluster is
asked for; ``serial`` needs nothing beyond dynid.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator, Sequence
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
    """What `batch` wrote: one .npz per log, the merged .npz, model.json; and the model.

    failed : the logs left out (`keep_going`), each with its reason.
    """

    stacks: list[Path]
    merged: Path
    model: Path
    model_file: ModelFile
    scheduler: str
    failed: list[LogFailure] = field(default_factory=list)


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
                if builder.n_samples == n_before:
                    builder.set_filter_smear(segment.filter_smear_s(model.n_dof))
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


@dataclass(frozen=True)
class LogFailure:
    """A log whose stack could not be made: its path and the one-line reason."""

    log: str
    reason: str

    def line(self) -> str:
        """The message naming the log."""
        return f"{self.log}: {self.reason}"


def _stack_or_failure(robot_path: str, log_path: str, config: BatchConfig) -> Stack | LogFailure:
    """`log_stack`, with a failure returned as data (a task's failure must name its log, and
    `--keep-going` must go on with the other logs whatever the failure)."""
    try:
        return log_stack(robot_path, log_path, config)
    except DynidError as exc:
        return LogFailure(log_path, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except Exception as exc:  # any failure of one log is reported, naming it
        return LogFailure(log_path, f"{type(exc).__name__}: {exc}".splitlines()[0])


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


def _map_serial(
    robot: str, logs: list[str], config: BatchConfig, keep_going: bool
) -> list[Stack | LogFailure]:
    results: list[Stack | LogFailure] = []
    for log in logs:
        results.append(_stack_or_failure(robot, log, config))
        if isinstance(results[-1], LogFailure) and not keep_going:
            break  # the first failure ends the batch
    return results


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Silence logging while distributed runs: a lost worker or scheduler is reported here, in
    one line, not as the dozens of tracebacks distributed logs on the way (from its own loggers,
    whose levels its configuration sets, and from its event loop's thread: hence process-wide)."""
    previous = logging.root.manager.disable
    logging.disable(logging.CRITICAL)
    try:
        yield
    finally:
        logging.disable(previous)


def _client(scheduler: str, workers: int) -> tuple[Any, Any]:
    """A Dask client (and the local cluster it owns, or None) for `scheduler`."""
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
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout="5s"), None
    except OSError as exc:
        raise DynidError(
            f"cannot reach the Dask scheduler at {scheduler}: {exc}",
            hint="Start one with `dask scheduler` and workers with `dask worker ADDRESS`, "
            "or use --scheduler local",
        ) from None


def _gathered(client: Any, future: Any, log: str) -> Stack | LogFailure:
    """One task's result; a task whose workers kept dying (Dask gave up retrying) is a failure."""
    from distributed import KilledWorker

    try:
        result: Stack | LogFailure = client.gather(future)
        return result
    except KilledWorker:
        return LogFailure(log, "its worker process died each time Dask ran it (out of memory?)")


def _map_dask(
    robot: str, logs: list[str], config: BatchConfig, scheduler: str, workers: int
) -> list[Stack | LogFailure]:
    with _quiet_distributed():
        client, cluster = _client(scheduler, workers)
        try:
            # A worker that dies mid-task is replaced and its task retried by Dask.
            futures = client.map(
                _stack_or_failure, [robot] * len(logs), logs, [config] * len(logs), pure=False
            )
            return [_gathered(client, f, log) for f, log in zip(futures, logs, strict=True)]
        except DynidError:
            raise
        except Exception as exc:  # whatever distributed raises when its scheduler goes away
            raise DynidError(
                f"lost the Dask scheduler at {scheduler} during the batch ({type(exc).__name__}); "
                "nothing was written",
                hint="Check the scheduler, then run the batch again",
            ) from None
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=5)


def batch(
    robot_path: str | Path,
    logs: Sequence[str | Path],
    outdir: str | Path,
    config: BatchConfig,
    *,
    scheduler: str = "serial",
    workers: int = 2,
    keep_going: bool = False,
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
    keep_going : a log that fails is listed in `BatchResult.failed` and the others are merged
        and solved; False: the first failure (in log order) ends the batch

    A worker process that dies mid-task is replaced and its task run again (Dask's retries);
    the stacks are merged here, in log order, so the result is the serial one bit for bit.

    Raises
    ------
    DynidError
        A log that failed (naming it; without `keep_going`), every log failed, a scheduler
        that is unreachable or lost during the batch, Dask not installed. OUTDIR is then as it was.
    """
    robot, names = str(robot_path), [str(p) for p in logs]
    config = _with_chosen_cutoffs(robot, names, config)
    if scheduler == "serial":
        results = _map_serial(robot, names, config, keep_going)
    else:
        results = _map_dask(robot, names, config, scheduler, workers)
    failed = [r for r in results if isinstance(r, LogFailure)]
    if failed and not keep_going:
        raise DynidError(f"log {failed[0].line()}", hint="Fix or leave out that log, or pass --keep-going")
    kept = [(name, r) for name, r in zip(names, results, strict=True) if not isinstance(r, LogFailure)]
    if not kept:
        raise DynidError(f"every log failed; the first: {failed[0].line()}", hint="Fix the logs")
    stacks = [stack for _, stack in kept]
    merged = _tree_reduce(list(stacks), _merge_pair)
    outdir = Path(outdir)
    width = max(3, len(str(len(names) - 1)))
    index = {name: k for k, name in enumerate(names)}
    paths = [outdir / f"{index[name]:0{width}d}_{Path(name).stem}.npz" for name, _ in kept]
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
    return BatchResult(paths, merged_path, model_path, model_file, scheduler, failed)
