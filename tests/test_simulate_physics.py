"""Simulator physics: energy, the full-inverse coupling, the batched loop vs a sequential one, tracking."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import gravity_vector
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, Joint, JointKind, RobotModel, inertial_vector
from dynid.pipeline.sim.controller import Feedforward, GainStructure
from dynid.pipeline.sim.sensors import SensorConfig
from dynid.pipeline.sim.simulate import SimulationConfig, simulate
from helpers.simulate import cosine_trajectory, mechanical_energy, reference_run

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
EXACT = SensorConfig(encoder_bits=0, torque_noise=(0.0,))


def _open_loop(rate: float, sim_rate: float, tol: float = 1e-13) -> SimulationConfig:
    return SimulationConfig(
        control_rate_hz=rate,
        sim_rate_hz=sim_rate,
        kp=(0.0,),
        kd=(0.0,),
        feedforward=Feedforward.NONE,
        tolerance=tol,
        sensors=EXACT,
    )


def _frictionless(model: RobotModel, armature: float = 0.0) -> RobotModel:
    return model.with_drives(tuple(Drive(armature=armature) for _ in model.joints))


def test_pendulum_energy_decays_exactly_as_rk4_predicts() -> None:
    """RK4's energy error on a small-amplitude pendulum equals the value derived from its polynomial.

    Derivation: linearized, the pendulum is ẍ = −Ω² x with Ω² = m g d / (I_o + I_a). One RK4
    step multiplies the complex amplitude x − i ẋ/Ω by R(iy), y = Ωh, with
    R(z) = 1 + z + z²/2 + z³/6 + z⁴/24, and |R(iy)|² = 1 − y⁶/72 + y⁸/576 exactly, so after K
    steps E_K/E_0 = |R(iy)|^{2K}. At amplitude θ₀ = 0.01 the pendulum's nonlinearity changes
    Ω by θ₀²/16 ≈ 6e-6 relative, hence the predicted loss by ~4e-5 relative; the test allows
    1 % of the predicted loss (5e-6 of E_0 for the figures below), far below the 3 % that a
    method one order off (|R|² − 1 ∝ y⁴ or y⁸ terms) would change.
    """
    mass, d, inertia_c, armature = 2.0, 0.3, 0.01, 0.05
    joint = Joint("swing", JointKind.REVOLUTE, -1, np.eye(4), np.array([0.0, 0.0, 1.0]))
    model = RobotModel(
        "pendulum",
        (joint,),
        inertial_vector(mass, [d, 0.0, 0.0], np.eye(3) * inertia_c)[None, :],
        (Drive(armature=armature),),
        gravity=np.array([0.0, -9.81, 0.0]),
    )
    i_total = inertia_c + mass * d**2 + armature
    omega = np.sqrt(mass * 9.81 * d / i_total)
    rate = omega / 0.2  # y = Ω h = 0.2
    q_rest = -np.pi / 2  # hanging down along −y
    traj = cosine_trajectory(model, 400 / rate, rate, q0=np.array([q_rest + 0.01]), seed=0)
    traj = traj.replace(
        velocity=np.zeros_like(traj.velocity), position=np.full_like(traj.position, q_rest + 0.01)
    )
    result = simulate(model, traj, _open_loop(rate, rate), rng=np.random.default_rng(0))
    energy = mechanical_energy(model, result.states.q, result.states.qd)
    e0 = energy[0] - mechanical_energy(model, np.array([[q_rest]]), np.zeros((1, 1)))[0]
    steps = result.states.q.shape[0] - 1
    y = 0.2
    predicted = e0 * (1.0 - (1.0 - y**6 / 72 + y**8 / 576) ** steps)
    measured = energy[0] - energy[-1]
    assert measured == pytest.approx(predicted, rel=0.01)


@pytest.mark.parametrize("name", ["ur5.urdf", "planar_2r.toml"])
def test_energy_is_conserved_to_the_rk4_bound(name: str) -> None:
    """Without friction and control, the energy drift shrinks with the step as RK4's order says.

    RK4's global error is O(h⁴), so the energy error is at most c·T·h⁴: halving h divides it by
    2⁴ = 16 at least. For near-linear oscillations it is even O(h⁵) (the loss of y⁶/72 per step
    derived in the pendulum test, the O(h⁴) phase error leaving the energy unchanged), a
    factor 32. So the ratio D(h)/D(h/2) must lie in [12, 40] (16 and 32 with room for the
    next-order terms), which a lower-order method (≤ 8) or an energy-wrong model (a drift
    independent of h, ratio ≈ 1) fails; and the drift at the finer step is below 1e-6 of the
    energy scale.
    """
    model = _frictionless(load_robot(ROBOTS / name), armature=0.05)
    rng = np.random.default_rng(3)
    q0 = cosine_trajectory(model, 0.0).position[0] + rng.uniform(-0.3, 0.3, model.n_dof)
    v0 = rng.uniform(-0.8, 0.8, model.n_dof)
    rate = 200.0
    traj = cosine_trajectory(model, 1.0, rate, q0=q0, v0=v0)
    drifts = []
    for factor in (1, 2):
        result = simulate(model, traj, _open_loop(rate, rate * factor), rng=np.random.default_rng(0))
        energy = mechanical_energy(model, result.states.q, result.states.qd)
        drifts.append(energy[-1] - energy[0])
        scale = np.ptp(energy) + abs(energy[0])
    ratio = drifts[0] / drifts[1]
    assert 12.0 <= ratio <= 40.0, drifts
    assert abs(drifts[1]) < 1e-6 * scale


def _two_link_swing(duration: float, rate: float):
    model = _frictionless(load_robot(ROBOTS / "planar_2r.toml"), armature=0.0)
    traj = cosine_trajectory(model, duration, rate, q0=np.array([0.3, 0.5]), v0=np.array([1.0, -1.5]))
    return model, traj


def test_full_inverse_matches_the_sequential_reference_and_the_diagonal_one_does_not() -> None:
    """Inverting only diag(B) drops the inertial coupling and gives another, non-physical motion.

    A free swing of the planar 2R (no friction, no control). The batched simulator equals a
    naive step-by-step RK4 with the full solve (to 1e-9 rad, the tolerance of its fixed point is
    1e-13); the same loop with diag(B)⁻¹ drifts away by tenths of a radian and breaks energy
    conservation: the "energy" changes by more than half its value, where the full inverse keeps
    it to RK4's 1e-5 at this 5 ms step.
    """
    rate = 200.0
    model, traj = _two_link_swing(1.0, rate)
    result = simulate(model, traj, _open_loop(rate, rate), rng=np.random.default_rng(0))
    q_des, qd_des = traj.position, traj.velocity
    zeros = np.zeros((q_des.shape[0], 2))
    args = (
        model,
        q_des,
        qd_des,
        zeros,
        np.zeros((2, 2)),
        np.zeros((2, 2)),
        np.full(2, np.inf),
        1 / rate,
        1,
        0.01,
    )
    q_full, v_full, _ = reference_run(*args)
    q_diag, v_diag, _ = reference_run(*args, diagonal_inverse=True)
    assert np.max(np.abs(result.states.q - q_full)) < 1e-9
    assert np.max(np.abs(result.states.qd - v_full)) < 1e-8
    assert np.max(np.abs(q_diag - q_full)) > 0.1
    e_full = mechanical_energy(model, q_full, v_full)
    e_diag = mechanical_energy(model, q_diag, v_diag)
    assert np.ptp(e_full) < 1e-5 * abs(e_full[0])  # RK4 at h = 5 ms: 2e-6 measured
    assert np.ptp(e_diag) > 0.5 * abs(e_diag[0])  # 3.4 measured: energy is not even of the right size


def test_batched_closed_loop_equals_sequential_pd_with_friction_and_saturation() -> None:
    """PD + gravity feedforward, Coulomb friction, a clipped joint and 2 RK4 sub-steps: batched = sequential.

    The trajectory is sampled at the control instants (no interpolation), the gains are
    explicit, joint 2's effort limit is set below the torque it needs so the command saturates.
    """
    nominal = load_robot(ROBOTS / "planar_2r.toml")
    limits = [j.limits for j in nominal.joints]
    joints = list(nominal.joints)
    joints[1] = replace(joints[1], limits=replace(limits[1], effort=3.0))
    nominal = replace(nominal, joints=tuple(joints))
    traj = cosine_trajectory(nominal, 0.25, 1000.0, seed=4, fraction=0.9)
    kp, kd = (400.0, 150.0), (40.0, 12.0)
    config = SimulationConfig(
        sim_rate_hz=2000.0,
        kp=kp,
        kd=kd,
        feedforward=Feedforward.GRAVITY,
        sensors=EXACT,
        tolerance=1e-12,
        perturb_pct=20.0,
    )
    result = simulate(nominal, traj, config, rng=np.random.default_rng(5))
    assert max(result.summary.saturated_fraction) > 0.05
    ff = gravity_vector(nominal, traj.position)
    q, _v, u = reference_run(
        result.truth,
        traj.position,
        traj.velocity,
        ff,
        np.diag(kp),
        np.diag(kd),
        np.array([60.0, 3.0]),
        1e-3,
        2,
        config.coulomb_eps,
    )
    assert np.max(np.abs(result.states.q - q)) < 1e-9
    assert np.max(np.abs(result.states.command - u)) < 1e-6


@pytest.mark.parametrize(
    "name", ["planar_2r.toml", "pr.toml", "articulated_3r.toml", "ur5.urdf", "panda.urdf"]
)
def test_default_gains_track_within_a_few_mrad(name: str) -> None:
    """Default controller (scheduled gains, 10 Hz, gravity feedforward) on a 10 %-perturbed truth."""
    model = load_robot(ROBOTS / name)
    traj = cosine_trajectory(model, 4.0, seed=1)
    result = simulate(model, traj, SimulationConfig(perturb_pct=10.0), rng=np.random.default_rng(2))
    assert max(result.summary.tracking_max) < 4e-3, result.summary.tracking_max
    assert max(result.summary.saturated_fraction) == 0.0


def test_diagonal_gains_are_refused_where_the_sampled_loop_is_unstable() -> None:
    """The Panda without rotor inertia: decentralized gains at 10 Hz make a light coupled mode unstable."""
    model = load_robot(ROBOTS / "panda.urdf")
    traj = cosine_trajectory(model, 1.0)
    config = SimulationConfig(gain_structure=GainStructure.DIAGONAL)
    with pytest.raises(SimulationError, match="unstable at this control rate"):
        simulate(model, traj, config, rng=np.random.default_rng(0))


def test_steep_friction_is_refused_for_a_too_coarse_step() -> None:
    model = load_robot(ROBOTS / "planar_2r.toml")
    traj = cosine_trajectory(model, 0.5)
    config = SimulationConfig(coulomb_eps=1e-3, sim_rate_hz=1000.0)
    with pytest.raises(SimulationError, match="too steep"):
        simulate(model, traj, config, rng=np.random.default_rng(0))
    # The automatic step choice takes enough sub-steps instead.
    auto = simulate(
        model,
        cosine_trajectory(model, 0.05),
        SimulationConfig(coulomb_eps=1e-3),
        rng=np.random.default_rng(0),
    )
    assert auto.summary.substeps > 1
