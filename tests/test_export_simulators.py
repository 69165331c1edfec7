"""The identified model where users simulate and control: MJCF for MuJoCo, URDF for Drake, ROS 2 parameters.

Oracles, each independent of dynid's dynamics: MuJoCo's own inverse dynamics (`mj_inverse`) and
site placements on the exported MJCF; Drake's `MultibodyPlant.CalcInverseDynamics` on the exported
URDF (reflected rotor inertia from Drake's own tags, joint damping and gravity as force elements);
the ROS 2 parameter-file rule (bool, int, float, string, homogeneous non-empty arrays of them,
nested maps as dotted names) checked on what ruamel.yaml reads back.

The model is a known-truth rehearsal: noise-free states of a perturbed UR5 → regressor → solve →
physical, so MODEL.json holds physically consistent parameters (as in tests/test_physical.py).
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.stages.physical import identified_robot
from helpers.physical import com_parameters, exact_states, perturbed_truth

OPTIONS = RegressorOptions(friction=("viscous", "coulomb"), armature=True)
FRICTION = ("--friction", "viscous", "--friction", "coulomb")
SMOOTH_RTOL = 1e-6
"""The issue's bound on MuJoCo's and Drake's torques against dynid's consistent-model torques."""


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory, robots_dir):
    folder = tmp_path_factory.mktemp("export_simulators")
    robot = robots_dir / "ur5.urdf"
    truth = perturbed_truth(load_robot(robot), 10.0, seed=2)
    write_log_csv(folder / "states.csv", exact_states(truth, 12.0, 100.0, seed=0))
    assert (
        _run("regressor", robot, folder / "states.csv", "-o", folder / "stack.npz", *FRICTION).exit_code == 0
    )
    assert _run("solve", folder / "stack.npz", "-o", folder / "model.json").exit_code == 0
    assert _run("physical", robot, folder / "model.json", "-o", folder / "phys.json").exit_code == 0
    identified = identified_robot(folder / "phys.json", robot)
    return {"folder": folder, "robot": robot, "phys": folder / "phys.json", "identified": identified}


def _smooth(robot: RobotModel) -> RobotModel:
    """The model without its non-smooth drive terms (Coulomb friction, the constant offset)."""
    return robot.with_drives(tuple(replace(d, coulomb=0.0, offset=0.0) for d in robot.drives))


def _states(robot: RobotModel, count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random states inside the position limits (no limit constraint is active in MuJoCo)."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.limit_array("lower"), robot.limit_array("upper")
    q = rng.uniform(np.maximum(lower, -3.0) * 0.9, np.minimum(upper, 3.0) * 0.9, size=(count, robot.n_dof))
    qd, qdd = rng.uniform(-2.0, 2.0, size=(2, count, robot.n_dof))
    return q, qd, qdd


# --------------------------------------------------------------------------- MuJoCo


@pytest.fixture(scope="module")
def mjcf(rehearsal):
    mujoco = pytest.importorskip("mujoco")
    out = rehearsal["folder"] / "ur5_identified.xml"
    result = _run("export", rehearsal["robot"], rehearsal["phys"], "-o", out)
    assert result.exit_code == 0, result.output
    return mujoco, mujoco.MjModel.from_xml_path(str(out)), out


def test_mjcf_reproduces_the_identified_smooth_torques_in_mj_inverse(rehearsal, mjcf):
    """Rigid body + armature + viscous damping: MuJoCo's inverse dynamics equals dynid's to 1e-6.

    Frictionloss is a constraint force in MuJoCo (soft, solved with the constraints), not the
    smooth part: it is switched off here with MuJoCo's own flag and checked on its own below.
    """
    mujoco, _, out = mjcf
    model = mujoco.MjModel.from_xml_path(str(out))  # its own copy: the flag is not the other tests'
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    data = mujoco.MjData(model)
    robot = rehearsal["identified"]
    assert robot.drive_array()[:, 0].min() > 0  # the armature is part of what is checked
    q, qd, qdd = _states(robot, 20, seed=3)
    ours = inverse_dynamics(_smooth(robot), q, qd, qdd)
    for k in range(q.shape[0]):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(
            data.qfrc_inverse, ours[k], rtol=SMOOTH_RTOL, atol=SMOOTH_RTOL * np.abs(ours[k]).max()
        )


@pytest.mark.parametrize("file", ["panda.urdf", "pr.toml", "articulated_3r.toml"])
def test_mjcf_of_other_robots_reproduces_their_smooth_torques(robots_dir, tmp_path, file):
    """A 7-joint arm with tool frames, a prismatic joint (MuJoCo slide), a DH table (no URDF at all)."""
    mujoco = pytest.importorskip("mujoco")
    from dynid.pipeline.model.mjcf_export import export_mjcf

    robot = perturbed_truth(load_robot(robots_dir / file), 10.0, seed=1)
    export_mjcf(robot, tmp_path / "robot.xml")
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "robot.xml"))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    data = mujoco.MjData(model)
    q, qd, qdd = _states(robot, 10, seed=8)
    ours = inverse_dynamics(_smooth(robot), q, qd, qdd)
    for k in range(q.shape[0]):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(
            data.qfrc_inverse, ours[k], rtol=SMOOTH_RTOL, atol=SMOOTH_RTOL * np.abs(ours[k]).max()
        )


def test_mjcf_refuses_a_closed_chain(robots_dir, tmp_path):
    pytest.importorskip("mujoco")
    from dynid.pipeline.errors import ConfigurationError
    from dynid.pipeline.model.mjcf_export import export_mjcf

    with pytest.raises(ConfigurationError, match="closed chain"):
        export_mjcf(load_robot(robots_dir / "parallelogram.toml"), tmp_path / "p.xml")
    assert not (tmp_path / "p.xml").exists()


def test_mjcf_holds_the_drive_parameters_and_the_effort_limits(rehearsal, mjcf):
    mujoco, model, _ = mjcf
    robot = rehearsal["identified"]
    drives = robot.drive_array()
    np.testing.assert_array_equal(model.dof_armature, drives[:, 0])
    np.testing.assert_array_equal(model.dof_damping, drives[:, 1])
    np.testing.assert_array_equal(model.dof_frictionloss, drives[:, 2])
    assert model.nu == robot.n_dof
    effort = robot.limit_array("effort")
    np.testing.assert_array_equal(model.actuator_forcerange, np.column_stack([-effort, effort]))
    np.testing.assert_array_equal(model.actuator_gear[:, 0], np.ones(robot.n_dof))
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    assert names == list(robot.joint_names)
    for joint in robot.joints:
        offset = model.numeric(f"dynid_offset_{joint.name}").data
        np.testing.assert_array_equal(offset, [robot.drives[robot.joint_names.index(joint.name)].offset])


def test_mjcf_frictionloss_is_the_coulomb_friction_while_sliding(rehearsal, mjcf):
    """At 1 rad/s every joint slides: MuJoCo's friction constraint force is at its bound, −F_c sign(q̇)."""
    mujoco, model, _ = mjcf
    data = mujoco.MjData(model)
    robot = rehearsal["identified"]
    q, _, _ = _states(robot, 1, seed=4)
    qd = np.where(np.arange(robot.n_dof) % 2 == 0, 1.0, -1.0)
    data.qpos[:], data.qvel[:] = q[0], qd
    mujoco.mj_forward(model, data)
    assert data.nefc == robot.n_dof  # one friction row per joint, no limit rows
    np.testing.assert_allclose(data.qfrc_constraint, -robot.drive_array()[:, 2] * qd, rtol=1e-9)


