"""The chunked stack: exact per-joint factors, chunking invariance, the trace, the .npz form."""

from __future__ import annotations

import numpy as np
import pytest
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.errors import ModelFileError, SignalError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import Weighting, solve
from dynid.pipeline.estimation.stack import (
    TRACE_MAX,
    StackBuilder,
    read_stack,
    split_log,
    stack_chunks,
    stack_log,
    write_stack,
)
from dynid.pipeline.model.load import load_robot

# tests/ is not a package (import-mode=importlib): make the shared helpers importable.
from helpers.identify import state_log, with_friction

OPTS = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return with_friction(load_robot(robots_dir / "ur5.urdf"))


@pytest.fixture(scope="module")
def ur5_base(ur5):
    return find_base_parameters(ur5, OPTS, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def noisy_log(ur5):
    return state_log(ur5, 12.0, 100.0, noise=np.linspace(0.05, 0.3, ur5.n_dof))


def test_factors_reproduce_the_normal_equations_of_each_joint(ur5, ur5_base, noisy_log):
    stack = stack_log(ur5, noisy_log, OPTS, ur5_base)
    y = regressor(ur5, noisy_log.position, noisy_log.velocity, noisy_log.acceleration, OPTS)
    yb = y[:, list(ur5_base.independent)].reshape(noisy_log.n_samples, ur5.n_dof, -1)
    for i in range(ur5.n_dof):
        a = np.hstack([yb[:, i, :], noisy_log.effort[:, i : i + 1]])
        gram = a.T @ a
        got = stack.r_factors[i].T @ stack.r_factors[i]
        np.testing.assert_allclose(got, gram, rtol=0, atol=1e-10 * np.abs(gram).max())
    assert stack.rows.tolist() == [noisy_log.n_samples] * ur5.n_dof


@pytest.mark.parametrize("piece", [1, 97, 1000])
def test_chunked_equals_in_memory(ur5, ur5_base, noisy_log, piece):
    whole = solve(stack_log(ur5, noisy_log, OPTS, ur5_base))
    chunked_stack = stack_chunks(ur5, split_log(noisy_log, piece), OPTS, ur5_base, chunk=64)
    chunked = solve(chunked_stack)
    scale = np.linalg.norm(whole.values)
    assert np.linalg.norm(chunked.values - whole.values) <= 1e-10 * scale
    np.testing.assert_allclose(chunked.std, whole.std, rtol=1e-8)
    np.testing.assert_allclose(chunked.residual_rms, whole.residual_rms, rtol=1e-10)
    assert chunked.cond == pytest.approx(whole.cond, rel=1e-10)


def test_in_memory_least_squares_agrees(ur5, ur5_base, noisy_log):
    # Independent oracle: numpy's lstsq on the explicit stacked base regressor.
    y = regressor(ur5, noisy_log.position, noisy_log.velocity, noisy_log.acceleration, OPTS)
    yb = y[:, list(ur5_base.independent)]
    beta = np.linalg.lstsq(yb, noisy_log.effort.reshape(-1), rcond=None)[0]
    est = solve(stack_log(ur5, noisy_log, OPTS, ur5_base), weighting=Weighting.NONE)
    assert np.linalg.norm(est.values - beta) <= 1e-10 * np.linalg.norm(beta)


def test_trace_is_an_even_stride_independent_of_chunking(ur5, ur5_base):
    log = state_log(ur5, 30.0, 100.0)  # 3000 samples > TRACE_MAX
    a = stack_log(ur5, log, OPTS, ur5_base).trace
    b = stack_chunks(ur5, split_log(log, 333), OPTS, ur5_base, chunk=50).trace
    np.testing.assert_array_equal(a.t, b.t)
    assert TRACE_MAX // 2 <= a.t.size <= TRACE_MAX
    steps = np.diff(np.round(a.t * 100).astype(int))
    assert np.all(steps == steps[0])
    k = np.round(a.t * 100).astype(int)
    np.testing.assert_array_equal(a.tau, log.effort[k])


def test_short_log_keeps_every_sample_in_the_trace(ur5, ur5_base):
    log = state_log(ur5, 3.0, 100.0)
    trace = stack_log(ur5, log, OPTS, ur5_base).trace
    assert trace.t.size == log.n_samples


def test_contiguous_blocks_are_contiguous(ur5, ur5_base):
    log = state_log(ur5, 40.0, 100.0)
    blocks = stack_chunks(ur5, split_log(log, 777), OPTS, ur5_base).blocks
    assert blocks is not None
    k = np.round(blocks.t * 100).astype(int).reshape(-1, 256)
    assert np.all(np.diff(k, axis=1) == 1)
    np.testing.assert_array_equal(blocks.tau, log.effort[k.ravel()])


def test_npz_round_trip_without_pickles(tmp_path, ur5, ur5_base, noisy_log):
    stack = stack_log(ur5, noisy_log, OPTS, ur5_base)
    path = tmp_path / "reg.npz"
    write_stack(path, stack)
    with np.load(path, allow_pickle=False) as data:  # must not need pickles
        assert "r_factors" in data.files
    back = read_stack(path)
    np.testing.assert_array_equal(back.r_factors, stack.r_factors)
    assert back.base.names == stack.base.names
    assert back.options == stack.options
    np.testing.assert_array_equal(solve(back).values, solve(stack).values)


def test_npz_with_an_object_array_is_refused(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(path, header=np.array([{"format": "dynid-stack"}], dtype=object))
    with pytest.raises(ModelFileError, match="not a dynid regressor"):
        read_stack(path)


def test_garbage_npz_is_refused(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ModelFileError):
        read_stack(path)


def test_states_without_accelerations_are_refused(ur5, ur5_base, noisy_log):
    builder = StackBuilder(ur5, OPTS, ur5_base)
    with pytest.raises(SignalError, match="acceleration"):
        builder.add(noisy_log.replace(acceleration=None))


def test_motion_statistics(ur5, ur5_base, noisy_log):
    motion = stack_log(ur5, noisy_log, OPTS, ur5_base).motion
    np.testing.assert_allclose(motion.q_range, np.ptp(noisy_log.position, axis=0))
    np.testing.assert_allclose(motion.qd_rms, np.sqrt(np.mean(noisy_log.velocity**2, axis=0)))


def _ar1(shape: tuple[int, int], phi: float, sigma: float, seed: int) -> np.ndarray:
    """AR(1) noise of unit-free correlation φ and stationary std σ (τ_int = (1+φ)/(1-φ))."""
    white = np.random.default_rng(seed).normal(size=shape) * sigma * np.sqrt(1 - phi**2)
    out = np.empty(shape)
    out[0] = white[0] / np.sqrt(1 - phi**2)
    for k in range(1, shape[0]):
        out[k] = phi * out[k - 1] + white[k]
    return out


def test_npz_keeps_what_the_autocorrelation_correction_needs(tmp_path, ur5, ur5_base):
    # Correlated residuals (AR(1), φ = 0.8: τ = 9 samples) make σ differ from the white-noise σ;
    # the .npz must give the very same σ as the in-memory stack, not the white one.
    log = state_log(ur5, 40.0, 100.0)
    log = log.replace(effort=log.effort + _ar1(log.effort.shape, 0.8, 0.1, seed=3))
    stack = stack_log(ur5, log, OPTS, ur5_base)
    path = tmp_path / "reg.npz"
    write_stack(path, stack)
    back = read_stack(path)
    assert back.blocks is not None
    np.testing.assert_array_equal(back.blocks.rows, stack.blocks.rows)
    mem, disk = solve(stack), solve(back)
    assert np.all(mem.residual_tau > 4.0)  # the oracle: (1 + 0.8) / (1 - 0.8) = 9
    assert np.all(mem.std > 1.5 * mem.std_white)
    np.testing.assert_array_equal(disk.residual_tau, mem.residual_tau)
    np.testing.assert_array_equal(disk.std, mem.std)
    np.testing.assert_array_equal(disk.covariance, mem.covariance)


@pytest.mark.parametrize("keep", [0.02, 0.5, 0.9, 0.999])
def test_truncated_npz_is_refused_naming_the_file(tmp_path, ur5, ur5_base, noisy_log, keep):
    good = tmp_path / "good.npz"
    write_stack(good, stack_log(ur5, noisy_log, OPTS, ur5_base))
    data = good.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ModelFileError) as info:
        read_stack(cut)
    message = str(info.value)
    assert message.startswith(f"{cut}: ")
    assert "\n" not in message


def test_corrupt_npz_is_refused_naming_the_file(tmp_path, robots_dir):
    # Random bytes overwritten anywhere (compressed members, headers, the zip directory): every
    # damaged file is either refused with a ModelFileError naming it or (a byte the CRC does not
    # cover, e.g. a timestamp) read as it was; nothing else escapes.
    model = with_friction(load_robot(robots_dir / "planar_2r.toml"))
    good = tmp_path / "good.npz"
    write_stack(good, stack_log(model, state_log(model, 5.0, 100.0), OPTS))
    data = good.read_bytes()
    rng = np.random.default_rng(7)
    bad = tmp_path / "bad.npz"
    messages = []
    for _ in range(300):
        damaged = bytearray(data)
        k = int(rng.integers(0, len(data)))
        damaged[k : k + 8] = rng.integers(0, 256, size=len(damaged[k : k + 8]), dtype=np.uint8).tobytes()
        bad.write_bytes(bytes(damaged))
        try:
            read_stack(bad)
        except ModelFileError as exc:
            messages.append(str(exc))
    assert len(messages) > 250
    assert all(m.startswith(f"{bad}: ") and "\n" not in m for m in messages)


@pytest.mark.parametrize("piece", [1, 333, 2048, 5000])
def test_how_the_log_is_split_does_not_change_a_bit(ur5, ur5_base, noisy_log, piece):
    # The reduction is cut at fixed sample counts from the first sample, so a streamed
    # `identify` and `regressor` on its states.csv (other piece sizes) give the same bytes.
    whole = stack_log(ur5, noisy_log, OPTS, ur5_base)
    split = stack_chunks(ur5, split_log(noisy_log, piece), OPTS, ur5_base)
    np.testing.assert_array_equal(split.r_factors, whole.r_factors)
    np.testing.assert_array_equal(split.motion.qd_rms, whole.motion.qd_rms)
    a, b = solve(whole), solve(split)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.std, b.std)


