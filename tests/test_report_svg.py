"""The report's SVG figures: log axes, reference lines, envelope decimation, binned scatter, and an
`identify` whose report is drawn without importing matplotlib."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from xml.etree import ElementTree

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.report import svg
from helpers.identify import sines, with_friction

NS = "{http://www.w3.org/2000/svg}"


def _parse(figure: str) -> ElementTree.Element:
    return ElementTree.fromstring(figure)


def _label_value(t: ElementTree.Element) -> float:
    """The number a tick label states: plain ("0.1", "100") or a power of ten (10 and a raised exponent)."""
    sup = t.find(f"{NS}tspan")
    if sup is not None:
        assert t.text == "10"
        return 10.0 ** int(sup.text.replace("\u2212", "-"))
    return float(t.text)


def _tick_labels(root: ElementTree.Element, panel: ElementTree.Element, axis: str) -> dict[float, float]:
    """Value → pixel position of the tick labels of one panel (x: below it, y: left of it)."""
    x0, y0 = float(panel.get("x")), float(panel.get("y"))
    w, h = float(panel.get("width")), float(panel.get("height"))
    out = {}
    for t in root.iter(f"{NS}text"):
        if t.get("x") is None or t.get("transform"):
            continue
        tx, ty = float(t.get("x")), float(t.get("y"))
        if (
            axis == "x"
            and t.get("text-anchor") == "middle"
            and y0 + h < ty <= y0 + h + 12
            and x0 <= tx <= x0 + w
        ):
            out[_label_value(t)] = tx
        if (
            axis == "y"
            and t.get("text-anchor") == "end"
            and abs(tx - (x0 - 4)) < 0.01
            and y0 <= ty - 3 <= y0 + h
        ):
            out[_label_value(t)] = ty - 3  # labels sit 3 px below their grid line
    return out


def test_log_ticks_are_the_decades_inside_the_range():
    # 0.05 … 500 Hz holds the decades 10^-1 … 10^2 (ceil(log10 0.05) = -1, floor(log10 500) = 2).
    ticks, labels = svg.log_ticks(0.05, 500.0)
    np.testing.assert_allclose(ticks, [0.1, 1.0, 10.0, 100.0], rtol=1e-12)
    assert labels == ["0.1", "1", "10", "100"]


def test_log_ticks_label_every_kth_decade_when_crowded():
    # 3e-14 … 2e-2 holds the 12 decades 10^-13 … 10^-2; 5 labels at most → every ceil(12/5) = 3rd,
    # on exponents divisible by 3.
    ticks, labels = svg.log_ticks(3e-14, 2e-2, max_labels=5)
    np.testing.assert_allclose(np.log10(ticks), np.arange(-13, -1), atol=1e-12)
    labelled = [round(math.log10(v)) for v, s in zip(ticks, labels, strict=True) if s]
    assert labelled == [-12, -9, -6, -3]
    for text, k in zip([s for s in labels if s], labelled, strict=True):
        t = ElementTree.fromstring(f"<text xmlns='http://www.w3.org/2000/svg'>{text}</text>")
        assert _label_value(t) == 10.0**k


def test_log_ticks_within_one_decade_use_1_2_5():
    ticks, _ = svg.log_ticks(2.0, 30.0)
    np.testing.assert_allclose(ticks, [2.0, 5.0, 10.0, 20.0])


def test_nice_ticks_put_an_exact_zero():
    # -0.015 + 3·0.005 is 3.5e-18 in floating point; the tick must be 0 exactly.
    assert 0.0 in svg.nice_ticks(-0.0158, 0.0118, 5).tolist()


def _spectrum_figure():
    f = np.geomspace(0.5, 500.0, 120)
    psd = np.stack([1e-3 * f**-4 + 3e-12, 2e-4 * f**-3 + 1e-13], axis=1)
    floor = np.array([3e-12, 1e-13])
    cutoff = np.array([20.0, 45.0])
    return svg.spectrum_plot(f, psd, floor, cutoff, ("a", "b")), floor, cutoff


def test_spectrum_cutoff_and_floor_lines_sit_at_their_log_positions():
    figure, floor, cutoff = _spectrum_figure()
    root = _parse(figure)
    panels = [r for r in root.iter(f"{NS}rect") if r.get("fill") == "none"]
    assert len(panels) == 2
    cut_lines = [p for p in root.iter(f"{NS}path") if p.get("stroke") == svg.CUTOFF]
    floor_lines = [
        p for p in root.iter(f"{NS}path") if p.get("stroke") == svg.FLOOR and p.get("d").count("M") == 1
    ]
    # The legend draws one sample of each line too: the panel lines are the ones inside a panel.
    for j, panel in enumerate(panels):
        x0, y0 = float(panel.get("x")), float(panel.get("y"))
        w, h = float(panel.get("width")), float(panel.get("height"))
        xs = _tick_labels(root, panel, "x")
        ys = _tick_labels(root, panel, "y")
        assert {1.0, 10.0, 100.0} <= set(xs)
        # A log axis: equal distances per decade.
        assert xs[100.0] - xs[10.0] == pytest.approx(xs[10.0] - xs[1.0], abs=0.15)
        per_decade_x = xs[10.0] - xs[1.0]
        expected_x = xs[1.0] + per_decade_x * math.log10(cutoff[j])
        inside = [
            p
            for p in cut_lines
            if x0 <= float(re.match(r"M([\d.]+),", p.get("d")).group(1)) <= x0 + w
            and abs(float(re.match(r"M[\d.]+,([\d.]+)", p.get("d")).group(1)) - y0) < 0.01
        ]
        assert len(inside) == 1
        assert float(re.match(r"M([\d.]+),", inside[0].get("d")).group(1)) == pytest.approx(
            expected_x, abs=0.06
        )
        # Floor: interpolate in log10 between two labelled decades of this panel's y axis.
        (k_lo, y_lo), (k_hi, y_hi) = sorted(ys.items())[:2]
        per_decade_y = (y_hi - y_lo) / math.log10(k_hi / k_lo)
        expected_y = y_lo + per_decade_y * math.log10(floor[j] / k_lo)
        ours = [
            p
            for p in floor_lines
            if abs(float(re.match(r"M([\d.]+),", p.get("d")).group(1)) - x0) < 0.01
            and y0 <= float(re.match(r"M[\d.]+,([\d.]+)", p.get("d")).group(1)) <= y0 + h
        ]
        assert len(ours) == 1
        y = float(re.match(r"M[\d.]+,([\d.]+)", ours[0].get("d")).group(1))
        assert y == pytest.approx(expected_y, abs=0.15)  # positions are written to 0.1 px


def test_spectrum_names_every_joint_and_its_cutoff():
    figure, _, _ = _spectrum_figure()
    texts = ["".join(t.itertext()) for t in _parse(figure).iter(f"{NS}text")]
    assert "a: cutoff 20 Hz" in texts
    assert "b: cutoff 45 Hz" in texts
    assert "frequency [Hz]" in texts
    assert "PSD of q [rad²/Hz]" in texts
    assert {"PSD of q", "noise floor", "cutoff"} <= set(texts)


def test_envelope_keeps_every_buckets_min_and_max():
    rng = np.random.default_rng(3)
    n, buckets = 100_000, 500
    y = np.cumsum(rng.normal(size=n))
    x = np.arange(n, dtype=float)
    xe, ye = svg.envelope(x, y, buckets)
    assert xe.size <= 4 * buckets
    assert np.all(np.diff(xe) > 0)  # a subsequence, in order
    np.testing.assert_array_equal(ye, y[xe.astype(int)])
    assert xe[0] == 0
    assert xe[-1] == n - 1
    m = n // buckets
    bucket = xe.astype(int) // m
    np.testing.assert_array_equal(
        np.maximum.reduceat(ye, np.flatnonzero(np.diff(bucket, prepend=-1))), y.reshape(buckets, m).max(1)
    )
    np.testing.assert_array_equal(
        np.minimum.reduceat(ye, np.flatnonzero(np.diff(bucket, prepend=-1))), y.reshape(buckets, m).min(1)
    )


def test_envelope_leaves_short_series_alone():
    x = np.arange(10.0)
    xe, ye = svg.envelope(x, x**2, 3)
    np.testing.assert_array_equal(xe, x)
    np.testing.assert_array_equal(ye, x**2)


def test_a_long_trace_is_drawn_with_a_bounded_number_of_vertices():
    n = 60_000
    t = np.linspace(0.0, 60.0, n)
    meas = np.stack([np.sin(t), np.cos(3 * t)], axis=1)
    figure = svg.torque_plot(t, meas, 0.9 * meas, ("a", "b"))
    root = _parse(figure)
    width = float(next(r for r in root.iter(f"{NS}rect")).get("width"))
    series = [
        p for p in root.iter(f"{NS}path") if p.get("fill") == "none" and p.get("stroke") == svg.MEASURED
    ]
    assert len(series) == 2
    for p in series:
        vertices = p.get("d").count("L") + 1
        assert vertices <= 4 * width
    assert len(figure) < 100_000
    # The decimated line still reaches the series' extremes.
    panel = svg._Panel(0.0, 0.0, 100.0, 50.0, (0.0, 60.0), (-2.0, 2.0))
    d = panel.path(t, meas[:, 0], "#000")
    ys = np.array([float(v) for v in re.findall(r"[ML][\d.]+,([\d.]+)", d)])
    assert 4 < ys.size <= 400
    assert ys.min() == pytest.approx(float(panel.y(meas[:, 0].max())), abs=0.05)
    assert ys.max() == pytest.approx(float(panel.y(meas[:, 0].min())), abs=0.05)


def test_density_cells_and_shades():
    # 1 data unit = 3 px = one cell on a 30 × 30 px panel at (10, 20).
    p = svg._Panel(10.0, 20.0, 30.0, 30.0, (0.0, 10.0), (0.0, 10.0))
    x = np.array([0.5] * 5 + [1.5, 5.5])
    y = np.array([9.5] * 5 + [9.5, 0.5])
    root = _parse(f"<svg xmlns='http://www.w3.org/2000/svg'>{p.density(x, y)}</svg>")
    paths = {q.get("stroke"): q.get("d") for q in root.iter(f"{NS}path")}
    # Counts 5 and 1: the densest cell gets the darkest shade, single samples the lightest.
    assert set(paths) == {svg.DENSITY_SHADES[0], svg.DENSITY_SHADES[-1]}
    dark = [tuple(map(float, m)) for m in re.findall(r"M(\d+) (\d+)h(\d+)", paths[svg.DENSITY_SHADES[-1]])]
    light = [tuple(map(float, m)) for m in re.findall(r"M(\d+) (\d+)h(\d+)", paths[svg.DENSITY_SHADES[0]])]
    assert len(dark) == 1
    assert dark[0][0] == 10.0  # the top-left cell
    assert dark[0][2] == 3.0
    assert sorted(c[0] for c in light) == [13.0, 25.0]  # cells 1 and 5 of their rows
    assert all(c[2] == 3.0 for c in light)
    (ya,), (yb,) = {c[1] for c in light if c[0] == 13.0}, {c[1] for c in light if c[0] == 25.0}
    assert ya == dark[0][1]  # row 0
    assert yb - ya == 27.0  # row 9


def test_residual_figure_size_does_not_grow_with_the_samples():
    rng = np.random.default_rng(0)

    def figure(n):
        v = rng.uniform(-1, 1, size=(n, 2))
        r = 0.3 * np.sign(v) + 0.1 * rng.normal(size=(n, 2))
        return svg.residual_velocity_plot(v, r, ("a", "b"))

    small, large = figure(1_000), figure(60_000)
    assert len(large) < 60_000  # under one byte per sample of one joint
    # Every element is a panel part, not a sample: the same count of elements for either size.
    assert len(list(_parse(large).iter())) <= len(list(_parse(small).iter())) + 2
    assert len(list(_parse(large).iter())) < 60


def test_binned_means_follow_a_line():
    x = np.linspace(-1.0, 1.0, 2401)
    centres, means = svg.binned_means(x, 3.0 * x + 1.0, bins=24)
    np.testing.assert_allclose(centres, np.linspace(-1, 1, 25)[:-1] + 1 / 24)
    # Evenly spread samples: a bin's mean x is its centre to within half the sample spacing.
    np.testing.assert_allclose(means, 3.0 * centres + 1.0, atol=3.0 * (x[1] - x[0]))


def test_binned_means_leave_sparse_bins_empty():
    x = np.array([0.0, 0.01, 0.02, 1.0])
    _, means = svg.binned_means(x, x, bins=2, min_count=3)
    assert np.isnan(means[1])
    assert means[0] == pytest.approx(0.01)


_PROBE = """
import json, sys
from dynid.cli.main import cli
try:
    cli(sys.argv[1:], standalone_mode=False)
finally:
    print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')))
"""


def test_identify_report_does_not_import_matplotlib(tmp_path, robots_dir):
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0, seed=0)
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(1).normal(size=(t.size, 3)) * 0.02
    log = Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau, source="test")
    write_log_csv(tmp_path / "log.csv", log)
    out = tmp_path / "out"
    # A fresh interpreter: the test process may have imported matplotlib for other tests.
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            _PROBE,
            "-q",
            "identify",
            str(robot),
            str(tmp_path / "log.csv"),
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []
    html = (out / "report.html").read_text()
    # The report holds the cutoff's cross-validation curve and the residual figure.
    assert "<title>cross-validation of the cutoff: held-out torque error</title>" in html
    assert "<title>residual against velocity</title>" in html
    assert "image/png" not in html
