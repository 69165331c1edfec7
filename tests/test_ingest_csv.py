"""CSV ingest: canonical files, vendor layouts mapped with patterns, TOML mappings, bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import iter_log_chunks, read_log
from dynid.pipeline.logs.log import EffortKind, write_log_csv
from helpers.cli import assert_fails_cleanly
from helpers.logs import (
    NS,
    SineMotion,
    jittered_times,
    joint_names,
    set_cells,
    sine_log,
    write_urdf,
    write_vendor_csv,
)

NAMES = joint_names(3)


@pytest.fixture
def motion() -> SineMotion:
    return SineMotion.random(3, np.random.default_rng(7))


@pytest.fixture
def log(motion: SineMotion):
    t = jittered_times(500, 500.0, np.random.default_rng(8), jitter=0.3)
    return sine_log(motion, t, NAMES)


def _run(args: list[str]):
    return CliRunner().invoke(cli, args)


def _no_output(folder: Path, name: str) -> None:
    leftovers = [p.name for p in folder.iterdir() if p.name.startswith(name) or p.name.startswith("." + name)]
    assert leftovers == [], leftovers


# --------------------------------------------------------------------------- canonical


def test_canonical_csv_round_trip_is_exact(tmp_path, log):
    """write_log_csv → read_log with the default mapping: bit-identical arrays, int64 ns times."""
    path = tmp_path / "log.csv"
    write_log_csv(path, log.replace(effort_kind=EffortKind.CURRENT))
    back = read_log(path, NAMES)
    assert back.t_ns.dtype == np.int64
    np.testing.assert_array_equal(back.t_ns, log.t_ns)
    np.testing.assert_array_equal(back.position, log.position)
    np.testing.assert_array_equal(back.velocity, log.velocity)
    np.testing.assert_array_equal(back.effort, log.effort)
    assert back.acceleration is None
    assert back.effort_kind is EffortKind.CURRENT  # from the sidecar
    assert back.record.to_document()["ingest"]["patterns"]["position"] == "q_{joint}"


def test_joints_are_matched_by_name_and_reordered(tmp_path, log):
    path = tmp_path / "log.csv"
    write_log_csv(path, log)
    back = read_log(path, NAMES[::-1])
    np.testing.assert_array_equal(back.position, log.position[:, ::-1])
    sub = read_log(path, NAMES[1:2])
    np.testing.assert_array_equal(sub.effort, log.effort[:, 1:2])


def test_chunks_equal_whole_read(tmp_path, log):
    path = tmp_path / "log.csv"
    pos = log.position.copy()
    pos[[10, 123, 124, 299, 300], 1] = np.nan  # masked samples, two runs crossing chunk edges
    write_vendor_csv(path, log.replace(position=pos), time="t")
    cfg = IngestConfig(position="q{i}", velocity="dq{i}", effort="tau{i}")
    whole = read_log(path, NAMES, cfg)
    stream = iter_log_chunks(path, NAMES, cfg, chunk_rows=61)
    pieces = list(stream)
    assert len(pieces) > 5
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in pieces]), whole.t_ns)
    np.testing.assert_array_equal(np.concatenate([p.position for p in pieces]), whole.position)
    assert whole.n_samples == log.n_samples - 5
    assert stream.document["ingest"]["n_masked"] == 5


# --------------------------------------------------------------------------- vendor layouts


def test_kuka_style_patterns_with_index(tmp_path, log):
    path = write_vendor_csv(tmp_path / "kuka.csv", log, position="q{i}", velocity="dq{i}", effort="tau{i}")
    cfg = IngestConfig(position="q{i}", velocity="dq{i}", effort="tau{i}")
    back = read_log(path, NAMES, cfg)
    np.testing.assert_array_equal(back.position, log.position)
    np.testing.assert_array_equal(back.velocity, log.velocity)
    # The same layout is detected without patterns.
    auto = read_log(path, NAMES)
    np.testing.assert_array_equal(auto.effort, log.effort)
    assert auto.record.to_document()["ingest"]["patterns"] == {
        "position": "q{i}",
        "velocity": "dq{i}",
        "acceleration": None,
        "effort": "tau{i}",
    }


def test_ur_rtde_space_delimited_zero_based_and_current(tmp_path, log):
    """UR's RTDE client: spaces, `timestamp`, actual_q_0..; motor current declared as such."""
    path = write_vendor_csv(
        tmp_path / "rtde.csv",
        log,
        time="timestamp",
        position="actual_q_{i0}",
        velocity="actual_qd_{i0}",
        effort="actual_current_{i0}",
        delimiter=" ",
        extra_columns={"robot_mode": np.full(log.n_samples, 7.0)},
    )
    cfg = IngestConfig(effort="actual_current_{i0}", effort_kind="current")
    back = read_log(path, NAMES, cfg)
    assert back.record.to_document()["ingest"]["delimiter"] == "whitespace"
    np.testing.assert_array_equal(back.position, log.position)
    np.testing.assert_array_equal(back.velocity, log.velocity)
    np.testing.assert_array_equal(back.effort, log.effort)
    assert back.effort_kind is EffortKind.CURRENT
    # Float seconds are converted relative to the first value: intervals exact to the ns rounding.
    np.testing.assert_allclose(np.diff(back.t_ns), np.diff(log.t_ns), atol=1)


