"""Base parameters: the identifiable linear combinations of the standard parameters.

Gautier's numerical method. The regressor Y (standard columns) is stacked at random
states inside the joint limits; columns that are zero at every state have no effect on
the torques (e.g. a base-fixed link's mass) and are *structurally unidentifiable*. The
others are scaled to unit norm, so the rank decision does not depend on units (a column
in mm instead of m has the same rank), and QR with column pivoting
(`scipy.linalg.qr(..., pivoting=True)`) gives the numerical rank r with the **relative**
tolerance ``tol = rtol·|R₁₁|``, ``rtol = max(m, p)·eps`` by default (the
`numpy.linalg.matrix_rank` rule); `tol` and the singular values are recorded.

Which r columns carry the base parameters is then chosen greedily in a priority order
that mimics Khalil's regrouping: links from the base outwards, and within a link the
inertia terms and first moments before Iyy, mz and m. A column that is a combination of
the columns kept so far is *regrouped* into them. The result reads like the textbook:
``joint1.IzzR = joint1.Izz + 0.180625·joint2.m + …``. (If the greedy choice does not reach
the rank, which well-conditioned random states make unlikely, the pivot order is used.)

With Y_I the independent columns and Y_D = Y_I·K the others, Y·π = Y_I·(π_I + K·π_D), so
the base parameters are β = C·π with ``C[:, I] = 1``, ``C[:, D] = K``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import scipy.linalg
from dynid.pipeline.common.blas import blas_single_threaded
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.regressor import RegressorOptions, column_names, regressor
from dynid.pipeline.model.robot import RobotModel

# Within one link: inertia and first moments are kept, then Iyy, mz, m are regrouped
# (Khalil & Dombre, "Modeling, identification and control of robots", §12.5).
_LINK_PRIORITY: tuple[str, ...] = ("Ixx", "Ixy", "Ixz", "Iyz", "Izz", "mx", "my", "Iyy", "mz", "m")
_DRIVE_PRIORITY: tuple[str, ...] = ("Fv", "Fc", "Fo", "Ia")

_DISPLAY_TOL = 1e-9
"""Coefficients smaller than this (in column-normalized units) are numerical noise: not displayed."""


@dataclass(frozen=True, eq=False)
class BaseParameters(ArrayValue):
    """The map from the p standard parameters π to the r base parameters β = C·π.

    Attributes
    ----------
    column_names : tuple of str, length p
        The standard columns (`dynid.pipeline.dynamics.regressor.column_names`).
    independent : tuple of int, length r
        Indices of the columns that carry the base parameters, in selection order.
    names : tuple of str, length r
        Base-parameter names: the independent column's name, suffixed ``R`` when other
        columns are regrouped into it (Khalil's convention).
    combination : ndarray, shape (r, p)
        C, with β = C·π; ``Y[:, independent] @ C @ π == Y @ π``.
    unidentifiable : tuple of int
        Columns that are zero at every random state: no effect on the torques at all.
    rank : int
    rtol, tol : float
        Relative tolerance and the absolute threshold on |R_ii| of the column-normalized
        pivoted QR (``tol = rtol·|R₁₁|``).
    singular_values : ndarray, shape (p - len(unidentifiable),)
        Of the column-normalized random-state regressor (largest first).
    column_rms : ndarray, shape (p,)
        RMS of each standard column over the random-state rows: a unit-aware reference
        magnitude used to judge whether a log excites a column at all.
    n_states : int
        Number of random states the decision used.
    """

    column_names: tuple[str, ...]
    independent: tuple[int, ...]
    names: tuple[str, ...]
    combination: np.ndarray
    unidentifiable: tuple[int, ...]
    rank: int
    tol: float
    singular_values: np.ndarray
    rtol: float = 0.0
    column_rms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_states: int = 0

    @property
    def n_base(self) -> int:
        """Number of base parameters r."""
        return len(self.independent)

    @property
    def n_columns(self) -> int:
        """Number of standard columns p."""
        return len(self.column_names)

    def base_values(self, pi: np.ndarray) -> np.ndarray:
        """β = C·π for a standard parameter vector (p,) or a batch (..., p)."""
        return np.asarray(pi, dtype=float) @ self.combination.T

    def base_regressor(self, y: np.ndarray) -> np.ndarray:
        """The base regressor Y[:, independent] of a standard regressor (rows, p)."""
        return np.asarray(y)[:, list(self.independent)]

    def regrouped(self, i: int) -> tuple[int, ...]:
        """Standard columns (other than the independent one) that contribute to base parameter i."""
        return tuple(int(k) for k in _contributors(self, i) if k != self.independent[i])

    def describe(self, i: int, digits: int = 6) -> str:
        """Base parameter i as text, e.g. ``joint1.IzzR = joint1.Izz + 0.180625·joint2.m``.

        Coefficients are rounded to `digits` significant digits for display only.
        """
        terms = []
        for k in _contributors(self, i):
            c = float(self.combination[i, k])
            name = self.column_names[k]
            shown = f"{abs(c):.{digits}g}"
            terms.append(("-" if c < 0 else "+", name if shown == "1" else f"{shown}·{name}"))
        text = terms[0][1] if terms[0][0] == "+" else f"-{terms[0][1]}"
        for sign, term in terms[1:]:
            text += f" {sign} {term}"
        return f"{self.names[i]} = {text}"

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (model.json, .npz metadata)."""
        return {
            "column_names": list(self.column_names),
            "independent": list(self.independent),
            "names": list(self.names),
            "combination": self.combination.tolist(),
            "unidentifiable": list(self.unidentifiable),
            "rank": self.rank,
            "tol": self.tol,
            "rtol": self.rtol,
            "singular_values": self.singular_values.tolist(),
            "column_rms": self.column_rms.tolist(),
            "n_states": self.n_states,
            "definitions": [self.describe(i) for i in range(self.n_base)],
        }

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> BaseParameters:
        """Inverse of `to_dict` (raises KeyError/ValueError/TypeError on malformed data)."""
        names = tuple(str(s) for s in cast("list[object]", data["column_names"]))
        combination = np.asarray(data["combination"], dtype=float)
        independent = tuple(int(k) for k in cast("list[int]", data["independent"]))
        if combination.shape != (len(independent), len(names)):
            raise ValueError(
                f"combination has shape {combination.shape}, expected ({len(independent)}, {len(names)})"
            )
        if any(not 0 <= k < len(names) for k in independent):
            raise ValueError("independent column index out of range")
        rms = np.asarray(data.get("column_rms", []), dtype=float)
        return cls(
            column_names=names,
            independent=independent,
            names=tuple(str(s) for s in cast("list[object]", data["names"])),
            combination=combination,
            unidentifiable=tuple(int(k) for k in cast("list[int]", data["unidentifiable"])),
            rank=int(cast("int", data["rank"])),
            tol=float(cast("float", data["tol"])),
            rtol=float(cast("float", data.get("rtol", 0.0))),
            singular_values=np.asarray(data["singular_values"], dtype=float),
            column_rms=rms if rms.size == len(names) else np.ones(len(names)),
            n_states=int(cast("int", data.get("n_states", 0))),
        )


def _contributors(bp: BaseParameters, i: int) -> list[int]:
    """Columns with a non-negligible coefficient in base parameter i (independent one first)."""
    row = bp.combination[i]
    scale = bp.column_rms if bp.column_rms.size == row.size else np.ones_like(row)
    own = bp.independent[i]
    # Compare coefficients in column-normalized units: c·rms_k / rms_own is unit-free.
    ref = scale[own] if scale[own] > 0 else 1.0
    keep = np.flatnonzero(np.abs(row) * scale > _DISPLAY_TOL * ref)
    return [own] + [int(k) for k in keep if k != own]


def priority_order(column_names: tuple[str, ...]) -> list[int]:
    """Column order for the greedy choice: links base-outwards, Khalil's preferences within a link.

    Names are ``<joint>.<param>``; unknown suffixes keep their relative order at the end of
    their joint's inertial block.
    """
    joints: list[str] = []
    for name in column_names:
        joint = name.rpartition(".")[0]
        if joint not in joints:
            joints.append(joint)

    def key(k: int) -> tuple[int, int, int]:
        joint, _, param = column_names[k].rpartition(".")
        j = joints.index(joint)
        if param in _DRIVE_PRIORITY:
            return (j, 1 + _DRIVE_PRIORITY.index(param), k)
        rank = _LINK_PRIORITY.index(param) if param in _LINK_PRIORITY else len(_LINK_PRIORITY)
        return (j, 0, rank * 10_000 + k)

    # All inertial columns of every link come before the drive columns of the same link, and
    # links are processed in order, so a joint's armature is regrouped into its own link's Izz
    # when they are indistinguishable (a base joint with a vertical axis).
    return sorted(range(len(column_names)), key=key)


@blas_single_threaded
def base_parameters_from_matrix(
    w: np.ndarray,
    column_names: tuple[str, ...] | list[str],
    *,
    rtol: float | None = None,
    priority: list[int] | None = None,
) -> BaseParameters:
    """Base parameters of a stacked regressor evaluated at generic (random) states.

    Parameters
    ----------
    w : ndarray, shape (m, p)
        Regressor rows at states that excite every structural dependency (m ≫ p).
    column_names : sequence of str, length p
    rtol : float, optional
        Relative rank tolerance on the column-normalized pivoted QR; default max(m, p)·eps.
    priority : list of int, optional
        Column order for choosing the independent columns (default `priority_order`).

    Returns
    -------
    BaseParameters
    """
    w = np.asarray(w, dtype=float)
    names = tuple(column_names)
    m, p = w.shape
    _check_shape(len(names), m, p)
    norms = np.sqrt(np.einsum("ij,ij->j", w, w))
    rms = norms / np.sqrt(m)
    # A structural zero is exactly zero or round-off of the other terms: relative to the
    # largest column, far below any unit change (1e-7) a user could make.
    zero_tol = max(m, p) * np.finfo(float).eps * (norms.max() if p else 0.0)
    active = np.flatnonzero(norms > zero_tol)
    unidentifiable = tuple(int(k) for k in np.flatnonzero(norms <= zero_tol))
    if rtol is None:
        rtol = max(m, p) * np.finfo(float).eps
    if active.size == 0:
        return BaseParameters(
            names, (), (), np.zeros((0, p)), unidentifiable, 0, 0.0, np.zeros(0), rtol, rms, m
        )
    ws = w[:, active] / norms[active]
    _, r_fac, piv = scipy.linalg.qr(ws, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r_fac))
    tol = float(rtol * diag[0])
    rank = int(np.sum(diag > tol))
    singular = scipy.linalg.svdvals(r_fac)

    order = priority_order(names) if priority is None else list(priority)
    chosen = _chosen_columns(ws, active, order, piv, rank, tol)
    independent = [int(active[a]) for a in chosen]
    combination = _combination(ws, active, norms, chosen, p)
    provisional = BaseParameters(
        names,
        tuple(independent),
        tuple(names[k] for k in independent),
        combination,
        unidentifiable,
        rank,
        tol,
        singular,
        rtol,
        rms,
        m,
    )
    # Khalil's naming: a base parameter that regroups others gets the suffix R.
    base_names = tuple(
        names[k] + ("R" if provisional.regrouped(i) else "") for i, k in enumerate(independent)
    )
    return dataclasses.replace(provisional, names=base_names)


