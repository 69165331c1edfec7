"""The robot model every stage shares: joints, bodies with inertial parameters, drives, gravity.

Conventions
-----------
- Joints are ordered so that a joint's parent comes before it (`Joint.parent` is the
  index of the parent joint, -1 for the fixed base). Serial chains and trees are both
  supported.
- `Joint.origin` is the fixed homogeneous transform (4, 4) from the parent body's frame
  to the joint frame at q = 0. The joint then moves the child body about (revolute) or
  along (prismatic) `Joint.axis`, a unit vector in the joint frame. The child body's frame
  is the moved joint frame: this is exactly URDF's link frame, and frame i of the modified
  (Craig) DH convention.
- Each joint moves one body. Its 10 **standard inertial parameters** are expressed in that
  body frame, about the frame origin (not the center of mass), in this order::

      m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz

  with (mx, my, mz) = m·c and I = I_com + m (cᵀc·1 − c cᵀ) the inertia about the origin.
  Pinocchio orders its dynamic parameters as (m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz):
  Ixz and Iyy are swapped with respect to dynid.
- Each joint has a drive: rotor inertia reflected to the joint (`armature` = I_m·n_r², kg·m²),
  viscous friction F_v (N·m·s/rad), Coulomb friction F_c (N·m) and a constant offset F_o (N·m).
- Gravity is the acceleration vector of gravity in the base frame, e.g. (0, 0, -9.81).
- A *fixed frame* (`FixedFrame`) is a named frame rigidly attached to a body, or to the base:
  a URDF link reached through fixed joints only (tool0, flange, TCP and sensor frames). The
  loader merges such a link's inertial into its body, but keeps its name and pose in the body
  frame, so the Cartesian commands, the payload and the exports can name it.
- A closed chain whose loop-closure constraints are linear in the joint coordinates (the
  planar parallelogram arm, Siciliano et al. §7.3.3) is a spanning tree of its bodies plus a
  constant map θ = T q from the independent coordinates q to the tree's joint coordinates θ
  (`Closure`). Then `joints`, `drives` and the limits are those of q; `inertials` has one row
  per tree body. The constraint forces do no work on motions that respect θ = T q, so the
  model in q is the tree's projected by T (d'Alembert): B = Tᵀ B_θ T, c = Tᵀ c_θ, g = Tᵀ g_θ,
  Y = Tᵀ Y_θ; since T is constant, θ̈ = T q̈ with no velocity term.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np
from dynid.pipeline.common.values import ArrayValue

INERTIAL_NAMES: tuple[str, ...] = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
"""Names of the 10 standard parameters of one body, in dynid's order."""

DRIVE_NAMES: tuple[str, ...] = ("Ia", "Fv", "Fc", "Fo")
"""Names of the per-joint drive parameters: armature, viscous, Coulomb, offset."""


class JointKind(enum.Enum):
    """The kind of a moving joint (fixed joints are merged away by the loaders)."""

    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"


@dataclass(frozen=True)
class JointLimits:
    """Limits of one joint; `inf` where the robot file gives none.

    Units are rad (or m) for positions, rad/s, rad/s², and N·m (or N) for effort.
    """

    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    acceleration: float = np.inf
    effort: float = np.inf


@dataclass(frozen=True, eq=False)
class Joint(ArrayValue):
    """One moving joint. See the module docstring for frames."""

    name: str
    kind: JointKind
    parent: int
    origin: np.ndarray
    axis: np.ndarray
    limits: JointLimits = field(default_factory=JointLimits)
    continuous: bool = False
    child_link: str = ""


@dataclass(frozen=True)
class Drive:
    """Per-joint drive parameters (rotor inertia reflected to the joint and friction)."""

    armature: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    offset: float = 0.0

    def as_array(self) -> np.ndarray:
        """The drive parameters in `DRIVE_NAMES` order."""
        return np.array([self.armature, self.viscous, self.coulomb, self.offset], dtype=float)


