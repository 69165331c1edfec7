"""URDF loader: agreement with Pinocchio, fixed-joint merging by hand, limits, and bad input."""

from __future__ import annotations

import tracemalloc
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.robot import JointKind, RobotModel
from dynid.pipeline.model.urdf import robot_from_urdf
from helpers.errors import assert_one_line_error
from helpers.kinematics import body_poses
from helpers.oracles import KUKA as KUKA_DIR
from helpers.oracles import SKIP_KUKA, require_kuka
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "sample_data" / "robots"
BAD = Path(__file__).resolve().parent / "data" / "robots"
KUKA = KUKA_DIR / "kuka_lwr4.urdf"

PIN_URDFS = [
    pytest.param(ROBOTS / "ur5.urdf", id="ur5"),
    pytest.param(ROBOTS / "panda.urdf", id="panda"),
    pytest.param(BAD / "fixed_tree.urdf", id="fixed_tree"),
    pytest.param(
        KUKA,
        id="kuka_lwr4",
        marks=pytest.mark.skipif(
            SKIP_KUKA, reason="DYNID_SKIP_KUKA=1: the real KUKA LWR4+ data are not used"
        ),
    ),
]

# Pinocchio's dynamic parameters are (m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz); dynid swaps Iyy and Ixz.
PIN_TO_DYNID = [0, 1, 2, 3, 4, 5, 7, 6, 8, 9]


def _pin_index(pmodel, name: str) -> int:
    return int(pmodel.getJointId(name))


def _pin_configuration(pin, pmodel, model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration vector for dynid's joint values (continuous joints are (cos, sin))."""
    qp = pin.neutral(pmodel)
    for name, qi in zip(model.joint_names, q, strict=True):
        joint = pmodel.joints[_pin_index(pmodel, name)]
        if joint.nq == 2:
            qp[joint.idx_q : joint.idx_q + 2] = [np.cos(qi), np.sin(qi)]
        else:
            qp[joint.idx_q] = qi
    return qp


@pytest.mark.parametrize("path", PIN_URDFS)
def test_inertials_placements_and_parents_match_pinocchio(pin, path: Path) -> None:
    model = robot_from_urdf(path)
    pmodel = pin.buildModelFromUrdf(str(path))
    assert sorted(model.joint_names) == sorted(pmodel.names[1:])
    for i, joint in enumerate(model.joints):
        k = _pin_index(pmodel, joint.name)
        expected = np.asarray(pmodel.inertias[k].toDynamicParameters())[PIN_TO_DYNID]
        np.testing.assert_allclose(model.inertials[i], expected, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            joint.origin, pmodel.jointPlacements[k].homogeneous, rtol=1e-12, atol=1e-14
        )
        parent = "universe" if joint.parent < 0 else model.joints[joint.parent].name
        assert pmodel.names[pmodel.parents[k]] == parent
        assert (
            pmodel.joints[k]
            .shortname()
            .startswith("JointModelP" if joint.kind is JointKind.PRISMATIC else "JointModelR")
        )
    np.testing.assert_allclose(model.inertials[:, 0].sum(), pin.computeTotalMass(pmodel), rtol=1e-12)


@pytest.mark.parametrize("path", PIN_URDFS)
def test_forward_kinematics_matches_pinocchio_at_random_states(pin, path: Path) -> None:
    model = robot_from_urdf(path)
    pmodel = pin.buildModelFromUrdf(str(path))
    pdata = pmodel.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, model.n_dof)
        pin.forwardKinematics(pmodel, pdata, _pin_configuration(pin, pmodel, model, q))
        for joint, pose in zip(model.joints, body_poses(model, q), strict=True):
            expected = pdata.oMi[_pin_index(pmodel, joint.name)].homogeneous
            np.testing.assert_allclose(pose, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("path", PIN_URDFS)
def test_limits_and_friction_match_pinocchio(pin, path: Path) -> None:
    model = robot_from_urdf(path)
    pmodel = pin.buildModelFromUrdf(str(path))
    for joint, drive in zip(model.joints, model.drives, strict=True):
        pj = pmodel.joints[_pin_index(pmodel, joint.name)]
        if pj.nq == 1:
            assert joint.limits.lower == pmodel.lowerPositionLimit[pj.idx_q]
            assert joint.limits.upper == pmodel.upperPositionLimit[pj.idx_q]
        else:
            assert joint.continuous
            assert (joint.limits.lower, joint.limits.upper) == (-np.inf, np.inf)
        assert joint.limits.velocity == pmodel.velocityLimit[pj.idx_v]
        assert joint.limits.effort == pmodel.effortLimit[pj.idx_v]
        assert drive.viscous == pmodel.damping[pj.idx_v]
        assert drive.coulomb == pmodel.friction[pj.idx_v]


def _xml_joints(path: Path) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}