def test_joint_name_pattern_degrees_and_integer_ms(tmp_path, motion):
    t = jittered_times(400, 250.0)  # 4 ms grid: integer milliseconds are exact
    log = sine_log(motion, t, NAMES)
    path = write_vendor_csv(
        tmp_path / "deg.csv",
        log,
        time="stamp_ms",
        time_unit="ms",
        position="pos_{joint}",
        velocity="vel_{joint}",
        effort=None,
        delimiter=";",
        angle_scale=180 / np.pi,
    )
    revolute = (True, False, True)
    back = read_log(path, NAMES, IngestConfig(time="stamp_ms", angle_unit="deg"), revolute=revolute)
    assert back.record.to_document()["ingest"]["time_unit"] == "ms"
    np.testing.assert_array_equal(back.t_ns - back.t_ns[0], t - t[0])
    np.testing.assert_allclose(back.position[:, [0, 2]], log.position[:, [0, 2]], rtol=1e-15, atol=1e-15)
    # The prismatic joint is not converted.
    np.testing.assert_allclose(back.position[:, 1], log.position[:, 1] * 180 / np.pi, rtol=1e-15)
    assert back.effort is None


def test_epoch_nanosecond_integers_are_exact(tmp_path, log):
    path = write_vendor_csv(tmp_path / "ns.csv", log, time="t_ns", time_unit="ns", relative_time=False)
    back = read_log(path, NAMES)
    np.testing.assert_array_equal(back.t_ns, log.t_ns)


def test_signal_can_be_skipped(tmp_path, log):
    path = write_vendor_csv(tmp_path / "v.csv", log)
    back = read_log(path, NAMES, IngestConfig(velocity="none"))
    assert back.velocity is None
    assert back.effort is not None


def test_isolated_nan_cells_mask_their_sample(tmp_path, log):
    vel = log.velocity.copy()
    vel[[5, 77], 2] = np.nan
    path = write_vendor_csv(tmp_path / "nan.csv", log.replace(velocity=vel))
    back = read_log(path, NAMES)
    keep = np.setdiff1d(np.arange(log.n_samples), [5, 77])
    np.testing.assert_array_equal(back.t_ns - back.t_ns[0], log.t_ns[keep] - log.t_ns[0])
    np.testing.assert_array_equal(back.velocity, log.velocity[keep])
    assert back.record.to_document()["ingest"]["n_masked"] == 2
    assert "dropped 2 of 500 rows" in back.record.to_document()["ingest"]["warnings"][0]


# --------------------------------------------------------------------------- config


