"""Time dynid's stacked regressor against a Pinocchio per-sample loop, in one run.

Both produce the same (N·n, 10n + 2n) matrix for N random states: the inertial columns
plus viscous and Coulomb friction columns. Pinocchio's loop fills a preallocated array
row block by row block (the obvious way to stack its regressor); dynid's call allocates
its own output. Each side is timed best of `--repeat` runs.

    python benchmarks/bench_regressor.py [--samples 100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dynid.pipeline.regressor import RegressorOptions, regressor
from dynid.pipeline.robot_io import load_robot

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


def best_time(fn, repeat: int) -> tuple[float, object]:
    best, result = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    options = RegressorOptions(friction=("viscous", "coulomb"), armature=False)
    rng = np.random.default_rng(0)
    for name in ("ur5.urdf", "panda.urdf"):
        path = ROBOTS / name
        model = load_robot(path)
        q, qd, qdd = random_states(model, args.samples, rng)
        t_dynid, y_dynid = best_time(lambda: regressor(model, q, qd, qdd, options), args.repeat)
        t_pin, y_pin = best_time(lambda: pinocchio_loop(path, q, qd, qdd), args.repeat)
        n = model.n_dof
        # Pinocchio orders each body's inertia as Ixx, Ixy, Iyy, Ixz, Iyz, Izz; dynid as Ixx, Ixy, Ixz, Iyy, ...
        perm = np.concatenate([10 * j + np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9]) for j in range(n)])
        y_pin_reordered = np.concatenate([y_pin[:, perm], y_pin[:, 10 * n :]], axis=1)
        err = np.abs(y_dynid - y_pin_reordered).max() / np.abs(y_pin_reordered).max()
        print(
            f"{name:11s} N={args.samples} n={n}: dynid {t_dynid:.3f} s, pinocchio loop {t_pin:.3f} s, "
            f"ratio {t_pin / t_dynid:.2f}x, max rel. difference {err:.1e}"
        )


if __name__ == "__main__":
    main()