@pytest.mark.parametrize(("name", "n_dof"), [("ur5.urdf", 6), ("panda.urdf", 7)])
def test_shipped_urdfs_have_their_arm_joints_and_acceleration_limits(name: str, n_dof: int) -> None:
    path = ROBOTS / name
    model = robot_from_urdf(path)
    assert model.n_dof == n_dof
    assert all(j.kind is JointKind.REVOLUTE for j in model.joints)
    xml = _xml_joints(path)
    for joint in model.joints:
        assert joint.limits.acceleration == float(xml[joint.name].find("limit").get("acceleration"))
    assert np.all(np.isfinite(model.limit_array("velocity")))
    assert np.all(np.isfinite(model.limit_array("acceleration")))
    np.testing.assert_array_equal(model.gravity, [0.0, 0.0, -9.81])
    assert model.source == str(path)


def test_panda_hand_is_merged_into_link7() -> None:
    model = robot_from_urdf(ROBOTS / "panda.urdf")
    root = ET.parse(ROBOTS / "panda.urdf").getroot()
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value")) for link in root.findall("link")
    }
    assert "panda_leftfinger" not in masses
    assert model.joints[-1].child_link == "panda_link7"
    assert model.inertials[-1, 0] == pytest.approx(masses["panda_link7"] + masses["panda_hand"], rel=1e-15)
    assert model.name == "panda"


def test_kuka_fixed_base_links_vanish_and_transmissions_give_armature() -> None:
    require_kuka()
    model = robot_from_urdf(KUKA)
    assert model.n_dof == 7
    assert model.name == "kuka-lwr"
    # box → (fixed, xyz -0.25 0 1) → lwr_base_link → (lwr_0_joint, xyz 0 0 0.11)
    np.testing.assert_allclose(model.joints[0].origin[:3, 3], [-0.25, 0.0, 1.11], rtol=0, atol=1e-15)
    root = ET.parse(KUKA).getroot()
    for trans in root.findall("transmission"):
        name = trans.find("joint").get("name")
        rotor = float(trans.find("actuator/rotor_inertia").text)
        ratio = float(trans.find("actuator/mechanicalReduction").text)
        i = model.joint_names.index(name)
        assert model.drives[i].armature == pytest.approx(rotor * ratio**2, rel=1e-15)


def _part(xyz, rpy, mass, ixx, ixy, ixz, iyy, iyz, izz, pose=None):
    """Mass, COM and inertia about the COM of one URDF <inertial>, in the frame `pose` is given in."""
    r_in = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF rpy: extrinsic x, y, z = Rz Ry Rx
    i_com = r_in @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ r_in.T
    pose = np.eye(4) if pose is None else pose
    rot, p = pose[:3, :3], pose[:3, 3]
    return mass, rot @ np.asarray(xyz, float) + p, rot @ i_com @ rot.T


def _pose(xyz, rpy):
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    t[:3, 3] = xyz
    return t


def test_fixed_chain_merge_equals_parallel_axis_theorem_by_hand() -> None:
    """link1 + bracket (fixed) + tool (no inertial) + payload (fixed to tool); numbers of fixed_tree.urdf."""
    model = robot_from_urdf(BAD / "fixed_tree.urdf")
    assert model.joint_names == ("j1", "j2", "j3", "j4")  # depth first, children in document order
    np.testing.assert_array_equal(model.parents, [-1, 0, 1, 0])
    bracket_pose = _pose([-0.1, 0.05, 0.25], [0.6, 0.1, -0.9])
    payload_pose = bracket_pose @ _pose([0, 0, 0.1], [0, 0, 0]) @ _pose([0.02, 0, 0.05], [0, 1.2, 0])
    parts = [
        _part([0.05, 0.01, 0.12], [0.3, -0.2, 0.7], 2.0, 0.03, 0.001, -0.002, 0.025, 0.0015, 0.012),
        _part(
            [0.01, -0.02, 0.03], [-0.5, 0.4, 1.1], 0.8, 0.004, 0.0002, 0, 0.005, -0.0001, 0.006, bracket_pose
        ),
        _part([0, 0, 0.02], [0, 0, 0], 0.4, 0.0005, 0, 0, 0.0005, 0, 0.0008, payload_pose),
    ]
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    # Inertia about the link1 origin: Σ I_com + m (|c|² 1 − c cᵀ) (parallel axis, term by term).
    inertia = sum(i + m * (c @ c * np.eye(3) - np.outer(c, c)) for m, c, i in parts)
    pi = model.inertials[0]
    assert pi[0] == pytest.approx(mass, rel=1e-15)
    np.testing.assert_allclose(pi[1:4] / pi[0], com, rtol=1e-13)
    got = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    np.testing.assert_allclose(got, inertia, rtol=1e-12, atol=1e-16)
    # j4 hangs off the fixed bracket: its origin is composed through f1.
    np.testing.assert_allclose(
        model.joints[3].origin, bracket_pose @ _pose([0.05, 0, 0.02], [0.2, 0, 0]), atol=1e-15
    )
    # The fixed mount merges base_link into the base: its 3 kg appear nowhere.
    assert model.inertials[:, 0].sum() == pytest.approx(2.0 + 0.8 + 0.4 + 1.2 + 0.5 + 0.6, rel=1e-15)
    np.testing.assert_allclose(
        model.joints[0].origin,
        _pose([0.1, -0.2, 0.3], [0, 0, 0.5]) @ _pose([0, 0, 0.2], [0.1, 0.2, -0.3]),
        atol=1e-15,
    )


