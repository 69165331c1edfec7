"""DH/MDH TOML loader: both conventions against the DH formulas, the sample arms, and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.dh import robot_from_toml
from dynid.pipeline.model.robot import JointKind, RobotModel
from helpers.errors import assert_one_line_error
from helpers.kinematics import body_poses, rot, trans
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "sample_data" / "robots"
BAD = Path(__file__).resolve().parent / "data" / "robots"


# --- an independent kinematics oracle (helpers.kinematics, the DH formulas written out) ------------


def _standard_frames(rows: list[dict], q: np.ndarray) -> list[np.ndarray]:
    """Standard DH frames 1..n: ∏ Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i), the joint variable added to θ or d."""
    frames, t = [], np.eye(4)
    for row, qi in zip(rows, q, strict=True):
        theta = row["theta"] + (qi if row["type"] == "revolute" else 0.0)
        d = row["d"] + (qi if row["type"] == "prismatic" else 0.0)
        t = t @ rot("z", theta) @ trans(z=d) @ trans(x=row["a"]) @ rot("x", row["alpha"])
        frames.append(t)
    return frames


def _com_and_inertia_in_base(model: RobotModel, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, COM and locked inertia about the base origin, from the model's 10-vectors."""
    total_m, first, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
    for pi, pose in zip(model.inertials, body_poses(model, q), strict=True):
        m, h = pi[0], pi[1:4]
        c = h / m
        i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
        i_com = i_o - m * (c @ c * np.eye(3) - np.outer(c, c))
        rot, p = pose[:3, :3], pose[:3] @ np.append(c, 1.0)
        total_m += m
        first += m * p
        inertia += rot @ i_com @ rot.T + m * (p @ p * np.eye(3) - np.outer(p, p))
    return total_m, first / total_m, inertia


def _random_inertia(rng: np.random.Generator) -> np.ndarray:
    """A physical inertia about the COM: random principal axes, moments obeying the triangle inequality."""
    a, b = rng.uniform(0.01, 0.05, 2)
    moments = np.array([a, b, rng.uniform(abs(a - b) + 1e-3, a + b - 1e-3)])
    rot = Rotation.random(random_state=rng).as_matrix()
    return rot @ np.diag(moments) @ rot.T


STD_ROWS = [
    {"type": "revolute", "a": 0.10, "alpha": math.pi / 2, "d": 0.35, "theta": 0.2},
    {"type": "revolute", "a": 0.40, "alpha": 0.0, "d": 0.05, "theta": -0.3},
    {"type": "prismatic", "a": 0.05, "alpha": -math.pi / 2, "d": 0.10, "theta": 0.4},
    {"type": "revolute", "a": 0.00, "alpha": math.pi / 3, "d": 0.20, "theta": 0.1},
    {"type": "revolute", "a": 0.12, "alpha": -0.7, "d": -0.04, "theta": 0.0},
]


def _toml_joint(row: dict, mass: float, com: np.ndarray, inertia: np.ndarray, name: str) -> str:
    i = inertia
    values = [i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]]
    return (
        f'[[joint]]\nname = "{name}"\ntype = "{row["type"]}"\n'
        f"a = {row['a']!r}\nalpha = {row['alpha']!r}\nd = {row['d']!r}\ntheta = {row['theta']!r}\n"
        f"mass = {mass!r}\ncom = [{', '.join(repr(float(v)) for v in com)}]\n"
        f"inertia = [{', '.join(repr(float(v)) for v in values)}]\n\n"
    )


@pytest.fixture(scope="module")
def equivalent_arms(tmp_path_factory) -> tuple[RobotModel, RobotModel, list[dict]]:
    """The same 5-joint arm written in standard DH and, converted by hand, in modified DH."""
    rng = np.random.default_rng(2024)
    folder = tmp_path_factory.mktemp("dh")
    links = [
        (float(rng.uniform(0.5, 3.0)), rng.uniform(-0.1, 0.1, 3), _random_inertia(rng)) for _ in STD_ROWS
    ]
    std = 'name = "arm"\nconvention = "standard"\n\n'
    mdh = 'name = "arm"\nconvention = "modified"\n\n'
    for i, (row, (m, com, inertia)) in enumerate(zip(STD_ROWS, links, strict=True)):
        std += _toml_joint(row, m, com, inertia, f"j{i + 1}")
        # MDH joint i takes α, a of standard joint i-1; DH frame i (std) = MDH frame i · Tx(a_i) Rx(α_i).
        prev = STD_ROWS[i - 1] if i else {"a": 0.0, "alpha": 0.0}
        mrow = dict(row, a=prev["a"], alpha=prev["alpha"])
        offset = trans(x=row["a"]) @ rot("x", row["alpha"])
        com_m = (offset @ np.append(com, 1.0))[:3]
        inertia_m = offset[:3, :3] @ inertia @ offset[:3, :3].T
        mdh += _toml_joint(mrow, m, com_m, inertia_m, f"j{i + 1}")
    (folder / "std.toml").write_text(std, encoding="utf-8")
    (folder / "mdh.toml").write_text(mdh, encoding="utf-8")
    rows = [
        dict(row, mass=m, com=com, inertia=inertia)
        for row, (m, com, inertia) in zip(STD_ROWS, links, strict=True)
    ]
    return robot_from_toml(folder / "std.toml"), robot_from_toml(folder / "mdh.toml"), rows


