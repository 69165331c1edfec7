"""The simulator's plant (`pipeline/sim/plant.py`) against dynid's RNEA/CRBA and Pinocchio.

The plant adapts `dynamics.dynamics_terms` (the recorded base-frame recursion) to the
simulator's component-first layout and solves with its own batched Cholesky; these tests pin
its terms to the other path inside `dynamics` (RNEA for the bias, CRBA for B) on every shipped
robot and on a random tree with prismatic joints, and its accelerations to Pinocchio's ABA (an
independent O(n) algorithm that never forms B) at random states. Tolerances: both sides compute the same
quantities in float64 with O(10³) operations, so agreement is a few ulps times that
(≈1e-13 relative to the sample's largest entry); 1e-9 leaves room for the
solve, which amplifies rounding by cond(B + B_m), while a wrong frame, sign or lever arm would
show at ≥ 1e-3.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import (
    forward_dynamics,
    friction_torque,
    gravity_vector,
    mass_matrix,
    rigid_body_torque,
)
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, Joint, JointKind, RobotModel, inertial_vector
from dynid.pipeline.sim.plant import Plant, cholesky, cholesky_solve
from helpers.oracles import require_pinocchio

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
SHIPPED = ["planar_2r.toml", "pr.toml", "articulated_3r.toml", "ur5.urdf", "panda.urdf"]
EPS = 0.02


def _rel_err(actual: np.ndarray, expected: np.ndarray) -> float:
    """Largest per-sample error relative to that sample's largest |expected| (leading axis = sample)."""
    n = expected.shape[0]
    err = np.abs(actual - expected).reshape(n, -1).max(axis=1)
    scale = np.abs(expected).reshape(n, -1).max(axis=1)
    return float(np.max(err / scale))


def _states(model: RobotModel, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.limit_array("lower")), model.limit_array("lower"), -np.pi)
    hi = np.where(np.isfinite(model.limit_array("upper")), model.limit_array("upper"), np.pi)
    q = rng.uniform(lo, hi, (n, model.n_dof))
    qd = rng.uniform(-2.0, 2.0, (n, model.n_dof))
    tau = rng.uniform(-20.0, 20.0, (n, model.n_dof))
    return q, qd, tau


def _with_drives(model: RobotModel, seed: int) -> RobotModel:
    rng = np.random.default_rng(seed)
    return model.with_drives(
        tuple(
            Drive(armature=a, viscous=v, coulomb=c, offset=o)
            for a, v, c, o in rng.uniform([0.01, 0.0, 0.0, -0.5], [0.3, 2.0, 3.0, 0.5], (model.n_dof, 4))
        )
    )


def _random_tree() -> RobotModel:
    """Five joints, two branches, two prismatic joints on skew axes, full inertia tensors."""
    rng = np.random.default_rng(7)
    parents = [-1, 0, 1, 0, 3]
    kinds = [
        JointKind.REVOLUTE,
        JointKind.PRISMATIC,
        JointKind.REVOLUTE,
        JointKind.REVOLUTE,
        JointKind.PRISMATIC,
    ]
    joints, inertials = [], []
    for i, (parent, kind) in enumerate(zip(parents, kinds, strict=True)):
        rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        origin = np.eye(4)
        origin[:3, :3] = rot * np.sign(np.linalg.det(rot))
        origin[:3, 3] = rng.normal(size=3) * 0.3
        axis = rng.normal(size=3)
        joints.append(Joint(f"j{i}", kind, parent, origin, axis / np.linalg.norm(axis)))
        root = rng.normal(size=(3, 3))
        inertials.append(inertial_vector(1.0 + rng.random(), rng.normal(size=3) * 0.1, 0.05 * root @ root.T))
    return RobotModel("tree", tuple(joints), np.array(inertials), tuple(Drive() for _ in joints))


MODELS = {name: lambda name=name: load_robot(ROBOTS / name) for name in SHIPPED} | {"tree": _random_tree}


