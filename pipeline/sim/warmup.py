"""Compile the simulator's kernels once per installation: `python -m dynid.pipeline.sim.warmup`.

numba compiles the closed-loop kernel on its first call (about 5–10 s) and keeps it in its on-disk
cache; every later process loads it. The kernels are specialized on types and lane counts, not on
the robot or the trajectory, so a tenth of a second of a two-joint arm, once as a lone run and
once as a batch, compiles what any `dynid simulate` needs. `make` runs this after installing
(the README's set-up), so the first `simulate` a user runs is as fast as the next.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim import kernel
from dynid.pipeline.sim.simulate import SimulationConfig, simulate_runs

_JOINT = """
[[joint]]
name = "joint{k}"
type = "revolute"
a = {a}
alpha = 0.0
d = 0.0
theta = 0.0
lower = -3.0
upper = 3.0
velocity = 3.0
acceleration = 12.0
effort = 60.0
mass = 3.0
com = [0.2, 0.0, 0.0]
inertia = [0.003, 0.0, 0.0, 0.05, 0.0, 0.05]
rotor_inertia = 1.0e-5
gear_ratio = 100.0
viscous = 0.5
coulomb = 0.4
"""
_ROBOT = 'name = "warmup_2r"\nconvention = "modified"\ngravity = [0.0, -9.81, 0.0]\n' + "".join(
    _JOINT.format(k=k, a=a) for k, a in ((1, 0.0), (2, 0.5))
)
BATCH = 2 * kernel.BATCH_LANES
"""Runs of the batch warm-up: more than one block of lanes, as `simulate --runs 8` has."""


def compile_kernels() -> bool:
    """Run the compiled kernel once alone and once as a batch; False when numba is not installed."""
    if not kernel.available():
        return False
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "warmup_2r.toml"
        path.write_text(_ROBOT, encoding="utf-8")
        model = load_robot(path)
    t = np.arange(0.0, 0.1, 1e-3)
    w = 2 * np.pi * 2.0
    q = np.column_stack([0.1 * np.sin(w * t), 0.1 * np.cos(w * t) - 0.1])
    qd = np.column_stack([0.1 * w * np.cos(w * t), -0.1 * w * np.sin(w * t)])
    qdd = -(w**2) * (q + np.array([0.0, 0.1]))
    trajectory = Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd)
    config = SimulationConfig(engine="compiled")
    for runs in (1, BATCH):
        simulate_runs(model, trajectory, config, rngs=[np.random.default_rng(k) for k in range(runs)])
    return True


def main() -> int:
    """Compile, saying so on stderr; exit status 0 either way (numba is an optional extra)."""
    done = compile_kernels()
    sys.stderr.write(
        "dynid: simulator kernels compiled\n" if done else "dynid: numba not installed, nothing to compile\n"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