def _check_shape(n_names: int, m: int, p: int) -> None:
    if n_names != p:
        raise ValueError(f"{n_names} column names for {p} columns")
    if m < p:
        raise ValueError(f"need at least as many rows as columns to find the rank, got {m} < {p}")


def _chosen_columns(
    ws: np.ndarray, active: np.ndarray, order: list[int], piv: np.ndarray, rank: int, tol: float
) -> list[int]:
    """Positions among the `active` columns of the independent ones: greedy in `order`, else the pivots."""
    local = {int(k): a for a, k in enumerate(active)}
    chosen = _greedy(ws, [local[k] for k in order if k in local], rank, tol)
    if chosen is None:
        chosen = [int(a) for a in piv[:rank]]
    return chosen


def _combination(
    ws: np.ndarray, active: np.ndarray, norms: np.ndarray, chosen: list[int], p: int
) -> np.ndarray:
    """C (r, p): ones at the independent columns, the regrouping coefficients K at the dependent ones."""
    rank = len(chosen)
    independent = [int(active[a]) for a in chosen]
    dependent_local = [a for a in range(active.size) if a not in set(chosen)]
    q_i, r_i = np.linalg.qr(ws[:, chosen])
    combination = np.zeros((rank, p))
    combination[np.arange(rank), independent] = 1.0
    if dependent_local:
        k_scaled = scipy.linalg.solve_triangular(r_i, q_i.T @ ws[:, dependent_local])
        # Back to physical units: Y_D = Y_I·K with K = diag(1/d_I)·K_s·diag(d_D).
        dep = active[dependent_local]
        k_phys = k_scaled / norms[independent][:, None] * norms[dep][None, :]
        combination[:, dep] = k_phys
    return combination