def test_joint_kinds_axes_limits_and_drives_of_fixed_tree() -> None:
    model = robot_from_urdf(BAD / "fixed_tree.urdf")
    j1, j2, j3, j4 = model.joints
    assert (j1.kind, j2.kind, j3.kind, j4.kind) == (
        JointKind.REVOLUTE,
        JointKind.PRISMATIC,
        JointKind.REVOLUTE,
        JointKind.REVOLUTE,
    )
    np.testing.assert_allclose(j1.axis, [0, 0, 1])  # <axis xyz="0 0 2"> normalized
    np.testing.assert_allclose(j2.axis, [2**-0.5, 2**-0.5, 0], rtol=1e-15)
    assert j3.continuous
    assert not j1.continuous
    assert (j1.limits.lower, j1.limits.upper, j1.limits.velocity, j1.limits.effort) == (-2.5, 2.5, 2.0, 40.0)
    assert j1.limits.acceleration == 9.0
    assert j2.limits.acceleration == np.inf
    assert (j3.limits.lower, j3.limits.upper, j3.limits.velocity) == (-np.inf, np.inf, 3.0)
    assert (model.drives[0].viscous, model.drives[0].coulomb, model.drives[0].armature) == (0.4, 0.25, 0.0)
    assert (model.drives[1].viscous, model.drives[1].coulomb) == (0.0, 0.0)
    assert [j.child_link for j in model.joints] == ["link1", "link2", "link3", "link4"]
    assert model.name == "fixed_tree"


# --- bad input: one RobotFileError each, naming the file and the problem ---------------------------

BAD_URDFS = [
    ("malformed.urdf", "is not well-formed XML"),
    ("entity_bomb.urdf", "contains a DTD or entity declarations"),
    ("external_entity.urdf", "contains a DTD or entity declarations"),
    ("missing_inertial.urdf", "link 'link1' (moved by joint 'j1') has no <inertial>"),
    ("unknown_joint_type.urdf", "joint 'j1' has unknown type 'hinge'"),
    ("floating_joint.urdf", "joint 'j1' is floating; dynid supports fixed-base arms"),
    ("planar_joint.urdf", "joint 'j1' is planar; dynid supports fixed-base arms"),
    ("mimic_joint.urdf", "joint 'j2' is a mimic joint"),
    ("zero_mass.urdf", "link 'link1' (moved by joint 'j1') has zero mass"),
    ("negative_mass.urdf", "link 'link1' has negative mass -2 kg"),
    ("non_positive_inertia.urdf", "link 'link1' has an inertia that is not positive definite"),
    ("triangle_inertia.urdf", "link 'link1' has an inertia that violates the triangle inequality"),
    ("disconnected_link.urdf", "not connected into one tree: 2 links have no parent joint ('base', 'stray')"),
    ("cycle.urdf", "links 'link2', 'link3' are not reachable from the root link 'base'"),
    ("xacro_macro.urdf", "contains the xacro element <xacro:property>"),
]


@pytest.mark.parametrize(("name", "problem"), BAD_URDFS)
def test_bad_urdf_raises_one_clear_error(name: str, problem: str) -> None:
    assert_one_line_error(robot_from_urdf, BAD / name, problem, RobotFileError)


def test_entity_bomb_is_refused_before_expansion() -> None:
    tracemalloc.start()
    try:
        with pytest.raises(RobotFileError):
            robot_from_urdf(BAD / "entity_bomb.urdf")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # Expanded, &lol9; is 3·10⁹ bytes; refused at the DOCTYPE, parsing needs a few kB.
    assert peak < 2_000_000


def test_external_entity_content_never_reaches_the_message() -> None:
    with pytest.raises(RobotFileError) as info:
        robot_from_urdf(BAD / "external_entity.urdf")
    assert "root:" not in str(info.value)
    assert "Remove the <!DOCTYPE" in str(info.value)


