"""Lagrangian identities of dynid's dynamics, with energies computed by code of this file only.

Robots: the articulated 3R and the PR arms (DH TOML) and the UR5 and Panda (URDF). Their kinematics
here is this file's own: the TOML numbers are read with `tomllib` and composed with the textbook
DH / modified-DH products, the URDFs are parsed with `xml.etree` and composed link by link,
*every* link with an inertial taking part (the Panda's hand, which dynid merges into link 7,
is a separate body here). Nothing of dynid's loaders or kinematics is used for the oracles.

Identities checked, at random states inside the joint limits:

1. B(q) is the Hessian in q̇ of the kinetic energy T = Σ ½ m |v_c|² + ½ ωᵀ I_c ω, with v_c and
   ω from finite differences of the poses along q(t) = q + t q̇ (ω from Ṙ Rᵀ).
2. g(q) is the gradient of the potential energy U = −Σ m gᵀ p_c.
3. The Coriolis matrix built from the Christoffel symbols of B (derivatives of dynid's B by
   finite differences) reproduces dynid's c(q, q̇).
4. q̇ᵀ (Ḃ − 2C) q̇ = 0, i.e. q̇ᵀ Ḃ q̇ = 2 q̇ᵀ c with dynid's own c (RNEA) and Ḃ by finite
   differences of B along q̇. (With C built from B's Christoffel symbols the skew-symmetry of
   Ḃ − 2C holds algebraically for any symmetric array of derivatives, so that form could not
   fail; the form with RNEA's c can.)
5. Y(q, q̇, q̈)·π equals inverse dynamics (with drives, both Coulomb models, offsets).
6. forward_dynamics inverts inverse_dynamics (full (B + B_m) solve).

Finite differences and their tolerances
---------------------------------------
All derivatives use the fourth-order central stencil

    f'(0) ≈ [f(−2h) − 8 f(−h) + 8 f(h) − f(2h)] / (12 h),

whose truncation error is h⁴ |f⁽⁵⁾| / 30 and whose rounding error is at most
(1 + 8 + 8 + 1)/12 · ε |f| / h = 1.5 ε |f| / h (ε = 2.2e-16, |f| the largest value sampled).
With h = 1e-3 both terms are ~1e-13 relative. Bounds of |f⁽⁵⁾| per case:

- positions along q + t q̇: a product of rotations exp(t q̇_i [a_i]×) applied to offsets, so
  ‖p⁽⁵⁾‖ ≤ L Ω⁵ with Ω = Σ|q̇_i| and L the sum of all offset lengths (joint origins, COM
  offsets, plus |q| + 5|q̇|/Ω per prismatic joint); ‖R⁽⁵⁾‖ ≤ Ω⁵ for the rotations;
- U along one joint q_k: a trigonometric polynomial of degree 1 in a revolute q_k (linear in a
  prismatic one), so |U⁽⁵⁾| ≤ Σ m |g| L;
- an entry of B along a line q + s u with Σ|u_i| = 1: B = Σ Jᵀ M J has each rotation at most
  twice, so b(s) is an entire function of exponential type ≤ 2, and Bernstein's inequality gives
  |b⁽⁵⁾| ≤ 2⁵ sup|b| ≤ 2⁵ B_sup, with B_sup = M L² + Σ trace I_c ≥ every |b_ij| (M the total
  mass). A prismatic coordinate adds factors polynomial of degree ≤ 2 (|b⁽⁵⁾| = 0 along it
  alone); for mixed directions the bound is used with L including the joint's travel, which
  makes B_sup cover the traversed range (an extension, not a theorem: the observed errors stay
  ≥ 10³ below the tolerance there too).

Each assertion's tolerance is 10× the bound propagated from these (the factor 10 covers the
few float operations of the energy sums); the observed errors are far below.
"""

