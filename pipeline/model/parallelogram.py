"""The planar parallelogram arm (Siciliano et al., "Robotics: Modelling, Planning and Control", §7.3.3).

Four links in a vertical plane (x horizontal, y up, joint axes along z), two actuated joints at the
base. Link 1 (length l1) turns with q1, link 2 (length l2) with q2, both about the base axis. Link 3
is hinged at the tip of link 2 and stays parallel to link 1; link 4 is hinged at the tip of link 1,
stays parallel to link 2 and carries the end effector at distance l5 from that hinge, on the side
opposite to the closing hinge (p_EE = l1 (c1, s1) − l5 (c2, s2)). The chain closes when l3 = l1 and
l4 = l2. Center of mass i lies on link i's axis at lc_i from its hinge (for link 4: towards the end
effector), I_i is link i's moment of inertia about its COM (z axis).

The model is a spanning tree of the four bodies plus θ = T q (see `dynid.pipeline.model.robot.Closure`):

=====  ========  ====================================  =====================
body   parent    joint origin (in the parent's frame)  coordinate θ = T q
=====  ========  ====================================  =====================
link1  base      identity                              q1
link2  base      identity                              q2
link3  link2     (l2, 0, 0)                            q1 − q2  (so link 3's angle is q1)
link4  link1     (l1, 0, 0), turned by π about z       q2 − q1  (link 4 points along −(c2, s2))
=====  ========  ====================================  =====================

With it, B(q), c and g in (q1, q2) are the textbook's closed forms: b11 = I1 + m1 lc1² + I3 + m3 lc3²
+ m4 l1², b22 = I2 + m2 lc2² + I4 + m4 lc4² + m3 l2², b12 = (m3 l2 lc3 − m4 l1 lc4) cos(q2 − q1), and
g = g0 ((m1 lc1 + m3 lc3 + m4 l1) c1, (m2 lc2 + m3 l2 − m4 lc4) c2). Under the design condition
m3 l2 lc3 = m4 l1 lc4, B is diagonal and constant and c ≡ 0.

TOML format::

    kind = "parallelogram"
    name = "parallelogram"          # optional, default the file stem
    gravity = 9.81                  # g0 (m/s²) along −y; or a 3-vector in the base frame
    l1 = 0.5  l2 = 0.3  l5 = 0.7    # m; l3, l4 optional and then must equal l1, l2
    lc1 = ...  lc2 = ...  lc3 = ...  lc4 = ...     # m
    m1 = ...  ...  m4 = ...                        # kg
    I1 = ...  ...  I4 = ...                        # kg·m², about the COM

    [[joint]]                       # optional, two tables: joint 1 then joint 2
    name = "joint1"
    lower = 0.0  upper = 1.2  velocity = 2.0  acceleration = 8.0  effort = 60.0
    armature = ... | rotor_inertia = ... gear_ratio = ...
    viscous = ...  coulomb = ...  offset = ...
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.dh import JOINT_NUMBER_KEYS
from dynid.pipeline.model.geometry import check_rigid_body, homogeneous, rot_z
from dynid.pipeline.model.robot import (
    Closure,
    Drive,
    Joint,
    JointKind,
    JointLimits,
    RobotModel,
    inertial_vector,
)
from dynid.pipeline.model.toml_file import read_robot_toml, robot_name
from numpy.typing import ArrayLike

KIND = "parallelogram"
"""Value of the top-level ``kind`` key of a parallelogram TOML."""

BODY_NAMES: tuple[str, ...] = ("link1", "link2", "link3", "link4")
"""Names of the four bodies (the rows of the model's inertials)."""

COUPLING = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0], [-1.0, 1.0]])
"""T in θ = T q (rows: link1..link4)."""
COUPLING.setflags(write=False)

