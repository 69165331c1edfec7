"""The `export` stage: a physically consistent model as a URDF, an MJCF, or params.yaml / params.json.

URDF: the robot file with the identified inertials and drives (`dynid.pipeline.model.urdf_export`),
its comments kept, Drake's rotor-inertia tags beside dynid's, and one comment saying what was
identified, by which dynid and from which logs (`provenance`: the model's own record, never the
clock at export, so two exports of one model.json are the same bytes).

MJCF (``.xml``, ``.mjcf``): the model built with MuJoCo's model-editing API
(`dynid.pipeline.model.mjcf_export`; the optional extra ``dynid[mujoco]``), with the same comment.

params.yaml / params.json, for controllers (one document, the same keys in both)::

    format: dynid-params, version: 1, robot, model (the model.json), coulomb {model: sign|tanh, eps}
    joints:   {<joint>: {Ia, Fv, Fc, Fo[, gain, gain_std]}}   rotor inertia kg·m², N·m·s/rad, N·m, N·m/A
    links:    {"<link>.mass", "<link>.com_x|y|z", "<link>.ixx|ixy|ixz|iyy|iyz|izz"}   SI, inertia about
              the COM, axes of the link frame (the URDF's <inertial> with rpy 0)
    standard: {"<joint>.m|mx|my|mz|Ixx|Ixy|Ixz|Iyy|Iyz|Izz"}   dynid's regressor parameters, about
              each link frame's origin
    frames:   {<frame>: {parent, xyz, rpy}}   the fixed frames of the robot file attached to a moving
              link (tool0, flange, TCP): the link, and the frame's pose in it (m, rad; URDF's rpy)
    payload:  {mass, com, file} when --payload was folded into the last link

ROS 2 parameter file (``-o params.yaml --ros2-node NAME``, `ros2_document`): the same model as
``NAME: {ros__parameters: {...}}``, loadable by ``ros2 param load`` and a launch file's
``parameters=[...]``. ROS 2 parameters are bool, int, float, string or homogeneous arrays of one of
them, nested maps being dotted names; so no nulls, no empty arrays, no mixed lists::

    robot, model, joint_names [str], coulomb_model ("sign"|"tanh"), [coulomb_eps]
    joints.<joint>.{rotor_inertia, viscous_friction, coulomb_friction, offset[, gain, gain_std]}
    links.<link>.{mass, com [x, y, z], inertia [ixx, ixy, ixz, iyy, iyz, izz]}   about the COM
    frames.<frame>.{parent, xyz [3], rpy [3]}

YAML is written by hand (no YAML library is a dynid dependency): mappings of quoted names to
numbers, strings and flow lists, valid YAML 1.2.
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
from dynid.pipeline.estimation.model_file import ModelFile, dynid_version, read_model
from dynid.pipeline.estimation.payload import read_payload
from dynid.pipeline.model.geometry import rpy_angles
from dynid.pipeline.model.mjcf_export import export_mjcf
from dynid.pipeline.model.robot import DRIVE_NAMES, INERTIAL_NAMES, RobotModel
from dynid.pipeline.model.urdf_export import body_com_inertia, export_urdf
from dynid.pipeline.stages.physical import robot_from_section
from dynid.pipeline.stages.predict import check_model_matches

FORMATS = {".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf", ".yaml": "yaml", ".yml": "yaml", ".json": "json"}
"""Export format by the output's extension (``.xml`` is MuJoCo's MJCF; a URDF is ``.urdf``)."""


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
    doc: dict[str, Any] = {
        "format": "dynid-params",
        "version": 1,
        "robot": robot.name,
        "model": str(model_path),
        "coulomb": {"model": "sign" if eps is None else "tanh", "eps": eps},
        "joints": joints,
        "links": links,
        "standard": standard,
    }
    frames = frame_document(robot)
    if frames:
        doc["frames"] = frames
    return doc


def frame_document(robot: RobotModel) -> dict[str, dict[str, Any]]:
    """{frame: {parent, xyz, rpy}} of the fixed frames attached to a moving link (frames fixed to the
    base are the robot file's business: nothing identified moves them)."""
    out: dict[str, dict[str, Any]] = {}
    for frame in robot.frames:
        if frame.body < 0:
            continue
        joint = robot.joints[frame.body]
        pose = np.asarray(frame.transform, dtype=float)
        out[frame.name] = {
            "parent": joint.child_link or joint.name,
            "xyz": [float(v) for v in pose[:3, 3]],
            "rpy": [float(v) for v in rpy_angles(pose[:3, :3])],
        }
    return out


def _ros2_joints(robot: RobotModel, mf: ModelFile) -> dict[str, Any]:
    gains: dict[str, tuple[float, float]] = {}
    if mf.drive_gains is not None:
        dg = mf.drive_gains
        gains = {j: (float(g), float(e)) for j, g, e in zip(dg.joint_names, dg.gains, dg.std, strict=True)}
    joints: dict[str, Any] = {}
    for name, drive in zip(robot.joint_names, robot.drive_array(), strict=True):
        armature, viscous, coulomb, offset = (float(v) for v in drive)
        entry: dict[str, Any] = {
            "rotor_inertia": armature,
            "viscous_friction": viscous,
            "coulomb_friction": coulomb,
            "offset": offset,
        }
        if name in gains:
            entry["gain"], entry["gain_std"] = gains[name]
        joints[name] = entry
    return joints


def _ros2_links(robot: RobotModel) -> dict[str, Any]:
    links: dict[str, Any] = {}
    for joint, pi in zip(robot.joints, robot.inertials, strict=True):
        mass, com, inertia = body_com_inertia(pi)
        links[joint.child_link or joint.name] = {
            "mass": mass,
            "com": [float(v) for v in com],
            "inertia": [float(inertia[r, c]) for r, c in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))],
        }
    return links


