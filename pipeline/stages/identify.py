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
- per joint equation, only the rows with |q̇_j| ≥ 0.02 rad/s (`dynid.pipeline.estimation.rows`):
  near velocity reversals the sign(q̇) of an estimated velocity is unreliable;
- base parameters decided at random states seeded by `seed` (default 0): deterministic.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.consistent import MAX_MISFIT_SIGMA
from dynid.pipeline.estimation.drive_gains import DriveGainConfig, identify_drive_gains
from dynid.pipeline.estimation.effort_checks import SAMPLES_MAX, EffortSamples, verify_efforts
from dynid.pipeline.estimation.estimate import DATA_RTOL, Estimate, Weighting, solve
from dynid.pipeline.estimation.merge import merge_stacks
from dynid.pipeline.estimation.model_file import ModelFile, build_model_file, robot_record, write_model
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.sections import DriveGains, IVSummary, LogEntry, RobotRecord
from dynid.pipeline.estimation.stack import Stack, StackBuilder, read_stack, stack_chunks
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.files import open_log_writer
from dynid.pipeline.logs.ingest import iter_log_chunks
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.report.render import write_report
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.records import DifferentiationRecord, record_step_smear_s
from dynid.pipeline.stages.cutoffs import CROSS_VALIDATION, FitSettings, choose_fit_cutoffs
from dynid.pipeline.stages.physical import make_physical
from dynid.pipeline.stages.states import StatesRecipe, fit_recipe, log_states, state_pieces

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
    cutoff_rule : when no cutoff is given (Butterworth), "cv": per joint by cross-validation on
        held-out torque (`stages.cutoffs`), or "spectrum": where the spectrum of q meets its floor
    effort_check : refuse efforts that look gravity-compensated and warn about currents declared
        as torques (`estimation.effort_checks`)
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
    cutoff_rule: str = "cv"
    effort_check: bool = True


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
    pieces = iter(stream)
    first = next(pieces, None)
    chunks = pieces if first is None else itertools.chain([first], pieces)
    smear = None if first is None else _states_filter_smear(first, model.n_dof, states_path)
    stack = stack_chunks(
        model, chunks, options, rng=np.random.default_rng(seed), rows=rows, filter_smear_s=smear
    )
    summary = replace(stack.summary, robot=robot_record(model.name, robot_path), seed=seed)
    return replace(stack, summary=summary)


def _states_filter_smear(first: Log, n_joints: int, path: str | Path) -> np.ndarray | None:
    """The filters' step smear of a states file, from the differentiation its sidecar records
    (None when it records none: the states were not made by `dynid differentiate`)."""
    document = first.record.sections.get("differentiate")
    if not isinstance(document, Mapping):
        return None
    return record_step_smear_s(DifferentiationRecord.from_dict(document, source=str(path)), n_joints)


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
    source = stack.summary.source
    estimate = solve(
        stack,
        weighting=weighting,
        data_rtol=data_rtol,
        allow_rank_deficient=allow_rank_deficient,
        source=f"{label} (stacked from {source})" if source else label,
    )
    robot = stack.summary.robot or RobotRecord("", "", "")
    model_file = build_model_file(
        robot=robot_record(robot.name, robot.path),
        stack=stack,
        estimate=estimate,
        differentiation=replay_config(stack.summary.logs),
        ingest=None,
    )
    if robot.sha256 and model_file.robot_sha256 != robot.sha256:
        logger.warning("the robot file %s changed since the regressor was built", robot.path)
        model_file = replace(model_file, robot=robot)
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


class _StatesFile:
    """The fit's states.csv, streamed as the states come (see `IdentifyConfig.states`).

    With the choice "auto" the file is dropped, with a note, once the states exceed
    `STATES_AUTO_MAX_SAMPLES`; nothing is left behind unless `commit` is reached.
    """

    def __init__(self, path: Path | None, choice: str, joint_names: tuple[str, ...]) -> None:
        self.path = path
        self.auto = choice == "auto"
        signals = ("position", "velocity", "acceleration", "effort")
        self.writer = None if path is None else open_log_writer(path, joint_names, signals)
        self.note: str | None = None

    def add(self, piece: Log, t0_ns: int, n_samples: int) -> None:
        if self.writer is None:
            return
        # The file keeps the first log's time axis (later logs follow it, shifted).
        self.writer.add(piece, t0_ns=t0_ns)
        if self.auto and n_samples > STATES_AUTO_MAX_SAMPLES:
            self.abort()
            self.note = (
                f"states not written: more than {STATES_AUTO_MAX_SAMPLES} samples "
                "(pass --states PATH to write them)"
            )

    def commit(self, logs: list[Path], entries: list[LogEntry]) -> Path | None:
        """Put the file in place with its sidecar; its path, or None when it was not written."""
        if self.writer is None:
            return None
        documents = [e.to_dict() for e in entries]
        self.writer.commit(
            {
                "source": ", ".join(str(p) for p in logs),
                "logs": documents,
                "differentiate": documents[0]["differentiate"] if documents else {},
                "effort_kind": "torque",
            }
        )
        self.writer = None
        return self.path

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.abort()
            self.writer = None