from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import (
    coriolis_vector,
    forward_dynamics,
    gravity_vector,
    inverse_dynamics,
    mass_matrix,
)
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector, regressor
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
EPS = np.finfo(float).eps
H = 1e-3
STENCIL = ((-2.0, 1.0 / 12.0), (-1.0, -8.0 / 12.0), (1.0, 8.0 / 12.0), (2.0, -1.0 / 12.0))
SAFETY = 10.0


def _stencil_error(f5_bound: float, f_bound: float, h: float = H) -> float:
    """Truncation + rounding bound of the 4th-order central difference (see module docstring)."""
    return f5_bound * h**4 / 30.0 + 1.5 * EPS * f_bound / h


# --- own rigid-body kinematics -------------------------------------------------------------------


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (M, 3, 3) about a unit axis: R = 1 + sin θ K + (1 − cos θ) K² (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _homogeneous(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    out = np.zeros((*rot.shape[:-2], 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = pos
    out[..., 3, 3] = 1.0
    return out


X, Z = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Body:
    """One rigid body: mass, COM and inertia about the COM, both in the body's own frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Mechanism:
    """An independent description of a robot for energy computations.

    poses(q) maps joint positions (M, n), in dynid's joint order, to one (M, 4, 4) pose per body.
    lever bounds the offset lengths (see the module docstring); gravity is in the base frame.
    """

    bodies: list[Body]
    poses: Callable[[np.ndarray], list[np.ndarray]]
    gravity: np.ndarray
    lever: float

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))

    @property
    def total_inertia(self) -> float:
        return float(sum(np.trace(b.inertia) for b in self.bodies))


def _dh_mechanism(path: Path, joint_names: tuple[str, ...]) -> Mechanism:
    """Body poses from the TOML's DH table, composed by hand.

    Standard DH: A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i); modified (Craig):
    A_i = Rx(α_{i-1}) Tx(a_{i-1}) Rz(θ_i) Tz(d_i); the joint variable adds to θ_i or d_i.

    Link i's COM and inertia are given in DH frame i = A_1 ⋯ A_i (both conventions).
    """
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    rows = data["joint"]
    assert (
        tuple(r.get("name", f"joint{i + 1}") for i, r in enumerate(rows)) == joint_names
    )  # DH default names
    modified = data["convention"] == "modified"

    def angle(row: dict, key: str) -> float:
        return float(row[key]) if key in row else np.radians(row[f"{key}_deg"])

    def rz_tz(theta: np.ndarray, d: np.ndarray) -> np.ndarray:
        return _homogeneous(_rot(Z, theta), d[:, None] * Z)

    def rx_tx(alpha: float, a: float, m: int) -> np.ndarray:
        return np.broadcast_to(_homogeneous(_rot(X, np.array([alpha]))[0], a * X), (m, 4, 4))

    def poses(q: np.ndarray) -> list[np.ndarray]:
        out, pose = [], np.broadcast_to(np.eye(4), (q.shape[0], 4, 4))
        for i, row in enumerate(rows):
            theta = angle(row, "theta") + (q[:, i] if row["type"] == "revolute" else 0.0)
            d = row["d"] + (q[:, i] if row["type"] == "prismatic" else 0.0)
            theta, d = np.broadcast_to(theta, q.shape[:1]), np.broadcast_to(d, q.shape[:1])
            fixed = rx_tx(angle(row, "alpha"), row["a"], q.shape[0])
            pose = pose @ (fixed @ rz_tz(theta, d) if modified else rz_tz(theta, d) @ fixed)
            out.append(pose)
        return out

    bodies = []
    for row in rows:
        ixx, ixy, ixz, iyy, iyz, izz = row["inertia"]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        bodies.append(Body(float(row["mass"]), np.array(row["com"], dtype=float), inertia))
    travel = sum(
        max(abs(r.get("lower", 1.0)), abs(r.get("upper", 1.0))) + 5.0
        for r in rows
        if r["type"] == "prismatic"
    )
    lever = sum(abs(r["a"]) + abs(r["d"]) for r in rows) + max(np.linalg.norm(b.com) for b in bodies) + travel
    return Mechanism(bodies, poses, np.array(data["gravity"], dtype=float), float(lever))


def _rpy(values: str | None) -> np.ndarray:
    roll, pitch, yaw = (float(v) for v in (values or "0 0 0").split())
    return (
        _rot(Z, np.array([yaw]))[0]
        @ _rot(np.array([0.0, 1.0, 0.0]), np.array([pitch]))[0]
        @ _rot(X, np.array([roll]))[0]
    )


def _origin(element: ET.Element | None) -> np.ndarray:
    if element is None:
        return np.eye(4)
    xyz = np.array([float(v) for v in (element.get("xyz") or "0 0 0").split()])
    return _homogeneous(_rpy(element.get("rpy")), xyz)


def _urdf_mechanism(path: Path, joint_names: tuple[str, ...]) -> Mechanism:
    """Every link with an <inertial> is a body; link poses by composing joint origins and motions."""
    root = ET.parse(path).getroot()
    bodies: list[Body] = []
    body_links: list[str] = []
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        frame = _origin(inertial.find("origin"))
        el = inertial.find("inertia")
        ixx, ixy, ixz, iyy, iyz, izz = (float(el.get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
        rot = frame[:3, :3]
        inertia = rot @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ rot.T
        bodies.append(Body(float(inertial.find("mass").get("value")), frame[:3, 3], inertia))
        body_links.append(link.get("name"))
    joints = root.findall("joint")
    children = {j.find("child").get("link") for j in joints}
    (base,) = [link.get("name") for link in root.findall("link") if link.get("name") not in children]
    column = {name: i for i, name in enumerate(joint_names)}
    assert {j.get("name") for j in joints if j.get("type") != "fixed"} == set(joint_names)

    def poses(q: np.ndarray) -> list[np.ndarray]:
        placed = {base: np.broadcast_to(np.eye(4), (q.shape[0], 4, 4))}
        pending = list(joints)
        while pending:
            joint = next(j for j in pending if j.find("parent").get("link") in placed)
            pending.remove(joint)
            pose = placed[joint.find("parent").get("link")] @ _origin(joint.find("origin"))
            kind = joint.get("type")
            if kind != "fixed":
                axis_el = joint.find("axis")
                axis = np.array(
                    [float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()]
                )
                axis = axis / np.linalg.norm(axis)
                qi = q[:, column[joint.get("name")]]
                if kind == "prismatic":
                    motion = _homogeneous(np.broadcast_to(np.eye(3), (q.shape[0], 3, 3)), qi[:, None] * axis)
                else:
                    motion = _homogeneous(_rot(axis, qi), np.zeros((q.shape[0], 3)))
                pose = pose @ motion
            placed[joint.find("child").get("link")] = pose
        return [placed[name] for name in body_links]

    assert all(j.get("type") in ("fixed", "revolute") for j in joints)
    lever = sum(np.linalg.norm(_origin(j.find("origin"))[:3, 3]) for j in joints)
    lever += max(np.linalg.norm(b.com) for b in bodies)
    return Mechanism(bodies, poses, np.array([0.0, 0.0, -9.81]), float(lever))


def _potential(mech: Mechanism, q: np.ndarray) -> np.ndarray:
    """U(q) = −Σ m gᵀ p_c, shape (M,)."""
    total = np.zeros(q.shape[0])
    for body, pose in zip(mech.bodies, mech.poses(q), strict=True):
        p_c = pose[:, :3, 3] + pose[:, :3, :3] @ body.com
        total -= body.mass * (p_c @ mech.gravity)
    return total


def _kinetic(mech: Mechanism, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """T(q, q̇) = Σ ½ m |v_c|² + ½ ωᵀ (R I_c Rᵀ) ω, shape (M,); v_c, ω by the stencil along q + t q̇."""
    m = q.shape[0]
    stacked = np.concatenate([q + step * H * qd for step, _ in STENCIL] + [q])
    all_poses = [p.reshape(len(STENCIL) + 1, m, 4, 4) for p in mech.poses(stacked)]
    total = np.zeros(m)
    for body, poses in zip(mech.bodies, all_poses, strict=True):
        com = poses[..., :3, 3] + poses[..., :3, :3] @ body.com
        v_c = sum(w * com[k] for k, (_, w) in enumerate(STENCIL)) / H
        r_dot = sum(w * poses[k, :, :3, :3] for k, (_, w) in enumerate(STENCIL)) / H
        rot = poses[-1, :, :3, :3]
        skew = r_dot @ np.swapaxes(rot, 1, 2)
        omega = 0.5 * np.stack(
            [skew[:, 2, 1] - skew[:, 1, 2], skew[:, 0, 2] - skew[:, 2, 0], skew[:, 1, 0] - skew[:, 0, 1]],
            axis=1,
        )
        inertia_w = rot @ body.inertia @ np.swapaxes(rot, 1, 2)
        total += 0.5 * body.mass * np.einsum("mi,mi->m", v_c, v_c)
        total += 0.5 * np.einsum("mi,mij,mj->m", omega, inertia_w, omega)
    return total


# --- fixtures --------------------------------------------------------------------------------


ROBOT_FILES = {
    "articulated_3r": "articulated_3r.toml",
    "pr": "pr.toml",
    "ur5": "ur5.urdf",
    "panda": "panda.urdf",
}

# A DH table with every field non-zero (offsets θ₀ and d₀, twists that are not multiples of 90°, a
# prismatic joint), skew COMs, products of inertia and a gravity off the base axes, so that no term
# of the DH loader's frame and inertial transforms vanishes. Written once per convention.
SKEW_DH = """
name = "skew_{convention}"
convention = "{convention}"
gravity = [0.8, -0.5, -9.7]

[[joint]]
type = "revolute"
a = 0.05
alpha_deg = -75.0
d = 0.3
theta = 0.2
lower = -2.5
upper = 2.5
velocity = 2.0
acceleration = 8.0
mass = 5.0
com = [0.03, -0.08, 0.1]
inertia = [0.05, 0.004, -0.003, 0.06, 0.002, 0.04]

[[joint]]
type = "revolute"
a = 0.25
alpha_deg = 40.0
d = -0.12
theta = -0.4
lower = -2.0
upper = 2.0
velocity = 2.0
acceleration = 8.0
mass = 3.0
com = [-0.1, 0.02, 0.04]
inertia = [0.01, -0.001, 0.0005, 0.03, 0.0008, 0.028]

[[joint]]
type = "prismatic"
a = 0.04
alpha = 0.3
d = 0.2
theta_deg = 30.0
lower = -0.15
upper = 0.25
velocity = 0.5
acceleration = 3.0
mass = 1.5
com = [0.02, 0.05, -0.07]
inertia = [0.006, 0.0003, -0.0002, 0.005, 0.0004, 0.004]

[[joint]]
type = "revolute"
a = 0.08
alpha_deg = -120.0
d = 0.06
theta = 0.1
lower = -2.8
upper = 2.8
velocity = 3.0
acceleration = 10.0
mass = 0.8
com = [0.01, -0.02, 0.05]
inertia = [0.0015, 0.0001, 0.0, 0.002, -0.0001, 0.0012]
"""


@pytest.fixture(scope="module", params=[*ROBOT_FILES, "skew_standard_dh", "skew_modified_dh"])
def robot(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[RobotModel, Mechanism]:
    if request.param in ROBOT_FILES:
        path = ROBOTS / ROBOT_FILES[request.param]
    else:
        convention = request.param.split("_")[1]
        path = tmp_path_factory.mktemp("dh") / f"{request.param}.toml"
        path.write_text(SKEW_DH.format(convention=convention), encoding="utf-8")
    model = load_robot(path)
    build = _dh_mechanism if path.suffix == ".toml" else _urdf_mechanism
    return model, build(path, model.joint_names)


def _states(model: RobotModel, n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions uniform inside the limits; velocities and accelerations inside theirs."""
    rng = np.random.default_rng(seed)
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    vel, acc = model.limit_array("velocity"), model.limit_array("acceleration")
    assert np.all(np.isfinite(np.concatenate([lower, upper, vel, acc])))
    shape = (n_samples, model.n_dof)
    return rng.uniform(lower, upper, shape), rng.uniform(-vel, vel, shape), rng.uniform(-acc, acc, shape)


def _stencil(fn: Callable[[np.ndarray], np.ndarray], q: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """d/dt fn(q + t·direction) at t = 0 for a batch q (M, n), by the 4th-order stencil."""
    m = q.shape[0]
    values = fn(np.concatenate([q + step * H * direction for step, _ in STENCIL]))
    values = values.reshape(len(STENCIL), m, *values.shape[1:])
    return sum(w * values[k] for k, (_, w) in enumerate(STENCIL)) / H


# --- the identities --------------------------------------------------------------------------


def test_mass_matrix_is_the_hessian_of_kinetic_energy(robot: tuple[RobotModel, Mechanism]) -> None:
    """B_ij = [T(q, e_i + e_j) − T(q, e_i − e_j)] / 2, exact for a quadratic form in q̇.

    Directions have Ω = Σ|q̇_i| = 2, so each velocity carries an error
    δv ≤ stencil(L Ω⁵, P) (P ≤ L, the largest position), each ω an error δω ≤ stencil(Ω⁵, 1).
    δT ≤ M L Ω δv + I Ω δω (M total mass, I = Σ trace I_c), and δB ≤ δT.
    """
    model, mech = robot
    n = model.n_dof
    q, _, _ = _states(model, 6, seed=1)
    eye = np.eye(n)
    plus = (eye[:, None, :] + eye[None, :, :]).reshape(n * n, n)
    minus = (eye[:, None, :] - eye[None, :, :]).reshape(n * n, n)
    qs = np.repeat(q, n * n, axis=0)
    dirs_p, dirs_m = np.tile(plus, (q.shape[0], 1)), np.tile(minus, (q.shape[0], 1))
    hessian = (_kinetic(mech, qs, dirs_p) - _kinetic(mech, qs, dirs_m)) / 2.0
    hessian = hessian.reshape(q.shape[0], n, n)

    omega, lev = 2.0, mech.lever
    dv = _stencil_error(lev * omega**5, lev)
    dw = _stencil_error(omega**5, 1.0)
    tol = SAFETY * (mech.total_mass * lev * omega * dv + mech.total_inertia * omega * dw)
    err = np.abs(mass_matrix(model, q, armature=False) - hessian).max()
    assert err <= tol, f"max |B − ∂²T/∂q̇²| = {err:.3e} > {tol:.3e}"
    # The oracle is not trivially small: B is well above the tolerance.
    assert np.abs(hessian).max() > 1e4 * tol


def test_gravity_is_the_gradient_of_potential_energy(robot: tuple[RobotModel, Mechanism]) -> None:
    """g_k = ∂U/∂q_k by the stencil; tol from |U⁽⁵⁾| ≤ Σ m |g| L and |U| ≤ Σ m |g| L."""
    model, mech = robot
    n = model.n_dof
    q, _, _ = _states(model, 8, seed=2)
    grad = np.stack([_stencil(lambda x: _potential(mech, x), q, np.eye(n)[k]) for k in range(n)], axis=1)
    scale = mech.total_mass * np.linalg.norm(mech.gravity) * mech.lever
    tol = SAFETY * _stencil_error(scale, scale)
    err = np.abs(gravity_vector(model, q) - grad).max()
    assert err <= tol, f"max |g − ∇U| = {err:.3e} > {tol:.3e}"
    assert np.abs(grad).max() > 1e4 * tol


def _b_sup(mech: Mechanism) -> float:
    """A bound on every |b_ij(q)|: b_ii = Σ m |J_v,i|² + J_ω,iᵀ I J_ω,i ≤ M L² + Σ trace I_c."""
    return mech.total_mass * mech.lever**2 + mech.total_inertia


def _b_derivative_error(mech: Mechanism) -> float:
    """Error bound of one entry of dB/ds along a unit-ℓ1 direction (module docstring)."""
    return _stencil_error(2.0**5 * _b_sup(mech), _b_sup(mech))


def test_christoffel_coriolis_reproduces_c(robot: tuple[RobotModel, Mechanism]) -> None:
    """c_i = Σ_jk ½ (∂_k b_ij + ∂_j b_ik − ∂_i b_jk) q̇_j q̇_k; δc ≤ 1.5 δ(∂B) (Σ|q̇|)²."""
    model, mech = robot
    n = model.n_dof
    q, qd, _ = _states(model, 8, seed=3)
    d_b = np.stack(
        [_stencil(lambda x: mass_matrix(model, x, armature=False), q, np.eye(n)[k]) for k in range(n)], axis=1
    )
    d_err = _b_derivative_error(mech)
    # d_b[m, k, i, j] = ∂b_ij/∂q_k
    christoffel = 0.5 * (
        np.einsum("mkij->mijk", d_b) + np.einsum("mjik->mijk", d_b) - np.einsum("mijk->mijk", d_b)
    )
    coriolis_matrix = np.einsum("mijk,mk->mij", christoffel, qd)
    expected = np.einsum("mij,mj->mi", coriolis_matrix, qd)
    tol = SAFETY * 1.5 * d_err * float(np.abs(qd).sum(axis=1).max()) ** 2
    err = np.abs(coriolis_vector(model, q, qd) - expected).max()
    assert err <= tol, f"max |c − C(q, q̇) q̇| = {err:.3e} > {tol:.3e}"
    assert np.abs(expected).max() > 1e3 * tol


def test_power_balance_bdot_minus_2c(robot: tuple[RobotModel, Mechanism]) -> None:
    """q̇ᵀ (Ḃ − 2C) q̇ = q̇ᵀ Ḃ q̇ − 2 q̇ᵀ c = 0, with Ḃ = Ω dB/ds along u = q̇/Ω, Ω = Σ|q̇_i|.

    Differentiating along the unit-ℓ1 direction u keeps the stencil's error bound δ independent
    of the speed; then |δ(q̇ᵀ Ḃ q̇)| ≤ Σ_ij |q̇_i||q̇_j| Ω δ = Ω³ δ.
    """
    model, mech = robot
    q, qd, _ = _states(model, 16, seed=4)
    omega = np.abs(qd).sum(axis=1, keepdims=True)
    b_dot = omega[:, :, None] * _stencil(lambda x: mass_matrix(model, x, armature=False), q, qd / omega)
    tol = SAFETY * omega[:, 0] ** 3 * _b_derivative_error(mech)
    power_b = np.einsum("mi,mij,mj->m", qd, b_dot, qd)
    power_c = 2.0 * np.einsum("mi,mi->m", qd, coriolis_vector(model, q, qd))
    err = np.abs(power_b - power_c)
    assert np.all(err <= tol), f"max |q̇ᵀ Ḃ q̇ − 2 q̇ᵀ c| / tol = {np.max(err / tol):.3e}"
    assert np.abs(power_b).max() > 1e3 * tol.max()


def _with_all_drives(model: RobotModel, seed: int) -> RobotModel:
    """The model with non-zero armature, viscous, Coulomb and offset on every joint."""
    rng = np.random.default_rng(seed)
    values = rng.uniform(0.05, 1.0, (model.n_dof, 4))
    return model.with_drives(tuple(Drive(*row) for row in values))


@pytest.mark.parametrize("coulomb_eps", [None, 0.05])
def test_regressor_times_parameters_is_inverse_dynamics(
    robot: tuple[RobotModel, Mechanism], coulomb_eps: float | None
) -> None:
    """Y π = τ with every drive column; rounding bound 1e3 ε Σ_j |Y_kj π_j| per row."""
    model, _ = robot
    model = _with_all_drives(model, seed=5)
    q, qd, qdd = _states(model, 300, seed=6)
    qd[::7, 0] = 0.0  # sgn(0) = 0 in both
    opts = RegressorOptions(friction=("viscous", "coulomb", "offset"), coulomb_eps=coulomb_eps, armature=True)
    y = regressor(model, q, qd, qdd, opts)
    pi = parameter_vector(model, opts)
    tau = inverse_dynamics(model, q, qd, qdd, coulomb_eps=coulomb_eps).ravel()
    tol = 1e3 * EPS * (np.abs(y) @ np.abs(pi))
    err = np.abs(y @ pi - tau)
    assert np.all(err <= tol), f"max |Yπ − τ| = {err.max():.3e}"
    # The drive columns matter: without them τ differs by far more than the tolerance.
    rigid = inverse_dynamics(model, q, qd, qdd, drives=False).ravel()
    assert np.abs(rigid - tau).max() > 1e6 * tol.max()


def test_forward_dynamics_inverts_inverse_dynamics(robot: tuple[RobotModel, Mechanism]) -> None:
    """q̈ → τ = ID(q, q̇, q̈) → FD(q, q̇, τ) returns q̈ (both Coulomb models).

    Solving (B + B_m) x = τ − bias: ‖δx‖ ≤ κ c ε ‖x‖ + ‖(B + B_m)⁻¹‖ c ε (‖τ‖ + ‖bias‖) with
    c = 100 for the few operations of the recursion; κ and ‖·⁻¹‖ from dynid's matrix (only the
    tolerance uses them).
    """
    model, _ = robot
    model = _with_all_drives(model, seed=7)
    q, qd, qdd = _states(model, 200, seed=8)
    m = mass_matrix(model, q, armature=True)
    kappa = np.linalg.cond(m)
    inv_norm = np.linalg.norm(np.linalg.inv(m), 2, axis=(1, 2))
    for eps_c in (None, 0.1):
        tau = inverse_dynamics(model, q, qd, qdd, coulomb_eps=eps_c)
        bias = inverse_dynamics(model, q, qd, np.zeros_like(qdd), coulomb_eps=eps_c)
        back = forward_dynamics(model, q, qd, tau, coulomb_eps=eps_c)
        rhs_size = np.linalg.norm(tau, axis=1) + np.linalg.norm(bias, axis=1)
        tol = 100 * EPS * (kappa * np.linalg.norm(qdd, axis=1) + inv_norm * rhs_size)
        assert np.all(np.linalg.norm(back - qdd, axis=1) <= tol)


def test_inverse_dynamics_splits_into_b_c_g_and_drives(robot: tuple[RobotModel, Mechanism]) -> None:
    """τ = (B + B_m) q̈ + c + g + F_v q̇ + F_c sgn(q̇) + F_o, every term by its own function."""
    model, _ = robot
    model = _with_all_drives(model, seed=9)
    q, qd, qdd = _states(model, 100, seed=10)
    d = model.drive_array()
    expected = (
        # mass_matrix's default is the (B + B_m) that inverse_dynamics's default uses.
        np.einsum("mij,mj->mi", mass_matrix(model, q), qdd)
        + coriolis_vector(model, q, qd)
        + gravity_vector(model, q)
        + d[:, 1] * qd
        + d[:, 2] * np.sign(qd)
        + d[:, 3]
    )
    tau = inverse_dynamics(model, q, qd, qdd)
    scale = np.abs(tau).max(axis=1, keepdims=True) + np.abs(expected).max(axis=1, keepdims=True)
    assert np.all(np.abs(tau - expected) <= 1e3 * EPS * model.n_dof * scale)
