"""Periodic finite Fourier series per joint, entered and left at rest through smooth ramps.

The periodic motion of joint j (Swevers et al., 1997, written with position amplitudes) is

    P_j(φ) = c_j + Σ_{l=1..H} [a_jl sin(2π l φ) + b_jl cos(2π l φ)],   φ = (t − T_r) / T_p,

with period T_p = 1 / f (`--base-frequency`) and H harmonics. The trajectory blends it
with the rest pose q_s through a window w(t):

    q(t) = q_s + w(t) (P(φ(t)) − q_s),

w rising from 0 to 1 over the ramp [0, T_r], equal to 1 for K whole periods, falling back
to 0 over the last T_r. w is the septic "smootherstep" S(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷,
whose first three derivatives vanish at both ends, so:

- q̇ = q̈ = 0 (and the jerk too) at t = 0 and t = D: the robot starts and ends at rest at q_s;
- q, q̇, q̈ are continuous everywhere (the ramps meet the periodic part with equal
  position, velocity and acceleration); between the ramps the motion is exactly periodic.

Because q is a convex combination of q_s and P(φ), it stays in any position box that
holds both: position limits need only be checked on one period of P.

Everything is linear in the coefficients: for a fixed set of sample times,
q = q₀(t) + E₀(t) X with X the (2H + 1, n) coefficient matrix, and likewise for q̇ and q̈.
`FourierBasis` holds these matrices so the optimizer evaluates a candidate with three
matrix products.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def smootherstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S(x), S'(x), S''(x) of the septic smootherstep, for x clipped to [0, 1].

    Evaluated as 1 − S(1 − x) above x = 1/2 (S is point-symmetric about (1/2, 1/2)), so that
    0 ≤ S ≤ 1 holds in floating point too and the rest pose is reached exactly.
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    upper = x > 0.5
    y = np.where(upper, 1.0 - x, x)
    y2 = y * y
    one = 1.0 - y
    s = y2 * y2 * (35.0 - 84.0 * y + 70.0 * y2 - 20.0 * y2 * y)
    ds = 140.0 * y2 * y * one**3
    dds = 420.0 * y2 * one * one * (1.0 - 2.0 * y)
    return np.where(upper, 1.0 - s, s), ds, np.where(upper, -dds, dds)


@dataclass(frozen=True)
class FourierTiming:
    """The time structure: ramp T_r, K periods of T_p, ramp T_r (seconds).

    The motion lasts D = 2 T_r + K T_p; samples after D (to fill a whole grid) are at rest.
    """

    period_s: float
    periods: int
    ramp_s: float

    @property
    def duration_s(self) -> float:
        """D = 2 T_r + K T_p."""
        return 2.0 * self.ramp_s + self.periods * self.period_s

    @property
    def base_frequency_hz(self) -> float:
        """f = 1 / T_p."""
        return 1.0 / self.period_s

    def window(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w(t), ẇ(t), ẅ(t), each shaped like t."""
        t = np.asarray(t, dtype=float)
        tr, d = self.ramp_s, self.duration_s
        s_in, ds_in, dds_in = smootherstep(t / tr)
        s_out, ds_out, dds_out = smootherstep((d - t) / tr)
        rising = t < tr
        falling = t > d - tr
        w = np.where(rising, s_in, np.where(falling, s_out, 1.0))
        dw = np.where(rising, ds_in / tr, np.where(falling, -ds_out / tr, 0.0))
        ddw = np.where(rising, dds_in / tr**2, np.where(falling, dds_out / tr**2, 0.0))
        return w, dw, ddw

    def phase(self, t: np.ndarray) -> np.ndarray:
        """φ(t) = (t − T_r) / T_p (periods since the end of the ramp-in)."""
        return (np.asarray(t, dtype=float) - self.ramp_s) / self.period_s


def harmonic_basis(phase: np.ndarray, harmonics: int, period_s: float) -> tuple[np.ndarray, ...]:
    """B, dB/dt, d²B/dt² at the phases, each (N, 2H + 1): columns 1, sin(2πlφ)..., cos(2πlφ)...."""
    phase = np.asarray(phase, dtype=float).reshape(-1)
    ell = np.arange(1, harmonics + 1, dtype=float)
    # Reduce the phase to [0, 1) first, so sin/cos of long trajectories keep full precision.
    theta = 2.0 * np.pi * np.outer(np.mod(phase, 1.0), ell)
    sin, cos = np.sin(theta), np.cos(theta)
    omega = 2.0 * np.pi * ell / period_s
    n = phase.shape[0]
    b0 = np.hstack([np.ones((n, 1)), sin, cos])
    b1 = np.hstack([np.zeros((n, 1)), cos * omega, -sin * omega])
    b2 = np.hstack([np.zeros((n, 1)), -sin * omega**2, -cos * omega**2])
    return b0, b1, b2