def test_config_round_trip_and_unknown_key():
    cfg = IngestConfig(position="q{i}", time_unit="ms", effort_kind="current", max_masked_gap_s=0.05)
    assert IngestConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(LogFormatError, match="unknown ingest setting"):
        IngestConfig.from_dict({"posiiton": "q{i}"})
    with pytest.raises(LogFormatError, match="angle_unit must be rad or deg"):
        IngestConfig.from_dict({"angle-unit": "grad"})


def test_toml_mapping_file_via_cli(tmp_path, log):
    """A lab writes its mapping once (flat keys or [ingest]); flags override the file."""
    path = write_vendor_csv(tmp_path / "kuka.csv", log, position="q{i}", velocity="dq{i}", effort="tau{i}")
    toml = tmp_path / "mapping.toml"
    toml.write_text(
        'position = "q{i}"\nvelocity = "dq{i}"\neffort = "tau{i}"\neffort-kind = "current"\n'
        "[differentiate]\ncutoff = 8.0\n",
        encoding="utf-8",
    )
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out = tmp_path / "out.csv"
    res = _run(
        [
            "ingest",
            str(robot),
            str(path),
            "--config",
            str(toml),
            "--effort-kind",
            "torque",
            "-o",
            str(out),
        ]
    )
    assert res.exit_code == 0, res.output
    side = json.loads((tmp_path / "out.csv.json").read_text())
    assert side["effort_kind"] == "torque"
    assert side["ingest"]["patterns"]["velocity"] == "dq{i}"
    assert "ingest: 500 samples × 3 joints" in res.stderr
    back = read_log(out, NAMES)
    np.testing.assert_array_equal(back.position, log.position)


