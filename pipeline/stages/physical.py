"""The `physical` stage: physically consistent standard parameters for an identified model.

model.json gains a ``consistent`` section (see `physical_section`) with, per body, the mass, the
COM and the inertia about the COM (body frame), the 10 standard parameters about the body
frame origin, where they come from (data or the robot file's prior), per joint the drive
parameters, how far the consistent parameters miss the estimate (in σ), and what consistency
costs in torque accuracy per joint (on the fit data, a validation log, or both).

`identified_robot(model.json)` turns such a file back into a `RobotModel` (so does
`dynid.pipeline.stages.use.model_in_use`, which reads the ``parameters`` mapping) (kinematics from the
robot file, inertials and drives from the section): the model to use for feedforward,
linearization, simulation or export.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.dynamics.regressor import regressor_chunks
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.consistent import (
    MAX_MISFIT_SIGMA,
    ConsistentParameters,
    consistent_parameters,
    consistent_robot,
    pseudo_inertia,
)
from dynid.pipeline.estimation.model_file import ModelFile, read_model, robot_record, write_model
from dynid.pipeline.estimation.sections import (
    ConsistentDrive,
    ConsistentLink,
    ConsistentSection,
    CostRecord,
    JointCost,
    Misfit,
    MisfitEntry,
    RobotRecord,
)
from dynid.pipeline.estimation.stack import Stack
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.model.robot import Drive, RobotModel, inertia_matrix
from dynid.pipeline.stages.predict import check_model_matches, model_recipe
from dynid.pipeline.stages.states import state_pieces

METHOD = "log-Cholesky nonlinear least squares (Rucker & Wensing, RA-L 2022), prior = robot file"


@dataclass(frozen=True)
class TorqueCost:
    """Per-joint torque errors of the base model and of the consistent one on the same data.

    source : "fit data" or the validation log's path; arrays of shape (n,) in N·m (N):
    base_rms, consistent_rms, torque_rms (RMS of the measured torque).
    """

    source: str
    joint_names: tuple[str, ...]
    base_rms: np.ndarray
    consistent_rms: np.ndarray
    torque_rms: np.ndarray

    @property
    def increase_pct(self) -> np.ndarray:
        """Relative growth of each joint's error, 100·(consistent − base)/base."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.base_rms > 0, 100 * (self.consistent_rms / self.base_rms - 1), 0.0)

    def record(self) -> CostRecord:
        """The model.json form."""
        rows = []
        for i, j in enumerate(self.joint_names):
            t = float(self.torque_rms[i])
            rows.append(
                JointCost(
                    joint=j,
                    base_rms=float(self.base_rms[i]),
                    consistent_rms=float(self.consistent_rms[i]),
                    base_rel_rms=float(self.base_rms[i]) / t if t > 0 else None,
                    consistent_rel_rms=float(self.consistent_rms[i]) / t if t > 0 else None,
                    increase_pct=float(self.increase_pct[i]),
                )
            )
        return CostRecord(self.source, tuple(rows))


@dataclass(frozen=True)
class PhysicalResult:
    """What the stage made: the parameters, the robot built from them, the costs, the section."""

    params: ConsistentParameters
    robot: RobotModel
    costs: tuple[TorqueCost, ...]
    section: ConsistentSection
    model_file: ModelFile


def fit_cost(stack: Stack, mf: ModelFile, params: ConsistentParameters) -> TorqueCost:
    """Per-joint RMS errors on the fit data, exact from the stack's per-joint factors."""
    r = stack.r_factors
    rows = np.maximum(stack.rows, 1)

    def joint_rms(beta_full: np.ndarray) -> np.ndarray:
        res = r @ np.append(beta_full, -1.0)
        return np.sqrt(np.einsum("ij,ij->i", res, res) / rows)

    base_full = np.zeros(stack.n_base)
    base_full[list(mf.columns)] = mf.values
    tau_only = np.zeros(stack.n_base + 1)
    tau_only[-1] = 1.0
    t = r @ tau_only
    return TorqueCost(
        "fit data",
        stack.joint_names,
        joint_rms(base_full),
        joint_rms(stack.base.combination @ params.standard),
        np.sqrt(np.einsum("ij,ij->i", t, t) / rows),
    )


