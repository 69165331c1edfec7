"""Forward kinematics written out with scipy's rotations: an oracle that shares no code with dynid.

A body's pose is its parent's pose, then the joint's fixed origin, then the joint's motion (a
rotation about, or a translation along, the joint axis): the composition of homogeneous
transforms of Siciliano et al., "Robotics: Modelling, Planning and Control" (2009), Sec. 2.7-2.8.
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.model.robot import JointKind, RobotModel
from scipy.spatial.transform import Rotation


def rot(axis: str, angle: float) -> np.ndarray:
    """(4, 4) rotation about the named frame axis ("x", "y" or "z") by `angle` rad."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler(axis, angle).as_matrix()
    return t


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """(4, 4) translation by (x, y, z) m."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def joint_motion(kind: JointKind, axis: np.ndarray, q: float) -> np.ndarray:
    """(4, 4) motion of one joint at value q: about the unit `axis` (rad) or along it (m)."""
    t = np.eye(4)
    if kind is JointKind.REVOLUTE:
        t[:3, :3] = Rotation.from_rotvec(q * np.asarray(axis)).as_matrix()
    else:
        t[:3, 3] = q * np.asarray(axis)
    return t


def body_poses(model: RobotModel, q: np.ndarray) -> list[np.ndarray]:
    """Pose (4, 4) of every body frame in the base frame at joint values q (n,): parent · origin · motion."""
    poses: list[np.ndarray] = []
    for joint, qi in zip(model.joints, q, strict=True):
        parent = np.eye(4) if joint.parent < 0 else poses[joint.parent]
        poses.append(parent @ joint.origin @ joint_motion(joint.kind, joint.axis, qi))
    return poses
