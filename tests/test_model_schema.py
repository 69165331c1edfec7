"""model.json layouts: a schema-1 file written by an earlier dynid is read (migrated on load) and
used; the current layout keeps each fact once; unknown schemas are refused (test_report.py).

The schema-1 file in tests/data/schema1/ was written by dynid at commit 3aa7c81 (its README says
how): what that dynid recorded is the oracle for what the migrated model says and predicts.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.estimation.model_file import MODEL_SCHEMA, read_model, write_model
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.stages.predict import validate

DATA = Path(__file__).resolve().parent / "data" / "schema1"
ROBOT = Path(__file__).resolve().parents[1] / "sample_data" / "robots" / "planar_2r.toml"


@pytest.fixture(scope="module")
def old() -> dict:
    doc = json.loads((DATA / "model.json").read_text())
    assert doc["schema"] == 1
    return doc


def test_a_schema_1_model_reads_with_every_fact_where_it_now_lives(old):
    mf = read_model(DATA / "model.json")
    assert [p["name"] for p in old["parameters"]] == list(mf.names)
    np.testing.assert_array_equal(mf.values, [p["value"] for p in old["parameters"]])
    np.testing.assert_array_equal(mf.std, [p["std"] for p in old["parameters"]])
    # estimate → estimation; metrics.validation → validation
    assert mf.weighting == old["estimate"]["weighting"]
    np.testing.assert_array_equal(mf.estimation.ols_values, old["estimate"]["ols_values"])
    assert [v.to_dict() for v in mf.validation] == old["metrics"]["validation"]
    assert mf.metrics.cond_scaled == old["metrics"]["cond_scaled"]
    # The three copies of the filter record were one fact: the log's record now.
    record = mf.differentiation_record()
    assert record is not None
    assert record.to_dict() == old["data"]["logs"][0]["differentiate"]
    assert record.to_dict() == old["data"]["states"]["differentiate"]
    assert record.to_dict() == old["differentiation"]["resolved"]
    assert mf.differentiation is not None
    assert mf.differentiation.to_dict() == old["differentiation"]["config"]


def test_a_migrated_model_predicts_what_its_dynid_recorded(old):
    """validate with the migrated file replays the recorded filters: the per-joint errors its
    dynid recorded on the same log come out again."""
    mf = read_model(DATA / "model.json")
    result = validate(load_robot(ROBOT), mf, DATA / "log.csv", IngestConfig(), model_path=DATA / "model.json")
    recorded = old["metrics"]["validation"][0]["per_joint"]
    np.testing.assert_allclose(result.errors.rel_rms, [r["rel_rms"] for r in recorded], rtol=1e-9)


def test_schema_2_writes_each_fact_once(tmp_path):
    mf = read_model(DATA / "model.json")
    write_model(tmp_path / "model.json", mf)
    doc = json.loads((tmp_path / "model.json").read_text())
    assert doc["schema"] == MODEL_SCHEMA == 2
    assert "states" not in doc["data"]
    assert "resolved" not in doc["differentiation"]
    assert "validation" not in doc["metrics"]
    assert "robot" not in doc["data"]  # once, at the top
    text = (tmp_path / "model.json").read_text()
    # The filter record's rate source appears once, in the one log's record.
    assert text.count('"rate_source"') == 1
    # And it reads back to the same model.
    assert read_model(tmp_path / "model.json") == mf
