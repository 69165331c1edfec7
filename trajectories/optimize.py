"""Multi-start constrained minimization with a deterministic evaluation budget.

The problem is `evaluate(x) -> (f, g)`: the objective and a vector of constraints that are
feasible when g ≥ 0. scipy's SLSQP runs from each start in turn; gradients of f and g are
forward differences computed together (one evaluation gives both), so a gradient costs
len(x) + 1 evaluations.

Stopping. The *evaluation budget* (`Budget.max_evaluations`) is the stopping criterion: it
makes the result a function of the random seed and the settings only, so two runs give the same
trajectory. `Budget.max_time_s` is a safety cap for slow machines: when it stops the run
first, the result depends on the machine's speed, and the summary says so
(``stopped_by: "max_time"``). The best *feasible* point evaluated so far is always the
result, so stopping early never returns a point outside the constraints.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.common.progress import track

Evaluate = Callable[[np.ndarray], tuple[float, np.ndarray]]

NEAR_FEASIBLE = 0.25
"""How far outside (in g = 1 − ratio²) an iterate may be to be kept as a `near_feasible` candidate."""

NEAR_KEPT = 4
"""How many near-feasible candidates are kept."""

FEASIBILITY_TOL = -1e-6
"""A point counts as feasible when min(g) ≥ this.

