"""More figures as inline SVG, on `svg`'s panels: the per-joint fit (torque, residual strip, q̇),
grouped and flag-coloured bar charts, box plots and a heat map (the `dynid analyze` figures).

Margins come from the labels' lengths (`svg.text_width`), so no label leaves its figure.
"""

from __future__ import annotations

import html
import math

import numpy as np
from dynid.pipeline.report.svg import (
    _FONT,
    _INK,
    BARS,
    FLAG_COLORS,
    MEASURED,
    PREDICTED,
    _f,
    _legend,
    _limits,
    _Panel,
    _svg,
    left_margin,
    log_ticks,
    nice_ticks,
    text_width,
)

RESIDUAL, VELOCITY, VALIDATION = "#d62728", "#1f77b4", "#9467bd"
FLAG_INDEX = {"ok": 0, "caution": 1, "poor": 2}
"""Index into `svg.FLAG_COLORS` of each flag of `ModelFile.flags`."""


def _text(
    x: float, y: float, text: str, *, size: float = 10, anchor: str = "start", bold: bool = False
) -> str:
    weight = " font-weight='600'" if bold else ""
    return (
        f"<text x='{x:.1f}' y='{y:.1f}' text-anchor='{anchor}' font-size='{size:g}'{weight} {_FONT}>"
        f"{html.escape(text)}</text>"
    )


def fit_window(t: np.ndarray, measured: np.ndarray, fraction: float = 0.15) -> tuple[int, int]:
    """The half-open sample range [i0, i1) of about `fraction` of the trace where the measured
    torques vary most (each joint's variance in the window over its variance overall, summed):
    the stretch where a misfit would show. The whole trace when it is short."""
    k = t.size
    m = max(round(fraction * k), 50)
    if k <= m:
        return 0, k
    x = np.asarray(measured, dtype=float).reshape(k, -1)
    x = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x * x, axis=0)])
    s1, s2 = c1[m:] - c1[:-m], c2[m:] - c2[:-m]
    score = (s2 / m - (s1 / m) ** 2).sum(axis=1)
    i0 = int(np.argmax(score))
    return i0, i0 + m


def joint_fit_plot(
    t: np.ndarray,
    measured: np.ndarray,
    predicted: np.ndarray,
    velocity: np.ndarray | None,
    title: str,
    unit: str = "N·m",
) -> str:
    """One joint over time: measured and predicted torque, the residual τ − τ̂ on its own scale
    underneath, and q̇ below it when the trace has velocities. t, measured, predicted, velocity : (k,)."""
    residual = measured - predicted
    strips: list[tuple[str, list[tuple[np.ndarray, str, float]], tuple[float, float]]] = [
        (
            f"τ [{unit}]",
            [(measured, MEASURED, 1.0), (predicted, PREDICTED, 1.0)],
            _limits(measured, predicted),
        ),
        (f"τ−τ̂ [{unit}]", [(residual, RESIDUAL, 0.9)], _limits(residual, [0.0])),
    ]
    if velocity is not None:
        strips.append(("q̇ [rad/s]", [(velocity, VELOCITY, 0.9)], _limits(velocity, [0.0])))
    heights = [130.0, 72.0, 72.0][: len(strips)]
    yticks = [
        nice_ticks(*lim, count=5 if h > 100 else 4) for (_, _, lim), h in zip(strips, heights, strict=True)
    ]
    left = max(
        left_margin([_f(v) for v in ticks], label)
        for ticks, (label, _, _) in zip(yticks, strips, strict=True)
    )
    width, right, top, gap = 860.0, 24.0, 30.0, 8.0
    xlim = (float(t.min()), float(t.max())) if t.size > 1 and t.max() > t.min() else (0.0, 1.0)
    xticks = nice_ticks(*xlim, count=8)
    body = [
        _text(left, 14, title, size=11, bold=True),
        _legend(
            [
                ("line", MEASURED, "measured"),
                ("line", PREDICTED, "predicted"),
                ("line", RESIDUAL, "residual"),
            ],
            width - right - 290,
            12.0,
        ),
    ]
    y = top
    for k, ((label, series, lim), h, ticks) in enumerate(zip(strips, heights, yticks, strict=True)):
        ylim = (min(lim[0], float(ticks[0])), max(lim[1], float(ticks[-1])))
        p = _Panel(left, y, width - left - right, h, xlim, ylim)
        last = k == len(strips) - 1
        body.append(p.frame(xticks, ticks, xlabels=last, ylabel=label, xlabel="time [s]" if last else ""))
        if k > 0:
            body.append(p.hline(0.0, _INK, 0.5))
        body.extend(p.path(t, s, color, w) for s, color, w in series)
        y += h + gap
    return _svg(width, y - gap + 34.0, body, title)


