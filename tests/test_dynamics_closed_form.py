"""dynid against textbook closed forms of three small arms.

The arms and their coefficient notation are those of A. De Luca, "Modello dinamico dei robot"
(Robotica 2 lecture slides, Sapienza University of Rome), which follow Siciliano et al.,
"Robotics: Modelling, Planning and Control" (Springer 2009), Ch. 7.

- The planar 2R in a vertical plane (Siciliano et al. Sec. 7.3.2, without motors): dynid's
  regressor reduced to the dynamic coefficients a1…a5 equals the closed-form 2×5 matrix
  Y(q, q̇, q̈), and the coefficients computed from the robot's parameters equal their expressions.
- The PR arm: B(q) = [[b11, b12(q2)], [b12(q2), b22]] by numerical dependence, plus its closed
  form derived below.
- The articulated 3R arm: B(q) = [[b11(q2, q3), 0, 0], [0, b22(q3), b23(q3)], [0, b23(q3), b33]].
- B is constant, hence c ≡ 0 (every Christoffel symbol is a derivative of B; Siciliano et al.
  Sec. 7.1.3), when the last link's COM lies on its joint axis (d = 0 in the PR, d2 = 0 in
  the 2R).

Every number of the oracles is read from the robot's TOML with `tomllib` (not through dynid's
loader); the geometric assumptions each derivation rests on are asserted first, so an edited
robot file fails loudly instead of being compared with the wrong formula.

Tolerances: the closed forms and dynid evaluate the same smooth expressions in float64 with a
few dozen operations, so they agree to ~1e-15 relative; the tests allow 1e-12 relative to the
largest magnitude compared (any modelling error, a wrong lever arm or sign, is ≥ 1e-3).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import (
    coriolis_vector,
    gravity_vector,
    inverse_dynamics,
    mass_matrix,
)
from dynid.pipeline.dynamics.regressor import (
    RegressorOptions,
    column_names,
    model_with_parameters,
    parameter_vector,
    regressor,
)
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import INERTIAL_NAMES, RobotModel
from helpers.robots import pr_toml

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
RTOL = 1e-12


def _toml(name: str) -> dict:
    return tomllib.loads((ROBOTS / name).read_text(encoding="utf-8"))


def _assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float = RTOL) -> None:
    scale = max(float(np.abs(expected).max()), float(np.abs(actual).max()))
    err = float(np.abs(np.asarray(actual) - np.asarray(expected)).max())
    assert err <= rtol * scale, f"max error {err:.3e} > {rtol:g} × {scale:.3e}"


def _random_states(n: int, n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, (n_samples, n)),
        rng.uniform(-3.0, 3.0, (n_samples, n)),
        rng.uniform(-10.0, 10.0, (n_samples, n)),
    )


# --- planar 2R ------------------------------------------------------------------------------


def _planar_2r_geometry() -> dict[str, float]:
    """ℓ1, d1, d2, g0, masses, Izz about the COMs and drives, from planar_2r.toml.

    Frames (checked here): modified DH with α = θ = d = 0 for both joints, so all axes are the
    base z and DH frame i has x_i along link i; a of joint 2 is ℓ1 (modified DH: a_{i-1} comes
    before joint i). The COMs are [d_i, 0, 0] in frame i. Gravity is (0, −g0, 0): q1 is link 1's
    angle from the horizontal x axis and U rises with y: U_i = m_i g0 y_ci, hence the c1 and
    c12 of the gravity torques (Siciliano et al. 2009, Sec. 7.3.2).
    """
    data = _toml("planar_2r.toml")
    j1, j2 = data["joint"]
    assert data["convention"] == "modified"
    for j in (j1, j2):
        assert j["type"] == "revolute"
        assert j["alpha"] == j["theta"] == j["d"] == 0.0
        assert j["com"][1] == j["com"][2] == 0.0
    assert j1["a"] == 0.0
    gx, gy, gz = data["gravity"]
    assert gx == gz == 0.0
    assert gy < 0.0
    # inertia = [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] about the COM, in frame i
    return {
        "l1": j2["a"],
        "d1": j1["com"][0],
        "d2": j2["com"][0],
        "g0": -gy,
        "m1": j1["mass"],
        "m2": j2["mass"],
        "I1zz": j1["inertia"][5],
        "I2zz": j2["inertia"][5],
        "Ia1": j1["rotor_inertia"] * j1["gear_ratio"] ** 2,
        "Ia2": j2["rotor_inertia"] * j2["gear_ratio"] ** 2,
        "Fv1": j1["viscous"],
        "Fv2": j2["viscous"],
        "Fc1": j1["coulomb"],
        "Fc2": j2["coulomb"],
    }


def y_2r_closed_form(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The 2R's closed-form regressor, shape (N, 2, 5), columns a1…a5.

    Row 1: [q̈1, c2(2q̈1 + q̈2) − s2(q̇2² + 2q̇1q̇2), q̈2, c1, c12]
    Row 2: [0,  c2 q̈1 + s2 q̇1²,                  q̈1 + q̈2, 0, c12]

    De Luca's slides print row 2, column 3 as "q̈2", a typo (like "I3zz" in their a3): row 1
    gives b12 = a3 + a2 c2, and B's symmetry requires the same b21 in row 2, i.e. a3 (q̈1 + q̈2).
    """
    c1, c2, s2 = np.cos(q[:, 0]), np.cos(q[:, 1]), np.sin(q[:, 1])
    c12 = np.cos(q[:, 0] + q[:, 1])
    zero = np.zeros_like(c1)
    row1 = [
        qdd[:, 0],
        c2 * (2 * qdd[:, 0] + qdd[:, 1]) - s2 * (qd[:, 1] ** 2 + 2 * qd[:, 0] * qd[:, 1]),
        qdd[:, 1],
        c1,
        c12,
    ]
    row2 = [zero, c2 * qdd[:, 0] + s2 * qd[:, 0] ** 2, qdd[:, 0] + qdd[:, 1], zero, c12]
    return np.stack([np.stack(row1, axis=1), np.stack(row2, axis=1)], axis=1)


