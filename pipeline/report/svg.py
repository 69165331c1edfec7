"""The report's figures as inline SVG: vector, self-contained, and drawn in milliseconds.

Each figure is one `<svg>` element the HTML embeds as is (no files, no base64). Every
series is one `<path>` whatever its length (no per-point element), bars and histograms
too, so the cost is a few string joins over at most the stack's decimated trace
(`TRACE_MAX` samples); no plotting library is imported. Axis ticks follow the 1-2-5
rule (Heckbert, "Nice numbers for graph labels", Graphics Gems, 1990). Numbers are
written with 4 significant digits and the output depends only on the data, so the same
model gives the same bytes.
"""

from __future__ import annotations

import html
import math

import numpy as np

_FONT = "font-family='system-ui,sans-serif'"
_GRID = "#e4e4e4"
_INK = "#333"
MEASURED, PREDICTED, BARS = "#404040", "#e8710a", "#1f77b4"
FLAG_COLORS = ("#2ca02c", "#ff7f0e", "#d62728")


def _f(x: float) -> str:
    return f"{x:.4g}"


def nice_ticks(lo: float, hi: float, count: int = 5) -> np.ndarray:
    """About `count` round tick values (1, 2 or 5 × 10^k apart) covering [lo, hi]."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        span = abs(lo) if np.isfinite(lo) and lo != 0 else 1.0
        lo, hi = lo - 0.5 * span, lo + 0.5 * span
    raw = (hi - lo) / max(count - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    f = raw / mag
    step = mag * (1.0 if f < 1.5 else 2.0 if f < 3.0 else 5.0 if f < 7.0 else 10.0)  # Heckbert's rounding
    first = math.ceil(lo / step - 1e-9) * step
    ticks = np.arange(first, hi + 0.5 * step, step)
    return ticks[(ticks >= lo - 1e-9 * step) & (ticks <= hi + 1e-9 * step)]


def _limits(*arrays: np.ndarray) -> tuple[float, float]:
    vals = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return -1.0, 1.0
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = max(abs(hi), 1.0) * 0.05
        return lo - pad, hi + pad
    pad = 0.04 * (hi - lo)
    return lo - pad, hi + pad


class _Panel:
    """Maps data coordinates to a rectangle of the figure (y grows upward)."""

    def __init__(self, x0: float, y0: float, w: float, h: float, xlim, ylim) -> None:
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlo, self.xhi = xlim
        self.ylo, self.yhi = ylim

    def x(self, v):
        return self.x0 + (np.asarray(v, dtype=float) - self.xlo) / (self.xhi - self.xlo) * self.w

    def y(self, v):
        return self.y0 + self.h - (np.asarray(v, dtype=float) - self.ylo) / (self.yhi - self.ylo) * self.h

    def path(self, xs: np.ndarray, ys: np.ndarray, color: str, width: float = 1.0) -> str:
        """One polyline; NaN samples break it."""
        px, py = self.x(xs), self.y(ys)
        ok = np.isfinite(px) & np.isfinite(py)
        # Vectorized formatting, then one join: no per-point element or Python loop.
        coords = np.char.add(np.char.add(np.char.mod("%.1f", px[ok]), ","), np.char.mod("%.1f", py[ok]))
        starts = ok & ~np.concatenate([[False], ok[:-1]])  # a sample after a gap starts a new stroke
        cmds = np.char.add(np.where(starts[ok], "M", "L"), coords)
        return f"<path d='{''.join(cmds)}' fill='none' stroke='{color}' stroke-width='{width}'/>"

    def frame(self, xticks, yticks, *, xlabels: bool, ylabel: str, xlabel: str = "") -> str:
        out = [
            f"<rect x='{_f(self.x0)}' y='{_f(self.y0)}' width='{_f(self.w)}' height='{_f(self.h)}' "
            f"fill='none' stroke='{_INK}' stroke-width='0.8'/>"
        ]
        grid = []
        for v in yticks:
            yy = float(self.y(v))
            grid.append(f"M{self.x0:.1f},{yy:.1f}h{self.w:.1f}")
            out.append(
                f"<text x='{self.x0 - 4:.1f}' y='{yy + 3:.1f}' text-anchor='end' font-size='9' {_FONT}>"
                f"{_f(v)}</text>"
            )
        for v in xticks:
            xx = float(self.x(v))
            grid.append(f"M{xx:.1f},{self.y0:.1f}v{self.h:.1f}")
            if xlabels:
                out.append(
                    f"<text x='{xx:.1f}' y='{self.y0 + self.h + 11:.1f}' text-anchor='middle' font-size='9' "
                    f"{_FONT}>{_f(v)}</text>"
                )
        out.insert(0, f"<path d='{''.join(grid)}' stroke='{_GRID}' stroke-width='0.7'/>")
        if ylabel:
            cy = self.y0 + self.h / 2
            out.append(
                f"<text transform='translate({self.x0 - 44:.1f},{cy:.1f}) rotate(-90)' text-anchor='middle' "
                f"font-size='10' {_FONT}>{html.escape(ylabel)}</text>"
            )
        if xlabel:
            out.append(
                f"<text x='{self.x0 + self.w / 2:.1f}' y='{self.y0 + self.h + 25:.1f}' text-anchor='middle' "
                f"font-size='10' {_FONT}>{html.escape(xlabel)}</text>"
            )
        return "".join(out)


def _svg(width: float, height: float, body: list[str], title: str) -> str:
    return (
        f"<svg xmlns='http://www.w3.org/2000/svg' width='{width:.0f}' height='{height:.0f}' "
        f"viewBox='0 0 {width:.0f} {height:.0f}' role='img'><title>{html.escape(title)}</title>"
        + "".join(body)
        + "</svg>\n"
    )


def torque_plot(
    t: np.ndarray, measured: np.ndarray, predicted: np.ndarray, joint_names: tuple[str, ...]
) -> str:
    """Measured vs predicted torque of every joint over time, one panel per joint.

    t : (k,) s; measured, predicted : (k, n).
    """
    n = len(joint_names)
    width, left, right, top, ph, gap = 860.0, 70.0, 12.0, 22.0, 92.0, 12.0
    height = top + n * (ph + gap) + 26.0
    xlim = _limits(t) if t.size else (0.0, 1.0)
    xlim = (float(t.min()), float(t.max())) if t.size > 1 and t.max() > t.min() else xlim
    xticks = nice_ticks(*xlim, count=8)
    body = [
        f"<path d='M{width - 230:.0f},10h18' stroke='{MEASURED}' stroke-width='1.5'/>"
        f"<text x='{width - 208:.0f}' y='13' font-size='10' {_FONT}>measured</text>"
        f"<path d='M{width - 130:.0f},10h18' stroke='{PREDICTED}' stroke-width='1.5'/>"
        f"<text x='{width - 108:.0f}' y='13' font-size='10' {_FONT}>predicted</text>"
    ]
    for i, name in enumerate(joint_names):
        ylim = _limits(measured[:, i], predicted[:, i])
        p = _Panel(left, top + i * (ph + gap), width - left - right, ph, xlim, ylim)
        last = i == n - 1
        body.append(
            p.frame(
                xticks,
                nice_ticks(*ylim, count=4),
                xlabels=last,
                ylabel=f"{name} [N·m]",
                xlabel="time [s]" if last else "",
            )
        )
        body.append(p.path(t, measured[:, i], MEASURED, 0.9))
        body.append(p.path(t, predicted[:, i], PREDICTED, 0.9))
    return _svg(width, height, body, "measured and predicted torques")


def residual_histograms(residuals: np.ndarray, joint_names: tuple[str, ...], bins: int = 40) -> str:
    """Histogram of τ_measured − τ_predicted per joint (residuals (k, n)), each one filled path."""
    n = len(joint_names)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    pw, ph, left, top, gx, gy = 170.0, 110.0, 48.0, 20.0, 44.0, 52.0
    width = left + cols * (pw + gx)
    height = top + rows * (ph + gy)
    body = []
    for i, name in enumerate(joint_names):
        r = residuals[:, i]
        r = r[np.isfinite(r)]
        counts, edges = (
            np.histogram(r, bins=bins) if r.size else (np.zeros(bins), np.linspace(-1, 1, bins + 1))
        )
        row, col = divmod(i, cols)
        xlim = (float(edges[0]), float(edges[-1])) if edges[-1] > edges[0] else (-1.0, 1.0)
        ylim = (0.0, float(max(counts.max(), 1)) * 1.05)
        p = _Panel(left + col * (pw + gx), top + row * (ph + gy), pw, ph, xlim, ylim)
        body.append(
            p.frame(
                nice_ticks(*xlim, count=4),
                nice_ticks(*ylim, count=4),
                xlabels=True,
                ylabel="",
                xlabel="residual [N·m]",
            )
        )
        # Staircase outline of the bars: one closed, filled path.
        xs = np.repeat(edges, 2)[1:-1]
        ys = np.repeat(counts, 2)
        px, py = p.x(np.concatenate([[edges[0]], xs, [edges[-1]]])), p.y(np.concatenate([[0.0], ys, [0.0]]))
        d = (
            "M"
            + "L".join(np.char.add(np.char.add(np.char.mod("%.1f", px), ","), np.char.mod("%.1f", py)))
            + "Z"
        )
        body.append(f"<path d='{d}' fill='{BARS}' fill-opacity='0.8' stroke='none'/>")
        body.append(
            f"<text x='{p.x0 + pw / 2:.1f}' y='{p.y0 - 5:.1f}' text-anchor='middle' font-size='10' {_FONT}>"
            f"{html.escape(name)}</text>"
        )
    return _svg(width, height, body, "residual histograms")


def rel_std_plot(names: tuple[str, ...], rel_std_pct: np.ndarray) -> str:
    """%σ per base parameter on a log scale, bars coloured by flag, with the 10 % and 30 % lines."""
    k = len(names)
    left, right, top, bh = 200.0, 16.0, 10.0, 13.0
    width = 860.0
    height = top + k * bh + 40.0
    vals = np.clip(np.where(np.isfinite(rel_std_pct), rel_std_pct, 1e6), 1e-3, 1e6)
    lo = math.floor(math.log10(max(vals.min(), 1e-3))) if k else -1
    hi = max(math.ceil(math.log10(vals.max())) if k else 2, 2)
    p = _Panel(left, top, width - left - right, k * bh, (lo, hi), (k, 0))
    decades = np.arange(lo, hi + 1)
    body = [p.frame(decades, [], xlabels=False, ylabel="")]
    for v in decades:
        body.append(
            f"<text x='{float(p.x(v)):.1f}' y='{top + k * bh + 12:.1f}' text-anchor='middle' font-size='9' "
            f"{_FONT}>{_f(10.0**v)}</text>"
        )
    body.append(
        f"<text x='{left + p.w / 2:.1f}' y='{top + k * bh + 28:.1f}' text-anchor='middle' "
        f"font-size='10' {_FONT}>relative standard deviation %σ (log scale)</text>"
    )
    flag = np.where(vals <= 10, 0, np.where(vals <= 30, 1, 2))
    x0 = float(p.x(lo))
    ends = p.x(np.log10(vals))
    for level, color in enumerate(FLAG_COLORS):
        idx = np.flatnonzero(flag == level)
        if idx.size:
            d = "".join(
                f"M{x0:.1f},{top + j * bh + 2:.1f}h{ends[j] - x0:.1f}v{bh - 4:.1f}H{x0:.1f}Z" for j in idx
            )
            body.append(f"<path d='{d}' fill='{color}'/>")
    labels = "".join(
        f"<text x='{left - 4:.1f}' y='{top + j * bh + bh - 3:.1f}' text-anchor='end' font-size='9' {_FONT}>"
        f"{html.escape(name)}</text>"
        for j, name in enumerate(names)
    )
    body.append(labels)
    for v, color in ((10.0, FLAG_COLORS[1]), (30.0, FLAG_COLORS[2])):
        xx = float(p.x(np.log10(v)))
        body.append(
            f"<path d='M{xx:.1f},{top:.1f}v{k * bh:.1f}' stroke='{color}' stroke-width='1' "
            "stroke-dasharray='4,3'/>"
        )
    return _svg(width, height, body, "relative standard deviations")
