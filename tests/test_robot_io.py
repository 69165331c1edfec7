"""load_robot dispatch, describe(), the shared rigid-body check, and every shipped robot."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.geometry import check_rigid_body
from dynid.pipeline.model.load import describe, load_robot
from dynid.pipeline.model.robot import JointKind

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "sample_data" / "robots"

SHIPPED = [
    ("planar_2r.toml", 2, 0),
    ("pr.toml", 2, 1),
    ("articulated_3r.toml", 3, 0),
    ("ur5.urdf", 6, 0),
    ("panda.urdf", 7, 0),
]


@pytest.mark.parametrize(("name", "n_dof", "n_prismatic"), SHIPPED)
def test_every_shipped_robot_loads_with_sensible_limits(name: str, n_dof: int, n_prismatic: int) -> None:
    model = load_robot(ROBOTS / name)
    assert model.n_dof == n_dof
    assert sum(j.kind is JointKind.PRISMATIC for j in model.joints) == n_prismatic
    for attribute in ("velocity", "acceleration", "effort"):
        values = model.limit_array(attribute)
        assert np.all(np.isfinite(values)), attribute
        assert np.all(values > 0), attribute
    assert np.all(model.limit_array("lower") < model.limit_array("upper"))
    assert np.all(model.inertials[:, 0] > 0)
    assert not model.inertials.flags.writeable
    assert model.source == str(ROBOTS / name)


def test_dispatch_reads_xml_suffix_as_urdf_and_is_case_insensitive(tmp_path: Path) -> None:
    xml = tmp_path / "ur5.XML"
    shutil.copy(ROBOTS / "ur5.urdf", xml)
    assert load_robot(xml).n_dof == 6
    toml = tmp_path / "arm.TOML"
    shutil.copy(ROBOTS / "pr.toml", toml)
    assert load_robot(str(toml)).n_dof == 2


@pytest.mark.parametrize(
    ("name", "problem", "hint"),
    [
        ("absent.urdf", "no such robot file", "Check the path"),
        (
            "robot.sdf",
            "unknown robot file type '.sdf'",
            "Use a URDF (.urdf or .xml) or a DH/MDH TOML file (.toml)",
        ),
        ("robot", "unknown robot file type '(no extension)'", "Use a URDF"),
        ("arm.urdf.xacro", "is a xacro macro file, not a URDF", "xacro robot.urdf.xacro > robot.urdf"),
    ],
)
def test_dispatch_errors_name_the_file_and_a_fix(tmp_path: Path, name: str, problem: str, hint: str) -> None:
    path = tmp_path / name
    if name != "absent.urdf":
        path.write_text("<robot/>", encoding="utf-8")
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {problem}")
    assert hint in message


def test_a_folder_is_not_a_robot_file(tmp_path: Path) -> None:
    folder = tmp_path / "robot.urdf"
    folder.mkdir()
    with pytest.raises(RobotFileError, match="not a file"):
        load_robot(folder)


def test_describe_is_json_ready_and_reports_the_file_values() -> None:
    model = load_robot(ROBOTS / "pr.toml")
    summary = describe(model)
    assert json.loads(json.dumps(summary)) == summary  # plain data only (no numpy, no inf)
    assert summary["name"] == "pr"
    assert summary["n_dof"] == 2
    assert summary["n_revolute"] == 1
    assert summary["total_mass"] == pytest.approx(5.0 + 2.0)  # carriage + arm, from pr.toml
    rail, arm = summary["joints"]
    assert (rail["name"], rail["kind"], rail["parent"]) == ("rail", "prismatic", None)
    assert (arm["name"], arm["kind"], arm["parent"]) == ("arm", "revolute", "rail")
    assert (rail["lower"], rail["upper"], rail["velocity"], rail["acceleration"]) == (-0.4, 0.4, 0.5, 3.0)


def test_describe_writes_none_for_absent_limits() -> None:
    summary = describe(load_robot(ROBOTS / "ur5.urdf"))
    assert all(j["acceleration"] == 5.0 for j in summary["joints"])
    model = load_robot(ROOT / "tests" / "data" / "robots" / "fixed_tree.urdf")
    joints = describe(model)["joints"]
    assert joints[2]["continuous"] is True
    assert joints[2]["lower"] is None
    assert joints[2]["upper"] is None
    assert joints[1]["acceleration"] is None


@pytest.mark.parametrize(
    ("mass", "moments", "moving", "problem"),
    [
        (1.0, (0.1, 0.2, 0.25), True, None),
        (1.0, (0.1, 0.1, 0.2), True, None),  # a thin disk: on the triangle-inequality boundary
        (1.0, (0.1, 0.1, 0.2 * (1 + 1e-9)), True, None),  # printed with rounding: within the slack
        (1.0, (0.1, 0.1, 0.2 * (1 + 1e-4)), True, "triangle inequality"),
        (0.0, (0.0, 0.0, 0.0), False, None),  # a massless tool frame fixed to a link
        (0.0, (0.0, 0.0, 0.0), True, "zero mass"),
        (2.0, (0.0, 0.0, 0.0), False, None),  # a point mass fixed to a link
        (2.0, (0.0, 0.0, 0.0), True, "not positive definite"),
        (-1.0, (0.1, 0.1, 0.1), False, "negative mass"),
        (1.0, (-0.1, 0.1, 0.1), False, "not positive definite"),
        (np.inf, (0.1, 0.1, 0.1), False, "non-finite"),
    ],
)
def test_rigid_body_check(
    mass: float, moments: tuple[float, float, float], moving: bool, problem: str | None
) -> None:
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    inertia = q @ np.diag(moments) @ q.T  # principal axes need not be the frame's
    if problem is None:
        check_rigid_body(mass, inertia, what="link 'x'", path="r.urdf", moving=moving)
    else:
        with pytest.raises(RobotFileError, match=problem):
            check_rigid_body(mass, inertia, what="link 'x'", path="r.urdf", moving=moving)
