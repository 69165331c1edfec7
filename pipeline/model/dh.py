"""Read a serial arm described by Denavit–Hartenberg parameters in a small TOML file.

File format
-----------
Top level:

- ``name`` (string, default: the file name without extension);
- ``convention`` (required): ``"standard"`` (distal DH) or ``"modified"`` (Craig's proximal DH);
- ``gravity`` (optional, m/s² in the base frame, default ``[0, 0, -9.81]``);
- ``description`` (optional free text);
- one ``[[joint]]`` table per joint, base to tip.

Each ``[[joint]]`` table holds, flat (no sub-tables):

- ``name`` (default ``joint1`` … ``jointN``) and ``type`` (``"revolute"`` or ``"prismatic"``);
- geometry, all required: ``a`` (m), ``alpha`` (rad) or ``alpha_deg``, ``d`` (m), ``theta``
  (rad) or ``theta_deg``. The joint variable adds to θ (revolute) or to d (prismatic), so θ
  resp. d is then the offset at q = 0;
- limits, optional (no limit when absent): ``lower``, ``upper`` (rad or m), ``velocity``,
  ``acceleration``, ``effort`` (N·m or N);
- the link the joint moves, all required: ``mass`` (kg), ``com = [x, y, z]`` (m) and
  ``inertia = [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` (kg·m², about the COM), both in **DH frame i**
  of the chosen convention (the frame attached to link i);
- the drive, optional: ``armature`` (rotor inertia reflected to the joint, kg·m² or kg) or
  ``rotor_inertia`` (motor side) with ``gear_ratio`` n_r, giving armature = I_m·n_r²;
  ``viscous`` F_v, ``coulomb`` F_c, ``offset`` F_o.

Unknown keys are errors, so a misspelt field cannot be silently ignored.

Mapping to dynid's model (see `dynid.pipeline.model.robot` for its frames)
--------------------------------------------------------------------
Modified DH (Craig): ``T_{i-1,i} = Rx(α_{i-1}) Tx(a_{i-1}) Rz(θ_i) Tz(d_i)``; a table's α and
a are those *before* its joint (α_{i-1}, a_{i-1}). The motion is last, so DH frame i is the
body frame itself: ``Joint.origin = Rx(α) Tx(a) Tz(d) Rz(θ₀)`` (d₀ for a prismatic joint),
motion about (or along) z, and the link inertials are used as given.

Standard DH: ``T_{i-1,i} = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``. Here the motion comes first, so
dynid's body frame of joint i is DH frame i-1 moved by q_i about (along) its z axis, and DH
frame i sits at the fixed offset ``C_i = Tz(d) Rz(θ₀) Tx(a) Rx(α)`` from that body frame
(Rz and Tz commute, so the offsets can be split off the joint motion). Therefore:

- ``Joint.origin`` of joint 1 is the identity and that of joint i > 1 is ``C_{i-1}``;
- the link inertials given in DH frame i are transformed into the body frame by ``C_i``
  (`transform_inertial`), so the stored parameters (and the regressor's column names) refer
  to the body frame, not to DH frame i;
- ``C_n`` of the last joint (the flange) belongs to no body and is not stored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.geometry import check_rigid_body, homogeneous, rot_x, rot_z
from dynid.pipeline.model.robot import (
    Drive,
    Joint,
    JointKind,
    JointLimits,
    RobotModel,
    inertial_vector,
    transform_inertial,
)
from dynid.pipeline.model.toml_file import read_robot_toml, robot_name

CONVENTIONS: tuple[str, ...] = ("standard", "modified")
"""Accepted values of the top-level ``convention`` key."""

_TOP_KEYS = frozenset({"name", "convention", "gravity", "description", "joint"})
_REQUIRED = ("type", "a", "d", "mass", "com", "inertia")
_ANGLES = ("alpha", "theta")
JOINT_NUMBER_KEYS = (
    "lower",
    "upper",
    "velocity",
    "acceleration",
    "effort",
    "armature",
    "rotor_inertia",
    "gear_ratio",
    "viscous",
    "coulomb",
    "offset",
)
"""Optional per-joint numbers of a robot TOML file (limits and drive), shared by every TOML kind."""
_JOINT_KEYS = frozenset({"name", *_REQUIRED, *_ANGLES, *(f"{a}_deg" for a in _ANGLES), *JOINT_NUMBER_KEYS})
_KINDS = {"revolute": JointKind.REVOLUTE, "prismatic": JointKind.PRISMATIC}


def robot_from_toml(path: str | Path) -> RobotModel:
    """Read a DH/MDH TOML robot description (format in the module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Returns
    -------
    RobotModel
        A serial chain (joint i's parent is joint i-1) with inertials in dynid's body frames.

    Raises
    ------
    RobotFileError
        On a TOML syntax error, a missing or unknown field, a wrong type, or an unphysical
        value; the message names the file, the joint and the field.
    """
    path = Path(path)
    data = read_robot_toml(path)

    _check_top_keys(data, path)
    name = robot_name(data, path)
    convention = _convention(data, path)
    gravity = _vector(data.get("gravity", [0.0, 0.0, -9.81]), 3, what="'gravity'", path=path)
    tables = _joint_tables(data, path)

    rows = [_read_joint(table, index, path) for index, table in enumerate(tables)]
    _check_unique_names(rows, path)
    joints, inertials = _chain(rows, convention)
    return RobotModel(
        name=name,
        joints=joints,
        inertials=inertials,
        drives=tuple(row.drive for row in rows),
        gravity=gravity,
        source=str(path),
    )


def _check_top_keys(data: dict[str, object], path: Path) -> None:
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise RobotFileError(
            f"unknown top-level key(s) {', '.join(map(repr, unknown))}",
            path=path,
            hint=f"Allowed: {', '.join(sorted(_TOP_KEYS))}; per-joint fields go in [[joint]] tables",
        )


def _convention(data: dict[str, object], path: Path) -> str:
    convention = data.get("convention")
    if convention not in CONVENTIONS:
        shown = "missing" if convention is None else f"{convention!r}"
        raise RobotFileError(
            f"'convention' is {shown}",
            path=path,
            hint='Set convention = "standard" (distal DH) or "modified" (Craig\'s proximal DH)',
        )
    return str(convention)


def _joint_tables(data: dict[str, object], path: Path) -> list[dict[str, object]]:
    tables = data.get("joint")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise RobotFileError(
            "has no [[joint]] tables",
            path=path,
            hint="Describe each joint, base to tip, in a [[joint]] table",
        )
    return tables


def _check_unique_names(rows: list[_Row], path: Path) -> None:
    names = [row.name for row in rows]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise RobotFileError(f"joint name(s) {', '.join(map(repr, duplicates))} used twice", path=path)


def _chain(rows: list[_Row], convention: str) -> tuple[tuple[Joint, ...], np.ndarray]:
    """The joints (origins in dynid's body frames) and the inertials (n, 10) in those frames."""
    joints: list[Joint] = []
    inertials = np.zeros((len(rows), 10))
    previous_offset = np.eye(4)
    for i, row in enumerate(rows):
        link_in_dh = inertial_vector(row.mass, row.com, row.inertia)
        if convention == "modified":
            origin = homogeneous(rot_x(row.alpha)) @ homogeneous(translation=(row.a, 0.0, 0.0))
            origin = origin @ homogeneous(rot_z(row.theta), (0.0, 0.0, row.d))
            inertials[i] = link_in_dh
        else:
            origin = previous_offset
            # Pose of DH frame i in the body frame (DH frame i-1 moved by q_i): Tz(d) Rz(θ₀) Tx(a) Rx(α).
            offset = homogeneous(rot_z(row.theta), (0.0, 0.0, row.d)) @ homogeneous(
                rot_x(row.alpha), (row.a, 0.0, 0.0)
            )
            inertials[i] = transform_inertial(link_in_dh, offset)
            previous_offset = offset
        origin = np.array(origin)
        origin.setflags(write=False)
        axis = np.array([0.0, 0.0, 1.0])
        axis.setflags(write=False)
        joints.append(
            Joint(
                name=row.name,
                kind=row.kind,
                parent=i - 1,
                origin=origin,
                axis=axis,
                limits=row.limits,
                continuous=False,
                child_link=f"link{i + 1}",
            )
        )
    inertials.setflags(write=False)
    return tuple(joints), inertials


@dataclass(frozen=True)
class _Row:
    """One validated [[joint]] table: geometry in m and rad, link inertial in DH frame i."""

    name: str
    kind: JointKind
    a: float
    alpha: float
    d: float
    theta: float
    mass: float
    com: np.ndarray  # (3,)
    inertia: np.ndarray  # (3, 3) about the COM
    limits: JointLimits
    drive: Drive


def _number(value: object, *, what: str, path: Path) -> float:
    # bool is an int in Python but `true` is never a number in a robot file.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RobotFileError(f"{what} must be a number, got {value!r}", path=path)
    out = float(value)
    if not math.isfinite(out):
        raise RobotFileError(f"{what} must be finite, got {value!r}", path=path)
    return out


def _vector(value: object, size: int, *, what: str, path: Path) -> np.ndarray:
    if not isinstance(value, list) or len(value) != size:
        raise RobotFileError(f"{what} must be a list of {size} numbers, got {value!r}", path=path)
    return np.array([_number(v, what=what, path=path) for v in value])


def _field(table: dict[str, object], key: str, label: str, path: Path) -> float:
    return _number(table[key], what=f"{label}: {key!r}", path=path)


def _check_joint_fields(table: dict[str, object], label: str, path: Path) -> None:
    """Raise on unknown or missing fields and on an unknown joint type."""
    unknown = sorted(set(table) - _JOINT_KEYS)
    if unknown:
        raise RobotFileError(
            f"{label}: unknown field(s) {', '.join(map(repr, unknown))}",
            path=path,
            hint=f"Allowed: {', '.join(sorted(_JOINT_KEYS))}",
        )
    missing = [key for key in _REQUIRED if key not in table]
    missing += [key for key in _ANGLES if key not in table and f"{key}_deg" not in table]
    if missing:
        raise RobotFileError(
            f"{label}: missing required field(s) {', '.join(map(repr, missing))}",
            path=path,
            hint="Each [[joint]] needs type, a, alpha (or alpha_deg), d, theta (or theta_deg), mass, com and "
            "inertia",
        )
    jtype = table["type"]
    if not isinstance(jtype, str) or jtype not in _KINDS:
        raise RobotFileError(
            f"{label}: 'type' is {jtype!r}", path=path, hint='Use type = "revolute" or "prismatic"'
        )


def _angles(table: dict[str, object], label: str, path: Path) -> dict[str, float]:
    """α and θ₀ in rad, each given in rad or in degrees (``*_deg``), not both."""
    angles = {}
    for key in _ANGLES:
        if key in table and f"{key}_deg" in table:
            raise RobotFileError(f"{label}: give {key!r} or {key + '_deg'!r}, not both", path=path)
        angles[key] = (
            _field(table, key, label, path)
            if key in table
            else math.radians(_field(table, f"{key}_deg", label, path))
        )
    return angles


def _limits(opt: dict[str, float], label: str, path: Path) -> JointLimits:
    """The joint's limits, after checking every optional number's sign (limits and drive)."""
    for key in ("velocity", "acceleration", "effort", "gear_ratio"):
        if key in opt and opt[key] <= 0.0:
            raise RobotFileError(
                f"{label}: {key!r} must be positive, got {opt[key]:g}",
                path=path,
                hint="Omit a limit for no limit" if key != "gear_ratio" else None,
            )
    for key in ("armature", "rotor_inertia", "viscous", "coulomb"):
        if key in opt and opt[key] < 0.0:
            raise RobotFileError(f"{label}: {key!r} must be ≥ 0, got {opt[key]:g}", path=path)
    lower, upper = opt.get("lower", -np.inf), opt.get("upper", np.inf)
    if lower > upper:
        raise RobotFileError(f"{label}: 'lower' {lower:g} is above 'upper' {upper:g}", path=path)
    return JointLimits(
        lower=lower,
        upper=upper,
        velocity=opt.get("velocity", np.inf),
        acceleration=opt.get("acceleration", np.inf),
        effort=opt.get("effort", np.inf),
    )


def _drive(opt: dict[str, float], label: str, path: Path) -> Drive:
    """The drive: armature (or rotor inertia with gear ratio) and friction."""
    if "armature" in opt and ("rotor_inertia" in opt or "gear_ratio" in opt):
        raise RobotFileError(
            f"{label}: give 'armature' or 'rotor_inertia' with 'gear_ratio', not both", path=path
        )
    if ("rotor_inertia" in opt) != ("gear_ratio" in opt):
        raise RobotFileError(
            f"{label}: 'rotor_inertia' and 'gear_ratio' go together (armature = rotor_inertia·gear_ratio²)",
            path=path,
            hint="Give both, or give the reflected 'armature' directly",
        )
    armature = opt.get("armature", opt.get("rotor_inertia", 0.0) * opt.get("gear_ratio", 1.0) ** 2)
    return Drive(
        armature=armature,
        viscous=opt.get("viscous", 0.0),
        coulomb=opt.get("coulomb", 0.0),
        offset=opt.get("offset", 0.0),
    )


def _read_joint(table: dict[str, object], index: int, path: Path) -> _Row:
    """Validate one [[joint]] table."""
    name = table.get("name", f"joint{index + 1}")
    label = f"[[joint]] {index + 1}" + (f" ({name!r})" if "name" in table else "")
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{label}: 'name' must be a non-empty string", path=path)
    _check_joint_fields(table, label, path)
    angles = _angles(table, label, path)

    mass = _field(table, "mass", label, path)
    com = _vector(table["com"], 3, what=f"{label}: 'com'", path=path)
    ixx, ixy, ixz, iyy, iyz, izz = _vector(table["inertia"], 6, what=f"{label}: 'inertia'", path=path)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    check_rigid_body(mass, inertia, what=f"{label}: the link", path=path, moving=True)

    opt = {key: _field(table, key, label, path) for key in JOINT_NUMBER_KEYS if key in table}
    limits = _limits(opt, label, path)
    drive = _drive(opt, label, path)
    return _Row(
        name=name,
        kind=_KINDS[str(table["type"])],
        a=_field(table, "a", label, path),
        alpha=angles["alpha"],
        d=_field(table, "d", label, path),
        theta=angles["theta"],
        mass=mass,
        com=com,
        inertia=inertia,
        limits=limits,
        drive=drive,
    )