def _greedy(ws: np.ndarray, order: list[int], rank: int, tol: float) -> list[int] | None:
    """Keep each column (in `order`) that is independent of those kept before it.

    Gram–Schmidt with re-orthogonalization on unit-norm columns; a column is independent
    when its distance to the span kept so far exceeds a threshold well above the rank
    tolerance (so a nearly dependent column is never preferred to a clearly independent
    one). Returns None when the count does not match `rank`.
    """
    threshold = max(np.sqrt(tol), 1e3 * tol)
    basis = np.empty((ws.shape[0], rank))
    kept: list[int] = []
    for a in order:
        v = ws[:, a].copy()
        for _ in range(2):
            if kept:
                b = basis[:, : len(kept)]
                v -= b @ (b.T @ v)
        norm = float(np.linalg.norm(v))
        if norm > threshold:
            if len(kept) == rank:
                return None
            basis[:, len(kept)] = v / norm
            kept.append(a)
    return kept if len(kept) == rank else None


def random_states(
    model: RobotModel, n_states: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random (q, q̇, q̈), each (n_states, n), uniform within the joint limits.

    Unbounded positions use ±π (revolute) or ±1 m (prismatic); unbounded rates use ±π rad/s
    and ±10 rad/s² (the values only need to be generic, column scaling removes their size).
    """
    n = model.n_dof
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    span = np.where(model.revolute_mask, np.pi, 1.0)
    lower = np.where(np.isfinite(lower), lower, -span)
    upper = np.where(np.isfinite(upper), upper, span)
    upper = np.where(upper > lower, upper, lower + 1e-3)
    vel = model.limit_array("velocity")
    vel = np.where(np.isfinite(vel) & (vel > 0), np.minimum(vel, np.pi), np.pi)
    acc = model.limit_array("acceleration")
    acc = np.where(np.isfinite(acc) & (acc > 0), np.minimum(acc, 10.0), 10.0)
    q = rng.uniform(lower, upper, size=(n_states, n))
    qd = rng.uniform(-vel, vel, size=(n_states, n))
    qdd = rng.uniform(-acc, acc, size=(n_states, n))
    return q, qd, qdd


@blas_single_threaded
def find_base_parameters(
    model: RobotModel,
    options: RegressorOptions | None = None,
    *,
    rng: np.random.Generator,
    n_samples: int | None = None,
    rtol: float | None = None,
    locked: tuple[int, ...] = (),
) -> BaseParameters:
    """Base parameters of `model` with the regressor columns selected by `options`.

    Parameters
    ----------
    model : RobotModel
    options : RegressorOptions, optional
        Drive columns (default: the regressor's default options).
    rng : numpy.random.Generator
        Source of the random states (seeded by the caller: deterministic).
    n_samples : int, optional
        Number of random states; default max(200, 4·p/n) so there are ≥ 4·p rows.
    rtol : float, optional
        Relative rank tolerance (default max(m, p)·eps).
    locked : tuple of int
        Joints held still (q̇ = q̈ = 0 at a random fixed position): the result then says
        what a log in which those joints never move can identify.

    Returns
    -------
    BaseParameters
    """
    opts = options if options is not None else RegressorOptions()
    names = column_names(model, opts)
    n = model.n_dof
    if n_samples is None:
        n_samples = max(200, int(np.ceil(4 * len(names) / n)))
    q, qd, qdd = random_states(model, n_samples, rng)
    for j in locked:
        q[:, j] = q[0, j]
        qd[:, j] = 0.0
        qdd[:, j] = 0.0
    w = regressor(model, q, qd, qdd, opts)
    return base_parameters_from_matrix(w, names, rtol=rtol)


def joint_supports(model: RobotModel, options: RegressorOptions, base: BaseParameters) -> list[np.ndarray]:
    """For each joint, the base columns (indices 0..r-1) that can be non-zero on its rows.

    Decided on the regressor at a few generic states (structural zeros are exact zeros).
    """
    rng = np.random.default_rng(12345)
    q, qd, qdd = random_states(model, 64, rng)
    y = regressor(model, q, qd, qdd, options).reshape(64, model.n_dof, -1)[:, :, list(base.independent)]
    scale = np.abs(y).max(axis=(0, 1))
    scale = np.where(scale > 0, scale, 1.0)
    peak = np.abs(y).max(axis=0) / scale  # (n, r)
    return [np.flatnonzero(peak[i] > 1e-12) for i in range(model.n_dof)]
