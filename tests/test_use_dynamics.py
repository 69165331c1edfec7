"""Feedforward torques, linearization and the operational-space model against independent oracles.

Oracles: Pinocchio (`rnea`, `aba`, `crba`, `computeJointJacobians`, frame accelerations) on the
shipped UR5 and Panda URDFs, the 2R arm's closed-form gravity Jacobian, and central differences.

Tolerances
----------
- Pinocchio vs dynid, same quantity (torque, Λ, J): both compute float64 O(n) recursions, so they
  agree to ~1e-14 relative; 1e-9 (relative to the largest entry) leaves room for the solves, whose
  rounding grows with cond(M) (≤ 1e3 here) and cond(J M⁻¹ Jᵀ).
- Linearization vs central differences of Pinocchio's ABA with step h: the difference has a
  truncation error h²/6·|f'''| and a rounding error ≈ ε|f|/h. With h = ε^(1/3) ≈ 6e-6 both are
  ≈ ε^(2/3) ≈ 4e-11 times the scale of f and its derivatives (trigonometric in q, polynomial in q̇),
  so 1e-6 of the block's largest entry is a bound with four orders of margin, yet any modelling
  error (a missing term of D) is ≥ 1e-3 of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.analysis.cartesian import SINGULAR_RTOL, operational_space
from dynid.pipeline.analysis.linearize import linearize_along, linearize_at
from dynid.pipeline.dynamics.derivatives import frame_kinematics, torque_derivatives
from dynid.pipeline.dynamics.equations import inverse_dynamics, mass_matrix, rigid_body_torque
from dynid.pipeline.errors import ConfigurationError
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, RobotModel
from helpers.oracles import require_pinocchio

pin = require_pinocchio()

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
URDFS = ("ur5.urdf", "panda.urdf")
RTOL = 1e-9
H = np.finfo(float).eps ** (1 / 3)
FD_RTOL = 1e-6


def _with_drives(model: RobotModel, rng: np.random.Generator, coulomb: bool = True) -> RobotModel:
    n = model.n_dof
    return model.with_drives(
        tuple(
            Drive(armature=a, viscous=v, coulomb=c if coulomb else 0.0, offset=o if coulomb else 0.0)
            for a, v, c, o in zip(
                rng.uniform(0.05, 0.5, n),
                rng.uniform(0.5, 3.0, n),
                rng.uniform(0.2, 2.0, n),
                rng.uniform(-0.3, 0.3, n),
                strict=True,
            )
        )
    )


def _pinocchio(name: str, model: RobotModel) -> tuple[object, object]:
    pmodel = pin.buildModelFromUrdf(str(ROBOTS / name))
    assert tuple(pmodel.names[1:]) == model.joint_names
    pmodel.armature = model.drive_array()[:, 0].copy()
    return pmodel, pmodel.createData()


def _configurations(model: RobotModel, rng: np.random.Generator, k: int) -> np.ndarray:
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    lower, upper = np.where(np.isfinite(lower), lower, -np.pi), np.where(np.isfinite(upper), upper, np.pi)
    return rng.uniform(lower, upper, size=(k, model.n_dof))


def _mass(pmodel: object, data: object, q: np.ndarray) -> np.ndarray:
    m = pin.crba(pmodel, data, q)
    return np.triu(m) + np.triu(m, 1).T


@pytest.mark.parametrize("name", URDFS)
def test_feedforward_torques_equal_pinocchio_rnea_plus_drives(name: str) -> None:
    rng = np.random.default_rng(1)
    model = _with_drives(load_robot(ROBOTS / name), rng)
    pmodel, data = _pinocchio(name, model)
    q = _configurations(model, rng, 50)
    qd, qdd = rng.uniform(-2, 2, q.shape), rng.uniform(-5, 5, q.shape)
    drives = model.drive_array()
    expected = np.array([pin.rnea(pmodel, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    # Pinocchio's rnea adds armature·q̈ itself; friction is dynid's drive model.
    expected += drives[:, 1] * qd + drives[:, 2] * np.sign(qd) + drives[:, 3]
    tau = inverse_dynamics(model, q, qd, qdd)
    scale = np.abs(expected).max(axis=1, keepdims=True)
    assert np.all(np.abs(tau - expected) <= RTOL * scale)


def _aba_jacobians(
    pmodel: object, data: object, model: RobotModel, q: np.ndarray, qd: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central differences of q̈ = ABA(q, q̇, u − F_v q̇) in q, q̇ and u."""
    viscous = model.drive_array()[:, 1]

    def acc(qq: np.ndarray, vv: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return pin.aba(pmodel, data, qq, vv, uu - viscous * vv)

    n = model.n_dof
    eye = np.eye(n)
    d_q = np.column_stack([(acc(q + H * e, qd, u) - acc(q - H * e, qd, u)) / (2 * H) for e in eye])
    d_qd = np.column_stack([(acc(q, qd + H * e, u) - acc(q, qd - H * e, u)) / (2 * H) for e in eye])
    d_u = np.column_stack([(acc(q, qd, u + H * e) - acc(q, qd, u - H * e)) / (2 * H) for e in eye])
    return d_q, d_qd, d_u


def _assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float) -> None:
    assert np.abs(actual - expected).max() <= rtol * np.abs(expected).max(), (actual, expected)