def ros2_document(robot: RobotModel, mf: ModelFile, model_path: str | Path, node: str) -> dict[str, Any]:
    """``{node: {ros__parameters: {...}}}``, the ROS 2 parameter file (see the module docstring)."""
    eps = mf.options.coulomb_eps
    params: dict[str, Any] = {
        "robot": robot.name,
        "model": str(model_path),
        "joint_names": list(robot.joint_names),
        "coulomb_model": "sign" if eps is None else "tanh",
    }
    if eps is not None:
        params["coulomb_eps"] = float(eps)
    params["joints"] = _ros2_joints(robot, mf)
    params["links"] = _ros2_links(robot)
    frames = frame_document(robot)
    if frames:
        params["frames"] = frames
    return {node: {"ros__parameters": params}}


def provenance(mf: ModelFile, model_path: str | Path, payload_path: str | Path | None = None) -> str:
    """One sentence: what was identified, by which dynid, from which logs (model.json's own record).

    model.json records no time of identification, so the sentence names the dynid that wrote it
    (``dynid_version``) instead of a date: an export is a function of its inputs.
    """
    options = mf.options
    parts = ["inertials (physically consistent)"]
    if options.friction:
        parts.append("friction " + "+".join(options.friction))
    if options.armature:
        parts.append("rotor inertia")
    logs = ", ".join(entry.path for entry in mf.data.logs) or "logs not recorded"
    folded = f"; payload {Path(payload_path).name} folded into the last link" if payload_path else ""
    sentence = (
        f"Exported by dynid {dynid_version()} from {Path(model_path).name}: {', '.join(parts)} "
        f"({len(mf.names)} base parameters), identified by dynid {mf.dynid_version or 'unknown'} "
        f"from {logs}{folded}"
    )
    return " ".join(sentence.split())  # one line, whatever the paths hold (a YAML comment ends at a newline)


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


def _check_format(output: Path, robot_path: str | Path, ros2_node: str | None) -> str:
    fmt = FORMATS.get(output.suffix.lower())
    if fmt is None:
        raise OutputError(
            f"cannot tell the export format from {output.name!r}",
            hint="Name the output .urdf, .xml/.mjcf (MJCF), .yaml or .json",
        )
    if fmt == "urdf" and Path(robot_path).suffix.lower() not in (".urdf", ".xml"):
        raise RobotFileError(
            "is not a URDF: a URDF export copies the robot's URDF",
            path=robot_path,
            hint="Export to .xml (MJCF), params.yaml or params.json instead",
        )
    if ros2_node is not None and fmt != "yaml":
        raise OutputError(
            f"--ros2-node writes a ROS 2 parameter file, which is YAML, not {output.name!r}",
            hint="Name the output .yaml",
        )
    if ros2_node is not None and not ros2_node.strip():
        raise OutputError("--ros2-node needs a node name (e.g. my_controller or /**)")
    return fmt


def _write_params(
    output: Path,
    fmt: str,
    robot: RobotModel,
    mf: ModelFile,
    model_path: str | Path,
    payload_path: str | Path | None,
    ros2_node: str | None,
) -> None:
    if ros2_node is not None:
        doc = ros2_document(robot, mf, model_path, ros2_node)
        header = f"# ROS 2 parameter file (ros2 param load NODE {output.name}); SI units\n"
        write_text(output, header + f"# {provenance(mf, model_path, payload_path)}\n" + to_yaml(doc))
        return
    doc = with_schema_version(params_document(robot, mf, model_path))  # params.yaml too
    if payload_path is not None:
        doc["payload"] = {"file": str(payload_path)}
    if fmt == "json":
        write_json(output, doc)
    else:
        write_text(
            output, "# dynid identified parameters (SI units); see `dynid export --help`\n" + to_yaml(doc)
        )


def export_stage(
    model: RobotModel,
    robot_path: str | Path,
    model_path: str | Path,
    output: str | Path,
    *,
    payload_path: str | Path | None = None,
    ros2_node: str | None = None,
) -> ExportResult:
    """Write OUTPUT (.urdf, .xml/.mjcf, .yaml/.yml or .json by its extension) from a consistent model.json.

    With `ros2_node`, the .yaml is a ROS 2 parameter file for that node (`ros2_document`).
    """
    output = Path(output)
    fmt = _check_format(output, robot_path, ros2_node)
    mf = read_model(model_path)
    check_model_matches(model, mf, robot_path, model_path)
    robot = consistent_model(model, mf, model_path)
    if payload_path is not None:
        robot = fold_payload(robot, payload_path)
    if fmt == "urdf":
        export_urdf(robot_path, robot, output, header=provenance(mf, model_path, payload_path))
    elif fmt == "mjcf":
        export_mjcf(
            robot, output, comment=f" {provenance(mf, model_path, payload_path)} ".replace("--", "- -")
        )
    else:
        _write_params(output, fmt, robot, mf, model_path, payload_path, ros2_node)
    return ExportResult(robot, "ros2" if ros2_node is not None else fmt, output)
