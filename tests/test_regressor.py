"""The regressor's contract: shapes, column names and order, chunking, drive columns, named parameters.

The numerical correctness of the inertial columns is proven elsewhere (Pinocchio, the planar 2R's
closed form, Y·π = τ in test_dynamics_identities.py); here the oracles are the documented layout itself:
names written out by hand, drive columns equal to the signals they stand for (q̈_i, q̇_i, sgn q̇_i or
tanh(q̇_i/ε), 1), sample-major rows, and exact round trips of the named parameter vector.

Tolerances: chunking and batching evaluate the same per-sample arithmetic, so results are compared
to 8 ε of the largest entry (BLAS may group a batched product differently, never more than a few
ulps); drive columns are copies or one elementwise function of the inputs and are compared exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import inverse_dynamics, mass_matrix
from dynid.pipeline.dynamics.regressor import (
    RegressorOptions,
    column_names,
    model_with_parameters,
    parameter_vector,
    read_parameters,
    regressor,
    regressor_chunks,
    write_parameters,
)
from dynid.pipeline.errors import DynidError, ParameterFileError
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel
from helpers.engines import ENGINES, use_engine
from helpers.errors import assert_one_line_error

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
EPS = np.finfo(float).eps
ALL_FRICTION = ("viscous", "coulomb", "offset")
FULL = RegressorOptions(friction=ALL_FRICTION, armature=True)
NONE = RegressorOptions(friction=(), armature=False)


@pytest.fixture(
    scope="module", params=["planar_2r.toml", "pr.toml", "articulated_3r.toml", "ur5.urdf", "panda.urdf"]
)
def model(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot(ROBOTS / request.param)


@pytest.fixture(autouse=True, params=ENGINES)
def engine(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Every test here runs on both regressor engines (compiled kernel, numpy recursion)."""
    use_engine(monkeypatch, request.param)
    return request.param


@pytest.fixture(scope="module")
def planar_2r() -> RobotModel:
    return load_robot(ROBOTS / "planar_2r.toml")


def _states(n: int, n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q, qd, qdd = rng.uniform(-2.0, 2.0, (3, n_samples, n))
    qd[::5, 0] = 0.0  # sgn(0) = tanh(0) = 0
    return q, qd, qdd


def _assert_same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    scale = max(float(np.abs(b).max()), 1.0)
    assert float(np.abs(a - b).max()) <= 8 * EPS * scale


def _with_all_drives(model: RobotModel) -> RobotModel:
    rng = np.random.default_rng(42)
    return model.with_drives(tuple(Drive(*row) for row in rng.uniform(0.1, 1.0, (model.n_dof, 4))))


# --- shapes and names ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("opts", "per_joint"),
    [
        (NONE, 0),
        (RegressorOptions(), 4),
        (RegressorOptions(friction=("viscous", "coulomb")), 3),
        (RegressorOptions(friction=("offset",), armature=False), 1),
        (FULL, 4),
    ],
)
def test_shapes(model: RobotModel, opts: RegressorOptions, per_joint: int) -> None:
    """(N·n, 10 n + k n) for k selected drive columns; names and parameter vector have length p."""
    n = model.n_dof
    p = 10 * n + per_joint * n
    q, qd, qdd = _states(n, 13, seed=0)
    assert regressor(model, q, qd, qdd, opts).shape == (13 * n, p)
    assert len(column_names(model, opts)) == p
    assert len(set(column_names(model, opts))) == p
    assert parameter_vector(model, opts).shape == (p,)
    assert regressor(model, q[0], qd[0], qdd[0], opts).shape == (n, p)


def test_column_names_written_out(planar_2r: RobotModel) -> None:
    """10 inertial names per joint in dynid's order, then the drive names joint-major."""
    inertial = [
        f"{j}.{p}"
        for j in ("joint1", "joint2")
        for p in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
    ]
    assert column_names(planar_2r, NONE) == tuple(inertial)
    assert column_names(planar_2r, RegressorOptions(friction=("viscous", "coulomb"))) == (
        *inertial,
        *("joint1.Ia", "joint1.Fv", "joint1.Fc", "joint2.Ia", "joint2.Fv", "joint2.Fc"),
    )
    # The default: armature, viscous, Coulomb and offset (`DEFAULT_FRICTION`), as the commands use.
    assert column_names(planar_2r, RegressorOptions()) == column_names(planar_2r, FULL)
    assert column_names(planar_2r, FULL)[20:] == (
        *("joint1.Ia", "joint1.Fv", "joint1.Fc", "joint1.Fo"),
        *("joint2.Ia", "joint2.Fv", "joint2.Fc", "joint2.Fo"),
    )
    # Drive columns come in the fixed order Ia, Fv, Fc, Fo whatever order the caller lists.
    shuffled = RegressorOptions(friction=("offset", "viscous"), armature=False)
    assert column_names(planar_2r, shuffled)[20:] == ("joint1.Fv", "joint1.Fo", "joint2.Fv", "joint2.Fo")