@pytest.mark.parametrize("name", URDFS)
def test_linearization_at_equilibria_matches_differences_of_pinocchio_aba(name: str) -> None:
    rng = np.random.default_rng(2)
    model = _with_drives(load_robot(ROBOTS / name), rng, coulomb=False)
    pmodel, data = _pinocchio(name, model)
    n = model.n_dof
    for q in _configurations(model, rng, 4):
        lin = linearize_at(model, q)
        u = pin.rnea(pmodel, data, q, np.zeros(n), np.zeros(n))
        np.testing.assert_allclose(lin.u[0], u, rtol=0, atol=RTOL * np.abs(u).max())
        d_q, d_qd, d_u = _aba_jacobians(pmodel, data, model, q, np.zeros(n), u)
        a, b = lin.A[0], lin.B[0]
        np.testing.assert_array_equal(a[:n, :n], 0.0)
        np.testing.assert_array_equal(a[:n, n:], np.eye(n))
        np.testing.assert_array_equal(b[:n], 0.0)
        _assert_close(a[n:, :n], d_q, FD_RTOL)
        _assert_close(a[n:, n:], d_qd, FD_RTOL)
        _assert_close(b[n:], d_u, FD_RTOL)
        # and the exact form −M⁻¹F_v at rest (no velocity terms), M⁻¹ from Pinocchio's CRBA
        m_inv = np.linalg.inv(_mass(pmodel, data, q))
        _assert_close(b[n:], m_inv, RTOL * 1e3)
        _assert_close(a[n:, n:], -m_inv * model.drive_array()[:, 1], RTOL * 1e3)
        assert lin.eigenvalues().shape == (2 * n,)


@pytest.mark.parametrize("name", URDFS)
def test_linearization_along_a_trajectory_matches_differences_of_pinocchio_aba(name: str) -> None:
    rng = np.random.default_rng(3)
    model = _with_drives(load_robot(ROBOTS / name), rng, coulomb=False)
    pmodel, data = _pinocchio(name, model)
    n = model.n_dof
    q = _configurations(model, rng, 5)
    qd, qdd = rng.uniform(-1.5, 1.5, q.shape), rng.uniform(-4, 4, q.shape)
    lin = linearize_along(model, np.arange(5) * 0.01, q, qd, qdd)
    assert lin.A.shape == (5, 2 * n, 2 * n)
    assert lin.B.shape == (5, 2 * n, n)
    for k in range(5):
        u = pin.rnea(pmodel, data, q[k], qd[k], qdd[k]) + model.drive_array()[:, 1] * qd[k]
        np.testing.assert_allclose(lin.u[k], u, rtol=0, atol=RTOL * np.abs(u).max())
        d_q, d_qd, d_u = _aba_jacobians(pmodel, data, model, q[k], qd[k], u)
        _assert_close(lin.A[k, n:, :n], d_q, FD_RTOL)
        _assert_close(lin.A[k, n:, n:], d_qd, FD_RTOL)
        _assert_close(lin.B[k, n:], d_u, FD_RTOL)


