"""Figures of the report, rendered headless to PNG bytes.

Uses matplotlib's object API with the Agg canvas (no pyplot, no global state, no display),
so reports render on servers and in batch jobs.
"""

from __future__ import annotations

import io

import numpy as np


def _figure(width: float, height: float):  # type: ignore[no-untyped-def]
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # A fixed layout: constrained layout costs more than drawing these figures.
    fig = Figure(figsize=(width, height), dpi=90)
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:  # type: ignore[no-untyped-def]
    buf = io.BytesIO()
    # No timestamps in the metadata: the same model gives the same bytes.
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def torque_plot(
    t: np.ndarray, measured: np.ndarray, predicted: np.ndarray, joint_names: tuple[str, ...]
) -> bytes:
    """Measured vs predicted torque of every joint over time (one panel per joint).

    t : (k,) s; measured, predicted : (k, n).
    """
    n = len(joint_names)
    fig = _figure(9.0, 1.7 * n + 0.6)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    fig.subplots_adjust(
        left=0.12,
        right=0.98,
        top=1 - 0.25 / fig.get_figheight(),
        bottom=0.45 / fig.get_figheight(),
        hspace=0.12,
    )
    for i, ax in enumerate(axes):
        ax.plot(t, measured[:, i], lw=0.9, color="0.25", label="measured")
        ax.plot(t, predicted[:, i], lw=0.9, color="tab:orange", label="predicted")
        ax.set_ylabel(f"{joint_names[i]}\n[N·m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel("time [s]", fontsize=8)
    return _png(fig)


def residual_histograms(residuals: np.ndarray, joint_names: tuple[str, ...]) -> bytes:
    """Histogram of τ_measured − τ_predicted per joint, residuals (k, n)."""
    n = len(joint_names)
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig = _figure(2.4 * cols + 0.4, 2.0 * rows + 0.4)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    fig.subplots_adjust(
        left=0.07,
        right=0.98,
        top=1 - 0.3 / fig.get_figheight(),
        bottom=0.5 / fig.get_figheight(),
        wspace=0.3,
        hspace=0.6,
    )
    for i, ax in enumerate(axes):
        if i >= n:
            ax.set_axis_off()
            continue
        r = residuals[:, i]
        ax.hist(r[np.isfinite(r)], bins=40, color="tab:blue", alpha=0.8)
        ax.set_title(joint_names[i], fontsize=8)
        ax.set_xlabel("residual [N·m]", fontsize=7)
        ax.tick_params(labelsize=7)
    return _png(fig)


def rel_std_plot(names: tuple[str, ...], rel_std_pct: np.ndarray) -> bytes:
    """Bar chart of %σ per base parameter (log scale), with the 10 % and 30 % lines."""
    k = len(names)
    fig = _figure(9.0, max(2.5, 0.16 * k + 1.0))
    ax = fig.subplots()
    fig.subplots_adjust(
        left=0.28, right=0.98, top=1 - 0.2 / fig.get_figheight(), bottom=0.5 / fig.get_figheight()
    )
    vals = np.clip(np.where(np.isfinite(rel_std_pct), rel_std_pct, 1e6), 1e-3, 1e6)
    colors = ["tab:green" if v <= 10 else "tab:orange" if v <= 30 else "tab:red" for v in vals]
    y = np.arange(k)
    ax.barh(y, vals, color=colors)
    ax.set_yticks(y, names, fontsize=6)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.axvline(10, color="tab:orange", lw=0.8, ls="--")
    ax.axvline(30, color="tab:red", lw=0.8, ls="--")
    ax.set_xlabel("relative standard deviation %σ", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    return _png(fig)