def test_standard_and_modified_dh_give_the_same_end_effector_pose(equivalent_arms) -> None:
    std, mdh, rows = equivalent_arms
    last = rows[-1]
    # Flange: std DH frame n sits at Tz(d) Rz(θ) Tx(a) Rx(α) from dynid's last body frame (revolute joint),
    # and at Tx(a_n) Rx(α_n) from MDH frame n.
    std_flange = trans(z=last["d"]) @ rot("z", last["theta"]) @ trans(x=last["a"]) @ rot("x", last["alpha"])
    mdh_flange = trans(x=last["a"]) @ rot("x", last["alpha"])
    rng = np.random.default_rng(11)
    for _ in range(25):
        q = rng.uniform(-2.0, 2.0, len(rows))
        oracle = _standard_frames(rows, q)[-1]
        np.testing.assert_allclose(body_poses(std, q)[-1] @ std_flange, oracle, atol=1e-12)
        np.testing.assert_allclose(body_poses(mdh, q)[-1] @ mdh_flange, oracle, atol=1e-12)


def test_standard_and_modified_dh_give_the_same_mass_distribution(equivalent_arms) -> None:
    std, mdh, rows = equivalent_arms
    total = sum(r["mass"] for r in rows)
    rng = np.random.default_rng(12)
    for _ in range(25):
        q = rng.uniform(-2.0, 2.0, len(rows))
        frames = _standard_frames(rows, q)
        # Oracle straight from the DH-frame data: COM and locked inertia about the base origin.
        points = [(f @ np.append(r["com"], 1.0))[:3] for f, r in zip(frames, rows, strict=True)]
        com = sum(r["mass"] * p for r, p in zip(rows, points, strict=True)) / total
        inertia = sum(
            f[:3, :3] @ r["inertia"] @ f[:3, :3].T + r["mass"] * (p @ p * np.eye(3) - np.outer(p, p))
            for f, r, p in zip(frames, rows, points, strict=True)
        )
        for model in (std, mdh):
            m, c, i = _com_and_inertia_in_base(model, q)
            assert m == pytest.approx(total, rel=1e-14)
            np.testing.assert_allclose(c, com, atol=1e-12)
            np.testing.assert_allclose(i, inertia, atol=1e-12)


def test_modified_dh_origins_are_craig_transforms(equivalent_arms) -> None:
    _, mdh, _ = equivalent_arms
    for i, joint in enumerate(mdh.joints):
        prev = STD_ROWS[i - 1] if i else {"a": 0.0, "alpha": 0.0}
        row = STD_ROWS[i]
        craig = rot("x", prev["alpha"]) @ trans(x=prev["a"]) @ rot("z", row["theta"]) @ trans(z=row["d"])
        np.testing.assert_allclose(joint.origin, craig, atol=1e-15)
        np.testing.assert_array_equal(joint.axis, [0.0, 0.0, 1.0])
        assert joint.parent == i - 1
    assert [j.kind for j in mdh.joints][2] is JointKind.PRISMATIC
    assert mdh.joint_names == ("j1", "j2", "j3", "j4", "j5")


# --- the shipped sample arms encode their textbook geometry --------------------------------------


def _com_positions(model: RobotModel, q: np.ndarray) -> list[np.ndarray]:
    return [
        (pose @ np.append(pi[1:4] / pi[0], 1.0))[:3]
        for pi, pose in zip(model.inertials, body_poses(model, q), strict=True)
    ]


def test_planar_2r_matches_the_textbook_geometry() -> None:
    model = robot_from_toml(ROBOTS / "planar_2r.toml")
    l1, d1, d2 = 0.5, 0.22, 0.18  # from the file's header (link length ℓ1, COM distances d1, d2)
    np.testing.assert_array_equal(model.gravity, [0.0, -9.81, 0.0])
    rng = np.random.default_rng(3)
    for q1, q2 in rng.uniform(-3, 3, (10, 2)):
        c1, s1, c12, s12 = np.cos(q1), np.sin(q1), np.cos(q1 + q2), np.sin(q1 + q2)
        p1, p2 = _com_positions(model, np.array([q1, q2]))
        np.testing.assert_allclose(p1, [d1 * c1, d1 * s1, 0.0], atol=1e-15)
        np.testing.assert_allclose(p2, [l1 * c1 + d2 * c12, l1 * s1 + d2 * s12, 0.0], atol=1e-15)
    np.testing.assert_allclose(model.drive_array()[:, 0], [1.2e-5 * 100.0**2, 6.0e-6 * 100.0**2], rtol=1e-15)
    assert np.all(model.drive_array()[:, 1:3] > 0)


