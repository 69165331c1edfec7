"""Reports: tables, flags, embedded plots, determinism, model.json round trip."""

from __future__ import annotations

import dataclasses
import re
from xml.etree import ElementTree

import numpy as np
import pytest
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import DynidError, ModelFileError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import joint_errors, solve
from dynid.pipeline.estimation.model_file import build_model_file, read_model, robot_record, write_model
from dynid.pipeline.estimation.stack import stack_log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.report import svg
from dynid.pipeline.report.render import render_html, render_markdown, text_table, write_report
from helpers.identify import state_log, with_friction

OPTS = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)


@pytest.fixture(scope="module")
def model_file(robots_dir):
    path = robots_dir / "planar_2r.toml"
    model = with_friction(load_robot(path))
    base = find_base_parameters(model, OPTS, rng=np.random.default_rng(0))
    stack = stack_log(model, state_log(model, 10.0, 100.0, noise=0.05), OPTS, base)
    return build_model_file(
        robot=robot_record(model.name, path),
        stack=stack,
        estimate=solve(stack),
        differentiation=None,
        ingest=None,
    )


def _row(text, name):
    return next(line for line in text.splitlines() if line.startswith(f"| {name} |"))


def test_markdown_flags_on_the_torque_relative_figure(model_file):
    rho = np.full(len(model_file.names), 0.5)
    rho[0], rho[1] = 2.0, 8.0
    info = dataclasses.replace(model_file.estimation, torque_rel_pct=tuple(rho.tolist()))
    mf = dataclasses.replace(model_file, estimation=info)
    text = render_markdown(mf)
    assert "σ·rms(column)/rms(τ)" in text
    assert "| caution: ρ 2 % > 1 % |" in _row(text, mf.names[0])
    assert "| poor: ρ 8 % > 5 % |" in _row(text, mf.names[1])
    assert "| ok (ρ 0.5 %) |" in _row(text, mf.names[2])
    assert f"Poorly identified (> 5 % of a joint's torque): {mf.names[1]}." in text


def test_markdown_has_the_tables_and_flags(model_file):
    # A model file without the torque-relative figure (older files) flags on %σ.
    rel = np.full(len(model_file.names), 1.0)
    rel[0], rel[1] = 15.0, 45.0
    info = dataclasses.replace(model_file.estimation, torque_rel_pct=None)
    mf = dataclasses.replace(model_file, rel_std_pct=rel, estimation=info)
    text = render_markdown(mf)
    for heading in ("## Data", "## Rank and condition", "## Base parameters", "## Residuals per joint"):
        assert heading in text
    for name in mf.names:
        assert f"| {name} |" in text
    assert "| caution: %σ 15 % > 10 % |" in _row(text, mf.names[0])
    assert "| poor: %σ 45 % > 30 % |" in _row(text, mf.names[1])
    assert f"Poorly identified (%σ > 30 %): {mf.names[1]}." in text
    assert "joint1.IzzR = " not in text  # the definition column drops the name
    assert "joint1.Izz + 0.25·joint2.m" in text


def test_html_embeds_its_plots_as_svg_and_is_deterministic(model_file):
    html = render_html(model_file)
    figures = re.findall(r"<svg .*?</svg>", html, flags=re.S)
    titles = [re.search(r"<title>(.*?)</title>", f).group(1) for f in figures]
    n = len(model_file.joint_names)
    # Per joint a window and the full length; no differentiation record here, so no spectrum.
    assert len([t for t in titles if "measured and predicted torque" in t]) == 2 * n
    assert [t for t in titles if "measured and predicted torque" not in t] == [
        "relative error per joint",
        "parameter flags",
        "residual against velocity",
        "residual histograms",
    ]
    for fig in figures:
        root = ElementTree.fromstring(fig)  # well-formed XML
        assert root.tag == "{http://www.w3.org/2000/svg}svg"
    # A fit figure: one path per series (no per-sample element), over the window it shows.
    paths = ElementTree.fromstring(figures[1]).findall("{http://www.w3.org/2000/svg}path")
    series = [
        p for p in paths if p.get("fill") == "none" and p.get("stroke") in (svg.MEASURED, svg.PREDICTED)
    ]
    assert len(series) == 2
    assert model_file.trace is not None
    k = model_file.trace.t.size
    assert 50 <= series[0].get("d").count("L") + 1 < k
    assert "Residual" in html
    assert "image/png" not in html
    assert render_html(model_file) == html
    assert "<table" in html


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [
        (0.0, 1.0, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
        (-3.2, 7.9, [-2.0, 0.0, 2.0, 4.0, 6.0]),
        (12.0, 13.0, [12.0, 12.2, 12.4, 12.6, 12.8, 13.0]),
    ],
)
def test_nice_ticks_are_round_steps_inside_the_range(lo, hi, expected):
    np.testing.assert_allclose(svg.nice_ticks(lo, hi, 5), expected, atol=1e-12)


def test_write_report_picks_the_format_from_the_extension(tmp_path, model_file):
    assert write_report(tmp_path / "r.md", model_file) == "md"
    assert write_report(tmp_path / "r.html", model_file) == "html"
    assert (tmp_path / "r.md").read_text().startswith("# dynid identification report")
    figures = sorted(p.name for p in (tmp_path / "r_figures").iterdir())
    assert "errors.svg" in figures
    assert "flags.svg" in figures
    assert all(f"(r_figures/{name})" in (tmp_path / "r.md").read_text() for name in figures)
    with pytest.raises(DynidError, match="report format"):
        write_report(tmp_path / "r.pdf", model_file)
    assert not (tmp_path / "r.pdf").exists()