def test_mjcf_sites_are_the_fixed_frames(rehearsal, mjcf, pin):
    """tool0, ee_link in MuJoCo's forward kinematics = Pinocchio's frame placements."""
    mujoco, model, _ = mjcf
    data = mujoco.MjData(model)
    pmodel = pin.buildModelFromUrdf(str(rehearsal["robot"]))
    pdata = pmodel.createData()
    q, _, _ = _states(rehearsal["identified"], 3, seed=5)
    for qk in q:
        data.qpos[:] = qk
        mujoco.mj_kinematics(model, data)
        pin.framesForwardKinematics(pmodel, pdata, qk)
        for name in ("tool0", "ee_link"):
            site = model.site(name).id
            placement = pdata.oMf[pmodel.getFrameId(name)]
            np.testing.assert_allclose(data.site_xpos[site], placement.translation, atol=1e-12)
            np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3), placement.rotation, atol=1e-12)


def test_mjcf_carries_the_provenance_and_is_deterministic(rehearsal, mjcf):
    _, _, out = mjcf
    again = rehearsal["folder"] / "again.xml"
    assert _run("export", rehearsal["robot"], rehearsal["phys"], "-o", again).exit_code == 0
    assert again.read_bytes() == out.read_bytes()
    text = out.read_text(encoding="utf-8")
    assert f"from {read_model(rehearsal['phys']).data.logs[0].path}" in text
    assert '<compiler angle="radian"' in text


