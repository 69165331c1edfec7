"""Optional compiled kernel of the closed loop: one RK4 step per sub-period, step by step, many runs.

With numba installed (the ``dynid[fast]`` extra) the simulator integrates the closed loop
sequentially in compiled code instead of the batched fixed-point iteration of
`dynid.pipeline.sim.simulate`: the same model, the same controller and the same RK4
(zero-order hold of each command over its control period), so both give the same states to
the iteration's tolerance. Without numba, `available()` is False and the numpy path runs.

The physics is the model of `dynid.pipeline.dynamics.equations`, written out for one state:

- kinematics: body j's frame is its parent's moved by the joint's fixed origin and its motion
  about/along its axis (`dynid.pipeline.model.robot`);
- the bias c + g by the recursive Newton–Euler algorithm (Luh, Walker & Paul 1980; Siciliano
  et al., "Robotics: Modelling, Planning and Control", §7.5) in body frames, with the base
  accelerating at −g, forces about each body origin from its 10 standard parameters;
- B(q) by the composite-rigid-body algorithm (Walker & Orin 1982; Featherstone, "Rigid Body
  Dynamics Algorithms", §6.2): composite inertias about each body origin, then each column
  from the joint's unit twist;
- q̈ = (B + B_m)⁻¹ (u − c − g − F_v q̇ − F_c tanh(q̇/ε) − F_o) by Cholesky.

Tests compare it with the numpy dynamics and with Pinocchio (tests/test_sim_kernel.py).
Runs are independent: each has its own truth (perturbed parameters) and start state, and shares
the desired trajectory, feedforward and gains (the nominal controller on one time grid). They
are the SIMD lanes of the compiled arithmetic (the run axis innermost, `_jit`), in blocks of 4
lanes (one AVX2 vector of doubles) spread over threads (Python threads: the kernel releases the
GIL), so a batch of K runs costs far less than K single runs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from dynid.pipeline.common.parallel import map_threads
from dynid.pipeline.model.robot import JointKind, RobotModel


def available() -> bool:
    """True when numba can be imported (and DYNID_NO_JIT is not set)."""
    if os.environ.get("DYNID_NO_JIT"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class KernelModel:
    """A robot as plain arrays for the kernel; parameters carry a trailing run axis R.

    parents (n,) int64; kind (n,) int64 (0 revolute, 1 prismatic); r0 (n, 3, 3), p0 (n, 3)
    joint origins; axis (n, 3); inertials (R, n, 10) standard parameters; drives (R, n, 4)
    armature, viscous, Coulomb, offset; gravity (3,).
    """

    parents: np.ndarray
    kind: np.ndarray
    r0: np.ndarray
    p0: np.ndarray
    axis: np.ndarray
    inertials: np.ndarray
    drives: np.ndarray
    gravity: np.ndarray


def kernel_model(models: list[RobotModel]) -> KernelModel:
    """The arrays of `models` (same kinematics, e.g. perturbed copies of one robot)."""
    first = models[0]
    joints = first.joints
    return KernelModel(
        parents=np.asarray(first.parents, dtype=np.int64),
        kind=np.array([0 if j.kind is JointKind.REVOLUTE else 1 for j in joints], dtype=np.int64),
        r0=np.ascontiguousarray([j.origin[:3, :3] for j in joints], dtype=float),
        p0=np.ascontiguousarray([j.origin[:3, 3] for j in joints], dtype=float),
        axis=np.ascontiguousarray([j.axis for j in joints], dtype=float),
        inertials=np.ascontiguousarray([np.asarray(m.inertials, dtype=float) for m in models]),
        drives=np.ascontiguousarray([m.drive_array() for m in models]),
        gravity=np.asarray(first.gravity, dtype=float),
    )


BATCH_LANES = 4
"""Lanes of a block of runs (and of samples): one AVX2 vector of doubles. Two or more runs go
in blocks of 4 (the last padded), one block per thread at a time; one run alone is one lane."""


def forward_dynamics(
    km: KernelModel,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    eps: float,
    *,
    run: int = 0,
    lanes: int = 4,
) -> np.ndarray:
    """q̈ (N, n) of run `run` of `km` at states (N, n), for tests; tanh(q̇/ε) Coulomb friction.

    The N states are the lanes of blocks of `lanes`, so this exercises the vectorized lane loops.
    """
    from dynid.pipeline.sim import _jit as jit  # numba is imported on first use only

    def states(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=float)

    out, ok = jit.forward_dynamics(
        jit.lane_tag(lanes),
        states(q),
        states(qd),
        states(tau),
        km.parents,
        km.kind,
        km.r0,
        km.p0,
        km.axis,
        np.ascontiguousarray(km.inertials[run]),
        np.ascontiguousarray(km.drives[run]),
        km.gravity,
        float(eps),
    )
    out[~ok] = np.nan
    return out


def mass_and_gravity(km: KernelModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B + B_m) (N, n, n) and g (N, n) of run 0 of `km` at positions q (N, n)."""
    from dynid.pipeline.sim import _jit as jit  # numba is imported on first use only

    q = np.ascontiguousarray(q, dtype=float)
    count, n = q.shape
    inertia, grav = np.empty((count, n, n)), np.empty((count, n))
    # One lane, as a lone run's closed loop: a simulation compiles one set of kernels.
    tag = jit.lane_tag(1)

    def states(span: tuple[int, int]) -> None:
        jit.mass_and_gravity(
            tag,
            q,
            km.parents,
            km.kind,
            km.r0,
            km.p0,
            km.axis,
            km.inertials[0],
            km.drives[0],
            km.gravity,
            *span,
            inertia,
            grav,
        )

    # A thread's share at least a few thousand states: a thread costs more than a short range.
    threads = max(1, min(_threads(None), count // 4096))
    step = max(1, -(-count // threads))
    map_threads(states, [(lo, min(count, lo + step)) for lo in range(0, count, step)], workers=threads)
    return inertia, grav


@dataclass(frozen=True)
class KernelResult:
    """Closed-loop states x (R, 2n, K+1), unsaturated commands ubar (R, n, K+1), ok (R,) flags
    (False where a mass matrix was not positive definite)."""

    x: np.ndarray
    ubar: np.ndarray
    ok: np.ndarray


def closed_loop(
    km: KernelModel,
    eps: float,
    h: np.ndarray,
    substeps: int,
    xd: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    limit: np.ndarray,
    x0: np.ndarray,
    *,
    threads: int | None = None,
    lanes: int | None = None,
) -> KernelResult:
    """Integrate every run's closed loop over the control instants.

    h (K,) RK4 step of each period; xd (2n, K+1), ff (n, K+1) desired states and feedforward;
    kp, kd (n, n, K+1) or (n, n, 1) gains; limit (n,) effort limits (inf: none); x0 (R, 2n).
    The runs are the SIMD lanes of blocks of `lanes` (default: one alone, else `BATCH_LANES`),
    the blocks spread over at most `threads` threads (default numba's).
    """
    from dynid.pipeline.sim import _jit as jit  # numba is imported on first use only

    runs, n = km.inertials.shape[0], km.inertials.shape[1]
    if lanes is None:
        lanes = 1 if runs == 1 else BATCH_LANES
    steps = h.shape[0]
    x, ubar = np.empty((runs, 2 * n, steps + 1)), np.empty((runs, n, steps + 1))
    ok = np.ones(runs, dtype=np.bool_)
    tag = jit.lane_tag(lanes)
    args = (
        km.parents,
        km.kind,
        km.r0,
        km.p0,
        km.axis,
        km.inertials,
        km.drives,
        km.gravity,
        float(eps),
        np.ascontiguousarray(h, dtype=float),
        int(substeps),
        np.ascontiguousarray(xd.T),
        np.ascontiguousarray(ff.T),
        np.ascontiguousarray(kp.transpose(2, 0, 1)),
        np.ascontiguousarray(kd.transpose(2, 0, 1)),
        np.ascontiguousarray(limit, dtype=float),
        np.ascontiguousarray(x0, dtype=float),
    )

    def block(lo: int) -> None:
        jit.run_block(tag, *args, lo, min(runs, lo + lanes), x, ubar, ok)

    # Python threads over blocks (the kernel releases the GIL) rather than numba's parallel loop,
    # whose compilation took 3 s of the first run's 17 s.
    map_threads(block, range(0, runs, lanes), workers=_threads(threads))
    return KernelResult(x, ubar, ok)


def _threads(requested: int | None) -> int:
    """Threads for the kernel: `requested`, or numba's count (`numba.set_num_threads`), at most
    NUMBA_NUM_THREADS."""
    import numba

    most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set by numba.config at import
    return max(1, min(numba.get_num_threads() if requested is None else int(requested), most))


COMPILE_SECONDS = 10
"""About how long numba takes to compile the kernels once (measured on 2-core machines, first call
less warm call of a 60 s Panda simulate: 6 s for one run on a quiet one, 11.5 s (14.0 − 2.5) at
load average 1; --runs 8 also compiles the 4-lane set); later processes load them from numba's
cache."""


def compile_pending(runs: int) -> bool:
    """True when the kernels a batch of `runs` runs needs are not in numba's on-disk cache yet.

    Read from numba's cache index files (``__pycache__/_jit.<function>-<line>.py311.nbi``, or
    under NUMBA_CACHE_DIR): an index that is missing, or that numba drops because the source
    changed, or without an entry for this lane count, means numba will compile. False when
    numba is not installed or the index cannot be read (no note rather than a wrong one).
    """
    if not available():
        return False
    try:
        from dynid.pipeline.sim import _jit as jit

        needed: tuple[tuple[Any, int], ...] = (
            (jit.run_block, 1 if runs == 1 else BATCH_LANES),
            (jit.mass_and_gravity, 1),
        )
        for dispatcher, lanes in needed:
            index = dispatcher._cache._cache_file._load_index()  # numba's reader: {} when stale
            # Each key's signature starts with the lane tag, a tuple of `lanes` integers.
            if lanes not in {getattr(key[0][0], "count", None) for key in index}:
                return True
    except Exception:  # an unknown numba layout: say nothing
        return False
    return False
