"""Base parameters (Gautier's numerical method): oracles are closed forms of the planar 2R and Pinocchio."""

from __future__ import annotations

import re

import numpy as np
import pytest
from dynid.pipeline.dynamics.regressor import RegressorOptions, column_names, regressor
from dynid.pipeline.estimation.base_params import (
    BaseParameters,
    base_parameters_from_matrix,
    find_base_parameters,
    random_states,
)
from dynid.pipeline.model.load import load_robot
from helpers.oracles import require_pinocchio

ALL_FRICTION = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)
RIGID = RegressorOptions(friction=(), armature=False)


@pytest.fixture(scope="module")
def planar(robots_dir):
    return load_robot(robots_dir / "planar_2r.toml")


def _toml_lengths(path):
    """l1 and g0 of the planar 2R read from its TOML text (independent of the loader)."""
    import tomllib

    data = tomllib.loads(path.read_text())
    return float(data["joint"][1]["a"]), -float(data["gravity"][1])


def test_2r_closed_form_regressor_has_five_coefficients():
    # The 2R's closed-form 2×5 regressor (test_dynamics_closed_form.py) with a1..a5 treated as
    # unknowns (ℓ1, g0 unknown): all five are
    # base parameters, none regrouped.
    rng = np.random.default_rng(1)
    q1, q2, qd1, qd2, qdd1, qdd2 = rng.uniform(-2, 2, size=(6, 300))
    c1, c2, s2, c12 = np.cos(q1), np.cos(q2), np.sin(q2), np.cos(q1 + q2)
    zero = np.zeros_like(q1)
    row1 = np.stack([qdd1, c2 * (2 * qdd1 + qdd2) - s2 * (qd2**2 + 2 * qd1 * qd2), qdd2, c1, c12], axis=1)
    row2 = np.stack([zero, c2 * qdd1 + s2 * qd1**2, qdd2, zero, c12], axis=1)
    w = np.stack([row1, row2], axis=1).reshape(-1, 5)
    bp = base_parameters_from_matrix(w, ["a1", "a2", "a3", "a4", "a5"])
    assert bp.rank == 5
    assert bp.unidentifiable == ()
    assert bp.names == ("a1", "a2", "a3", "a4", "a5")
    np.testing.assert_array_equal(bp.combination, np.eye(5))


def test_2r_with_known_lengths_has_four_coefficients(planar, robots_dir):
    # With the kinematics known and the centers of mass on the link axes (parameters m_i, d_i,
    # I_i,zz), dynid's columns m, mx, Izz per link give 4 base parameters whose span is that of
    # the minimal coefficients {a1, a2' = m2 d2, a3, a4/g0}: a2 = ℓ1 a2' and a5 = g0 a2'.
    l1, _ = _toml_lengths(robots_dir / "planar_2r.toml")
    names = column_names(planar, RIGID)
    keep = [names.index(f"{j}.{p}") for j in ("joint1", "joint2") for p in ("m", "mx", "Izz")]
    q, qd, qdd = random_states(planar, 300, np.random.default_rng(2))
    w = regressor(planar, q, qd, qdd, RIGID)[:, keep]
    bp = base_parameters_from_matrix(w, [names[k] for k in keep])
    assert bp.rank == 4
    # The minimal coefficients in the standard parameters (m1, mx1, Izz1, m2, mx2, Izz2), inertias about
    # the joint axes: a1 = Izz1 + Izz2 + m2 ℓ1², a2' = mx2, a3 = Izz2, a4/g0 = mx1 + m2 ℓ1.
    minimal = np.array(
        [
            [0, 0, 1, l1**2, 0, 1],
            [0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 1],
            [0, 1, 0, l1, 0, 0],
        ]
    )
    assert np.linalg.matrix_rank(np.vstack([bp.combination, minimal]), tol=1e-9) == 4
    assert np.linalg.matrix_rank(minimal) == 4
    assert bp.unidentifiable == (0,)  # m1: its frame origin sits on joint 1's axis


