"""The `payload` stage: a payload's mass, COM and inertia from a log, the arm's model fixed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.errors import RankDeficientError, SignalError
from dynid.pipeline.estimation.model_file import read_model, robot_record
from dynid.pipeline.estimation.payload import PayloadAccumulator, PayloadEstimate, estimate_payload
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
) -> tuple[PayloadEstimate, dict[str, Any]]:
    """Identify the payload of LOG (states made as in the arm's fit) and write payload.json.

    Returns the estimate and the document written.
    """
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
    doc["robot"] = robot_record(model.name, robot_path).to_dict()
    doc["model"] = str(model_path)
    doc["log"] = str(log_path)
    write_json(output, doc)
    return estimate, doc
