"""Regenerate ur5.urdf and panda.urdf from an installed example-robot-data (see README.md).

Run from the repository root with the dev environment (example-robot-data installed):

    .venv/bin/python sample_data/robots/regenerate_urdfs.py

The changes are only those listed in README.md: <visual>, <collision> and <gazebo> removed,
the Panda's two finger links and joints removed, an `acceleration` attribute added to each
moving joint's <limit>, and a provenance comment. Inertials, origins, axes and the other
limits are copied unchanged.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import defusedxml.ElementTree as SafeET

HERE = Path(__file__).resolve().parent
ERD_VERSION = "6.0.0"

# rad/s², a dynid choice for excitation trajectories (URDF has no acceleration limit); see README.md.
UR5_ACCELERATION = {
    "shoulder_pan_joint": 5.0,
    "shoulder_lift_joint": 5.0,
    "elbow_joint": 5.0,
    "wrist_1_joint": 5.0,
    "wrist_2_joint": 5.0,
    "wrist_3_joint": 5.0,
}
PANDA_ACCELERATION = {
    "panda_joint1": 3.75,
    "panda_joint2": 1.875,
    "panda_joint3": 2.5,
    "panda_joint4": 3.125,
    "panda_joint5": 3.75,
    "panda_joint6": 5.0,
    "panda_joint7": 5.0,
}
PANDA_REMOVED_LINKS = ("panda_leftfinger", "panda_rightfinger")
PANDA_REMOVED_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


def erd_robots_folder() -> Path:
    """The installed example-robot-data `robots/` folder."""
    prefix = Path(sys.prefix) / "lib"
    found = sorted(prefix.glob("python3*/site-packages/cmeel.prefix/share/example-robot-data/robots"))
    if not found:
        raise SystemExit("example-robot-data is not installed in this environment")
    return found[0]


def strip(
    source: Path,
    target: Path,
    *,
    acceleration: dict[str, float],
    drop_links: tuple[str, ...] = (),
    drop_joints: tuple[str, ...] = (),
    note: str,
) -> None:
    """Copy `source` to `target` with the README's modifications."""
    root = SafeET.parse(source, forbid_dtd=True).getroot()
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag in ("visual", "collision", "gazebo"):
                parent.remove(child)
    for child in list(root):
        if (child.tag == "link" and child.get("name") in drop_links) or (
            child.tag == "joint" and child.get("name") in drop_joints
        ):
            root.remove(child)
    seen = set()
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name in acceleration:
            joint.find("limit").set("acceleration", repr(acceleration[name]))
            seen.add(name)
    if seen != set(acceleration):
        raise SystemExit(f"{source}: joints {sorted(set(acceleration) - seen)} not found")
    root.insert(0, ET.Comment(note))
    ET.indent(root, space="  ")
    text = ET.tostring(root, encoding="unicode")
    target.write_text('<?xml version="1.0" encoding="utf-8"?>\n' + text + "\n", encoding="utf-8")


UR5_NOTE = f"""
    Copied from example-robot-data {ERD_VERSION} (https://github.com/gepetto/example-robot-data),
    robots/ur_description/urdf/ur5_robot.urdf (upstream: ros-industrial/universal_robot, ur_description).
    Modified for dynid by sample_data/robots/regenerate_urdfs.py: <visual>, <collision> and <gazebo>
    removed; <limit acceleration> added (a dynid extension, rad/s²).
    Inertials, origins, axes and the other limits are unchanged.
    License: BSD (ur_description); see README.md and LICENSE-example-robot-data in this folder.
  """

PANDA_NOTE = f"""
    Copied from example-robot-data {ERD_VERSION} (https://github.com/gepetto/example-robot-data),
    robots/panda_description/urdf/panda.urdf (upstream: frankaemika/franka_ros, franka_description).
    Modified for dynid by sample_data/robots/regenerate_urdfs.py: <visual>, <collision> and <gazebo>
    removed; the two finger links and joints removed (the hand stays, fixed to panda_link8);
    <limit acceleration> added (a dynid extension, rad/s²).
    Inertials, origins, axes and the other limits are unchanged.
    License: Apache-2.0; see README.md and LICENSE-panda-Apache-2.0 in this folder.
  """


def main() -> None:
    """Write both URDFs next to this script."""
    robots = erd_robots_folder()
    strip(
        robots / "ur_description/urdf/ur5_robot.urdf",
        HERE / "ur5.urdf",
        acceleration=UR5_ACCELERATION,
        note=UR5_NOTE,
    )
    strip(
        robots / "panda_description/urdf/panda.urdf",
        HERE / "panda.urdf",
        acceleration=PANDA_ACCELERATION,
        drop_links=PANDA_REMOVED_LINKS,
        drop_joints=PANDA_REMOVED_JOINTS,
        note=PANDA_NOTE,
    )


if __name__ == "__main__":
    main()