def grouped_bars(
    categories: tuple[str, ...],
    series: list[tuple[str, np.ndarray, str]],
    ylabel: str,
    title: str,
) -> str:
    """Vertical bars, one group per category and one bar per series (label, values (n,), colour)."""
    n, s = len(categories), max(len(series), 1)
    vals = np.concatenate([np.asarray(v, dtype=float) for _, v, _ in series]) if series else np.zeros(1)
    hi = float(np.nanmax(np.where(np.isfinite(vals), vals, 0.0))) if vals.size else 1.0
    yticks = nice_ticks(0.0, max(hi, 1e-12) * 1.08, count=5)
    ytext = [_f(v) for v in yticks]
    rotate = any(text_width(c, 9) > 60 for c in categories)
    bottom = 20.0 + (max((text_width(c, 9) for c in categories), default=0.0) * 0.72 if rotate else 14.0)
    left, right, top, ph = left_margin(ytext, ylabel), 24.0, 34.0, 170.0
    group = max(70.0, 14.0 * s + 30.0)
    width = max(left + n * group + right, 420.0)
    ytop = max(float(yticks[-1]), max(hi, 1e-12) * 1.08)
    p = _Panel(left, top, width - left - right, ph, (0.0, float(n)), (0.0, ytop))
    body = [
        _text(left, 14, title, size=11, bold=True),
        _legend([("box", c, label) for label, _, c in series], left + 4, 26.0),
        p.frame([], yticks, xlabels=False, ylabel=ylabel, ytext=ytext),
    ]
    bw = (p.w / max(n, 1) - 16.0) / s
    for k, (_, values, color) in enumerate(series):
        v = np.where(np.isfinite(values), values, 0.0)
        x0 = p.x0 + 8.0 + np.arange(n) * p.w / max(n, 1) + k * bw
        bar_tops = p.y(v)
        d = "".join(
            f"M{x:.1f},{top + ph:.1f}V{yt:.1f}h{bw - 1:.1f}V{top + ph:.1f}Z"
            for x, yt in zip(x0, bar_tops, strict=True)
        )
        body.append(f"<path d='{d}' fill='{color}'/>")
    for i, name in enumerate(categories):
        body.append(_category_label(p.x0 + (i + 0.5) * p.w / max(n, 1), top + ph, name, rotate))
    return _svg(width, top + ph + bottom, body, title)