def test_options_are_canonical_and_validated() -> None:
    assert RegressorOptions(friction=("coulomb", "viscous")) == RegressorOptions(
        friction=("viscous", "coulomb")
    )
    assert RegressorOptions(friction=("viscous", "viscous")).friction == ("viscous",)
    with pytest.raises(ValueError, match="unknown friction"):
        RegressorOptions(friction=("stribeck",))
    for eps in (0.0, -0.1):
        with pytest.raises(ValueError, match="coulomb_eps must be positive"):
            RegressorOptions(coulomb_eps=eps)
    opts = RegressorOptions(friction=("offset", "coulomb"), coulomb_eps=0.02, armature=False)
    assert RegressorOptions.from_dict(json.loads(json.dumps(opts.to_dict()))) == opts


def test_default_options(planar_2r: RobotModel) -> None:
    q, qd, qdd = _states(2, 5, seed=1)
    np.testing.assert_array_equal(
        regressor(planar_2r, q, qd, qdd), regressor(planar_2r, q, qd, qdd, RegressorOptions())
    )


def test_mismatched_shapes_raise(planar_2r: RobotModel) -> None:
    q, qd, qdd = _states(2, 5, seed=2)
    with pytest.raises(ValueError, match=r"shape"):
        regressor(planar_2r, q, qd[:, :1], qdd)
    with pytest.raises(ValueError, match=r"shapes differ"):
        next(regressor_chunks(planar_2r, q, qd[:4], qdd, RegressorOptions()))


# --- rows, batching and chunking -----------------------------------------------------------


def test_one_sample_equals_its_rows_of_the_batch(model: RobotModel) -> None:
    """Row k·n + i is joint i at sample k: each sample alone gives the same n rows."""
    n = model.n_dof
    q, qd, qdd = _states(n, 9, seed=3)
    batch = regressor(model, q, qd, qdd, FULL)
    for k in range(9):
        _assert_same(regressor(model, q[k], qd[k], qdd[k], FULL), batch[k * n : (k + 1) * n])
        _assert_same(
            regressor(model, q[k : k + 1], qd[k : k + 1], qdd[k : k + 1], FULL), batch[k * n : (k + 1) * n]
        )


@pytest.mark.parametrize("chunk", [1, 7, 50, 64])
def test_chunked_equals_one_shot(model: RobotModel, chunk: int) -> None:
    """`regressor(chunk=…)` and the concatenated `regressor_chunks` blocks equal the one-shot result."""
    n = model.n_dof
    q, qd, qdd = _states(n, 50, seed=4)
    opts = RegressorOptions(friction=ALL_FRICTION, coulomb_eps=0.1)
    one_shot = regressor(model, q, qd, qdd, opts, chunk=4096)
    _assert_same(regressor(model, q, qd, qdd, opts, chunk=chunk), one_shot)
    blocks, covered = [], []
    for part, block in regressor_chunks(model, q, qd, qdd, opts, chunk=chunk):
        assert block.shape == ((part.stop - part.start) * n, one_shot.shape[1])
        blocks.append(block.copy())  # documented: the yielded array is reused
        covered.extend(range(part.start, part.stop))
    assert covered == list(range(50))
    _assert_same(np.concatenate(blocks), one_shot)


def test_inertial_rows_only_see_carried_bodies(model: RobotModel) -> None:
    """Joint i's torque does not depend on bodies it does not carry (serial chain: bodies j < i)."""
    n = model.n_dof
    assert list(model.parents) == list(range(-1, n - 1))  # the shipped robots are serial chains
    q, qd, qdd = _states(n, 20, seed=5)
    y = regressor(model, q, qd, qdd, NONE).reshape(20, n, n, 10)
    for i in range(n):
        assert np.all(y[:, i, :i] == 0.0)
        assert np.abs(y[:, i, i:]).max() > 0.0


# --- drive columns ---------------------------------------------------------------------------


def _drive_block(model: RobotModel, opts: RegressorOptions, q, qd, qdd) -> np.ndarray:
    """The drive part of Y as (N, n rows, n joints, k columns)."""
    n = model.n_dof
    y = regressor(model, q, qd, qdd, opts)
    return y[:, 10 * n :].reshape(q.shape[0], n, n, len(opts.drive_columns))