SLSQP converges onto active constraints to within round-off, on either side; the problems'
constraints are tightened (1 %) well beyond this slack, and the final trajectory is checked
on every sample against the real limits.
"""


@dataclass(frozen=True)
class Budget:
    """How long the optimizer may run: evaluations (deterministic) and a wall-clock cap (safety)."""

    max_evaluations: int
    max_time_s: float | None = None


@dataclass(frozen=True)
class OptimizationResult:
    """Outcome of `minimize_multistart`.

    Attributes
    ----------
    x : ndarray
        Best feasible point evaluated.
    objective : float
        Its objective.
    n_evaluations : int
    stopped_by : str
        "converged" (every start ran to SLSQP's tolerance), "budget" or "max_time".
    start_objectives : tuple of float
        Objective at each start.
    near_feasible : tuple of ndarray
        Iterates slightly outside the constraints (min g ≥ −`NEAR_FEASIBLE`) with a better
        objective than `x`, best first: a problem whose optimum lies on its constraints
        (e.g. D-optimality, which rewards amplitude) may end a short budget on such points,
        and the caller can pull them inside (see `FourierProblem.scale_to_feasible`).
    """

    x: np.ndarray
    objective: float
    n_evaluations: int
    stopped_by: str
    start_objectives: tuple[float, ...]
    near_feasible: tuple[np.ndarray, ...] = ()


class _Stop(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class _Tracker:
    """Counts evaluations, caches them, keeps the best feasible point, enforces the budget."""

    def __init__(self, evaluate: Evaluate, budget: Budget, desc: str) -> None:
        self._evaluate = evaluate
        self.budget = budget
        self.count = 0
        self.limit = budget.max_evaluations
        self.best_x: np.ndarray | None = None
        self.best_f = np.inf
        self._cache: dict[bytes, tuple[float, np.ndarray]] = {}
        self._order: list[bytes] = []
        self._grad_key: bytes | None = None
        self._grad: tuple[np.ndarray, np.ndarray] | None = None
        self._in_gradient = False
        self.near: list[tuple[float, int, np.ndarray]] = []
        self._t0 = time.monotonic()
        self._bar: Iterator[int] = iter(
            track(range(budget.max_evaluations), total=budget.max_evaluations, desc=desc, unit="eval")
        )

    def close(self) -> None:
        close = getattr(self._bar, "close", None)
        if close is not None:
            close()

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        key = np.asarray(x, dtype=float).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        if self.count >= min(self.limit, self.budget.max_evaluations):
            raise _Stop("budget")
        if self.budget.max_time_s is not None and time.monotonic() - self._t0 > self.budget.max_time_s:
            raise _Stop("max_time")
        self.count += 1
        next(self._bar, None)
        f, g = self._evaluate(np.array(x, dtype=float))
        g = np.asarray(g, dtype=float)
        worst = g.min() if g.size else 0.0
        if np.isfinite(f) and worst >= FEASIBILITY_TOL and f < self.best_f:
            self.best_f, self.best_x = float(f), np.array(x, dtype=float)
        elif np.isfinite(f) and not self._in_gradient and worst >= -NEAR_FEASIBLE:
            # Iterates and line-search points only: difference steps add nothing new.
            self.near.append((float(f), self.count, np.array(x, dtype=float)))
            self.near.sort(key=lambda item: (item[0], item[1]))
            del self.near[NEAR_KEPT:]
        self._cache[key] = (float(f), g)
        self._order.append(key)
        if len(self._order) > 4 * (len(x) + 2):
            self._cache.pop(self._order.pop(0), None)
        return float(f), g

    def gradients(self, x: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(x, dtype=float).tobytes()
        if key == self._grad_key and self._grad is not None:
            return self._grad
        f0, g0 = self(x)
        df = np.empty(len(x))
        dg = np.empty((g0.size, len(x)))
        self._in_gradient = True
        try:
            for i in range(len(x)):
                xi = np.array(x, dtype=float)
                xi[i] += step
                fi, gi = self(xi)
                df[i] = (fi - f0) / step
                dg[:, i] = (gi - g0) / step
        finally:
            self._in_gradient = False
        self._grad_key, self._grad = key, (df, dg)
        return df, dg


def minimize_multistart(
    evaluate: Evaluate,
    starts: list[np.ndarray],
    bounds: list[tuple[float, float]],
    budget: Budget,
    *,
    desc: str = "optimizing",
    step: float = 1e-6,
    ftol: float = 1e-7,
) -> OptimizationResult:
    """Minimize f(x) subject to g(x) ≥ 0 from each start in turn with SLSQP, within `budget`.

    Parameters
    ----------
    evaluate : callable x -> (f, g)
    starts : list of ndarray
        Feasible starting points, best first (the first gets evaluated first).
    bounds : list of (low, high), one per variable
    budget : Budget
    desc : progress-bar label (stderr)
    step : forward-difference step (in the variables' own units)
    ftol : SLSQP's relative tolerance on f

    Returns
    -------
    OptimizationResult
    """
    tracker = _Tracker(evaluate, budget, desc)
    stopped_by = "converged"
    start_values: list[float] = []
    try:
        for x0 in starts:
            start_values.append(tracker(x0)[0])
        for k, x0 in enumerate(starts):
            # Each start gets an equal share of what is left, so budget an early start does
            # not use carries over to the later ones.
            remaining = budget.max_evaluations - tracker.count
            tracker.limit = tracker.count + remaining // (len(starts) - k)
            try:
                _local_search(tracker, x0, bounds, step, ftol)
            except _Stop as stop:
                if stop.reason == "max_time":
                    raise
                stopped_by = "budget"
    except _Stop as stop:
        stopped_by = stop.reason
    finally:
        tracker.close()
    return _result(tracker, starts, start_values, stopped_by)


def _local_search(
    tracker: _Tracker, x0: np.ndarray, bounds: list[tuple[float, float]], step: float, ftol: float
) -> None:
    """One SLSQP search from x0 through `tracker` (which keeps the best point; raises `_Stop`)."""
    from scipy.optimize import minimize

    def f(x: np.ndarray) -> float:
        return tracker(x)[0]

    def df(x: np.ndarray) -> np.ndarray:
        return tracker.gradients(x, step)[0]

    def g(x: np.ndarray) -> np.ndarray:
        return tracker(x)[1]

    def dg(x: np.ndarray) -> np.ndarray:
        return tracker.gradients(x, step)[1]

    minimize(  # type: ignore[call-overload]  # scipy-stubs: a constraint's fun is scalar; SLSQP takes vectors
        f,
        np.array(x0, dtype=float),
        jac=df,
        method="SLSQP",
        bounds=bounds,
        constraints=[{"type": "ineq", "fun": g, "jac": dg}],
        options={"maxiter": 100_000, "ftol": ftol},
    )


def _result(
    tracker: _Tracker, starts: list[np.ndarray], start_values: list[float], stopped_by: str
) -> OptimizationResult:
    """The best feasible point found, or the best start when no point was feasible."""
    if tracker.best_x is None:
        best = int(np.argmin(start_values)) if start_values else 0
        return OptimizationResult(
            np.array(starts[best]),
            float(start_values[best]) if start_values else np.inf,
            tracker.count,
            stopped_by,
            tuple(start_values),
        )
    near = tuple(x for f, _, x in tracker.near if f < tracker.best_f)
    return OptimizationResult(
        tracker.best_x, tracker.best_f, tracker.count, stopped_by, tuple(start_values), near
    )