def flag_bars(
    names: tuple[str, ...],
    values: np.ndarray,
    flags: list[str],
    thresholds: tuple[float, float],
    xlabel: str,
    title: str,
) -> str:
    """One horizontal bar per parameter on a log axis, coloured by its own flag (`ModelFile.flags`:
    green ok, orange caution, red poor), with the caution and poor thresholds dashed."""
    k = len(names)
    vals = np.clip(np.where(np.isfinite(values), values, 1e6), 1e-4, 1e6)
    lo = min(math.floor(math.log10(vals.min())) if k else -1, math.floor(math.log10(thresholds[0])))
    hi = max(math.ceil(math.log10(vals.max())) if k else 1, math.ceil(math.log10(thresholds[1])) + 1)
    left = 8.0 + max((text_width(n, 9) for n in names), default=0.0) + 6.0
    right, top, bh, width = 24.0, 40.0, 13.0, 860.0
    p = _Panel(left, top, width - left - right, k * bh, (10.0**lo, 10.0**hi), (float(k), 0.0), xlog=True)
    xticks, xtext = log_ticks(10.0**lo, 10.0**hi, max_labels=8)
    body = [
        _text(8, 14, title, size=11, bold=True),
        _legend([("box", FLAG_COLORS[i], f) for f, i in FLAG_INDEX.items()], 8.0, 28.0),
        p.frame(xticks, [], xlabels=True, ylabel="", xlabel=xlabel, xtext=xtext),
    ]
    x0 = float(p.x(10.0**lo))
    ends = p.x(vals)
    level = np.array([FLAG_INDEX.get(f, 2) for f in flags], dtype=int)
    for idx_level, color in enumerate(FLAG_COLORS):
        idx = np.flatnonzero(level == idx_level)
        if idx.size:
            d = "".join(f"M{x0:.1f},{top + j * bh + 2:.1f}H{ends[j]:.1f}v{bh - 4:.1f}H{x0:.1f}Z" for j in idx)
            body.append(f"<path d='{d}' fill='{color}' data-flag='{list(FLAG_INDEX)[idx_level]}'/>")
    body.extend(
        _text(left - 6, top + j * bh + bh - 3, name, size=9, anchor="end") for j, name in enumerate(names)
    )
    body.extend(p.vline(v, FLAG_COLORS[c], 1.0, "4,3") for v, c in zip(thresholds, (1, 2), strict=True))
    return _svg(width, top + k * bh + 40.0, body, title)


def box_plot(
    groups: list[np.ndarray],
    labels: tuple[str, ...],
    ylabel: str,
    title: str,
    *,
    marks: np.ndarray | None = None,
    mark_label: str = "",
    hline: float | None = None,
    log: bool = False,
) -> str:
    """Per group, its quartiles (box), median and 5–95 % range (whiskers); `marks` (n,) a red tick per
    group, `hline` a dashed red line across."""
    q = np.array([np.percentile(g, [5, 25, 50, 75, 95]) if g.size else np.full(5, np.nan) for g in groups])
    extra: list[np.ndarray] = [] if marks is None else [np.asarray(marks, dtype=float)]
    extra += [] if hline is None else [np.array([hline])]
    if log:
        pos = np.concatenate([q.ravel(), *[np.ravel(e) for e in extra]])
        pos = pos[np.isfinite(pos) & (pos > 0)]
        ylim = (float(pos.min()) / 1.3, float(pos.max()) * 1.3) if pos.size else (0.1, 10.0)
        yticks, ytext = log_ticks(*ylim, max_labels=6)
    else:
        ylim = _limits(q, *extra, [0.0])
        yticks = nice_ticks(*ylim, count=5)
        ylim = (min(ylim[0], float(yticks[0])), max(ylim[1], float(yticks[-1])))
        ytext = [_f(v) for v in yticks]
    n = len(labels)
    rotate = any(text_width(c, 9) > 60 for c in labels)
    bottom = 20.0 + (max((text_width(c, 9) for c in labels), default=0.0) * 0.72 if rotate else 14.0)
    left, right, top, ph = left_margin(ytext, ylabel), 24.0, 34.0, 180.0
    width = max(left + n * 64.0 + right, 420.0)
    p = _Panel(left, top, width - left - right, ph, (0.0, float(n)), ylim, ylog=log)
    items = [("box", BARS, "25–75 % (median, 5–95 %)")]
    items += [("line", FLAG_COLORS[2], mark_label)] if marks is not None and mark_label else []
    body = [
        _text(left, 14, title, size=11, bold=True),
        _legend(items, left + 4, 26.0),
        p.frame([], yticks, xlabels=False, ylabel=ylabel, ytext=ytext),
    ]
    cw = p.w / max(n, 1)
    boxes, lines, ticks = [], [], []
    for i in range(n):
        if not np.isfinite(q[i]).all():
            continue
        cx = p.x0 + (i + 0.5) * cw
        y5, y25, y50, y75, y95 = (float(v) for v in p.y(q[i]))
        hw = min(18.0, cw * 0.3)
        boxes.append(f"M{cx - hw:.1f},{y75:.1f}h{2 * hw:.1f}V{y25:.1f}h{-2 * hw:.1f}Z")
        lines.append(
            f"M{cx:.1f},{y95:.1f}V{y75:.1f}M{cx:.1f},{y25:.1f}V{y5:.1f}M{cx - hw:.1f},{y50:.1f}h{2 * hw:.1f}"
        )
        if marks is not None and np.isfinite(marks[i]):
            ym = float(p.y(marks[i]))
            ticks.append(f"M{cx - hw - 4:.1f},{ym:.1f}h{2 * hw + 8:.1f}")
    body.append(f"<path d='{''.join(boxes)}' fill='{BARS}' fill-opacity='0.35' stroke='{BARS}'/>")
    body.append(f"<path d='{''.join(lines)}' stroke='{_INK}' stroke-width='1' fill='none'/>")
    if ticks:
        body.append(f"<path d='{''.join(ticks)}' stroke='{FLAG_COLORS[2]}' stroke-width='2'/>")
    if hline is not None:
        body.append(p.hline(hline, FLAG_COLORS[2], 1.0, "5,3"))
    for i, name in enumerate(labels):
        body.append(_category_label(p.x0 + (i + 0.5) * cw, top + ph, name, rotate))
    return _svg(width, top + ph + bottom, body, title)