@pytest.mark.parametrize("coulomb_eps", [None, 0.05])
def test_drive_columns_are_the_signals(model: RobotModel, coulomb_eps: float | None) -> None:
    """Ia → q̈_i, Fv → q̇_i, Fc → sgn(q̇_i) or tanh(q̇_i/ε), Fo → 1, on joint i's row only."""
    n = model.n_dof
    q, qd, qdd = _states(n, 30, seed=6)
    opts = RegressorOptions(friction=ALL_FRICTION, coulomb_eps=coulomb_eps, armature=True)
    block = _drive_block(model, opts, q, qd, qdd)
    coulomb = np.sign(qd) if coulomb_eps is None else np.tanh(qd / coulomb_eps)
    signals = {"Ia": qdd, "Fv": qd, "Fc": coulomb, "Fo": np.ones_like(qd)}
    assert opts.drive_columns == ("Ia", "Fv", "Fc", "Fo")
    for c, name in enumerate(opts.drive_columns):
        for i in range(n):
            np.testing.assert_array_equal(block[:, i, i, c], signals[name][:, i], err_msg=name)
            others = np.delete(block[:, i, :, c], i, axis=1)
            assert np.all(others == 0.0), f"{name} column of another joint on joint {i}'s row"


@pytest.mark.parametrize(
    ("friction", "coulomb_eps", "armature"),
    [
        (("viscous", "coulomb"), None, True),
        (("coulomb",), 0.05, False),
        (("offset",), None, True),
        (ALL_FRICTION, 0.2, True),
    ],
)
def test_regressor_times_parameters_with_drive_options(
    model: RobotModel, friction: tuple[str, ...], coulomb_eps: float | None, armature: bool
) -> None:
    """Y π = τ where τ includes exactly the drive terms the options select (the others zeroed)."""
    selected = {
        "viscous": "viscous" in friction,
        "coulomb": "coulomb" in friction,
        "offset": "offset" in friction,
    }
    rng = np.random.default_rng(7)
    drives = tuple(
        Drive(
            armature=float(rng.uniform(0.1, 1.0)) if armature else 0.0,
            viscous=float(rng.uniform(0.1, 1.0)) if selected["viscous"] else 0.0,
            coulomb=float(rng.uniform(0.1, 1.0)) if selected["coulomb"] else 0.0,
            offset=float(rng.uniform(-1.0, 1.0)) if selected["offset"] else 0.0,
        )
        for _ in range(model.n_dof)
    )
    m = model.with_drives(drives)
    opts = RegressorOptions(friction=friction, coulomb_eps=coulomb_eps, armature=armature)
    q, qd, qdd = _states(m.n_dof, 40, seed=8)
    y = regressor(m, q, qd, qdd, opts)
    pi = parameter_vector(m, opts)
    tau = inverse_dynamics(m, q, qd, qdd, coulomb_eps=coulomb_eps).ravel()
    tol = 1e3 * EPS * (np.abs(y) @ np.abs(pi))
    assert np.all(np.abs(y @ pi - tau) <= tol)


def test_armature_column_matches_mass_matrix_diagonal(planar_2r: RobotModel) -> None:
    """The Ia column times I_a is exactly what `mass_matrix(armature=True)` adds to B q̈."""
    m = _with_all_drives(planar_2r)
    q, qd, qdd = _states(2, 10, seed=9)
    opts = RegressorOptions(friction=(), armature=True)
    y = regressor(m, q, qd, qdd, opts)
    ia = y[:, 20:] @ m.drive_array()[:, 0]
    added = np.einsum(
        "nij,nj->ni", mass_matrix(m, q, armature=True) - mass_matrix(m, q, armature=False), qdd
    ).ravel()
    _assert_same(ia, added)


# --- named parameters --------------------------------------------------------------------------


def test_parameter_vector_is_the_models_values(planar_2r: RobotModel) -> None:
    m = _with_all_drives(planar_2r)
    names = column_names(m, FULL)
    pi = parameter_vector(m, FULL)
    d = m.drive_array()
    for i, joint in enumerate(m.joint_names):
        np.testing.assert_array_equal(pi[10 * i : 10 * i + 10], m.inertials[i])
        for k, suffix in enumerate(("Ia", "Fv", "Fc", "Fo")):
            assert pi[names.index(f"{joint}.{suffix}")] == d[i, k]


def test_model_with_parameters_sets_exactly_the_named_values(model: RobotModel) -> None:
    names = column_names(model, FULL)
    original = parameter_vector(model, FULL).copy()
    values = np.random.default_rng(10).uniform(0.1, 2.0, len(names))
    updated = model_with_parameters(model, names, values)
    np.testing.assert_array_equal(parameter_vector(updated, FULL), values)
    assert updated.joints == model.joints
    np.testing.assert_array_equal(updated.gravity, model.gravity)
    # A partial update leaves the other parameters alone.
    first = model.joint_names[0]
    partial = model_with_parameters(model, [f"{first}.m", f"{first}.Fv"], np.array([7.5, 0.25]))
    expected = original.copy()
    expected[names.index(f"{first}.m")] = 7.5
    expected[names.index(f"{first}.Fv")] = 0.25
    np.testing.assert_array_equal(parameter_vector(partial, FULL), expected)
    # The input model is left unchanged.
    np.testing.assert_array_equal(parameter_vector(model, FULL), original)


