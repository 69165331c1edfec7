"""The torques a model predicts for states: one product of the regressor rows with its values."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.common.blas import single_threaded_blas
from dynid.pipeline.dynamics.regressor import column_names, regressor_chunks
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel


def predicted_torque(model: RobotModel, mf: ModelFile, piece: Log) -> np.ndarray:
    """Torques (m, n) the model predicts for one piece of states."""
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