_LENGTHS = ("l1", "l2", "l3", "l4", "l5")
_BODY_KEYS = tuple(f"{p}{i}" for p in ("lc", "m", "I") for i in range(1, 5))
_TOP_KEYS = frozenset({"kind", "name", "gravity", "description", "joint", *_LENGTHS, *_BODY_KEYS})
_JOINT_NUMBERS = JOINT_NUMBER_KEYS
_CLOSURE_RTOL = 1e-9
"""Relative tolerance of l3 = l1 and l4 = l2 (the file's own numbers, so round-off only)."""


def is_parallelogram_file(path: str | Path) -> bool:
    """True when a TOML file declares ``kind = "parallelogram"``.

    False when it cannot be read: the DH reader then reports why.
    """
    try:
        data = read_robot_toml(path)
    except RobotFileError:
        return False
    return data.get("kind") == KIND


def _number(data: dict[str, object], key: str, path: Path, *, what: str | None = None) -> float:
    value = data.get(key)
    label = what or f"'{key}'"
    if value is None:
        raise RobotFileError(f"{label} is missing", path=path, hint=f"A parallelogram arm needs {key}")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
        raise RobotFileError(f"{label} must be a finite number, got {value!r}", path=path)
    return float(value)


def _joint(table: object, index: int, path: Path) -> tuple[str, JointLimits, Drive]:
    label = f"[[joint]] {index + 1}"
    if not isinstance(table, dict):
        raise RobotFileError(f"{label} must be a table", path=path)
    unknown = sorted(set(table) - {"name", *_JOINT_NUMBERS})
    if unknown:
        raise RobotFileError(
            f"{label}: unknown key(s) {', '.join(map(repr, unknown))}",
            path=path,
            hint=f"Allowed: name, {', '.join(_JOINT_NUMBERS)}",
        )
    name = table.get("name", f"joint{index + 1}")
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{label}: 'name' must be a non-empty string", path=path)
    opt = {k: _number(table, k, path, what=f"{label} '{k}'") for k in _JOINT_NUMBERS if k in table}
    for key in ("velocity", "acceleration", "effort", "gear_ratio"):
        if key in opt and not opt[key] > 0:
            raise RobotFileError(f"{label}: '{key}' must be positive, got {opt[key]}", path=path)
    for key in ("armature", "rotor_inertia", "viscous", "coulomb"):
        if key in opt and opt[key] < 0:
            raise RobotFileError(f"{label}: '{key}' must be ≥ 0, got {opt[key]}", path=path)
    if "armature" in opt and ("rotor_inertia" in opt or "gear_ratio" in opt):
        raise RobotFileError(
            f"{label}: give 'armature' or 'rotor_inertia' with 'gear_ratio', not both", path=path
        )
    if ("rotor_inertia" in opt) != ("gear_ratio" in opt):
        raise RobotFileError(
            f"{label}: 'rotor_inertia' and 'gear_ratio' go together (armature = rotor_inertia·gear_ratio²)",
            path=path,
        )
    lower, upper = opt.get("lower", -np.inf), opt.get("upper", np.inf)
    if not lower < upper:
        raise RobotFileError(f"{label}: 'lower' ({lower}) must be below 'upper' ({upper})", path=path)
    limits = JointLimits(
        lower=lower,
        upper=upper,
        velocity=opt.get("velocity", np.inf),
        acceleration=opt.get("acceleration", np.inf),
        effort=opt.get("effort", np.inf),
    )
    armature = opt.get("armature", opt.get("rotor_inertia", 0.0) * opt.get("gear_ratio", 1.0) ** 2)
    drive = Drive(
        armature=armature,
        viscous=opt.get("viscous", 0.0),
        coulomb=opt.get("coulomb", 0.0),
        offset=opt.get("offset", 0.0),
    )
    return name, limits, drive


def _frozen(arr: ArrayLike) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


def _check_top_keys(data: dict[str, object], path: Path) -> None:
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise RobotFileError(
            f"unknown key(s) {', '.join(map(repr, unknown))} for a parallelogram arm",
            path=path,
            hint="Allowed: kind, name, gravity, l1…l5, lc1…lc4, m1…m4, I1…I4 and [[joint]] tables",
        )


