"""atheris fuzz target: dynid's MCAP reader (`read_log` on an .mcap file).

Property: for any bytes, reading them as an MCAP JointState log either returns a valid `Log`
(times strictly increasing, the robot's joints) or raises a `DynidError`. Anything else escaping
is a crash: libFuzzer stops and writes the input to ``<artifact_prefix>crash-<sha1>``.

Run through ``tests/fuzz/test_fuzz.py`` (``make fuzz``), or by hand::

    .venv/bin/python tests/fuzz/fuzz_mcap.py -max_total_time=60 CORPUS_DIR
"""

from __future__ import annotations

import os
import tempfile

import atheris
from _fuzz_common import fuzz

with atheris.instrument_imports(include=["dynid"]):
    # Import every module the reader reaches: later lazy imports would not be instrumented.
    import dynid.pipeline.logs.bag_reader  # noqa: F401
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.logs.ingest import read_log

import numpy as np

JOINTS = ("joint1", "joint2")
_PATH = os.path.join(tempfile.mkdtemp(prefix="dynid-fuzz-mcap-"), "input.mcap")


# Found and since fixed (each has a corpus case): struct.error from the lengths of Schema, Channel and
# Metadata records; MemoryError from a chunk index length beyond the file; mcap_ros2's parser errors
# on a damaged stored schema; OverflowError from stamps beyond int64 nanoseconds.
KNOWN_BUGS: dict[tuple[str, str], str] = {}
"""(exception type, dynid function it escapes from) → reported defect; see _fuzz_common."""


def _check(data: bytes) -> None:
    with open(_PATH, "wb") as fh:
        fh.write(data)
    try:
        log = read_log(_PATH, JOINTS)
    except DynidError:
        return
    if log.joint_names != JOINTS or log.position.shape[1] != len(JOINTS):
        raise AssertionError(f"read_log returned joints {log.joint_names}")
    if log.n_samples and not np.all(np.diff(log.t_ns) > 0):
        raise AssertionError("read_log returned times that do not increase")


def main() -> None:
    fuzz(_check, KNOWN_BUGS)


if __name__ == "__main__":
    main()