@pytest.mark.parametrize("name", list(MODELS))
def test_terms_equal_reference_dynamics(name: str) -> None:
    """(B + B_m) and the bias c + g + friction equal CRBA and RNEA (+ friction) at random states."""
    model = _with_drives(MODELS[name](), seed=1)
    q, qd, tau = _states(model, 200, seed=2)
    inertia = mass_matrix(model, q, armature=True)
    bias = rigid_body_torque(model, q, qd, np.zeros_like(qd)) + friction_torque(model, qd, coulomb_eps=EPS)
    plant = Plant(model, coulomb_eps=EPS)
    b2, c2 = plant.terms(q.T.copy(), qd.T.copy())
    assert _rel_err(b2.transpose(2, 0, 1), inertia) < 1e-12
    assert _rel_err(c2.T, bias) < 1e-12
    assert (
        _rel_err(plant.forward_dynamics(q, qd, tau), forward_dynamics(model, q, qd, tau, coulomb_eps=EPS))
        < 1e-10
    )
    assert _rel_err(plant.gravity_torque(q.T.copy()).T, gravity_vector(model, q)) < 1e-12


def test_friction_slope_is_the_derivative_of_friction() -> None:
    plant = Plant(_with_drives(load_robot(ROBOTS / "planar_2r.toml"), seed=3), coulomb_eps=EPS)
    v = np.linspace(-0.1, 0.1, 41)[None, :].repeat(2, axis=0)
    step = 1e-7
    numeric = (plant.friction(v + step) - plant.friction(v - step)) / (2 * step)
    np.testing.assert_allclose(plant.friction_slope(v), numeric, rtol=1e-6)


@pytest.mark.parametrize("name", ["ur5.urdf", "panda.urdf"])
def test_forward_dynamics_matches_pinocchio_aba(name: str) -> None:
    """q̈ equals Pinocchio's ABA (with the same armature) at 500 random states to 1e-9.

    ABA knows no friction, so Pinocchio gets τ − friction(q̇); armature goes into
    `model.armature`. Joint order: both follow the URDF chain, checked by name.
    """
    pin = require_pinocchio()
    model = _with_drives(load_robot(ROBOTS / name), seed=4)
    pmodel = pin.buildModelFromUrdf(str(ROBOTS / name))
    assert tuple(pmodel.names[1:]) == model.joint_names
    pmodel.armature = model.drive_array()[:, 0].copy()
    data = pmodel.createData()
    q, qd, tau = _states(model, 500, seed=5)
    plant = Plant(model, coulomb_eps=EPS)
    ours = plant.forward_dynamics(q, qd, tau)
    fric = plant.friction(qd.T.copy()).T
    ref = np.array([pin.aba(pmodel, data, q[k], qd[k], tau[k] - fric[k]) for k in range(q.shape[0])])
    assert _rel_err(ours, ref) < 1e-9


def test_cholesky_solve_matches_numpy() -> None:
    rng = np.random.default_rng(8)
    root = rng.normal(size=(50, 6, 6))
    a = root @ root.transpose(0, 2, 1) + 6 * np.eye(6)
    b = rng.normal(size=(50, 6))
    x = cholesky_solve(cholesky(np.ascontiguousarray(a.transpose(1, 2, 0))), np.ascontiguousarray(b.T)).T
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-12, atol=1e-14)
    rhs = rng.normal(size=(50, 6, 3))
    xm = cholesky_solve(
        cholesky(np.ascontiguousarray(a.transpose(1, 2, 0))), np.ascontiguousarray(rhs.transpose(1, 2, 0))
    )
    np.testing.assert_allclose(xm.transpose(2, 0, 1), np.linalg.solve(a, rhs), rtol=1e-12, atol=1e-14)


def test_non_positive_definite_mass_matrix_is_a_simulation_error() -> None:
    bad = np.ones((2, 2, 3))  # rank one: not positive definite
    with pytest.raises(SimulationError, match="not positive definite"):
        cholesky(bad)