def test_cli_json_summary(tmp_path, log):
    path = write_vendor_csv(tmp_path / "kuka.csv", log)
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    res = _run(["ingest", str(robot), str(path), "-o", str(tmp_path / "o.csv"), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["n_samples"] == 500
    assert data["signals"] == ["q", "qd", "tau"]


# --------------------------------------------------------------------------- bad inputs


def _bad_csv_cases(tmp_path: Path, log) -> dict[str, tuple[Path, list[str], str]]:
    cases: dict[str, tuple[Path, list[str], str]] = {}
    p = write_vendor_csv(tmp_path / "missing.csv", log)
    cases["missing column"] = (
        p,
        ["--position", "q{i}", "--effort", "torque{i}"],
        "missing column(s) torque1, torque2, torque3 for the effort pattern 'torque{i}'",
    )
    p = set_cells(write_vendor_csv(tmp_path / "text.csv", log), {(5, 2): "abc"})
    cases["non-numeric cell"] = (p, [], "non-numeric value 'abc' in column 'q2' at data row 5")
    pos = log.position.copy()
    pos[100:140, 0] = np.nan  # 40 samples at 500 Hz = 80 ms > max(20 ms, 3 periods)
    p = write_vendor_csv(tmp_path / "nanrun.csv", log.replace(position=pos))
    cases["NaN run"] = (p, [], "missing or NaN values in 40 samples between t = ")
    t = log.t_ns.copy()
    t[6], t[7] = t[7], t[6]
    p = write_vendor_csv(tmp_path / "back.csv", log.replace(t_ns=t))
    cases["time backwards"] = (p, [], "time goes backwards at data row 8")
    t = log.t_ns.copy()
    t[4] = t[3]
    p = write_vendor_csv(tmp_path / "dup.csv", log.replace(t_ns=t))
    cases["duplicated stamps"] = (p, [], "at data rows 4 and 5")
    p = tmp_path / "other.csv"
    write_log_csv(p, log.replace(joint_names=("shoulder", "elbow", "wrist")))
    cases["unknown joint names"] = (
        p,
        [],
        "no position columns for the robot's joints joint_1, joint_2, joint_3; "
        "the file's q_ columns name joints elbow, shoulder, wrist",
    )
    p = tmp_path / "empty.csv"
    p.write_text("")
    cases["empty file"] = (p, [], "the file is empty (no header line)")
    p = tmp_path / "header.csv"
    p.write_text("t,q1,q2,q3\n")
    cases["header only"] = (p, [], "the file has a header but no data rows")
    p = write_vendor_csv(tmp_path / "notime.csv", log, time="clock")
    cases["no time column"] = (p, [], "no time column (tried t, time, timestamp")
    p = write_vendor_csv(tmp_path / "pat.csv", log)
    cases["pattern without placeholder"] = (
        p,
        ["--position", "q"],
        "column pattern 'q' has no {i}, {i0} or {joint}",
    )
    return cases


@pytest.mark.parametrize(
    "case",
    [
        "missing column",
        "non-numeric cell",
        "NaN run",
        "time backwards",
        "duplicated stamps",
        "unknown joint names",
        "empty file",
        "header only",
        "no time column",
        "pattern without placeholder",
    ],
)
def test_bad_csv_fails_cleanly(tmp_path, log, case):
    src, extra, message = _bad_csv_cases(tmp_path, log)[case]
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    res = _run(["ingest", str(robot), str(src), "-o", str(out_dir / "log.csv"), *extra])
    assert_fails_cleanly(res, src, message, out_dir)


def test_library_errors_are_typed(tmp_path, log):
    cases = _bad_csv_cases(tmp_path, log)
    with pytest.raises(SignalError):
        read_log(cases["time backwards"][0], NAMES)
    with pytest.raises(LogFormatError):
        read_log(cases["non-numeric cell"][0], NAMES)
    with pytest.raises(LogFormatError, match="no such file or directory"):
        read_log(tmp_path / "nope.csv", NAMES)


def test_output_may_not_overwrite_input(tmp_path, log):
    path = write_vendor_csv(tmp_path / "x.csv", log)
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    before = path.read_bytes()
    res = _run(["ingest", str(robot), str(path), "-o", str(path)])
    assert res.exit_code == 2
    assert path.read_bytes() == before


def test_masked_gap_limit_can_be_raised(tmp_path, log):
    pos = log.position.copy()
    pos[100:140, 0] = np.nan
    path = write_vendor_csv(tmp_path / "nanrun.csv", log.replace(position=pos))
    back = read_log(path, NAMES, IngestConfig(max_masked_gap_s=0.5))
    assert back.n_samples == 460
    assert (back.t_ns[100] - back.t_ns[99]) > 40 * NS / 500 * 0.9


# --------------------------------------------------------------- values: duplicates, magnitudes, limits

LIMITS3 = (np.full(3, -3.0), np.full(3, 3.0))
"""The ±3 rad limits `write_urdf` gives every joint: range 6 rad, so the tolerance is
max(0.1 rad, 10 % · 6 rad) = 0.6 rad, i.e. samples count beyond ±3.6 rad."""


def _csv_with_positions(tmp_path: Path, log, q: np.ndarray, name: str = "q.csv") -> Path:
    return write_vendor_csv(tmp_path / name, log.replace(position=q))


def test_duplicated_column_is_refused_naming_it(tmp_path, log):
    """pandas would rename the second q1 to q1.1 and read the first silently: dynid refuses."""
    src = write_vendor_csv(tmp_path / "dup.csv", log, extra_columns={"q1": log.position[:, 1]})
    assert src.read_text().splitlines()[0] == "t,q1,q2,q3,dq1,dq2,dq3,tau1,tau2,tau3,q1"
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    res = _run(["ingest", str(robot), str(src), "-o", str(out_dir / "log.csv")])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(f"Error: {src}: column(s) q1 appear more than once in the header"), (
        res.stderr
    )
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(out_dir.iterdir()) == []
    with pytest.raises(LogFormatError, match=r"column\(s\) q1 appear more than once"):
        read_log(src, NAMES, IngestConfig(position="q{i}"))


def test_duplicated_unused_column_is_harmless(tmp_path, log):
    note = np.zeros(log.n_samples)
    src = write_vendor_csv(tmp_path / "dup.csv", log, extra_columns={"mode": note})
    lines = src.read_text().splitlines()
    src.write_text("\n".join([lines[0] + ",mode"] + [line + ",7" for line in lines[1:]]) + "\n")
    back = read_log(src, NAMES)
    np.testing.assert_array_equal(back.position, log.position)


def test_degrees_read_as_radians_are_refused_with_a_hint(tmp_path, log):
    """Positions written in degrees (57× the rad values) against ±3 rad limits: exit 1 naming the column,
    the value and the limit, hinting --angle-unit deg; with --angle-unit deg the same file reads."""
    src = write_vendor_csv(tmp_path / "deg.csv", log, angle_scale=180 / np.pi)
    assert np.abs(log.position).max() < 3.6  # in rad the motion is within the tolerance
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    res = _run(["ingest", str(robot), str(src), "-o", str(out_dir / "log.csv")])
    assert res.exit_code == 1, res.output
    # Joint 1 is checked first; the value named is its farthest one (farthest from ±3.6 = largest |q|).
    deg = log.position[:, 0] * 180 / np.pi
    k = int(np.argmax(np.abs(deg)))
    n_far = int((np.abs(deg) > 3.6).sum())
    assert n_far > 5
    expected = (
        f"Error: {src}: column 'q1' holds {float(repr(float(deg[k]))):.6g} at data row {k + 1}, outside "
        f"joint_1's limits [-3, 3] rad by more than 0.6 rad (at least {n_far} samples that far out). "
        "The values look like degrees: add --angle-unit deg"
    )
    assert res.stderr.startswith(expected), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(out_dir.iterdir()) == []
    out = out_dir / "log.csv"
    res = _run(["ingest", str(robot), str(src), "--angle-unit", "deg", "-o", str(out)])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(read_log(out, NAMES).position, log.position, rtol=1e-14, atol=1e-14)
    # The escape hatch for a robot file with wrong limits.
    res = _run(["ingest", str(robot), str(src), "--no-check-positions", "-o", str(out)])
    assert res.exit_code == 0, res.output


def test_limit_tolerance_and_allowance(tmp_path, log):
    """Inside the 0.6 rad tolerance: silent. Up to 5 samples beyond it: kept with a warning. 6: refused."""
    q = log.position.copy()
    q[10:110, 1] = 3.59  # an encoder slightly past its limit, within tolerance
    back = read_log(_csv_with_positions(tmp_path, log, q, "a.csv"), NAMES, limits=LIMITS3)
    assert back.record.to_document()["ingest"]["warnings"] == []
    np.testing.assert_array_equal(back.position, q)
    q[[200, 250, 300, 350, 400], 2] = -3.61
    back = read_log(_csv_with_positions(tmp_path, log, q, "b.csv"), NAMES, limits=LIMITS3)
    (warning,) = back.record.to_document()["ingest"]["warnings"]
    assert "5 sample(s) of column 'q3' outside joint_3's limits [-3, 3] rad by more than 0.6 rad" in warning
    assert "(e.g. -3.61 at data row 201); kept" in warning
    q[450, 2] = 3.7
    with pytest.raises(SignalError, match=r"column 'q3' holds 3.7 at data row 451, outside joint_3's limits"):
        read_log(_csv_with_positions(tmp_path, log, q, "c.csv"), NAMES, limits=LIMITS3)
    # Without limits (or with the check off) nothing is checked.
    assert read_log(_csv_with_positions(tmp_path, log, q, "c.csv"), NAMES).n_samples == log.n_samples
    off = IngestConfig(check_limits=False)
    assert read_log(tmp_path / "c.csv", NAMES, off, limits=LIMITS3).n_samples == log.n_samples


def test_limit_allowance_counts_across_streamed_chunks(tmp_path, log):
    q = log.position.copy()
    rows = [20, 90, 160, 230, 300, 370]  # one per 61-row chunk
    q[rows, 0] = 9.0
    path = _csv_with_positions(tmp_path, log, q)
    stream = iter_log_chunks(path, NAMES, chunk_rows=61, limits=LIMITS3)
    with pytest.raises(
        SignalError, match=r"column 'q1' holds 9 at data row 21, .*at least 6 samples that far out"
    ):
        list(stream)
    q[rows[-1], 0] = 0.0
    stream = iter_log_chunks(
        _csv_with_positions(tmp_path, log, q, "five.csv"), NAMES, chunk_rows=61, limits=LIMITS3
    )
    assert sum(p.n_samples for p in stream) == log.n_samples
    assert "5 sample(s) of column 'q1'" in stream.document["ingest"]["warnings"][0]


def test_unlimited_degenerate_and_prismatic_limits(tmp_path, log):
    """±inf (continuous / absent) and zero-width (a URDF's way to say none) limits are not checked; a
    prismatic joint's tolerance is in metres and gets no degrees hint."""
    q = log.position.copy()
    q[:, 0] += 100.0
    q[:, 1] = 0.3 + 20.0 * np.sin(np.arange(log.n_samples) * 0.01)
    path = _csv_with_positions(tmp_path, log, q)
    free = (np.array([-np.inf, 0.0, -3.0]), np.array([np.inf, 0.0, 3.0]))
    assert read_log(path, NAMES, limits=free).n_samples == log.n_samples
    slide = (np.array([-np.inf, 0.0, -3.0]), np.array([np.inf, 0.5, 3.0]))
    with pytest.raises(SignalError) as err:
        read_log(path, NAMES, limits=slide, revolute=(True, False, True))
    text = str(err.value)
    # range 0.5 m → tolerance max(0.01 m, 0.05 m) = 0.05 m
    assert "outside joint_2's limits [0, 0.5] m by more than 0.05 m" in text
    assert "degrees" not in text


def test_absurd_magnitudes_are_refused_naming_column_and_row(tmp_path, log):
    eff = log.effort.copy()
    eff[36, 1] = 1e100
    src = write_vendor_csv(tmp_path / "huge.csv", log.replace(effort=eff))
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    res = _run(["ingest", str(robot), str(src), "-o", str(out_dir / "log.csv")])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(f"Error: {src}: column 'tau2' holds 1e+100 at data row 37: "), res.stderr
    assert list(out_dir.iterdir()) == []
    q = log.position.copy()
    q[400, 2] = -1e7  # beyond any limit too: the magnitude is what is reported
    with pytest.raises(SignalError, match=r"column 'q3' holds -1e\+07 at data row 401: no joint signal"):
        read_log(_csv_with_positions(tmp_path, log, q), NAMES, limits=LIMITS3)
    # Up to 1e6 is believable (a big joint's torque), and ±inf stays a masked sample.
    eff[36, 1] = 9.9e5
    eff[40, 0] = -np.inf
    back = read_log(write_vendor_csv(tmp_path / "ok.csv", log.replace(effort=eff)), NAMES)
    assert back.n_samples == log.n_samples - 1
    assert back.effort[36, 1] == 9.9e5


def test_require_effort_and_check_positions_helper(tmp_path, log):
    from dynid.pipeline.logs.checks import check_positions_within_limits
    from dynid.pipeline.model.load import load_robot

    src = write_vendor_csv(tmp_path / "noeff.csv", log, effort=None)
    assert read_log(src, NAMES).effort is None
    with pytest.raises(LogFormatError, match="the log has no effort columns") as err:
        read_log(src, NAMES, require_effort=True)
    assert str(err.value).startswith(f"{src}: ")
    model = load_robot(write_urdf(tmp_path / "r.urdf", NAMES))
    assert check_positions_within_limits(log, model) == []
    with pytest.raises(SignalError, match=r"q_joint_1 holds .* outside joint_1's limits \[-3, 3\] rad"):
        check_positions_within_limits(log.replace(position=log.position * 180 / np.pi), model)
