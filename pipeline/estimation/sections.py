"""The typed sections of an identified model: what a stack and a model.json record besides the
estimate itself.

Each section is a frozen dataclass that travels between the stages as it is; `to_dict` and
`from_dict` are the only places where it meets JSON (a regressor .npz header, model.json). A
fact has one home here: how a log's states were made is its `LogEntry.differentiation`, the
settings `predict` replays are `ModelFile.differentiation`, the fit's figures are `FitMetrics`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.logs.info import StretchSummary
from dynid.pipeline.logs.records import IngestRecord
from dynid.pipeline.model.robot import DRIVE_NAMES, INERTIAL_NAMES
from dynid.pipeline.signal.records import DifferentiationRecord


def _floats(values: Sequence[object] | np.ndarray | None) -> tuple[float, ...]:
    return () if values is None else tuple(float(v) for v in values)  # type: ignore[arg-type]  # JSON numbers


def _optional_float(value: object) -> float | None:
    return None if value is None else float(value)  # type: ignore[arg-type]  # a JSON number


def _mapping(value: object) -> Mapping[str, Any]:
    return value if isinstance(value, Mapping) else {}


@dataclass(frozen=True)
class RobotRecord:
    """The robot file a stack or model was made with: its path, the model's name, its SHA-256."""

    path: str
    name: str
    sha256: str

    def to_dict(self) -> dict[str, str]:
        return {"path": self.path, "name": self.name, "sha256": self.sha256}

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> RobotRecord:
        return cls(str(data.get("path", "")), str(data.get("name", "")), str(data.get("sha256", "")))


@dataclass(frozen=True)
class LogEntry:
    """One log (or one time window of a log) that entered a stack, and how its states were made.

    path : the log file; n_samples : the states it gave to the stack;
    window : the ``--window``/``--window-abs`` text of this part (None: the whole log);
    ingest : how the log was read; differentiation : how its states were made (None: the log
    held ready-made states); stretches : its static and saturated stretches (None: not looked
    for; stored under the key ``segments`` in files).
    """

    path: str
    n_samples: int
    ingest: IngestRecord | None = None
    differentiation: DifferentiationRecord | None = None
    window: str | None = None
    stretches: StretchSummary | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"path": self.path, "n_samples": self.n_samples}
        if self.window is not None:
            out["window"] = self.window
        if self.stretches is not None:
            out["segments"] = self.stretches.to_dict()
        out["ingest"] = None if self.ingest is None else self.ingest.to_dict()
        # "differentiate", as in every sidecar: the entry is written into state files' sidecars too.
        out["differentiate"] = {} if self.differentiation is None else self.differentiation.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, object], *, source: str | Path | None = None) -> LogEntry:
        """From a model.json's or a state file's sidecar's entry (``differentiate``: {} for none)."""
        ingest = data.get("ingest")
        diff = data.get("differentiate")
        stretches = data.get("segments")
        return cls(
            path=str(data.get("path", "")),
            n_samples=int(data.get("n_samples", 0)),  # type: ignore[call-overload]  # a JSON integer
            ingest=IngestRecord.from_dict(ingest) if isinstance(ingest, Mapping) and ingest else None,
            differentiation=(
                DifferentiationRecord.from_dict(diff, source=None if source is None else str(source))
                if isinstance(diff, Mapping) and diff
                else None
            ),
            window=None if data.get("window") is None else str(data["window"]),
            stretches=StretchSummary.from_dict(stretches) if isinstance(stretches, Mapping) else None,
        )


