"""Write a robot's (identified) inertial and drive parameters into a copy of its URDF.

What changes in the copy
------------------------
- The ``<inertial>`` of the link each moving joint moves becomes the body's parameters:
  ``<origin xyz>`` = the center of mass, ``rpy`` = 0 (inertia axes parallel to the link frame),
  ``<mass>``, and ``<inertia>`` about the center of mass.
- Links fixed to a moving link (tool frames, flanges, covers) had their inertials merged into it
  by dynid's loader, so the body's parameters already contain them: their ``<inertial>`` is
  removed (and a comment says where it went), so no mass is counted twice.
- ``<dynamics damping friction>`` of each moving joint = viscous F_v (N·m·s/rad) and Coulomb F_c
  (N·m) friction.
- Rotor inertia reflected to the joint (the armature I_a = I_m·n_r², kg·m²) is written as the
  ``<rotor_inertia>`` of the joint's single-joint ``<transmission>`` actuator — the element
  dynid's URDF reader reads (with ``<mechanicalReduction>`` n_r: I_m = I_a / n_r²). An existing
  transmission is updated; otherwise one named ``<joint>_dynid_transmission`` with reduction 1
  is added. Beside it, the same actuator gets Drake's ``<drake:rotor_inertia value>`` (I_m) and
  ``<drake:gear_ratio value>`` (n_r), which Drake's parser reads and reflects as I_m·n_r²
  (``xmlns:drake="http://drake.mit.edu"`` is declared on ``<robot>``); dynid reads either back.
  Readers that ignore transmissions (Pinocchio, MuJoCo's URDF import) ignore both; give them I_a
  from params.yaml (Pinocchio: ``model.armature``) or export MJCF (`dynid.pipeline.model.mjcf_export`).
- The constant torque offset F_o has no URDF element: it is a comment in the joint.

Everything else (kinematics, limits, visuals, collisions, other elements) is kept as it was,
and so are the source's comments, inside ``<robot>`` and before it (a license header), in
their places. The input is parsed with defusedxml with DTDs forbidden, as by the reader.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np
from defusedxml.ElementTree import DefusedXMLParser
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.robot import RobotModel, inertia_matrix

_FIXED = "fixed"

DRAKE_NAMESPACE = "http://drake.mit.edu"
"""The XML namespace of Drake's URDF extensions (``drake:rotor_inertia``, ``drake:gear_ratio``)."""
ET.register_namespace("drake", DRAKE_NAMESPACE)


def _fmt(value: float) -> str:
    """Shortest repr that round-trips the float exactly."""
    return repr(float(value))


