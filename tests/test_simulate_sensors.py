"""Sensor models of the simulator and their wiring into `simulate`: quantization, noise, jitter, drops."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.logs.log import EffortKind
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim import sensors
from dynid.pipeline.sim.sensors import SensorConfig, TorqueSampling, VelocityChannel
from dynid.pipeline.sim.simulate import LOG_EPOCH_NS, SimulationConfig, simulate
from helpers.simulate import cosine_trajectory

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"


def test_encoder_counts_per_revolution_and_per_metre() -> None:
    res = sensors.encoder_resolution(np.array([True, False]), 12)
    assert res[0] == 2 * np.pi / 4096
    assert res[1] == 1 / 4096
    q = np.array([[0.3 * res[0], 2.6 * res[1]], [-1.49 * res[0], 1000.5001 * res[1]]])
    out = sensors.quantize(q, res)
    np.testing.assert_array_equal(np.round(out / res), [[0, 3], [-1, 1001]])
    np.testing.assert_array_equal(sensors.quantize(q, np.zeros(2)), q)


def test_relative_and_absolute_noise_levels() -> None:
    rng = np.random.default_rng(0)
    torque = np.column_stack(
        [np.full(200_000, 10.0), np.sin(np.linspace(0, 32 * np.pi, 200_000, endpoint=False)) * 4.0]
    )
    noisy, std = sensors.effort_measurement(torque, SensorConfig(torque_noise=(0.01,)), rng)
    np.testing.assert_allclose(std, [0.1, 0.01 * 4.0 / np.sqrt(2)], rtol=1e-3)
    # Sample std of 2e5 draws: relative standard error 1/√(2N) = 0.16 %; allow 5 standard errors.
    np.testing.assert_allclose(np.std(noisy - torque, axis=0), std, rtol=0.008)
    noisy, std = sensors.effort_measurement(
        torque, SensorConfig(torque_noise=(0.5, 0.2), torque_noise_relative=False), rng
    )
    np.testing.assert_allclose(np.std(noisy - torque, axis=0), [0.5, 0.2], rtol=0.008)
    current, _ = sensors.effort_measurement(
        torque, SensorConfig(torque_noise=(0.0,), current_gain=(2.0, 0.5)), rng
    )
    np.testing.assert_allclose(current, torque / [2.0, 0.5])


def test_control_instants_jitter_and_order() -> None:
    rng = np.random.default_rng(1)
    t = sensors.control_instants(20.0, 1000.0, 5e-5, rng)
    assert t[0] == 0
    assert t.size == 20001
    assert np.all(np.diff(t) > 0)
    assert t[-1] <= 20 * 10**9
    deviation = (t - np.round(np.arange(t.size) * 1e6)) * 1e-9
    assert np.std(deviation[1:]) == pytest.approx(5e-5, rel=0.03)
    exact = sensors.control_instants(1.0, 1000.0, 0.0, rng)
    np.testing.assert_array_equal(exact, np.arange(1001) * 1_000_000)
    with pytest.raises(SimulationError, match="shorter than one control period"):
        sensors.control_instants(1e-4, 1000.0, 0.0, rng)


def test_dropped_samples_keep_the_ends() -> None:
    keep = sensors.kept_samples(100_000, 0.1, np.random.default_rng(2))
    assert keep[0]
    assert keep[-1]
    assert (~keep).mean() == pytest.approx(0.1, abs=0.005)


def test_averaged_torque_is_the_box_car_of_the_staircase() -> None:
    """A box-car over [t_k − H_{k−1}/2, t_k + H_k/2] of a staircase weights the steps by the half periods."""
    t = np.array([0, 10, 30, 40])
    u = np.array([[1.0], [2.0], [5.0], [7.0]])
    out = sensors.sampled_torque(t, u, TorqueSampling.AVERAGE)
    np.testing.assert_allclose(out[:, 0], [1.0, (1.0 * 5 + 2.0 * 10) / 15, (2.0 * 10 + 5.0 * 5) / 15, 6.0])
    np.testing.assert_array_equal(sensors.sampled_torque(t, u, TorqueSampling.COMMAND), u)


def test_velocity_channels() -> None:
    t = np.arange(5) * 2_000_000
    q = np.cumsum(np.ones((5, 1)) * 0.004, axis=0)
    v = np.ones((5, 1)) * 2.0
    assert sensors.velocity_measurement(VelocityChannel.NONE, t, q, v) is None
    np.testing.assert_array_equal(sensors.velocity_measurement(VelocityChannel.TRUE, t, q, v), v)
    np.testing.assert_allclose(sensors.velocity_measurement(VelocityChannel.DIFFERENCE, t, q, v), 2.0)


def _run(seed: int, **sensor: object):
    model = load_robot(ROBOTS / "planar_2r.toml")
    traj = cosine_trajectory(model, 1.0)
    return simulate(
        model, traj, SimulationConfig(sensors=SensorConfig(**sensor)), rng=np.random.default_rng(seed)
    )


def test_simulated_log_carries_the_sensors() -> None:
    result = _run(
        3,
        encoder_bits=14,
        velocity_channel=VelocityChannel.DIFFERENCE,
        jitter_s=1e-4,
        drop_fraction=0.05,
        current_gain=(4.0,),
    )
    log, states = result.log, result.states
    res = 2 * np.pi / 2**14
    counts = log.position / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert log.t_ns[0] == LOG_EPOCH_NS
    assert np.all(np.diff(log.t_ns) > 0)
    assert np.std(np.diff(log.t_ns)) > 0
    assert log.effort_kind is EffortKind.CURRENT
    assert result.summary.n_dropped == states.t_ns.size - log.n_samples > 0
    kept = np.isin(states.t_ns, log.t_ns)
    assert np.max(np.abs(log.position - states.q[kept])) <= res / 2 + 1e-12
    assert log.velocity is not None


def test_same_seed_same_log_and_streams_are_independent() -> None:
    a, b = _run(4, drop_fraction=0.02), _run(4, drop_fraction=0.02)
    np.testing.assert_array_equal(a.log.effort, b.log.effort)
    np.testing.assert_array_equal(a.log.t_ns, b.log.t_ns)
    c = _run(5, drop_fraction=0.02)
    assert not np.array_equal(a.log.effort, c.log.effort)
    # Dropping samples draws from its own stream: the noise of the kept samples is unchanged.
    full = _run(4)
    kept = np.isin(full.log.t_ns, a.log.t_ns)
    np.testing.assert_array_equal(full.log.effort[kept], a.log.effort)


def test_bad_sensor_settings_are_refused() -> None:
    with pytest.raises(SimulationError, match="drop fraction"):
        SensorConfig(drop_fraction=1.0)
    with pytest.raises(SimulationError, match="torque noise"):
        SensorConfig(torque_noise=(-0.1,))
    with pytest.raises(SimulationError, match="1 or 2 values"):
        _run(0, torque_noise=(0.1, 0.2, 0.3), torque_noise_relative=False)
