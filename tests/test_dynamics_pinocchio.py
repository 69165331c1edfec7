"""dynid's dynamics and regressor against Pinocchio, an independent rigid-body implementation.

Robots: the shipped UR5 and Panda URDFs; a URDF written here with prismatic joints (one aligned,
one on a skew axis whose body has an off-axis center of mass); a URDF equivalent to
``sample_data/robots/pr.toml`` written by hand from the TOML's modified-DH geometry (so the DH
loader is checked too); a two-branch tree URDF, loaded in depth-first order (the regressor's
contiguous-subtree fast path) and re-ordered breadth-first by hand (its ancestry-mask fallback).

Pinocchio numbers its joints in its own traversal order (it differs from dynid's on trees), so
joints are matched by name and every vector, matrix and regressor column is permuted accordingly.
Pinocchio orders a body's dynamic parameters (m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz); dynid's
order is (m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz): the column permutation swaps Iyy and Ixz.
Both express them about the joint (= URDF link) frame origin, in that frame.

Tolerance: 1e-9 relative, per sample, to the largest magnitude of the compared quantity at that
sample. Both libraries compute the same O(n) recursions in float64, so the
expected discrepancy is a few ulps times the operation count (≈1e-14 relative); 1e-9 leaves room
for forward dynamics, whose solve amplifies rounding by cond(B) (≤ 1e3 for the Panda at 1000
random states, so ~1e-13), while any modelling error (a wrong frame, sign or lever arm) shows up
at ≥ 1e-3.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import (
    coriolis_vector,
    forward_dynamics,
    forward_kinematics,
    gravity_vector,
    inverse_dynamics,
    mass_matrix,
)
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel
from helpers.engines import available_engines, use_engine
from helpers.oracles import require_pinocchio
from helpers.robots import pr_toml

pin = require_pinocchio()

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
RTOL = 1e-9
N_STATES = 1000
PIN_TO_DYNID = np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9])
"""dynid parameter k of a body is Pinocchio's parameter PIN_TO_DYNID[k] (Iyy and Ixz swapped)."""
INERTIAL_ONLY = RegressorOptions(friction=(), armature=False)

# Rail (aligned prismatic), tilted revolute, skew prismatic carrying a body whose COM is off the
# sliding axis (so sliding couples to rotation through m·c), then a wrist. Products of inertia and
# rotated inertial frames everywhere, so no term vanishes by symmetry.
PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="sliders">
  <link name="base"/>
  <joint name="rail" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 0.2 0.05" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.5" velocity="0.8" effort="300" acceleration="4"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0.02 -0.01 0.03" rpy="0.1 0.2 0.3"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0.002" ixz="-0.001" iyy="0.04" iyz="0.003" izz="0.03"/>
    </inertial>
  </link>
  <joint name="turn" type="revolute">
    <parent link="carriage"/><child link="arm"/>
    <origin xyz="0.05 -0.02 0.3" rpy="0.4 -0.3 0.2"/>
    <axis xyz="0 1 1"/>
    <limit lower="-2.0" upper="2.0" velocity="2.0" effort="80" acceleration="8"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0.15 0.02 -0.04" rpy="-0.2 0.5 0.1"/>
      <mass value="2.5"/>
      <inertia ixx="0.02" ixy="-0.001" ixz="0.002" iyy="0.03" iyz="0.001" izz="0.025"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="slider"/>
    <origin xyz="0.3 0.05 0.0" rpy="1.0 0.3 -0.2"/>
    <axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-0.2" upper="0.2" velocity="0.5" effort="150" acceleration="3"/>
  </joint>
  <link name="slider">
    <inertial>
      <origin xyz="0.12 -0.07 0.05" rpy="0.7 -0.4 0.9"/>
      <mass value="1.5"/>
      <inertia ixx="0.006" ixy="0.0004" ixz="-0.0003" iyy="0.008" iyz="0.0002" izz="0.007"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="slider"/><child link="hand"/>
    <origin xyz="0.0 0.1 0.08" rpy="0 -0.6 0.2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="20" acceleration="10"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0.03 0.04 0.06"/>
      <mass value="0.7"/>
      <inertia ixx="0.001" ixy="0" ixz="0.0001" iyy="0.0012" iyz="0" izz="0.0009"/>
    </inertial>
  </link>