def _stack_logs(
    model: RobotModel,
    logs: Sequence[Path],
    ingest: IngestConfig,
    recipe: StatesRecipe,
    builder: StackBuilder,
    states_file: _StatesFile,
    efforts: EffortSamples,
) -> tuple[list[LogEntry], DifferentiationConfig]:
    """Feed every log's states (each window a segment of its own) to the stack and the state
    file; the entries of the logs, and the differentiation the first one decided on."""
    shift = _Segments()
    entries: list[LogEntry] = []
    for path in logs:
        for segment in log_states(model, path, ingest, recipe):
            n_before = builder.n_samples
            first = True
            for piece in segment:
                if piece.n_samples == 0:
                    continue
                piece = shift.shift(piece, first)
                if first:
                    builder.set_filter_smear(segment.filter_smear_s(model.n_dof))
                first = False
                builder.add(piece)
                efforts.add(piece)
                states_file.add(piece, segment.t_origin_ns, builder.n_samples)
            entries.append(segment.entry(builder.n_samples - n_before))
            assert segment.config is not None
            # The first log decides the velocity source; the others are differentiated the same way.
            recipe = replace(recipe, differentiation=segment.config, velocity_auto=False)
    assert recipe.differentiation is not None
    return entries, recipe.differentiation


def _iv_estimate(
    model: RobotModel,
    stack: Stack,
    estimate: Estimate,
    logs: list[Path],
    ingest: IngestConfig,
    recipe: StatesRecipe,
    config: IdentifyConfig,
) -> tuple[Estimate, IVSummary]:
    """`stages.iv.refine_iv` on the one log, its states re-made exactly as the fit's."""
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.stages.iv import refine_iv

    if len(logs) != 1 or len(ingest.per_window()) != 1:
        raise DynidError(
            "--estimator iv simulates one experiment: give one log and no --window",
            hint="Identify each log on its own, or use --estimator ls",
        )
    assert recipe.differentiation is not None
    if recipe.differentiation.periods > 1:
        raise DynidError(
            "--estimator iv does not combine with --periods", hint="Drop --periods, or use --estimator ls"
        )
    fitted = replay_config(stack.summary.logs)
    assert fitted is not None
    # The simulated log has no velocity channel: its q̇ always comes from its positions.
    replay = replace(fitted, velocity="differentiate")
    estimate, result = refine_iv(
        model,
        stack,
        estimate,
        lambda: state_pieces(model, logs[0], ingest, recipe),
        replay,
        config.iv,
        rows=config.rows,
    )
    return estimate, IVSummary(result.iterations, tuple(result.changes), result.converged)


def replay_config(logs: Sequence[LogEntry]) -> DifferentiationConfig | None:
    """The differentiation `predict` replays for a model fitted on `logs`: the first log's
    settings with automatic cutoffs replaced by the ones chosen (None: ready-made states).

    A prediction must see the filters of the fit, not cutoffs re-chosen on another log. With
    several logs, each joint keeps the highest cutoff chosen on any of them (the widest band
    the data showed).
    """
    first = logs[0].differentiation if logs else None
    if first is None:
        return None
    config = first.config
    chosen = [g.differentiation.joint_cutoffs_hz for g in logs if g.differentiation is not None]
    chosen = [c for c in chosen if c]
    if chosen and config.cutoff_hz is None and config.joint_cutoffs_hz is None:
        widest = tuple(float(v) for v in np.max(np.array(chosen, dtype=float), axis=0))
        config = replace(config, joint_cutoffs_hz=widest)
    return config


def _with_validation(
    model: RobotModel, model_file: ModelFile, logs: tuple[Path, ...], ingest: IngestConfig, model_path: Path
) -> ModelFile:
    """The model with the per-joint errors on each validation log (`ModelFile.validation`).

    The logs are differentiated as the fit was (`Derivatives.AUTO`), so measured and predicted
    torques see the processing of the fit (a states file is used as it is).
    """
    from dynid.pipeline.stages.predict import Derivatives, validate

    records = []
    for path in logs:
        result = validate(
            model, model_file, path, ingest, derivatives=Derivatives.AUTO, model_path=model_path
        )
        records.append(result.entry(path))
    return replace(model_file, validation=tuple(records))


def _drive_gains(
    model: RobotModel, logs: list[Path], ingest: IngestConfig, recipe: StatesRecipe, config: IdentifyConfig
) -> DriveGains:
    """Current-to-torque gains from the logs and the loaded log, states made as the fit's."""
    assert config.drive_gains is not None

    def states_of(path: Path, current: IngestConfig) -> Iterator[Log]:
        return state_pieces(model, path, current, recipe)

    return identify_drive_gains(
        model,
        list(logs),
        config.drive_gains,
        ingest=ingest,
        states_of=states_of,
        options=config.options,
        seed=config.seed,
    )