def _reduction_2r(names: tuple[str, ...], geo: dict[str, float]) -> np.ndarray:
    """The linear map Ψ (5, 20) from dynid's 20 standard parameters to a1…a5.

    dynid's parameters are about the frame origins: Izz_i = I_i,zz + m_i d_i² and mx_i = m_i d_i.
    Substituting in the 2R's coefficients:

        a1 = Izz_1 + Izz_2 + ℓ1² m_2      a2 = ℓ1 mx_2      a3 = Izz_2
        a4 = g0 (mx_1 + ℓ1 m_2)            a5 = g0 mx_2

    (my_i = 0 when the COMs lie on the links' axes, as the closed form assumes; their columns are
    checked separately.)
    """
    l1, g0 = geo["l1"], geo["g0"]
    psi = np.zeros((5, len(names)))
    entries = {
        (0, "joint1.Izz"): 1.0,
        (0, "joint2.Izz"): 1.0,
        (0, "joint2.m"): l1**2,
        (1, "joint2.mx"): l1,
        (2, "joint2.Izz"): 1.0,
        (3, "joint1.mx"): g0,
        (3, "joint2.m"): g0 * l1,
        (4, "joint2.mx"): g0,
    }
    for (row, name), value in entries.items():
        psi[row, names.index(name)] = value
    return psi


@pytest.fixture(scope="module")
def planar_2r() -> RobotModel:
    return load_robot(ROBOTS / "planar_2r.toml")