</robot>
"""

# A trunk with two branches of depth 2 (one containing a prismatic joint, one hanging from a fixed
# bracket with its own mass). Depth-first numbering is (trunk, a1, a2, b1, b2); breadth-first
# (trunk, a1, b1, a2, b2) makes the bodies a1 carries non-contiguous.
TREE_URDF = """<?xml version="1.0"?>
<robot name="two_branches">
  <link name="base"/>
  <joint name="trunk" type="revolute">
    <parent link="base"/><child link="torso"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" velocity="2" effort="100" acceleration="6"/>
  </joint>
  <link name="torso">
    <inertial>
      <origin xyz="0.01 0.02 0.15" rpy="0.1 0 0.2"/><mass value="6.0"/>
      <inertia ixx="0.12" ixy="0.003" ixz="0.001" iyy="0.1" iyz="-0.002" izz="0.05"/>
    </inertial>
  </link>
  <joint name="a1" type="revolute">
    <parent link="torso"/><child link="left_upper"/>
    <origin xyz="0 0.2 0.3" rpy="-0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="2" effort="60" acceleration="8"/>
  </joint>
  <link name="left_upper">
    <inertial>
      <origin xyz="0.12 0.01 -0.02" rpy="0 0.3 0"/><mass value="2.0"/>
      <inertia ixx="0.004" ixy="0.0001" ixz="0.0002" iyy="0.02" iyz="0.0001" izz="0.019"/>
    </inertial>
  </link>
  <joint name="a2" type="prismatic">
    <parent link="left_upper"/><child link="left_lower"/>
    <origin xyz="0.25 0 0" rpy="0 0.2 0.1"/><axis xyz="1 0.2 0"/>
    <limit lower="-0.1" upper="0.15" velocity="0.4" effort="100" acceleration="2"/>
  </joint>
  <link name="left_lower">
    <inertial>
      <origin xyz="0.05 0.03 0.02"/><mass value="1.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0035"/>
    </inertial>
  </link>
  <joint name="bracket_mount" type="fixed">
    <parent link="torso"/><child link="bracket"/>
    <origin xyz="0 -0.2 0.3" rpy="0.5 0.1 -0.2"/>
  </joint>
  <link name="bracket">
    <inertial>
      <origin xyz="0.01 0 0.02"/><mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <joint name="b1" type="revolute">
    <parent link="bracket"/><child link="right_upper"/>
    <origin xyz="0 0 0.05" rpy="0 0 0.4"/><axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" velocity="2.5" effort="60" acceleration="8"/>
  </joint>
  <link name="right_upper">
    <inertial>
      <origin xyz="0.02 0.1 0.03" rpy="0.2 0.1 0"/><mass value="1.8"/>
      <inertia ixx="0.015" ixy="0.0002" ixz="0" iyy="0.003" iyz="0.0004" izz="0.014"/>
    </inertial>
  </link>
  <joint name="b2" type="revolute">
    <parent link="right_upper"/><child link="right_lower"/>
    <origin xyz="0 0.22 0" rpy="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="3" effort="30" acceleration="10"/>
  </joint>
  <link name="right_lower">
    <inertial>
      <origin xyz="0.01 0.08 0.0"/><mass value="0.9"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0029"/>
    </inertial>
  </link>
</robot>
"""


def _pr_equivalent_urdf() -> str:
    """A URDF of `pr.toml` written from its modified-DH geometry, independently of dynid's DH loader.

    Modified DH: T_{i-1,i} = Rx(α_{i-1}) Tx(a_{i-1}) Rz(θ_i) Tz(d_i), and DH frame i is the link
    frame. Joint 1 (prismatic, α = a = θ = d = 0) slides along the base z; joint 2 has α = −90°, so
    its URDF origin is rpy = (−π/2, 0, 0) and it turns about its own z. The COMs and the inertias
    (about the COM) are given in DH frame i = the URDF link frame, so they are copied as they are.
    """
    _, rail, arm = pr_toml()

    def inertial(link: dict) -> str:
        ixx, ixy, ixz, iyy, iyz, izz = link["inertia"]
        x, y, z = link["com"]
        return (
            f'<inertial><origin xyz="{x!r} {y!r} {z!r}"/><mass value="{link["mass"]!r}"/>'
            f'<inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/>'
            "</inertial>"
        )

    return f"""<?xml version="1.0"?>