def test_planar_2r_definitions_read_like_khalil(planar, robots_dir):
    l1, _ = _toml_lengths(robots_dir / "planar_2r.toml")
    bp = find_base_parameters(planar, ALL_FRICTION, rng=np.random.default_rng(0))
    text = {bp.names[i]: bp.describe(i) for i in range(bp.n_base)}
    assert f"{l1**2:g}·joint2.m" in text["joint1.IzzR"]
    assert f"{l1:g}·joint2.m" in text["joint1.mxR"]
    # Joint 1's armature is not separable from its link's Izz (both multiply q̈1 on joint 1's row
    # only, as joint 1 is the first joint): regrouped.
    assert "joint1.Ia" in text["joint1.IzzR"]
    assert text["joint2.Ia"] == "joint2.Ia = joint2.Ia"
    # 3 inertial per link (ZZ, MX, MY) + 3 friction per joint + armature of joint 2.
    assert bp.rank == 13


@pytest.mark.parametrize(
    "robot", ["planar_2r.toml", "pr.toml", "articulated_3r.toml", "ur5.urdf", "panda.urdf"]
)
def test_base_regressor_reproduces_full_regressor(robots_dir, robot):
    model = load_robot(robots_dir / robot)
    bp = find_base_parameters(model, ALL_FRICTION, rng=np.random.default_rng(0))
    rng = np.random.default_rng(7)
    q, qd, qdd = random_states(model, 50, rng)  # states not used to find the base
    y = regressor(model, q, qd, qdd, ALL_FRICTION)
    for _ in range(3):
        pi = rng.normal(size=bp.n_columns)
        full = y @ pi
        base = bp.base_regressor(y) @ bp.base_values(pi)
        np.testing.assert_allclose(base, full, rtol=0, atol=1e-9 * np.abs(full).max())
    # Unidentifiable columns have no effect at all.
    assert np.abs(y[:, list(bp.unidentifiable)]).max(initial=0.0) < 1e-12 * np.abs(y).max()


@pytest.mark.parametrize("scale", [1e-7, 1e-3, 1e3, 1e6])
def test_column_rescaling_leaves_rank_unchanged(robots_dir, scale):
    model = load_robot(robots_dir / "ur5.urdf")
    q, qd, qdd = random_states(model, 200, np.random.default_rng(3))
    w = regressor(model, q, qd, qdd, ALL_FRICTION)
    names = column_names(model, ALL_FRICTION)
    ref = base_parameters_from_matrix(w, names)
    scaled = w.copy()
    rng = np.random.default_rng(4)
    cols = rng.choice(w.shape[1], size=10, replace=False)
    scaled[:, cols] *= scale
    other = base_parameters_from_matrix(scaled, names)
    assert other.rank == ref.rank
    assert other.unidentifiable == ref.unidentifiable
    assert other.independent == ref.independent


def test_full_rank_matrix_gives_every_column():
    # figaroh's absolute-tolerance code returns zero base parameters for a full-rank input.
    rng = np.random.default_rng(5)
    w = rng.normal(size=(40, 6)) * np.array([1e-6, 1, 1e4, 1, 1, 1])
    bp = base_parameters_from_matrix(w, [f"c{k}" for k in range(6)])
    assert bp.rank == 6
    assert sorted(bp.independent) == list(range(6))


def test_known_dependency_is_regrouped_with_its_coefficient():
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(2, 100))
    w = np.stack([a, b, 2.5 * a - 0.5 * b, np.zeros(100)], axis=1)
    bp = base_parameters_from_matrix(w, ["j.mx", "j.my", "j.Iyy", "j.m"])
    assert bp.rank == 2
    assert bp.unidentifiable == (3,)
    np.testing.assert_allclose(bp.combination, [[1, 0, 2.5, 0], [0, 1, -0.5, 0]], atol=1e-12)
    assert bp.names == ("j.mxR", "j.myR")
    assert bp.describe(0) == "j.mxR = j.mx + 2.5·j.Iyy"
    assert bp.describe(1) == "j.myR = j.my - 0.5·j.Iyy"


