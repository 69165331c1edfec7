"""Figures of the coupling and gravity analysis (`dynid analyze`), headless PNG bytes like `plots`."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.report.plots import _figure, _png


def inertia_ranges(inertia: np.ndarray, armature: np.ndarray, joint_names: tuple[str, ...]) -> bytes:
    """Per joint, the distribution of M_ii = B_ii + B_m,ii over the sampled configurations (box plot),
    with the rotor's share B_m,ii marked. inertia (S, n)."""
    n = len(joint_names)
    fig = _figure(max(4.0, 1.0 * n + 2.0), 3.2)
    ax = fig.subplots()
    fig.subplots_adjust(left=0.16, right=0.98, top=0.9, bottom=0.2)
    ax.boxplot([inertia[:, i] for i in range(n)], showfliers=False)
    ax.scatter(
        np.arange(1, n + 1), armature, marker="_", s=300, color="tab:red", label="rotor B_m,ii", zorder=3
    )
    ax.set_xticks(np.arange(1, n + 1), joint_names, fontsize=7, rotation=20)
    ax.set_ylabel("M_ii [kg·m² or kg]", fontsize=8)
    ax.set_yscale("log" if np.all(inertia > 0) and inertia.max() > 20 * inertia.min() else "linear")
    ax.set_title("joint inertia over the workspace", fontsize=9)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    return _png(fig)


def coupling_matrix(coupling: np.ndarray, joint_names: tuple[str, ...]) -> bytes:
    """The largest normalized coupling |M_ij| / √(M_ii M_jj) of each pair over the workspace.

    coupling : (S, n, n).
    """
    n = len(joint_names)
    worst = coupling.max(axis=0) if coupling.size else np.zeros((n, n))
    fig = _figure(max(3.5, 0.7 * n + 2.0), max(3.0, 0.6 * n + 1.6))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.2, right=0.92, top=0.88, bottom=0.2)
    image = ax.imshow(worst, vmin=0.0, vmax=max(1e-12, float(worst.max())), cmap="viridis")
    fig.colorbar(image, ax=ax)
    for i in range(n):
        for j in range(n):
            if i != j:
                ax.text(j, i, f"{worst[i, j]:.2f}", ha="center", va="center", fontsize=7, color="w")
    ax.set_xticks(range(n), joint_names, fontsize=7, rotation=30)
    ax.set_yticks(range(n), joint_names, fontsize=7)
    ax.set_title("largest normalized coupling", fontsize=9)
    return _png(fig)


def gravity_loads(gravity: np.ndarray, effort: np.ndarray, joint_names: tuple[str, ...]) -> bytes:
    """Per joint, |g_i| over the workspace as a share of the effort limit (or in N·m when there is none)."""
    n = len(joint_names)
    scale = np.where(np.isfinite(effort) & (effort > 0), effort, 1.0)
    fig = _figure(max(4.0, 1.0 * n + 2.0), 3.2)
    ax = fig.subplots()
    fig.subplots_adjust(left=0.16, right=0.98, top=0.9, bottom=0.2)
    ax.boxplot([np.abs(gravity[:, i]) / scale[i] for i in range(n)], showfliers=False)
    limited = bool(np.all(np.isfinite(effort)))
    if limited:
        ax.axhline(1.0, color="tab:red", lw=0.8, ls="--")
    ax.set_xticks(np.arange(1, n + 1), joint_names, fontsize=7, rotation=20)
    ax.set_ylabel("|g_i| / effort limit" if limited else "|g_i| [N·m or N]", fontsize=8)
    ax.set_title("gravity load over the workspace", fontsize=9)
    ax.tick_params(labelsize=7)
    return _png(fig)
