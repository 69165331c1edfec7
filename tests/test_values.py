"""Value semantics of the records that hold arrays: == by value, hash consistent with ==."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from dynid.pipeline.common.values import value_digest, values_equal
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return robots_dir / "ur5.urdf"


def test_robot_models_compare_and_hash_by_value(ur5):
    a, b = load_robot(ur5), load_robot(ur5)
    assert a is not b
    assert a == b
    assert hash(a) == hash(b)
    assert len({a, b}) == 1
    heavier = a.with_inertials(a.inertials * 1.01)
    assert heavier != a
    assert a != a.with_drives(tuple(Drive(armature=0.1) for _ in a.joints))
    # A joint's origin differs by one ulp: a different model.
    j0 = a.joints[0]
    moved = dataclasses.replace(j0, origin=np.nextafter(j0.origin, np.inf))
    assert dataclasses.replace(a, joints=(moved, *a.joints[1:])) != a
    assert a != "ur5"


def test_hash_is_a_stable_digest(ur5):
    """The same model gives the same hash in another interpreter (PYTHONHASHSEED differs)."""
    code = f"from dynid.pipeline.model.load import load_robot; print(hash(load_robot({str(ur5)!r})))"
    outs = {
        subprocess.run(
            [sys.executable, "-c", code],
            env={"PYTHONHASHSEED": seed, "PATH": ""},
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        for seed in ("1", "2")
    }
    assert outs == {str(hash(load_robot(ur5)))}


def _log(**changes):
    t = np.arange(4, dtype=np.int64) * 1_000_000
    q = np.array([[0.0], [-0.0], [np.nan], [1.0]])
    record = LogRecord.from_document({"ingest": {"format": "csv", "n": 1}})
    log = Log(t, ("j",), q, effort=np.ones((4, 1)), record=record)
    return log.replace(**changes) if changes else log


def test_logs_compare_arrays_by_dtype_shape_and_elements():
    a, b = _log(), _log()
    # NaN equals NaN and -0.0 equals 0.0 element-wise, and the hashes follow.
    assert a == b
    assert hash(a) == hash(b)
    flipped = _log(position=np.array([[-0.0], [0.0], [np.nan], [1.0]]))
    assert flipped == a
    assert hash(flipped) == hash(a)
    assert _log(effort=None) != a
    assert _log(effort_kind=EffortKind.CURRENT) != a
    assert _log(effort=np.ones((4, 1), dtype=np.float32)) != a  # dtype is part of the value
    assert _log(effort=np.ones((1, 4))) != a  # and shape
    other = LogRecord.from_document({"ingest": {"format": "csv", "n": 1.0}})
    assert _log(record=other) != a  # 1 and 1.0 are different values


def test_values_equal_and_digest_agree_on_containers():
    x = {"a": (np.zeros(2), [1, 2.5]), "b": None}
    y = {"b": None, "a": (np.zeros(2), [1, 2.5])}
    assert values_equal(x, y)
    assert value_digest(x) == value_digest(y)
    assert not values_equal(x, {"a": (np.zeros(2), [1, 2.5])})
    assert not values_equal((1, 2), [1, 2])
    assert value_digest((1, 2)) != value_digest([1, 2])


def test_numpy_scalars_are_the_values_they_stand_for():
    assert values_equal((np.int64(3), np.float64(0.5)), (3, 0.5))
    assert value_digest((np.int64(3), np.float64(0.5))) == value_digest((3, 0.5))
    assert not values_equal(np.int64(1), 1.0)
