"""Inertial coupling and gravity over the workspace (Siciliano et al., "Robotics: Modelling, Planning and
Control", §7.3 and §8.3: decentralized control and gain scheduling need the range of each joint's
inertia, its coupling to the others and the gravity load).

Over configurations drawn uniformly within the joint limits (±π for an unbounded revolute joint,
±1 m for a prismatic one), with M = B(q) + B_m:

- per joint, the range of M_ii (what a decentralized controller's gain must cover) and the share
  B_m,ii / M_ii of it the rotor carries;
- per pair, the largest normalized coupling |M_ij| / √(M_ii M_jj) and where it occurs;
- per entry of B, whether it is zero, constant or varying, and on which joints it depends (the
  structure the textbook reads off, e.g. b11(q2, q3) for the articulated 3R arm);
- per joint, the largest |g_i| against the effort limit and the joints g_i depends on;
- whether c(q, q̇) vanishes (it does exactly when B is constant).

An entry "depends on" joint k when redrawing q_k alone (at every sampled configuration) changes it
by more than the tolerance `tol` = 1e-10 × the largest M_ii (round-off of the recursions is ~1e-16 of
it). For the parallelogram arm the design condition m3·l2·lc3 = m4·l1·lc4 is also stated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from dynid.pipeline.dynamics.equations import coriolis_vector, gravity_vector, mass_matrix
from dynid.pipeline.estimation.base_params import random_states
from dynid.pipeline.model.parallelogram import KIND as PARALLELOGRAM
from dynid.pipeline.model.parallelogram import decoupling
from dynid.pipeline.model.robot import RobotModel

RTOL = 1e-10
"""Relative tolerance of "zero", "constant" and "depends on", times the largest M_ii."""


@dataclass(frozen=True)
class CouplingAnalysis:
    """The analysis of one robot over `samples` configurations (module docstring).

    robot : str
    joints : tuple of str, length n
    samples : int
    tol : float                       absolute tolerance used (kg·m² or kg)
    q : ndarray, shape (S, n)          the sampled configurations
    inertia : ndarray, shape (S, n)    M_ii at each configuration
    armature : ndarray, shape (n,)     B_m,ii
    coupling : ndarray, shape (S, n, n) |M_ij| / √(M_ii M_jj) (zero diagonal)
    entry_kind : tuple of tuple of str  "zero" | "constant" | "varying" per entry of B
    entry_depends : tuple of tuple of tuple of str  joints each entry of B depends on
    entry_range : ndarray, shape (n, n, 2)  min and max of B_ij (without B_m)
    gravity : ndarray, shape (S, n)     g(q) at each configuration
    gravity_depends : tuple of tuple of str
    effort : ndarray, shape (n,)        effort limits (inf when none)
    coriolis_max : float                max |c| at random (q, q̇) within the velocity limits
    closure : dict or None              for the parallelogram: the decoupling condition
    """

    robot: str
    joints: tuple[str, ...]
    samples: int
    tol: float
    q: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    coupling: np.ndarray
    entry_kind: tuple[tuple[str, ...], ...]
    entry_depends: tuple[tuple[tuple[str, ...], ...], ...]
    entry_range: np.ndarray
    gravity: np.ndarray
    gravity_depends: tuple[tuple[str, ...], ...]
    effort: np.ndarray
    coriolis_max: float
    closure: dict[str, object] | None = field(default=None)

    @property
    def constant_inertia(self) -> bool:
        """True when every entry of B is constant over the workspace."""
        return all(k != "varying" for row in self.entry_kind for k in row)

    @property
    def diagonal_inertia(self) -> bool:
        """True when every off-diagonal entry of B is zero."""
        n = len(self.joints)
        return all(self.entry_kind[i][j] == "zero" for i in range(n) for j in range(n) if i != j)

    def strongest_coupling(self) -> tuple[float, int, int, int]:
        """(largest normalized coupling, i, j, sample index)."""
        flat = int(np.argmax(self.coupling)) if self.coupling.size else 0
        s, i, j = np.unravel_index(flat, self.coupling.shape) if self.coupling.size else (0, 0, 0)
        return float(self.coupling.flat[flat]) if self.coupling.size else 0.0, int(i), int(j), int(s)

    def statements(self) -> list[str]:
        """The findings as sentences (for the reports)."""
        out = []
        if self.constant_inertia and self.diagonal_inertia:
            out.append(
                "B is diagonal and constant over the workspace: c ≡ 0 and the joints are "
                "inertially decoupled."
            )
        elif self.constant_inertia:
            out.append("B is constant over the workspace (so c ≡ 0), but not diagonal.")
        elif self.diagonal_inertia:
            out.append("B is diagonal but varies with the configuration.")
        else:
            out.append("B varies with the configuration and couples the joints.")
        decoupled = all(set(d) <= {self.joints[i]} for i, d in enumerate(self.gravity_depends))
        if decoupled:
            parts = ", ".join(
                f"g{i + 1}({self.joints[i]})" if d else f"g{i + 1} = 0"
                for i, d in enumerate(self.gravity_depends)
            )
            out.append(f"Gravity is decoupled: {parts}.")
        if self.closure is not None:
            cond = self.closure
            verdict = "holds" if cond["holds"] else "does not hold"
            out.append(
                f"Parallelogram design condition m3·l2·lc3 = m4·l1·lc4 {verdict} "
                f"({cond['lhs']:.6g} vs {cond['rhs']:.6g} kg·m²)"
                + (
                    ": B is then diagonal and constant, c ≡ 0 and g splits into g1(q1), g2(q2)."
                    if cond["holds"]
                    else f": b12 = {cond['b12_cos']:.6g}·cos(q2 − q1) kg·m² couples the joints."
                )
            )
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (the ``--json`` contract of ``dynid analyze``)."""
        n = len(self.joints)
        share = self.armature[None, :] / self.inertia
        joints = []
        for i, name in enumerate(self.joints):
            k = int(np.argmax(np.abs(self.gravity[:, i])))
            g_max = float(abs(self.gravity[k, i]))
            effort = float(self.effort[i])
            joints.append(
                {
                    "name": name,
                    "inertia_min": float(self.inertia[:, i].min()),
                    "inertia_max": float(self.inertia[:, i].max()),
                    "armature": float(self.armature[i]),
                    "rotor_share_min": float(share[:, i].min()),
                    "rotor_share_max": float(share[:, i].max()),
                    "gravity_max": g_max,
                    "gravity_max_at": self.q[k].tolist(),
                    "effort": effort if np.isfinite(effort) else None,
                    "gravity_effort_ratio": g_max / effort if np.isfinite(effort) else None,
                    "gravity_depends_on": list(self.gravity_depends[i]),
                }
            )
        pairs = []
        for i in range(n):
            for j in range(i + 1, n):
                s = int(np.argmax(self.coupling[:, i, j]))
                pairs.append(
                    {
                        "joints": [self.joints[i], self.joints[j]],
                        "max": float(self.coupling[s, i, j]),
                        "at": self.q[s].tolist(),
                    }
                )
        value, i, j, s = self.strongest_coupling()
        entries = [
            {
                "row": self.joints[i],
                "col": self.joints[j],
                "kind": self.entry_kind[i][j],
                "min": float(self.entry_range[i, j, 0]),
                "max": float(self.entry_range[i, j, 1]),
                "depends_on": list(self.entry_depends[i][j]),
            }
            for i in range(n)
            for j in range(i, n)
        ]
        return {
            "robot": self.robot,
            "samples": self.samples,
            "tol": self.tol,
            "joints": joints,
            "coupling": {
                "max": value,
                "joints": [self.joints[i], self.joints[j]] if n > 1 else [],
                "at": self.q[s].tolist(),
                "pairs": pairs,
            },
            "entries": entries,
            "constant_inertia": self.constant_inertia,
            "diagonal_inertia": self.diagonal_inertia,
            "coriolis_max": self.coriolis_max,
            "closure": self.closure,
            "statements": self.statements(),
        }


