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
import re

import numpy as np
from numpy.typing import ArrayLike

_FONT = "font-family='system-ui,sans-serif'"
_GRID = "#e4e4e4"
_INK = "#333"
MEASURED, PREDICTED, BARS = "#404040", "#e8710a", "#1f77b4"
FLAG_COLORS = ("#2ca02c", "#ff7f0e", "#d62728")
SPECTRUM, FLOOR, CUTOFF, MEAN = "#1f77b4", "#666", "#d62728", "#d62728"
DENSITY_SHADES = ("#c4c4c4", "#8a8a8a", "#4a4a4a")
"""Greys of a binned scatter, from one sample per cell to the densest cells."""


def _f(x: float) -> str:
    return f"{x:.4g}"


CHAR_EM = 0.62
"""Width of one character of the labels' font in em: wider than system-ui's digits and lower-case
letters (about 0.55 em), so a margin computed with it holds the label."""


def text_width(markup: str, size: float) -> float:
    """Conservative width (px) of SVG text markup at font size `size` (tags and entities dropped)."""
    plain = html.unescape(re.sub(r"<[^>]*>", "", markup))
    return CHAR_EM * size * len(plain)


def left_margin(ytext: list[str], ylabel: str = "", size: float = 9.0) -> float:
    """The room (px) left of a panel for its tick labels and its rotated axis label."""
    ticks = max((text_width(t, size) for t in ytext), default=0.0)
    return 4.0 + ticks + (18.0 if ylabel else 0.0) + 6.0