def heatmap(matrix: np.ndarray, labels: tuple[str, ...], title: str) -> str:
    """An n×n matrix of values in [0, max] as shaded cells (white to blue) with each off-diagonal
    value written in its cell."""
    n = len(labels)
    lw = max((text_width(c, 9) for c in labels), default=0.0)
    cell = 46.0
    left, top = 10.0 + lw + 6.0, 34.0
    width = max(left + n * cell + 24.0, 360.0)
    height = top + n * cell + 16.0 + lw * 0.72
    vmax = float(matrix.max()) if matrix.size and matrix.max() > 0 else 1.0
    body = [_text(10, 14, title, size=11, bold=True)]
    for i in range(n):
        for j in range(n):
            v = float(matrix[i, j]) / vmax
            shade = round(255 - 200 * v)
            color = f"rgb({shade},{shade},255)" if i != j else "#eee"
            x, y = left + j * cell, top + i * cell
            body.append(
                f"<rect x='{x:.1f}' y='{y:.1f}' width='{cell:.1f}' height='{cell:.1f}' "
                f"fill='{color}' stroke='#fff'/>"
            )
            if i != j:
                ink = "#fff" if v > 0.6 else _INK
                body.append(
                    f"<text x='{x + cell / 2:.1f}' y='{y + cell / 2 + 3:.1f}' text-anchor='middle' "
                    f"font-size='9' fill='{ink}' {_FONT}>{matrix[i, j]:.2f}</text>"
                )
        body.append(_text(left - 6, top + i * cell + cell / 2 + 3, labels[i], size=9, anchor="end"))
        cx = left + (i + 0.5) * cell
        body.append(
            f"<text transform='translate({cx:.1f},{top + n * cell + 10:.1f}) rotate(-45)' text-anchor='end' "
            f"font-size='9' {_FONT}>{html.escape(labels[i])}</text>"
        )
    return _svg(width, height, body, title)


def _category_label(cx: float, bottom: float, name: str, rotate: bool) -> str:
    """A category's label under the plot at x = `cx`: turned 45° when the names are long."""
    if rotate:
        return (
            f"<text transform='translate({cx:.1f},{bottom + 10:.1f}) rotate(-45)' text-anchor='end' "
            f"font-size='9' {_FONT}>{html.escape(name)}</text>"
        )
    return _text(cx, bottom + 12, name, size=9, anchor="middle")