@dataclass(frozen=True)
class RowSelectionSummary:
    """Which rows entered each joint's equations: the threshold and per joint the rows kept."""

    min_speed: float | tuple[float, ...]
    rows_kept: tuple[int, ...]
    fraction_kept: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        speed = list(self.min_speed) if isinstance(self.min_speed, tuple) else self.min_speed
        return {
            "min_speed": speed,
            "rows_kept": list(self.rows_kept),
            "fraction_kept": list(self.fraction_kept),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RowSelectionSummary:
        speed = data.get("min_speed", 0.0)
        return cls(
            min_speed=_floats(speed) if isinstance(speed, list | tuple) else float(speed),
            rows_kept=tuple(int(v) for v in data.get("rows_kept", ())),
            fraction_kept=_floats(data.get("fraction_kept", ())),
        )


@dataclass(frozen=True)
class DataSummary:
    """What a stack was made of: samples, duration, rate, effort kind, the logs and their records.

    source : the logs (and topics) in words; robot : the robot file (None until a stage that
    knows it records it); seed : the seed of the base-parameter analysis; logs : one entry per
    log or window, in stacking order; row_selection : the rows kept per joint (None: all).
    """

    n_samples: int
    duration_s: float
    rate_hz: float | None
    source: str
    effort_kind: str
    logs: tuple[LogEntry, ...] = ()
    robot: RobotRecord | None = None
    seed: int | None = None
    row_selection: RowSelectionSummary | None = None
    merged: tuple[str, ...] = ()
    """The regressor files a merged stack was made of (`estimation.merge`), () otherwise."""

    @property
    def first_differentiation(self) -> DifferentiationRecord | None:
        """How the first log's states were made (what the report describes), or None."""
        return self.logs[0].differentiation if self.logs else None

    def to_dict(self, *, with_robot: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "source": self.source,
            "effort_kind": self.effort_kind,
            "logs": [g.to_dict() for g in self.logs],
        }
        if with_robot and self.robot is not None:
            out["robot"] = self.robot.to_dict()
        if self.seed is not None:
            out["seed"] = self.seed
        if self.row_selection is not None:
            out["row_selection"] = self.row_selection.to_dict()
        if self.merged:
            out["merged"] = list(self.merged)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str | Path | None = None) -> DataSummary:
        """From schema 2, or from schema 1, whose ``states`` held the first log's records when the
        stack came from a state file with no ``logs`` list."""
        logs = tuple(
            LogEntry.from_dict(g, source=source) for g in data.get("logs") or () if isinstance(g, Mapping)
        )
        if not logs:
            logs = entry_of_states(
                _mapping(data.get("states")), str(data.get("source") or ""), int(data.get("n_samples") or 0)
            )
        robot = data.get("robot")
        selection = data.get("row_selection")
        rate = data.get("rate_hz")
        return cls(
            n_samples=int(data.get("n_samples") or 0),
            duration_s=float(data.get("duration_s") or 0.0),
            rate_hz=None if rate is None else float(rate),
            source=str(data.get("source") or ""),
            effort_kind=str(data.get("effort_kind") or "torque"),
            logs=logs,
            robot=RobotRecord.from_dict(robot) if isinstance(robot, Mapping) and robot else None,
            seed=None if data.get("seed") is None else int(data["seed"]),
            row_selection=RowSelectionSummary.from_dict(selection)
            if isinstance(selection, Mapping)
            else None,
            merged=tuple(str(m) for m in data.get("merged") or ()),
        )


def entry_of_states(
    states: Mapping[str, Any], path: str, n_samples: int, *, source: str | Path | None = None
) -> tuple[LogEntry, ...]:
    """The log entries a state file's sidecar document records: its ``logs`` when it lists them
    (identify writes them), else one entry for the file itself (how it was read, how its states
    were made); () for a document without either."""
    if not states:
        return ()
    logs = states.get("logs")
    if isinstance(logs, list) and logs:
        return tuple(LogEntry.from_dict(g, source=source) for g in logs if isinstance(g, Mapping))
    ingest = states.get("read") or states.get("ingest")
    entry = {
        "path": path,
        "n_samples": n_samples,
        "ingest": ingest if isinstance(ingest, Mapping) else None,
        "differentiate": states.get("differentiate"),
    }
    return (LogEntry.from_dict(entry, source=source),)


@dataclass(frozen=True)
class JointFit:
    """One joint's fit: residual RMS, relative RMS, torque RMS (N·m or N), OLS σ, WLS weight,
    the residuals' integrated autocorrelation time (samples), position range, velocity RMS."""

    joint: str
    rms: float
    rel_rms: float
    torque_rms: float
    sigma: float
    weight: float
    residual_tau: float = 1.0
    q_range: float | None = None
    qd_rms: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "joint": self.joint,
            "rms": self.rms,
            "rel_rms": self.rel_rms,
            "torque_rms": self.torque_rms,
            "sigma": self.sigma,
            "weight": self.weight,
            "residual_tau": self.residual_tau,
        }
        if self.q_range is not None:
            out["q_range"] = self.q_range
        if self.qd_rms is not None:
            out["qd_rms"] = self.qd_rms
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JointFit:
        return cls(
            joint=str(data["joint"]),
            rms=float(data["rms"]),
            rel_rms=float(data["rel_rms"]),
            torque_rms=float(data.get("torque_rms", np.nan)),
            sigma=float(data.get("sigma", np.nan)),
            weight=float(data.get("weight", 1.0)),
            residual_tau=float(data.get("residual_tau", 1.0)),
            q_range=_optional_float(data.get("q_range")),
            qd_rms=_optional_float(data.get("qd_rms")),
        )