def test_mjcf_without_mujoco_is_one_line_naming_the_extra(rehearsal, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    out = tmp_path / "robot.mjcf"
    result = CliRunner().invoke(
        cli, ["export", str(rehearsal["robot"]), str(rehearsal["phys"]), "-o", str(out)]
    )
    assert result.exit_code == 1
    message = result.stderr.strip()
    assert "\n" not in message
    assert "dynid[mujoco]" in message
    assert "MuJoCo" in message
    assert not out.exists()


# --------------------------------------------------------------------------- URDF: Drake, comments


@pytest.fixture(scope="module")
def urdf(rehearsal):
    out = rehearsal["folder"] / "ur5_identified.urdf"
    assert _run("export", rehearsal["robot"], rehearsal["phys"], "-o", out).exit_code == 0
    return out


def test_urdf_keeps_the_source_comments_and_says_what_was_identified(rehearsal, urdf):
    source = rehearsal["robot"].read_text(encoding="utf-8")
    text = urdf.read_text(encoding="utf-8")
    for comment in re.findall(r"<!--(.*?)-->", source, flags=re.S):
        assert f"<!--{comment}-->" in text
    assert text.index("License: BSD") < text.index("Exported by dynid")
    mf = read_model(rehearsal["phys"])
    (provenance,) = re.findall(r"<!-- (Exported by dynid .*?) -->", text, flags=re.S)
    assert f"identified by dynid {mf.dynid_version}" in provenance
    assert f"from {mf.data.logs[0].path}" in provenance
    assert "rotor inertia" in provenance
    assert "friction viscous+coulomb" in provenance
    again = rehearsal["folder"] / "again.urdf"
    assert _run("export", rehearsal["robot"], rehearsal["phys"], "-o", again).exit_code == 0
    assert again.read_bytes() == urdf.read_bytes()


def test_urdf_has_drake_rotor_inertia_and_reads_back_from_either_tag(rehearsal, urdf, tmp_path):
    text = urdf.read_text(encoding="utf-8")
    assert 'xmlns:drake="http://drake.mit.edu"' in text
    assert text.count("<drake:rotor_inertia value=") == rehearsal["identified"].n_dof
    np.testing.assert_allclose(
        load_robot(urdf).drive_array()[:, 0], rehearsal["identified"].drive_array()[:, 0], rtol=1e-15
    )
    # Drake's tags alone (dynid's removed, gear ratio 3: I_a = I_m·3²) give the same armature.
    drake_only = re.sub(r"\s*<rotor_inertia>[^<]*</rotor_inertia>", "", text)
    drake_only = drake_only.replace('<drake:gear_ratio value="1.0" />', '<drake:gear_ratio value="3.0" />')
    (tmp_path / "drake_only.urdf").write_text(drake_only, encoding="utf-8")
    np.testing.assert_allclose(
        load_robot(tmp_path / "drake_only.urdf").drive_array()[:, 0],
        9.0 * rehearsal["identified"].drive_array()[:, 0],
        rtol=1e-15,
    )


def test_drake_inverse_dynamics_of_the_exported_urdf(rehearsal, urdf):
    """Drake's CalcInverseDynamics with its force elements (gravity, joint damping) and the reflected
    rotor inertia it reads from drake:rotor_inertia = dynid's smooth torques."""
    pytest.importorskip("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import JointActuatorIndex, MultibodyForces

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(urdf))
    plant.Finalize()
    robot = rehearsal["identified"]
    reflected = [
        plant.get_joint_actuator(JointActuatorIndex(i)).default_reflected_inertia()
        for i in range(plant.num_actuators())
    ]
    np.testing.assert_allclose(reflected, robot.drive_array()[:, 0], rtol=1e-15)
    context = plant.CreateDefaultContext()
    q, qd, qdd = _states(robot, 10, seed=6)
    ours = inverse_dynamics(_smooth(robot), q, qd, qdd)
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, qd[k])
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(context, forces)
        theirs = plant.CalcInverseDynamics(context, qdd[k], forces)
        np.testing.assert_allclose(
            theirs, ours[k], rtol=SMOOTH_RTOL, atol=SMOOTH_RTOL * np.abs(ours[k]).max()
        )


