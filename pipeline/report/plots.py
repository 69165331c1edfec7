"""Headless PNG rendering for the figures still drawn with matplotlib: the coupling and gravity
analysis of `dynid analyze` (`report.analysis_plots`). The identification report draws its
figures as inline SVG (`report.svg`) and never imports this module.

Uses matplotlib's object API with the Agg canvas (no pyplot, no global state, no display),
so reports render on servers and in batch jobs.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # A fixed layout: constrained layout costs more than drawing these figures.
    fig = Figure(figsize=(width, height), dpi=90)
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    # No timestamps in the metadata: the same model gives the same bytes.
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