@dataclass(frozen=True)
class FitMetrics:
    """The fit's quality figures (see `estimation.estimate.Estimate`): condition numbers raw and
    column-scaled, smallest singular values, relative error ‖ū − Ȳβ‖/‖ū‖, structural rank r,
    standard columns p, data rank and its tolerance, equations (rows) and samples, per joint."""

    cond: float
    cond_scaled: float
    sv_min: float
    sv_min_scaled: float
    singular_values: tuple[float, ...]
    relative_error: float
    rank: int
    n_columns: int
    data_rank: int
    data_rtol: float
    data_relative_singular_values: tuple[float, ...]
    n_rows: int
    n_samples: int
    per_joint: tuple[JointFit, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "cond": self.cond,
            "cond_scaled": self.cond_scaled,
            "sv_min": self.sv_min,
            "sv_min_scaled": self.sv_min_scaled,
            "singular_values": list(self.singular_values),
            "relative_error": self.relative_error,
            "rank": self.rank,
            "n_columns": self.n_columns,
            "data_rank": self.data_rank,
            "data_rtol": self.data_rtol,
            "data_relative_singular_values": list(self.data_relative_singular_values),
            "n_rows": self.n_rows,
            "n_samples": self.n_samples,
            "per_joint": [r.to_dict() for r in self.per_joint],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FitMetrics:
        def number(key: str) -> float:
            value = data.get(key)
            return float("inf") if value is None else float(value)

        return cls(
            cond=number("cond"),
            cond_scaled=number("cond_scaled"),
            sv_min=number("sv_min"),
            sv_min_scaled=number("sv_min_scaled"),
            singular_values=_floats(data.get("singular_values")),
            relative_error=number("relative_error"),
            rank=int(data["rank"]),
            n_columns=int(data["n_columns"]),
            data_rank=int(data["data_rank"]),
            data_rtol=number("data_rtol"),
            data_relative_singular_values=_floats(data.get("data_relative_singular_values")),
            n_rows=int(data.get("n_rows") or 0),
            n_samples=int(data.get("n_samples") or 0),
            per_joint=tuple(JointFit.from_dict(r) for r in data.get("per_joint") or ()),
        )


@dataclass(frozen=True)
class IVSummary:
    """How an IDIM-IV refinement ran (`identify --estimator iv`)."""

    iterations: int
    relative_changes: tuple[float, ...]
    converged: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "estimator": "iv",
            "iterations": self.iterations,
            "relative_changes": list(self.relative_changes),
            "converged": self.converged,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> IVSummary:
        return cls(
            int(data.get("iterations", 0)), _floats(data.get("relative_changes")), bool(data.get("converged"))
        )


@dataclass(frozen=True, eq=False)
class EstimationRecord(ArrayValue):
    """How the estimate was made beyond its values: the weighting, the OLS values (r',), σ under
    white residuals (r',), the per-joint OLS σ and WLS weights (n,), the base parameters left out
    as unexcited and why, each parameter's torque-relative figure ρ in % (None: not finite), and
    the IV refinement (None: least squares), and the bias the rows near velocity reversals leave
    (r', in σ; None: not measured)."""

    weighting: str
    ols_values: np.ndarray
    std_white: np.ndarray
    joint_sigma: np.ndarray
    weights: np.ndarray
    dropped: tuple[str, ...] = ()
    data_rank_reasons: tuple[str, ...] = ()
    torque_rel_pct: tuple[float | None, ...] | None = None
    iv: IVSummary | None = None
    reversal_bias: np.ndarray | None = None

    def to_dict(self, columns: Sequence[int]) -> dict[str, Any]:
        out: dict[str, Any] = {
            "columns": list(columns),
            "weighting": self.weighting,
            "ols_values": self.ols_values.tolist(),
            "std_white": self.std_white.tolist(),
            "joint_sigma": self.joint_sigma.tolist(),
            "weights": self.weights.tolist(),
            "dropped": list(self.dropped),
            "data_rank_reasons": list(self.data_rank_reasons),
        }
        if self.torque_rel_pct is not None:
            out["torque_rel_pct"] = list(self.torque_rel_pct)
        if self.iv is not None:
            out["iv"] = self.iv.to_dict()
        if self.reversal_bias is not None:
            out["reversal_bias"] = self.reversal_bias.tolist()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EstimationRecord:
        """From schema 2, or schema 1's ``estimate`` (the IV keys at its top level)."""
        rho = data.get("torque_rel_pct")
        bias = data.get("reversal_bias")
        iv = data.get("iv")
        if iv is None and data.get("estimator") == "iv":
            iv = data
        return cls(
            weighting=str(data.get("weighting", "")),
            ols_values=np.asarray(data.get("ols_values", ()), dtype=float),
            std_white=np.asarray(data.get("std_white", ()), dtype=float),
            joint_sigma=np.asarray(data.get("joint_sigma", ()), dtype=float),
            weights=np.asarray(data.get("weights", ()), dtype=float),
            dropped=tuple(str(d) for d in data.get("dropped") or ()),
            data_rank_reasons=tuple(str(r) for r in data.get("data_rank_reasons") or ()),
            torque_rel_pct=None if rho is None else tuple(_optional_float(v) for v in rho),
            iv=IVSummary.from_dict(iv) if isinstance(iv, Mapping) else None,
            reversal_bias=None if bias is None else np.asarray(bias, dtype=float),
        )


@dataclass(frozen=True)
class JointError:
    """One joint's prediction error on a log: RMS, relative RMS, peak |error|, torque RMS."""

    joint: str
    rms: float
    rel_rms: float
    torque_rms: float
    max_abs: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"joint": self.joint, "rms": self.rms, "rel_rms": self.rel_rms}
        if self.max_abs is not None:
            out["max_abs"] = self.max_abs
        out["torque_rms"] = self.torque_rms
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JointError:
        return cls(
            joint=str(data["joint"]),
            rms=float(data["rms"]),
            rel_rms=float(data["rel_rms"]),
            torque_rms=float(data["torque_rms"]),
            max_abs=_optional_float(data.get("max_abs")),
        )


