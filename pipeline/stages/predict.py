"""Predict joint torques of a log with an identified model, and validate it on a log it was not fitted on.

The states come from `stages.states` (`model_recipe`: the fit's differentiation replayed, or the
log's own q̇, q̈ as `Derivatives` says). Everything streams: memory does not depend on the log's
length.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import atomic_path
from dynid.pipeline.dynamics.regressor import column_names
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.estimate import JointErrors, JointErrorSums
from dynid.pipeline.estimation.model_file import ModelFile, file_sha256
from dynid.pipeline.estimation.sections import JointError, ValidationEntry
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.fastcsv import format_rows
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.report.render import JOINT_ERROR_HEADER, joint_error_rows, text_table
from dynid.pipeline.stages.predict_rows import predicted_torque
from dynid.pipeline.stages.prediction_cutoff import PredictionCutoff, choose_prediction_cutoff
from dynid.pipeline.stages.states import Derivatives, StatesRecipe, log_states, replay_recipe

logger = logging.getLogger("dynid.predict")


@dataclass(frozen=True)
class ValidationResult:
    """Per-joint errors of a model on a log, and how the states were made."""

    errors: JointErrors
    derivatives: str
    source: str

    def to_dict(self, log_path: str | Path) -> dict[str, Any]:
        """The --json summary of `validate`."""
        e = self.errors
        return {
            "log": str(log_path),
            "n_samples": e.n_samples,
            "relative_error": e.relative_error,
            "states": self.derivatives,
            "per_joint": e.table(),
        }

    def entry(self, log_path: str | Path) -> ValidationEntry:
        """The model.json record of this validation."""
        e = self.errors
        return ValidationEntry(
            log=str(log_path),
            n_samples=e.n_samples,
            relative_error=e.relative_error,
            per_joint=tuple(JointError.from_dict(row) for row in e.table()),
        )

    def text(self) -> str:
        """The per-joint error table and the overall line, for people."""
        e = self.errors
        return text_table(JOINT_ERROR_HEADER, joint_error_rows(e)) + (
            f"overall relative error {100 * e.relative_error:.3g} % over {e.n_samples} samples "
            f"(states {self.derivatives})\n"
        )


def check_model_matches(
    model: RobotModel, mf: ModelFile, robot_path: str | Path, model_path: str | Path
) -> None:
    """Raise ModelFileError when the model was identified for another robot; warn when the file changed."""
    if tuple(model.joint_names) != tuple(mf.joint_names):
        raise ModelFileError(
            f"was identified for joints {list(mf.joint_names)}, "
            f"but {robot_path} has {list(model.joint_names)}",
            path=model_path,
            hint="Use the robot file the model was identified with",
        )
    if column_names(model, mf.options) != tuple(mf.base.column_names):
        raise ModelFileError(
            f"its regressor columns do not match {robot_path}",
            path=model_path,
            hint="Use the robot file the model was identified with",
        )
    path = Path(robot_path)
    if mf.robot_sha256 and path.is_file() and file_sha256(path) != mf.robot_sha256:
        logger.warning(
            "%s differs from the robot file the model was identified with (%s): predictions assume the "
            "kinematics did not change",
            robot_path,
            mf.robot_path,
        )


def model_recipe(
    mf: ModelFile, derivatives: Derivatives = Derivatives.AUTO, *, model_path: str | Path = "model.json"
) -> StatesRecipe:
    """The states a prediction with `mf` runs on: the fit's differentiation replayed."""
    return replay_recipe(mf.differentiation, derivatives=derivatives, model_path=model_path)


def log_recipe(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    ingest: IngestConfig,
    derivatives: Derivatives,
    model_path: str | Path,
    choose_cutoff: bool = True,
) -> tuple[StatesRecipe, PredictionCutoff | None]:
    """The states a prediction of `log_path` runs on: the fit's differentiation with the cutoff
    chosen on the log's own torque (`stages.prediction_cutoff`), or replayed as the fit made it
    (always, with `choose_cutoff` False)."""
    choice = None
    if choose_cutoff and derivatives is not Derivatives.LOG:
        choice = choose_prediction_cutoff(model, mf, log_path, ingest)
    if choice is None or mf.differentiation is None:
        return model_recipe(mf, derivatives, model_path=model_path), None
    config = replace(mf.differentiation, joint_cutoffs_hz=(choice.chosen_hz,) * model.n_dof)
    fit = mf.differentiation.joint_cutoffs_hz or (mf.differentiation.cutoff_hz,)
    logger.info(
        "%s: states filtered at %.3g Hz, the cutoff that best predicts its own torque (the fit's: %s Hz)",
        log_path,
        choice.chosen_hz,
        "/".join(f"{c:.3g}" for c in fit if c is not None),
    )
    return replay_recipe(config, derivatives=derivatives, model_path=model_path), choice


def predict_to_csv(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    output: str | Path,
    ingest: IngestConfig,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
    choose_cutoff: bool = True,
) -> dict[str, Any]:
    """Write `t, tau_<joint>` predicted for a log (atomically); returns how the states were made.

    `t` (s) is on the log's own time axis (`log.log_time_origin_ns`): for a CSV log it equals the
    log's time column at the same sample, so predicted and measured torques line up by `t`
    (samples the differentiation trims at the ends are absent, they are not renumbered).
    """
    record: dict[str, Any] = {}
    n_samples = 0
    recipe, choice = log_recipe(model, mf, log_path, ingest, derivatives, model_path, choose_cutoff)
    with atomic_path(output) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(["t"] + [f"tau_{j}" for j in model.joint_names]) + "\n")
        for segment in log_states(model, log_path, ingest, recipe):
            for piece in segment:
                if piece.n_samples == 0:
                    continue
                tau = predicted_torque(model, mf, piece)
                # The canonical CSV's own formula (ns · 1e-9), so t reproduces its values exactly.
                t = (piece.t_ns - segment.t_origin_ns).astype(np.float64) * 1e-9
                fh.write(bytes(format_rows(np.hstack([t[:, None], tau]))).decode("ascii"))
                n_samples += piece.n_samples
            record = {"t_origin_ns": segment.t_origin_ns, "derivatives": segment.derivatives}
            if segment.differentiation is not None:
                record["differentiate"] = segment.differentiation.to_dict()
        if n_samples == 0:
            raise SignalError("no samples to predict", path=log_path)
    record["n_samples"] = n_samples
    if choice is not None:
        record["cutoff_choice"] = choice.to_dict()
        record["derivatives"] += choice.describe()
    return record


def validate(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    ingest: IngestConfig,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
    choose_cutoff: bool = True,
) -> ValidationResult:
    """Per-joint torque errors of the model on a log (which must have torques)."""
    sums = JointErrorSums(tuple(model.joint_names))
    how = ""
    recipe, choice = log_recipe(model, mf, log_path, ingest, derivatives, model_path, choose_cutoff)
    for segment in log_states(model, log_path, ingest, recipe):
        for piece in segment:
            if piece.n_samples == 0:
                continue
            if piece.effort is None:
                raise SignalError(
                    "the log has no torques to compare with",
                    path=log_path,
                    hint="Map the effort columns (--effort)",
                )
            sums.add(piece.effort, predicted_torque(model, mf, piece))
        how = segment.derivatives
    if choice is not None:
        how += choice.describe()
    if sums.rows == 0:
        raise SignalError("no samples to validate on", path=log_path)
    return ValidationResult(sums.result(), how, str(log_path))
