"""One canonical-CSV reader (the ingest reader) and one sidecar reader."""

from __future__ import annotations

import numpy as np
import pytest
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.ingest import read_log, read_log_csv
from dynid.pipeline.logs.log import Log, canonical_joint_names, read_sidecar, write_log_csv
from helpers.logs import set_cells


def _write(path, n=200):
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000 + 5_000_000_000
    q = np.column_stack([np.sin(np.arange(n) * 0.01), np.cos(np.arange(n) * 0.01)])
    write_log_csv(path, Log(t_ns, ("a", "b"), q, effort=q * 2.0))
    return t_ns, q


def test_canonical_reader_masks_an_empty_cell_like_ingest(tmp_path):
    path = tmp_path / "log.csv"
    t_ns, q = _write(path)
    set_cells(path, {(10, 2): ""})  # q_b of data row 10
    log = read_log_csv(path)
    assert log.joint_names == ("a", "b")
    assert log.n_samples == 199
    np.testing.assert_array_equal(log.t_ns, np.delete(t_ns, 9))
    np.testing.assert_array_equal(log.position, np.delete(q, 9, axis=0))
    same = read_log(path, ("a", "b"))
    np.testing.assert_array_equal(same.t_ns, log.t_ns)
    np.testing.assert_array_equal(same.effort, log.effort)


def test_refuse_missing_names_the_column_and_row(tmp_path):
    path = tmp_path / "traj.csv"
    _write(path)
    set_cells(path, {(10, 2): ""})
    with pytest.raises(LogFormatError, match=r"column q_b at data row 10"):
        read_log_csv(path, ("a", "b"), refuse_missing=True)


def test_sidecar_reader(tmp_path):
    path = tmp_path / "log.csv"
    _write(path)
    assert read_sidecar(path)["joint_names"] == ["a", "b"]
    assert read_sidecar(tmp_path / "none.csv") == {}
    (tmp_path / "log.csv.json").write_text("[1, 2]")
    with pytest.raises(LogFormatError, match="sidecar JSON is not an object"):
        read_sidecar(path)
    (tmp_path / "log.csv.json").write_text("{")
    with pytest.raises(LogFormatError, match="not valid JSON"):
        read_log_csv(path)


def test_canonical_joint_names(tmp_path):
    path = tmp_path / "log.csv"
    _write(path)
    assert canonical_joint_names(path) == ("a", "b")
    (tmp_path / "x.csv").write_text("t,x\n0,1\n")
    with pytest.raises(LogFormatError, match="no q_<joint> columns"):
        canonical_joint_names(tmp_path / "x.csv")
