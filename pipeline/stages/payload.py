"""The `payload` stage: a payload's mass, COM and inertia from a log, the arm's model fixed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.analysis.cartesian import named_frame
from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.errors import ConfigurationError, RankDeficientError, SignalError
from dynid.pipeline.estimation.model_file import read_model, robot_record
from dynid.pipeline.estimation.payload import (
    PayloadAccumulator,
    PayloadEstimate,
    estimate_payload,
    payload_in_frame,
)
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.stages.predict import check_model_matches, model_recipe
from dynid.pipeline.stages.states import state_pieces


def payload_stage(
    model: RobotModel,
    robot_path: str | Path,
    model_path: str | Path,
    log_path: str | Path,
    output: str | Path,
    *,
    ingest: IngestConfig,
    mass_com_only: bool = False,
    frame: str | None = None,
) -> tuple[PayloadEstimate, dict[str, Any]]:
    """Identify the payload of LOG (states made as in the arm's fit) and write payload.json.

    With `frame` (a frame fixed to the last link: tool0, TCP, a sensor frame), the document also
    holds the payload in that frame (``in_frame``, `payload_in_frame`); the estimate itself stays
    in the flange frame, the one `export --payload` folds into the last link.

    Returns the estimate and the document written.
    """
    transform = None if frame is None else _flange_frame(model, frame)
    mf = read_model(model_path)
    check_model_matches(model, mf, robot_path, model_path)
    acc = PayloadAccumulator(model, mf)
    for piece in state_pieces(model, log_path, ingest, model_recipe(mf, model_path=model_path)):
        if piece.n_samples == 0:
            continue
        if piece.effort is None:
            raise SignalError(
                "the log has no torques", path=log_path, hint="Map the effort columns (--effort)"
            )
        assert piece.velocity is not None
        assert piece.acceleration is not None
        acc.add(piece.position, piece.velocity, piece.acceleration, piece.effort)
    try:
        estimate = estimate_payload(model, acc, mass_com_only=mass_com_only)
    except (SignalError, RankDeficientError) as exc:
        # Name the log: it is what does not excite the payload.
        raise type(exc)(exc.problem, path=log_path, hint=exc.hint) from None
    doc = estimate.to_dict()
    if frame is not None and transform is not None:
        doc["in_frame"] = payload_in_frame(estimate, frame, transform)
    doc["robot"] = robot_record(model.name, robot_path).to_dict()
    doc["model"] = str(model_path)
    doc["log"] = str(log_path)
    write_json(output, doc)
    return estimate, doc


def _flange_frame(model: RobotModel, frame: str) -> np.ndarray:
    """The pose in the flange (the last link) of a frame that moves with it."""
    ref = named_frame(model, frame)
    flange = model.joints[-1]
    if ref.body != model.n_dof - 1:
        moved_by = model.joints[ref.body]
        raise ConfigurationError(
            f"frame {frame!r} moves with link {moved_by.child_link or moved_by.name!r}, not with the "
            f"flange {flange.child_link or flange.name!r} that carries the payload",
            hint="Choose a frame fixed to the last link (e.g. tool0)",
        )
    return np.asarray(ref.transform, dtype=float)
