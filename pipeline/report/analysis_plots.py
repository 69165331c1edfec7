"""Figures of the coupling and gravity analysis (`dynid analyze`), inline SVG like the
identification report's (`report.charts`): no plotting library."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.report import charts


def inertia_ranges(inertia: np.ndarray, armature: np.ndarray, joint_names: tuple[str, ...]) -> str:
    """Per joint, the distribution of M_ii = B_ii + B_m,ii over the sampled configurations (box plot),
    with the rotor's share B_m,ii marked. inertia (S, n)."""
    n = len(joint_names)
    log = bool(np.all(inertia > 0) and inertia.max() > 20 * inertia.min())
    return charts.box_plot(
        [inertia[:, i] for i in range(n)],
        joint_names,
        "M_ii [kg·m² or kg]",
        "joint inertia over the workspace",
        marks=np.asarray(armature, dtype=float),
        mark_label="rotor B_m,ii",
        log=log,
    )


def coupling_matrix(coupling: np.ndarray, joint_names: tuple[str, ...]) -> str:
    """The largest normalized coupling |M_ij| / √(M_ii M_jj) of each pair over the workspace.

    coupling : (S, n, n).
    """
    n = len(joint_names)
    worst = coupling.max(axis=0) if coupling.size else np.zeros((n, n))
    return charts.heatmap(worst, joint_names, "largest normalized coupling")


def gravity_loads(gravity: np.ndarray, effort: np.ndarray, joint_names: tuple[str, ...]) -> str:
    """Per joint, |g_i| over the workspace as a share of the effort limit (or in N·m when there is none)."""
    n = len(joint_names)
    scale = np.where(np.isfinite(effort) & (effort > 0), effort, 1.0)
    limited = bool(np.all(np.isfinite(effort)))
    return charts.box_plot(
        [np.abs(gravity[:, i]) / scale[i] for i in range(n)],
        joint_names,
        "|g_i| / effort limit" if limited else "|g_i| [N·m or N]",
        "gravity load over the workspace",
        hline=1.0 if limited else None,
    )
