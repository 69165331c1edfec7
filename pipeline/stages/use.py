"""File-to-file stages that use a dynamic model: feedforward torques, linearization, operational space,
coupling analysis (the commands ``torques``, ``linearize``, ``cartesian``, ``analyze``).

Every stage works on a robot file alone (its nominal parameters) or with an identified model.json,
through `model_in_use`:

1. physically consistent standard parameters, when model.json carries them (a ``consistent``
   object whose ``parameters`` maps standard-parameter names to values, or lists
   ``{name, value}`` pairs): the robot with those parameters;
2. else the base model: the robot's nominal standard parameters π₀ moved by the least change that
   gives the identified base parameters, π = π₀ + C⁺ (β − C π₀), with C the base map and β the
   estimate (base parameters the fit dropped keep their nominal value). Torques, B(q), c and g depend
   on π only through C π, so every quantity equals the identified model's; only a positive-definite
   M is not guaranteed — the stages that need it say so and ask for consistent parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.analysis.cartesian import (
    SINGULAR_RTOL,
    TASK_ROWS,
    OperationalSpace,
    named_frame,
    operational_space,
)
from dynid.pipeline.analysis.configuration import check_configuration
from dynid.pipeline.analysis.coupling import CouplingAnalysis, analyze_coupling
from dynid.pipeline.analysis.linearize import Linearization, linearize_along, linearize_at, with_output
from dynid.pipeline.common.atomic import atomic_path
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import model_with_parameters, parameter_vector
from dynid.pipeline.errors import LogFormatError, ModelFileError, ParameterFileError
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.stages.predict import check_model_matches


@dataclass(frozen=True)
class ModelInUse:
    """The robot model a stage computes with.

    model : RobotModel
    parameters : str   "nominal" (the robot file's), "consistent" or "base" (from model.json)
    source : str       the file the parameters came from
    coulomb_eps : float or None
        The Coulomb friction shape the model was identified with: None for sgn(q̇), else the ε of
        tanh(q̇/ε) (rad/s), so torques use the friction law the parameters belong to.
    """

    model: RobotModel
    parameters: str
    source: str
    coulomb_eps: float | None = None


def model_in_use(robot_path: str | Path, model_path: str | Path | None = None) -> ModelInUse:
    """The robot with nominal, consistent or base-model parameters (module docstring).

    Raises
    ------
    RobotFileError, ModelFileError
        A bad robot file; a bad model.json or one identified for another robot.
    """
    robot = load_robot(robot_path)
    if model_path is None:
        return ModelInUse(robot, "nominal", str(robot_path))
    model_path = Path(model_path)
    mf = read_model(model_path)
    check_model_matches(robot, mf, robot_path, model_path)
    if mf.consistent is not None:
        names = tuple(mf.consistent.parameters)
        try:
            model = model_with_parameters(
                robot, names, np.array([mf.consistent.parameters[k] for k in names])
            )
        except ParameterFileError as exc:
            raise ModelFileError(
                f"its consistent parameters do not fit {robot_path} ({exc.problem})", path=model_path
            ) from None
        return ModelInUse(model, "consistent", str(model_path), mf.options.coulomb_eps)
    base = mf.base
    nominal = parameter_vector(robot, mf.options)
    target = base.base_values(nominal)
    target[list(mf.columns)] = mf.values
    correction, *_ = np.linalg.lstsq(base.combination, target - base.combination @ nominal, rcond=None)
    model = model_with_parameters(robot, base.column_names, nominal + correction)
    return ModelInUse(model, "base", str(model_path), mf.options.coulomb_eps)


def _trajectory(model: RobotModel, path: str | Path) -> Log:
    traj = read_log_csv(path, joint_names=model.joint_names, refuse_missing=True)
    if traj.velocity is None or traj.acceleration is None:
        raise LogFormatError(
            "the trajectory needs qd_<joint> and qdd_<joint> columns",
            path=path,
            hint="Use a trajectory written by `dynid trajectory` (t, q_, qd_, qdd_ per joint)",
        )
    return traj


@dataclass(frozen=True)
class LimitExcess:
    """The first sample where a joint's feedforward torque exceeds its effort limit."""

    joint: str
    t_s: float
    torque: float
    limit: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"joint": self.joint, "t": self.t_s, "torque": self.torque, "limit": self.limit}