def _lengths(data: dict[str, object], path: Path) -> dict[str, float]:
    """l1…l5 (m), with l3 = l1 and l4 = l2 checked (or filled in when absent)."""
    length = {k: _number(data, k, path) for k in ("l1", "l2", "l5")}
    for key, ref in (("l3", "l1"), ("l4", "l2")):
        length[key] = _number(data, key, path) if key in data else length[ref]
        if abs(length[key] - length[ref]) > _CLOSURE_RTOL * max(abs(length[ref]), 1e-300):
            raise RobotFileError(
                f"{key} = {length[key]} differs from {ref} = {length[ref]}: "
                "the links do not form a parallelogram",
                path=path,
                hint=f"A parallelogram arm needs l3 = l1 and l4 = l2; set {key} = {length[ref]} or omit it",
            )
    for key in ("l1", "l2"):
        if not length[key] > 0:
            raise RobotFileError(f"'{key}' must be positive, got {length[key]}", path=path)
    return length


def _gravity(data: dict[str, object], path: Path) -> np.ndarray:
    """The gravity vector (m/s², base frame): a 3-list, or g0 along −y."""
    gravity_raw = data.get("gravity", 9.81)
    if isinstance(gravity_raw, list):
        if len(gravity_raw) != 3:
            raise RobotFileError(
                f"'gravity' must be g0 or a list of 3 numbers, got {gravity_raw!r}", path=path
            )
        return np.array([_number({"g": v}, "g", path, what="'gravity'") for v in gravity_raw])
    return (
        np.array([0.0, -_number(data, "gravity", path), 0.0])
        if "gravity" in data
        else np.array([0.0, -9.81, 0.0])
    )


def _joint_rows(data: dict[str, object], path: Path) -> list[tuple[str, JointLimits, Drive]]:
    """(name, limits, drive) of the two actuated joints, from the [[joint]] tables or the defaults."""
    tables = data.get("joint", [])
    if not isinstance(tables, list) or len(tables) not in (0, 2):
        raise RobotFileError(
            "needs exactly two [[joint]] tables (joint 1, then joint 2) or none",
            path=path,
            hint="The parallelogram arm has two actuated joints, q1 and q2",
        )
    rows = [_joint(t, i, path) for i, t in enumerate(tables)] or [
        ("joint1", JointLimits(), Drive()),
        ("joint2", JointLimits(), Drive()),
    ]
    if rows[0][0] == rows[1][0]:
        raise RobotFileError(f"joint name {rows[0][0]!r} used twice", path=path)
    return rows


def _inertials(body: dict[str, float], path: Path) -> np.ndarray:
    """The four links' standard parameters (4, 10) about their hinges."""
    inertials = np.zeros((4, 10))
    for i in range(4):
        mass, lc, inertia = body[f"m{i + 1}"], body[f"lc{i + 1}"], body[f"I{i + 1}"]
        # A plate in the arm's plane: I about z, half of it about each in-plane axis (physical:
        # the triangle inequality holds with equality for Izz); only Izz acts in planar motion.
        inertia_com = np.diag([0.5 * inertia, 0.5 * inertia, inertia])
        check_rigid_body(mass, inertia_com, what=f"link {i + 1}", path=path, moving=True)
        inertials[i] = inertial_vector(mass, np.array([lc, 0.0, 0.0]), inertia_com)
    return inertials