def _write(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="t">\n{body}\n</robot>\n', encoding="utf-8")
    return path


LINK = (
    '<link name="{0}"><inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)


def _one_joint(inside: str = "", jtype: str = "revolute", child: str = "l1") -> str:
    """A base, link l1 and joint j (base → child) with `inside` in the joint element."""
    return (
        '<link name="base"/>' + LINK.format("l1") + f'<joint name="j" type="{jtype}"><parent link="base"/>'
        f'<child link="{child}"/>{inside}</joint>'
    )


TRANSMISSION = (
    '<transmission name="t"><joint name="{0}"/><actuator name="m">'
    "<mechanicalReduction>50</mechanicalReduction><rotor_inertia>{1}</rotor_inertia></actuator></transmission>"
)


@pytest.mark.parametrize(
    ("body", "problem"),
    [
        (_one_joint(child="nowhere"), "joint 'j' names an undefined child link 'nowhere'"),
        (_one_joint('<axis xyz="0 0 0"/>'), "joint 'j' has a zero <axis>"),
        (_one_joint('<axis xyz="0 1"/>'), "joint 'j' <axis xyz> needs 3 number(s), got '0 1'"),
        (_one_joint('<origin xyz="0 ${l} 0"/>'), "run xacro first"),
        (_one_joint('<origin rpy="0 nan 0"/>'), "joint 'j' <origin rpy> must be finite"),
        (_one_joint('<limit lower="1" upper="-1"/>'), "lower limit 1 above upper limit -1"),
        (_one_joint('<limit velocity="-1"/>'), "joint 'j' <limit velocity> is negative"),
        (_one_joint('<dynamics damping="-0.1"/>'), "negative <dynamics damping>"),
        (_one_joint(jtype="fixed"), "has no moving joints"),
        (_one_joint().replace('type="revolute"', ""), "joint 'j' has no type"),
        (_one_joint() + LINK.format("l1"), "link 'l1' is defined twice"),
        (
            _one_joint()
            + LINK.format("l2")
            + '<joint name="k" type="fixed"><parent link="l2"/><child link="l1"/>'
            "</joint>",
            "link 'l1' is the child of two joints, 'j' and 'k'",
        ),
        (
            '<link name="base"/><link name="l1"><inertial>'
            '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>',
            "link 'l1' <inertial> has no <mass>",
        ),
        (_one_joint() + TRANSMISSION.format("other", "1e-5"), "transmission 't' names 'other', which is not"),
        (_one_joint() + TRANSMISSION.format("j", "-1e-5"), "transmission 't' has negative <rotor_inertia>"),
    ],
)
def test_more_bad_urdfs(tmp_path: Path, body: str, problem: str) -> None:
    path = _write(tmp_path, body)
    with pytest.raises(RobotFileError) as info:
        robot_from_urdf(path)
    assert str(info.value).startswith(f"{path}: ")
    assert problem in str(info.value)


def test_zero_velocity_limit_reads_as_no_limit_with_a_warning(tmp_path: Path, caplog) -> None:
    model = robot_from_urdf(
        _write(tmp_path, _one_joint('<limit lower="-1" upper="1" velocity="0" effort="3"/>'))
    )
    assert model.joints[0].limits.velocity == np.inf
    assert model.joints[0].limits.effort == 3.0
    assert "velocity limit 0" in caplog.text


def test_transmission_rotor_inertia_becomes_armature_and_namespaces_are_ignored(tmp_path: Path) -> None:
    body = _one_joint() + TRANSMISSION.format("j", "2e-5")
    path = tmp_path / "ns.urdf"
    path.write_text(f'<robot xmlns="http://example.org/urdf" name="ns">{body}</robot>', encoding="utf-8")
    model = robot_from_urdf(path)
    assert model.drives[0].armature == pytest.approx(2e-5 * 50**2, rel=1e-15)
    assert model.name == "ns"


def test_coupled_transmission_is_ignored_with_a_warning(tmp_path: Path, caplog) -> None:
    coupled = TRANSMISSION.format("j", "1e-5").replace(
        '<joint name="j"/>', '<joint name="j"/><joint name="j"/>'
    )
    model = robot_from_urdf(_write(tmp_path, _one_joint() + coupled))
    assert model.drives[0].armature == 0.0
    assert "couples several joints" in caplog.text


def test_missing_file_and_non_robot_root(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="cannot be read"):
        robot_from_urdf(tmp_path / "absent.urdf")
    path = tmp_path / "other.urdf"
    path.write_text("<sdf version='1.6'/>", encoding="utf-8")
    with pytest.raises(RobotFileError, match=r"the root element is <sdf>, not <robot>"):
        robot_from_urdf(path)
