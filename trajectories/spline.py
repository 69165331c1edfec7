"""A closed cubic-spline path through waypoints, timed by toppra, repeated K times from rest to rest.

The path p(s) is scipy's periodic `CubicSpline` through q_s, w_1, …, w_M, q_s, with s the
cumulative chord length in joint space (rad or m), so p is C² and closes on itself:
p, p', p'' agree at s = 0 and s = L. toppra's time-optimal rest-to-rest law on p (constant
path acceleration between gridpoints, so q̈ jumps) is smoothed by a moving average of
width `window_s` (`dynid.trajectories.timing.SmoothTimeLaw`), which makes s̈, hence
q̈ = p'' ṡ² + p' s̈, continuous and returns it to 0 at both ends of each loop. A loop may be
played λ ≥ 1 times slower to fill a requested duration.

The trajectory is K such loops, each starting and ending at rest at q_s: periodic, and
q, q̇, q̈ continuous across loop boundaries (all derivatives vanish there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.errors import TrajectoryInfeasibleError
from dynid.trajectories.timing import SmoothTimeLaw

MIN_CHORD = 1e-6
"""Smallest chord between consecutive waypoints (rad or m); closer waypoints are spread apart."""


class ClosedSplinePath:
    """p(s): periodic cubic spline through q_s, waypoints, q_s; s ∈ [0, L] is chord length.

    Parameters
    ----------
    q_start : ndarray, shape (n,)
    waypoints : ndarray, shape (M, n)
    """

    def __init__(self, q_start: np.ndarray, waypoints: np.ndarray) -> None:
        from scipy.interpolate import CubicSpline

        q_start = np.asarray(q_start, dtype=float)
        waypoints = np.atleast_2d(np.asarray(waypoints, dtype=float))
        points = np.vstack([q_start, waypoints, q_start])
        chords = np.maximum(np.linalg.norm(np.diff(points, axis=0), axis=1), MIN_CHORD)
        self.q_start = q_start
        self.waypoints = waypoints
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        self.spline = CubicSpline(self.knots, points, bc_type="periodic")
        self._derivs = (self.spline, self.spline.derivative(1), self.spline.derivative(2))

    @property
    def length(self) -> float:
        """L, the path parameter at the end (the closed polygon's length)."""
        return float(self.knots[-1])

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.q_start.shape[0])

    @property
    def path_interval(self) -> tuple[float, float]:
        """(0, L)."""
        return (0.0, self.length)

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        """p(s), p'(s) or p''(s), shape (..., n)."""
        return self._derivs[order](np.asarray(s, dtype=float))


@dataclass(frozen=True)
class SplineTrajectory:
    """K loops of `path` timed by `law`, each from rest at q_s to rest at q_s.

    Attributes
    ----------
    path : ClosedSplinePath
    law : SmoothTimeLaw
        One loop's smoothed (and possibly slowed) time law; lasts `law.duration_s`.
    loops : int
        K.
    """

    path: ClosedSplinePath
    law: SmoothTimeLaw
    loops: int

    @property
    def loop_s(self) -> float:
        """Duration of one loop (s)."""
        return self.law.duration_s

    @property
    def duration_s(self) -> float:
        """K loops."""
        return self.loops * self.loop_s

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (N, n) at times t (N,), seconds; at rest at q_s outside [0, K·loop]."""
        t = np.asarray(t, dtype=float).reshape(-1)
        loop = self.loop_s
        local = np.clip(t, 0.0, self.duration_s)
        k = np.minimum(np.floor(local / loop), self.loops - 1)
        local = local - k * loop
        s, sd, sdd = self.law.states(local)
        # p is periodic: evaluate the end of the path as its start, which the spline holds exactly.
        s = np.where(s >= self.path.length, s - self.path.length, s)
        p1 = self.path(s, 1)
        q = self.path(s, 0)
        qd = p1 * sd[:, None]
        qdd = self.path(s, 2) * (sd**2)[:, None] + p1 * sdd[:, None]
        # Outside the motion the robot rests exactly at q_s (not at a rounded end of the last loop).
        rest = (t <= 0.0) | (t >= self.duration_s)
        q[rest], qd[rest], qdd[rest] = self.path.q_start, 0.0, 0.0
        return q, qd, qdd

    def to_dict(self) -> dict[str, object]:
        """JSON-ready description (waypoints, loop timing)."""
        return {
            "waypoints": self.path.waypoints.tolist(),
            "time_optimal_loop_s": self.law.law.duration_s,
            "smoothing_window_s": self.law.window_s,
            "slowdown": self.law.stretch,
            "loop_s": self.loop_s,
        }


def loop_law(raw: SmoothTimeLaw, loop_s: float | None) -> SmoothTimeLaw:
    """Slow `raw` so one loop lasts `loop_s` (None: keep the time-optimal loop).

    Raises
    ------
    TrajectoryInfeasibleError
        The time-optimal loop is longer than `loop_s`.
    """
    if loop_s is None:
        return raw
    if raw.duration_s > loop_s * (1.0 + 1e-12):
        raise TrajectoryInfeasibleError(
            f"the limits need {raw.duration_s:.4g} s per loop, more than the {loop_s:.4g} s "
            "the duration allows",
            hint="Raise --duration, lower --periods or relax the limits",
        )
    return raw.slowed(loop_s / raw.duration_s)
