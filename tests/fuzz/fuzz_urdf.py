"""atheris fuzz target: dynid's URDF reader (`load_robot` on a .urdf file).

Property: for any bytes, loading them as a URDF either returns a `RobotModel` whose inertials are
finite or raises a `DynidError` (a `RobotFileError`). Anything else escaping is a crash:
libFuzzer stops and writes the input to ``<artifact_prefix>crash-<sha1>``.

Run through ``tests/fuzz/test_fuzz.py`` (``make fuzz``), or by hand::

    .venv/bin/python tests/fuzz/fuzz_urdf.py -max_total_time=60 -dict=tests/fuzz/urdf.dict CORPUS_DIR
"""

from __future__ import annotations

import os
import tempfile

import atheris
from _fuzz_common import fuzz

with atheris.instrument_imports(include=["dynid"]):
    import dynid.pipeline.model.load
    import dynid.pipeline.model.robot
    import dynid.pipeline.model.urdf  # noqa: F401
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.model.load import load_robot

import numpy as np

_PATH = os.path.join(tempfile.mkdtemp(prefix="dynid-fuzz-urdf-"), "input.urdf")


KNOWN_BUGS: dict[tuple[str, str], str] = {}
"""(exception type, dynid function it escapes from) → reported defect; see _fuzz_common."""


def _check(data: bytes) -> None:
    with open(_PATH, "wb") as fh:
        fh.write(data)
    try:
        model = load_robot(_PATH)
    except DynidError:
        return
    if not np.all(np.isfinite(model.inertials)):
        raise AssertionError("load_robot returned non-finite inertials")
    if model.n_dof != len(model.joint_names):
        raise AssertionError("inconsistent model")


def main() -> None:
    fuzz(_check, KNOWN_BUGS)


if __name__ == "__main__":
    main()