def test_gravity_jacobian_of_the_2r_arm_is_the_closed_form() -> None:
    """G = ∂g/∂q of g = (a4 c1 + a5 c12, a5 c12): G = −[[a4 s1 + a5 s12, a5 s12], [a5 s12, a5 s12]]."""
    model = load_robot(ROBOTS / "planar_2r.toml")
    pi = model.inertials
    g0, l1 = 9.81, 0.5
    a4 = g0 * (pi[0, 1] + pi[1, 0] * l1)  # g0 (m1 d1 + m2 l1); mx = m·d in the body frame
    a5 = g0 * pi[1, 1]
    rng = np.random.default_rng(4)
    for q in rng.uniform(-3, 3, size=(20, 2)):
        s1, s12 = np.sin(q[0]), np.sin(q.sum())
        expected = -np.array([[a4 * s1 + a5 * s12, a5 * s12], [a5 * s12, a5 * s12]])
        got = torque_derivatives(model, q, np.zeros(2), np.zeros(2)).d_q[0]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * (a4 + a5))
        a = linearize_at(model, q).A[0]
        m = mass_matrix(model, q, armature=True)[0]  # the lower-left block is −M⁻¹G
        np.testing.assert_allclose(-m @ a[2:, :2], expected, rtol=0, atol=1e-11 * (a4 + a5))


