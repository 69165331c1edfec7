"""The compiled simulator kernel: its dynamics equal the numpy dynamics and Pinocchio; its closed
loop equals the numpy engine's; Monte-Carlo runs equal single runs with the same generators."""

from __future__ import annotations

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import forward_dynamics
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim import kernel
from dynid.pipeline.sim.simulate import SimulationConfig, simulate, simulate_runs
from helpers.oracles import require_pinocchio

# The plant's own suite: its robots, states and oracles (one definition of each).
from test_simulate_plant import EPS, ROBOTS, _random_tree, _rel_err, _states, _with_drives

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba is not installed (extra dynid[fast])")


@pytest.mark.parametrize("name", ["ur5.urdf", "panda.urdf", "planar_2r.toml", "tree"])
def test_kernel_acceleration_equals_numpy_dynamics(name):
    model = _random_tree() if name == "tree" else load_robot(ROBOTS / name)
    model = _with_drives(model, seed=1)
    q, qd, tau = _states(model, 200, seed=2)
    ours = kernel.forward_dynamics(kernel.kernel_model([model]), q, qd, tau, EPS)
    assert _rel_err(ours, forward_dynamics(model, q, qd, tau, coulomb_eps=EPS)) < 1e-11


@pytest.mark.parametrize("name", ["ur5.urdf", "panda.urdf"])
def test_kernel_acceleration_equals_pinocchio_aba(name):
    pin = require_pinocchio()
    model = _with_drives(load_robot(ROBOTS / name), seed=4)
    pmodel = pin.buildModelFromUrdf(str(ROBOTS / name))
    assert tuple(pmodel.names[1:]) == model.joint_names
    pmodel.armature = model.drive_array()[:, 0].copy()
    data = pmodel.createData()
    q, qd, tau = _states(model, 300, seed=5)
    drives = model.drive_array()
    fric = drives[:, 1] * qd + drives[:, 2] * np.tanh(qd / EPS) + drives[:, 3]
    ref = np.array([pin.aba(pmodel, data, q[k], qd[k], tau[k] - fric[k]) for k in range(q.shape[0])])
    assert _rel_err(kernel.forward_dynamics(kernel.kernel_model([model]), q, qd, tau, EPS), ref) < 1e-9


def _trajectory(model, duration=2.0, rate=1000.0):
    t = np.arange(round(duration * rate) + 1) / rate
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    mid = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
    w = 2 * np.pi * 0.5
    amp = 0.2 * np.ones(model.n_dof)
    q = mid + amp * (1 - np.cos(w * t[:, None]))
    qd = amp * w * np.sin(w * t[:, None])
    qdd = amp * w**2 * np.cos(w * t[:, None])
    return Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd)


@pytest.mark.parametrize("name", ["ur5.urdf", "panda.urdf"])
def test_compiled_closed_loop_equals_numpy_engine(name):
    """Both engines integrate the same RK4 closed loop: states agree to the iteration's tolerance."""
    model = _with_drives(load_robot(ROBOTS / name), seed=6)
    traj = _trajectory(model)
    runs = {}
    for engine in ("compiled", "numpy"):
        config = SimulationConfig(perturb_pct=5.0, engine=engine)
        runs[engine] = simulate(model, traj, config, rng=np.random.default_rng(3))
    a, b = runs["compiled"], runs["numpy"]
    # The numpy engine converges each window to 1e-9 rad (velocities 1e-9 × rate); errors carried
    # over the windows stay within a few tolerances.
    assert np.abs(a.states.q - b.states.q).max() < 2e-8
    assert np.abs(a.states.qd - b.states.qd).max() < 2e-5
    np.testing.assert_allclose(a.log.effort, b.log.effort, rtol=0, atol=1e-4 * np.abs(b.log.effort).max())
    assert a.truth.inertials.tolist() == b.truth.inertials.tolist()


def test_runs_equal_single_runs_with_the_same_generators():
    model = _with_drives(load_robot(ROBOTS / "ur5.urdf"), seed=7)
    traj = _trajectory(model, duration=1.0)
    config = SimulationConfig(perturb_pct=10.0, engine="compiled")
    batch = simulate_runs(model, traj, config, rngs=[np.random.default_rng(s) for s in (1, 2, 3)])
    for seed, got in zip((1, 2, 3), batch, strict=True):
        one = simulate(model, traj, config, rng=np.random.default_rng(seed))
        np.testing.assert_array_equal(got.states.q, one.states.q)
        np.testing.assert_array_equal(got.log.effort, one.log.effort)
    # Different seeds: different truths, different trajectories.
    assert not np.array_equal(batch[0].states.q, batch[1].states.q)


@pytest.mark.parametrize("name", ["panda.urdf", "tree"])
def test_kernel_mass_matrix_and_gravity_equal_numpy_dynamics(name):
    from dynid.pipeline.dynamics.equations import gravity_vector, mass_matrix

    model = _random_tree() if name == "tree" else load_robot(ROBOTS / name)
    model = _with_drives(model, seed=8)
    q, _, _ = _states(model, 100, seed=9)
    inertia, grav = kernel.mass_and_gravity(kernel.kernel_model([model]), q)
    assert _rel_err(inertia, mass_matrix(model, q, armature=True)) < 1e-12
    assert _rel_err(grav, gravity_vector(model, q)) < 1e-12


