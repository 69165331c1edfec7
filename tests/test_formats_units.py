"""Time-unit inference, headerless CSV, Parquet, the vectorized CSV writer and ``-`` for stdio.

Oracles: the time axes are built in ns and written in a chosen unit, so the unit to infer is
known; the CSV writer must produce exactly Python's ``"%+.16e"`` text (C printf semantics) and
read back bit for bit; Parquet must read back what was written, bit for bit.
"""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.fastcsv import format_rows
from dynid.pipeline.logs.files import write_log_file
from dynid.pipeline.logs.ingest import read_log, read_log_csv
from dynid.pipeline.logs.log import write_log_csv
from helpers.logs import SineMotion, jittered_times, sine_log, write_urdf

JOINTS = ("j1", "j2")
REPO = Path(__file__).resolve().parent.parent


def _vendor(path: Path, t_values, q, header=True, time_name="time") -> Path:
    lines = [f"{time_name},q1,q2"] if header else []
    lines += [
        f"{t if isinstance(t, int) else float(t)!r},{float(a)!r},{float(b)!r}"
        for t, (a, b) in zip(t_values, q, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _motion(n, rate, seed=0, jitter=0.1):
    rng = np.random.default_rng(seed)
    t_ns = jittered_times(n, rate, rng, jitter=jitter, t0_ns=0)
    q = SineMotion.random(2, rng).q(t_ns * 1e-9)
    return t_ns, q


MAP = {"position": "q{i}", "velocity": "none", "effort": "none"}


@pytest.mark.parametrize(
    ("rate", "unit", "scale", "integer"),
    [
        (1000.0, "ms", 1e6, False),  # Franka-like float milliseconds, 1 kHz jittered
        (1000.0, "us", 1e3, True),  # integer microseconds
        (100.0, "ms", 1e6, True),  # 100 Hz integer milliseconds (step 10)
        (100.0, "ns", 1.0, True),  # 100 Hz nanoseconds since start (step 1e7)
        (100.0, "us", 1e3, False),
    ],
)
def test_time_unit_is_inferred(tmp_path, rate, unit, scale, integer):
    t_ns, q = _motion(3000, rate)
    vals = t_ns / scale
    vals = [round(v) for v in vals] if integer else list(vals)
    path = _vendor(tmp_path / "v.csv", vals, q)
    log = read_log(path, JOINTS, IngestConfig(**MAP))
    rec = log.record.to_document()["ingest"]
    assert rec["time_unit"] == unit
    assert "time_unit_inferred" in rec
    expected = np.round(np.asarray(vals, dtype=float) * scale).astype(np.int64) if integer else None
    period = np.median(np.diff(log.t_ns)) * 1e-9
    assert abs(period - 1 / rate) < 0.02 / rate
    if expected is not None:
        np.testing.assert_array_equal(log.t_ns, expected)


def test_seconds_stay_seconds(tmp_path):
    t_ns, q = _motion(500, 200.0)
    path = _vendor(tmp_path / "s.csv", list(t_ns * 1e-9), q)
    log = read_log(path, JOINTS, IngestConfig(**MAP))
    assert log.record.to_document()["ingest"]["time_unit"] == "s"
    assert "time_unit_inferred" not in log.record.to_document()["ingest"]


def test_ambiguous_time_unit_is_refused(tmp_path):
    # Step 100: 10 Hz in ms (1000 s long) or 10 kHz in µs (1 s long): both plausible.
    n = 10_001
    vals = [100 * k for k in range(n)]
    q = np.zeros((n, 2)) + np.arange(n)[:, None] * 1e-4
    path = _vendor(tmp_path / "a.csv", vals, q)
    with pytest.raises(LogFormatError, match=r"cannot tell the unit.*--time-unit"):
        read_log(path, JOINTS, IngestConfig(**MAP))
    ok = read_log(path, JOINTS, IngestConfig(time_unit="us", **MAP))
    assert ok.t_ns[1] - ok.t_ns[0] == 100_000


def test_headerless_csv_with_columns(tmp_path):
    t_ns, q = _motion(200, 100.0, jitter=0.0)
    t = list(t_ns * 1e-9)
    headed = read_log(_vendor(tmp_path / "h.csv", t, q), JOINTS, IngestConfig(**MAP))
    bare = _vendor(tmp_path / "n.csv", t, q, header=False)
    with pytest.raises(LogFormatError, match=r"no header row.*--columns"):
        read_log(bare, JOINTS, IngestConfig(**MAP))
    got = read_log(bare, JOINTS, IngestConfig(columns="time,q1,q2", **MAP))
    np.testing.assert_array_equal(got.t_ns, headed.t_ns)
    np.testing.assert_array_equal(got.position, headed.position)
    names = tmp_path / "cols.txt"
    names.write_text("time\nq1\nq2\n")
    got2 = read_log(bare, JOINTS, IngestConfig(columns=f"@{names}", **MAP))
    np.testing.assert_array_equal(got2.position, headed.position)
    with pytest.raises(LogFormatError, match="names 2 columns but the rows have 3"):
        read_log(bare, JOINTS, IngestConfig(columns="time,q1", **MAP))
    with pytest.raises(LogFormatError, match="first line holds names"):
        read_log(tmp_path / "h.csv", JOINTS, IngestConfig(columns="time,q1,q2", **MAP))


def test_columns_file_missing_is_a_usage_error(tmp_path):
    robot = write_urdf(tmp_path / "r.urdf", JOINTS)
    t_ns, q = _motion(50, 100.0)
    path = _vendor(tmp_path / "n.csv", list(t_ns * 1e-9), q, header=False)
    result = CliRunner().invoke(
        cli, ["ingest", str(robot), str(path), "-o", str(tmp_path / "o.csv"), "--columns", "@nope.txt"]
    )
    assert result.exit_code == 2
    assert "nope.txt" in result.output


def test_fast_csv_is_printf_exact():
    rng = np.random.default_rng(1)
    scales = rng.choice([1e-6, 1e-3, 1.0, 1e3, 1e9, 1e16], size=(2000, 7))
    x = rng.standard_normal((2000, 7)) * scales
    edge = [
        0.0,
        -0.0,
        1e-6,
        9.999999999999999e-7,
        1e17,
        9.999999999999998e16,
        0.1,
        1 / 3,
        1e-300,
        5e-324,
        1e300,
        np.inf,
        -np.inf,
        np.nan,
        2.5,
        0.125,
        2.0**-18 * 26215,
    ]
    x[: len(edge), 0] = edge
    text = format_rows(x)
    expected = "".join(",".join(f"{v:+.16e}" for v in row) + "\n" for row in x.tolist()).encode()
    assert text == expected
    back = np.loadtxt(io.BytesIO(text), delimiter=",")
    same = (back == x) | (np.isnan(back) & np.isnan(x))
    assert same.all()
    assert np.signbit(back[1, 0])
    # Ties to even at the 17th digit (m·2^-k with short decimal expansions).
    m = rng.integers(1, 2**20, size=5000)
    ties = np.ldexp(m.astype(float), -rng.integers(15, 24, size=5000))
    assert format_rows(ties[:, None]) == ("\n".join(f"{v:+.16e}" for v in ties) + "\n").encode()


def test_canonical_csv_and_parquet_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(2)
    log = sine_log(SineMotion.random(2, rng), jittered_times(3000, 500.0, rng, jitter=0.3), JOINTS)
    write_log_csv(tmp_path / "a.csv", log)
    write_log_csv(tmp_path / "b.csv", log)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    back = read_log_csv(tmp_path / "a.csv", JOINTS)
    np.testing.assert_array_equal(back.position, log.position)
    np.testing.assert_array_equal(back.effort, log.effort)
    pytest.importorskip("pyarrow")
    write_log_file(tmp_path / "a.parquet", log)
    pq = read_log(tmp_path / "a.parquet", JOINTS)
    np.testing.assert_array_equal(pq.t_ns, log.t_ns)
    np.testing.assert_array_equal(pq.position, log.position)
    np.testing.assert_array_equal(pq.velocity, log.velocity)
    np.testing.assert_array_equal(pq.effort, log.effort)
    assert pq.record.to_document()["ingest"]["format"] == "parquet"


def test_parquet_missing_columns_is_one_clear_error(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    pq.write_table(
        pa.table({"t_ns": np.arange(5, dtype=np.int64), "q_j1": np.zeros(5)}), tmp_path / "x.parquet"
    )
    with pytest.raises(LogFormatError, match=r"missing column.*q_j2"):
        read_log(tmp_path / "x.parquet", JOINTS)


def test_parquet_without_pyarrow_says_how_to_install(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pyarrow(name, *args, **kwargs):
        if name.startswith("pyarrow"):
            raise ImportError("no pyarrow")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    rng = np.random.default_rng(3)
    log = sine_log(SineMotion.random(2, rng), jittered_times(10, 100.0), JOINTS)
    with pytest.raises(LogFormatError, match=r"pyarrow.*dynid\[parquet\]"):
        write_log_file(tmp_path / "x.parquet", log)
    assert not list(tmp_path.iterdir())


def test_stdin_and_stdout_dash(tmp_path):
    robot = write_urdf(tmp_path / "r.urdf", JOINTS)
    rng = np.random.default_rng(4)
    log = sine_log(SineMotion.random(2, rng), jittered_times(300, 100.0), JOINTS)
    write_log_csv(tmp_path / "in.csv", log)
    data = (tmp_path / "in.csv").read_bytes()
    result = CliRunner().invoke(cli, ["ingest", str(robot), "-", "-o", "-"], input=data)
    assert result.exit_code == 0, result.output
    out = tmp_path / "out.csv"
    out.write_bytes(result.stdout_bytes)
    back = read_log_csv(out, JOINTS)
    np.testing.assert_array_equal(back.position, log.position)
    bad = CliRunner().invoke(cli, ["ingest", str(robot), "-", "-o", "-"], input=b"a,b\n1,2\n")
    assert bad.exit_code == 1
    assert "<stdin>" in bad.output


def test_python_dash_m_dynid():
    result = subprocess.run(
        [sys.executable, "-m", "dynid", "--help"], capture_output=True, text=True, check=False, cwd=REPO
    )
    assert result.returncode == 0, result.stderr
    assert "identify" in result.stdout