def test_2r_regressor_reduces_to_the_closed_form(planar_2r: RobotModel) -> None:
    """Column by column: dynid's Y = Y_2r Ψ, and the m·c_y columns are the m·c_x ones turned by 90°.

    The closed form's parametrization drops my_i (COM on the link axis). With my_i ≠ 0 the COM angle is
    shifted: mx cos φ − my sin φ = mx cos φ + my cos(φ + π/2), so the my_2 column is the mx_2 column
    (ℓ1 a2-column + g0 a5-column) at q2 + π/2, and the my_1 column the mx_1 column (g0 a4-column)
    at q1 + π/2. The other 12 inertial columns (mz, Ixx, Ixy, Ixz, Iyy, Iyz of both links and m_1)
    cannot act on a planar arm with vertical-plane gravity: they must be exactly 0.
    """
    geo = _planar_2r_geometry()
    opts = RegressorOptions(friction=("viscous", "coulomb"), armature=True)
    names = column_names(planar_2r, opts)
    q, qd, qdd = _random_states(2, 500, seed=0)
    y = regressor(planar_2r, q, qd, qdd, opts).reshape(500, 2, -1)

    psi = _reduction_2r(names, geo)
    y_closed = y_2r_closed_form(q, qd, qdd)
    expected = np.einsum("nra,ap->nrp", y_closed, psi)
    quarter = np.array([np.pi / 2, 0.0])
    expected[:, :, names.index("joint1.my")] = geo["g0"] * y_2r_closed_form(q + quarter, qd, qdd)[:, :, 3]
    shifted = y_2r_closed_form(q + quarter[::-1], qd, qdd)
    expected[:, :, names.index("joint2.my")] = geo["l1"] * shifted[:, :, 1] + geo["g0"] * shifted[:, :, 4]
    # Drive columns: I_a q̈_i, F_v q̇_i, F_c sgn(q̇_i), each on its own joint's row only.
    for i, joint in enumerate(("joint1", "joint2")):
        for suffix, signal in (("Ia", qdd), ("Fv", qd), ("Fc", np.sign(qd))):
            expected[:, i, names.index(f"{joint}.{suffix}")] = signal[:, i]

    _assert_close(y, expected)
    zero_names = [
        f"joint{i}.{p}" for i in (1, 2) for p in INERTIAL_NAMES if p not in ("m", "mx", "my", "Izz")
    ]
    zero_names.append("joint1.m")
    for name in zero_names:
        assert np.all(y[:, :, names.index(name)] == 0.0), name


def test_2r_coefficients_equal_their_closed_form_expressions(planar_2r: RobotModel) -> None:
    """Ψ π (π: dynid's parameters loaded from the TOML) = the 2R's a1…a5 from the TOML's numbers.

    a1 = I1zz + m1 d1² + I2zz + m2 d2² + m2 ℓ1², a2 = m2 ℓ1 d2, a3 = I2zz + m2 d2² (De Luca's
    "I3zz" is a typo: the 2R has no link 3), a4 = g0 (m1 d1 + m2 ℓ1), a5 = g0 m2 d2, with the
    inertias about the COMs.
    """
    g = _planar_2r_geometry()
    opts = RegressorOptions(friction=(), armature=False)
    a = _reduction_2r(column_names(planar_2r, opts), g) @ parameter_vector(planar_2r, opts)
    expected = [
        g["I1zz"] + g["m1"] * g["d1"] ** 2 + g["I2zz"] + g["m2"] * g["d2"] ** 2 + g["m2"] * g["l1"] ** 2,
        g["m2"] * g["l1"] * g["d2"],
        g["I2zz"] + g["m2"] * g["d2"] ** 2,
        g["g0"] * (g["m1"] * g["d1"] + g["m2"] * g["l1"]),
        g["g0"] * g["m2"] * g["d2"],
    ]
    np.testing.assert_allclose(a, expected, rtol=RTOL)
    # The closed form's assumption my_i = 0 holds for this robot, so Y_2r a is the whole model.
    names = column_names(planar_2r, opts)
    pi = parameter_vector(planar_2r, opts)
    assert pi[names.index("joint1.my")] == pi[names.index("joint2.my")] == 0.0