def test_model_json_round_trip(tmp_path, model_file):
    write_model(tmp_path / "m.json", model_file)
    back = read_model(tmp_path / "m.json")
    np.testing.assert_array_equal(back.values, model_file.values)
    np.testing.assert_array_equal(back.covariance, model_file.covariance)
    assert back.names == model_file.names
    assert back.options == model_file.options
    assert render_markdown(back) == render_markdown(model_file)
    write_model(tmp_path / "m2.json", back)
    assert (tmp_path / "m2.json").read_bytes() == (tmp_path / "m.json").read_bytes()


@pytest.mark.parametrize(
    "content",
    ["not json", '{"format": "something-else"}', '{"format": "dynid-model", "version": 1, "base": {}}'],
)
def test_bad_model_json_is_refused(tmp_path, content):
    path = tmp_path / "m.json"
    path.write_text(content)
    with pytest.raises(ModelFileError):
        read_model(path)


def test_joint_error_table():
    measured = np.array([[1.0, 2.0], [-1.0, -2.0], [1.0, 2.0], [-1.0, -2.0]])
    predicted = measured * np.array([0.9, 1.0])
    e = joint_errors(("a", "b"), measured, predicted)
    np.testing.assert_allclose(e.rms, [0.1, 0.0])
    np.testing.assert_allclose(e.rel_rms, [0.1, 0.0])
    table = text_table(["joint", "x"], [["a", "1"], ["bb", "22"]])
    assert table.splitlines()[0].startswith("joint")


@pytest.mark.parametrize(
    ("schema", "message"),
    [(None, "has no schema version"), (3, "has schema 3, but this dynid reads schemas 1, 2 only")],
)
def test_model_json_schema_is_checked(tmp_path, model_file, schema, message):
    """model.json says its layout version; a missing or unknown one is refused in one line."""
    import json as _json

    write_model(tmp_path / "m.json", model_file)
    doc = _json.loads((tmp_path / "m.json").read_text())
    assert doc["schema"] == doc["schema_version"] == 2
    for key in ("schema", "schema_version"):
        if schema is None:
            del doc[key]
        else:
            doc[key] = schema
    (tmp_path / "m.json").write_text(_json.dumps(doc))
    with pytest.raises(ModelFileError) as info:
        read_model(tmp_path / "m.json")
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 'm.json'}: {message}")
    assert "Re-run `dynid identify` or `dynid solve`" in text
    assert "\n" not in text


@pytest.mark.parametrize("keep", ["schema", "schema_version"])
def test_model_json_is_read_with_either_schema_key(tmp_path, model_file, keep):
    import json as _json

    write_model(tmp_path / "m.json", model_file)
    doc = _json.loads((tmp_path / "m.json").read_text())
    del doc["schema_version" if keep == "schema" else "schema"]
    (tmp_path / "m.json").write_text(_json.dumps(doc))
    assert read_model(tmp_path / "m.json").names == model_file.names


def test_model_file_typed_views(model_file):
    """The attributes the commands read are the metrics and estimate record written to model.json."""
    assert model_file.cond_scaled == model_file.metrics.cond_scaled
    assert model_file.cond == model_file.metrics.cond
    assert model_file.relative_error == model_file.metrics.relative_error
    assert model_file.rank == model_file.base.rank
    assert model_file.n_columns == model_file.base.n_columns
    assert model_file.data_rank == len(model_file.names)
    assert [r.joint for r in model_file.per_joint] == list(model_file.joint_names)
    assert model_file.dropped == ()


def test_model_files_compare_by_value(tmp_path, model_file):
    write_model(tmp_path / "m.json", model_file)
    a, b = read_model(tmp_path / "m.json"), read_model(tmp_path / "m.json")
    assert a == b
    assert hash(a) == hash(b)
    assert a.base == model_file.base
    assert hash(a.base) == hash(model_file.base)
    assert a != dataclasses.replace(a, values=a.values * 2)


def test_joint_errors_streamed_equal_one_shot():
    """validate's piece-by-piece sums give the figures of the whole log (one implementation)."""
    from dynid.pipeline.estimation.estimate import JointErrorSums

    rng = np.random.default_rng(3)
    measured = rng.normal(size=(50, 2))
    predicted = measured + rng.normal(scale=0.1, size=(50, 2))
    sums = JointErrorSums(("a", "b"))
    sums.add(measured[:20], predicted[:20])
    sums.add(measured[20:20], predicted[20:20])
    sums.add(measured[20:], predicted[20:])
    streamed, whole = sums.result(), joint_errors(("a", "b"), measured, predicted)
    np.testing.assert_allclose(streamed.rms, whole.rms, rtol=1e-14)
    np.testing.assert_array_equal(streamed.max_abs, np.abs(measured - predicted).max(axis=0))
    np.testing.assert_allclose(whole.rms, np.sqrt(((measured - predicted) ** 2).mean(axis=0)), rtol=1e-14)
    assert streamed.n_samples == 50
