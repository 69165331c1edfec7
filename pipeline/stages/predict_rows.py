"""The torques a model predicts for states: the regressor's product with its values."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.common.blas import single_threaded_blas
from dynid.pipeline.dynamics.product import regressor_product
from dynid.pipeline.dynamics.regressor import column_names
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel


def predicted_torque(model: RobotModel, mf: ModelFile, piece: Log) -> np.ndarray:
    """Torques (m, n) the model predicts for one piece of states."""
    assert piece.velocity is not None
    assert piece.acceleration is not None
    # The values spread over every standard column (zero elsewhere).
    theta = np.zeros(len(column_names(model, mf.options)))
    theta[mf.standard_columns] = mf.values
    # One BLAS thread: the products are narrow, and on a loaded 2-core machine threaded BLAS
    # made `predict` of 60 s of a 7-joint arm 2.2–2.8 s instead of 1.2–1.5 s.
    with single_threaded_blas():
        return regressor_product(model, piece.position, piece.velocity, piece.acceleration, mf.options, theta)
