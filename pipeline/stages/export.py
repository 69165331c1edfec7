"""The `export` stage: a physically consistent model as a URDF, or as params.yaml / params.json.

URDF: the robot file with the identified inertials and drives (`dynid.pipeline.model.urdf_export`).

params.yaml / params.json, for controllers (one document, the same keys in both)::

    format: dynid-params, version: 1, robot, model (the model.json), coulomb {model: sign|tanh, eps}
    joints:   {<joint>: {Ia, Fv, Fc, Fo[, gain, gain_std]}}   rotor inertia kg·m², N·m·s/rad, N·m, N·m/A
    links:    {"<link>.mass", "<link>.com_x|y|z", "<link>.ixx|ixy|ixz|iyy|iyz|izz"}   SI, inertia about
              the COM, axes of the link frame (the URDF's <inertial> with rpy 0)
    standard: {"<joint>.m|mx|my|mz|Ixx|Ixy|Ixz|Iyy|Iyz|Izz"}   dynid's regressor parameters, about
              each link frame's origin
    payload:  {mass, com, file} when --payload was folded into the last link

YAML is written by hand (no YAML library is a dynid dependency): a flat two-level mapping of
quoted names to numbers, valid YAML 1.2.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import with_schema_version, write_json, write_text
from dynid.pipeline.errors import ModelFileError, OutputError, PayloadError, RobotFileError
from dynid.pipeline.estimation.consistent import is_consistent, pseudo_inertia
from dynid.pipeline.estimation.model_file import ModelFile, read_model
from dynid.pipeline.estimation.payload import read_payload
from dynid.pipeline.model.robot import DRIVE_NAMES, INERTIAL_NAMES, RobotModel
from dynid.pipeline.model.urdf_export import body_com_inertia, export_urdf
from dynid.pipeline.stages.physical import robot_from_section
from dynid.pipeline.stages.predict import check_model_matches

FORMATS = {".urdf": "urdf", ".xml": "urdf", ".yaml": "yaml", ".yml": "yaml", ".json": "json"}


@dataclass(frozen=True)
class ExportResult:
    """The robot that was written (consistent parameters, payload folded in) and the format."""

    robot: RobotModel
    format: str
    output: Path


def consistent_model(model: RobotModel, mf: ModelFile, model_path: str | Path) -> RobotModel:
    """The robot with MODEL.json's consistent parameters; refuses a model that has none."""
    how = (
        f"Make it consistent first: `dynid physical ROBOT {model_path} -o {model_path}` "
        "(or identify with --consistent)"
    )
    if mf.consistent is None:
        raise ModelFileError(
            "holds base parameters only, not physically consistent standard parameters",
            path=model_path,
            hint=how,
        )
    robot = robot_from_section(model, mf.consistent, path=model_path)
    problems = is_consistent(robot.inertials, robot.drive_array())
    if problems:
        raise ModelFileError(
            f"its consistent section is not physically consistent ({'; '.join(problems)})",
            path=model_path,
            hint=how,
        )
    return robot


def fold_payload(robot: RobotModel, payload_path: str | Path) -> RobotModel:
    """The robot with a payload's parameters added to the last body (same frame)."""
    pi = read_payload(payload_path, robot)
    w = np.linalg.eigvalsh(pseudo_inertia(pi))
    if w.min() < -1e-9 * max(abs(w.max()), 1e-300):
        raise PayloadError(
            "is not physically consistent (its inertia violates the triangle inequality or its mass is "
            "not positive)",
            path=payload_path,
            hint="Identify it with --mass-com-only (a point mass is always consistent) or with a more "
            "exciting log",
        )
    inertials = np.array(robot.inertials, dtype=float)
    inertials[-1] += pi
    return robot.with_inertials(inertials)