def _outputs(outdir: Path, states: str | Path) -> tuple[dict[str, Path], Path | None]:
    """OUTDIR's files, and where the states go (None: not written)."""
    outputs = {
        "model": outdir / "model.json",
        "report_md": outdir / "report.md",
        "report_html": outdir / "report.html",
    }
    choice = str(states)
    states_path = None if choice == "none" else (outdir / "states.csv" if choice == "auto" else Path(choice))
    return outputs, states_path


def _fit(
    model: RobotModel,
    robot_path: str | Path,
    logs: list[Path],
    ingest: IngestConfig,
    recipe: StatesRecipe,
    config: IdentifyConfig,
    states_file: _StatesFile,
) -> tuple[Stack, Estimate, ModelFile, DifferentiationConfig]:
    """Stack the logs, solve, and assemble the model (IV refinement included)."""
    # The one stack builder (`estimation.stack`), fed here piece by piece because the same
    # pieces also go to states.csv.
    base = find_base_parameters(model, config.options, rng=np.random.default_rng(config.seed))
    selection = None
    if config.cutoff_rule == "cv":
        assert recipe.differentiation is not None
        fit = FitSettings(
            options=config.options,
            base=base,
            rows=config.rows,
            weighting=config.weighting is Weighting.JOINT,
            velocity_auto=recipe.velocity_auto,
            chunk_rows=config.chunk_rows,
        )
        chosen, selection = choose_fit_cutoffs(model, logs, ingest, recipe.differentiation, fit)
        recipe = replace(recipe, differentiation=chosen)
    builder = StackBuilder(model, config.options, base, rows=config.rows)
    efforts = EffortSamples(model.n_dof, capacity=SAMPLES_MAX if config.effort_check else 0)
    entries, differentiation = _stack_logs(model, logs, ingest, recipe, builder, states_file, efforts)
    if selection is not None:
        entries = [_cross_validated(e) for e in entries]
    stack = builder.finish()
    if config.effort_check:
        verify_efforts(model, efforts, config.rows, ", ".join(str(p) for p in logs))
    summary = replace(
        stack.summary, robot=robot_record(model.name, robot_path), seed=config.seed, logs=tuple(entries)
    )
    stack = replace(stack, summary=summary)
    estimate = solve(
        stack,
        weighting=config.weighting,
        data_rtol=config.data_rtol,
        allow_rank_deficient=config.allow_rank_deficient,
        source=", ".join(str(p) for p in logs),
    )
    iv = None
    if config.iv is not None:
        estimate, iv = _iv_estimate(model, stack, estimate, logs, ingest, recipe, config)
    model_file = build_model_file(
        robot=summary.robot or robot_record(model.name, robot_path),
        stack=stack,
        estimate=estimate,
        differentiation=replay_config(entries),
        ingest=ingest,
    )
    if iv is not None:
        model_file = replace(model_file, estimation=replace(model_file.estimation, iv=iv))
    if selection is not None:
        model_file = replace(model_file, cutoff_selection=selection)
    return stack, estimate, model_file, differentiation


def _cross_validated(entry: LogEntry) -> LogEntry:
    """A log's record saying its per-joint cutoffs came from the cross-validation."""
    record = entry.differentiation
    if record is None:
        return entry
    return replace(entry, differentiation=replace(record, cutoff_source=CROSS_VALIDATION))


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
    recipe = fit_recipe(
        differentiation, chunk_rows=config.chunk_rows, velocity_auto=config.velocity_auto, find_stretches=True
    )
    gains = None
    if config.drive_gains is not None:
        gains = _drive_gains(model, logs, ingest, replace(recipe, find_stretches=False), config)
        ingest = replace(ingest, torque_constants=tuple(float(k) for k in gains.gains))
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    outputs, states_path = _outputs(outdir, config.states)
    states_file = _StatesFile(states_path, str(config.states), model.joint_names)
    try:
        stack, estimate, model_file, used = _fit(model, robot_path, logs, ingest, recipe, config, states_file)
        if gains is not None:
            model_file = replace(model_file, drive_gains=gains)
        if config.consistent:
            physical = make_physical(
                model, robot_path, model_file, stack=stack, max_misfit_sigma=config.max_misfit_sigma
            )
            model_file = physical.model_file
        if config.validate_logs:
            model_file = _with_validation(model, model_file, config.validate_logs, ingest, outputs["model"])
        written = states_file.commit(logs, list(stack.summary.logs))
        if written is not None:
            outputs["states"] = written
    finally:
        states_file.abort()
    # model.json last: it stands for the whole folder (e.g. as a Make target).
    # The reports name model.json beside them, not the output folder: two runs into different
    # folders write the same reports.
    from dynid.pipeline.report.figures import report_figures  # as render: loaded when reports are written

    figures = report_figures(model_file)  # made once for both reports
    shown = Path(outputs["model"]).name
    write_report(outputs["report_md"], model_file, "md", model_path=shown, figures=figures)
    write_report(outputs["report_html"], model_file, "html", model_path=shown, figures=figures)
    write_model(outputs["model"], model_file)
    notes = (states_file.note,) if states_file.note else ()
    return IdentifyResult(model_file, stack, estimate, outputs, used, notes)
