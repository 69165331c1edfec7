"""The simulated joint controller: decentralized PD with optional feedforward and torque saturation.

The PD law that executes an identification trajectory (Siciliano et al., "Robotics: Modelling,
Planning and Control", 2009, Sec. 7.4; PD with feedforward, Ch. 8), at every control instant
t_k and held constant until the next one (zero-order hold)::

    u_k = sat( K_p (q_d − q) + K_D (q̇_d − q̇) + τ_ff(t_k) )

- **Gains from a bandwidth.** With ω = 2π·bandwidth and the *nominal* inertia (robot file:
  what a control engineer has before identification), the gains are inertia-shaped so that
  the linearized error dynamics B ë + K_D ė + K_p e = 0 split into n identical critically
  damped (ζ = 1) modes of bandwidth ω, whatever the inertial coupling:

  - ``scheduled`` (default): K_p(t) = ω² B_nom(q_d(t)), K_D(t) = 2ζω B_nom(q_d(t)), the
    nominal (B + B_m) along the *desired* trajectory (known before the run, like the
    feedforward);
  - ``full``: the constant matrices ω² B₀, 2ζω B₀ with B₀ = B_nom(q_d(0));
  - ``diagonal``: the decentralized textbook rule K_p,i = ω² b_ii, K_D,i = 2ζω b_ii with
    b_ii = [B₀]_ii.

  Why scheduled by default: constant gains are only right near the pose they were computed
  at. On arms modelled without rotor inertia (the shipped UR5 and Panda URDFs have none),
  B(q) is far from diagonal and varies strongly, so a constant K makes some modes of
  B(q)⁻¹K much faster than ω, and the loop sampled at the control rate goes unstable: on the
  Panda at mid-range two nearly aligned axes give an eigenvalue 77 of B₀⁻¹ diag(B₀)
  (diagonal gains, unstable at 10 Hz and 1 kHz), and moving 1 rad away from the start makes
  B₀ up to 22 times B(q) in one direction (full constant gains, unstable too). Real
  geared arms escape this because their large reflected rotor inertia makes B nearly
  diagonal and constant; there `diagonal` is the realistic choice.
  The simulator checks the sampled loop's stability along the trajectory before running
  and reports the tracking error it achieves.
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
from dynid.pipeline.dynamics import equations as dynamics
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.sim.plant import Plant


class Feedforward(enum.Enum):
    """What the controller adds to the PD torque."""

    NONE = "none"
    GRAVITY = "gravity"
    FULL = "full"


class GainStructure(enum.Enum):
    """How `--bandwidth` turns into gains (see the module docstring)."""

    SCHEDULED = "scheduled"
    FULL = "full"
    DIAGONAL = "diagonal"


@dataclass(frozen=True)
class GainSchedule:
    """PD gain matrices K_p, K_D (n, n) at every control instant (constant or scheduled).

    Attributes
    ----------
    structure : GainStructure
    omega, zeta : bandwidth (rad/s) and damping ratio of the bandwidth rule
    nominal : Plant of the nominal robot (for the scheduled inertia)
    b0 : (n, n) nominal (B + B_m) at the start pose
    kp_fixed, kd_fixed : (n, n) explicit constant gains replacing the rule, or None
    """

    structure: GainStructure
    omega: float
    zeta: float
    nominal: Plant
    b0: np.ndarray
    kp_fixed: np.ndarray | None = None
    kd_fixed: np.ndarray | None = None

    @property
    def is_zero(self) -> bool:
        """True when both gains are explicitly zero (an open-loop run)."""
        return (
            self.kp_fixed is not None
            and self.kd_fixed is not None
            and not np.any(self.kp_fixed)
            and not np.any(self.kd_fixed)
        )

    def at(self, q_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """K_p, K_D at desired positions q_des (n, W): shape (n, n, W), or (n, n, 1) when constant."""
        if self.kp_fixed is not None and self.kd_fixed is not None:
            return self.kp_fixed[:, :, None], self.kd_fixed[:, :, None]
        if self.structure is GainStructure.SCHEDULED:
            inertia = self.nominal.mass_matrix(np.ascontiguousarray(q_des))
        elif self.structure is GainStructure.FULL:
            inertia = self.b0[:, :, None]
        else:
            inertia = np.diag(np.diag(self.b0))[:, :, None]
        kp = self.kp_fixed[:, :, None] if self.kp_fixed is not None else self.omega**2 * inertia
        kd = (
            self.kd_fixed[:, :, None] if self.kd_fixed is not None else 2.0 * self.zeta * self.omega * inertia
        )
        return kp, kd


def gain_schedule(
    nominal: Plant,
    q0: np.ndarray,
    bandwidth_hz: float,
    damping_ratio: float,
    structure: GainStructure = GainStructure.SCHEDULED,
    *,
    kp: np.ndarray | None = None,
    kd: np.ndarray | None = None,
) -> GainSchedule:
    """The bandwidth rule at ω = 2π·bandwidth, with optional explicit per-joint gains kp, kd (n,)."""
    if not (np.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise SimulationError(f"the bandwidth must be positive, got {bandwidth_hz} Hz")
    if not (np.isfinite(damping_ratio) and damping_ratio > 0):
        raise SimulationError(f"the damping ratio must be positive, got {damping_ratio}")
    b0 = nominal.mass_matrix(np.asarray(q0, dtype=float).reshape(-1, 1))[:, :, 0]
    return GainSchedule(
        structure=structure,
        omega=2.0 * np.pi * bandwidth_hz,
        zeta=damping_ratio,
        nominal=nominal,
        b0=b0,
        kp_fixed=None if kp is None else np.diag(np.asarray(kp, dtype=float)),
        kd_fixed=None if kd is None else np.diag(np.asarray(kd, dtype=float)),
    )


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
        return nominal.gravity_torque(q)
    if qdd is None:
        raise SimulationError(
            "--feedforward full needs the trajectory's accelerations (qdd_<joint> columns)",
            hint="Use a trajectory written by `dynid trajectory`, or --feedforward gravity",
        )
    return np.ascontiguousarray(
        dynamics.inverse_dynamics(nominal.model, q.T, qd.T, qdd.T, coulomb_eps=nominal.coulomb_eps).T
    )


def pd_command(
    kp: np.ndarray,
    kd: np.ndarray,
    q_des: np.ndarray,
    qd_des: np.ndarray,
    ff: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
) -> np.ndarray:
    """Unsaturated command K_p (q_d − q) + K_D (q̇_d − q̇) + τ_ff, component-first (n, W).

    kp, kd : (n, n, W) or (n, n, 1) gain matrices at each instant.
    """
    return np.einsum("ijw,jw->iw", kp, q_des - q) + np.einsum("ijw,jw->iw", kd, qd_des - qd) + ff


def saturate(u: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Clip commands (n, N) to ±limit (n,) (inf: no limit)."""
    return np.clip(u, -limit[:, None], limit[:, None])
