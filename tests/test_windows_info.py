"""Time windows (--window, --window-abs) and `dynid info` on logs with known static stretches.

The log: the planar 2R arm at rest for REST_S seconds, a sum-of-sines excitation, and at rest
again; torques are the model's exact inverse dynamics (plus friction) at every sample, so the
static parts are consistent data too. What differs is the motion's start and stop: position is
continuous but velocity jumps there, and a zero-phase filter smears that jump into the
neighbouring samples (Gibbs ringing of the differentiated q̈), which biases a fit over the whole
log. Inside the excitation window there is no such kink, so the fit is close to exact.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.info import BLOCK_S, log_info
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.logs.windows import parse_window
from dynid.pipeline.model.load import load_robot
from helpers.identify import sines, with_friction

REST_S = 4.0
MOVE_S = 20.0
RATE = 200.0
T0_NS = 1_700_000_000_000_000_000


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def robot(robots_dir):
    return robots_dir / "planar_2r.toml"


def rest_move_rest(model, rest_s=REST_S, move_s=MOVE_S, rate=RATE):
    """t_ns, q, τ: at rest, moving (sines), at rest again; exact torques throughout."""
    _t, q, qd, qdd = sines(model, move_s, rate, seed=3)
    n_rest = int(rest_s * rate)
    q_all = np.vstack([np.repeat(q[:1], n_rest, 0), q, np.repeat(q[-1:], n_rest, 0)])
    qd_all = np.vstack([np.zeros((n_rest, model.n_dof)), qd, np.zeros((n_rest, model.n_dof))])
    qdd_all = np.vstack([np.zeros((n_rest, model.n_dof)), qdd, np.zeros((n_rest, model.n_dof))])
    tau = inverse_dynamics(model, q_all, qd_all, qdd_all)
    t_ns = T0_NS + np.round(np.arange(q_all.shape[0]) / rate * 1e9).astype(np.int64)
    return t_ns, q_all, tau


@pytest.fixture(scope="module")
def rest_log(tmp_path_factory, robot):
    model = with_friction(load_robot(robot))
    t_ns, q, tau = rest_move_rest(model)
    path = tmp_path_factory.mktemp("rest") / "rest.csv"
    write_log_csv(path, Log(t_ns, model.joint_names, q, effort=tau, source="synthetic"))
    return path, model


def test_parse_window_spellings():
    assert (parse_window("5:35").start_s, parse_window("5:35").end_s) == (5.0, 35.0)
    assert parse_window(":30").start_s is None
    assert parse_window("2.5:").end_s is None
    for bad in ("5", "a:b", "9:3", "-1:4", "1:2:3"):
        with pytest.raises(ValueError, match="window"):
            parse_window(bad)
    assert parse_window("-1:4", absolute=True).start_s == -1.0


def test_window_keeps_the_samples_inside(rest_log):
    path, model = rest_log
    whole = read_log(path, model.joint_names)
    cut = read_log(path, model.joint_names, IngestConfig(window=("4:24",)))
    t = (whole.t_ns - whole.t_ns[0]) * 1e-9
    inside = (t >= 4.0) & (t <= 24.0)
    np.testing.assert_array_equal(cut.t_ns, whole.t_ns[inside])
    np.testing.assert_array_equal(cut.position, whole.position[inside])
    rec = cut.record.to_document()["ingest"]["windows"][0]
    assert rec["window"] == "4:24"
    assert rec["n_samples"] == int(inside.sum())
    # The same window in the log's own clock.
    t0 = whole.t_ns[0] * 1e-9
    absolute = read_log(path, model.joint_names, IngestConfig(window_abs=(f"{t0 + 4}:{t0 + 24}",)))
    assert abs(absolute.n_samples - cut.n_samples) <= 1


def test_two_windows_are_two_segments_and_overlap_is_refused(rest_log):
    path, model = rest_log
    two = read_log(path, model.joint_names, IngestConfig(window=("0:2", "10:12")))
    t = (two.t_ns - two.t_ns[0]) * 1e-9
    assert np.diff(t).max() > 7.9  # the gap between the segments stays in the time axis
    with pytest.raises(ValueError, match="overlap"):
        IngestConfig(window=("0:5", "4:8"))
    # A relative window against an absolute one: only the log's first sample tells.
    t0 = two.t_ns[0] * 1e-9
    with pytest.raises(LogFormatError, match="overlap"):
        read_log(path, model.joint_names, IngestConfig(window=("0:5",), window_abs=(f"{t0 + 4}:{t0 + 8}",)))


def test_empty_window_is_one_clear_error(rest_log, tmp_path, robot):
    path, _ = rest_log
    out = tmp_path / "log.csv"
    result = CliRunner().invoke(cli, ["ingest", str(robot), str(path), "-o", str(out), "--window", "100:200"])
    assert result.exit_code == 1
    assert "--window 100:200 holds no sample" in result.output
    assert "lasts 27.995 s" in result.output  # 5600 samples at 200 Hz
    assert not out.exists()


def test_bad_window_spelling_is_a_usage_error(rest_log, tmp_path, robot):
    path, _ = rest_log
    result = CliRunner().invoke(
        cli, ["ingest", str(robot), str(path), "-o", str(tmp_path / "x.csv"), "--window", "9:3"]
    )
    assert result.exit_code == 2
    assert "end must be after the start" in result.output


def _param_error(model_json: Path, truth: dict[str, float]) -> float:
    doc = json.loads(model_json.read_text())
    est = {p["name"]: p["value"] for p in doc["parameters"]}
    keys = sorted(set(est) & set(truth))
    assert keys
    num = np.linalg.norm([est[k] - truth[k] for k in keys])
    return float(num / np.linalg.norm([truth[k] for k in keys]))


def test_identify_with_and_without_window(rest_log, robot, tmp_path):
    """The window drops the rest and the start/stop kinks: the fit gets much closer to the truth."""
    path, _model = rest_log
    outs = {}
    for name, extra in (("whole", []), ("window", ["--window", f"{REST_S + 0.5}:{REST_S + MOVE_S - 0.5}"])):
        out = tmp_path / name
        # One fixed filter for both: the comparison is about the window, not about the cutoffs
        # each log's cross-validation would choose.
        result = _run("identify", robot, path, "-o", out, "--json", "--no-armature", "--cutoff", "10", *extra)
        assert result.exit_code == 0, result.output
        outs[name] = json.loads(result.stdout)
    whole, window = outs["whole"], outs["window"]
    doc = json.loads((tmp_path / "window" / "model.json").read_text())
    assert doc["ingest"]["window"] == [f"{REST_S + 0.5}:{REST_S + MOVE_S - 0.5}"]
    assert (tmp_path / "window" / "report.md").read_text().count("--window") >= 1
    assert window["n_samples"] < whole["n_samples"] - 2 * REST_S * RATE * 0.9
    # Exact torques: what is left is differentiation error. Inside the excitation it is the
    # filter's small error on smooth sines; the whole log adds the start/stop kinks.
    assert window["relative_error"] < 0.01
    assert window["relative_error"] < 0.5 * whole["relative_error"]
    report = (tmp_path / "whole" / "report.md").read_text()
    assert "| static |" in report
    assert "| suggestion |" in report


def test_info_finds_the_static_stretches(rest_log):
    path, _ = rest_log
    info = log_info(path)
    assert info.joint_names == ("joint1", "joint2")
    assert info.signals == {"position": True, "velocity": False, "acceleration": False, "effort": True}
    assert abs(info.rate_hz - RATE) < 1e-6
    assert info.n_gaps == 0
    assert len(info.static) == 2
    first, last = info.static
    total = 2 * REST_S + MOVE_S - 1 / RATE
    # Blocks of BLOCK_S: each boundary is found within one block.
    assert first.start_s == 0.0
    assert abs(first.end_s - REST_S) <= BLOCK_S
    assert abs(last.start_s - (REST_S + MOVE_S)) <= BLOCK_S
    assert abs(last.end_s - total) <= 1e-6
    lo, hi = (float(x) for x in info.suggested_window.split(":"))
    assert abs(lo - REST_S) <= BLOCK_S
    assert abs(hi - (REST_S + MOVE_S)) <= BLOCK_S


def test_info_finds_saturated_efforts(tmp_path, robot):
    model = with_friction(load_robot(robot))
    t_ns, q, tau = rest_move_rest(model, rest_s=0.0)
    limit = 0.8 * np.abs(tau[:, 0]).max()
    clipped = tau.copy()
    clipped[:, 0] = np.clip(tau[:, 0], -limit, limit)
    path = tmp_path / "clip.csv"
    write_log_csv(path, Log(t_ns, model.joint_names, q, effort=clipped))
    info = log_info(path)
    held = [s for s in info.saturated if s.joint == "joint1"]
    assert held
    assert all(abs(abs(s.value) - limit) < 1e-12 for s in held)
    assert not [s for s in info.saturated if s.joint == "joint2"]
    # Every clipped run of 10+ samples is listed (up to the listing limit).
    t = (t_ns - t_ns[0]) * 1e-9
    at_limit = np.abs(clipped[:, 0]) == limit
    assert all(at_limit[np.searchsorted(t, s.start_s)] for s in held)


def test_info_cli_text_and_json(rest_log):
    path, _ = rest_log
    result = _run("info", path)
    assert result.exit_code == 0
    assert "static stretches" in result.stdout
    assert "suggested: --window" in result.stdout
    data = json.loads(_run("info", path, "--json").stdout)
    assert data["logs"][0]["n_samples"] == int((2 * REST_S + MOVE_S) * RATE)
    assert len(data["logs"][0]["static"]) == 2


def test_predict_and_validate_take_windows(rest_log, robot, tmp_path):
    """Each window is its own segment: predictions exist inside both, nowhere else."""
    path, _ = rest_log
    out = tmp_path / "fit"
    assert _run("identify", robot, path, "-o", out, "--window", "4.5:23.5").exit_code == 0
    pred = tmp_path / "pred.csv"
    result = _run(
        "predict", robot, out / "model.json", path, "-o", pred, "--window", "6:10", "--window", "15:20"
    )
    assert result.exit_code == 0, result.output
    t = np.loadtxt(pred, delimiter=",", skiprows=1)[:, 0]
    assert ((t >= 6) & (t <= 10) | (t >= 15) & (t <= 20)).all()
    assert (t < 12).any()
    assert (t > 13).any()
    assert _run("validate", robot, out / "model.json", path, "--window", "6:20").exit_code == 0
    # The same prediction on stdout.
    piped = _run(
        "predict", robot, out / "model.json", path, "-o", "-", "--window", "6:10", "--window", "15:20"
    )
    assert piped.exit_code == 0
    assert piped.stdout_bytes == pred.read_bytes()


def test_differentiate_takes_windows(rest_log, robot, tmp_path):
    path, model = rest_log
    out = tmp_path / "states.csv"
    result = _run("differentiate", robot, path, "-o", out, "--window", "5:10", "--window", "15:20")
    assert result.exit_code == 0, result.output
    from dynid.pipeline.logs.ingest import read_log_csv

    states = read_log_csv(out, model.joint_names)
    t = (states.t_ns - read_log(path, model.joint_names).t_ns[0]) * 1e-9
    assert ((t >= 5) & (t <= 10) | (t >= 15) & (t <= 20)).all()
    assert (t < 12).any()
    assert (t > 13).any()


def test_the_log_is_not_read_past_the_last_window():
    """Times only increase: once a piece ends after every window, no further piece is read."""
    from dynid.pipeline.logs.log import LogStream
    from dynid.pipeline.logs.windows import apply_windows

    read = []

    def pieces():
        for k in range(20):  # 20 pieces of 1 s at 100 Hz
            read.append(k)
            t = (k * 100 + np.arange(100)) * 10_000_000
            yield Log(t.astype(np.int64), ("j",), np.zeros((100, 1)), effort=np.zeros((100, 1)))

    document: dict[str, object] = {"ingest": {"format": "csv", "path": "x.csv"}}
    windows = (parse_window("0.5:2.5"),)
    kept = list(apply_windows(LogStream(pieces(), document), windows, "x.csv"))
    assert sum(p.n_samples for p in kept) == 201  # 0.50 … 2.50 s at 10 ms
    assert read == [0, 1, 2]  # the piece holding 2.5 s is the last one read
    # A window open at its end reads the whole log.
    read.clear()
    list(apply_windows(LogStream(pieces(), dict(document)), (parse_window("0.5:"),), "x.csv"))
    assert read == list(range(20))
