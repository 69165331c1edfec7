"""The whole identification chain, and the file-to-file stages the commands call.

``identify``: log (CSV or MCAP/rosbag2) → ingest → differentiate → regressor stack → OLS/WLS →
model.json, report.md, report.html, states.csv. The log is streamed piece by piece through
ingest, differentiation and the stack (whose memory does not depend on the log's length), and
the states are appended to states.csv as they come, so an hour-long 1 kHz log runs in flat
memory.

Defaults (chosen for real logs; printed by the command):

- friction viscous + Coulomb sign(q̇) + offset per joint: sensor and current offsets are the rule,
  and an offset column costs one parameter per joint;
- armature (rotor inertia) on: motor-side torques (currents, commanded torques) contain it. With
  link-side torque sensors (KUKA LWR/iiwa, Franka τ_J) it is physically absent; the estimate then
  shows it near zero with a large %σ, and `--no-armature` removes it;
- WLS with per-joint weights from the OLS residuals (Gautier);
- Butterworth cutoffs per joint from the spectrum of q (`dynid.pipeline.signal.cutoff`);
- per joint equation, only the rows with |q̇_j| ≥ 0.05 rad/s (`dynid.pipeline.estimation.rows`):
  near velocity reversals the sign(q̇) of an estimated velocity is unreliable;
- base parameters decided at random states seeded by `seed` (default 0): deterministic.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.consistent import MAX_MISFIT_SIGMA
from dynid.pipeline.estimation.drive_gains import DriveGainConfig, identify_drive_gains
from dynid.pipeline.estimation.estimate import DATA_RTOL, Estimate, Weighting, solve
from dynid.pipeline.estimation.merge import merge_stacks
from dynid.pipeline.estimation.model_file import (
    ModelFile,
    build_model_file,
    differentiation_entry,
    file_sha256,
    write_model,
)
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import Stack, StackBuilder, read_stack, stack_chunks
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.files import open_log_writer
from dynid.pipeline.logs.info import SegmentFinder
from dynid.pipeline.logs.ingest import iter_log_chunks
from dynid.pipeline.logs.log import Log, LogStream, states_time_origin_ns
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.report.render import write_report
from dynid.pipeline.signal.differentiate import (
    DifferentiationConfig,
    DifferentiationStream,
    differentiate_stream,
)
from dynid.pipeline.stages.physical import make_physical

logger = logging.getLogger("dynid.identify")


@dataclass(frozen=True, kw_only=True)
class IdentifyConfig:
    """Settings of the estimation part of `identify`.

    options : regressor drive columns
    weighting : OLS or Gautier's per-joint WLS
    seed : seed of the random states of the structural base-parameter analysis
    data_rtol : relative tolerance of the data-rank check
    allow_rank_deficient : estimate only the excited base parameters instead of failing
    chunk_rows : samples per piece read from the log
    velocity_auto : when True, q̇ comes from the log's velocities whenever the (first) log has
        them, else from the positions (the differentiation config's `velocity` is overridden)
    consistent : also find physically consistent standard parameters (`stages.physical`),
        refusing when they miss the estimate by more than `max_misfit_sigma` σ
    drive_gains : a `DriveGainConfig` to identify current-to-torque gains from the logs (currents)
        and a loaded log first (`estimation.drive_gains`), or None
    states : where the state file goes: a path (``.csv`` or ``.parquet``), ``"none"`` (not
        written), or ``"auto"``: ``OUTDIR/states.csv`` unless the states exceed
        `STATES_AUTO_MAX_SAMPLES` samples, in which case the file is dropped (a note says so):
        an hour of 1 kHz states is about 2 GB of CSV nobody asked for
    rows : which rows enter each joint's equations (None: all)
    validate_logs : logs (of the same robot, not fitted) the model is validated on; their per-joint
        errors go into model.json (metrics.validation) and the report
    iv : an `stages.iv.IVConfig` to refine the (W)LS estimate by IDIM-IV, or None (least squares)
    """

    options: RegressorOptions
    weighting: Weighting = Weighting.JOINT
    seed: int = 0
    data_rtol: float = DATA_RTOL
    allow_rank_deficient: bool = False
    chunk_rows: int = 100_000
    velocity_auto: bool = False
    consistent: bool = False
    max_misfit_sigma: float = MAX_MISFIT_SIGMA
    drive_gains: DriveGainConfig | None = None
    states: str | Path = "auto"
    rows: RowSelection | None = field(default_factory=RowSelection)
    validate_logs: tuple[Path, ...] = ()
    iv: Any = None


STATES_AUTO_MAX_SAMPLES = 600_000
"""`states="auto"` keeps OUTDIR/states.csv up to this many samples (10 min at 1 kHz, ~150 MB)."""


@dataclass(frozen=True)
class IdentifyResult:
    """What `identify` produced: the model (as written), the stack and the estimate."""

    model_file: ModelFile
    stack: Stack
    estimate: Estimate
    outputs: dict[str, Path]
    differentiation: DifferentiationConfig | None = None
    notes: tuple[str, ...] = ()


def robot_record(model: RobotModel, robot_path: str | Path) -> dict[str, str]:
    """{path, name, sha256} of the robot file, for the stack and model.json."""
    path = Path(robot_path)
    return {"path": str(path), "name": model.name, "sha256": file_sha256(path) if path.is_file() else ""}


# --------------------------------------------------------------------------- states CSV, streamed


# --------------------------------------------------------------------------- stages


def stack_states_file(
    model: RobotModel,
    robot_path: str | Path,
    states_path: str | Path,
    options: RegressorOptions,
    *,
    seed: int = 0,
    chunk_rows: int = 100_000,
    rows: RowSelection | None = None,
) -> Stack:
    """The `regressor` stage: stack a canonical state CSV, streamed (rows: see `StackBuilder`)."""
    stream = iter_log_chunks(
        states_path,
        model.joint_names,
        IngestConfig(),
        chunk_rows=chunk_rows,
        revolute=model.revolute_mask,
        limits=position_limits(model),
        require_effort=True,
    )
    stack = stack_chunks(model, stream, options, rng=np.random.default_rng(seed), rows=rows)
    summary = dict(stack.summary)
    summary["robot"] = robot_record(model, robot_path)
    summary["seed"] = seed
    return _with_summary(stack, summary)


def _with_summary(stack: Stack, summary: dict[str, object]) -> Stack:
    return replace(stack, summary=summary)


def model_of_stack(
    stack: Stack,
    label: str,
    *,
    weighting: Weighting = Weighting.JOINT,
    allow_rank_deficient: bool = False,
    data_rtol: float = DATA_RTOL,
) -> ModelFile:
    """Estimate on a stack and assemble its model.json content (nothing is written).

    label : where the stack came from (its file names), for the model's source.
    """
    source = str(stack.summary.get("source") or "")
    estimate = solve(
        stack,
        weighting=weighting,
        data_rtol=data_rtol,
        allow_rank_deficient=allow_rank_deficient,
        source=f"{label} (stacked from {source})" if source else label,
    )
    robot = stack.summary.get("robot") or {}
    if not isinstance(robot, dict):
        raise ModelFileError("robot record is not an object", path=label)
    states = stack.summary.get("states") or {}
    model_file = build_model_file(
        robot_path=str(robot.get("path", "")),
        robot_name=str(robot.get("name", "")),
        stack=stack,
        estimate=estimate,
        differentiation=differentiation_entry(
            states.get("differentiate") if isinstance(states, dict) else None
        ),
        ingest=None,
    )
    if robot.get("sha256") and model_file.robot_sha256 != robot.get("sha256"):
        logger.warning("the robot file %s changed since the regressor was built", robot.get("path"))
        model_file = replace(model_file, robot_sha256=str(robot.get("sha256")))
    return model_file


def solve_stack_file(
    stack_path: str | Path | Sequence[str | Path],
    output: str | Path,
    *,
    weighting: Weighting = Weighting.JOINT,
    allow_rank_deficient: bool = False,
    data_rtol: float = DATA_RTOL,
) -> ModelFile:
    """The `solve` stage: read regressor .npz file(s), estimate, write model.json; returns the model.

    Several files (one per log, e.g. from `dynid regressor` run in parallel) are merged into the
    stack of all their data (`dynid.pipeline.estimation.merge`); mismatched files are refused.
    """
    paths = [stack_path] if isinstance(stack_path, str | Path) else list(stack_path)
    stack = merge_stacks([read_stack(p) for p in paths], paths)
    model_file = model_of_stack(
        stack,
        ", ".join(str(p) for p in paths),
        weighting=weighting,
        allow_rank_deficient=allow_rank_deficient,
        data_rtol=data_rtol,
    )
    write_model(output, model_file)
    return model_file


class _Segments:
    """Shift the pieces of several logs onto one increasing time axis.

    Log k + 1 starts one grid period after log k ended, so the states of several logs form one
    canonical state file and one stack. Each log keeps its own differentiation (edge
    transients are trimmed per log, never filtered across the junction).
    """

    def __init__(self) -> None:
        self.offset_ns = 0
        self.last_ns: int | None = None
        self.period_ns = 0

    def shift(self, piece: Log, first_of_log: bool) -> Log:
        if first_of_log:
            self.offset_ns = (
                0 if self.last_ns is None else self.last_ns + max(self.period_ns, 1) - int(piece.t_ns[0])
            )
        if piece.n_samples > 1:
            self.period_ns = int(piece.t_ns[1] - piece.t_ns[0])
        shifted = piece if self.offset_ns == 0 else piece.replace(t_ns=piece.t_ns + self.offset_ns)
        self.last_ns = int(shifted.t_ns[-1])
        return shifted


def choose_velocity_source(
    differentiation: DifferentiationConfig, first: Log, *, auto: bool
) -> DifferentiationConfig:
    """Where q̇ comes from: with `auto` (neither an option nor the config chose), the log's own
    velocities when its first piece has them (filtered like τ), else the positions; otherwise
    `differentiation` as given."""
    if not auto:
        return differentiation
    return replace(differentiation, velocity="logged" if first.velocity is not None else "differentiate")


def _states_of_log(
    model: RobotModel,
    path: Path,
    ingest: IngestConfig,
    differentiation: DifferentiationConfig,
    chunk_rows: int,
    *,
    velocity_auto: bool = False,
    finder: SegmentFinder | None = None,
) -> tuple[Iterator[Log], LogStream, DifferentiationStream]:
    """(state pieces, ingest stream, differentiation stream) of one raw log, streamed.

    With `velocity_auto`, the velocity source is chosen from the log's first piece
    (`choose_velocity_source`); the stream's `config` is the one used. The raw pieces also go
    through `finder` (static / saturated segments, for the report).
    """
    raw = iter_log_chunks(
        path,
        model.joint_names,
        ingest,
        chunk_rows=chunk_rows,
        revolute=model.revolute_mask,
        limits=position_limits(model),
        require_effort=True,
    )
    pieces: Iterator[Log] = iter(raw)
    if finder is not None:
        pieces = (_tap(finder, piece) for piece in pieces)
    if velocity_auto:
        first = next((p for p in pieces if p.n_samples), None)
        if first is not None:
            differentiation = choose_velocity_source(differentiation, first, auto=True)
            pieces = itertools.chain([first], pieces)
    states = differentiate_stream(pieces, differentiation, continuous=model, path=path)
    return iter(states), raw, states


def _iv_estimate(
    model: RobotModel,
    stack: Stack,
    estimate: Estimate,
    logs: list[Path],
    ingest: IngestConfig,
    differentiation: DifferentiationConfig,
    records: list[dict[str, Any]],
    config: IdentifyConfig,
) -> tuple[Estimate, Any]:
    """`stages.iv.refine_iv` on the one log, its states re-made exactly as the fit's."""
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.stages.iv import refine_iv

    if len(logs) != 1 or len(ingest.per_window()) != 1:
        raise DynidError(
            "--estimator iv simulates one experiment: give one log and no --window",
            hint="Identify each log on its own, or use --estimator ls",
        )
    if differentiation.periods > 1:
        raise DynidError(
            "--estimator iv does not combine with --periods", hint="Drop --periods, or use --estimator ls"
        )
    entry = _replayable(differentiation_entry(records[0]["differentiate"]), records)
    assert entry is not None
    # The simulated log has no velocity channel: its q̇ always comes from its positions.
    replay = replace(DifferentiationConfig.from_dict(entry["config"]), velocity="differentiate")
    return refine_iv(
        model,
        stack,
        estimate,
        lambda: _states_of_log(model, Path(logs[0]), ingest, differentiation, config.chunk_rows)[0],
        replay,
        config.iv,
        rows=config.rows,
    )


def _tap(finder: SegmentFinder, piece: Log) -> Log:
    finder.add(piece)
    return piece


def _replayable(entry: dict[str, Any] | None, records: list[dict[str, Any]]) -> dict[str, Any] | None:
    """model.json's differentiation entry with the settings `predict` replays: automatic cutoffs
    become the ones chosen.

    A prediction must see the filters of the fit, not cutoffs re-chosen on another log. With
    several logs, each joint keeps the highest cutoff chosen on any of them (the widest band
    the data showed).
    """
    if entry is None:
        return None
    config = dict(entry["config"])
    chosen = [dict(r["differentiate"]).get("joint_cutoffs_hz") for r in records]
    chosen = [c for c in chosen if c]
    if chosen and config.get("cutoff_hz") is None and config.get("joint_cutoffs_hz") is None:
        config["joint_cutoffs_hz"] = [float(v) for v in np.max(np.array(chosen, dtype=float), axis=0)]
    return {**entry, "config": config}


def _with_validation(
    model: RobotModel, model_file: ModelFile, logs: tuple[Path, ...], ingest: IngestConfig, model_path: Path
) -> ModelFile:
    """The model with the per-joint errors on each validation log in metrics["validation"].

    The logs are differentiated as the fit was (`Derivatives.AUTO`), so measured and predicted
    torques see the processing of the fit (a states file is used as it is).
    """
    from dynid.pipeline.stages.predict import Derivatives, validate

    records = []
    for path in logs:
        result = validate(
            model, model_file, path, ingest, derivatives=Derivatives.AUTO, model_path=model_path
        )
        e = result.errors
        records.append(
            {
                "log": str(path),
                "n_samples": e.n_samples,
                "relative_error": e.relative_error,
                "per_joint": e.table(),
            }
        )
    return replace(model_file, metrics={**model_file.metrics, "validation": records})


def identify(
    model: RobotModel,
    robot_path: str | Path,
    logs: list[Path],
    outdir: str | Path,
    *,
    ingest: IngestConfig,
    differentiation: DifferentiationConfig,
    config: IdentifyConfig,
) -> IdentifyResult:
    """Run ingest → differentiate → regressor → solve → report and write OUTDIR's four files.

    Parameters
    ----------
    model : RobotModel
    robot_path : the robot file (its path and SHA-256 go into model.json)
    logs : one or more raw logs (CSV, MCAP, rosbag2) of the same robot; several logs are
        differentiated separately and stacked together
    outdir : folder for model.json, report.md, report.html, states.csv (+ states.csv.json)
    ingest : IngestConfig
    differentiation : DifferentiationConfig
    config : IdentifyConfig

    Returns
    -------
    IdentifyResult

    Raises
    ------
    DynidError
        Any stage's error; no output file is written (earlier outputs are left as they were).
    """
    gains = None
    if config.drive_gains is not None:

        def states_of(path: Path, current: IngestConfig) -> Iterator[Log]:
            # The logs' states exactly as identify makes them (velocity source included).
            return _states_of_log(
                model, path, current, differentiation, config.chunk_rows, velocity_auto=config.velocity_auto
            )[0]

        gains = identify_drive_gains(
            model,
            list(logs),
            config.drive_gains,
            ingest=ingest,
            states_of=states_of,
            options=config.options,
            seed=config.seed,
        )
        ingest = replace(ingest, torque_constants=tuple(float(k) for k in gains.gains))
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    outputs = {
        "model": outdir / "model.json",
        "report_md": outdir / "report.md",
        "report_html": outdir / "report.html",
    }
    states_choice = str(config.states)
    states_path = (
        None
        if states_choice == "none"
        else (outdir / "states.csv" if states_choice == "auto" else Path(states_choice))
    )
    # The one stack builder (`estimation.stack`), fed here piece by piece because the same
    # pieces also go to states.csv.
    base = find_base_parameters(model, config.options, rng=np.random.default_rng(config.seed))
    builder = StackBuilder(model, config.options, base, rows=config.rows)
    signals = ("position", "velocity", "acceleration", "effort")
    writer = None if states_path is None else open_log_writer(states_path, model.joint_names, signals)
    segments = _Segments()
    records: list[dict[str, Any]] = []
    states_note = None
    try:
        for path in logs:
            # Each time window is a segment of its own, like a log (never filtered across).
            for segment in ingest.per_window():
                finder = SegmentFinder(model.joint_names)
                pieces, raw, states = _states_of_log(
                    model,
                    Path(path),
                    segment,
                    differentiation,
                    config.chunk_rows,
                    # The first log decides; the others are differentiated the same way.
                    velocity_auto=config.velocity_auto and not records,
                    finder=finder,
                )
                differentiation = states.config
                n_before = builder.n_samples
                first = True
                for piece in pieces:
                    if piece.n_samples == 0:
                        continue
                    piece = segments.shift(piece, first)
                    first = False
                    builder.add(piece)
                    if writer is not None:
                        # The file keeps the first log's time axis (later logs follow it, shifted).
                        writer.add(piece, t0_ns=states_time_origin_ns(states.meta))
                        if states_choice == "auto" and builder.n_samples > STATES_AUTO_MAX_SAMPLES:
                            writer.abort()
                            writer = None
                            states_note = (
                                f"states not written: more than {STATES_AUTO_MAX_SAMPLES} samples "
                                "(pass --states PATH to write them)"
                            )
                record: dict[str, Any] = {
                    "path": str(path),
                    "n_samples": builder.n_samples - n_before,
                    "ingest": raw.meta.get("ingest", raw.meta),
                    "differentiate": states.meta.get("differentiate", {}),
                }
                if segment.window or segment.window_abs:
                    record["window"] = (segment.window + segment.window_abs)[0]
                finder.finish()
                record["segments"] = finder.summary()
                records.append(record)
        stack = builder.finish()
        summary = dict(stack.summary)
        summary["robot"] = robot_record(model, robot_path)
        summary["seed"] = config.seed
        summary["logs"] = records
        summary["states"] = {"differentiate": records[0]["differentiate"]} if records else {}
        stack = _with_summary(stack, summary)
        estimate = solve(
            stack,
            weighting=config.weighting,
            data_rtol=config.data_rtol,
            allow_rank_deficient=config.allow_rank_deficient,
            source=", ".join(str(p) for p in logs),
        )
        iv_record = None
        if config.iv is not None:
            estimate, iv_record = _iv_estimate(
                model, stack, estimate, logs, ingest, differentiation, records, config
            )
        model_file = build_model_file(
            robot_path=robot_path,
            robot_name=model.name,
            stack=stack,
            estimate=estimate,
            differentiation=_replayable(differentiation_entry(records[0]["differentiate"]), records),
            ingest=ingest.to_dict(),
        )
        if iv_record is not None:
            model_file = replace(
                model_file, estimate_info={**model_file.estimate_info, **iv_record.to_dict()}
            )
        if gains is not None:
            model_file = replace(model_file, drive_gains=gains.to_dict())
        if config.consistent:
            physical = make_physical(
                model, robot_path, model_file, stack=stack, max_misfit_sigma=config.max_misfit_sigma
            )
            model_file = physical.model_file
        if config.validate_logs:
            model_file = _with_validation(model, model_file, config.validate_logs, ingest, outputs["model"])
        if writer is not None:
            writer.commit(
                {
                    "source": ", ".join(str(p) for p in logs),
                    "logs": records,
                    "differentiate": records[0]["differentiate"] if records else {},
                    "effort_kind": "torque",
                }
            )
            assert states_path is not None
            outputs["states"] = states_path
    finally:
        if writer is not None:
            writer.abort()
    # model.json last: it stands for the whole folder (e.g. as a Make target).
    write_report(outputs["report_md"], model_file, "md")
    write_report(outputs["report_html"], model_file, "html")
    write_model(outputs["model"], model_file)
    notes = (states_note,) if states_note else ()
    return IdentifyResult(model_file, stack, estimate, outputs, differentiation, notes)