def test_2r_inverse_dynamics_is_the_closed_form_model(planar_2r: RobotModel) -> None:
    """τ = Y_2r(q, q̇, q̈) a + I_a q̈ + F_v q̇ + F_c sgn(q̇), all numbers from the TOML."""
    g = _planar_2r_geometry()
    a = np.array(
        [
            g["I1zz"] + g["m1"] * g["d1"] ** 2 + g["I2zz"] + g["m2"] * g["d2"] ** 2 + g["m2"] * g["l1"] ** 2,
            g["m2"] * g["l1"] * g["d2"],
            g["I2zz"] + g["m2"] * g["d2"] ** 2,
            g["g0"] * (g["m1"] * g["d1"] + g["m2"] * g["l1"]),
            g["g0"] * g["m2"] * g["d2"],
        ]
    )
    q, qd, qdd = _random_states(2, 500, seed=1)
    rigid = y_2r_closed_form(q, qd, qdd) @ a
    _assert_close(inverse_dynamics(planar_2r, q, qd, qdd, drives=False), rigid)
    drives = (
        np.array([g["Ia1"], g["Ia2"]]) * qdd
        + np.array([g["Fv1"], g["Fv2"]]) * qd
        + np.array([g["Fc1"], g["Fc2"]]) * np.sign(qd)
    )
    _assert_close(inverse_dynamics(planar_2r, q, qd, qdd), rigid + drives)


# --- B(q) structure by numerical dependence --------------------------------------------------


def _dependence(model: RobotModel, n_base: int, n_moves: int, seed: int) -> np.ndarray:
    """changed[k, i, j]: does b_ij change when only q_k changes? Also asserts B is symmetric.

    For n_base random configurations, q_k is moved to n_moves other random values; an entry
    "changes" if it moves by more than 1e-6 max|B|, and "stays" if it moves by at most 1e-12 max|B|
    (float rounding of the same expression). An entry in between fails the test: it would be a
    dependence too weak to classify.
    """
    rng = np.random.default_rng(seed)
    n = model.n_dof
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    base = rng.uniform(lower, upper, (n_base, n))
    b0 = mass_matrix(model, base)
    scale = float(np.abs(b0).max())
    _assert_close(b0, np.swapaxes(b0, 1, 2))
    changed = np.zeros((n, n, n), dtype=bool)
    for k in range(n):
        moved = np.repeat(base, n_moves, axis=0)
        moved[:, k] = rng.uniform(lower[k], upper[k], n_base * n_moves)
        delta = np.abs(mass_matrix(model, moved) - np.repeat(b0, n_moves, axis=0)).max(axis=0)
        unclear = (delta > 1e-12 * scale) & (delta <= 1e-6 * scale)
        assert not unclear.any(), f"q{k + 1}: weak dependence {delta[unclear]}"
        changed[k] = delta > 1e-6 * scale
    return changed


def test_pr_mass_matrix_structure() -> None:
    """PR: b11 constant, b12 = b21 depends on q2 only, b22 constant (vary one joint at a time)."""
    model = load_robot(ROBOTS / "pr.toml")
    changed = _dependence(model, n_base=20, n_moves=10, seed=2)
    np.testing.assert_array_equal(changed[0], np.zeros((2, 2), bool))  # nothing depends on the rail q1
    np.testing.assert_array_equal(changed[1], [[False, True], [True, False]])


