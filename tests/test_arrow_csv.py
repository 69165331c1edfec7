"""CSV rows read by pyarrow (`pipeline/logs/arrow_csv.py`) give what pandas gives, piece for piece.

The oracle is the pandas read of the same file (DYNID_NO_ARROW_CSV set): the same pieces (times,
signals, chunk boundaries), the same ingest record, the same error naming the same row. Each test
also checks that pyarrow did read the rows, so a silent fallback to pandas cannot pass for it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.errors import DynidError
from dynid.pipeline.logs import arrow_csv
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.csv_reader import iter_csv
from dynid.pipeline.logs.log import write_log_csv
from helpers.logs import SineMotion, jittered_times, joint_names, set_cells, sine_log, write_vendor_csv

pytest.importorskip("pyarrow")

NAMES = joint_names(3)
CHUNK = 64


@pytest.fixture
def log():
    rng = np.random.default_rng(11)
    t = jittered_times(500, 500.0, rng, jitter=0.3)
    return sine_log(SineMotion.random(3, rng), t, NAMES)


def _read(path: Path, config: IngestConfig, chunk_rows: int | None = CHUNK):
    stream = iter_csv(path, NAMES, config, chunk_rows=chunk_rows)
    return list(stream), stream.document


def _both(monkeypatch, path: Path, config: IngestConfig, chunk_rows: int | None = CHUNK):
    """(arrow pieces, meta, blocks pyarrow yielded) and (pandas pieces, meta)."""
    taken = []
    real = arrow_csv.blocks

    def counting(*args, **kwargs):
        for block in real(*args, **kwargs):
            taken.append(block.n_rows)
            yield block

    monkeypatch.setattr(arrow_csv, "blocks", counting)
    monkeypatch.delenv(arrow_csv.DISABLE_ENV, raising=False)
    arrow = _read(path, config, chunk_rows)
    monkeypatch.setenv(arrow_csv.DISABLE_ENV, "1")
    plain = _read(path, config, chunk_rows)
    return (*arrow, taken), plain


def _assert_same(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for name in ("t_ns", "position", "velocity", "acceleration", "effort"):
            u, v = getattr(x, name), getattr(y, name)
            assert (u is None) == (v is None), name
            if u is not None:
                assert u.dtype == v.dtype, name
                np.testing.assert_array_equal(u, v, err_msg=name)


@pytest.mark.parametrize("time_unit", ["s", "ns", "ms"])
def test_vendor_layouts_read_the_same_pieces(tmp_path, monkeypatch, log, time_unit):
    path = write_vendor_csv(tmp_path / "log.csv", log, time_unit=time_unit)
    (pieces, meta, taken), (want, want_meta) = _both(monkeypatch, path, IngestConfig())
    assert sum(taken) == log.n_samples  # every row came from pyarrow
    assert taken[:-1] == [CHUNK] * (len(taken) - 1)
    _assert_same(pieces, want)
    assert meta == want_meta


def test_canonical_file_with_its_sidecar_reads_the_same(tmp_path, monkeypatch, log):
    path = tmp_path / "log.csv"
    write_log_csv(path, log)
    (pieces, meta, taken), (want, want_meta) = _both(monkeypatch, path, IngestConfig(), chunk_rows=None)
    assert taken == [log.n_samples]
    _assert_same(pieces, want)
    assert meta == want_meta


def test_empty_cells_mask_the_same_samples(tmp_path, monkeypatch, log):
    # Data rows 10 and 200: one empty position cell, one empty torque cell.
    path = set_cells(write_vendor_csv(tmp_path / "log.csv", log), {(10, 1): "", (200, 7): ""})
    (pieces, meta, taken), (want, want_meta) = _both(monkeypatch, path, IngestConfig())
    assert sum(taken) == log.n_samples
    assert sum(p.n_samples for p in pieces) == log.n_samples - 2
    _assert_same(pieces, want)
    assert meta == want_meta


def test_a_cell_pyarrow_refuses_hands_the_rest_to_pandas_with_its_row_named(tmp_path, monkeypatch, log):
    path = set_cells(write_vendor_csv(tmp_path / "log.csv", log), {(300, 2): "abc"})
    config = IngestConfig()
    monkeypatch.delenv(arrow_csv.DISABLE_ENV, raising=False)
    with pytest.raises(DynidError) as arrow:
        _read(path, config)
    monkeypatch.setenv(arrow_csv.DISABLE_ENV, "1")
    with pytest.raises(DynidError) as plain:
        _read(path, config)
    assert str(arrow.value) == str(plain.value)
    assert "data row 300" in str(arrow.value)


def test_integer_times_that_turn_fractional_are_typed_by_chunk_as_pandas_does(tmp_path, monkeypatch, log):
    """pandas types each chunk on its own: integral seconds in the first chunks, fractions later."""
    path = tmp_path / "log.csv"
    rows = ["t,q1,q2,q3"]
    for k in range(400):
        t = str(k) if k < 150 else repr(k + 0.5)
        rows.append(",".join([t, *(repr(float(v)) for v in log.position[k])]))
    path.write_text("\n".join(rows) + "\n")
    config = IngestConfig(time_unit="s", velocity="none", effort="none", acceleration="none")
    monkeypatch.setattr(arrow_csv, "_BLOCK_BYTES", 2048)  # pyarrow's batches smaller than a chunk
    (pieces, meta, taken), (want, want_meta) = _both(monkeypatch, path, config)
    assert sum(taken) == 128  # the two whole chunks of integers; pandas reads on from row 129
    _assert_same(pieces, want)
    assert meta == want_meta


def test_reading_a_plain_csv_does_not_import_pandas(tmp_path, log):
    path = tmp_path / "log.csv"
    write_log_csv(path, log)
    code = (
        "import sys\n"
        "from dynid.pipeline.logs.config import IngestConfig\n"
        "from dynid.pipeline.logs.csv_reader import iter_csv\n"
        f"pieces = list(iter_csv({str(path)!r}, {NAMES!r}, IngestConfig()))\n"
        f"assert sum(p.n_samples for p in pieces) == {log.n_samples}\n"
        "print('pandas' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_without_pyarrow_the_rows_are_pandas_s(tmp_path, monkeypatch, log):
    """pyarrow missing (a plain install): the header read without pandas, every row by pandas."""
    path = write_vendor_csv(tmp_path / "log.csv", log)

    def missing():
        raise arrow_csv.ArrowUnavailable("No module named 'pyarrow'")

    monkeypatch.setattr(arrow_csv, "_pyarrow", missing)
    monkeypatch.delenv(arrow_csv.DISABLE_ENV, raising=False)
    pieces, meta = _read(path, IngestConfig())
    monkeypatch.setenv(arrow_csv.DISABLE_ENV, "1")
    want, want_meta = _read(path, IngestConfig())
    _assert_same(pieces, want)
    assert meta == want_meta


def test_the_read_holds_a_bounded_number_of_blocks_whatever_the_file(monkeypatch, tmp_path):
    """pyarrow's streaming reader parses ahead of its consumer by a number of blocks: the memory it
    holds is bounded by the block size, not by the file (the reason `_BLOCK_BYTES` is small)."""
    import pyarrow as pa

    block = 16 << 10
    monkeypatch.setattr(arrow_csv, "_BLOCK_BYTES", block)
    rng = np.random.default_rng(5)
    path = tmp_path / "long.csv"
    values = rng.standard_normal((80_000, 8))  # 15 MB of text, 5 MB as float64: 900 blocks
    header = ",".join(["t", *(f"c{k}" for k in range(7))])
    np.savetxt(path, values, delimiter=",", header=header, comments="", fmt="%.17g")
    names = arrow_csv.plain_header(path, ",", ".")
    assert names is not None
    held = 0
    rows = 0
    for chunk in arrow_csv.blocks(path, names, names, 1024):
        rows += chunk.n_rows
        held = max(held, pa.default_memory_pool().bytes_allocated())
    assert rows == values.shape[0]
    # About 35 blocks' columns in flight (measured 34–35× the block size at 256 KiB to 4 MiB): far
    # below the 5 MB of the whole file's columns, which an unbounded read-ahead reaches.
    assert held < 100 * block
    # So the real block bounds the reader's share of simulate's 500 MB budget to about 100 MB.
    assert 100 * arrow_csv._BLOCK_BYTES <= 100 << 20