def _depends(
    func: Callable[[np.ndarray], np.ndarray],
    q: np.ndarray,
    alt: np.ndarray,
    base: np.ndarray,
    tol: float,
    names: tuple[str, ...],
) -> list[tuple[str, ...]]:
    """Per entry of func(q) (row-major), the joints whose redrawing changes it by more than tol."""
    changed = []
    for k in range(q.shape[1]):
        moved = q.copy()
        moved[:, k] = alt[:, k]
        changed.append(np.max(np.abs(func(moved) - base), axis=0) > tol)
    stack = np.stack(changed, axis=-1)  # entry shape + (n,)
    return [_names(stack[idx], names) for idx in np.ndindex(stack.shape[:-1])]


def _names(mask: np.ndarray, names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(names[k] for k in np.flatnonzero(mask))


def analyze_coupling(model: RobotModel, n_samples: int, rng: np.random.Generator) -> CouplingAnalysis:
    """Sample the workspace and analyze B, c and g (module docstring).

    Parameters
    ----------
    n_samples : int, ≥ 2
    rng : numpy.random.Generator
    """
    n = model.n_dof
    names = model.joint_names
    q, qd, _ = random_states(model, n_samples, rng)
    alt, _, _ = random_states(model, n_samples, rng)
    rigid = mass_matrix(model, q, armature=False)
    armature = model.drive_array()[:, 0]
    idx = np.arange(n)
    full = rigid.copy()
    full[:, idx, idx] += armature
    diag = full[:, idx, idx]
    tol = RTOL * float(np.max(np.abs(diag)))
    coupling = np.abs(full) / np.sqrt(diag[:, :, None] * diag[:, None, :])
    coupling[:, idx, idx] = 0.0
    low, high = rigid.min(axis=0), rigid.max(axis=0)
    depends = _depends(lambda x: mass_matrix(model, x, armature=False), q, alt, rigid, tol, names)
    kinds = []
    dep_rows = []
    for i in range(n):
        row_kind, row_dep = [], []
        for j in range(n):
            if max(abs(low[i, j]), abs(high[i, j])) <= tol:
                row_kind.append("zero")
            elif high[i, j] - low[i, j] <= tol:
                row_kind.append("constant")
            else:
                row_kind.append("varying")
            row_dep.append(depends[i * n + j])
        kinds.append(tuple(row_kind))
        dep_rows.append(tuple(row_dep))
    gravity = gravity_vector(model, q)
    g_scale = max(float(np.max(np.abs(gravity))), 1e-300)
    g_depends = _depends(lambda x: gravity_vector(model, x), q, alt, gravity, RTOL * g_scale, names)
    coriolis = coriolis_vector(model, q, qd)
    closure: dict[str, object] | None = None
    if model.closure is not None and model.closure.kind == PARALLELOGRAM:
        closure = {"kind": PARALLELOGRAM, **decoupling(model)}
    return CouplingAnalysis(
        robot=model.name,
        joints=names,
        samples=n_samples,
        tol=tol,
        q=q,
        inertia=diag,
        armature=armature,
        coupling=coupling,
        entry_kind=tuple(kinds),
        entry_depends=tuple(dep_rows),
        entry_range=np.stack([low, high], axis=-1),
        gravity=gravity,
        gravity_depends=tuple(tuple(d) for d in g_depends),
        effort=model.limit_array("effort"),
        coriolis_max=float(np.max(np.abs(coriolis))),
        closure=closure,
    )
