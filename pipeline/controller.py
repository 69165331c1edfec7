"""The simulated joint controller: decentralized PD with optional feedforward and torque saturation.

The law of the notes' identification experiment, at every control instant t_k and held
constant until the next one (zero-order hold)::

    u_k = sat( K_p (q_d − q) + K_D (q̇_d − q̇) + τ_ff(t_k) )

- **Gains from a bandwidth.** Each joint is tuned as if it were a decoupled double
  integrator with the inertia it sees at the start pose, b_ii = [B(q₀) + B_m]_ii of the
  *nominal* model (the robot file, which is what a control engineer has before
  identification): K_p,i = b_ii ω², K_D,i = 2 ζ b_ii ω with ω = 2π·bandwidth, so each
  joint's error dynamics would be critically damped (ζ = 1) at that bandwidth. Coupling
  and the pose dependence of B make the real loop differ; the simulator checks that the
  sampled loop is stable at the start pose and reports the tracking error it achieves.
- **Feedforward** uses the nominal model on the *desired* trajectory, so it is known
  before the run: `gravity` adds g(q_d) (the usual PD + gravity compensation of
  industrial arms during identification), `full` adds the nominal inverse dynamics
  (B + B_m)(q_d) q̈_d + c(q_d, q̇_d) + g(q_d) + friction(q̇_d).
- **Saturation** clips each command at the joint's effort limit (none when the robot file
  gives no limit).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from dynid.pipeline.errors import SimulationError
from dynid.pipeline.plant import Plant


class Feedforward(enum.Enum):
    """What the controller adds to the PD torque."""

    NONE = "none"
    GRAVITY = "gravity"
    FULL = "full"


@dataclass(frozen=True)
class PDGains:
    """Per-joint PD gains, shape (n,) each: K_p in N·m/rad (N/m), K_D in N·m·s/rad (N·s/m)."""

    kp: np.ndarray
    kd: np.ndarray

    def matrix(self) -> np.ndarray:
        """[diag(K_p), diag(K_D)], shape (n, 2n): u = K (x_d − x) with x = (q, q̇)."""
        return np.hstack([np.diag(self.kp), np.diag(self.kd)])


def bandwidth_gains(nominal: Plant, q0: np.ndarray, bandwidth_hz: float, damping_ratio: float) -> PDGains:
    """K_p = b_ii ω², K_D = 2 ζ b_ii ω from the nominal (B + B_m) at the start pose q0 (n,)."""
    if not (np.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise SimulationError(f"the bandwidth must be positive, got {bandwidth_hz} Hz")
    if not (np.isfinite(damping_ratio) and damping_ratio > 0):
        raise SimulationError(f"the damping ratio must be positive, got {damping_ratio}")
    inertia = nominal.mass_matrix(nominal.placements(np.asarray(q0, dtype=float).reshape(-1, 1)))[:, :, 0]
    b = np.diag(inertia).copy()
    omega = 2.0 * np.pi * bandwidth_hz
    return PDGains(kp=b * omega**2, kd=2.0 * damping_ratio * b * omega)


def feedforward_torque(
    nominal: Plant, kind: Feedforward, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray | None
) -> np.ndarray:
    """τ_ff along the desired trajectory, component-first (n, N).

    Parameters
    ----------
    q, qd, qdd : ndarray, shape (n, N)
        Desired positions, velocities, accelerations (qdd may be None unless kind is FULL).
    """
    if kind is Feedforward.NONE:
        return np.zeros_like(q)
    if kind is Feedforward.GRAVITY:
        return nominal.gravity(q)
    if qdd is None:
        raise SimulationError(
            "--feedforward full needs the trajectory's accelerations (qdd_<joint> columns)",
            hint="Use a trajectory written by `dynid trajectory`, or --feedforward gravity",
        )
    pl = nominal.placements(q)
    return np.einsum("ijn,jn->in", nominal.mass_matrix(pl), qdd) + nominal.bias(pl, qd)


def pd_command(
    gains: PDGains, q_des: np.ndarray, qd_des: np.ndarray, ff: np.ndarray, q: np.ndarray, qd: np.ndarray
) -> np.ndarray:
    """Unsaturated command K_p (q_d − q) + K_D (q̇_d − q̇) + τ_ff, component-first (n, N)."""
    return gains.kp[:, None] * (q_des - q) + gains.kd[:, None] * (qd_des - qd) + ff


def saturate(u: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Clip commands (n, N) to ±limit (n,) (inf: no limit)."""
    return np.clip(u, -limit[:, None], limit[:, None])