@dataclass(frozen=True)
class FourierBasis:
    """Affine maps from the coefficient matrix X (2H + 1, n) to q, q̇, q̈ at fixed times.

    q = q_rest ⊗ r0 + E0 X, q̇ = q_rest ⊗ r1 + E1 X, q̈ = q_rest ⊗ r2 + E2 X, with E* (N, 2H + 1)
    and r* (N,) the coefficients of the rest pose q_s.
    """

    t: np.ndarray
    e0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    r2: np.ndarray

    @classmethod
    def at(cls, timing: FourierTiming, harmonics: int, t: np.ndarray) -> FourierBasis:
        """The maps at sample times t (s), shape (N,)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        w, dw, ddw = timing.window(t)
        b0, b1, b2 = harmonic_basis(timing.phase(t), harmonics, timing.period_s)
        e0 = w[:, None] * b0
        e1 = dw[:, None] * b0 + w[:, None] * b1
        e2 = ddw[:, None] * b0 + 2.0 * dw[:, None] * b1 + w[:, None] * b2
        return cls(t, e0, e1, e2, 1.0 - w, -dw, -ddw)

    def states(
        self, coefficients: np.ndarray, q_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈, each (N, n), for coefficients X (2H + 1, n) and rest pose q_s (n,)."""
        x = np.asarray(coefficients, dtype=float)
        qs = np.asarray(q_start, dtype=float)[None, :]
        q = self.r0[:, None] * qs + self.e0 @ x
        qd = self.r1[:, None] * qs + self.e1 @ x
        qdd = self.r2[:, None] * qs + self.e2 @ x
        return q, qd, qdd


@dataclass(frozen=True)
class FourierTrajectory:
    """One member of the class: timing, rest pose and coefficients.

    Attributes
    ----------
    timing : FourierTiming
    q_start : ndarray, shape (n,)
        Rest pose at both ends (rad or m).
    coefficients : ndarray, shape (2H + 1, n)
        Row 0: offsets c_j; rows 1..H: sine amplitudes a_jl; rows H+1..2H: cosine amplitudes b_jl.
    """

    timing: FourierTiming
    q_start: np.ndarray
    coefficients: np.ndarray

    @property
    def harmonics(self) -> int:
        """H."""
        return (self.coefficients.shape[0] - 1) // 2

    def states(self, t: np.ndarray, *, chunk: int = 65536) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ (N, n) at times t (N,), seconds; at rest at q_s outside [0, D].

        Evaluated `chunk` samples at a time, so temporaries stay O(chunk) for long trajectories.
        """
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.timing.duration_s)
        n = self.q_start.shape[0]
        out = (np.empty((t.shape[0], n)), np.empty((t.shape[0], n)), np.empty((t.shape[0], n)))
        for start in range(0, t.shape[0], chunk):
            sl = slice(start, start + chunk)
            part = FourierBasis.at(self.timing, self.harmonics, t[sl]).states(self.coefficients, self.q_start)
            for target, values in zip(out, part, strict=True):
                target[sl] = values
        return out

    def scaled(self, alpha: float) -> FourierTrajectory:
        """The same motion with every excursion from q_s scaled by α: q_s + α (q − q_s).

        Still a member of the class (offsets move toward q_s, amplitudes scale), and the
        position, velocity and acceleration of the excursion scale exactly by α.
        """
        x = np.array(self.coefficients, dtype=float) * alpha
        x[0] += (1.0 - alpha) * self.q_start
        return FourierTrajectory(self.timing, self.q_start, x)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready coefficients (so a trajectory can be regenerated or reviewed)."""
        h = self.harmonics
        return {
            "offset": self.coefficients[0].tolist(),
            "sin": self.coefficients[1 : h + 1].T.tolist(),
            "cos": self.coefficients[h + 1 :].T.tolist(),
        }


class FourierPath:
    """The trajectory as a toppra geometric path with s = t (seconds) over one ramp–period–ramp.

    With K periods the states between the ramps repeat every period, so the set of states
    of the whole trajectory is the set of states of the trajectory with K = 1. toppra
    certifies that one; s = t means the requested time law is the uniform speed ṡ = 1.
    """

    def __init__(self, trajectory: FourierTrajectory) -> None:
        timing = trajectory.timing
        self._single = FourierTrajectory(
            FourierTiming(timing.period_s, 1, timing.ramp_s), trajectory.q_start, trajectory.coefficients
        )
        self._end = self._single.timing.duration_s

    def __call__(self, path_positions: np.ndarray | float, order: int = 0) -> np.ndarray:
        s = np.asarray(path_positions, dtype=float)
        values = self._single.states(np.atleast_1d(s))[order]
        return values[0] if s.ndim == 0 else values

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self._single.q_start.shape[0])

    @property
    def path_interval(self) -> np.ndarray:
        """[0, 2 T_r + T_p]."""
        return np.array([0.0, self._end])

    @property
    def waypoints(self) -> None:
        """An analytic path has no waypoints."""
        return None

    def eval(self, s: np.ndarray) -> np.ndarray:  # toppra's interface
        return self(s, 0)

    def evald(self, s: np.ndarray) -> np.ndarray:
        return self(s, 1)

    def evaldd(self, s: np.ndarray) -> np.ndarray:
        return self(s, 2)
