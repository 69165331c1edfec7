"""model.json: an identified model as plain JSON a user can read.

Layout, schema 2 (keys sorted on disk)::

    format, schema, dynid_version    "dynid-model", the layout version (2), the dynid that wrote it
    schema_version   the layout version again (2), under the key every dynid JSON output has
    robot            {path, name, sha256}                 the robot file the model was fitted with
    joint_names      [...]
    regressor        {columns: [...], options: {friction, coulomb_eps, armature}}
    base             {names, independent, combination (r×p), definitions ["joint1.IzzR = …"],
                      unidentifiable, rank, rtol, tol, singular_values, column_rms, n_states}
    parameters       [{name, definition, value, std, rel_std_pct, torque_rel_pct, flag}]   the estimate
    covariance       r'×r' matrix (same order as parameters)
    estimation       {columns, weighting, ols_values, std_white, joint_sigma, weights, dropped,
                      data_rank_reasons, torque_rel_pct, [iv], [reversal_bias]}
    metrics          {cond, cond_scaled, sv_min, sv_min_scaled, singular_values, relative_error, rank,
                      n_columns, data_rank, data_rtol, n_rows, n_samples,
                      per_joint: [{joint, rms, rel_rms, torque_rms, sigma, weight, residual_tau, ...}]}
    validation       [{log, n_samples, relative_error, per_joint}]   errors on `--validate` logs
    data             {n_samples, duration_s, rate_hz, source, effort_kind, seed, row_selection,
                      logs: [{path, n_samples, window, segments, ingest, differentiate}]}: each
                     log (or window) fitted, how it was read and how its states were made
    differentiation  {config}: the settings `predict` replays on a raw log (a DifferentiationConfig,
                     automatic cutoffs replaced by the ones chosen); null when the model was fitted
                     on ready-made states
    ingest           the IngestConfig used (null for canonical input)
    trace            {t, measured, predicted, velocity}: a strided subset of samples for the
                     report's plots, rounded to 6 significant digits (display data only)
    consistent       (optional) physically consistent standard parameters (`dynid physical`)
    drive_gains      (optional) identified current-to-torque gains with σ (`--drive-gains identify`)
    cutoff_selection (optional) the cross-validation curve behind the chosen cutoffs
                     (`estimation.crossval.CutoffSelection`: candidates, held-out error per joint,
                     standard errors, chosen and best cutoffs)

Schema 1 files (dynid 0.1 before the typed sections) are migrated on load: ``estimate`` became
``estimation``, ``metrics.validation`` became ``validation``, ``data.states`` and
``differentiation.resolved`` (two copies of the first log's record) are gone.

β for the estimated parameters gives predicted torques τ = Ȳ[:, base.independent][:, columns]·β.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import DynidError, ModelFileError
from dynid.pipeline.estimation.base_params import BaseParameters
from dynid.pipeline.estimation.crossval import CutoffSelection
from dynid.pipeline.estimation.estimate import Estimate, quality_flag
from dynid.pipeline.estimation.quality import torque_flag, torque_relative_pct
from dynid.pipeline.estimation.sections import (
    ConsistentSection,
    DataSummary,
    DriveGains,
    EstimationRecord,
    FitMetrics,
    JointFit,
    RobotRecord,
    TraceRecord,
    ValidationEntry,
    round6,
)
from dynid.pipeline.estimation.stack import Stack
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.records import DifferentiationRecord

MODEL_FORMAT = "dynid-model"
MODEL_SCHEMA = 2
"""The model.json layout this dynid writes (the ``schema`` key)."""
READABLE_SCHEMAS = (1, 2)
"""The layouts it reads (1 is migrated on load)."""


def dynid_version() -> str:
    """The installed dynid version (0.0.0 from a source tree without install)."""
    try:
        return version("dynid")
    except PackageNotFoundError:  # pragma: no cover
        return "0.0.0"


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def robot_record(name: str, robot_path: str | Path) -> RobotRecord:
    """The record of a robot file: its path, the model's name and the file's SHA-256 ("" if absent)."""
    path = Path(robot_path)
    return RobotRecord(str(path), name, file_sha256(path) if path.is_file() else "")


@dataclass(frozen=True, eq=False)
class ModelFile(ArrayValue):
    """An identified model, as read from or written to model.json (see the module docstring).

    `columns` are indices into `base.independent` of the estimated parameters (all r unless
    some were dropped as unexcited); `values`, `std`, `rel_std_pct` and `covariance` follow them.
    `differentiation` is what `predict` replays on a raw log (None: fitted on ready-made states);
    how each fitted log's states were made is in `data.logs`.
    """

    robot: RobotRecord
    joint_names: tuple[str, ...]
    options: RegressorOptions
    base: BaseParameters
    names: tuple[str, ...]
    columns: tuple[int, ...]
    values: np.ndarray
    std: np.ndarray
    rel_std_pct: np.ndarray
    covariance: np.ndarray
    estimation: EstimationRecord
    metrics: FitMetrics
    data: DataSummary
    differentiation: DifferentiationConfig | None = None
    ingest: IngestConfig | None = None
    trace: TraceRecord | None = None
    validation: tuple[ValidationEntry, ...] = ()
    consistent: ConsistentSection | None = None
    drive_gains: DriveGains | None = None
    cutoff_selection: CutoffSelection | None = None
    dynid_version: str = ""

    @property
    def robot_path(self) -> str:
        return self.robot.path

    @property
    def robot_name(self) -> str:
        return self.robot.name

    @property
    def robot_sha256(self) -> str:
        return self.robot.sha256

    @property
    def weighting(self) -> str:
        return self.estimation.weighting

    @property
    def cond(self) -> float:
        """Condition number of the (weighted) base regressor."""
        return self.metrics.cond

    @property
    def cond_scaled(self) -> float:
        """Condition number of the column-scaled (weighted) base regressor (inf when unknown)."""
        return self.metrics.cond_scaled

    @property
    def sv_min(self) -> float:
        """Smallest singular value of the (weighted) base regressor."""
        return self.metrics.sv_min

    @property
    def relative_error(self) -> float:
        """‖ū − Ȳβ‖ / ‖ū‖ of the fit."""
        return self.metrics.relative_error

    @property
    def rank(self) -> int:
        """Number of structural base parameters r."""
        return self.metrics.rank

    @property
    def n_columns(self) -> int:
        """Number of standard regressor columns p."""
        return self.metrics.n_columns

    @property
    def data_rank(self) -> int:
        """Rank of the base regressor on the data (≤ rank)."""
        return self.metrics.data_rank

    @property
    def n_samples(self) -> int:
        """Samples the model was fitted on."""
        return self.metrics.n_samples or self.data.n_samples

    @property
    def per_joint(self) -> tuple[JointFit, ...]:
        """Per-joint fit figures."""
        return self.metrics.per_joint

    @property
    def dropped(self) -> tuple[str, ...]:
        """Base parameters not estimated (unexcited, with --allow-rank-deficient)."""
        return self.estimation.dropped

    @property
    def data_rank_reasons(self) -> tuple[str, ...]:
        """Why the data rank is below the structural rank (one sentence each)."""
        return self.estimation.data_rank_reasons

    def differentiation_record(self) -> DifferentiationRecord | None:
        """How the (first) fitted log's states were made (cutoff, rate, trim actually used), or
        None when the model was fitted on ready-made states."""
        return self.data.first_differentiation

    @property
    def standard_columns(self) -> np.ndarray:
        """Indices of the standard regressor columns that multiply `values`, shape (r',)."""
        return np.asarray(self.base.independent, dtype=int)[list(self.columns)]

    @property
    def torque_rel_pct(self) -> np.ndarray | None:
        """Torque-relative figure ρ (%) of each parameter (`estimation.quality`), None in older files."""
        values = self.estimation.torque_rel_pct
        return None if values is None else np.array([np.inf if v is None else v for v in values], dtype=float)

    def flags(self) -> list[str]:
        """Quality flag of each parameter ('ok', 'caution', 'poor'): on ρ when recorded, else on %σ."""
        rho = self.torque_rel_pct
        if rho is not None and rho.size == len(self.names):
            return [torque_flag(float(v)) for v in rho]
        return [quality_flag(float(v)) for v in self.rel_std_pct]


def _trace_velocity(stack: Stack) -> np.ndarray | None:
    """q̇ (k, n) of the trace's samples, read off the viscous-friction columns (which are q̇_j itself)."""
    names = list(stack.base.column_names)
    base_index = {c: k for k, c in enumerate(stack.base.independent)}
    cols = []
    for j, joint in enumerate(stack.joint_names):
        c = names.index(f"{joint}.Fv") if f"{joint}.Fv" in names else -1
        if c < 0 or c not in base_index:
            return None
        cols.append((j, base_index[c]))
    rows = stack.trace.rows
    if rows.size == 0:
        return None
    return np.column_stack([rows[:, j, k] for j, k in cols])


def fit_metrics(stack: Stack, estimate: Estimate) -> FitMetrics:
    """The quality figures of an estimate on a stack."""
    per_joint = tuple(
        JointFit(
            joint=j,
            rms=float(estimate.residual_rms[i]),
            rel_rms=float(estimate.relative_rms[i]),
            torque_rms=float(estimate.torque_rms[i]),
            sigma=float(estimate.joint_sigma[i]),
            weight=float(estimate.weights[i]),
            residual_tau=float(estimate.residual_tau[i]) if estimate.residual_tau.size else 1.0,
            q_range=float(stack.motion.q_range[i]),
            qd_rms=float(stack.motion.qd_rms[i]),
        )
        for i, j in enumerate(stack.joint_names)
    )
    return FitMetrics(
        cond=estimate.cond,
        cond_scaled=estimate.cond_scaled,
        sv_min=estimate.sv_min,
        sv_min_scaled=estimate.sv_min_scaled,
        singular_values=tuple(estimate.singular_values.tolist()),
        relative_error=estimate.relative_error,
        rank=stack.base.rank,
        n_columns=stack.base.n_columns,
        data_rank=estimate.data_rank.rank,
        data_rtol=estimate.data_rank.rtol,
        data_relative_singular_values=tuple(estimate.data_rank.relative_singular_values.tolist()),
        n_rows=estimate.n_rows,
        n_samples=stack.n_samples,
        per_joint=per_joint,
    )


def estimation_record(stack: Stack, estimate: Estimate) -> EstimationRecord:
    """How an estimate was made beyond its values (weighting, OLS values, weights, ρ, ...)."""
    return EstimationRecord(
        weighting=estimate.weighting.value,
        ols_values=estimate.ols_values,
        std_white=estimate.std_white,
        joint_sigma=estimate.joint_sigma,
        weights=estimate.weights,
        dropped=tuple(estimate.dropped),
        data_rank_reasons=tuple(estimate.data_rank.reasons),
        torque_rel_pct=tuple(
            float(v) if np.isfinite(v) else None for v in torque_relative_pct(stack, estimate)
        ),
        reversal_bias=estimate.reversal_bias,
    )


def fit_trace(stack: Stack, estimate: Estimate) -> TraceRecord:
    """The stack's strided samples with the estimate's predictions, for the report's plots."""
    trace_rows = stack.trace.rows[:, :, list(estimate.columns)]
    predicted = trace_rows @ estimate.values if trace_rows.size else np.zeros((0, stack.n_dof))
    velocity = _trace_velocity(stack)
    return TraceRecord(
        round6(stack.trace.t),
        round6(stack.trace.tau).reshape(stack.trace.t.size, -1),
        round6(predicted).reshape(stack.trace.t.size, -1),
        None if velocity is None else round6(velocity),
    )


def build_model_file(
    *,
    robot: RobotRecord,
    stack: Stack,
    estimate: Estimate,
    differentiation: DifferentiationConfig | None,
    ingest: IngestConfig | None,
) -> ModelFile:
    """Assemble the model of an estimate on a stack (the trace predictions are computed here)."""
    return ModelFile(
        robot=robot,
        joint_names=stack.joint_names,
        options=stack.options,
        base=stack.base,
        names=estimate.names,
        columns=estimate.columns,
        values=estimate.values,
        std=estimate.std,
        rel_std_pct=estimate.rel_std_pct,
        covariance=estimate.covariance,
        estimation=estimation_record(stack, estimate),
        metrics=fit_metrics(stack, estimate),
        data=stack.summary,
        differentiation=differentiation,
        ingest=ingest,
        trace=fit_trace(stack, estimate),
        dynid_version=dynid_version(),
    )


def _parameter_rows(model: ModelFile) -> list[dict[str, Any]]:
    definitions = [model.base.describe(i) for i in range(model.base.n_base)]
    flags = model.flags()
    rho = model.torque_rel_pct
    params = []
    for k, name in enumerate(model.names):
        rel = float(model.rel_std_pct[k])
        row: dict[str, Any] = {
            "name": name,
            "definition": definitions[model.columns[k]],
            "value": float(model.values[k]),
            "std": float(model.std[k]),
            "rel_std_pct": rel if np.isfinite(rel) else None,
        }
        if rho is not None:
            row["torque_rel_pct"] = float(rho[k]) if np.isfinite(rho[k]) else None
        row["flag"] = flags[k]
        params.append(row)
    return params


def model_to_dict(model: ModelFile) -> dict[str, Any]:
    """The JSON document of a model (see the module docstring)."""
    doc: dict[str, Any] = {
        "format": MODEL_FORMAT,
        "schema": MODEL_SCHEMA,
        "schema_version": MODEL_SCHEMA,
        "dynid_version": model.dynid_version,
        "robot": model.robot.to_dict(),
        "joint_names": list(model.joint_names),
        "regressor": {"columns": list(model.base.column_names), "options": model.options.to_dict()},
        "base": model.base.to_dict(),
        "parameters": _parameter_rows(model),
        "covariance": model.covariance.tolist(),
        "estimation": model.estimation.to_dict(model.columns),
        "metrics": model.metrics.to_dict(),
        "validation": [v.to_dict() for v in model.validation],
        # The robot is recorded once, at the top.
        "data": model.data.to_dict(with_robot=False),
        "differentiation": (
            None if model.differentiation is None else {"config": model.differentiation.to_dict()}
        ),
        "ingest": None if model.ingest is None else model.ingest.to_dict(),
        "trace": None if model.trace is None else model.trace.to_dict(),
    }
    if model.consistent is not None:
        doc["consistent"] = model.consistent.to_dict()
    if model.drive_gains is not None:
        doc["drive_gains"] = model.drive_gains.to_dict()
    if model.cutoff_selection is not None:
        doc["cutoff_selection"] = model.cutoff_selection.to_dict()
    return doc


def write_model(path: str | Path, model: ModelFile) -> None:
    """Write model.json atomically (deterministic JSON)."""
    write_json(path, model_to_dict(model))


def _load_document(path: Path) -> dict[str, Any]:
    """model.json's JSON object, its format and schema checked."""
    if not path.is_file():
        raise ModelFileError(
            "no such file", path=path, hint="Create it with `dynid identify` or `dynid solve`"
        )
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"not valid JSON ({exc})", path=path) from None
    if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT:
        raise ModelFileError("not a dynid model.json", path=path, hint="Create it with `dynid identify`")
    # `schema_version` is the key of every dynid JSON output; `schema` the one older files have.
    schema = doc.get("schema", doc.get("schema_version"))
    if schema is None:
        raise ModelFileError(
            "has no schema version (written by an older dynid)",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` to rewrite it",
        )
    if isinstance(schema, bool) or schema not in READABLE_SCHEMAS:
        raise ModelFileError(
            f"has schema {schema!r}, but this dynid reads schemas "
            f"{', '.join(map(str, READABLE_SCHEMAS))} only",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` with this dynid, or use the dynid that wrote it",
        )
    return doc if schema == MODEL_SCHEMA else migrate_schema1(doc)


