"""Write a robot's (identified) model as MJCF, through MuJoCo's own model-editing API (`mujoco.MjSpec`).

MuJoCo reads URDF too, but without the rotor inertia (armature 0 on every joint), so the joint
torques of a simulated arm miss I_a q̈. The MJCF written here holds the whole model dynid fits:

- one ``<body>`` per moving joint, named after the joint's child link, at the joint's origin in
  its parent body (a body fixed to the world for joints whose parent is the base), with an
  explicit ``<inertial>``: the body's mass, COM and inertia about the COM (``fullinertia``, which
  MuJoCo's compiler turns into principal axes). Inertias are never taken from geoms;
- one ``<joint>`` per moving joint (hinge or slide along its axis, at the body's origin) with
  ``armature`` = I_a (kg·m²), ``damping`` = F_v and ``frictionloss`` = F_c; ``range`` and
  ``limited`` from the position limits (none for a continuous joint);
- one ``<motor>`` actuator per joint (gear 1, so the control is the joint torque), with
  ``forcerange`` and ``ctrlrange`` = ± the effort limit where the robot file gives one;
- one ``<site>`` per fixed frame of the robot file (`RobotModel.frames`: tool0, flange, TCP,
  sensors) on its body or on the world body, at its pose there;
- gravity in ``<option>``, the ``implicitfast`` integrator (damping is integrated implicitly);
- the constant torque offset F_o, which MuJoCo has no element for, as ``<numeric
  name="dynid_offset_<joint>">`` in ``<custom>`` (apply it with ``qfrc_applied`` if wanted);
- a comment saying where the parameters come from.

Visual and collision geometry are not carried over: the file is the dynamic model. MuJoCo's XML
writer prints 6 significant digits by default; the export asks it for 17 (round-trip) through
MuJoCo's own precision setting when the installed MuJoCo has it, so the file reproduces the
identified torques to round-off (`mj_inverse`), and warns when it does not.

MuJoCo (≥ 3.3) is optional (``pip install 'dynid[mujoco]'``); it is imported only here, on use.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import ConfigurationError, OutputError
from dynid.pipeline.model.robot import JointKind, RobotModel

_log = logging.getLogger(__name__)

ROUND_TRIP_DIGITS = 17
"""Significant digits that print any float64 so that it reads back exactly."""

INSTALL_HINT = "pip install 'dynid[mujoco]', or export a .urdf"

MIN_MUJOCO = (3, 3)
"""The oldest MuJoCo the export runs on: MjSpec came in 3.2, but 3.2's Python binding has neither
``spec.compiler`` nor a readable ``spec.option`` (checked on 3.2.0); 3.3.0 reproduces the torques."""


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise OutputError(
            "an MJCF export needs MuJoCo (mujoco.MjSpec), which is not installed", hint=INSTALL_HINT
        ) from None
    if _version(mujoco.__version__) < MIN_MUJOCO:
        raise OutputError(
            f"an MJCF export needs MuJoCo ≥ {'.'.join(map(str, MIN_MUJOCO))} (mujoco.MjSpec with its "
            f"option and compiler); MuJoCo {mujoco.__version__} is installed",
            hint=INSTALL_HINT,
        )
    return mujoco


def _version(text: str) -> tuple[int, ...]:
    """(major, minor) of a version string; (0,) when it does not start with numbers."""
    parts = []
    for part in text.split(".")[:2]:
        if not part.isdigit():
            break
        parts.append(int(part))
    return tuple(parts) or (0,)


def _quaternion(mujoco: Any, rotation: np.ndarray) -> list[float]:
    """MuJoCo's (w, x, y, z) quaternion of a rotation matrix."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).reshape(9))
    return [float(v) for v in quat]


def _com_inertia(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    mass = float(pi[0])
    com = np.asarray(pi[1:4], dtype=float) / mass
    _, _, _, _, xx, xy, xz, yy, yz, zz = (float(v) for v in pi)
    about_origin = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return mass, com, about_origin - mass * (com @ com * np.eye(3) - np.outer(com, com))


def _add_bodies(mujoco: Any, spec: Any, model: RobotModel) -> list[Any]:
    """One body with its joint per moving joint, in the model's (topological) order."""
    bodies: list[Any] = []
    for i, joint in enumerate(model.joints):
        parent = spec.worldbody if joint.parent < 0 else bodies[joint.parent]
        mass, com, inertia = _com_inertia(np.asarray(model.inertials)[i])
        origin = np.asarray(joint.origin, dtype=float)
        body = parent.add_body(
            name=joint.child_link or joint.name,
            pos=[float(v) for v in origin[:3, 3]],
            quat=_quaternion(mujoco, origin[:3, :3]),
            mass=mass,
            ipos=[float(v) for v in com],
            fullinertia=[float(inertia[r, c]) for r, c in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))],
            explicitinertial=True,
        )
        drive = model.drives[i]
        lower, upper = joint.limits.lower, joint.limits.upper
        limited = not joint.continuous and bool(np.isfinite(lower) and np.isfinite(upper))
        body.add_joint(
            name=joint.name,
            type=mujoco.mjtJoint.mjJNT_HINGE
            if joint.kind is JointKind.REVOLUTE
            else mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[float(v) for v in joint.axis],
            armature=float(drive.armature),
            damping=float(drive.viscous),
            frictionloss=float(drive.coulomb),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE if limited else mujoco.mjtLimited.mjLIMITED_FALSE,
            range=[float(lower), float(upper)] if limited else [0.0, 0.0],
        )
        bodies.append(body)
    return bodies