def inertial_vector(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """The 10 standard parameters from mass, center of mass and inertia about the COM (same frame).

    Parameters
    ----------
    mass : float
    com : array-like, shape (3,)
        Center of mass in the body frame.
    inertia_com : array-like, shape (3, 3)
        Inertia tensor about the center of mass, axes parallel to the body frame.
    """
    c = np.asarray(com, dtype=float).reshape(3)
    i_com = np.asarray(inertia_com, dtype=float).reshape(3, 3)
    i_o = i_com + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array(
        [mass, *(mass * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]], dtype=float
    )


def inertia_matrix(pi: np.ndarray) -> np.ndarray:
    """The (3, 3) inertia tensor about the frame origin from a 10-vector."""
    _, _, _, _, xx, xy, xz, yy, yz, zz = np.asarray(pi, dtype=float)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def transform_inertial(pi: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Express a body's 10 standard parameters given in frame B in frame A.

    `transform` is the homogeneous (4, 4) pose of B in A (x_A = R x_B + p).
    """
    pi = np.asarray(pi, dtype=float)
    rot, p = transform[:3, :3], transform[:3, 3]
    m = pi[0]
    h_a_rel = rot @ pi[1:4]  # first moment about B's origin, in A's axes
    eye = np.eye(3)
    # Σ m r_A r_Aᵀ with r_A = R r_B + p, expanded term by term.
    i_a = (
        rot @ inertia_matrix(pi) @ rot.T
        + (2.0 * p @ h_a_rel) * eye
        - np.outer(p, h_a_rel)
        - np.outer(h_a_rel, p)
        + m * ((p @ p) * eye - np.outer(p, p))
    )
    h_a = h_a_rel + m * p
    return np.array([m, *h_a, i_a[0, 0], i_a[0, 1], i_a[0, 2], i_a[1, 1], i_a[1, 2], i_a[2, 2]])


@dataclass(frozen=True, eq=False)
class FixedFrame(ArrayValue):
    """A named frame rigidly attached to a body (see the module docstring).

    Attributes
    ----------
    name : str
        The frame's name (the URDF link's).
    body : int
        Index of the body it is attached to (a joint of the model, -1 for the fixed base).
    transform : ndarray, shape (4, 4)
        Its pose in that body's frame (x_body = R x_frame + p), at every q.
    """

    name: str
    body: int
    transform: np.ndarray


@dataclass(frozen=True, eq=False)
class Closure(ArrayValue):
    """A closed chain as a spanning tree of its bodies and a constant coordinate map θ = T q.

    Attributes
    ----------
    kind : str
        What the chain is (e.g. ``"parallelogram"``), for messages and reports.
    bodies : tuple of Joint, length b
        The tree: one joint per body in topological order (parents index this tuple).
    coupling : ndarray, shape (b, n)
        T, with the tree coordinates θ = T q of the n independent coordinates q.
    geometry : tuple of (str, float) pairs
        The lengths that define the chain (m), for reports (e.g. ``(("l1", 0.5), ...)``).
    """

    kind: str
    bodies: tuple[Joint, ...]
    coupling: np.ndarray
    geometry: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True, eq=False)
class RobotModel(ArrayValue):
    """An immutable robot: joints in topological order, one body and one drive per joint, gravity.

    Attributes
    ----------
    name : str
    joints : tuple of Joint, length n
    inertials : ndarray, shape (n, 10)
        Standard parameters of the body each joint moves (see module docstring).
    drives : tuple of Drive, length n
    gravity : ndarray, shape (3,)
    source : str
        The file the model was loaded from (for messages and model.json).
    closure : Closure or None
        For a closed chain: its spanning tree and θ = T q (then `inertials` has one row per
        tree body, see the module docstring); None for serial chains and trees.
    frames : tuple of FixedFrame
        The named fixed frames of the robot file (links merged into a body or into the base),
        in the file's order; empty for robot files that have none (DH tables).
    """

    name: str
    joints: tuple[Joint, ...]
    inertials: np.ndarray
    drives: tuple[Drive, ...]
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    source: str = ""
    closure: Closure | None = None
    frames: tuple[FixedFrame, ...] = ()

    @property
    def n_dof(self) -> int:
        """Number of moving joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in model order."""
        return tuple(j.name for j in self.joints)

    @property
    def body_names(self) -> tuple[str, ...]:
        """Name of each body's row in `inertials`: the joint moving it (its tree joint in a closed chain)."""
        if self.closure is None:
            return self.joint_names
        return tuple(b.name for b in self.closure.bodies)

    def tree(self) -> RobotModel:
        """The spanning tree of a closed chain as a RobotModel in θ (no drives: they act on q).

        For a model without closure, the model itself.
        """
        if self.closure is None:
            return self
        bodies = self.closure.bodies
        return RobotModel(
            name=self.name,
            joints=bodies,
            inertials=self.inertials,
            drives=tuple(Drive() for _ in bodies),
            gravity=self.gravity,
            source=self.source,
        )

    @property
    def parents(self) -> np.ndarray:
        """Parent joint index of each joint (-1 for the base)."""
        return np.array([j.parent for j in self.joints], dtype=int)

    def limit_array(self, attribute: str) -> np.ndarray:
        """One limit (`lower`, `upper`, `velocity`, `acceleration`, `effort`) for every joint, shape (n,)."""
        return np.array([getattr(j.limits, attribute) for j in self.joints], dtype=float)

    @property
    def revolute_mask(self) -> np.ndarray:
        """True for revolute joints, shape (n,)."""
        return np.array([j.kind is JointKind.REVOLUTE for j in self.joints])

    def drive_array(self) -> np.ndarray:
        """Drive parameters, shape (n, 4), columns in `DRIVE_NAMES` order."""
        return np.array([d.as_array() for d in self.drives]).reshape(self.n_dof, 4)

    def with_inertials(self, inertials: np.ndarray) -> RobotModel:
        """A copy with other standard parameters (shape (n, 10))."""
        arr = np.array(inertials, dtype=float).reshape(len(self.body_names), 10)
        arr.setflags(write=False)
        return replace(self, inertials=arr)

    def with_drives(self, drives: tuple[Drive, ...]) -> RobotModel:
        """A copy with other drive parameters."""
        return replace(self, drives=tuple(drives))