@dataclass(frozen=True)
class ValidationEntry:
    """The model's errors on one validation log (`identify --validate LOG`)."""

    log: str
    n_samples: int
    relative_error: float
    per_joint: tuple[JointError, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "log": self.log,
            "n_samples": self.n_samples,
            "relative_error": self.relative_error,
            "per_joint": [r.to_dict() for r in self.per_joint],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ValidationEntry:
        return cls(
            log=str(data.get("log", "")),
            n_samples=int(data.get("n_samples") or 0),
            relative_error=float(data.get("relative_error", np.nan)),
            per_joint=tuple(JointError.from_dict(r) for r in data.get("per_joint") or ()),
        )


@dataclass(frozen=True, eq=False)
class TraceRecord(ArrayValue):
    """A strided subset of the fit's samples for plots (display data, 6 significant digits):
    t (k,) in s, measured and predicted torques (k, n), velocities (k, n) or None."""

    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    velocity: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "t": self.t.tolist(),
            "measured": self.measured.tolist(),
            "predicted": self.predicted.tolist(),
        }
        if self.velocity is not None:
            out["velocity"] = self.velocity.tolist()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TraceRecord:
        t = np.asarray(data.get("t", ()), dtype=float)

        def matrix(key: str) -> np.ndarray:
            return np.asarray(data.get(key, ()), dtype=float).reshape(t.size, -1)

        velocity = matrix("velocity") if "velocity" in data else None
        return cls(t, matrix("measured"), matrix("predicted"), velocity)


def round6(arr: np.ndarray) -> np.ndarray:
    """6 significant digits, for display-only trace data."""
    a = np.asarray(arr, dtype=float)
    if not a.size:
        return a
    return np.vectorize(lambda v: float(f"{v:.6g}"), otypes=[float])(a)