def body_com_inertia(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, COM (3,), inertia about the COM (3, 3)) of 10 standard parameters about the frame origin."""
    pi = np.asarray(pi, dtype=float)
    mass = float(pi[0])
    com = pi[1:4] / mass
    return mass, com, inertia_matrix(pi) - mass * (com @ com * np.eye(3) - np.outer(com, com))


class _CommentKeeper(ET.TreeBuilder):
    """A tree builder that keeps comments: those inside the root in the tree, those before it aside."""

    def __init__(self) -> None:
        super().__init__(insert_comments=True)
        self.prolog: list[str] = []
        self._started = False

    def start(self, tag: Any, attrs: dict[Any, Any], /) -> ET.Element:
        self._started = True
        return super().start(tag, attrs)

    def comment(self, text: str | None, /) -> ET.Element:
        if not self._started:
            self.prolog.append(text or "")
        return super().comment(text)


def _read(path: Path) -> tuple[ET.ElementTree, list[str]]:
    """The parsed URDF (comments kept) and the comments before its root element."""
    builder = _CommentKeeper()
    parser = DefusedXMLParser(target=builder, forbid_dtd=True)
    try:
        return SafeET.parse(path, parser=parser), builder.prolog
    except defusedxml.DefusedXmlException:
        raise RobotFileError("contains a DTD or entity declarations", path=path) from None
    except (ET.ParseError, OSError, UnicodeError, LookupError, ValueError) as exc:
        raise RobotFileError(f"cannot be read as XML ({exc})", path=path) from None


def _owners(root: ET.Element, moving: set[str]) -> dict[str, str]:
    """Link name → the moving joint whose body it belongs to (links fixed to the base are absent)."""
    parent_joint: dict[str, ET.Element] = {}
    for joint in root.findall("joint"):
        child = joint.find("child")
        if child is not None and child.get("link"):
            parent_joint[str(child.get("link"))] = joint
    owners: dict[str, str] = {}
    for link in root.findall("link"):
        name = str(link.get("name"))
        current = name
        for _ in range(len(parent_joint) + 1):
            holder = parent_joint.get(current)
            if holder is None:
                break
            if holder.get("name") in moving and holder.get("type") != _FIXED:
                owners[name] = str(holder.get("name"))
                break
            parent = holder.find("parent")
            current = str(parent.get("link")) if parent is not None else ""
    return owners


def _set_inertial(link: ET.Element, pi: np.ndarray) -> None:
    mass, com, inertia = body_com_inertia(pi)
    old = link.find("inertial")
    index = list(link).index(old) if old is not None else 0
    if old is not None:
        link.remove(old)
    inertial = ET.Element("inertial")
    ET.SubElement(inertial, "origin", {"xyz": " ".join(map(_fmt, com)), "rpy": "0 0 0"})
    ET.SubElement(inertial, "mass", {"value": _fmt(mass)})
    ET.SubElement(
        inertial,
        "inertia",
        {
            "ixx": _fmt(inertia[0, 0]),
            "ixy": _fmt(inertia[0, 1]),
            "ixz": _fmt(inertia[0, 2]),
            "iyy": _fmt(inertia[1, 1]),
            "iyz": _fmt(inertia[1, 2]),
            "izz": _fmt(inertia[2, 2]),
        },
    )
    link.insert(index, inertial)
    link.insert(index, ET.Comment(" dynid: identified, physically consistent inertial (COM frame) "))


def _set_transmission(root: ET.Element, joint: str, armature: float) -> None:
    for trans in root.findall("transmission"):
        joints = trans.findall("joint")
        actuators = trans.findall("actuator")
        if len(joints) == 1 and joints[0].get("name") == joint and len(actuators) == 1:
            actuator = actuators[0]
            reduction_el = actuator.find("mechanicalReduction")
            if reduction_el is None:
                reduction_el = trans.find("mechanicalReduction")
            reduction = float(reduction_el.text) if reduction_el is not None and reduction_el.text else 1.0
            rotor = actuator.find("rotor_inertia")
            if rotor is None:
                rotor = ET.SubElement(actuator, "rotor_inertia")
            rotor.text = _fmt(armature / reduction**2)
            _set_drake_tags(actuator, armature / reduction**2, reduction)
            return
    trans = ET.SubElement(root, "transmission", {"name": f"{joint}_dynid_transmission"})
    ET.SubElement(trans, "type").text = "transmission_interface/SimpleTransmission"
    jel = ET.SubElement(trans, "joint", {"name": joint})
    ET.SubElement(jel, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
    actuator = ET.SubElement(trans, "actuator", {"name": f"{joint}_motor"})
    ET.SubElement(actuator, "mechanicalReduction").text = "1"
    ET.SubElement(actuator, "rotor_inertia").text = _fmt(armature)
    _set_drake_tags(actuator, armature, 1.0)


def _set_drake_tags(actuator: ET.Element, rotor_inertia: float, gear_ratio: float) -> None:
    """Drake's ``drake:rotor_inertia`` / ``drake:gear_ratio`` (value attributes), beside dynid's tag."""
    for tag, value in (("rotor_inertia", rotor_inertia), ("gear_ratio", gear_ratio)):
        qualified = f"{{{DRAKE_NAMESPACE}}}{tag}"
        element = actuator.find(qualified)
        if element is None:
            element = ET.SubElement(actuator, qualified)
        element.attrib.clear()
        element.set("value", _fmt(value))


def export_urdf(source: str | Path, model: RobotModel, output: str | Path, *, header: str = "") -> None:
    """Write OUTPUT: the URDF `source` with `model`'s inertials and drives (see the module docstring).

    Raises
    ------
    RobotFileError
        `source` is not the URDF `model` was built from (a moving joint or its link is missing).
    """
    source = Path(source)
    tree, prolog = _read(source)
    root = tree.getroot()
    assert root is not None  # a parsed document has a root element
    joints = {str(j.get("name")): j for j in root.findall("joint")}
    links = {str(lk.get("name")): lk for lk in root.findall("link")}
    moving = set(model.joint_names)
    for joint in model.joints:
        element = joints.get(joint.name)
        if element is None or element.get("type") == _FIXED:
            raise RobotFileError(
                f"has no moving joint {joint.name!r}",
                path=source,
                hint="Export with the URDF the model was identified with",
            )
    owners = _owners(root, moving)
    drives = model.drive_array()
    for i, joint in enumerate(model.joints):
        element = joints[joint.name]
        child = element.find("child")
        link_name = str(child.get("link")) if child is not None else ""
        if link_name not in links:
            raise RobotFileError(f"joint {joint.name!r} has no child link", path=source)
        _set_inertial(links[link_name], np.asarray(model.inertials)[i])
        armature, viscous, coulomb, offset = (float(v) for v in drives[i])
        dynamics = element.find("dynamics")
        if dynamics is None:
            dynamics = ET.SubElement(element, "dynamics")
        dynamics.attrib.clear()
        dynamics.set("damping", _fmt(viscous))
        dynamics.set("friction", _fmt(coulomb))
        element.append(
            ET.Comment(
                f" dynid: rotor inertia (armature) {_fmt(armature)} kg·m² in the transmission; "
                f"torque offset Fo {_fmt(offset)} N·m (no URDF element) "
            )
        )
        if armature > 0 or any(
            (driven := t.find("joint")) is not None and driven.get("name") == joint.name
            for t in root.findall("transmission")
        ):
            _set_transmission(root, joint.name, armature)
    for name, owner in owners.items():
        link = links[name]
        own_link = joints[owner].find("child")
        if own_link is not None and own_link.get("link") == name:
            continue
        old = link.find("inertial")
        if old is not None:
            index = list(link).index(old)
            link.remove(old)
            link.insert(index, ET.Comment(f" dynid: inertial merged into the body of joint {owner} "))
    if header:
        # After the source's own leading comments (its license header stays first).
        leading = next((k for k, child in enumerate(root) if not _is_comment(child)), len(root))
        root.insert(leading, ET.Comment(f" {_comment_text(header)} "))
    ET.indent(tree, space="  ")
    text = ET.tostring(root, encoding="unicode", xml_declaration=False)
    before = "".join(f"<!--{comment}-->\n" for comment in prolog)
    write_text(output, '<?xml version="1.0" encoding="utf-8"?>\n' + before + text + "\n")


def _is_comment(element: ET.Element) -> bool:
    """A comment node of a tree built with comments kept (its tag is the `ET.Comment` factory)."""
    return element.tag is ET.Comment  # type: ignore[comparison-overlap]  # typeshed types .tag as str only


def _comment_text(text: str) -> str:
    """Text an XML comment can hold: no ``--`` (and no trailing ``-``)."""
    while "--" in text:
        text = text.replace("--", "- -")
    return text.rstrip("-")
