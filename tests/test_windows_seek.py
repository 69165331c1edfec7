"""Windows of long files are read from near their start: MCAP chunks, Parquet row groups, CSV rows.

Each reader skips what lies before the earliest window (`windows._seek_target_ns`): an indexed
MCAP file's chunks (bisection on the stamps of probed chunks), a Parquet file's row groups (their
time statistics), a CSV's rows (bisection on byte offsets). The tests read the same windows with
and without the skip (the skip switched off is today's read from the start) and compare the
samples and the records bit for bit, then the files identify, predict and differentiate write;
instrumented readers count what was decompressed or parsed.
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
from dynid.pipeline.estimation.stack import split_log
from dynid.pipeline.logs import bag_reader, csv_reader, parquet
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.ingest import iter_log_chunks, read_log
from dynid.pipeline.logs.log import Log, sidecar_path, write_log_csv
from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap
from dynid.pipeline.model.load import load_robot
from helpers.identify import sines, with_friction

RATE = 1000.0
DURATION = 240.0
T0_NS = 1_700_000_000_000_000_000
FORMATS = ("csv", "mcap", "parquet")
CHUNK_ROWS = 10_000


@pytest.fixture(scope="module")
def robot(robots_dir):
    return robots_dir / "planar_2r.toml"


@pytest.fixture(scope="module")
def logs(tmp_path_factory, robot):
    """The same 240 s, 1 kHz log of the planar 2R arm as CSV, MCAP (jittered receive times,
    about 25 chunks) and Parquet (row groups of 5000 rows)."""
    model = with_friction(load_robot(robot))
    _t, q, qd, qdd = sines(model, DURATION, RATE, seed=5)
    tau = inverse_dynamics(model, q, qd, qdd)
    t_ns = T0_NS + np.round(np.arange(q.shape[0]) / RATE * 1e9).astype(np.int64)
    log = Log(t_ns, model.joint_names, q, velocity=qd, effort=tau, source="synthetic")
    folder = tmp_path_factory.mktemp("seek")
    write_log_csv(folder / "log.csv", log)
    recv = t_ns + np.random.default_rng(1).integers(0, 3_000_000, t_ns.shape[0])
    order = np.argsort(recv, kind="stable")
    shuffled = Log(t_ns[order], log.joint_names, q[order], velocity=qd[order], effort=tau[order])
    write_jointstate_mcap(folder / "log.mcap", shuffled, log_time_ns=recv[order])
    with parquet.LogParquetWriter(
        folder / "log.parquet", log.joint_names, ("position", "velocity", "effort")
    ) as w:
        for piece in split_log(log, 5000):
            w.add(piece)
        w.commit({"source": "synthetic"})
    return {fmt: folder / f"log.{fmt}" for fmt in FORMATS}, model


@pytest.fixture
def no_seek(monkeypatch):
    """Switch the skip off: every reader reads from the start, as before the readers sought."""

    def off() -> None:
        monkeypatch.setattr(csv_reader, "_may_seek", lambda *args: False)
        monkeypatch.setattr(parquet, "_groups_from", lambda source, groups, batches, windows: groups)
        monkeypatch.setattr(bag_reader._McapSource, "chunk_seek", lambda self, topic: None)

    return off


def _read(path: Path, names, config: IngestConfig, chunk_rows: int | None):
    """(t_ns, q, q̇, τ, the ingest document) of a read: streamed in pieces, or read_log's."""
    if chunk_rows is None:
        log = read_log(path, names, config)
        return log.t_ns, log.position, log.velocity, log.effort, log.record.to_document()
    stream = iter_log_chunks(path, names, config, chunk_rows=chunk_rows)
    pieces = [p for p in stream if p.n_samples]
    return (
        *(
            np.concatenate([getattr(p, k) for p in pieces])
            for k in ("t_ns", "position", "velocity", "effort")
        ),
        stream.document,
    )


def _counts(document: dict) -> dict:
    """The ingest record without what counts the rows or messages read."""
    counted = ("n_read", "n_kept", "n_masked", "n_masked_leading", "n_masked_trailing", "n_messages")
    ingest = document["ingest"]
    return {k: v for k, v in ingest.items() if k not in (*counted, "decoded", "skipped_to_ns")}