@dataclass(frozen=True)
class TorqueResult:
    """Feedforward torques of a desired trajectory.

    joints : tuple of str
    n_samples : int
    duration_s : float
    peak : ndarray, shape (n,)     max |u_d| per joint (N·m or N)
    peak_t_s : ndarray, shape (n,) when it occurs (s from the trajectory's start)
    effort : ndarray, shape (n,)   effort limits (inf: none)
    excess : tuple of LimitExcess  the first exceedance of each joint that exceeds its limit
    parameters : str               "nominal", "consistent" or "base"
    """

    joints: tuple[str, ...]
    n_samples: int
    duration_s: float
    peak: np.ndarray
    peak_t_s: np.ndarray
    effort: np.ndarray
    excess: tuple[LimitExcess, ...]
    parameters: str

    def limit_messages(self) -> list[str]:
        """One sentence per joint whose torque exceeds its effort limit (the --check-torques gate)."""
        return [
            f"{e.joint} needs {e.torque:.4g} at t = {e.t_s:.4g} s, beyond its effort limit {e.limit:.4g}"
            for e in self.excess
        ]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "joints": list(self.joints),
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "peak": self.peak.tolist(),
            "peak_t": self.peak_t_s.tolist(),
            "effort": [float(e) if np.isfinite(e) else None for e in self.effort],
            "exceeded": [e.to_dict() for e in self.excess],
            "parameters": self.parameters,
        }


def _feedforward_section(robot_path: str | Path, use: ModelInUse) -> dict[str, str]:
    """What a feedforward torque file records of the model it used."""
    return {"robot": str(robot_path), "parameters": use.parameters, "source": use.source}


def feedforward_torques(
    robot_path: str | Path,
    trajectory_path: str | Path,
    output: str | Path,
    model_path: str | Path | None = None,
) -> TorqueResult:
    """u_d = (B + B_m) q̈_d + c + g + F_v q̇_d + F_c sgn(q̇_d) + F_o along TRAJ.csv, written as a canonical CSV.

    The output has the trajectory's time axis and columns t, q_, qd_, qdd_, tau_ per joint (a state file).
    """
    use = model_in_use(robot_path, model_path)
    model = use.model
    traj = _trajectory(model, trajectory_path)
    # `_trajectory` refused a trajectory without them
    assert traj.velocity is not None
    assert traj.acceleration is not None
    tau = inverse_dynamics(
        model, traj.position, traj.velocity, traj.acceleration, coulomb_eps=use.coulomb_eps
    )
    t = traj.t
    effort = model.limit_array("effort")
    over = np.abs(tau) > effort
    excess = []
    for j in np.flatnonzero(over.any(axis=0)):
        k = int(np.argmax(over[:, j]))
        excess.append(LimitExcess(model.joint_names[j], float(t[k]), float(tau[k, j]), float(effort[j])))
    peak_idx = np.argmax(np.abs(tau), axis=0) if len(t) else np.zeros(model.n_dof, dtype=int)
    write_log_csv(
        output,
        traj.replace(
            effort=tau,
            source=str(trajectory_path),
            record=LogRecord(sections={"feedforward": _feedforward_section(robot_path, use)}),
        ),
    )
    return TorqueResult(
        joints=model.joint_names,
        n_samples=traj.n_samples,
        duration_s=float(t[-1]) if len(t) else 0.0,
        peak=np.abs(tau[peak_idx, np.arange(model.n_dof)]),
        peak_t_s=t[peak_idx],
        effort=effort,
        excess=tuple(excess),
        parameters=use.parameters,
    )


