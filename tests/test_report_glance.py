"""The report read at a glance (issue 22): the verdict first, figures whose labels stay inside
their box and whose colours follow the flags, the parameter table against the robot file, the
Markdown figures beside the report, `dynid compare`, and `dynid analyze` drawn without
matplotlib."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import solve
from dynid.pipeline.estimation.model_file import build_model_file, robot_record, write_model
from dynid.pipeline.estimation.sections import JointError, ValidationEntry
from dynid.pipeline.estimation.stack import stack_log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.report import charts, svg
from dynid.pipeline.report.compare import compare_models
from dynid.pipeline.report.parameters import nominal_values
from dynid.pipeline.report.render import render_html, render_markdown, write_report
from helpers.identify import state_log, with_friction

OPTS = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)
NS = "{http://www.w3.org/2000/svg}"


def _model(robots_dir: Path, seed: int = 0, noise: float = 0.05, duration: float = 10.0):
    path = robots_dir / "planar_2r.toml"
    model = with_friction(load_robot(path))
    base = find_base_parameters(model, OPTS, rng=np.random.default_rng(0))
    stack = stack_log(model, state_log(model, duration, 100.0, noise=noise, seed=seed), OPTS, base)
    mf = build_model_file(
        robot=robot_record(model.name, path),
        stack=stack,
        estimate=solve(stack),
        differentiation=None,
        ingest=None,
    )
    validation = ValidationEntry(
        log="other.csv",
        n_samples=500,
        relative_error=0.04,
        per_joint=tuple(JointError(j, 0.1, 0.03 + 0.01 * k, 3.0) for k, j in enumerate(mf.joint_names)),
    )
    return dataclasses.replace(mf, validation=(validation,))


@pytest.fixture(scope="module")
def model_file(robots_dir):
    return _model(robots_dir)


def _svgs(page: str) -> list[str]:
    return re.findall(r"<svg .*?</svg>", page, flags=re.S)


def _text_boxes(figure: str):
    """(text, x0, y0, x1, y1) of every <text>, with a conservative width (0.6 em a character,
    which system-ui's digits and lower-case letters stay under) and the font size as height."""
    root = ElementTree.fromstring(figure)
    for el in root.iter(f"{NS}text"):
        content = "".join(el.itertext())
        size = float(el.get("font-size", "10"))
        width = 0.6 * size * len(content)
        transform = el.get("transform", "")
        match = re.match(r"translate\(([-\d.]+),([-\d.]+)\) rotate\((-?\d+)\)", transform)
        anchor = el.get("text-anchor", "start")
        shift = {"start": 0.0, "middle": 0.5, "end": 1.0}[anchor]
        if match:
            x, y, angle = float(match.group(1)), float(match.group(2)), int(match.group(3))
            if angle == -90:  # the text runs upward from (x, y)
                yield content, x - size, y - (1 - shift) * width, x + 0.3 * size, y + shift * width
            else:  # -45: the text runs up and left (text-anchor end) from (x, y)
                d = width * 0.7072
                yield content, x - d, y - d - size, x + size * 0.3, y + size * 0.3
            continue
        x, y = float(el.get("x", "0")), float(el.get("y", "0"))
        yield content, x - shift * width, y - size, x + (1 - shift) * width, y + 0.3 * size


def _assert_labels_inside(figure: str) -> None:
    root = ElementTree.fromstring(figure)
    assert root.get("role") == "img"
    assert root.get("aria-label")
    assert root.find(f"{NS}title") is not None
    _, _, w, h = (float(v) for v in root.get("viewBox").split())
    for content, x0, y0, x1, y1 in _text_boxes(figure):
        inside = x0 >= -0.5 and y0 >= -0.5 and x1 <= w + 0.5 and y1 <= h + 0.5
        assert inside, (
            f"{content!r} at ({x0:.0f}, {y0:.0f})–({x1:.0f}, {y1:.0f}) leaves the {w:.0f}×{h:.0f} box of "
            f"{root.find(f'{NS}title').text!r}"
        )


def test_the_verdict_comes_before_the_parameter_table(model_file):
    page = render_html(model_file, "out/model.json")
    assert page.index("class='verdict") < page.index("class='parameters'")
    assert page.index("class='verdict") < page.index("<svg")
    verdict = page[page.index("class='verdict") : page.index("</section>")]
    for fact in ("fit error per joint", "validation", "conditioning", "parameters flagged", "rows kept"):
        assert f"<dt>{fact}</dt>" in verdict
    robot = model_file.robot_path
    assert f"dynid validate {robot} out/model.json OTHER_LOG" in verdict
    assert f"dynid physical {robot} out/model.json -o out/model.json" in verdict
    assert f"dynid export {robot} out/model.json -o" in verdict
    text = render_markdown(model_file, "out/model.json")
    assert text.index("> **Model") < text.index("| parameter | value | σ | 95 % interval")


def test_every_figure_keeps_its_labels_inside_its_box(model_file):
    figures = _svgs(render_html(model_file))
    assert len(figures) >= 6
    for figure in figures:
        _assert_labels_inside(figure)
    assert render_html(model_file).count("<figcaption>") >= len(figures) - len(model_file.joint_names)


def test_axis_labels_make_room_for_long_tick_labels():
    t = np.linspace(0.0, 10.0, 400)
    big = 12345.678 * np.sin(t)
    _assert_labels_inside(charts.joint_fit_plot(t, big, 0.999 * big, 1e-4 * np.cos(t), "a long title"))
    _assert_labels_inside(
        charts.grouped_bars(("a_very_long_joint_name", "b"), [("x", np.array([1.0, 2e5]), "#000")], "y", "t")
    )
    _assert_labels_inside(
        charts.box_plot([np.arange(10.0), 1e-6 * np.arange(1.0, 10.0)], ("j1", "j2"), "M_ii", "t", log=True)
    )
    _assert_labels_inside(charts.heatmap(np.eye(3) * 0.5, ("shoulder_pan", "elbow", "wrist"), "coupling"))


def test_the_flag_colours_follow_the_flags(model_file):
    rho = np.full(len(model_file.names), 0.5)
    rho[0], rho[1] = 2.0, 8.0
    info = dataclasses.replace(model_file.estimation, torque_rel_pct=tuple(rho.tolist()))
    mf = dataclasses.replace(model_file, estimation=info)
    page = render_html(mf)
    flags = mf.flags()
    figure = next(f for f in _svgs(page) if "<title>parameter flags</title>" in f)
    bars = {
        p.get("data-flag"): (p.get("fill"), p.get("d").count("Z"))
        for p in ElementTree.fromstring(figure).iter(f"{NS}path")
        if p.get("data-flag")
    }
    expected = dict(zip(charts.FLAG_INDEX, svg.FLAG_COLORS, strict=True))
    for flag, (fill, count) in bars.items():
        assert fill == expected[flag]
        assert count == flags.count(flag)
    assert sum(count for _, count in bars.values()) == len(flags)
    assert re.findall(r"data-flag='(\w+)'>", page) == flags


def test_the_table_compares_with_the_robot_file(model_file, robots_dir):
    robot = with_friction(load_robot(robots_dir / "planar_2r.toml"))
    nominal = nominal_values(model_file)
    # The fixture's robot file has no friction; the data were made with it, so compare on its own file.
    expected = model_file.base.base_values(parameter_vector(load_robot(model_file.robot_path), OPTS))
    np.testing.assert_allclose(nominal, expected[list(model_file.columns)])
    assert robot is not None
    text = render_markdown(model_file)
    name = model_file.names[0]
    row = next(line for line in text.splitlines() if line.startswith(f"| {name} |")).split(" | ")
    value, sigma = float(model_file.values[0]), float(model_file.std[0])
    lo, hi = (float(v) for v in row[3].split(" … "))
    assert lo == pytest.approx(value - 1.96 * sigma, rel=2e-3)
    assert hi == pytest.approx(value + 1.96 * sigma, rel=2e-3)
    assert float(row[5]) == pytest.approx((value - nominal[0]) / sigma, rel=2e-3)
    moved = dataclasses.replace(
        model_file, robot=dataclasses.replace(model_file.robot, path="/nowhere/robot.urdf")
    )
    assert nominal_values(moved) is None
    assert "| — | — |" in render_markdown(moved)


def test_markdown_figures_are_files_beside_the_report(tmp_path, model_file):
    stale = tmp_path / "report_figures" / "old.svg"
    stale.parent.mkdir()
    stale.write_text("old")
    write_report(tmp_path / "report.md", model_file)
    names = sorted(p.name for p in (tmp_path / "report_figures").iterdir())
    assert "old.svg" not in names
    text = (tmp_path / "report.md").read_text()
    for name in names:
        assert f"(report_figures/{name})" in text
        _assert_labels_inside((tmp_path / "report_figures" / name).read_text())
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_compare_z_and_verdict(tmp_path, robots_dir):
    a, b = _model(robots_dir, seed=0), _model(robots_dir, seed=5, noise=0.08)
    c = compare_models([a, b], ["a.json", "b.json"], n_states=200, seed=1)
    doc = c.to_dict()
    assert doc["schema_version"] == 1
    p = doc["parameters"][0]
    assert set(p) == {"name", "values", "sigmas", "z"}
    z = (p["values"][1] - p["values"][0]) / np.hypot(p["sigmas"][1], p["sigmas"][0])
    assert p["z"] == [0.0, pytest.approx(z)]
    assert len(doc["torque_difference"]["rms"][0]) == len(a.joint_names)
    assert c.verdict()[0].startswith("b.json: ")
    again = compare_models([a, b], ["a.json", "b.json"], n_states=200, seed=1)
    assert again.to_dict() == doc


def test_compare_refuses_other_robots_and_bases(tmp_path, model_file):
    write_model(tmp_path / "a.json", model_file)
    other = dataclasses.replace(model_file, robot=dataclasses.replace(model_file.robot, sha256="0" * 64))
    write_model(tmp_path / "b.json", other)
    combination = model_file.base.combination.copy()
    combination[0, 0] += 1.0
    rebased = dataclasses.replace(
        model_file, base=dataclasses.replace(model_file.base, combination=combination)
    )
    write_model(tmp_path / "c.json", rebased)
    runner = CliRunner()
    for name, words in (("b.json", "another robot"), ("c.json", "other base parameters")):
        args = ["compare", str(tmp_path / "a.json"), str(tmp_path / name), "-o", str(tmp_path / "x.html")]
        result = runner.invoke(cli, args)
        assert result.exit_code == 1
        assert words in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.html").exists()
    with pytest.raises(ModelFileError, match="another robot"):
        compare_models([model_file, other], ["a", "b"])
    result = runner.invoke(
        cli,
        [
            "compare",
            str(tmp_path / "a.json"),
            str(tmp_path / "a.json"),
            "-o",
            str(tmp_path / "x.html"),
            "--json",
        ],
    )
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert data["changed"] == [{"payload": [], "friction": [], "other": []}]
    page = (tmp_path / "x.html").read_text()
    for figure in _svgs(page):
        _assert_labels_inside(figure)


def test_analyze_figures_are_svg_with_labels_inside(tmp_path, robots_dir):
    page = tmp_path / "a.html"
    result = CliRunner().invoke(
        cli, ["-q", "analyze", str(robots_dir / "planar_2r.toml"), "--samples", "30", "-o", str(page)]
    )
    assert result.exit_code == 0, result.output
    figures = _svgs(page.read_text())
    assert len(figures) == 3
    for figure in figures:
        _assert_labels_inside(figure)