WINDOWS = {
    "start": IngestConfig(window=("0:20",)),
    "middle": IngestConfig(window=("100:130",)),
    "end": IngestConfig(window=("200:",)),
    "late, closed": IngestConfig(window=("225:239.9995",)),
    "two": IngestConfig(window=("30:40", "150:170")),
    "absolute": IngestConfig(window_abs=(f"{T0_NS / 1e9 + 120}:{T0_NS / 1e9 + 150}",)),
}


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("chunk_rows", [CHUNK_ROWS, None], ids=["stream", "read_log"])
@pytest.mark.parametrize("where", list(WINDOWS))
def test_a_seeking_read_gives_the_samples_and_record_of_a_full_read(logs, no_seek, fmt, chunk_rows, where):
    paths, model = logs
    config = WINDOWS[where]
    seeking = _read(paths[fmt], model.joint_names, config, chunk_rows)
    no_seek()
    full = _read(paths[fmt], model.joint_names, config, chunk_rows)
    for a, b in zip(seeking[:4], full[:4], strict=True):
        np.testing.assert_array_equal(a, b)
    skipped = seeking[4]["ingest"].get("skipped_to_ns")
    if where in ("end", "late, closed") and fmt != "parquet":
        # Read to the end of the file: the counts are of what was read, and the record says
        # from when; all the rest is the full read's.
        assert isinstance(skipped, int)
        assert skipped < T0_NS + round(float(config.windows[0].start_s or 0) * 1e9)
        assert seeking[4]["ingest"]["n_read"] < full[4]["ingest"]["n_read"]
        assert _counts(seeking[4]) == _counts(full[4])
    else:
        # A read that stops at the window's end records no counts; Parquet's are the file's
        # (the row groups skipped are counted from their metadata).
        assert skipped is None
        assert seeking[4] == full[4]


def _count_reads(monkeypatch) -> dict[str, int]:
    """Instrument the readers: MCAP chunks decompressed, CSV and Parquet rows parsed."""
    counts = {"mcap": 0, "csv": 0, "parquet": 0}
    chunk_data = bag_reader.McapFile._chunk_data
    csv_piece = csv_reader._CsvChunks.piece
    parquet_piece = parquet._ParquetBatches.piece

    def chunk(self, body, offset):
        counts["mcap"] += 1
        return chunk_data(self, body, offset)

    def csv_rows(self, frame):
        counts["csv"] += frame.shape[0]
        return csv_piece(self, frame)

    def parquet_rows(self, batch):
        counts["parquet"] += batch.num_rows
        return parquet_piece(self, batch)

    monkeypatch.setattr(bag_reader.McapFile, "_chunk_data", chunk)
    monkeypatch.setattr(csv_reader._CsvChunks, "piece", csv_rows)
    monkeypatch.setattr(parquet._ParquetBatches, "piece", parquet_rows)
    return counts


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_late_window_reads_about_what_an_early_one_does(logs, monkeypatch, fmt):
    """Seeking happened: a window at 200 s reads little more than one at 0 s, far below the file."""
    paths, model = logs
    counts = _count_reads(monkeypatch)

    def cost(window: str) -> int:
        counts[fmt] = 0
        _read(paths[fmt], model.joint_names, IngestConfig(window=(window,)), CHUNK_ROWS)
        return counts[fmt]

    early, late, whole = cost("0:10"), cost("200:210"), cost("0:")
    # The late window's margin may need one piece more. MCAP counts chunks of 7 s: plus the
    # bisection's probes, and the window with its margin spans up to three chunks.
    extra = int(np.ceil(np.log2(whole))) + 4 if fmt == "mcap" else 0
    assert late <= 2 * early + extra, (early, late, whole)
    assert late < (0.4 if fmt == "mcap" else 0.2) * whole


def test_an_error_inside_the_window_names_the_row_of_a_full_read(logs, tmp_path, no_seek):
    """Rows after a skip have no row number: the error is found again from the start."""
    paths, model = logs
    lines = paths["csv"].read_text().splitlines(keepends=True)
    row = 150_000  # data row 150000, at 149.999 s
    cells = lines[row].split(",")
    cells[1] = "oops"
    lines[row] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("".join(lines))
    (tmp_path / "bad.csv.json").write_bytes(sidecar_path(paths["csv"]).read_bytes())
    config = IngestConfig(window=("140:160",))
    with pytest.raises(LogFormatError) as seeking:
        _read(bad, model.joint_names, config, CHUNK_ROWS)
    no_seek()
    with pytest.raises(LogFormatError) as full:
        _read(bad, model.joint_names, config, CHUNK_ROWS)
    assert str(seeking.value) == str(full.value)
    assert f"data row {row}" in str(seeking.value)