def test_velocity_extremes_and_one_way_joints(ur5, ur5_base, noisy_log):
    qd = noisy_log.velocity.copy()
    qd[:, 2] = np.abs(qd[:, 2]) + 0.1  # joint 2 only ever turns one way
    motion = stack_log(ur5, noisy_log.replace(velocity=qd), OPTS, ur5_base).motion
    np.testing.assert_array_equal(motion.qd_min, qd.min(axis=0))
    np.testing.assert_array_equal(motion.qd_max, qd.max(axis=0))
    assert motion.one_way().tolist() == [k == 2 for k in range(ur5.n_dof)]


def test_a_text_file_named_npz_is_refused_without_unsafe_advice(tmp_path):
    # numpy's own message for a non-archive suggests allow_pickle=True / pickle.load(): dynid
    # must never pass that on for a file it did not write.
    path = tmp_path / "reg.npz"
    path.write_text("t,q_joint1\n0,1\n")
    with pytest.raises(ModelFileError) as info:
        read_stack(path)
    message = str(info.value)
    assert message.startswith(f"{path}: not a dynid regressor .npz")
    assert "pickle" not in message.lower()
    assert "dynid regressor" in message


def test_a_pickled_npz_is_named_as_such_and_never_loaded(tmp_path):
    path = tmp_path / "evil.npz"
    header = np.array('{"format": "dynid-stack", "version": 1}')
    np.savez(path, header=header, r_factors=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ModelFileError) as info:
        read_stack(path)
    message = str(info.value)
    assert "pickled" in message
    assert "allow_pickle" not in message
    assert "pickle.load" not in message


def test_states_without_torques_ask_for_the_effort_columns(ur5, ur5_base, noisy_log):
    builder = StackBuilder(ur5, OPTS, ur5_base)
    with pytest.raises(SignalError) as info:
        builder.add(noisy_log.replace(effort=None, velocity=None, acceleration=None, source="raw.csv"))
    message = str(info.value)
    assert message.startswith("raw.csv: ")
    assert "--effort" in message
    assert "differentiate" not in message
