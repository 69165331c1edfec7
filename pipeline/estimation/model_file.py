"""model.json: an identified model as plain JSON a user can read.

Layout (keys sorted on disk)::

    format, schema, dynid_version    "dynid-model", the layout version (this is schema 1)
    robot            {path, name, sha256}                 the robot file the model was fitted with
    joint_names      [...]
    regressor        {columns: [...], options: {friction, coulomb_eps, armature}}
    base             {names, independent, combination (r×p), definitions ["joint1.IzzR = …"],
                      unidentifiable, rank, rtol, tol, singular_values, column_rms, n_states}
    parameters       [{name, definition, value, std, rel_std_pct, flag}]   the estimate
    covariance       r'×r' matrix (same order as parameters)
    estimate         {weighting, ols_values, joint_sigma, weights, dropped}
    metrics          {cond, cond_scaled, sv_min, sv_min_scaled, relative_error, rank, data_rank,
                      data_rtol, n_rows, per_joint: [{joint, rms, rel_rms, torque_rms, sigma, weight}]}
    data             {n_samples, duration_s, rate_hz, source, effort_kind, states: {how they were made}}
    differentiation  {config, resolved}: the settings `predict` replays on a raw log (`config`, a
                     DifferentiationConfig) and what they resolved to (rate, cutoff, trim, ...);
                     null when the states were given without a differentiation record
    ingest           the CSV mapping used (null for canonical input)
    trace            {t, measured, predicted}: a strided subset of samples for the report's plots,
                     rounded to 6 significant digits (display data only)
    consistent       (optional) physically consistent standard parameters: `parameters` {name:
                     value}, links, drives, misfit, torque cost (`dynid physical`, `--consistent`)
    drive_gains      (optional) identified current-to-torque gains with σ (`--drive-gains identify`)

β for the estimated parameters gives predicted torques τ = Ȳ[:, base.independent][:, columns]·β.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.base_params import BaseParameters
from dynid.pipeline.estimation.estimate import Estimate, quality_flag
from dynid.pipeline.estimation.quality import torque_flag, torque_relative_pct
from dynid.pipeline.estimation.stack import Stack
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.records import DifferentiationRecord

MODEL_FORMAT = "dynid-model"
MODEL_SCHEMA = 1
"""The model.json layout this dynid writes and reads (the ``schema`` key)."""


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


@dataclass(frozen=True, eq=False)
class ModelFile(ArrayValue):
    """An identified model, as read from or written to model.json.

    `columns` are indices into `base.independent` of the estimated parameters (all r unless
    some were dropped as unexcited); `values`, `std`, `rel_std_pct` and `covariance` follow them.
    """

    robot_path: str
    robot_sha256: str
    robot_name: str
    joint_names: tuple[str, ...]
    options: RegressorOptions
    base: BaseParameters
    names: tuple[str, ...]
    columns: tuple[int, ...]
    values: np.ndarray
    std: np.ndarray
    rel_std_pct: np.ndarray
    covariance: np.ndarray
    weighting: str
    metrics: dict[str, Any] = field(default_factory=dict)
    estimate_info: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    differentiation: dict[str, Any] | None = None
    ingest: dict[str, Any] | None = None
    trace: dict[str, Any] | None = None
    dynid_version: str = ""
    consistent: dict[str, Any] | None = None
    """Physically consistent standard parameters (`dynid.pipeline.stages.physical`), or None."""
    drive_gains: dict[str, Any] | None = None
    """Identified current-to-torque gains (`dynid.pipeline.estimation.drive_gains`), or None."""

    # Typed views of the metrics and the estimate record (what the commands print and gate on).

    @property
    def cond(self) -> float:
        """Condition number of the (weighted) base regressor."""
        return _float(self.metrics.get("cond"))

    @property
    def cond_scaled(self) -> float:
        """Condition number of the column-scaled (weighted) base regressor (inf when unknown)."""
        return _float(self.metrics.get("cond_scaled"))

    @property
    def sv_min(self) -> float:
        """Smallest singular value of the (weighted) base regressor."""
        return _float(self.metrics.get("sv_min"))

    @property
    def relative_error(self) -> float:
        """‖ū − Ȳβ‖ / ‖ū‖ of the fit."""
        return _float(self.metrics.get("relative_error"))

    @property
    def rank(self) -> int:
        """Number of structural base parameters r."""
        return int(self.metrics.get("rank", self.base.rank))

    @property
    def n_columns(self) -> int:
        """Number of standard regressor columns p."""
        return int(self.metrics.get("n_columns", self.base.n_columns))

    @property
    def data_rank(self) -> int:
        """Rank of the base regressor on the data (≤ rank)."""
        return int(self.metrics.get("data_rank", len(self.names)))

    @property
    def n_samples(self) -> int:
        """Samples the model was fitted on."""
        return int(self.metrics.get("n_samples", self.data.get("n_samples", 0)))

    @property
    def per_joint(self) -> tuple[dict[str, Any], ...]:
        """Per-joint fit rows {joint, rms, rel_rms, torque_rms, sigma, weight, ...}."""
        return tuple(dict(r) for r in self.metrics.get("per_joint", []))

    @property
    def dropped(self) -> tuple[str, ...]:
        """Base parameters not estimated (unexcited, with --allow-rank-deficient)."""
        return tuple(str(d) for d in self.estimate_info.get("dropped", []))

    @property
    def data_rank_reasons(self) -> tuple[str, ...]:
        """Why the data rank is below the structural rank (one sentence each)."""
        return tuple(str(r) for r in self.estimate_info.get("data_rank_reasons", []))

    def differentiation_record(self, source: str | Path | None = None) -> DifferentiationRecord | None:
        """What the differentiation of the fitted log resolved to (cutoff, rate, trim actually
        used), or None when the model was fitted on ready-made states."""
        if not self.differentiation or not isinstance(self.differentiation.get("resolved"), dict):
            return None
        return DifferentiationRecord.from_dict(
            self.differentiation["resolved"], source=None if source is None else str(source)
        )

    def differentiation_config(self, source: str | Path | None = None) -> DifferentiationConfig | None:
        """The differentiation `predict` replays on a raw log (None: fitted on ready-made states).

        Raises DynidError naming `source` (the model.json) when the settings are invalid.
        """
        if not self.differentiation:
            return None
        return DifferentiationConfig.from_dict(self.differentiation["config"], source=source)

    @property
    def standard_columns(self) -> np.ndarray:
        """Indices of the standard regressor columns that multiply `values`, shape (r',)."""
        return np.asarray(self.base.independent, dtype=int)[list(self.columns)]

    @property
    def torque_rel_pct(self) -> np.ndarray | None:
        """Torque-relative figure ρ (%) of each parameter (`estimation.quality`), None in older files."""
        values = self.estimate_info.get("torque_rel_pct")
        return None if values is None else np.array([np.inf if v is None else v for v in values], dtype=float)

    def flags(self) -> list[str]:
        """Quality flag of each parameter ('ok', 'caution', 'poor'): on ρ when recorded, else on %σ."""
        rho = self.torque_rel_pct
        if rho is not None and rho.size == len(self.names):
            return [torque_flag(float(v)) for v in rho]
        return [quality_flag(float(v)) for v in self.rel_std_pct]


def _float(value: object) -> float:
    return float("inf") if value is None else float(value)


def _round6(arr: np.ndarray) -> list[Any]:
    """6 significant digits, for display-only trace data."""
    a = np.asarray(arr, dtype=float)
    return np.vectorize(lambda v: float(f"{v:.6g}"), otypes=[float])(a).tolist() if a.size else a.tolist()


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


def build_model_file(
    *,
    robot_path: str | Path,
    robot_name: str,
    stack: Stack,
    estimate: Estimate,
    differentiation: dict[str, object] | None,
    ingest: dict[str, object] | None,
) -> ModelFile:
    """Assemble the model of an estimate on a stack (the trace predictions are computed here)."""
    robot_path = Path(robot_path)
    sha = file_sha256(robot_path) if robot_path.is_file() else ""
    n = stack.n_dof
    per_joint = [
        {
            "joint": j,
            "rms": float(estimate.residual_rms[i]),
            "rel_rms": float(estimate.relative_rms[i]),
            "torque_rms": float(estimate.torque_rms[i]),
            "sigma": float(estimate.joint_sigma[i]),
            "weight": float(estimate.weights[i]),
            "residual_tau": float(estimate.residual_tau[i]) if estimate.residual_tau.size else 1.0,
            "q_range": float(stack.motion.q_range[i]),
            "qd_rms": float(stack.motion.qd_rms[i]),
        }
        for i, j in enumerate(stack.joint_names)
    ]
    metrics = {
        "cond": estimate.cond,
        "cond_scaled": estimate.cond_scaled,
        "sv_min": estimate.sv_min,
        "sv_min_scaled": estimate.sv_min_scaled,
        "singular_values": estimate.singular_values.tolist(),
        "relative_error": estimate.relative_error,
        "rank": stack.base.rank,
        "n_columns": stack.base.n_columns,
        "data_rank": estimate.data_rank.rank,
        "data_rtol": estimate.data_rank.rtol,
        "data_relative_singular_values": estimate.data_rank.relative_singular_values.tolist(),
        "n_rows": estimate.n_rows,
        "n_samples": stack.n_samples,
        "per_joint": per_joint,
    }
    trace_rows = stack.trace.rows[:, :, list(estimate.columns)]
    predicted = trace_rows @ estimate.values if trace_rows.size else np.zeros((0, n))
    trace = {
        "t": _round6(stack.trace.t),
        "measured": _round6(stack.trace.tau),
        "predicted": _round6(predicted),
    }
    velocity = _trace_velocity(stack)
    if velocity is not None:
        trace["velocity"] = _round6(velocity)
    return ModelFile(
        robot_path=str(robot_path),
        robot_sha256=sha,
        robot_name=robot_name,
        joint_names=stack.joint_names,
        options=stack.options,
        base=stack.base,
        names=estimate.names,
        columns=estimate.columns,
        values=estimate.values,
        std=estimate.std,
        rel_std_pct=estimate.rel_std_pct,
        covariance=estimate.covariance,
        weighting=estimate.weighting.value,
        metrics=metrics,
        estimate_info={
            "weighting": estimate.weighting.value,
            "ols_values": estimate.ols_values.tolist(),
            "std_white": estimate.std_white.tolist(),
            "joint_sigma": estimate.joint_sigma.tolist(),
            "weights": estimate.weights.tolist(),
            "dropped": list(estimate.dropped),
            "data_rank_reasons": list(estimate.data_rank.reasons),
            "torque_rel_pct": [
                float(v) if np.isfinite(v) else None for v in torque_relative_pct(stack, estimate)
            ],
        },
        data=dict(stack.summary),
        differentiation=differentiation,
        ingest=ingest,
        trace=trace,
        dynid_version=dynid_version(),
    )


def _differentiation(value: object, path: Path) -> dict[str, Any] | None:
    if value is None:
        return None
    if not isinstance(value, dict) or not isinstance(value.get("config"), dict):
        raise ModelFileError(
            "malformed model.json (differentiation must be null or {config, resolved})",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` to rewrite it",
        )
    return value


def differentiation_entry(record: Mapping[str, object] | None) -> dict[str, Any] | None:
    """model.json's ``differentiation`` from a differentiation record (a states sidecar's
    ``differentiate``, which holds the `config` it resolved): ``{config, resolved}``, or None."""
    if not isinstance(record, dict) or not isinstance(record.get("config"), dict):
        return None
    return {"config": dict(record["config"]), "resolved": dict(record)}


def model_to_dict(model: ModelFile) -> dict[str, Any]:
    """The JSON document of a model (see the module docstring)."""
    base = model.base.to_dict()
    definitions = base["definitions"]
    params = []
    flags = model.flags()
    rho = model.torque_rel_pct
    for k, name in enumerate(model.names):
        rel = float(model.rel_std_pct[k])
        params.append(
            {
                "name": name,
                "definition": definitions[model.columns[k]],  # type: ignore[index]
                "value": float(model.values[k]),
                "std": float(model.std[k]),
                "rel_std_pct": rel if np.isfinite(rel) else None,
                **({} if rho is None else {"torque_rel_pct": float(rho[k]) if np.isfinite(rho[k]) else None}),
                "flag": flags[k],
            }
        )
    return {
        "format": MODEL_FORMAT,
        "schema": MODEL_SCHEMA,
        "dynid_version": model.dynid_version,
        "robot": {"path": model.robot_path, "name": model.robot_name, "sha256": model.robot_sha256},
        "joint_names": list(model.joint_names),
        "regressor": {"columns": list(model.base.column_names), "options": model.options.to_dict()},
        "base": base,
        "parameters": params,
        "covariance": model.covariance.tolist(),
        "estimate": {"columns": list(model.columns), **model.estimate_info},
        "metrics": model.metrics,
        "data": model.data,
        "differentiation": model.differentiation,
        "ingest": model.ingest,
        "trace": model.trace,
        **({"consistent": model.consistent} if model.consistent is not None else {}),
        **({"drive_gains": model.drive_gains} if model.drive_gains is not None else {}),
    }


def write_model(path: str | Path, model: ModelFile) -> None:
    """Write model.json atomically (deterministic JSON)."""
    write_json(path, model_to_dict(model))


def read_model(path: str | Path) -> ModelFile:
    """Read a model.json written by `write_model`.

    Raises
    ------
    ModelFileError
        Missing file, not JSON, not a dynid model, or inconsistent contents.
    """
    path = Path(path)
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
    schema = doc.get("schema")
    if schema is None:
        raise ModelFileError(
            "has no schema version (written by an older dynid)",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` to rewrite it",
        )
    if schema != MODEL_SCHEMA or isinstance(schema, bool):
        raise ModelFileError(
            f"has schema {schema!r}, but this dynid reads schema {MODEL_SCHEMA} only",
            path=path,
            hint="Re-run `dynid identify` or `dynid solve` with this dynid, or use the dynid that wrote it",
        )
    try:
        base = BaseParameters.from_dict(doc["base"])
        options = RegressorOptions.from_dict(doc["regressor"]["options"])
        params = doc["parameters"]
        names = tuple(str(p["name"]) for p in params)
        values = np.array([float(p["value"]) for p in params])
        std = np.array([float(p["std"]) for p in params])
        rel = np.array([np.inf if p["rel_std_pct"] is None else float(p["rel_std_pct"]) for p in params])
        columns = tuple(int(c) for c in doc["estimate"]["columns"])
        covariance = np.array(doc["covariance"], dtype=float).reshape(len(names), len(names))
        if len(columns) != len(names) or any(not 0 <= c < base.n_base for c in columns):
            raise ValueError("estimate columns do not match the parameters")
        if not np.all(np.isfinite(values)):
            raise ValueError("non-finite parameter value")
        joint_names = tuple(str(j) for j in doc["joint_names"])
        robot = doc["robot"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"malformed model.json ({type(exc).__name__}: {exc})", path=path) from None
    return ModelFile(
        robot_path=str(robot.get("path", "")),
        robot_sha256=str(robot.get("sha256", "")),
        robot_name=str(robot.get("name", "")),
        joint_names=joint_names,
        options=options,
        base=base,
        names=names,
        columns=columns,
        values=values,
        std=std,
        rel_std_pct=rel,
        covariance=covariance,
        weighting=str(doc.get("estimate", {}).get("weighting", "")),
        metrics=dict(doc.get("metrics") or {}),
        estimate_info={k: v for k, v in dict(doc.get("estimate") or {}).items() if k != "columns"},
        data=dict(doc.get("data") or {}),
        differentiation=_differentiation(doc.get("differentiation"), path),
        ingest=doc.get("ingest"),
        trace=doc.get("trace"),
        dynid_version=str(doc.get("dynid_version", "")),
        consistent=doc.get("consistent") if isinstance(doc.get("consistent"), dict) else None,
        drive_gains=doc.get("drive_gains") if isinstance(doc.get("drive_gains"), dict) else None,
    )