def migrate_schema1(doc: Mapping[str, Any]) -> dict[str, Any]:
    """A schema-1 document in schema 2's layout (see the module docstring)."""
    out = dict(doc)
    out["schema"] = out["schema_version"] = MODEL_SCHEMA
    out["estimation"] = dict(out.pop("estimate", None) or {})
    metrics = dict(out.get("metrics") or {})
    out["validation"] = metrics.pop("validation", None) or []
    out["metrics"] = metrics
    diff = out.get("differentiation")
    if isinstance(diff, Mapping):
        out["differentiation"] = {"config": diff.get("config")}
    return out


def _differentiation_config(value: object, path: Path) -> DifferentiationConfig | None:
    if value is None:
        return None
    if not isinstance(value, Mapping) or not isinstance(value.get("config"), Mapping):
        raise ModelFileError(
            "malformed model.json (differentiation must be null or {config})",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` to rewrite it",
        )
    return DifferentiationConfig.from_dict(dict(value["config"]), source=path)


def _estimate_arrays(doc: Mapping[str, Any], base: BaseParameters) -> dict[str, Any]:
    params = doc["parameters"]
    names = tuple(str(p["name"]) for p in params)
    values = np.array([float(p["value"]) for p in params])
    columns = tuple(int(c) for c in doc["estimation"]["columns"])
    if len(columns) != len(names) or any(not 0 <= c < base.n_base for c in columns):
        raise ValueError("estimate columns do not match the parameters")
    if not np.all(np.isfinite(values)):
        raise ValueError("non-finite parameter value")
    return {
        "names": names,
        "columns": columns,
        "values": values,
        "std": np.array([float(p["std"]) for p in params]),
        "rel_std_pct": np.array(
            [np.inf if p["rel_std_pct"] is None else float(p["rel_std_pct"]) for p in params]
        ),
        "covariance": np.array(doc["covariance"], dtype=float).reshape(len(names), len(names)),
    }


def _optional_sections(doc: Mapping[str, Any]) -> dict[str, Any]:
    consistent, gains, trace, ingest = (doc.get(k) for k in ("consistent", "drive_gains", "trace", "ingest"))
    selection = doc.get("cutoff_selection")
    return {
        "cutoff_selection": CutoffSelection.from_dict(selection) if isinstance(selection, Mapping) else None,
        "consistent": ConsistentSection.from_dict(consistent) if isinstance(consistent, Mapping) else None,
        "drive_gains": DriveGains.from_dict(gains) if isinstance(gains, Mapping) else None,
        "trace": TraceRecord.from_dict(trace) if isinstance(trace, Mapping) else None,
        "ingest": IngestConfig.from_dict(ingest) if isinstance(ingest, Mapping) else None,
        "validation": tuple(ValidationEntry.from_dict(v) for v in doc.get("validation") or ()),
    }


def read_model(path: str | Path) -> ModelFile:
    """Read a model.json written by `write_model` (schema 2, or schema 1 migrated).

    Raises
    ------
    ModelFileError
        Missing file, not JSON, not a dynid model, an unknown schema, or inconsistent contents.
    """
    path = Path(path)
    doc = _load_document(path)
    try:
        base = BaseParameters.from_dict(doc["base"])
        robot = doc["robot"]
        model = ModelFile(
            robot=RobotRecord.from_dict(robot),
            joint_names=tuple(str(j) for j in doc["joint_names"]),
            options=RegressorOptions.from_dict(doc["regressor"]["options"]),
            base=base,
            **_estimate_arrays(doc, base),
            estimation=EstimationRecord.from_dict(doc["estimation"]),
            metrics=FitMetrics.from_dict(doc["metrics"]),
            data=DataSummary.from_dict(doc.get("data") or {}, source=path),
            differentiation=_differentiation_config(doc.get("differentiation"), path),
            **_optional_sections(doc),
            dynid_version=str(doc.get("dynid_version", "")),
        )
    except DynidError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ModelFileError(f"malformed model.json ({type(exc).__name__}: {exc})", path=path) from None
    # model.json records the robot once, at the top; the data summary refers to it.
    return (
        model if model.data.robot is not None else replace(model, data=replace(model.data, robot=model.robot))
    )
