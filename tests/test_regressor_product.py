"""Ȳ θ without the rows (`dynamics.product`) against two other routes to the same torques.

- The regressor's rows times θ, for θ that are not a physical robot (random values in every
  column, as identified base parameters are): the same linear map, another evaluation order, so
  they agree to round-off (1e-12 of the largest torque).
- Recursive Newton–Euler (`inverse_dynamics`) with the robot's own parameters and drives: an
  independent algorithm (tested against Pinocchio in `test_dynamics_pinocchio.py`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.product import regressor_product
from dynid.pipeline.dynamics.regressor import RegressorOptions, column_names, parameter_vector, regressor
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
OPTIONS = [
    RegressorOptions(friction=(), armature=False),
    RegressorOptions(),
    RegressorOptions(friction=("coulomb", "offset"), coulomb_eps=0.05, armature=True),
]


def _panda_tree() -> RobotModel:
    """The Panda re-hung as a tree (0-1-2-3, 1-4-5, 2-6): branches that do not carry each other."""
    panda = load_robot(ROBOTS / "panda.urdf")
    parents = [-1, 0, 1, 2, 1, 4, 2]
    return replace(
        panda, joints=tuple(replace(j, parent=p) for j, p in zip(panda.joints, parents, strict=True))
    )


ROBOT_MODELS = {
    "ur5": lambda: load_robot(ROBOTS / "ur5.urdf"),
    "panda": lambda: load_robot(ROBOTS / "panda.urdf"),
    "panda_tree": _panda_tree,
    "pr": lambda: load_robot(ROBOTS / "pr.toml"),
    "parallelogram": lambda: load_robot(ROBOTS / "parallelogram.toml"),
}


def _states(model: RobotModel, count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = model.n_dof
    return rng.uniform(-2, 2, (count, n)), rng.uniform(-2, 2, (count, n)), rng.uniform(-5, 5, (count, n))


@pytest.mark.parametrize("name", sorted(ROBOT_MODELS))
@pytest.mark.parametrize("options", OPTIONS, ids=["rigid", "default", "smooth-coulomb"])
def test_product_equals_the_rows_times_theta(name: str, options: RegressorOptions) -> None:
    model = ROBOT_MODELS[name]()
    q, qd, qdd = _states(model, 2500, seed=3)  # two full blocks of the recursion and a tail
    theta = np.random.default_rng(4).standard_normal(len(column_names(model, options)))
    expected = (regressor(model, q, qd, qdd, options) @ theta).reshape(q.shape)
    got = regressor_product(model, q, qd, qdd, options, theta)
    assert got.shape == q.shape
    assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()


@pytest.mark.parametrize("name", ["ur5", "panda", "panda_tree", "pr"])
def test_product_with_the_robots_parameters_is_newton_euler(name: str) -> None:
    model = ROBOT_MODELS[name]()
    drives = tuple(Drive(0.1 + 0.05 * i, 0.3 + 0.1 * i, 0.7, -0.2 * i) for i in range(model.n_dof))
    model = model.with_drives(drives)
    options = RegressorOptions()
    q, qd, qdd = _states(model, 700, seed=5)
    got = regressor_product(model, q, qd, qdd, options, parameter_vector(model, options))
    expected = inverse_dynamics(model, q, qd, qdd)
    assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()


def test_theta_of_the_wrong_length_is_refused() -> None:
    model = ROBOT_MODELS["ur5"]()
    q, qd, qdd = _states(model, 5, seed=6)
    with pytest.raises(ValueError, match="columns"):
        regressor_product(model, q, qd, qdd, RegressorOptions(), np.zeros(3))