# --------------------------------------------------------------------------- ROS 2 parameters

_ROS2_SCALARS = (bool, int, float, str)


def _ros2_violations(value: object, name: str) -> list[str]:
    """Where `value` breaks the ROS 2 parameter-file rule (empty when it is a valid parameter tree)."""
    if isinstance(value, dict):
        problems = []
        for key, sub in value.items():
            if not isinstance(key, str) or not key or "." in key:
                problems.append(f"{name}: key {key!r} is not a plain name (nested maps become dotted names)")
            problems += _ros2_violations(sub, f"{name}.{key}")
        if not value:
            problems.append(f"{name}: an empty map is no parameter")
        return problems
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if not value:
            return [f"{name}: an empty array has no type"]
        if len(kinds) != 1 or not issubclass(kinds.pop(), _ROS2_SCALARS):
            return [f"{name}: an array must hold one of bool, int, float, string: {value!r}"]
        return []
    if not isinstance(value, _ROS2_SCALARS):
        return [f"{name}: {type(value).__name__} is no parameter type"]
    if isinstance(value, float) and not np.isfinite(value):
        return [f"{name}: non-finite float"]
    return []


def test_the_ros2_rule_catches_what_ros2_param_load_refuses():
    assert _ros2_violations({"a": {"b": [1.0, 2.0], "c": "x", "d": True}}, "p") == []
    assert _ros2_violations({"a": None}, "p")
    assert _ros2_violations({"a": [1, "x"]}, "p")
    assert _ros2_violations({"a": []}, "p")
    assert _ros2_violations({"a.b": 1}, "p")
    assert _ros2_violations({"a": [[1.0]]}, "p")


def test_ros2_parameter_file_is_loadable_and_holds_the_model(rehearsal):
    yaml = pytest.importorskip("ruamel.yaml")
    out = rehearsal["folder"] / "controller.yaml"
    result = _run("export", rehearsal["robot"], rehearsal["phys"], "-o", out, "--ros2-node", "my_controller")
    assert result.exit_code == 0, result.output
    doc = yaml.YAML(typ="safe").load(out.read_text(encoding="utf-8"))
    assert list(doc) == ["my_controller"]
    assert list(doc["my_controller"]) == ["ros__parameters"]
    params = doc["my_controller"]["ros__parameters"]
    assert _ros2_violations(params, "my_controller") == []
    robot = rehearsal["identified"]
    assert params["joint_names"] == list(robot.joint_names)
    for i, name in enumerate(robot.joint_names):
        ia, fv, fc, fo = robot.drive_array()[i]
        assert params["joints"][name] == {
            "rotor_inertia": ia,
            "viscous_friction": fv,
            "coulomb_friction": fc,
            "offset": fo,
        }
        link = robot.joints[i].child_link
        m, c, ic = com_parameters(np.asarray(robot.inertials)[i])
        assert params["links"][link]["mass"] == pytest.approx(m, rel=1e-15)
        np.testing.assert_allclose(params["links"][link]["com"], c, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(
            params["links"][link]["inertia"],
            ic[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]],
            rtol=1e-9,
            atol=1e-15,
        )
    assert params["frames"]["tool0"]["parent"] == "wrist_3_link"
    np.testing.assert_allclose(params["frames"]["tool0"]["xyz"], [0.0, 0.0823, 0.0], atol=1e-15)


def test_ros2_node_needs_a_yaml_output(rehearsal, tmp_path):
    result = _run(
        "export", rehearsal["robot"], rehearsal["phys"], "-o", tmp_path / "p.json", "--ros2-node", "x"
    )
    assert result.exit_code == 1
    assert "--ros2-node writes a ROS 2 parameter file" in result.stderr
    assert not (tmp_path / "p.json").exists()