def test_pr_closed_form() -> None:
    """B, c, g of the PR arm from its geometry (derived here from pr.toml's frames).

    Base: z along the rail, x up, gravity (−g0, 0, 0). Modified DH joint 2 has α = −90°, so
    z2 = base y and x2 = (cos q2, 0, −sin q2) in the base: the arm's COM is at
    q1 z + d (c2, 0, −s2) and moves with v = (−d s2 q̇2, 0, q̇1 − d c2 q̇2), ω = q̇2 y. Hence

        T = ½ (m1 + m2) q̇1² − m2 d c2 q̇1 q̇2 + ½ (I2zz + m2 d²) q̇2²,   U = m2 g0 d c2,
        b11 = m1 + m2,  b12 = −m2 d c2,  b22 = I2zz + m2 d²,
        c = (m2 d s2 q̇2², 0)  (Christoffel: only ∂b12/∂q2 = m2 d s2 is non-zero),
        g = (0, −m2 g0 d s2),

    plus the armature on B's diagonal and F_v q̇ + F_c sgn(q̇) in τ.
    """
    data, rail, arm = pr_toml()
    assert arm["com"][1] == arm["com"][2] == 0.0
    gx, gy, gz = data["gravity"]
    assert gy == gz == 0.0
    m1, m2, d, izz, g0 = rail["mass"], arm["mass"], arm["com"][0], arm["inertia"][5], -gx
    ia = np.array([rail["armature"], arm["rotor_inertia"] * arm["gear_ratio"] ** 2])
    fv, fc = np.array([rail["viscous"], arm["viscous"]]), np.array([rail["coulomb"], arm["coulomb"]])

    model = load_robot(ROBOTS / "pr.toml")
    q, qd, qdd = _random_states(2, 300, seed=3)
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    b = np.empty((300, 2, 2))
    b[:, 0, 0] = m1 + m2
    b[:, 0, 1] = b[:, 1, 0] = -m2 * d * c2
    b[:, 1, 1] = izz + m2 * d**2
    c = np.stack([m2 * d * s2 * qd[:, 1] ** 2, np.zeros(300)], axis=1)
    grav = np.stack([np.zeros(300), -m2 * g0 * d * s2], axis=1)

    _assert_close(mass_matrix(model, q, armature=False), b)
    # The default is the matrix inverse_dynamics multiplies q̈ by: links plus rotor inertia.
    _assert_close(mass_matrix(model, q), b + np.diag(ia))
    _assert_close(mass_matrix(model, q, armature=True), b + np.diag(ia))
    _assert_close(coriolis_vector(model, q, qd), c)
    _assert_close(gravity_vector(model, q), grav)
    tau = np.einsum("nij,nj->ni", b + np.diag(ia), qdd) + c + grav + fv * qd + fc * np.sign(qd)
    _assert_close(inverse_dynamics(model, q, qd, qdd), tau)


def test_articulated_3r_mass_matrix_structure() -> None:
    """3R: b12 = b13 = 0, b11(q2, q3), b22(q3), b23(q3), b33 constant; nothing depends on q1."""
    model = load_robot(ROBOTS / "articulated_3r.toml")
    q = np.random.default_rng(4).uniform(model.limit_array("lower"), model.limit_array("upper"), (200, 3))
    b = mass_matrix(model, q)
    scale = float(np.abs(b).max())
    assert np.abs(b[:, 0, 1:]).max() <= RTOL * scale
    assert np.abs(b[:, 1:, 0]).max() <= RTOL * scale

    changed = _dependence(model, n_base=20, n_moves=10, seed=5)
    none = np.zeros((3, 3), bool)
    np.testing.assert_array_equal(changed[0], none)
    only_b11 = none.copy()
    only_b11[0, 0] = True
    np.testing.assert_array_equal(changed[1], only_b11)
    q3_entries = np.array([[True, False, False], [False, True, True], [False, True, False]])
    np.testing.assert_array_equal(changed[2], q3_entries)


@pytest.mark.parametrize(
    ("robot", "centered"),
    [("pr.toml", ("arm.mx",)), ("planar_2r.toml", ("joint2.mx", "joint2.my"))],
)
def test_com_on_the_joint_axis_makes_b_constant_and_c_zero(robot: str, centered: tuple[str, ...]) -> None:
    """With d = 0 (PR) or d2 = 0 (2R) B is constant, so c ≡ 0 (c is made of B's derivatives).

    Moving the last link's COM onto its joint axis sets its first moments m·c to 0 (its inertia
    about the origin is then any value; it stays constant). B at random states must then equal B
    at q = 0 and c must vanish (to rounding: 1e-12 relative to the unmodified c).
    """
    model = load_robot(ROBOTS / robot)
    centered_model = model_with_parameters(model, list(centered), np.zeros(len(centered)))
    q, qd, _ = _random_states(model.n_dof, 200, seed=6)
    b = mass_matrix(centered_model, q)
    _assert_close(b, np.broadcast_to(mass_matrix(centered_model, np.zeros(model.n_dof)), b.shape))
    c_scale = float(np.abs(coriolis_vector(model, q, qd)).max())
    assert c_scale > 0.1  # the original arm does have Coriolis and centrifugal torques
    assert np.abs(coriolis_vector(centered_model, q, qd)).max() <= RTOL * c_scale
