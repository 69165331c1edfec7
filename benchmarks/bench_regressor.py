"""Time dynid's stacked regressor against a Pinocchio per-sample loop, in one run.

Both produce the same (N·n, 10n + 2n) matrix for N random states: the inertial columns
plus viscous and Coulomb friction columns. Pinocchio's loop fills a preallocated array
row block by row block (the obvious way to stack its regressor); dynid's call allocates
its own output. dynid runs on each of its engines: `compiled` (the numba kernel of the
``dynid[fast]`` extra, loaded before timing, as Pinocchio is imported before timing) and
`numpy` (the recorded recursion, the path the streaming commands take). All sides alternate
`--repeat` times and each keeps its best run, so a load change on this shared machine hits all;
wall-clock and CPU (process) times are shown. A last, untimed dynid run under tracemalloc
measures its peak memory beyond the output. Target: ≥ 3× on both robots.

    python benchmarks/bench_regressor.py [--samples 100000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics import compiled
from dynid.pipeline.dynamics.regressor import _PROGRAMS, RegressorOptions, regressor
from dynid.pipeline.model.load import load_robot

ROBOTS = Path(__file__).resolve().parent.parent / "sample_data" / "robots"


def random_states(model, n_samples: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    lower = np.maximum(model.limit_array("lower"), -np.pi)
    upper = np.minimum(model.limit_array("upper"), np.pi)
    q = rng.uniform(lower, upper, (n_samples, model.n_dof))
    qd = rng.uniform(-2.0, 2.0, (n_samples, model.n_dof))
    qdd = rng.uniform(-5.0, 5.0, (n_samples, model.n_dof))
    return q, qd, qdd


def pinocchio_loop(path: Path, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    pmodel = pin.buildModelFromUrdf(str(path))
    data = pmodel.createData()
    n_samples, n = q.shape
    out = np.zeros((n_samples * n, 12 * n))
    diag = np.arange(n)
    for k in range(n_samples):
        rows = out[k * n : (k + 1) * n]
        rows[:, : 10 * n] = pin.computeJointTorqueRegressor(pmodel, data, q[k], qd[k], qdd[k])
        rows[diag, 10 * n + 2 * diag] = qd[k]
        rows[diag, 10 * n + 2 * diag + 1] = np.sign(qd[k])
    return out


def timed(fn) -> tuple[float, float, np.ndarray]:
    """(wall s, CPU s, result) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def compare(
    path: Path, options: RegressorOptions, n_samples: int, repeat: int, rng: np.random.Generator
) -> list[str]:
    """A line per dynid engine: its and Pinocchio's best wall and CPU times, their ratios,
    agreement and dynid's memory. All sides alternate in the same run."""
    model = load_robot(path)
    n = model.n_dof
    q, qd, qdd = random_states(model, n_samples, rng)
    engines = ["compiled", "numpy"] if compiled.available() else ["numpy"]
    runs = {e: (lambda e=e: regressor(model, q, qd, qdd, options, engine=e)) for e in engines}
    runs["pinocchio"] = lambda: pinocchio_loop(path, q, qd, qdd)
    if "compiled" in engines:
        regressor(model, q[:10], qd[:10], qdd[:10], options, engine="compiled")  # load numba first
    best = {side: [np.inf, np.inf] for side in runs}
    results = {}
    for _ in range(repeat):
        for side, fn in runs.items():
            wall, cpu, results[side] = timed(fn)
            best[side] = [min(best[side][0], wall), min(best[side][1], cpu)]
    # Pinocchio orders a body's inertia Ixx, Ixy, Iyy, Ixz, Iyz, Izz; dynid Ixx, Ixy, Ixz, Iyy, ...
    perm = np.concatenate([10 * j + np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9]) for j in range(n)])
    y_pin = results.pop("pinocchio")
    y_pin = np.concatenate([y_pin[:, perm], y_pin[:, 10 * n :]], axis=1)
    t_pin, c_pin = best["pinocchio"]
    lines = []
    for engine in engines:
        y_dynid = results.pop(engine)
        err = np.abs(y_dynid - y_pin).max() / np.abs(y_pin).max()
        output_mb = y_dynid.nbytes / 1e6
        del y_dynid
        # Peak memory of a call, its cached per-block buffers included (hence the cleared cache).
        _PROGRAMS.clear()
        tracemalloc.start()
        regressor(model, q, qd, qdd, options, engine=engine)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        t_dynid, c_dynid = best[engine]
        lines.append(
            f"{path.name:11s} N={n_samples} n={n}: dynid ({engine:8s}) {t_dynid:.3f} s "
            f"(CPU {c_dynid:.3f} s), "
            f"pinocchio loop {t_pin:.3f} s (CPU {c_pin:.3f} s), ratio {t_pin / t_dynid:.2f}x "
            f"(CPU {c_pin / c_dynid:.2f}x), max rel. difference {err:.1e}, "
            f"memory: output {output_mb:.0f} MB + {peak / 1e6 - output_mb:.1f} MB"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    options = RegressorOptions(friction=("viscous", "coulomb"), armature=False)
    rng = np.random.default_rng(0)
    for name in ("ur5.urdf", "panda.urdf"):
        print("\n".join(compare(ROBOTS / name, options, args.samples, args.repeat, rng)))


if __name__ == "__main__":
    main()
