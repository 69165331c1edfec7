"""Read a URDF file into a `RobotModel`.

What is read
------------
- Joints of type ``revolute``, ``continuous`` (revolute without position limits, flagged
  ``continuous``) and ``prismatic`` become model joints; ``fixed`` joints are merged away:
  the inertial of every link fixed to a moving link (through fixed chains of any depth) is
  transformed into that link's frame and added to it, and links fixed to the root link
  belong to the base. Every link merged so keeps its name and its pose in its body (or the
  base) as a `FixedFrame` of `RobotModel.frames` (tool0, flange, TCP and sensor frames).
  ``floating``, ``planar`` and ``<mimic>`` joints are
  rejected: dynid models fixed-base arms whose every joint has its own coordinate.
- The links must form one tree with a single root link. Joints are numbered depth first
  from the root, each link's child joints in document order, so a serial chain keeps its
  order and a parent always precedes its children.
- ``<origin xyz rpy>`` (URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll)) of each joint gives
  `Joint.origin` (composed with the fixed joints between the parent moving link and this
  joint); ``<axis xyz>`` (default 1 0 0) is normalized.
- ``<inertial>`` (origin xyz rpy, mass, inertia about the COM in the rotated inertial frame)
  gives the 10 standard parameters about the link frame origin. A link a joint moves must
  have one (or have links with inertials fixed to it); links only fixed to others, such as
  tool frames, may omit it. Masses must be ≥ 0, inertias physically consistent (positive
  semi-definite, triangle inequality), and each moved body must end up with m > 0 and a
  positive-definite inertia.
- ``<limit lower upper velocity effort>`` give `JointLimits` (``inf`` where absent, where
  urdfdom would read an absent lower/upper as 0; a continuous joint has no position limits).
  As a dynid extension, ``<limit acceleration=..>`` (rad/s² or m/s²) is read too; other URDF
  readers ignore the attribute. A zero velocity or effort limit is read as "no limit" (many
  URDFs write 0 for "unspecified") with a warning.
- ``<dynamics damping friction>`` give the viscous and Coulomb friction of the joint's drive.
- A single-joint ``<transmission>`` whose ``<actuator>`` has a ``<rotor_inertia>`` (kg·m²,
  motor side) gives the armature I_m·n_r², n_r being ``<mechanicalReduction>`` (default 1).
  Drake's ``<drake:rotor_inertia value>`` and ``<drake:gear_ratio value>`` (default 1) in the
  same actuator (``xmlns:drake="http://drake.mit.edu"``) give it too; where both are present,
  dynid's tag is used and a disagreement is warned about.

Safety
------
A URDF is untrusted input. It is parsed with defusedxml with DTDs forbidden, so entity
expansion ("billion laughs") and external entities or references are refused before any
expansion happens; nothing is fetched from the network or the file system.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.geometry import check_rigid_body, com_inertia, homogeneous, rot_x, rot_y, rot_z
from dynid.pipeline.model.robot import (
    Drive,
    FixedFrame,
    Joint,
    JointKind,
    JointLimits,
    RobotModel,
    inertial_vector,
    transform_inertial,
)

_log = logging.getLogger(__name__)

_XACRO_NAMESPACES = (
    "http://www.ros.org/wiki/xacro",
    "http://ros.org/wiki/xacro",
    "http://wiki.ros.org/xacro",
)
_MOVING_TYPES = {
    "revolute": JointKind.REVOLUTE,
    "continuous": JointKind.REVOLUTE,
    "prismatic": JointKind.PRISMATIC,
}
_UNSUPPORTED_TYPES = ("floating", "planar")
_DRAKE_NAMESPACE = "http://drake.mit.edu"
_DRAKE_ROTOR = f"{{{_DRAKE_NAMESPACE}}}rotor_inertia"
_DRAKE_GEAR = f"{{{_DRAKE_NAMESPACE}}}gear_ratio"


@dataclass(frozen=True)
class _Link:
    name: str
    inertial: np.ndarray | None  # 10 standard parameters about the link origin, or None without <inertial>


@dataclass(frozen=True)
class _UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    element: ET.Element


def robot_from_urdf(path: str | Path) -> RobotModel:
    """Read a URDF robot description.

    Parameters
    ----------
    path : str or Path
        The ``.urdf`` file.

    Returns
    -------
    RobotModel
        Joints in depth-first order from the root link; inertials about each moved link's
        frame with fixed children merged in; gravity (0, 0, -9.81) m/s² along the base z;
        `source` is `path`.

    Raises
    ------
    RobotFileError
        Malformed or unsafe XML, an unsupported joint, an inconsistent tree, or
        unphysical inertials; the message names the file and the element.
    """
    path = Path(path)
    root = _parse(path)
    links = _read_links(root, path)
    joints = _read_joints(root, path, links)
    return _build(root, path, links, joints)


def _parse(path: Path) -> ET.Element:
    try:
        tree = SafeET.parse(path, forbid_dtd=True)
    except defusedxml.DefusedXmlException as exc:
        raise RobotFileError(
            f"contains a DTD or entity declarations ({type(exc).__name__}), which dynid refuses in an "
            "untrusted URDF (entity expansion, external references)",
            path=path,
            hint="Remove the <!DOCTYPE ...> block; URDF does not use one",
        ) from None
    except ET.ParseError as exc:
        raise RobotFileError(f"is not well-formed XML ({exc})", path=path) from None
    except (OSError, UnicodeError) as exc:
        raise RobotFileError(f"cannot be read ({exc})", path=path) from None
    except (LookupError, ValueError) as exc:
        # expat raises these for an unknown or multi-byte encoding declaration (utf-4, shift_jis).
        raise RobotFileError(
            f"declares an encoding dynid cannot read ({exc})",
            path=path,
            hint='Save it as UTF-8 with <?xml version="1.0" encoding="UTF-8"?>',
        ) from None
    root = tree.getroot()
    assert root is not None  # a parsed document has a root element
    for element in root.iter():
        if not isinstance(element.tag, str):
            continue
        if element.tag.startswith("{"):
            namespace, _, local = element.tag[1:].partition("}")
            if namespace.rstrip("/") in _XACRO_NAMESPACES:
                raise RobotFileError(
                    f"contains the xacro element <xacro:{local}>: it is a xacro macro file, not a URDF",
                    path=path,
                    hint="Expand it first, e.g. `xacro robot.urdf.xacro > robot.urdf`",
                )
            if namespace != _DRAKE_NAMESPACE:
                element.tag = local  # Drake's tags keep their namespace: <drake:rotor_inertia> is not ours
    if root.tag != "robot":
        raise RobotFileError(
            f"the root element is <{root.tag}>, not <robot>", path=path, hint="Give a URDF robot description"
        )
    return root


def _floats(text: str | None, count: int, *, what: str, path: Path, default: str | None = None) -> np.ndarray:
    """Parse `count` whitespace-separated finite numbers of an attribute."""
    if text is None:
        if default is None:
            raise RobotFileError(f"{what} is missing", path=path)
        text = default
    try:
        values = np.array([float(tok) for tok in text.split()], dtype=float)
    except ValueError:
        hint = "It looks like an unexpanded xacro expression; run xacro first" if "${" in text else None
        raise RobotFileError(f"{what} must be numbers, got {text!r}", path=path, hint=hint) from None
    if values.size != count:
        raise RobotFileError(f"{what} needs {count} number(s), got {text!r}", path=path)
    if not np.all(np.isfinite(values)):
        raise RobotFileError(f"{what} must be finite, got {text!r}", path=path)
    return values


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    roll, pitch, yaw = rpy
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def _origin(element: ET.Element | None, *, what: str, path: Path) -> np.ndarray:
    """The (4, 4) transform of an ``<origin xyz rpy>`` child (identity if absent)."""
    if element is None:
        return np.eye(4)
    xyz = _floats(element.get("xyz"), 3, what=f"{what} <origin xyz>", path=path, default="0 0 0")
    rpy = _floats(element.get("rpy"), 3, what=f"{what} <origin rpy>", path=path, default="0 0 0")
    return homogeneous(_rpy_matrix(rpy), xyz)


def _read_links(root: ET.Element, path: Path) -> dict[str, _Link]:
    links: dict[str, _Link] = {}
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            raise RobotFileError("a <link> has no name", path=path)
        if name in links:
            raise RobotFileError(f"link {name!r} is defined twice", path=path)
        links[name] = _read_link(element, name, path)
    if not links:
        raise RobotFileError("has no <link> elements", path=path, hint="Give a URDF robot description")
    return links


def _read_link(element: ET.Element, name: str, path: Path) -> _Link:
    inertial = element.find("inertial")
    if inertial is None:
        return _Link(name, None)
    what = f"link {name!r} <inertial>"
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise RobotFileError(f"{what} has no <mass>", path=path)
    mass = float(_floats(mass_el.get("value"), 1, what=f"{what} <mass value>", path=path)[0])
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise RobotFileError(f"{what} has no <inertia>", path=path)
    ixx, ixy, ixz, iyy, iyz, izz = (
        float(_floats(inertia_el.get(key), 1, what=f"{what} <inertia {key}>", path=path)[0])
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    )
    frame = _origin(inertial.find("origin"), what=what, path=path)
    rot = frame[:3, :3]
    inertia_link_axes = rot @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ rot.T
    check_rigid_body(mass, inertia_link_axes, what=f"link {name!r}", path=path, moving=False)
    return _Link(name, inertial_vector(mass, frame[:3, 3], inertia_link_axes))


def _read_joints(root: ET.Element, path: Path, links: dict[str, _Link]) -> list[_UrdfJoint]:
    joints: list[_UrdfJoint] = []
    names: set[str] = set()
    parent_of: dict[str, str] = {}
    for element in root.findall("joint"):
        name = element.get("name")
        if not name:
            raise RobotFileError("a <joint> has no name", path=path)
        if name in names:
            raise RobotFileError(f"joint {name!r} is defined twice", path=path)
        names.add(name)
        jtype = element.get("type")
        if jtype is None:
            raise RobotFileError(f"joint {name!r} has no type", path=path)
        if jtype in _UNSUPPORTED_TYPES:
            raise RobotFileError(
                f"joint {name!r} is {jtype}; dynid supports fixed-base arms with revolute, continuous, "
                "prismatic and fixed joints only",
                path=path,
                hint="Remove the joint (fix the base to the world) or replace it by single-axis joints",
            )
        if jtype not in _MOVING_TYPES and jtype != "fixed":
            raise RobotFileError(
                f"joint {name!r} has unknown type {jtype!r}",
                path=path,
                hint="Use revolute, continuous, prismatic or fixed",
            )
        if element.find("mimic") is not None:
            raise RobotFileError(
                f"joint {name!r} is a mimic joint; dynid needs every moving joint to have its own coordinate",
                path=path,
                hint="Remove the mimic joint and its child links (e.g. a second gripper finger)",
            )
        ends = []
        for end in ("parent", "child"):
            end_el = element.find(end)
            link = None if end_el is None else end_el.get("link")
            if not link:
                raise RobotFileError(f"joint {name!r} has no <{end} link=...>", path=path)
            if link not in links:
                raise RobotFileError(f"joint {name!r} names an undefined {end} link {link!r}", path=path)
            ends.append(link)
        parent, child = ends
        if child in parent_of:
            raise RobotFileError(
                f"link {child!r} is the child of two joints, {parent_of[child]!r} and {name!r}",
                path=path,
                hint="A URDF is a tree: a link has at most one parent joint (closed chains are unsupported)",
            )
        parent_of[child] = name
        origin = _origin(element.find("origin"), what=f"joint {name!r}", path=path)
        joints.append(_UrdfJoint(name, jtype, parent, child, origin, element))
    return joints


def _root_link(path: Path, links: dict[str, _Link], joints: list[_UrdfJoint]) -> str:
    children = {j.child for j in joints}
    roots = [name for name in links if name not in children]
    if not roots:
        raise RobotFileError(
            "the joints form a closed loop: every link has a parent joint, so there is no root link",
            path=path,
            hint="A URDF is a tree; closed kinematic chains are not supported",
        )
    if len(roots) > 1:
        listed = ", ".join(repr(r) for r in roots)
        raise RobotFileError(
            f"the links are not connected into one tree: {len(roots)} links have no parent joint ({listed})",
            path=path,
            hint="Connect every link to the tree with a joint, or remove the stray links",
        )
    return roots[0]


def _limits(element: ET.Element, name: str, jtype: str, path: Path) -> JointLimits:
    limit = element.find("limit")
    if limit is None:
        return JointLimits()
    what = f"joint {name!r} <limit"
    values: dict[str, float] = {}
    for key in ("lower", "upper", "velocity", "acceleration", "effort"):
        text = limit.get(key)
        if text is not None:
            values[key] = float(_floats(text, 1, what=f"{what} {key}>", path=path)[0])
    for key in ("velocity", "acceleration", "effort"):
        if key in values:
            if values[key] < 0.0:
                raise RobotFileError(
                    f"{what} {key}> is negative ({values[key]:g})",
                    path=path,
                    hint="Limits are magnitudes; omit the attribute for no limit",
                )
            if values[key] == 0.0:
                _log.warning("%s: joint %r has %s limit 0; read as no limit", path, name, key)
                del values[key]
    if jtype == "continuous":
        values.pop("lower", None)
        values.pop("upper", None)
    lower, upper = values.get("lower", -np.inf), values.get("upper", np.inf)
    if lower > upper:
        raise RobotFileError(
            f"joint {name!r} has lower limit {lower:g} above upper limit {upper:g}", path=path
        )
    return JointLimits(
        lower=lower,
        upper=upper,
        velocity=values.get("velocity", np.inf),
        acceleration=values.get("acceleration", np.inf),
        effort=values.get("effort", np.inf),
    )


def _friction(element: ET.Element, name: str, path: Path) -> tuple[float, float]:
    dynamics = element.find("dynamics")
    if dynamics is None:
        return 0.0, 0.0
    out = []
    for key in ("damping", "friction"):
        value = float(
            _floats(dynamics.get(key), 1, what=f"joint {name!r} <dynamics {key}>", path=path, default="0")[0]
        )
        if value < 0.0:
            raise RobotFileError(f"joint {name!r} has negative <dynamics {key}> {value:g}", path=path)
        out.append(value)
    return out[0], out[1]


def _armatures(root: ET.Element, path: Path, moving: dict[str, int]) -> dict[int, float]:
    """Reflected rotor inertia per joint index from single-joint transmissions that give one."""
    armature: dict[int, float] = {}
    for trans in root.findall("transmission"):
        tname = trans.get("name", "?")
        actuators = trans.findall("actuator")
        if not any(_gives_rotor_inertia(a) for a in actuators):
            continue
        joint_els = trans.findall("joint")
        if len(joint_els) != 1 or len(actuators) != 1:
            _log.warning(
                "%s: transmission %r couples several joints/actuators; its rotor inertia is ignored",
                path,
                tname,
            )
            continue
        jname = joint_els[0].get("name")
        if jname not in moving:
            raise RobotFileError(
                f"transmission {tname!r} names {jname!r}, which is not a moving joint", path=path
            )
        index = moving[jname]
        if index in armature:
            raise RobotFileError(f"joint {jname!r} has rotor inertia in two transmissions", path=path)
        armature[index] = _reflected_inertia(trans, actuators[0], f"transmission {tname!r}", path)
    return armature


def _gives_rotor_inertia(actuator: ET.Element) -> bool:
    return actuator.find("rotor_inertia") is not None or actuator.find(_DRAKE_ROTOR) is not None


def _reflected_inertia(trans: ET.Element, actuator: ET.Element, what: str, path: Path) -> float:
    """I_m·n_r² of one actuator, from dynid's tags, else from Drake's (which must then agree)."""
    dynid = _dynid_reflected(trans, actuator, what, path)
    drake = _drake_reflected(actuator, what, path)
    if dynid is None:
        assert drake is not None  # the actuator gives one of the two (`_gives_rotor_inertia`)
        return drake
    if drake is not None and abs(drake - dynid) > 1e-9 * max(abs(dynid), 1e-300):
        _log.warning(
            "%s: %s: drake:rotor_inertia·gear_ratio² = %g but <rotor_inertia>·reduction² = %g; "
            "dynid's tag is used",
            path,
            what,
            drake,
            dynid,
        )
    return dynid


def _dynid_reflected(trans: ET.Element, actuator: ET.Element, what: str, path: Path) -> float | None:
    rotor_el = actuator.find("rotor_inertia")
    if rotor_el is None:
        return None
    rotor = float(_floats(rotor_el.text, 1, what=f"{what} <rotor_inertia>", path=path)[0])
    reduction_el = actuator.find("mechanicalReduction")
    if reduction_el is None:
        reduction_el = trans.find("mechanicalReduction")
    reduction = 1.0
    if reduction_el is not None:
        reduction = float(_floats(reduction_el.text, 1, what=f"{what} <mechanicalReduction>", path=path)[0])
    return _checked_reflection(rotor, reduction, what, "<rotor_inertia>", "<mechanicalReduction>", path)


def _drake_reflected(actuator: ET.Element, what: str, path: Path) -> float | None:
    rotor_el = actuator.find(_DRAKE_ROTOR)
    if rotor_el is None:
        return None
    rotor = float(_floats(rotor_el.get("value"), 1, what=f"{what} <drake:rotor_inertia value>", path=path)[0])
    gear_el = actuator.find(_DRAKE_GEAR)
    gear = 1.0
    if gear_el is not None:
        gear = float(_floats(gear_el.get("value"), 1, what=f"{what} <drake:gear_ratio value>", path=path)[0])
    return _checked_reflection(rotor, gear, what, "<drake:rotor_inertia>", "<drake:gear_ratio>", path)


def _checked_reflection(
    rotor: float, ratio: float, what: str, rotor_tag: str, ratio_tag: str, path: Path
) -> float:
    if rotor < 0.0:
        raise RobotFileError(f"{what} has negative {rotor_tag} {rotor:g}", path=path)
    if ratio == 0.0:
        raise RobotFileError(f"{what} has {ratio_tag} 0", path=path)
    return rotor * ratio**2


@dataclass
class _Tree:
    """The URDF tree reduced to moving joints: each link rigidly attached to one moving body."""

    joints: list[Joint]
    frictions: list[tuple[float, float]]
    body_of: dict[str, int]  # moving-joint index whose body the link belongs to (-1: the base)
    pose_in_body: dict[str, np.ndarray]  # (4, 4) pose of the link frame in that body's frame


def _build(root: ET.Element, path: Path, links: dict[str, _Link], joints: list[_UrdfJoint]) -> RobotModel:
    tree = _walk(path, links, joints)
    inertials = _merge_inertials(path, links, tree)
    armature = _armatures(root, path, {j.name: i for i, j in enumerate(tree.joints)})
    drives = tuple(
        Drive(armature=armature.get(i, 0.0), viscous=fv, coulomb=fc)
        for i, (fv, fc) in enumerate(tree.frictions)
    )
    return RobotModel(
        name=root.get("name") or path.stem,
        joints=tuple(tree.joints),
        inertials=inertials,
        drives=drives,
        gravity=np.array([0.0, 0.0, -9.81]),
        source=str(path),
        frames=_fixed_frames(links, tree),
    )


def _fixed_frames(links: dict[str, _Link], tree: _Tree) -> tuple[FixedFrame, ...]:
    """Every link that no moving joint moves, with its body and its pose there, in document order."""
    moved = {joint.child_link for joint in tree.joints}
    frames = []
    for name in links:
        if name in moved:
            continue
        pose = np.array(tree.pose_in_body[name], dtype=float)
        pose.setflags(write=False)
        frames.append(FixedFrame(name=name, body=tree.body_of[name], transform=pose))
    return tuple(frames)


def _walk(path: Path, links: dict[str, _Link], joints: list[_UrdfJoint]) -> _Tree:
    """Number the moving joints depth first from the root and fold fixed joints into poses."""
    root_link = _root_link(path, links, joints)
    children: dict[str, list[_UrdfJoint]] = {name: [] for name in links}
    for joint in joints:
        children[joint.parent].append(joint)
    tree = _Tree([], [], {root_link: -1}, {root_link: np.eye(4)})
    stack = list(reversed(children[root_link]))
    while stack:
        joint = stack.pop()
        parent_body = tree.body_of[joint.parent]
        to_joint = tree.pose_in_body[joint.parent] @ joint.origin
        if joint.type == "fixed":
            tree.body_of[joint.child] = parent_body
            tree.pose_in_body[joint.child] = to_joint
        else:
            to_joint.setflags(write=False)
            tree.joints.append(
                Joint(
                    name=joint.name,
                    kind=_MOVING_TYPES[joint.type],
                    parent=parent_body,
                    origin=to_joint,
                    axis=_axis(joint, path),
                    limits=_limits(joint.element, joint.name, joint.type, path),
                    continuous=joint.type == "continuous",
                    child_link=joint.child,
                )
            )
            tree.frictions.append(_friction(joint.element, joint.name, path))
            tree.body_of[joint.child] = len(tree.joints) - 1
            tree.pose_in_body[joint.child] = np.eye(4)
        stack.extend(reversed(children[joint.child]))

    unreached = [name for name in links if name not in tree.body_of]
    if unreached:
        listed = ", ".join(repr(n) for n in unreached)
        raise RobotFileError(
            f"links {listed} are not reachable from the root link {root_link!r}: their joints form a "
            "closed loop",
            path=path,
            hint="A URDF is a tree; closed kinematic chains are not supported",
        )
    if not tree.joints:
        raise RobotFileError(
            "has no moving joints (revolute, continuous or prismatic)", path=path, hint="Nothing to identify"
        )
    return tree


def _axis(joint: _UrdfJoint, path: Path) -> np.ndarray:
    axis_el = joint.element.find("axis")
    axis = _floats(
        None if axis_el is None else axis_el.get("xyz"),
        3,
        what=f"joint {joint.name!r} <axis xyz>",
        path=path,
        default="1 0 0",
    )
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        raise RobotFileError(f"joint {joint.name!r} has a zero <axis>", path=path)
    unit = axis / norm
    unit.setflags(write=False)
    return unit


def _merge_inertials(path: Path, links: dict[str, _Link], tree: _Tree) -> np.ndarray:
    """Sum every link's inertial into the body it is fixed to; check each body is a physical one."""
    n = len(tree.joints)
    inertials = np.zeros((n, 10))
    attached: list[list[str]] = [[] for _ in range(n)]
    has_inertial = [False] * n
    for name, link in links.items():
        body = tree.body_of[name]
        if body < 0:
            continue  # fixed to the base: never moves, never identified
        if name != tree.joints[body].child_link:
            attached[body].append(name)
        if link.inertial is not None:
            has_inertial[body] = True
            inertials[body] += transform_inertial(link.inertial, tree.pose_in_body[name])

    for i, joint in enumerate(tree.joints):
        what = f"link {joint.child_link!r} (moved by joint {joint.name!r})"
        if attached[i]:
            what += " with the links fixed to it (" + ", ".join(repr(a) for a in attached[i]) + ")"
        if not has_inertial[i]:
            raise RobotFileError(
                f"{what} has no <inertial>",
                path=path,
                hint="Give it <inertial> with mass, origin and inertia; only links fixed to a parent "
                "(tool frames) may omit it",
            )
        mass, _, inertia_com = com_inertia(inertials[i])
        check_rigid_body(mass, inertia_com, what=what, path=path, moving=True)
    inertials.setflags(write=False)
    return inertials