def log_cost(
    model: RobotModel,
    mf: ModelFile,
    params: ConsistentParameters,
    log_path: str | Path,
    ingest: IngestConfig,
    *,
    model_path: str | Path,
) -> TorqueCost:
    """Per-joint RMS errors of both models on a log, states made as the fit's (streamed)."""
    n = model.n_dof
    ss_b, ss_c, uu = np.zeros(n), np.zeros(n), np.zeros(n)
    count = 0
    cols = mf.standard_columns
    for piece in state_pieces(model, log_path, ingest, model_recipe(mf, model_path=model_path)):
        if piece.n_samples == 0:
            continue
        if piece.effort is None:
            raise SignalError("the log has no torques to compare with", path=log_path, hint="Map --effort")
        assert piece.velocity is not None
        assert piece.acceleration is not None
        for sl, y in regressor_chunks(model, piece.position, piece.velocity, piece.acceleration, mf.options):
            m = sl.stop - sl.start
            y3 = y.reshape(m, n, -1)
            tau = piece.effort[sl]
            eb = tau - y3[:, :, cols] @ mf.values
            ec = tau - y3 @ params.standard
            ss_b += np.einsum("ij,ij->j", eb, eb)
            ss_c += np.einsum("ij,ij->j", ec, ec)
            uu += np.einsum("ij,ij->j", tau, tau)
            count += m
    if count == 0:
        raise SignalError("no samples to validate on", path=log_path)
    return TorqueCost(
        str(log_path), model.joint_names, np.sqrt(ss_b / count), np.sqrt(ss_c / count), np.sqrt(uu / count)
    )


def physical_section(
    model: RobotModel,
    robot_path: str | Path,
    params: ConsistentParameters,
    costs: tuple[TorqueCost, ...],
    max_misfit_sigma: float,
) -> ConsistentSection:
    """model.json's ``consistent`` section."""
    drives = tuple(
        ConsistentDrive(j, tuple(float(v) for v in params.drives[i])) for i, j in enumerate(model.joint_names)
    )
    misfit = Misfit(
        rms_sigma=params.misfit_rms_sigma,
        max_abs_z=float(np.abs(params.z).max(initial=0.0)),
        gate_sigma=max_misfit_sigma if np.isfinite(max_misfit_sigma) else None,
        per_parameter=tuple(
            MisfitEntry(nm, float(e), float(c), float(z))
            for nm, e, c, z in zip(
                params.base_names, params.base_estimate, params.base_consistent, params.z, strict=True
            )
        ),
    )
    prior = robot_record(model.name, robot_path)
    return ConsistentSection(
        method=METHOD,
        prior=RobotRecord(prior.path, "", prior.sha256),
        links=tuple(_consistent_link(model, params, b) for b in range(model.n_dof)),
        drives=drives,
        # The standard parameters by name, column order (what `stages.use.model_in_use` reads).
        parameters=dict(zip(params.column_names, params.standard.tolist(), strict=True)),
        misfit=misfit,
        cost=tuple(c.record() for c in costs),
    )


def _consistent_link(model: RobotModel, params: ConsistentParameters, b: int) -> ConsistentLink:
    """Body `b`'s consistent parameters: mass, COM, inertia about the COM, and their source."""
    joint = model.joints[b]
    pi = params.inertials[b]
    mass = float(pi[0])
    com = pi[1:4] / mass
    i_com = inertia_matrix(pi) - mass * (com @ com * np.eye(3) - np.outer(com, com))
    source = params.links[b]
    return ConsistentLink(
        joint=joint.name,
        link=joint.child_link,
        mass=mass,
        com=(float(com[0]), float(com[1]), float(com[2])),
        inertia_com=tuple(tuple(float(v) for v in row) for row in i_com),
        standard=tuple(float(v) for v in pi),
        pseudo_inertia_min_eigenvalue=float(np.linalg.eigvalsh(pseudo_inertia(pi)).min()),
        source=source.source,
        resolution=tuple(float(v) for v in source.resolution),
        from_data=tuple(source.from_data),
        from_prior=tuple(source.from_prior),
    )


def make_physical(
    model: RobotModel,
    robot_path: str | Path,
    mf: ModelFile,
    *,
    stack: Stack | None = None,
    validation_log: str | Path | None = None,
    ingest: IngestConfig | None = None,
    model_path: str | Path = "model.json",
    max_misfit_sigma: float = MAX_MISFIT_SIGMA,
) -> PhysicalResult:
    """Consistent parameters for `mf`, their torque costs, and `mf` with the ``consistent`` section."""
    params = consistent_parameters(
        model,
        mf.base,
        mf.options,
        mf.columns,
        mf.values,
        mf.covariance,
        base_names=mf.names,
        max_misfit_sigma=max_misfit_sigma,
    )
    costs: list[TorqueCost] = []
    if stack is not None:
        costs.append(fit_cost(stack, mf, params))
    if validation_log is not None:
        costs.append(
            log_cost(model, mf, params, validation_log, ingest or IngestConfig(), model_path=model_path)
        )
    section = physical_section(model, robot_path, params, tuple(costs), max_misfit_sigma)
    return PhysicalResult(
        params,
        consistent_robot(model, params),
        tuple(costs),
        section,
        dataclasses.replace(mf, consistent=section),
    )


