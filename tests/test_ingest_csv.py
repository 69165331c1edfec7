"""CSV ingest: canonical files, vendor layouts mapped with patterns, TOML mappings, bad inputs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

# tests/ is not a package (import-mode=importlib): make the shared helpers importable.
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _log_helpers import (
    NS,
    SineMotion,
    jittered_times,
    joint_names,
    sine_log,
    write_urdf,
    write_vendor_csv,
)
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.ingest import IngestConfig, iter_log_chunks, read_config_file, read_log
from dynid.pipeline.logdata import EffortKind, write_log_csv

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
    assert back.meta["ingest"]["patterns"]["position"] == "q_{joint}"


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
    assert stream.meta["ingest"]["n_masked"] == 5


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
    assert auto.meta["ingest"]["patterns"] == {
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
    assert back.meta["ingest"]["delimiter"] == "whitespace"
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
    assert back.meta["ingest"]["time_unit"] == "ms"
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
    assert back.meta["ingest"]["n_masked"] == 2
    assert "dropped 2 of 500 rows" in back.meta["ingest"]["warnings"][0]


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
        'position = "q{i}"\nvelocity = "dq{i}"\neffort = "tau{i}"\neffort_kind = "current"\n'
        "[differentiate]\ncutoff_hz = 8.0\n",
        encoding="utf-8",
    )
    assert read_config_file(toml) == {
        "ingest": {"position": "q{i}", "velocity": "dq{i}", "effort": "tau{i}", "effort_kind": "current"},
        "differentiate": {"cutoff_hz": 8.0},
    }
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out = tmp_path / "out.csv"
    res = _run(
        [
            "ingest",
            str(path),
            "-r",
            str(robot),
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
    res = _run(["ingest", str(path), "-r", str(robot), "-o", str(tmp_path / "o.csv"), "--json"])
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
    p = write_vendor_csv(tmp_path / "text.csv", log)
    lines = p.read_text().splitlines()
    cells = lines[5].split(",")
    cells[2] = "abc"
    lines[5] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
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
    res = _run(["ingest", str(src), "-r", str(robot), "-o", str(out_dir / "log.csv"), *extra])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(f"Error: {src}: "), res.stderr
    assert message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.output
    assert list(out_dir.iterdir()) == []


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
    res = _run(["ingest", str(path), "-r", str(robot), "-o", str(path)])
    assert res.exit_code == 2
    assert path.read_bytes() == before


def test_masked_gap_limit_can_be_raised(tmp_path, log):
    pos = log.position.copy()
    pos[100:140, 0] = np.nan
    path = write_vendor_csv(tmp_path / "nanrun.csv", log.replace(position=pos))
    back = read_log(path, NAMES, IngestConfig(max_masked_gap_s=0.5))
    assert back.n_samples == 460
    assert (back.t_ns[100] - back.t_ns[99]) > 40 * NS / 500 * 0.9