def test_batched_runs_equal_runs_alone_bit_for_bit():
    """A run is the same bits whatever its batch: its lane, the batch size and the thread count.

    The lanes of a batch are SIMD lanes of the compiled arithmetic; without fast-math a vector
    lane computes exactly what the scalar loop does, so K = 8 runs equal the same 8 runs
    simulated one by one with the same generators (states, commands, logged efforts).
    """
    model = _with_drives(load_robot(ROBOTS / "panda.urdf"), seed=11)
    traj = _trajectory(model, duration=0.3)
    config = SimulationConfig(perturb_pct=10.0, engine="compiled")
    seeds = list(range(20, 28))
    batch = simulate_runs(model, traj, config, rngs=[np.random.default_rng(s) for s in seeds])
    middle = simulate_runs(model, traj, config, rngs=[np.random.default_rng(s) for s in seeds[3:6]])
    for k, seed in enumerate(seeds):
        alone = simulate(model, traj, config, rng=np.random.default_rng(seed))
        for got in [batch[k]] + ([middle[k - 3]] if 3 <= k < 6 else []):
            np.testing.assert_array_equal(got.states.q, alone.states.q)
            np.testing.assert_array_equal(got.states.qd, alone.states.qd)
            np.testing.assert_array_equal(got.states.command, alone.states.command)
            np.testing.assert_array_equal(got.log.position, alone.log.position)
            np.testing.assert_array_equal(got.log.effort, alone.log.effort)
    assert len({b.truth.inertials[1, 0] for b in batch}) == len(seeds)


def test_kernel_lanes_and_threads_do_not_change_bits():
    """The same runs in blocks of 4 lanes (the last one padded) or of one, on 1, 2 or 3 threads,
    give identical states."""
    models = [_with_drives(load_robot(ROBOTS / "ur5.urdf"), seed=s) for s in range(5)]
    km = kernel.kernel_model(models)
    n = models[0].n_dof
    traj = _trajectory(models[0], duration=0.2)
    xd = np.vstack([traj.position.T, traj.velocity.T])
    steps = xd.shape[1] - 1
    inertia, grav = kernel.mass_and_gravity(kernel.kernel_model(models[:1]), traj.position)
    kp = ((2 * np.pi * 5) ** 2 * inertia).transpose(1, 2, 0)
    kd = (2 * 2 * np.pi * 5 * inertia).transpose(1, 2, 0)
    x0 = np.repeat(xd[:, :1].T, len(models), axis=0)
    limit = np.full(n, np.inf)
    args = (km, EPS, np.full(steps, 1e-3), 1, xd, grav.T.copy(), kp, kd, limit, x0)
    outs = [kernel.closed_loop(*args, threads=t, lanes=w) for w in (4, 1) for t in (1, 2, 3)]
    for out in outs[1:]:
        np.testing.assert_array_equal(out.x, outs[0].x)
        np.testing.assert_array_equal(out.ubar, outs[0].ubar)
    # Each lane alone (a batch of one) is the same run.
    for r, model in enumerate(models):
        one = kernel.closed_loop(kernel.kernel_model([model]), *args[1:9], x0[r : r + 1], threads=1)
        np.testing.assert_array_equal(one.x[0], outs[0].x[r])
    assert outs[0].ok.all()
    assert not np.array_equal(outs[0].x[0], outs[0].x[1])


def test_forward_dynamics_same_bits_in_any_lane_count():
    """States as lanes of blocks of 1 or 4 (the last block padded) give the same accelerations."""
    model = _with_drives(load_robot(ROBOTS / "panda.urdf"), seed=3)
    q, qd, tau = _states(model, 11, seed=5)
    km = kernel.kernel_model([model])
    one = kernel.forward_dynamics(km, q, qd, tau, EPS, lanes=1)
    four = kernel.forward_dynamics(km, q, qd, tau, EPS, lanes=4)
    np.testing.assert_array_equal(one, four)
    assert np.all(np.isfinite(one))


def test_tanh_within_four_epsilons_of_libm():
    """The kernel's own tanh (vectorizable, for tanh(q̇/ε) friction) against numpy's, relative."""
    import numba
    from dynid.pipeline.sim import _jit

    @numba.njit
    def ours(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = _jit.tanh(x[i])
        return out

    rng = np.random.default_rng(1)
    tiny = np.geomspace(1e-300, 1.0, 3000)
    x = np.concatenate(
        [rng.uniform(-30, 30, 100_000), tiny, -tiny, [0.0, 19.99, 20.0, 20.01, 1e300, np.inf, -np.inf]]
    )
    ref = np.tanh(x)
    got = ours(x)
    assert np.all(np.abs(got - ref) <= 4 * np.finfo(float).eps * np.abs(ref))
    assert np.isnan(ours(np.array([np.nan]))[0])


def test_sincos_within_two_ulps_of_libm():
    """The kernel's own sin/cos (vectorizable) against numpy's on a wide range and at the quadrant edges."""
    import numba
    from dynid.pipeline.sim import _jit

    @numba.njit
    def both(x):
        s, c = np.empty_like(x), np.empty_like(x)
        for i in range(x.size):
            s[i], c[i] = _jit.sincos(x[i])
        return s, c

    rng = np.random.default_rng(0)
    edges = np.pi / 4 * np.arange(-40, 41)
    x = np.concatenate([rng.uniform(-50, 50, 100_000), edges, np.nextafter(edges, 0), [0.0, 1e-300]])
    s, c = both(x)
    assert np.max(np.abs(s - np.sin(x))) <= 2 * np.spacing(1.0)
    assert np.max(np.abs(c - np.cos(x))) <= 2 * np.spacing(1.0)
    # Relative near zero, where sin x ≈ x.
    small = x[np.abs(x) < 0.1]
    assert np.all(np.abs(both(small)[0] - np.sin(small)) <= 2 * np.spacing(np.abs(np.sin(small))))