# --------------------------------------------------------------------------- fixed frames


def test_urdf_reader_keeps_the_fixed_frames_with_pinocchio_placements(robots_dir, pin):
    for file in ("ur5.urdf", "panda.urdf"):
        robot = load_robot(robots_dir / file)
        pmodel = pin.buildModelFromUrdf(str(robots_dir / file))
        pdata = pmodel.createData()
        q = np.random.default_rng(7).uniform(-1, 1, robot.n_dof)
        pin.framesForwardKinematics(pmodel, pdata, q)
        moving = [f for f in robot.frames if f.body >= 0]
        assert moving, file
        for frame in moving:
            body = pdata.oMf[pmodel.getFrameId(robot.joints[frame.body].child_link)]
            placement = pdata.oMf[pmodel.getFrameId(frame.name)]
            relative = body.actInv(placement)
            np.testing.assert_allclose(frame.transform[:3, 3], relative.translation, atol=1e-12)
            np.testing.assert_allclose(frame.transform[:3, :3], relative.rotation, atol=1e-12)
    assert {"tool0", "ee_link"} <= {f.name for f in load_robot(robots_dir / "ur5.urdf").frames}
    assert "panda_hand_tcp" in {f.name for f in load_robot(robots_dir / "panda.urdf").frames}


def test_cartesian_frame_tool0_on_the_ur5_is_pinocchio_frame_jacobian(robots_dir, pin):
    robot = robots_dir / "ur5.urdf"
    q = np.array([0.1, -1.2, 1.5, -1.8, -1.6, 0.3])
    result = _run(
        "cartesian", robot, "--at", ",".join(str(float(v)) for v in q), "--frame", "tool0", "--json"
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["frame"] == "tool0"
    pmodel = pin.buildModelFromUrdf(str(robot))
    pdata = pmodel.createData()
    frame = pmodel.getFrameId("tool0")
    jac = pin.computeFrameJacobian(pmodel, pdata, q, frame, pin.LOCAL_WORLD_ALIGNED)
    pin.framesForwardKinematics(pmodel, pdata, q)
    np.testing.assert_allclose(doc["J"], jac, atol=1e-12)
    np.testing.assert_allclose(doc["position"], pdata.oMf[frame].translation, atol=1e-12)
    np.testing.assert_allclose(doc["rotation"], pdata.oMf[frame].rotation, atol=1e-12)
    # Λ = (J M⁻¹ Jᵀ)⁻¹ with Pinocchio's mass matrix (+ the URDF's armature, zero here).
    mass = pin.crba(pmodel, pdata, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(doc["Lambda"], np.linalg.inv(jac @ np.linalg.solve(mass, jac.T)), rtol=1e-8)


def test_a_frame_fixed_to_the_base_or_unknown_is_refused_with_the_choices(robots_dir):
    result = _run("cartesian", robots_dir / "ur5.urdf", "--at", "0,-1,1,0,1,0", "--frame", "nope")
    assert result.exit_code == 1
    assert "no frame 'nope'" in result.stderr
    assert "tool0" in result.stderr
    result = _run("cartesian", robots_dir / "ur5.urdf", "--at", "0,-1,1,0,1,0", "--frame", "base")
    assert result.exit_code == 1


def test_linearize_frame_tool0_adds_the_pose_output_equation(robots_dir, pin):
    robot = robots_dir / "ur5.urdf"
    q = np.array([0.1, -1.2, 1.5, -1.8, -1.6, 0.3])
    at = ",".join(str(float(v)) for v in q)
    result = _run("linearize", robot, "--at", at, "--frame", "tool0", "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    plain = json.loads(_run("linearize", robot, "--at", at, "--json").stdout)
    assert {k: v for k, v in doc.items() if k not in ("frame", "C")} == plain
    assert doc["frame"] == "tool0"
    pmodel = pin.buildModelFromUrdf(str(robot))
    pdata = pmodel.createData()
    jac = pin.computeFrameJacobian(pmodel, pdata, q, pmodel.getFrameId("tool0"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(doc["C"], np.hstack([jac, np.zeros((6, 6))]), atol=1e-12)