<robot name="pr_equivalent">
  <link name="base"/>
  <joint name="rail" type="prismatic">
    <parent link="base"/><child link="carriage"/><axis xyz="0 0 1"/>
    <limit lower="{rail["lower"]!r}" upper="{rail["upper"]!r}" velocity="{rail["velocity"]!r}" effort="1"/>
  </joint>
  <link name="carriage">{inertial(rail)}</link>
  <joint name="arm" type="revolute">
    <parent link="carriage"/><child link="link2"/>
    <origin rpy="{-np.pi / 2!r} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{arm["lower"]!r}" upper="{arm["upper"]!r}" velocity="{arm["velocity"]!r}" effort="1"/>
  </joint>
  <link name="link2">{inertial(arm)}</link>
</robot>
"""


@dataclass(frozen=True)
class Pair:
    """A dynid model and the Pinocchio model of the same robot, with the joint correspondence.

    perm[i] is the Pinocchio velocity index of dynid joint i.
    """

    model: RobotModel
    pin_model: object
    perm: np.ndarray

    def to_pin(self, x: np.ndarray) -> np.ndarray:
        """A dynid-ordered (n,) vector in Pinocchio's order."""
        out = np.empty_like(x)
        out[self.perm] = x
        return out

    @property
    def columns(self) -> np.ndarray:
        """Pinocchio regressor column of each dynid inertial column."""
        return np.concatenate([10 * self.perm[i] + PIN_TO_DYNID for i in range(self.model.n_dof)])


def _pair(urdf: Path, model: RobotModel | None = None, gravity: list[float] | None = None) -> Pair:
    pmodel = pin.buildModelFromUrdf(str(urdf))
    if gravity is not None:  # URDF has no gravity: Pinocchio's default is (0, 0, -9.81) like dynid's
        pmodel.gravity = pin.Motion(np.array(gravity, dtype=float), np.zeros(3))
    model = load_robot(urdf) if model is None else model
    assert pmodel.nq == pmodel.nv == model.n_dof  # no continuous joints (their nq is 2)
    names = list(pmodel.names)[1:]
    assert sorted(names) == sorted(model.joint_names)
    perm = np.array([names.index(name) for name in model.joint_names])
    return Pair(model, pmodel, perm)


def _write(tmp_path_factory: pytest.TempPathFactory, name: str, text: str) -> Path:
    path = tmp_path_factory.mktemp("urdf") / f"{name}.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def _reorder(model: RobotModel, order: list[int]) -> RobotModel:
    """The same robot with its joints numbered in `order` (old indices; parents must come first)."""
    new_index = {old: new for new, old in enumerate(order)}
    joints = []
    for old in order:
        parent = model.joints[old].parent
        assert parent < 0 or new_index[parent] < new_index[old]
        joints.append(replace(model.joints[old], parent=-1 if parent < 0 else new_index[parent]))
    return replace(
        model,
        joints=tuple(joints),
        inertials=np.asarray(model.inertials)[order],
        drives=tuple(model.drives[old] for old in order),
    )