def linearize_equilibrium(
    robot_path: str | Path, q: object, model_path: str | Path | None = None, *, frame: str | None = None
) -> Linearization:
    """The linear model at (q_e, 0) of the robot (nominal or identified); with `frame`, the output
    equation of that frame's pose (`with_output`)."""
    model = model_in_use(robot_path, model_path).model
    ref = None if frame is None else named_frame(model, frame)
    lin = linearize_at(model, check_configuration(model, q, what="--at"))
    return lin if ref is None else with_output(model, lin, ref)


@dataclass(frozen=True)
class TrajectoryLinearizationResult:
    """What `linearize_trajectory` wrote: the file and the spread of A's eigenvalues' real parts."""

    output: str
    n_samples: int
    joints: tuple[str, ...]
    max_real_eigenvalue: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "output": self.output,
            "n_samples": self.n_samples,
            "joints": list(self.joints),
            "max_real_eigenvalue": self.max_real_eigenvalue,
        }


def linearize_trajectory(
    robot_path: str | Path,
    trajectory_path: str | Path,
    output: str | Path,
    model_path: str | Path | None = None,
    *,
    frame: str | None = None,
) -> TrajectoryLinearizationResult:
    """A(t), B(t) along TRAJ.csv, written to an .npz (t, q, u, A, B, joints; no pickles); with
    `frame`, also C(t) (N, 6, 2n) of that frame's pose and its name (`frame`)."""
    use = model_in_use(robot_path, model_path)
    model = use.model
    ref = None if frame is None else named_frame(model, frame)
    traj = _trajectory(model, trajectory_path)
    # `_trajectory` refused a trajectory without them
    assert traj.velocity is not None
    assert traj.acceleration is not None
    lin = linearize_along(
        model, traj.t, traj.position, traj.velocity, traj.acceleration, coulomb_eps=use.coulomb_eps
    )
    joints = np.array(lin.joints)
    with atomic_path(output) as tmp, open(tmp, "wb") as handle:
        if ref is None:
            np.savez(handle, t=lin.t, q=lin.q, u=lin.u, A=lin.A, B=lin.B, joints=joints)
        else:
            c = with_output(model, lin, ref).C
            assert c is not None  # `with_output` sets it
            frame_name = np.array(ref.name)
            np.savez(
                handle, t=lin.t, q=lin.q, u=lin.u, A=lin.A, B=lin.B, joints=joints, C=c, frame=frame_name
            )
    eig = np.linalg.eigvals(lin.A) if lin.A.shape[0] else np.zeros((0, 1))
    return TrajectoryLinearizationResult(str(output), traj.n_samples, lin.joints, float(eig.real.max()))


def cartesian_model(
    robot_path: str | Path,
    q: object,
    qd: object | None = None,
    *,
    frame: str | None = None,
    point: tuple[float, ...] | None = None,
    rows: tuple[str, ...] = TASK_ROWS,
    damping: float = 0.0,
    singular_rtol: float = SINGULAR_RTOL,
    model_path: str | Path | None = None,
) -> OperationalSpace:
    """The operational-space model of a frame at (q, q̇) (q̇ = 0 when not given)."""
    model = model_in_use(robot_path, model_path).model
    qv = check_configuration(model, q, what="--at")
    qdv = np.zeros(model.n_dof) if qd is None else check_configuration(model, qd, what="--qd", limits=False)
    return operational_space(
        model, qv, qdv, frame=frame, point=point, rows=rows, damping=damping, singular_rtol=singular_rtol
    )


def coupling_analysis(
    robot_path: str | Path,
    *,
    n_samples: int,
    seed: int,
    output: str | Path | None = None,
    model_path: str | Path | None = None,
) -> CouplingAnalysis:
    """Analyze coupling and gravity over the workspace; write the report (.md/.html) to `output` if given."""
    from dynid.pipeline.analysis.report import write_analysis

    model = model_in_use(robot_path, model_path).model
    result = analyze_coupling(model, n_samples, np.random.default_rng(seed))
    if output is not None:
        write_analysis(output, result)
    return result