def params_document(robot: RobotModel, mf: ModelFile, model_path: str | Path) -> dict[str, Any]:
    """The params.yaml / params.json document (see the module docstring)."""
    gains = {}
    if mf.drive_gains is not None:
        dg = mf.drive_gains
        gains = {
            j: {"gain": float(g), "std": float(s)}
            for j, g, s in zip(dg.joint_names, dg.gains, dg.std, strict=True)
        }
    joints: dict[str, Any] = {}
    for i, name in enumerate(robot.joint_names):
        entry = dict(zip(DRIVE_NAMES, map(float, robot.drive_array()[i]), strict=True))
        if name in gains:
            entry["gain"] = float(gains[name]["gain"])
            entry["gain_std"] = float(gains[name]["std"])
        joints[name] = entry
    links: dict[str, float] = {}
    standard: dict[str, float] = {}
    for i, joint in enumerate(robot.joints):
        mass, com, inertia = body_com_inertia(robot.inertials[i])
        link = joint.child_link or joint.name
        links[f"{link}.mass"] = mass
        for k, axis in enumerate("xyz"):
            links[f"{link}.com_{axis}"] = float(com[k])
        for key, (r, c) in zip(
            ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
            ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
            strict=True,
        ):
            links[f"{link}.{key}"] = float(inertia[r, c])
        for k, nm in enumerate(INERTIAL_NAMES):
            standard[f"{joint.name}.{nm}"] = float(robot.inertials[i][k])
    eps = mf.options.coulomb_eps
    return {
        "format": "dynid-params",
        "version": 1,
        "robot": robot.name,
        "model": str(model_path),
        "coulomb": {"model": "sign" if eps is None else "tanh", "eps": eps},
        "joints": joints,
        "links": links,
        "standard": standard,
    }


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    return json.dumps(str(value), ensure_ascii=False)


def to_yaml(doc: dict[str, Any], indent: int = 0) -> str:
    """Nested mappings of scalars as block YAML (keys quoted, floats exact)."""
    lines = []
    pad = "  " * indent
    for key, value in doc.items():
        k = json.dumps(str(key), ensure_ascii=False)
        if isinstance(value, dict):
            lines.append(f"{pad}{k}:" + (" {}" if not value else ""))
            if value:
                lines.append(to_yaml(value, indent + 1).rstrip("\n"))
        elif isinstance(value, list | tuple):
            lines.append(f"{pad}{k}: [{', '.join(_yaml_scalar(v) for v in value)}]")
        else:
            lines.append(f"{pad}{k}: {_yaml_scalar(value)}")
    return "\n".join(lines) + "\n"


def export_stage(
    model: RobotModel,
    robot_path: str | Path,
    model_path: str | Path,
    output: str | Path,
    *,
    payload_path: str | Path | None = None,
) -> ExportResult:
    """Write OUTPUT (.urdf, .yaml/.yml or .json by its extension) from a consistent model.json."""
    output = Path(output)
    fmt = FORMATS.get(output.suffix.lower())
    if fmt is None:
        raise OutputError(
            f"cannot tell the export format from {output.name!r}",
            hint="Name the output .urdf, .yaml or .json",
        )
    mf = read_model(model_path)
    check_model_matches(model, mf, robot_path, model_path)
    robot = consistent_model(model, mf, model_path)
    if payload_path is not None:
        robot = fold_payload(robot, payload_path)
    if fmt == "urdf":
        if Path(robot_path).suffix.lower() not in (".urdf", ".xml"):
            raise RobotFileError(
                "is not a URDF: a URDF export copies the robot's URDF",
                path=robot_path,
                hint="Export to params.yaml or params.json instead",
            )
        folded = f"; payload {Path(payload_path).name} folded into the last link" if payload_path else ""
        header = (
            f"Exported by dynid from {Path(model_path).name}: physically consistent identified inertials "
            f"and friction{folded}"
        ).replace("--", "- -")
        export_urdf(robot_path, robot, output, header=header)
    else:
        doc = with_schema_version(params_document(robot, mf, model_path))  # params.yaml too
        if payload_path is not None:
            doc["payload"] = {"file": str(payload_path)}
        if fmt == "json":
            write_json(output, doc)
        else:
            write_text(
                output, "# dynid identified parameters (SI units); see `dynid export --help`\n" + to_yaml(doc)
            )
    return ExportResult(robot, fmt, output)