@pytest.fixture(scope="module")
def pairs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Pair]:
    out = {
        "ur5": _pair(ROBOTS / "ur5.urdf"),
        "panda": _pair(ROBOTS / "panda.urdf"),
        "prismatic": _pair(_write(tmp_path_factory, "sliders", PRISMATIC_URDF)),
        "pr_toml": _pair(
            _write(tmp_path_factory, "pr", _pr_equivalent_urdf()),
            load_robot(ROBOTS / "pr.toml"),
            gravity=tomllib.loads((ROBOTS / "pr.toml").read_text(encoding="utf-8"))["gravity"],
        ),
    }
    tree_path = _write(tmp_path_factory, "tree", TREE_URDF)
    depth_first = load_robot(tree_path)
    assert depth_first.joint_names == ("trunk", "a1", "a2", "b1", "b2")
    out["tree_depth_first"] = _pair(tree_path, depth_first)
    out["tree_breadth_first"] = _pair(tree_path, _reorder(depth_first, [0, 1, 3, 2, 4]))
    return out


ALL = ["ur5", "panda", "prismatic", "pr_toml", "tree_depth_first", "tree_breadth_first"]


def _finite_or(values: np.ndarray, default: float) -> np.ndarray:
    return np.where(np.isfinite(values), values, default)


