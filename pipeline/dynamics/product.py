"""Ȳ θ, the torques of a parameter vector, without forming the regressor rows.

A prediction needs only Ȳ θ. The regressor spends most of its time writing the rows (n·p entries
per sample, 686 for a 7-joint arm with drives); the product needs per sample only each body's
wrench under its 10 values, Wⱼ = Aⱼ θⱼ, and the projections Zᵢⱼ · Wⱼ on the axes of the joints
that carry it (the same recorded recursion, `recursion.BodyRecursion`, gives Aⱼ's features and
the twists Zᵢⱼ). Drive columns add θ's drive values times their signals. The result equals the
regressor's rows times θ to round-off (the tests compare both and Newton–Euler).
"""

from __future__ import annotations

import functools

import numpy as np
from dynid.pipeline.dynamics.recursion import BodyRecursion, body_wrench_maps, fingerprint
from dynid.pipeline.dynamics.regressor import (
    RegressorOptions,
    checked_states,
    column_names,
    drive_signal,
    regressor_chunks,
)
from dynid.pipeline.dynamics.tape import ProgramCache
from dynid.pipeline.model.robot import RobotModel

_BLOCK = 1024
"""Samples per replay of the recorded recursion (as the regressor's)."""

_RECURSIONS: ProgramCache[BodyRecursion] = ProgramCache(max_keys=4)


def regressor_product(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    options: RegressorOptions,
    theta: np.ndarray,
) -> np.ndarray:
    """Ȳ(q, q̇, q̈) θ as torques (N, n), for θ over every column of `column_names(model, options)`."""
    q, qd, qdd = checked_states(model, q, qd, qdd)
    n, n_samples = model.n_dof, q.shape[0]
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (len(column_names(model, options)),):
        raise ValueError(
            f"theta has shape {theta.shape}, the regressor {len(column_names(model, options))} columns"
        )
    out = np.empty((n_samples, n))
    if model.closure is not None:
        # Closed chains are rare and short-lived in predictions: their rows times θ, chunk by chunk.
        for sl, rows in regressor_chunks(model, q, qd, qdd, options):
            out[sl] = (rows @ theta).reshape(sl.stop - sl.start, n)
        return out
    wrench = body_wrench_maps(theta[: 10 * n])
    key = fingerprint(model)
    for start in range(0, n_samples, _BLOCK):
        stop = min(start + _BLOCK, n_samples)
        m = stop - start
        with _RECURSIONS.take((key, m), functools.partial(BodyRecursion, model, m)) as recursion:
            recursion.run(q[start:stop], qd[start:stop], qdd[start:stop])
            # The simulator's rigid-body torque (`equations.dynamics_terms`), with θ's inertials.
            out[start:stop] = recursion.joint_torques(wrench)
    _add_drives(options, theta[10 * n :].reshape(n, -1), qd, qdd, out)
    return out


def _add_drives(
    options: RegressorOptions, values: np.ndarray, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray
) -> None:
    """out += Σ_c values[:, c] · signal_c for the drive columns (joint-major values (n, k))."""
    signal = np.empty_like(qd)
    for c, name in enumerate(options.drive_columns):
        drive_signal(name, options.coulomb_eps, qd, qdd, signal)
        signal *= values[:, c]
        out += signal
