"""The compiled regressor kernel against the recorded numpy recursion, and how it is chosen.

The two engines compute the same rows by different operation orders (one sample at a time
versus vectorized over a block, the numpy one folding the model's exact zeros while
recording), so they agree to round-off: a few ulps times the O(n²) operations of a row block,
far below the 1e-12 relative bound asserted here (relative to the largest entry of a sample).
Both engines are checked against Pinocchio in `test_dynamics_pinocchio.py` and against
inverse dynamics in `test_regressor.py` (whose tests run on each engine).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics import compiled
from dynid.pipeline.dynamics import regressor as regressor_module
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor, regressor_chunks
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import JointKind, RobotModel
from helpers.engines import use_engine

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
OPTIONS = [
    RegressorOptions(friction=(), armature=False),
    RegressorOptions(),
    RegressorOptions(friction=("viscous", "coulomb"), armature=False),
    RegressorOptions(friction=("coulomb", "offset"), coulomb_eps=0.05, armature=True),
]
pytestmark = pytest.mark.skipif(
    not compiled._importable(), reason="numba is not installed (extra dynid[fast])"
)


def _panda_tree() -> RobotModel:
    """The Panda re-hung as a tree: 0-1-2-3, 1-4-5, 2-6 (ancestors not contiguous in index)."""
    panda = load_robot(ROBOTS / "panda.urdf")
    parents = [-1, 0, 1, 2, 1, 4, 2]
    joints = tuple(replace(j, parent=p) for j, p in zip(panda.joints, parents, strict=True))
    return replace(panda, joints=joints)


def _panda_prismatic() -> RobotModel:
    """The Panda with joint 2 sliding along a skew axis and joint 5 along its own axis."""
    panda = load_robot(ROBOTS / "panda.urdf")
    skew = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    joints = list(panda.joints)
    joints[2] = replace(joints[2], kind=JointKind.PRISMATIC, axis=skew)
    joints[5] = replace(joints[5], kind=JointKind.PRISMATIC)
    return replace(panda, joints=tuple(joints))


ROBOT_MODELS = {
    "ur5": lambda: load_robot(ROBOTS / "ur5.urdf"),
    "panda": lambda: load_robot(ROBOTS / "panda.urdf"),
    "panda_tree": _panda_tree,
    "pr": lambda: load_robot(ROBOTS / "pr.toml"),  # a prismatic joint at the base
    "panda_prismatic": _panda_prismatic,  # prismatic joints carried by revolute ones
    "parallelogram": lambda: load_robot(ROBOTS / "parallelogram.toml"),  # a closed chain
}


def _states(model: RobotModel, n_samples: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    q, qd, qdd = rng.uniform(-2.0, 2.0, (3, n_samples, model.n_dof))
    qd[::7] = 0.0  # sgn(0) = tanh(0) = 0
    return q, qd, qdd


def _both(monkeypatch: pytest.MonkeyPatch, *args, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    use_engine(monkeypatch, "compiled")
    fast = regressor(*args, **kwargs)
    use_engine(monkeypatch, "numpy")
    slow = regressor(*args, **kwargs)
    return fast, slow


@pytest.mark.parametrize("name", list(ROBOT_MODELS))
@pytest.mark.parametrize("options", OPTIONS, ids=range(len(OPTIONS)))
def test_kernel_agrees_with_numpy_engine(
    monkeypatch: pytest.MonkeyPatch, name: str, options: RegressorOptions
) -> None:
    model = ROBOT_MODELS[name]()
    n = model.n_dof
    # 3000 samples: more than one numpy block (1024) and one regressor chunk (2048), with a tail.
    q, qd, qdd = _states(model, 3000, seed=len(name))
    fast, slow = _both(monkeypatch, model, q, qd, qdd, options)
    assert fast.shape == slow.shape
    fast, slow = fast.reshape(3000, n, -1), slow.reshape(3000, n, -1)
    scale = np.abs(slow).max(axis=(1, 2))
    assert np.all(scale > 0)
    err = np.abs(fast - slow).max(axis=(1, 2))
    assert np.all(err <= 1e-12 * scale), f"worst relative difference {np.max(err / scale):.1e}"
    # Where the numpy engine knows an entry is zero for every state (a non-carrying joint, a
    # drive column of another joint, a parameter the joint cannot see), so does the kernel.
    always_zero = np.all(slow == 0.0, axis=0)
    assert np.all(fast[:, always_zero] == 0.0)


def test_auto_engine_takes_the_kernel_from_the_threshold_on(monkeypatch: pytest.MonkeyPatch) -> None:
    model = ROBOT_MODELS["ur5"]()
    q, qd, qdd = _states(model, 10, seed=1)
    calls = []
    real = compiled.fill
    monkeypatch.setattr(compiled, "fill", lambda *a: calls.append(a[3].shape) or real(*a))
    monkeypatch.delenv("DYNID_NO_JIT", raising=False)
    if not compiled.available():
        pytest.skip("numba is not installed (extra dynid[fast])")
    monkeypatch.setattr(regressor_module, "COMPILED_MIN_SAMPLES", 11)
    regressor(model, q, qd, qdd)  # 10 states: below the threshold, numpy
    assert calls == []
    regressor(model, q, qd, qdd, engine="compiled")
    assert calls == [(10, 6)]
    monkeypatch.setattr(regressor_module, "COMPILED_MIN_SAMPLES", 10)
    regressor(model, q, qd, qdd)
    assert calls == [(10, 6), (10, 6)]
    regressor(model, q, qd, qdd, engine="numpy")
    assert len(calls) == 2
    monkeypatch.setenv("DYNID_NO_JIT", "1")
    assert not compiled.available()
    regressor(model, q, qd, qdd)
    assert len(calls) == 2
    with pytest.raises(ValueError, match="numba"):
        regressor(model, q, qd, qdd, engine="compiled")
    with pytest.raises(ValueError, match="engine must be"):
        regressor(model, q, qd, qdd, engine="fast")


def test_non_contiguous_output_takes_the_numpy_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel writes C-contiguous rows only; any other output view gets the same values."""
    model = ROBOT_MODELS["panda"]()
    options = RegressorOptions()
    q, qd, qdd = _states(model, 50, seed=2)
    use_engine(monkeypatch, "compiled")
    expected = regressor(model, q, qd, qdd, options).reshape(50, model.n_dof, -1)
    wide = np.full((50, model.n_dof, 2 * expected.shape[2]), np.nan)
    view = wide[:, :, ::2]
    regressor_module._fill(model, options, q, qd, qdd, view, "compiled")
    assert np.all(np.isfinite(view))
    assert np.abs(view - expected).max() <= 1e-12 * np.abs(expected).max()


def test_chunks_equal_one_shot_on_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel is per sample, so any chunking gives bit-identical rows."""
    model = ROBOT_MODELS["panda_tree"]()
    q, qd, qdd = _states(model, 1000, seed=3)
    use_engine(monkeypatch, "compiled")
    one_shot = regressor(model, q, qd, qdd)
    chunks = np.concatenate(
        [rows.copy() for _, rows in regressor_chunks(model, q, qd, qdd, RegressorOptions(), chunk=77)]
    )
    assert np.array_equal(chunks, one_shot)


def test_without_numba_the_numpy_engine_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """No numba (no `dynid[fast]`): `available()` is False and the rows are the numpy engine's."""
    model = ROBOT_MODELS["ur5"]()
    q, qd, qdd = _states(model, 10, seed=4)
    use_engine(monkeypatch, "numpy")
    expected = regressor(model, q, qd, qdd)
    monkeypatch.delenv("DYNID_NO_JIT", raising=False)
    monkeypatch.setattr(compiled, "_importable", lambda: False)
    monkeypatch.setattr(compiled, "fill", lambda *a: pytest.fail("the kernel ran without numba"))
    assert not compiled.available()
    assert np.array_equal(regressor(model, q, qd, qdd), expected)