def _states(model: RobotModel, n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform random states inside the position, velocity and acceleration limits."""
    rng = np.random.default_rng(seed)
    n = model.n_dof
    lower = _finite_or(model.limit_array("lower"), -np.pi)
    upper = _finite_or(model.limit_array("upper"), np.pi)
    vel = _finite_or(model.limit_array("velocity"), 2.0)
    acc = _finite_or(model.limit_array("acceleration"), 10.0)
    q = rng.uniform(lower, upper, (n_samples, n))
    qd = rng.uniform(-vel, vel, (n_samples, n))
    qdd = rng.uniform(-acc, acc, (n_samples, n))
    return q, qd, qdd


def _assert_rel(actual: np.ndarray, expected: np.ndarray, rtol: float = RTOL) -> None:
    """|actual − expected| ≤ rtol · (largest |expected| of the same sample), sample by sample."""
    assert actual.shape == expected.shape
    n_samples = actual.shape[0]
    err = np.abs(actual - expected).reshape(n_samples, -1).max(axis=1)
    scale = np.abs(expected).reshape(n_samples, -1).max(axis=1)
    worst = int(np.argmax(err / np.maximum(scale, np.finfo(float).tiny)))
    assert np.all(err <= rtol * scale), (
        f"sample {worst}: error {err[worst]:.3e} vs scale {scale[worst]:.3e} (rtol {rtol:g})"
    )


def _pin_loop(pair: Pair, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray) -> dict:
    """Pinocchio's quantities sample by sample, brought back to dynid's joint order."""
    pm = pair.pin_model
    data = pm.createData()
    p = pair.perm
    out = {k: [] for k in ("tau", "B", "g", "c", "qdd", "Y", "poses")}
    for k in range(q.shape[0]):
        qk, vk, ak, tk = (pair.to_pin(x[k]) for x in (q, qd, qdd, tau))
        out["tau"].append(pin.rnea(pm, data, qk, vk, ak)[p])
        upper = np.triu(pin.crba(pm, data, qk))
        out["B"].append((upper + np.triu(upper, 1).T)[np.ix_(p, p)])
        grav = pin.computeGeneralizedGravity(pm, data, qk).copy()
        out["g"].append(grav[p])
        out["c"].append((pin.nonLinearEffects(pm, data, qk, vk) - grav)[p])
        out["qdd"].append(pin.aba(pm, data, qk, vk, tk)[p])
        out["Y"].append(pin.computeJointTorqueRegressor(pm, data, qk, vk, ak)[p][:, pair.columns])
        pin.forwardKinematics(pm, data, qk)
        out["poses"].append([data.oMi[int(i) + 1].homogeneous for i in p])
    return {k: np.array(v) for k, v in out.items()}


def _without_drives(model: RobotModel) -> RobotModel:
    return model.with_drives(tuple(Drive() for _ in model.joints))


@pytest.mark.parametrize("name", ALL)
def test_dynamics_agree_with_pinocchio(
    pairs: dict[str, Pair], name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Poses, τ (RNEA), B, g, c, forward dynamics and the inertial regressor at random states.

    Pinocchio's rnea/aba know no friction, so drives are zeroed here; armature and friction are
    compared separately (`test_armature_and_friction_agree_with_pinocchio`).
    """
    pair = pairs[name]
    model = _without_drives(pair.model)
    n_samples = N_STATES if name in ("ur5", "panda") else 200
    q, qd, qdd = _states(model, n_samples, seed=len(name))
    effort = _finite_or(model.limit_array("effort"), 50.0)
    tau_in = np.random.default_rng(7).uniform(-effort, effort, q.shape)
    ref = _pin_loop(pair, q, qd, qdd, tau_in)

    _assert_rel(forward_kinematics(model, q), ref["poses"])
    _assert_rel(inverse_dynamics(model, q, qd, qdd), ref["tau"])
    _assert_rel(mass_matrix(model, q), ref["B"])
    _assert_rel(gravity_vector(model, q), ref["g"])
    _assert_rel(coriolis_vector(model, q, qd), ref["c"])
    _assert_rel(forward_dynamics(model, q, qd, tau_in), ref["qdd"])
    for engine in available_engines():  # the compiled kernel (with numba) and the numpy recursion
        use_engine(monkeypatch, engine)
        y = regressor(model, q, qd, qdd, INERTIAL_ONLY).reshape(n_samples, model.n_dof, -1)
        _assert_rel(y, ref["Y"])


@pytest.mark.parametrize("name", ["ur5", "panda", "prismatic", "tree_breadth_first"])
def test_armature_and_friction_agree_with_pinocchio(pairs: dict[str, Pair], name: str) -> None:
    """With rotor inertias set in both models: B + B_m, τ and forward dynamics.

    Pinocchio adds `model.armature` to crba's diagonal, to rnea's torque (armature·q̈) and to aba's
    inertia. dynid's friction F_v q̇ + F_c sgn(q̇) has no Pinocchio counterpart, so it is added to
    Pinocchio's torque by hand (and removed from the torque given to aba).
    """
    pair = pairs[name]
    n = pair.model.n_dof
    rng = np.random.default_rng(11)
    armature = rng.uniform(0.05, 0.5, n)
    viscous = rng.uniform(0.1, 2.0, n)
    coulomb = rng.uniform(0.1, 1.0, n)
    model = pair.model.with_drives(
        tuple(
            Drive(armature=a, viscous=v, coulomb=c)
            for a, v, c in zip(armature, viscous, coulomb, strict=True)
        )
    )
    pmodel = pin.Model(pair.pin_model)
    pmodel.armature = pair.to_pin(armature)
    pair = replace(pair, model=model, pin_model=pmodel)

    q, qd, qdd = _states(model, 200, seed=3)
    friction = viscous * qd + coulomb * np.sign(qd)
    tau_in = np.random.default_rng(5).uniform(-20.0, 20.0, q.shape)
    ref = _pin_loop(pair, q, qd, qdd, tau_in - friction)

    _assert_rel(mass_matrix(model, q, armature=True), ref["B"])
    _assert_rel(inverse_dynamics(model, q, qd, qdd), ref["tau"] + friction)
    _assert_rel(forward_dynamics(model, q, qd, tau_in), ref["qdd"])
    # The default is the matrix inverse_dynamics uses (B + B_m); without the rotor inertia, B is
    # the links' own inertia: it differs from Pinocchio's by exactly B_m.
    _assert_rel(mass_matrix(model, q), ref["B"])
    _assert_rel(mass_matrix(model, q, armature=False) + np.diag(armature), ref["B"])


@pytest.mark.parametrize("name", ["ur5", "panda", "prismatic", "pr_toml", "tree_depth_first"])
def test_body_parameters_match_pinocchio(pairs: dict[str, Pair], name: str) -> None:
    """Each body's 10 parameters (fixed links merged in: the Panda hand, the tree's bracket)."""
    pair = pairs[name]
    for i, joint in enumerate(pair.model.joints):
        expected = pair.pin_model.inertias[int(pair.perm[i]) + 1].toDynamicParameters()[PIN_TO_DYNID]
        np.testing.assert_allclose(
            pair.model.inertials[i], expected, rtol=1e-12, atol=1e-12 * expected[0], err_msg=joint.name
        )