def physical_stage(
    model: RobotModel,
    robot_path: str | Path,
    model_path: str | Path,
    output: str | Path,
    *,
    validation_log: str | Path | None = None,
    ingest: IngestConfig | None = None,
    max_misfit_sigma: float = MAX_MISFIT_SIGMA,
) -> PhysicalResult:
    """`dynid physical`: read model.json, add the ``consistent`` section, write OUTPUT atomically."""
    mf = read_model(model_path)
    check_model_matches(model, mf, robot_path, model_path)
    result = make_physical(
        model,
        robot_path,
        mf,
        validation_log=validation_log,
        ingest=ingest,
        model_path=model_path,
        max_misfit_sigma=max_misfit_sigma,
    )
    write_model(output, result.model_file)
    return result


def robot_from_section(model: RobotModel, section: ConsistentSection, *, path: str | Path) -> RobotModel:
    """`model` with the inertials and drives of a ``consistent`` section."""
    try:
        by_joint = {link.joint: link for link in section.links}
        drives_by = {d.joint: d for d in section.drives}
        inertials = np.array([by_joint[j].standard for j in model.joint_names])
        drives = tuple(Drive(*drives_by[j].values) for j in model.joint_names)
    except KeyError as exc:
        raise ModelFileError(
            f"malformed consistent section ({type(exc).__name__}: {exc}) or joints that do not match "
            "the robot",
            path=path,
            hint="Recreate it with `dynid physical` using the robot file the model was identified with",
        ) from None
    return model.with_inertials(inertials).with_drives(drives)


def identified_robot(model_path: str | Path, robot: RobotModel | str | Path | None = None) -> RobotModel:
    """The RobotModel with a model.json's physically consistent parameters.

    Parameters
    ----------
    model_path : a model.json with a ``consistent`` section (`dynid physical`, `identify --consistent`)
    robot : the robot file (or its loaded model); default the file recorded in model.json

    Raises
    ------
    ModelFileError
        No ``consistent`` section, or it does not match the robot.
    """
    from dynid.pipeline.model.load import load_robot

    mf = read_model(model_path)
    if mf.consistent is None:
        raise ModelFileError(
            "has no physically consistent parameters",
            path=model_path,
            hint=f"Run `dynid physical ROBOT {model_path} -o {model_path}` (or identify with --consistent)",
        )
    if robot is None:
        robot = mf.robot_path
    base = robot if isinstance(robot, RobotModel) else load_robot(robot)
    return robot_from_section(base, mf.consistent, path=model_path)


def physical_lines(section: ConsistentSection) -> list[str]:
    """Human summary of a ``consistent`` section: misfit, each link's source, torque cost per joint."""
    mis = section.misfit
    assert mis is not None, "a section made by `physical` records its misfit"
    eig = min(link.pseudo_inertia_min_eigenvalue for link in section.links)
    lines = [
        f"physical: consistent parameters miss the estimate by {mis.rms_sigma:.3g} σ RMS "
        f"(worst {mis.max_abs_z:.3g} σ); every pseudo-inertia positive definite (smallest "
        f"eigenvalue {eig:.3g} kg·m²)"
    ]
    for link in section.links:
        prior = ", ".join(link.from_prior) or "—"
        lines.append(
            f"  {link.joint}: {link.source}" + (f" (prior: {prior})" if link.source == "data+prior" else "")
        )
    for cost in section.cost:
        parts = [f"{r.joint} {r.base_rms:.4g}→{r.consistent_rms:.4g}" for r in cost.per_joint]
        lines.append(f"torque RMS error base→consistent on {cost.source}: " + ", ".join(parts))
    return lines


def consistency_summary(mf: ModelFile) -> dict[str, Any]:
    """The JSON summary keys of `identify --consistent` / `--drive-gains identify` (empty otherwise)."""
    out: dict[str, Any] = {}
    if mf.consistent is not None:
        section = mf.consistent.to_dict()
        out["consistent"] = {k: section[k] for k in ("misfit", "cost")}
        out["consistent"]["links"] = [
            {k: link[k] for k in ("joint", "source", "mass", "com")} for link in section["links"]
        ]
    if mf.drive_gains is not None:
        out["drive_gains"] = mf.drive_gains.to_dict()
    return out