def _add_sites(mujoco: Any, spec: Any, model: RobotModel, bodies: list[Any]) -> None:
    for frame in model.frames:
        holder = spec.worldbody if frame.body < 0 else bodies[frame.body]
        pose = np.asarray(frame.transform, dtype=float)
        holder.add_site(
            name=frame.name, pos=[float(v) for v in pose[:3, 3]], quat=_quaternion(mujoco, pose[:3, :3])
        )


def _add_actuators(mujoco: Any, spec: Any, model: RobotModel) -> None:
    for joint in model.joints:
        effort = float(joint.limits.effort)
        limited = (
            mujoco.mjtLimited.mjLIMITED_TRUE if np.isfinite(effort) else mujoco.mjtLimited.mjLIMITED_FALSE
        )
        bound = [-effort, effort] if np.isfinite(effort) else [0.0, 0.0]
        spec.add_actuator(
            name=joint.name,
            target=joint.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            forcelimited=limited,
            forcerange=bound,
            ctrllimited=limited,
            ctrlrange=bound,
        )


def mjcf_spec(model: RobotModel, *, comment: str = "") -> Any:
    """The `mujoco.MjSpec` of `model` (see the module docstring), not yet compiled.

    Raises
    ------
    OutputError
        MuJoCo is not installed (the message names the extra).
    ConfigurationError
        The model is a closed chain.
    """
    mujoco = _mujoco()
    if model.closure is not None:
        raise ConfigurationError(
            f"robot '{model.name}' is a closed chain ({model.closure.kind}); MJCF export writes trees only",
            hint="Export it to params.yaml or params.json",
        )
    spec = mujoco.MjSpec()
    spec.modelname = model.name
    spec.comment = comment
    spec.compiler.degree = False
    spec.compiler.autolimits = False
    spec.compiler.balanceinertia = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.gravity = [float(v) for v in model.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    bodies = _add_bodies(mujoco, spec, model)
    _add_sites(mujoco, spec, model, bodies)
    _add_actuators(mujoco, spec, model)
    for joint, drive in zip(model.joints, model.drives, strict=True):
        spec.add_numeric(name=f"dynid_offset_{joint.name}", data=[float(drive.offset)])
    return spec


@contextmanager
def _xml_digits(mujoco: Any, digits: int) -> Iterator[None]:
    """MuJoCo's XML writer at `digits` significant digits (restored after), where MuJoCo has the setting."""
    try:
        library = ctypes.CDLL(str(Path(mujoco.__file__).parent / f"libmujoco.so.{mujoco.__version__}"))
        getter, setter = library._mjPRIVATE__get_xml_precision, library._mjPRIVATE__set_xml_precision
    except (OSError, AttributeError):
        _log.warning(
            "MuJoCo %s does not expose its XML precision: the MJCF has 6 significant digits",
            mujoco.__version__,
        )
        yield
        return
    getter.restype = ctypes.c_int
    previous = getter()
    setter(ctypes.c_int(digits))
    try:
        yield
    finally:
        setter(ctypes.c_int(previous))


def export_mjcf(model: RobotModel, output: str | Path, *, comment: str = "") -> None:
    """Write OUTPUT, the MJCF of `model` (see the module docstring), atomically.

    Raises
    ------
    OutputError
        MuJoCo is not installed.
    ConfigurationError
        The model is a closed chain, or MuJoCo's compiler refuses it.
    """
    spec = mjcf_spec(model, comment=comment)
    mujoco = _mujoco()
    try:
        spec.compile()
    except ValueError as exc:
        raise ConfigurationError(f"MuJoCo refuses the model of robot '{model.name}': {exc}") from None
    with _xml_digits(mujoco, ROUND_TRIP_DIGITS):
        text = spec.to_xml()
    write_text(output, text)
