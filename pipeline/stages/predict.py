"""Predict joint torques of a log with an identified model, and validate it on a log it was not fitted on.

The states come from `stages.states` (`model_recipe`: the fit's differentiation replayed, or the
log's own q̇, q̈ as `Derivatives` says). Everything streams: memory does not depend on the log's
length.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import atomic_path
from dynid.pipeline.common.blas import single_threaded_blas
from dynid.pipeline.dynamics.regressor import column_names, regressor_chunks
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.estimate import JointErrors, JointErrorSums
from dynid.pipeline.estimation.model_file import ModelFile, file_sha256
from dynid.pipeline.estimation.sections import JointError, ValidationEntry
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.fastcsv import format_rows
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.report.render import JOINT_ERROR_HEADER, joint_error_rows, text_table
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


def predict_piece(model: RobotModel, mf: ModelFile, piece: Log) -> np.ndarray:
    """Predicted torques (m, n) of one state piece."""
    assert piece.velocity is not None
    assert piece.acceleration is not None
    n = model.n_dof
    out = np.empty((piece.n_samples, n))
    # The values spread over every standard column (zero elsewhere): one product with the rows
    # as they come, instead of copying the selected columns out first.
    theta = np.zeros(len(column_names(model, mf.options)))
    theta[mf.standard_columns] = mf.values
    chunks = regressor_chunks(model, piece.position, piece.velocity, piece.acceleration, mf.options)
    # One BLAS thread: the products are narrow, and on a loaded 2-core machine threaded BLAS
    # made `predict` of 60 s of a 7-joint arm 2.2–2.8 s instead of 1.2–1.5 s.
    with single_threaded_blas():
        for sl, rows in chunks:
            out[sl] = (rows @ theta).reshape(sl.stop - sl.start, n)
    return out


def predict_to_csv(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    output: str | Path,
    ingest: IngestConfig,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
) -> dict[str, Any]:
    """Write `t, tau_<joint>` predicted for a log (atomically); returns how the states were made.

    `t` (s) is on the log's own time axis (`log.log_time_origin_ns`): for a CSV log it equals the
    log's time column at the same sample, so predicted and measured torques line up by `t`
    (samples the differentiation trims at the ends are absent, they are not renumbered).
    """
    record: dict[str, Any] = {}
    n_samples = 0
    recipe = model_recipe(mf, derivatives, model_path=model_path)
    with atomic_path(output) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(["t"] + [f"tau_{j}" for j in model.joint_names]) + "\n")
        for segment in log_states(model, log_path, ingest, recipe):
            for piece in segment:
                if piece.n_samples == 0:
                    continue
                tau = predict_piece(model, mf, piece)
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
    return record


def validate(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    ingest: IngestConfig,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
) -> ValidationResult:
    """Per-joint torque errors of the model on a log (which must have torques)."""
    sums = JointErrorSums(tuple(model.joint_names))
    how = ""
    for segment in log_states(model, log_path, ingest, model_recipe(mf, derivatives, model_path=model_path)):
        for piece in segment:
            if piece.n_samples == 0:
                continue
            if piece.effort is None:
                raise SignalError(
                    "the log has no torques to compare with",
                    path=log_path,
                    hint="Map the effort columns (--effort)",
                )
            sums.add(piece.effort, predict_piece(model, mf, piece))
        how = segment.derivatives
    if sums.rows == 0:
        raise SignalError("no samples to validate on", path=log_path)
    return ValidationResult(sums.result(), how, str(log_path))