def _closure(length: dict[str, float], z: np.ndarray) -> Closure:
    """The spanning tree of the four bodies (module docstring's table) with θ = T q."""
    origins = [
        np.eye(4),
        np.eye(4),
        homogeneous(translation=(length["l2"], 0.0, 0.0)),
        homogeneous(rot_z(math.pi), (length["l1"], 0.0, 0.0)),
    ]
    bodies = tuple(
        Joint(
            name=BODY_NAMES[i],
            kind=JointKind.REVOLUTE,
            parent=parent,
            origin=_frozen(origin),
            axis=z,
            child_link=BODY_NAMES[i],
        )
        for i, (parent, origin) in enumerate(zip((-1, -1, 1, 0), origins, strict=True))
    )
    return Closure(
        kind=KIND,
        bodies=bodies,
        coupling=COUPLING,
        geometry=tuple((k, length[k]) for k in _LENGTHS),
    )


def parallelogram_from_toml(path: str | Path) -> RobotModel:
    """Read a parallelogram-arm TOML (format in the module docstring).

    Returns
    -------
    RobotModel
        Two independent joints (q1, q2) with a `Closure` over the four bodies.

    Raises
    ------
    RobotFileError
        On a TOML error, a missing or unknown key, an unphysical value, or l3 ≠ l1 / l4 ≠ l2
        (then the four links do not form a parallelogram).
    """
    path = Path(path)
    data = read_robot_toml(path)
    _check_top_keys(data, path)
    name = robot_name(data, path)
    length = _lengths(data, path)
    body = {k: _number(data, k, path) for k in _BODY_KEYS}
    gravity = _gravity(data, path)
    rows = _joint_rows(data, path)

    z = _frozen([0.0, 0.0, 1.0])
    inertials = _inertials(body, path)
    closure = _closure(length, z)
    joints = tuple(
        Joint(
            name=row[0],
            kind=JointKind.REVOLUTE,
            parent=-1,
            origin=_frozen(np.eye(4)),
            axis=z,
            limits=row[1],
            child_link=BODY_NAMES[i],
        )
        for i, row in enumerate(rows)
    )
    return RobotModel(
        name=name,
        joints=joints,
        inertials=_frozen(inertials),
        drives=tuple(row[2] for row in rows),
        gravity=_frozen(gravity),
        source=str(path),
        closure=closure,
    )


def lengths(model: RobotModel) -> dict[str, float]:
    """l1…l5 of a parallelogram model (m)."""
    if model.closure is None or model.closure.kind != KIND:
        raise ValueError(f"robot '{model.name}' is not a parallelogram arm")
    return dict(model.closure.geometry)


def decoupling(model: RobotModel) -> dict[str, float | bool]:
    """The textbook's design condition m3·l2·lc3 = m4·l1·lc4, from the model's own parameters.

    m3·lc3 and m4·lc4 are the first moments along links 3 and 4 (``link3.mx``, ``link4.mx``), so
    this also reads an identified model. The off-axis first moments (``my``) add a sin(q2 − q1)
    term to b12; the condition for B constant is then also l2·my3 = −l1·my4 (zero for the TOML's
    bodies, whose COMs lie on the links' axes).

    Returns
    -------
    dict
        ``lhs`` = m3·l2·lc3 and ``rhs`` = m4·l1·lc4 (kg·m²), ``b12_cos``, ``b12_sin`` (kg·m², the
        amplitudes of b12 in cos(q2 − q1) and sin(q2 − q1)) and ``holds`` (both amplitudes below
        1e-12 of the diagonal's scale).
    """
    geo = lengths(model)
    pi = np.asarray(model.inertials, dtype=float)
    lhs = geo["l2"] * pi[2, 1]
    rhs = geo["l1"] * pi[3, 1]
    b12_sin = geo["l2"] * pi[2, 2] + geo["l1"] * pi[3, 2]
    scale = max(float(pi[:, 9].sum() + pi[:, 0].sum() * max(geo["l1"], geo["l2"]) ** 2), 1e-300)
    holds = bool(abs(lhs - rhs) <= 1e-12 * scale and abs(b12_sin) <= 1e-12 * scale)
    return {
        "lhs": float(lhs),
        "rhs": float(rhs),
        "b12_cos": float(lhs - rhs),
        "b12_sin": float(b12_sin),
        "holds": holds,
    }