@pytest.mark.parametrize("bad", ["joint9.m", "joint1.mass", "joint1", "m", "joint1.Fk"])
def test_model_with_parameters_rejects_unknown_names(planar_2r: RobotModel, bad: str) -> None:
    with pytest.raises(ParameterFileError, match=f"'{bad}' is not a parameter of robot 'planar_2r'"):
        model_with_parameters(planar_2r, [bad], np.array([1.0]))


def test_model_with_parameters_rejects_length_mismatch(planar_2r: RobotModel) -> None:
    with pytest.raises(ParameterFileError, match="2 names but 3 values"):
        model_with_parameters(planar_2r, ["joint1.m", "joint2.m"], np.array([1.0, 2.0, 3.0]))


def test_write_read_round_trip(model: RobotModel, tmp_path: Path) -> None:
    """All parameters written and read back bit for bit, and rebuilding the model reproduces it."""
    m = _with_all_drives(model)
    path = tmp_path / "params.json"
    write_parameters(path, m)
    data = json.loads(path.read_text(encoding="utf-8"))
    assert data["format"] == "dynid-parameters"
    assert data["robot"] == m.name
    read = read_parameters(path)
    pi = dict(zip(column_names(m, FULL), parameter_vector(m, FULL), strict=True))
    assert read == pi
    rebuilt = model_with_parameters(model, list(read), np.array(list(read.values())))
    np.testing.assert_array_equal(rebuilt.inertials, m.inertials)
    np.testing.assert_array_equal(rebuilt.drive_array(), m.drive_array())


def test_write_selected_names_and_read_plain_object(planar_2r: RobotModel, tmp_path: Path) -> None:
    path = tmp_path / "prior.json"
    write_parameters(path, planar_2r, ("joint2.m", "joint2.Fc"), np.array([2.75, 0.125]))
    assert read_parameters(path) == {"joint2.m": 2.75, "joint2.Fc": 0.125}
    plain = tmp_path / "plain.json"
    plain.write_text('{"joint1.Fv": 1, "joint1.Izz": 0.5e-1}', encoding="utf-8")
    assert read_parameters(plain) == {"joint1.Fv": 1.0, "joint1.Izz": 0.05}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ("", "not valid JSON"),
        ("[1, 2, 3]", "expected an object of name: value pairs"),
        ('{"parameters": [1, 2]}', "expected an object of name: value pairs"),
        ('{"parameters": {"joint1.m": "4.0"}}', "parameter 'joint1.m' is not a finite number"),
        ('{"parameters": {"joint1.m": true}}', "parameter 'joint1.m' is not a finite number"),
        ('{"parameters": {"joint1.m": null}}', "parameter 'joint1.m' is not a finite number"),
        ('{"parameters": {"joint1.m": NaN}}', "parameter 'joint1.m' is not a finite number"),
        ('{"parameters": {"joint1.m": Infinity}}', "parameter 'joint1.m' is not a finite number"),
    ],
)
def test_bad_parameter_files(tmp_path: Path, content: str, message: str) -> None:
    """One ParameterFileError per defect; a single line that starts with the file's path."""
    path = tmp_path / "bad.json"
    path.write_text(content, encoding="utf-8")
    assert_one_line_error(read_parameters, path, message, ParameterFileError)


def test_bad_parameter_file_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ParameterFileError, match="not valid JSON"):
        read_parameters(path)


def test_missing_parameter_file(tmp_path: Path) -> None:
    path = tmp_path / "absent.json"
    with pytest.raises(ParameterFileError, match="no such file") as info:
        read_parameters(path)
    assert str(info.value).startswith(str(path))


def test_parameter_path_is_a_folder(tmp_path: Path) -> None:
    """A folder given as the parameter file is bad input: a DynidError, not an OSError traceback."""
    with pytest.raises(DynidError) as info:
        read_parameters(tmp_path)
    assert isinstance(info.value, ParameterFileError)
    assert str(info.value).startswith(str(tmp_path))


def test_one_friction_default_for_library_and_commands() -> None:
    """The --friction default of the commands is `DEFAULT_FRICTION`, as is `RegressorOptions()`."""
    from dynid.cli.options import regressor_options_from
    from dynid.pipeline.dynamics.regressor import DEFAULT_FRICTION

    assert RegressorOptions().friction == DEFAULT_FRICTION == ("viscous", "coulomb", "offset")
    given = regressor_options_from({"friction": (), "coulomb": "sign", "armature": True})
    assert given == RegressorOptions()