@dataclass(frozen=True)
class ConsistentLink:
    """One body's physically consistent parameters: mass (kg), COM (m) and inertia about the COM
    (kg·m², body frame), the 10 standard parameters about the body frame origin (`INERTIAL_NAMES`
    order), the smallest eigenvalue of its pseudo-inertia, and where they come from (data, the
    robot file's prior, or both: per standard parameter the data's share)."""

    joint: str
    link: str
    mass: float
    com: tuple[float, float, float]
    inertia_com: tuple[tuple[float, ...], ...]
    standard: tuple[float, ...]
    pseudo_inertia_min_eigenvalue: float
    source: str
    resolution: tuple[float, ...]
    from_data: tuple[str, ...]
    from_prior: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "joint": self.joint,
            "link": self.link,
            "mass": self.mass,
            "com": list(self.com),
            "inertia_com": [list(row) for row in self.inertia_com],
            "standard": dict(zip(INERTIAL_NAMES, self.standard, strict=True)),
            "pseudo_inertia_min_eigenvalue": self.pseudo_inertia_min_eigenvalue,
            "source": self.source,
            "resolution": dict(zip(INERTIAL_NAMES, self.resolution, strict=True)),
            "from_data": list(self.from_data),
            "from_prior": list(self.from_prior),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ConsistentLink:
        com = _floats(data["com"])
        resolution = _mapping(data.get("resolution"))
        return cls(
            joint=str(data["joint"]),
            link=str(data.get("link", "")),
            mass=float(data["mass"]),
            com=(com[0], com[1], com[2]),
            inertia_com=tuple(_floats(row) for row in data["inertia_com"]),
            standard=tuple(float(data["standard"][k]) for k in INERTIAL_NAMES),
            pseudo_inertia_min_eigenvalue=float(data["pseudo_inertia_min_eigenvalue"]),
            source=str(data.get("source", "")),
            resolution=tuple(float(resolution.get(k, np.nan)) for k in INERTIAL_NAMES),
            from_data=tuple(str(v) for v in data.get("from_data") or ()),
            from_prior=tuple(str(v) for v in data.get("from_prior") or ()),
        )


@dataclass(frozen=True)
class ConsistentDrive:
    """One joint's consistent drive parameters, in `DRIVE_NAMES` order (rotor inertia, friction)."""

    joint: str
    values: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"joint": self.joint, **dict(zip(DRIVE_NAMES, self.values, strict=True))}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ConsistentDrive:
        return cls(str(data["joint"]), tuple(float(data[k]) for k in DRIVE_NAMES))


@dataclass(frozen=True)
class MisfitEntry:
    """One base parameter: the estimate, what the consistent parameters give, and the gap in σ."""

    name: str
    estimate: float
    consistent: float
    z: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "estimate": self.estimate, "consistent": self.consistent, "z": self.z}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MisfitEntry:
        return cls(str(data["name"]), float(data["estimate"]), float(data["consistent"]), float(data["z"]))