def test_articulated_3r_matches_the_anthropomorphic_geometry() -> None:
    model = robot_from_toml(ROBOTS / "articulated_3r.toml")
    d1, a2, lc2, lc3 = 0.4, 0.45, 0.20, 0.18  # from the file's header
    rng = np.random.default_rng(4)
    for q1, q2, q3 in rng.uniform(-2, 2, (10, 3)):
        radial = np.array([np.cos(q1), np.sin(q1), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        p1, p2, p3 = _com_positions(model, np.array([q1, q2, q3]))
        np.testing.assert_allclose(p1, 0.2 * up, atol=1e-15)
        np.testing.assert_allclose(p2, d1 * up + lc2 * (np.cos(q2) * radial + np.sin(q2) * up), atol=1e-15)
        elbow = d1 * up + a2 * (np.cos(q2) * radial + np.sin(q2) * up)
        np.testing.assert_allclose(
            p3, elbow + lc3 * (np.cos(q2 + q3) * radial + np.sin(q2 + q3) * up), atol=1e-15
        )


def test_pr_matches_the_rail_and_arm_geometry() -> None:
    model = robot_from_toml(ROBOTS / "pr.toml")
    assert [j.kind for j in model.joints] == [JointKind.PRISMATIC, JointKind.REVOLUTE]
    np.testing.assert_array_equal(model.gravity, [-9.81, 0.0, 0.0])
    rng = np.random.default_rng(5)
    for q1, q2 in rng.uniform(-0.4, 0.4, (10, 2)) * [1.0, 7.0]:
        p1, p2 = _com_positions(model, np.array([q1, q2]))
        np.testing.assert_allclose(p1, [0.0, 0.0, q1], atol=1e-15)
        np.testing.assert_allclose(p2, [0.25 * np.cos(q2), 0.0, q1 - 0.25 * np.sin(q2)], atol=1e-15)
    assert model.drives[0].armature == 0.8
    assert model.drives[1].armature == pytest.approx(8.0e-6 * 80.0**2, rel=1e-15)


@pytest.mark.parametrize("name", ["planar_2r.toml", "pr.toml", "articulated_3r.toml"])
def test_sample_arms_have_finite_positive_limits(name: str) -> None:
    model = robot_from_toml(ROBOTS / name)
    for attribute in ("velocity", "acceleration", "effort"):
        values = model.limit_array(attribute)
        assert np.all(np.isfinite(values))
        assert np.all(values > 0)
    assert np.all(model.limit_array("lower") < model.limit_array("upper"))
    assert model.name == Path(name).stem


# --- small files written per test --------------------------------------------------------------------

_BASE_JOINT = {
    "type": '"revolute"',
    "a": "0.0",
    "alpha": "0.0",
    "d": "0.0",
    "theta": "0.0",
    "mass": "1.0",
    "com": "[0.1, 0.0, 0.0]",
    "inertia": "[0.001, 0.0, 0.0, 0.01, 0.0, 0.01]",
}


def _joint(**fields: str | None) -> str:
    """One [[joint]] table: a valid revolute link, with fields replaced (None removes a field)."""
    table = {**_BASE_JOINT, **fields}
    return "[[joint]]\n" + "".join(f"{k} = {v}\n" for k, v in table.items() if v is not None)


JOINT = _joint()


def _toml(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_names_gravity_and_degrees(tmp_path: Path) -> None:
    path = _toml(tmp_path, 'convention = "modified"\n' + JOINT + _joint(alpha=None, alpha_deg="90.0"))
    model = robot_from_toml(path)
    assert model.name == "robot"
    assert model.joint_names == ("joint1", "joint2")
    np.testing.assert_array_equal(model.gravity, [0.0, 0.0, -9.81])
    np.testing.assert_allclose(model.joints[1].origin, rot("x", math.pi / 2), atol=1e-15)
    assert model.joints[0].limits.velocity == np.inf
    assert model.drives[0].armature == 0.0
    assert model.source == str(path)


def test_standard_dh_first_origin_is_identity_and_inertials_move_to_the_body_frame(tmp_path: Path) -> None:
    text = 'convention = "standard"\n' + _joint(a="0.3", d="0.2") + JOINT
    model = robot_from_toml(_toml(tmp_path, text))
    np.testing.assert_array_equal(model.joints[0].origin, np.eye(4))
    np.testing.assert_allclose(model.joints[1].origin, trans(z=0.2) @ trans(x=0.3), atol=1e-15)
    # COM [0.1, 0, 0] in DH frame 1 is [0.4, 0, 0.2] in the body frame (DH frame 0 turned by q1).
    np.testing.assert_allclose(model.inertials[0, 1:4], [0.4, 0.0, 0.2], atol=1e-15)
    np.testing.assert_allclose(model.inertials[1, 1:4], [0.1, 0.0, 0.0], atol=1e-15)


BAD_TOML = [
    ("missing_field.toml", "[[joint]] 2 ('elbow'): missing required field(s) 'mass'"),
    ("syntax_error.toml", "is not valid TOML"),
    ("unknown_field.toml", "[[joint]] 1: unknown field(s) 'viscos'"),
]


@pytest.mark.parametrize(("name", "problem"), BAD_TOML)
def test_bad_toml_files_raise_one_clear_error(name: str, problem: str) -> None:
    assert_one_line_error(robot_from_toml, BAD / name, problem, RobotFileError)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (JOINT, "'convention' is missing"),
        ('convention = "craig"\n' + JOINT, "'convention' is 'craig'"),
        ('convention = "modified"\n', "has no [[joint]] tables"),
        ('convention = "modified"\nlinks = 3\n' + JOINT, "unknown top-level key(s) 'links'"),
        ('convention = "modified"\ngravity = [0, -9.81]\n' + JOINT, "'gravity' must be a list of 3 numbers"),
        ('convention = "modified"\n' + _joint(type='"spherical"'), "'type' is 'spherical'"),
        ('convention = "modified"\n' + _joint(mass="-1.0"), "negative mass -1 kg"),
        ('convention = "modified"\n' + _joint(mass='"1"'), "'mass' must be a number"),
        ('convention = "modified"\n' + _joint(mass="true"), "'mass' must be a number"),
        ('convention = "modified"\n' + _joint(mass="nan"), "'mass' must be finite"),
        (
            'convention = "modified"\n' + _joint(com="[0.1, 0.0]"),
            "'com' must be a list of 3 numbers",
        ),
        (
            'convention = "modified"\n' + _joint(inertia="[0.03, 0.0, 0.0, 0.01, 0.0, 0.01]"),
            "violates the triangle inequality",
        ),
        (
            'convention = "modified"\n' + _joint(inertia="[0.0, 0.0, 0.0, 0.01, 0.0, 0.01]"),
            "not positive definite",
        ),
        ('convention = "modified"\n' + JOINT + "alpha_deg = 3.0\n", "give 'alpha' or 'alpha_deg', not both"),
        (
            'convention = "modified"\n' + JOINT + "lower = 1.0\nupper = -1.0\n",
            "'lower' 1 is above 'upper' -1",
        ),
        ('convention = "modified"\n' + JOINT + "velocity = 0.0\n", "'velocity' must be positive"),
        ('convention = "modified"\n' + JOINT + "viscous = -0.1\n", "'viscous' must be ≥ 0"),
        (
            'convention = "modified"\n' + JOINT + "rotor_inertia = 1e-5\n",
            "'rotor_inertia' and 'gear_ratio' go together",
        ),
        (
            'convention = "modified"\n' + JOINT + "armature = 0.1\nrotor_inertia = 1e-5\ngear_ratio = 10.0\n",
            "give 'armature' or 'rotor_inertia' with 'gear_ratio', not both",
        ),
        (
            'convention = "modified"\n' + JOINT + 'name = "a"\n' + JOINT + 'name = "a"\n',
            "joint name(s) 'a' used twice",
        ),
    ],
)
def test_more_bad_toml(tmp_path: Path, text: str, problem: str) -> None:
    path = _toml(tmp_path, text)
    with pytest.raises(RobotFileError) as info:
        robot_from_toml(path)
    assert str(info.value).startswith(f"{path}: ")
    assert problem in str(info.value)


def test_armature_from_rotor_inertia_and_gear_ratio(tmp_path: Path) -> None:
    text = 'convention = "modified"\n' + JOINT + "rotor_inertia = 2e-5\ngear_ratio = 50.0\nviscous = 0.3\n"
    text += JOINT + "armature = 0.07\ncoulomb = 0.2\noffset = -0.1\n"
    model = robot_from_toml(_toml(tmp_path, text))
    np.testing.assert_allclose(model.drive_array(), [[2e-5 * 50.0**2, 0.3, 0.0, 0.0], [0.07, 0.0, 0.2, -0.1]])


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="cannot be read"):
        robot_from_toml(tmp_path / "absent.toml")
