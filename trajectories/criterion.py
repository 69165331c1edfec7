"""Excitation criteria of the base regressor stacked over a trajectory.

With W the base regressor (rows: samples × joints, columns: the r base parameters):

- ``cond``: the condition number κ(W D) of the column-scaled base regressor, D making every
  column unit-norm. Scaling removes the units of the parameters (kg vs kg·m²), so κ measures
  how independently the trajectory excites the base parameters. Lower is better; ≥ 1.
- ``logdet``: regularized D-optimality, −(1/r) ln det(Φ + δ I) with
  Φ = (W S)ᵀ (W S) / rows and S = diag(1 / column RMS over random states inside the limits).
  S is fixed per robot (not per trajectory), so larger excitation lowers the value; δ = 1e-6
  keeps it finite for rank-deficient trajectories. Lower is better.

`ExcitationCriterion.evaluate` is the fast form used by the optimizer: it forms the r × r
Gram matrix (squaring κ costs digits only beyond κ ≈ 1e7, far outside any useful
trajectory). `regressor_conditioning` is the exact form for a whole trajectory: the
R factor is accumulated chunk by chunk (memory O(chunk), not O(N)) and its singular values
give κ and the numerical rank with the `numpy.linalg.matrix_rank` rule.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector, regressor, regressor_chunks
from dynid.pipeline.estimation.base_params import BaseParameters
from dynid.pipeline.estimation.estimate import Conditioning, conditioning
from dynid.pipeline.model.robot import RobotModel

LOGDET_REGULARIZATION = 1e-6
"""δ of the regularized D-optimality criterion (relative to unit-RMS columns)."""


class CriterionKind(enum.Enum):
    """Which criterion the optimizer minimizes."""

    COND = "cond"
    LOGDET = "logdet"


@dataclass(frozen=True)
class ExcitationCriterion:
    """A criterion of the base regressor of `model` with regressor `options`.

    Attributes
    ----------
    model : RobotModel
    options : RegressorOptions
    base : BaseParameters
        Gives the base columns (`base.independent`) and their reference RMS.
    kind : CriterionKind
    """

    model: RobotModel
    options: RegressorOptions
    base: BaseParameters
    kind: CriterionKind

    @property
    def columns(self) -> list[int]:
        """Indices of the base columns in the full regressor."""
        return list(self.base.independent)

    def base_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """W, shape (N·n, r), at samples q, q̇, q̈ (N, n)."""
        return regressor(self.model, q, qd, qdd, self.options)[:, self.columns]

    def value_from_gram(self, gram: np.ndarray, rows: int) -> float:
        """The criterion from G = Wᵀ W (r, r) over `rows` regressor rows."""
        if self.kind is CriterionKind.COND:
            d = np.sqrt(np.diag(gram))
            if not np.all(d > 0):
                return float("inf")
            eig = np.linalg.eigvalsh(gram / np.outer(d, d))
            if eig[0] <= eig[-1] * 1e-15:
                return float("inf")
            return float(np.sqrt(eig[-1] / eig[0]))
        ref = self.base.column_rms[self.columns]
        ref = np.where(ref > 0, ref, 1.0)
        phi = gram / np.outer(ref, ref) / max(rows, 1)
        eig = np.linalg.eigvalsh(phi + LOGDET_REGULARIZATION * np.eye(len(ref)))
        return float(-np.mean(np.log(np.maximum(eig, LOGDET_REGULARIZATION))))

    def evaluate_with_torque(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[float, np.ndarray]:
        """The criterion and the nominal torques τ (N, n) from one regressor evaluation.

        τ = Y π with the model's own parameters (the identity the regressor is built on),
        plus the drive terms the regressor options leave out, and with Coulomb friction
        as sgn(q̇) like `inverse_dynamics`: the same torques, without a second pass.
        """
        y = regressor(self.model, q, qd, qdd, self.options)
        n = self.model.n_dof
        tau = (y @ parameter_vector(self.model, self.options)).reshape(-1, n)
        tau += self._missing_drive_torque(np.asarray(qd).reshape(-1, n), np.asarray(qdd).reshape(-1, n))
        w = y[:, self.columns]
        if weights is None:
            return self.value_from_gram(w.T @ w, w.shape[0]), tau
        wts = np.repeat(np.asarray(weights, dtype=float) / np.mean(weights), n)
        return self.value_from_gram(w.T @ (w * wts[:, None]), w.shape[0]), tau

    def _missing_drive_torque(self, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        armature, viscous, coulomb, offset = self.model.drive_array().T
        opts = self.options
        extra = np.zeros_like(qd)
        if not opts.armature:
            extra += armature * qdd
        if "viscous" not in opts.friction:
            extra += viscous * qd
        if "coulomb" not in opts.friction:
            extra += coulomb * np.sign(qd)
        elif opts.coulomb_eps is not None:
            extra += coulomb * (np.sign(qd) - np.tanh(qd / opts.coulomb_eps))
        if "offset" not in opts.friction:
            extra += offset
        return extra

    def evaluate(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, weights: np.ndarray | None = None
    ) -> float:
        """The criterion over samples q, q̇, q̈ (N, n) (the optimizer's fast form).

        `weights` (N,), e.g. the time each decimated sample stands for, make the Gram
        matrix Σ w_k W_kᵀ W_k approximate the integral over the trajectory; the value is
        then that of the (uniformly sampled) whole trajectory. Default: equal weights.
        """
        w = self.base_regressor(q, qd, qdd)
        n = self.model.n_dof
        if weights is None:
            return self.value_from_gram(w.T @ w, w.shape[0])
        wts = np.repeat(np.asarray(weights, dtype=float) / np.mean(weights), n)
        return self.value_from_gram(w.T @ (w * wts[:, None]), w.shape[0])

    def objective(self, value: float) -> float:
        """What the optimizer minimizes: ln κ for cond (smoother), the value itself for logdet."""
        if self.kind is CriterionKind.COND:
            return float(np.log(value)) if np.isfinite(value) else 1e3
        return value


def regressor_conditioning(
    model: RobotModel,
    options: RegressorOptions,
    base: BaseParameters,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    chunk: int = 2048,
) -> Conditioning:
    """κ and rank of the column-scaled base regressor over every sample of q, q̇, q̈ (N, n)
    (`estimation.estimate.conditioning` of its R factor)."""
    cols = list(base.independent)
    r = len(cols)
    r_factor = np.zeros((0, r))
    rows = 0
    for _, block in regressor_chunks(model, q, qd, qdd, options, chunk=chunk):
        w = block[:, cols]
        rows += w.shape[0]
        r_factor = np.linalg.qr(np.vstack([r_factor, w]), mode="r")  # type: ignore[assignment]  # R alone
    # The same routine (and rank rule) as `solve` reports for an identified model.
    return conditioning(r_factor, rows)