@dataclass(frozen=True)
class Misfit:
    """How far the consistent parameters miss the estimate: RMS and worst |z| in σ, the gate."""

    rms_sigma: float
    max_abs_z: float
    gate_sigma: float | None
    per_parameter: tuple[MisfitEntry, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "rms_sigma": self.rms_sigma,
            "max_abs_z": self.max_abs_z,
            "gate_sigma": self.gate_sigma,
            "per_parameter": [p.to_dict() for p in self.per_parameter],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Misfit:
        return cls(
            float(data["rms_sigma"]),
            float(data["max_abs_z"]),
            _optional_float(data.get("gate_sigma")),
            tuple(MisfitEntry.from_dict(p) for p in data.get("per_parameter") or ()),
        )


@dataclass(frozen=True)
class JointCost:
    """One joint's torque RMS error of the base and the consistent model (N·m or N), relative to
    the torque RMS (None when the torque is zero), and the growth in %."""

    joint: str
    base_rms: float
    consistent_rms: float
    base_rel_rms: float | None
    consistent_rel_rms: float | None
    increase_pct: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "joint": self.joint,
            "base_rms": self.base_rms,
            "consistent_rms": self.consistent_rms,
            "base_rel_rms": self.base_rel_rms,
            "consistent_rel_rms": self.consistent_rel_rms,
            "increase_pct": self.increase_pct,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JointCost:
        return cls(
            str(data["joint"]),
            float(data["base_rms"]),
            float(data["consistent_rms"]),
            _optional_float(data.get("base_rel_rms")),
            _optional_float(data.get("consistent_rel_rms")),
            float(data.get("increase_pct", 0.0)),
        )


@dataclass(frozen=True)
class CostRecord:
    """What consistency costs in torque accuracy on one data set ("fit data" or a log's path)."""

    source: str
    per_joint: tuple[JointCost, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "per_joint": [r.to_dict() for r in self.per_joint]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CostRecord:
        return cls(
            str(data.get("source", "")), tuple(JointCost.from_dict(r) for r in data.get("per_joint") or ())
        )


@dataclass(frozen=True)
class ConsistentSection:
    """model.json's physically consistent standard parameters (`dynid physical`).

    method : how they were found; prior : the robot file whose values filled what the data do not
    determine; links, drives : per body and joint; parameters : the standard parameters by
    regressor column name (what `stages.use.model_in_use` evaluates); misfit : the gap to the
    estimate; cost : the torque accuracy they cost, per data set.
    """

    method: str
    prior: RobotRecord
    links: tuple[ConsistentLink, ...]
    drives: tuple[ConsistentDrive, ...]
    parameters: Mapping[str, float]
    misfit: Misfit | None
    cost: tuple[CostRecord, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "prior": {"path": self.prior.path, "sha256": self.prior.sha256},
            "links": [link.to_dict() for link in self.links],
            "drives": [d.to_dict() for d in self.drives],
            "parameters": dict(self.parameters),
            "misfit": None if self.misfit is None else self.misfit.to_dict(),
            "cost": [c.to_dict() for c in self.cost],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ConsistentSection:
        """Raises KeyError, TypeError or ValueError on a malformed section (the reader names the
        file). A section of hand-made parameters alone (name → value, or a list of {name, value})
        is read too: `model_in_use` evaluates them; `export` needs the links and drives."""
        prior = _mapping(data.get("prior"))
        misfit = data.get("misfit")
        return cls(
            method=str(data.get("method", "")),
            prior=RobotRecord(str(prior.get("path", "")), "", str(prior.get("sha256", ""))),
            links=tuple(ConsistentLink.from_dict(link) for link in data.get("links") or ()),
            drives=tuple(ConsistentDrive.from_dict(d) for d in data.get("drives") or ()),
            parameters=_named_values(data["parameters"]),
            misfit=Misfit.from_dict(misfit) if isinstance(misfit, Mapping) else None,
            cost=tuple(CostRecord.from_dict(c) for c in data.get("cost") or ()),
        )


def _named_values(params: object) -> dict[str, float]:
    if isinstance(params, Mapping):
        return {str(k): float(v) for k, v in params.items()}
    if isinstance(params, list):
        return {str(p["name"]): float(p["value"]) for p in params}
    raise TypeError(f"consistent parameters must be an object or a list, not {type(params).__name__}")


@dataclass(frozen=True)
class DriveGains:
    """Identified gains k (n,) in N·m/A (N/A) with σ (n,), and how they were found."""

    joint_names: tuple[str, ...]
    gains: np.ndarray
    std: np.ndarray
    payload_log: str
    payload_mass_kg: float
    payload_com_m: tuple[float, float, float]
    correlation_time: float
    n_samples: tuple[int, int] = field(default=(0, 0))

    @property
    def rel_std_pct(self) -> np.ndarray:
        return 100 * self.std / np.abs(self.gains)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": "known added mass (Gautier & Briot 2014): unloaded and loaded logs of one motion",
            "units": "N·m/A (N/A for prismatic joints)",
            "payload": {
                "log": self.payload_log,
                "mass_kg": self.payload_mass_kg,
                "com_m": list(self.payload_com_m),
            },
            "n_samples": {"unloaded": self.n_samples[0], "loaded": self.n_samples[1]},
            "correlation_time": self.correlation_time,
            "per_joint": [
                {"joint": j, "gain": float(g), "std": float(s), "rel_std_pct": float(p)}
                for j, g, s, p in zip(self.joint_names, self.gains, self.std, self.rel_std_pct, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DriveGains:
        """From model.json's ``drive_gains`` (KeyError, TypeError, ValueError when malformed)."""
        payload = data["payload"]
        com = [float(v) for v in payload["com_m"]]
        counts = data.get("n_samples") or {}
        rows = data["per_joint"]
        return cls(
            joint_names=tuple(str(r["joint"]) for r in rows),
            gains=np.array([float(r["gain"]) for r in rows]),
            std=np.array([float(r["std"]) for r in rows]),
            payload_log=str(payload["log"]),
            payload_mass_kg=float(payload["mass_kg"]),
            payload_com_m=(com[0], com[1], com[2]),
            correlation_time=float(data["correlation_time"]),
            n_samples=(int(counts.get("unloaded", 0)), int(counts.get("loaded", 0))),
        )