def test_complex_step_derivatives_agree_with_central_differences() -> None:
    """On a tree with prismatic joints too (the shipped PR arm) and the closed-chain parallelogram."""
    rng = np.random.default_rng(5)
    for name in ("pr.toml", "parallelogram_coupled.toml", "articulated_3r.toml"):
        model = load_robot(ROBOTS / name)
        n = model.n_dof
        q, qd, qdd = rng.uniform(-1, 1, (3, n))
        der = torque_derivatives(model, q, qd, qdd)
        eye = np.eye(n)

        def tau(
            qq: np.ndarray, vv: np.ndarray, model: RobotModel = model, qdd: np.ndarray = qdd
        ) -> np.ndarray:
            return rigid_body_torque(model, qq, vv, qdd)[0]

        fd_q = np.column_stack([(tau(q + H * e, qd) - tau(q - H * e, qd)) / (2 * H) for e in eye])
        fd_qd = np.column_stack([(tau(q, qd + H * e) - tau(q, qd - H * e)) / (2 * H) for e in eye])
        _assert_close(der.d_q[0], fd_q, FD_RTOL)
        _assert_close(der.d_qd[0], fd_qd, FD_RTOL)
        np.testing.assert_allclose(der.tau[0], tau(q, qd), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("name", URDFS)
def test_operational_space_matches_pinocchio(name: str) -> None:
    rng = np.random.default_rng(6)
    model = _with_drives(load_robot(ROBOTS / name), rng)
    pmodel, data = _pinocchio(name, model)
    frame = model.joints[-1].child_link
    fid = pmodel.getFrameId(frame)
    refused = 0
    for q in _configurations(model, rng, 40):
        qd = rng.uniform(-1, 1, model.n_dof)
        pin.computeJointJacobians(pmodel, data, q)
        pin.updateFramePlacements(pmodel, data)
        jac = pin.getFrameJacobian(pmodel, data, fid, pin.LOCAL_WORLD_ALIGNED)
        sv = np.linalg.svd(jac, compute_uv=False)
        if sv[-1] <= SINGULAR_RTOL * sv[0]:
            # near a singularity by Pinocchio's Jacobian: dynid must refuse
            with pytest.raises(ConfigurationError, match="singular configuration"):
                operational_space(model, q, qd)
            refused += 1
            continue
        op = operational_space(model, q, qd)
        assert op.frame == frame
        _assert_close(op.J, jac, RTOL)
        m = _mass(pmodel, data, q)
        lam = np.linalg.inv(jac @ np.linalg.solve(m, jac.T))
        # both inversions lose digits as cond(Λ) grows (up to ~1e8 at the singularity threshold):
        # the bound is round-off times that amplification
        tol = max(RTOL, np.finfo(float).eps * np.linalg.cond(lam))
        _assert_close(op.Lambda, lam, tol)
        np.testing.assert_array_equal(op.Lambda, op.Lambda.T)
        assert np.all(np.linalg.eigvalsh(op.Lambda) > 0)
        # Pinocchio's own operational-space inertia: the inverse of the Delassus matrix J M⁻¹ Jᵀ of a
        # 6D contact at the last joint, in the joint's LOCAL axes (rotated to base-aligned axes here)
        contact = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D,
            pmodel,
            pmodel.njoints - 1,
            pin.SE3.Identity(),
            pin.ReferenceFrame.LOCAL,
        )
        delassus = pin.computeDelassusMatrix(pmodel, data, q, [contact], [contact.createData()], 0.0)
        rot = data.oMi[pmodel.njoints - 1].rotation
        x = np.kron(np.eye(2), rot)
        _assert_close(op.Lambda, x @ np.linalg.inv(delassus) @ x.T, tol)
        pin.forwardKinematics(pmodel, data, q, qd, np.zeros_like(qd))
        pin.updateFramePlacements(pmodel, data)
        jdot_qd = pin.getFrameClassicalAcceleration(pmodel, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        g = pin.computeGeneralizedGravity(pmodel, data, q)
        c = pin.nonLinearEffects(pmodel, data, q, qd) - g
        _assert_close(op.mu, lam @ (jac @ np.linalg.solve(m, c) - jdot_qd), 10 * tol)
        _assert_close(op.g_p, lam @ jac @ np.linalg.solve(m, g), 10 * tol)
    assert refused < 40


def test_square_jacobian_lambda_is_j_inverse_transpose_m_j_inverse() -> None:
    rng = np.random.default_rng(7)
    model = load_robot(ROBOTS / "ur5.urdf")
    for q in _configurations(model, rng, 10):
        op = operational_space(model, q, np.zeros(6))
        j_inv = np.linalg.inv(op.J)
        expected = j_inv.T @ mass_matrix(model, q, armature=True)[0] @ j_inv
        # 1e-9, or round-off times cond(Λ) where the configuration is close to the singularity threshold
        _assert_close(op.Lambda, expected, max(1e-9, np.finfo(float).eps * np.linalg.cond(expected)))


def test_point_jacobian_of_the_2r_tool_is_the_closed_form() -> None:
    """The tool point (l2, 0, 0) of the 2R arm: p = (l1 c1 + l2 c12, l1 s1 + l2 s12) and its derivatives."""
    model = load_robot(ROBOTS / "planar_2r.toml")
    l1, l2 = 0.5, 0.4
    q, qd = np.array([0.3, 1.1]), np.array([0.7, -0.4])
    kin = frame_kinematics(model, q, qd, 1, np.array([l2, 0.0, 0.0]))
    c1, s1, c12, s12 = np.cos(q[0]), np.sin(q[0]), np.cos(q.sum()), np.sin(q.sum())
    np.testing.assert_allclose(kin.position[0, :2], [l1 * c1 + l2 * c12, l1 * s1 + l2 * s12], atol=1e-15)
    jac = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    np.testing.assert_allclose(kin.jacobian[0, :2], jac, atol=1e-15)
    np.testing.assert_allclose(kin.jacobian[0, 5], [1.0, 1.0], atol=1e-15)
    w1, w12 = qd[0], qd.sum()
    jdot_qd = [-l1 * c1 * w1**2 - l2 * c12 * w12**2, -l1 * s1 * w1**2 - l2 * s12 * w12**2]
    np.testing.assert_allclose(kin.jdot_qd[0, :2], jdot_qd, atol=1e-14)


@pytest.mark.parametrize("name", URDFS)
def test_linearization_equals_pinocchios_analytic_aba_derivatives(name: str) -> None:
    """Pinocchio's `computeABADerivatives` (Carpentier & Mansard, RSS 2018) is exact, so the
    comparison is to 1e-9 of each block (both sides at round-off, ~1e-14)."""
    rng = np.random.default_rng(8)
    model = _with_drives(load_robot(ROBOTS / name), rng, coulomb=False)
    pmodel, data = _pinocchio(name, model)
    n = model.n_dof
    q = _configurations(model, rng, 20)
    qd, qdd = rng.uniform(-2, 2, q.shape), rng.uniform(-5, 5, q.shape)
    lin = linearize_along(model, np.zeros(20), q, qd, qdd)
    viscous = model.drive_array()[:, 1]
    for k in range(20):
        pin.computeABADerivatives(pmodel, data, q[k], qd[k], pin.rnea(pmodel, data, q[k], qd[k], qdd[k]))
        m_inv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        _assert_close(lin.A[k, n:, :n], data.ddq_dq, RTOL)
        _assert_close(lin.A[k, n:, n:], data.ddq_dv - m_inv * viscous, RTOL)
        _assert_close(lin.B[k, n:], m_inv, RTOL)