def test_a_csv_whose_times_do_not_increase_is_read_from_the_start(logs, tmp_path, monkeypatch):
    """The bisection's premise checked on its probes: a file shuffled in the middle is read whole."""
    paths, model = logs
    lines = paths["csv"].read_text().splitlines(keepends=True)
    header, rows = lines[:1], lines[1:]
    middle = slice(60_000, 200_000)
    rows[middle] = rows[middle][::-1]
    bad = tmp_path / "shuffled.csv"
    bad.write_text("".join(header + rows))
    (tmp_path / "shuffled.csv.json").write_bytes(sidecar_path(paths["csv"]).read_bytes())
    counts = _count_reads(monkeypatch)
    with pytest.raises(Exception, match="time goes backwards"):
        _read(bad, model.joint_names, IngestConfig(window=("220:230",)), CHUNK_ROWS)
    assert counts["csv"] > 60_000  # read from the start, into the shuffled rows


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _outputs(robot, path: Path, out: Path) -> dict[str, bytes]:
    """model.json of identify, predict's CSV (two windows), differentiate's states (absolute)."""
    t0 = T0_NS / 1e9
    fit = out / "fit"
    result = _run(
        "identify", robot, path, "-o", fit, "--window", "150:190", "--cutoff", "10", "--no-armature"
    )
    assert result.exit_code == 0, result.output
    pred = out / "pred.csv"
    result = _run(
        "predict", robot, fit / "model.json", path, "-o", pred, "--window", "160:170", "--window", "200:"
    )
    assert result.exit_code == 0, result.output
    states = out / "states.csv"
    result = _run("differentiate", robot, path, "-o", states, "--window-abs", f"{t0 + 180}:{t0 + 200}")
    assert result.exit_code == 0, result.output
    return {
        "model.json": (fit / "model.json").read_bytes(),
        "pred.csv": pred.read_bytes(),
        "states.csv": states.read_bytes(),
        "states.csv.json": sidecar_path(states).read_bytes(),
    }


@pytest.mark.parametrize("fmt", FORMATS)
def test_identify_predict_differentiate_write_the_same_bytes(logs, robot, tmp_path, no_seek, fmt):
    paths, _ = logs
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    seeking = _outputs(robot, paths[fmt], tmp_path / "a")
    no_seek()
    full = _outputs(robot, paths[fmt], tmp_path / "b")
    for name in full:
        a = seeking[name].replace(str(tmp_path / "a").encode(), b"OUT")
        b = full[name].replace(str(tmp_path / "b").encode(), b"OUT")
        if name == "pred.csv" or a == b:
            assert a == b, name
            continue
        # The window "200:" of predict reads to the end: its counts are of what was read.
        doc_a, doc_b = json.loads(a), json.loads(b)
        assert doc_a == doc_b, name


def test_an_mcap_whose_receive_clock_is_not_its_stamps_clock_seeks_by_stamps(logs, tmp_path, monkeypatch):
    """The chunk index holds log times (receive clock); the bisection reads stamps, so a bag whose
    clocks differ (simulated time in the stamps) is sought as well, and gives the same samples."""
    paths, model = logs
    whole = read_log(paths["mcap"], model.joint_names)
    receive = whole.t_ns + 10**18  # another clock, far from the stamps'
    moved = tmp_path / "clocks.mcap"
    write_jointstate_mcap(moved, whole, log_time_ns=receive)
    counts = _count_reads(monkeypatch)
    config = IngestConfig(window=("200:210",))
    seeking = _read(moved, model.joint_names, config, CHUNK_ROWS)
    read_chunks = counts["mcap"]
    monkeypatch.setattr(bag_reader._McapSource, "chunk_seek", lambda self, topic: None)
    full = _read(moved, model.joint_names, config, CHUNK_ROWS)
    for a, b in zip(seeking[:4], full[:4], strict=True):
        np.testing.assert_array_equal(a, b)
    assert seeking[4] == full[4]
    assert read_chunks < 0.5 * (counts["mcap"] - read_chunks)
