"""Predict joint torques of a log with an identified model, and validate it on a log it was not fitted on.

States for the prediction (`Derivatives`):

- ``AUTO`` (default of `predict` and `validate`): a dynid state file (its metadata records a
  differentiation) as it is; any other log differentiated exactly as `identify` did (the settings
  are in model.json, τ filtered the same way), so measured and predicted torques see the same
  processing as the fit; the log's own q̇, q̈ when the model was fitted on ready-made states;
- ``MODEL``: always differentiate like `identify` did, even when the log has q̇, q̈;
- ``LOG``: the log's own q̇, q̈ (an error when they are missing).

Everything streams: memory does not depend on the log's length.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Iterator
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
from dynid.pipeline.logs.checks import position_limits
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.fastcsv import format_rows
from dynid.pipeline.logs.ingest import iter_log_chunks
from dynid.pipeline.logs.log import Log, log_time_origin_ns
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.report.render import JOINT_ERROR_HEADER, joint_error_rows, text_table
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate_stream

logger = logging.getLogger("dynid.predict")


class Derivatives(enum.Enum):
    """Where the q̇, q̈ of a prediction come from (see the module docstring)."""

    AUTO = "auto"
    MODEL = "model"
    LOG = "log"


@dataclass(frozen=True)
class ValidationResult:
    """Per-joint errors of a model on a log, and how the states were made."""

    errors: JointErrors
    states: dict[str, Any]
    source: str

    def to_dict(self, log_path: str | Path) -> dict[str, Any]:
        """The --json summary of `validate`."""
        e = self.errors
        return {
            "log": str(log_path),
            "n_samples": e.n_samples,
            "relative_error": e.relative_error,
            "states": self.states.get("derivatives"),
            "per_joint": e.table(),
        }

    def text(self) -> str:
        """The per-joint error table and the overall line, for people."""
        e = self.errors
        return text_table(JOINT_ERROR_HEADER, joint_error_rows(e)) + (
            f"overall relative error {100 * e.relative_error:.3g} % over {e.n_samples} samples "
            f"(states {self.states.get('derivatives')})\n"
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


def _differentiation_config(mf: ModelFile, model_path: str | Path) -> DifferentiationConfig:
    config = mf.differentiation_config(source=model_path)
    if config is None:
        raise ModelFileError(
            "records no differentiation settings (it was fitted on ready-made states)",
            path=model_path,
            hint="Give a state file (t, q_*, qd_*, qdd_*, tau_*), e.g. from `dynid differentiate`",
        )
    return config


def state_pieces(
    model: RobotModel,
    mf: ModelFile,
    log_path: str | Path,
    ingest: IngestConfig,
    *,
    derivatives: Derivatives = Derivatives.AUTO,
    model_path: str | Path = "model.json",
    chunk_rows: int = 100_000,
    meta: dict[str, object] | None = None,
) -> Iterator[Log]:
    """Yield state pieces (q, q̇, q̈, optional τ) of a log, made as `derivatives` says.

    `meta`, when given, receives {"derivatives": "log"|"differentiated", "differentiate": record,
    "t_origin_ns": the zero of the log's own time axis (see `log.log_time_origin_ns`)}.
    """
    record = meta if meta is not None else {}
    segments = ingest.per_window()
    if len(segments) > 1:  # several windows: each is differentiated on its own, in order
        for segment in segments:
            yield from state_pieces(
                model,
                mf,
                log_path,
                segment,
                derivatives=derivatives,
                model_path=model_path,
                chunk_rows=chunk_rows,
                meta=record,
            )
        return
    raw = iter(
        iter_log_chunks(
            log_path,
            model.joint_names,
            ingest,
            chunk_rows=chunk_rows,
            revolute=model.revolute_mask,
            limits=position_limits(model),
        )
    )
    first = next((p for p in raw if p.n_samples), None)
    if first is None:
        raise SignalError("the log has no samples", path=log_path)
    record["t_origin_ns"] = log_time_origin_ns(first.meta, int(first.t_ns[0]))
    has_derivatives = first.velocity is not None and first.acceleration is not None
    if derivatives is Derivatives.AUTO:
        is_states = isinstance(first.meta.get("differentiate"), dict)
        fitted_on_raw = bool(mf.differentiation)
        use_log = has_derivatives and (is_states or not fitted_on_raw)
    else:
        use_log = derivatives is Derivatives.LOG
    if use_log and not has_derivatives:
        raise SignalError(
            "the log has no velocities and accelerations",
            path=log_path,
            hint="Use --derivatives model to differentiate it like identify did",
        )

    def chained() -> Iterator[Log]:
        yield first
        yield from raw

    if use_log:
        record["derivatives"] = "log"
        yield from chained()
        return
    config = _differentiation_config(mf, model_path)
    if config.periods > 1:
        from dataclasses import replace

        # Torques are predicted sample by sample on the log as recorded, not on an averaged period.
        config = replace(config, periods=1, period_s=None, period_start_s=None)
    if config.velocity == "logged" and first.velocity is None:
        from dataclasses import replace

        logger.warning(
            "%s has no velocities: q̇ is differentiated from the positions (the fit used logged velocities)",
            log_path,
        )
        config = replace(config, velocity="differentiate")
    stream = differentiate_stream(chained(), config, continuous=model, path=log_path)
    record["derivatives"] = "differentiated like identify"
    yield from stream
    record["differentiate"] = stream.meta.get("differentiate", {})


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
    with atomic_path(output) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(["t"] + [f"tau_{j}" for j in model.joint_names]) + "\n")
        for piece in state_pieces(
            model, mf, log_path, ingest, derivatives=derivatives, model_path=model_path, meta=record
        ):
            if piece.n_samples == 0:
                continue
            tau = predict_piece(model, mf, piece)
            # The canonical CSV's own formula (ns · 1e-9), so t reproduces its values exactly.
            t = (piece.t_ns - record["t_origin_ns"]).astype(np.float64) * 1e-9
            fh.write(bytes(format_rows(np.hstack([t[:, None], tau]))).decode("ascii"))
            n_samples += piece.n_samples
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
    record: dict[str, Any] = {}
    for piece in state_pieces(
        model, mf, log_path, ingest, derivatives=derivatives, model_path=model_path, meta=record
    ):
        if piece.n_samples == 0:
            continue
        if piece.effort is None:
            raise SignalError(
                "the log has no torques to compare with",
                path=log_path,
                hint="Map the effort columns (--effort)",
            )
        sums.add(piece.effort, predict_piece(model, mf, piece))
    if sums.rows == 0:
        raise SignalError("no samples to validate on", path=log_path)
    errors = sums.result()
    return ValidationResult(errors, record, str(log_path))