def _pinocchio_rank(path, model, n_states, rng, options):
    """Rank of Pinocchio's joint-torque regressor plus the same drive columns, by SVD."""
    pin = require_pinocchio()
    pm = pin.buildModelFromUrdf(str(path))
    data = pm.createData()
    q, qd, qdd = random_states(model, n_states, rng)
    n = model.n_dof
    blocks = []
    for k in range(n_states):
        y = np.array(pin.computeJointTorqueRegressor(pm, data, q[k], qd[k], qdd[k]))
        extra = []
        if options.armature:
            extra.append(np.diag(qdd[k]))
        if "viscous" in options.friction:
            extra.append(np.diag(qd[k]))
        if "coulomb" in options.friction:
            extra.append(np.diag(np.sign(qd[k])))
        if "offset" in options.friction:
            extra.append(np.eye(n))
        blocks.append(np.hstack([y, *extra]))
    w = np.vstack(blocks)
    norms = np.linalg.norm(w, axis=0)
    active = norms > 1e-10 * norms.max()
    sv = np.linalg.svd(w[:, active] / norms[active], compute_uv=False)
    return int(np.sum(sv > sv[0] * 1e-9))


@pytest.mark.parametrize("robot", ["ur5.urdf", "panda.urdf"])
@pytest.mark.parametrize(
    "options", [RIGID, ALL_FRICTION, RegressorOptions(friction=("viscous",), armature=True)]
)
def test_base_count_equals_pinocchio_rank(robots_dir, robot, options):
    model = load_robot(robots_dir / robot)
    bp = find_base_parameters(model, options, rng=np.random.default_rng(0))
    assert bp.rank == _pinocchio_rank(robots_dir / robot, model, 150, np.random.default_rng(11), options)


def test_deterministic_for_a_seed(robots_dir):
    model = load_robot(robots_dir / "articulated_3r.toml")
    a = find_base_parameters(model, ALL_FRICTION, rng=np.random.default_rng(9))
    b = find_base_parameters(model, ALL_FRICTION, rng=np.random.default_rng(9))
    assert a.independent == b.independent
    np.testing.assert_array_equal(a.combination, b.combination)


def test_dict_round_trip(planar):
    bp = find_base_parameters(planar, ALL_FRICTION, rng=np.random.default_rng(0))
    back = BaseParameters.from_dict(bp.to_dict())
    assert back.names == bp.names
    assert back.independent == bp.independent
    np.testing.assert_array_equal(back.combination, bp.combination)
    assert back.describe(0) == bp.describe(0)


def test_locked_joint_loses_its_drive_parameters(robots_dir):
    model = load_robot(robots_dir / "articulated_3r.toml")
    free = find_base_parameters(model, ALL_FRICTION, rng=np.random.default_rng(0))
    locked = find_base_parameters(model, ALL_FRICTION, rng=np.random.default_rng(0), locked=(2,))
    assert locked.rank < free.rank
    lost = set(locked.column_names[k] for k in locked.unidentifiable) - set(
        free.column_names[k] for k in free.unidentifiable
    )
    j = model.joint_names[2]
    assert {f"{j}.Fv", f"{j}.Fc", f"{j}.Ia"} <= lost


def test_describe_rounds_for_display_only():
    w = np.array([[1.0, 1.0 / 3.0], [2.0, 2.0 / 3.0], [0.5, 0.5 / 3.0]])
    bp = base_parameters_from_matrix(w, ["a.mx", "a.m"])
    assert re.fullmatch(r"a\.mxR = a\.mx \+ 0\.333333·a\.m", bp.describe(0))
    assert bp.combination[0, 1] == pytest.approx(1.0 / 3.0, rel=1e-14)