def nice_ticks(lo: float, hi: float, count: int = 5) -> np.ndarray:
    """About `count` round tick values (1, 2 or 5 × 10^k apart) covering [lo, hi]."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        span = abs(lo) if np.isfinite(lo) and lo != 0 else 1.0
        lo, hi = lo - 0.5 * span, lo + 0.5 * span
    raw = (hi - lo) / max(count - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    f = raw / mag
    step = mag * (1.0 if f < 1.5 else 2.0 if f < 3.0 else 5.0 if f < 7.0 else 10.0)  # Heckbert's rounding
    # Integer multiples of the step, so a tick at zero is exactly 0 (not a rounding residue).
    ticks = np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1) * step
    return ticks[(ticks >= lo - 1e-9 * step) & (ticks <= hi + 1e-9 * step)]


def _limits(*arrays: ArrayLike) -> tuple[float, float]:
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

    def __init__(
        self,
        x0: float,
        y0: float,
        w: float,
        h: float,
        xlim: tuple[float, float],
        ylim: tuple[float, float],
        *,
        xlog: bool = False,
        ylog: bool = False,
    ) -> None:
        # A log axis maps log10 of the value linearly; its limits are positive data values.
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlog, self.ylog = xlog, ylog
        self.xlo, self.xhi = (math.log10(xlim[0]), math.log10(xlim[1])) if xlog else xlim
        self.ylo, self.yhi = (math.log10(ylim[0]), math.log10(ylim[1])) if ylog else ylim

    def x(self, v: ArrayLike) -> np.ndarray:
        a = _log10(v) if self.xlog else np.asarray(v, dtype=float)
        return self.x0 + (a - self.xlo) / (self.xhi - self.xlo) * self.w

    def y(self, v: ArrayLike) -> np.ndarray:
        a = _log10(v) if self.ylog else np.asarray(v, dtype=float)
        return self.y0 + self.h - (a - self.ylo) / (self.yhi - self.ylo) * self.h

    def path(self, xs: np.ndarray, ys: np.ndarray, color: str, width: float = 1.0) -> str:
        """One polyline; NaN samples break it. A gap-free series of more than 4 samples per pixel
        column is first reduced to its per-column envelope (`envelope`)."""
        xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
        if xs.size > 4 * self.w and np.isfinite(xs).all() and np.isfinite(ys).all():
            xs, ys = envelope(xs, ys, max(int(self.w), 1))
        px, py = self.x(xs), self.y(ys)
        ok = np.isfinite(px) & np.isfinite(py)
        # Vectorized formatting, then one join: no per-point element or Python loop.
        coords = np.char.add(np.char.add(np.char.mod("%.1f", px[ok]), ","), np.char.mod("%.1f", py[ok]))
        starts = ok & ~np.concatenate([[False], ok[:-1]])  # a sample after a gap starts a new stroke
        cmds = np.char.add(np.where(starts[ok], "M", "L"), coords)
        return f"<path d='{''.join(cmds)}' fill='none' stroke='{color}' stroke-width='{width}'/>"

    def hline(self, v: float, color: str, width: float = 0.8, dash: str = "") -> str:
        """A horizontal line across the panel at y = v (nothing when v is outside it)."""
        yy = float(self.y(v))
        if not (np.isfinite(yy) and self.y0 <= yy <= self.y0 + self.h):
            return ""
        dashed = f" stroke-dasharray='{dash}'" if dash else ""
        d = f"M{self.x0:.1f},{yy:.1f}h{self.w:.1f}"
        return f"<path d='{d}' stroke='{color}' stroke-width='{width}'{dashed}/>"

    def vline(self, v: float, color: str, width: float = 0.8, dash: str = "") -> str:
        """A vertical line across the panel at x = v (nothing when v is outside it)."""
        xx = float(self.x(v))
        if not (np.isfinite(xx) and self.x0 <= xx <= self.x0 + self.w):
            return ""
        dashed = f" stroke-dasharray='{dash}'" if dash else ""
        d = f"M{xx:.1f},{self.y0:.1f}v{self.h:.1f}"
        return f"<path d='{d}' stroke='{color}' stroke-width='{width}'{dashed}/>"

    def density(self, xs: np.ndarray, ys: np.ndarray, cell: int = 3) -> str:
        """A scatter binned into square cells of `cell` px: one path per shade of grey, the shade
        growing with the log of the cell's count, so the figure's size is bounded by the panel's
        area whatever the number of samples.

        Each path strokes, `cell` px wide, the horizontal runs of neighbouring cells of its shade
        ("M x y h length", butt caps): a square per cell, with integer coordinates.
        """
        px, py = self.x(xs), self.y(ys)
        ok = np.isfinite(px) & np.isfinite(py)
        nx, ny = max(int(self.w // cell), 1), max(int(self.h // cell), 1)
        ix = np.clip(((px[ok] - self.x0) / cell).astype(int), 0, nx - 1)
        iy = np.clip(((py[ok] - self.y0) / cell).astype(int), 0, ny - 1)
        cells, counts = np.unique(iy * nx + ix, return_counts=True)  # sorted row by row
        if cells.size == 0:
            return ""
        levels = len(DENSITY_SHADES)
        shade = np.minimum((levels * np.log(counts) / math.log(counts.max() + 1.0)).astype(int), levels - 1)
        x0, y0 = round(self.x0), round(self.y0 + cell / 2)  # the stroke's centre line
        out = []
        for level, color in enumerate(DENSITY_SHADES):
            c = cells[shade == level]
            if c.size == 0:
                continue
            # A run starts where a cell is not the right-hand neighbour of the previous one.
            start = np.flatnonzero(np.concatenate([[True], (np.diff(c) != 1) | (c[1:] % nx == 0)]))
            run = np.diff(np.append(start, c.size))
            first = c[start]
            d = "".join(
                np.char.add(
                    np.char.add(
                        np.char.add(
                            np.char.mod("M%d", x0 + (first % nx) * cell),
                            np.char.mod(" %d", y0 + (first // nx) * cell),
                        ),
                        "h",
                    ),
                    np.char.mod("%d", run * cell),
                )
            )
            out.append(
                f"<path d='{d}' stroke='{color}' stroke-width='{cell}' fill='none' "
                "shape-rendering='crispEdges'/>"
            )
        return "".join(out)

    def frame(
        self,
        xticks: np.ndarray | list[float],
        yticks: np.ndarray | list[float],
        *,
        xlabels: bool,
        ylabel: str,
        xlabel: str = "",
        xtext: list[str] | None = None,
        ytext: list[str] | None = None,
    ) -> str:
        """Box, grid lines at the ticks and their labels; `xtext`/`ytext` replace the default labels
        (SVG text markup, "" for a grid line without a label)."""
        xtext = [_f(v) for v in xticks] if xtext is None else xtext
        ytext = [_f(v) for v in yticks] if ytext is None else ytext
        out = [
            f"<rect x='{_f(self.x0)}' y='{_f(self.y0)}' width='{_f(self.w)}' height='{_f(self.h)}' "
            f"fill='none' stroke='{_INK}' stroke-width='0.8'/>"
        ]
        grid = []
        for v, label in zip(yticks, ytext, strict=True):
            yy = float(self.y(v))
            grid.append(f"M{self.x0:.1f},{yy:.1f}h{self.w:.1f}")
            if label:
                out.append(
                    f"<text x='{self.x0 - 4:.1f}' y='{yy + 3:.1f}' text-anchor='end' font-size='9' {_FONT}>"
                    f"{label}</text>"
                )
        for v, label in zip(xticks, xtext, strict=True):
            xx = float(self.x(v))
            grid.append(f"M{xx:.1f},{self.y0:.1f}v{self.h:.1f}")
            if xlabels and label:
                out.append(
                    f"<text x='{xx:.1f}' y='{self.y0 + self.h + 11:.1f}' text-anchor='middle' font-size='9' "
                    f"{_FONT}>{label}</text>"
                )
        out.insert(0, f"<path d='{''.join(grid)}' stroke='{_GRID}' stroke-width='0.7'/>")
        if ylabel:
            cy = self.y0 + self.h / 2
            # Left of the widest tick label, whatever the numbers' lengths.
            lx = self.x0 - 4 - max((text_width(t, 9.0) for t in ytext if t), default=0.0) - 8
            out.append(
                f"<text transform='translate({lx:.1f},{cy:.1f}) rotate(-90)' text-anchor='middle' "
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
        f"viewBox='0 0 {width:.0f} {height:.0f}' role='img' aria-label='{html.escape(title, quote=True)}'>"
        f"<title>{html.escape(title)}</title>" + "".join(body) + "</svg>\n"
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
    for pct, color in ((10.0, FLAG_COLORS[1]), (30.0, FLAG_COLORS[2])):
        xx = float(p.x(np.log10(pct)))
        body.append(
            f"<path d='M{xx:.1f},{top:.1f}v{k * bh:.1f}' stroke='{color}' stroke-width='1' "
            "stroke-dasharray='4,3'/>"
        )
    return _svg(width, height, body, "relative standard deviations")


def _log10(v: ArrayLike) -> np.ndarray:
    """log10 with NaN (a break in a path) for values ≤ 0."""
    a = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a > 0, np.log10(np.where(a > 0, a, 1.0)), np.nan)


def _pow10(k: int) -> str:
    """10^k as SVG text markup (the exponent raised and smaller)."""
    sign = "\u2212" if k < 0 else ""
    return f"10<tspan dy='-4' font-size='7'>{sign}{abs(k)}</tspan>"


def log_ticks(lo: float, hi: float, max_labels: int = 5) -> tuple[np.ndarray, list[str]]:
    """Ticks of a log axis over [lo, hi] (0 < lo < hi) and their labels.

    Every decade inside the range is a tick; when there are more than `max_labels`, only every
    k-th is labelled (k the smallest step that fits, on exponents divisible by k), the others
    keep their grid line with an empty label. Labels are plain numbers when every decade lies
    in [10⁻³, 10⁴], powers of ten otherwise. With fewer than two decades inside, the ticks are
    1, 2, 5 × 10^k, and within less than that the linear 1-2-5 ticks.
    """
    a, b = math.log10(lo), math.log10(hi)
    k = np.arange(math.ceil(a - 1e-9), math.floor(b + 1e-9) + 1)
    if k.size >= 2:
        step = max(1, math.ceil(k.size / max_labels))
        plain = k.min() >= -3 and k.max() <= 4
        labels = [(f"{10.0**e:g}" if plain else _pow10(int(e))) if e % step == 0 else "" for e in k]
        return 10.0**k, labels
    mantissas = np.array([1.0, 2.0, 5.0])
    exps = np.arange(math.floor(a), math.ceil(b) + 1)
    cand = (mantissas[None, :] * 10.0 ** exps[:, None]).ravel()
    ticks = cand[(cand >= lo * (1 - 1e-9)) & (cand <= hi * (1 + 1e-9))]
    if ticks.size < 2:
        ticks = nice_ticks(lo, hi, 3)
    return ticks, [_f(v) for v in ticks]


def _log_limits(*arrays: np.ndarray, pad: float = 0.04) -> tuple[float, float]:
    """Limits of the positive finite values, padded by `pad` of their span in log10."""
    vals = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size == 0:
        return 0.1, 10.0
    a, b = math.log10(vals.min()), math.log10(vals.max())
    span = b - a if b - a > 1e-9 else 1.0
    return 10.0 ** (a - pad * span), 10.0 ** (b + pad * span)


def envelope(x: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """A series reduced to at most 4 samples per bucket of consecutive samples: the first, the
    smallest, the largest and the last, in their order (the M4 aggregation of Jugel et al.,
    VLDB 2014). Drawn with one bucket per pixel column, the line covers exactly the pixels the
    full series does. Series of at most 4·buckets samples are returned as they are.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = y.size
    if n <= 4 * buckets:
        return x, y
    m = -(-n // buckets)  # samples per bucket
    nb = -(-n // m)
    # Padding with the last sample changes no bucket's extremes; argmin/argmax return the first
    # occurrence, so a padded index is never preferred over the real last sample.
    rows = np.concatenate([y, np.full(nb * m - n, y[-1])]).reshape(nb, m)
    base = np.arange(nb) * m
    last = np.minimum(base + m - 1, n - 1)
    keep = np.unique(np.concatenate([base, base + rows.argmin(axis=1), base + rows.argmax(axis=1), last]))
    keep = keep[keep < n]
    return x[keep], y[keep]


def _legend(items: list[tuple[str, str, str]], x: float, y: float) -> str:
    """A row of legend entries (kind "line", "dash:<pattern>" or "box", colour, label) from (x, y)."""
    out = []
    for kind, color, label in items:
        if kind == "box":
            out.append(f"<rect x='{x + 5:.0f}' y='{y - 4:.0f}' width='8' height='8' fill='{color}'/>")
        else:
            dash = f" stroke-dasharray='{kind[5:]}'" if kind.startswith("dash:") else ""
            out.append(f"<path d='M{x:.0f},{y:.0f}h18' stroke='{color}' stroke-width='1.5'{dash}/>")
        out.append(
            f"<text x='{x + 22:.0f}' y='{y + 3:.0f}' font-size='10' {_FONT}>{html.escape(label)}</text>"
        )
        x += 30 + 6.0 * len(label)  # about the width of a 10 px system-ui label
    return "".join(out)


def _grid(
    n: int, pw: float, ph: float, left: float, top: float, gx: float, gy: float
) -> tuple[list[tuple[float, float]], float, float]:
    """Origins of `n` panels in rows of at most 4, and the figure's width and height."""
    cols = min(max(n, 1), 4)
    rows = math.ceil(n / cols) if n else 1
    origins = [(left + (i % cols) * (pw + gx), top + (i // cols) * (ph + gy)) for i in range(n)]
    return origins, left + cols * pw + (cols - 1) * gx + 24.0, top + rows * (ph + gy) - gy + 36.0


def spectrum_plot(
    freq_hz: np.ndarray,
    psd: np.ndarray,
    floor: np.ndarray,
    cutoff_hz: np.ndarray,
    joint_names: tuple[str, ...],
) -> str:
    """Position PSD of each joint on log-log axes, with its noise floor and the chosen cutoff.

    freq_hz : (m,) Hz; psd : (m, n) rad²/Hz (m²/Hz for a prismatic joint); floor, cutoff_hz : (n,).
    """
    freq_hz = np.asarray(freq_hz, dtype=float)
    psd = np.asarray(psd, dtype=float).reshape(freq_hz.size, -1)
    n = len(joint_names)
    pw, ph = 180.0, 120.0
    origins, width, height = _grid(n, pw, ph, left=72.0, top=44.0, gx=58.0, gy=58.0)
    xlim = _log_limits(freq_hz, pad=0.02)
    xticks, xtext = log_ticks(*xlim, max_labels=5)
    minor = (np.arange(2.0, 10.0)[None, :] * np.asarray(xticks)[:, None]).ravel()
    minor = np.concatenate([minor, np.arange(2.0, 10.0) * xticks[0] / 10.0])
    body = [
        _legend(
            [
                ("line", SPECTRUM, "PSD of q"),
                ("dash:2,2", FLOOR, "noise floor"),
                ("dash:5,3", CUTOFF, "cutoff"),
            ],
            12.0,
            12.0,
        )
    ]
    for j, name in enumerate(joint_names):
        ylim = _log_limits(psd[:, j], floor[j], pad=0.05)
        yticks, ytext = log_ticks(*ylim, max_labels=5)
        x0, y0 = origins[j]
        p = _Panel(x0, y0, pw, ph, xlim, ylim, xlog=True, ylog=True)
        body.append(
            p.frame(
                xticks,
                yticks,
                xlabels=True,
                ylabel="PSD of q [rad²/Hz]" if x0 == origins[0][0] else "",
                xlabel="frequency [Hz]",
                xtext=xtext,
                ytext=ytext,
            )
        )
        mx = p.x(minor[(minor > xlim[0]) & (minor < xlim[1])])
        ticks = "".join(f"M{v:.1f},{y0 + ph:.1f}v-3" for v in mx)
        body.append(f"<path d='{ticks}' stroke='{_INK}' stroke-width='0.6'/>")
        body.append(p.path(freq_hz, psd[:, j], SPECTRUM, 1.0))
        body.append(p.hline(float(floor[j]), FLOOR, 1.0, "2,2"))
        body.append(p.vline(float(cutoff_hz[j]), CUTOFF, 1.0, "5,3"))
        body.append(
            f"<text x='{x0 + pw / 2:.1f}' y='{y0 - 6:.1f}' text-anchor='middle' font-size='10' {_FONT}>"
            f"{html.escape(name)}: cutoff {float(cutoff_hz[j]):.3g} Hz</text>"
        )
    return _svg(width, height, body, "position spectra with noise floor and cutoff")


def cv_curve_plot(
    candidates_hz: np.ndarray,
    error_pct: np.ndarray,
    std_error_pct: np.ndarray,
    chosen_hz: np.ndarray,
    joint_names: tuple[str, ...],
) -> str:
    """The cross-validation curve of each joint: held-out relative error (%) against the candidate
    cutoff (log axis), ± the paired standard error, and the cutoff chosen.

    candidates_hz : (K,); error_pct, std_error_pct : (K, n); chosen_hz : (n,).
    """
    cands = np.asarray(candidates_hz, dtype=float)
    err = np.asarray(error_pct, dtype=float).reshape(cands.size, -1)
    se = np.asarray(std_error_pct, dtype=float).reshape(cands.size, -1)
    n = len(joint_names)
    pw, ph = 180.0, 120.0
    origins, width, height = _grid(n, pw, ph, left=72.0, top=44.0, gx=58.0, gy=58.0)
    xlim = _log_limits(cands, pad=0.05)
    xticks, xtext = log_ticks(*xlim, max_labels=5)
    body = [
        _legend(
            [
                ("line", SPECTRUM, "held-out error"),
                ("dash:2,2", FLOOR, "± standard error"),
                ("dash:5,3", CUTOFF, "chosen"),
            ],
            12.0,
            12.0,
        )
    ]
    for j, name in enumerate(joint_names):
        lo, hi = _limits(err[:, j] - se[:, j], err[:, j] + se[:, j])
        yticks = nice_ticks(lo, hi)
        ylim = (float(min(lo, yticks[0])), float(max(hi, yticks[-1])))
        x0, y0 = origins[j]
        p = _Panel(x0, y0, pw, ph, xlim, ylim, xlog=True)
        body.append(
            p.frame(
                xticks,
                yticks,
                xlabels=True,
                ylabel="held-out error [%]" if x0 == origins[0][0] else "",
                xlabel="cutoff [Hz]",
                xtext=xtext,
            )
        )
        body.append(p.path(cands, err[:, j], SPECTRUM, 1.2))
        body.append(
            p.path(cands, err[:, j] + se[:, j], FLOOR, 0.8).replace("/>", " stroke-dasharray='2,2'/>")
        )
        body.append(
            p.path(cands, err[:, j] - se[:, j], FLOOR, 0.8).replace("/>", " stroke-dasharray='2,2'/>")
        )
        body.append(p.vline(float(chosen_hz[j]), CUTOFF, 1.0, "5,3"))
        body.append(
            f"<text x='{x0 + pw / 2:.1f}' y='{y0 - 6:.1f}' text-anchor='middle' font-size='10' {_FONT}>"
            f"{html.escape(name)}: cutoff {float(chosen_hz[j]):.3g} Hz</text>"
        )
    return _svg(width, height, body, "cross-validation of the cutoff: held-out torque error")


def binned_means(
    x: np.ndarray, y: np.ndarray, bins: int = 24, min_count: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Centres of `bins` equal bins over [min x, max x] and the mean of y in each (NaN in a bin
    with fewer than `min_count` samples)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size == 0:
        return np.zeros(0), np.zeros(0)
    edges = np.linspace(x.min(), x.max(), bins + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    counts = np.bincount(idx, minlength=bins)
    sums = np.bincount(idx, weights=y, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts >= min_count, sums / np.maximum(counts, 1), np.nan)
    return 0.5 * (edges[1:] + edges[:-1]), means


def residual_velocity_plot(velocity: np.ndarray, residual: np.ndarray, joint_names: tuple[str, ...]) -> str:
    """τ − τ̂ against q̇ per joint: the samples binned into a density, and their binned means.

    velocity, residual : (k, n) in rad/s (m/s) and N·m (N).
    """
    n = len(joint_names)
    pw, ph = 180.0, 120.0
    origins, width, height = _grid(n, pw, ph, left=72.0, top=44.0, gx=58.0, gy=58.0)
    body = [
        _legend(
            [("box", DENSITY_SHADES[1], "samples (darker: more)"), ("line", MEAN, "binned mean")],
            12.0,
            12.0,
        )
    ]
    for j, name in enumerate(joint_names):
        v, r = velocity[:, j], residual[:, j]
        xlim, ylim = _limits(v), _limits(r, [0.0])
        x0, y0 = origins[j]
        p = _Panel(x0, y0, pw, ph, xlim, ylim)
        body.append(
            p.frame(
                nice_ticks(*xlim, count=4),
                nice_ticks(*ylim, count=5),
                xlabels=True,
                ylabel="τ − τ̂ [N·m]" if x0 == origins[0][0] else "",
                xlabel="q̇ [rad/s]",
            )
        )
        body.append(p.density(v, r))
        body.append(p.hline(0.0, _INK, 0.6))
        centres, means = binned_means(v, r)
        body.append(p.path(centres, means, MEAN, 1.4))
        body.append(
            f"<text x='{x0 + pw / 2:.1f}' y='{y0 - 6:.1f}' text-anchor='middle' font-size='10' {_FONT}>"
            f"{html.escape(name)}</text>"
        )
    return _svg(width, height, body, "residual against velocity")
