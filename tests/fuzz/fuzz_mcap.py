"""atheris fuzz target: dynid's MCAP reader (`read_log` on an .mcap file).

Property: for any bytes, reading them as an MCAP JointState log either returns a valid `Log`
(times strictly increasing, the robot's joints) or raises a `DynidError`. Anything else escaping
is a crash: libFuzzer stops and writes the input to ``<artifact_prefix>crash-<sha1>``.

Run through ``tests/fuzz/test_fuzz.py`` (``make fuzz``), or by hand::

    .venv/bin/python tests/fuzz/fuzz_mcap.py -max_total_time=60 CORPUS_DIR
"""

from __future__ import annotations

import os
import sys
import tempfile

import atheris
from _fuzz_common import is_known

with atheris.instrument_imports(include=["dynid"]):
    # Import every module the reader reaches: later lazy imports would not be instrumented.
    import dynid.pipeline.ingest
    import dynid.pipeline.jointstate_cdr
    import dynid.pipeline.mcaplog  # noqa: F401
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.ingest import read_log

import numpy as np

JOINTS = ("joint1", "joint2")
_PATH = os.path.join(tempfile.mkdtemp(prefix="dynid-fuzz-mcap-"), "input.mcap")


KNOWN_BUGS: dict[tuple[str, str], str] = {
    # A stored ros2msg schema text that does not parse makes mcap_ros2's vendored rosidl parser
    # raise (InvalidResourceName, ...), which pipeline/mcaplog.py's mcap_ros2_decoder does not catch
    # (corpus case mcap_bad_schema_text).
    ("*", "mcap_ros2_decoder"): "mcaplog: an unparsable stored schema escapes mcap_ros2_decoder",
    # Length fields of records are trusted (corpus cases mcap_*_record_cut, mcap_index_huge_chunk_length).
    ("error", "_read_schema"): "mcaplog: struct.error from a Schema record's lengths",
    ("error", "_read_channel"): "mcaplog: struct.error from a Channel record's lengths",
    ("error", "_read_metadata"): "mcaplog: struct.error from a Metadata record's lengths",
    ("MemoryError", "batches"): "mcaplog: a chunk index's length is read without checking the file size",
    # A schema with `int64 sec` decodes to stamps beyond int64 ns (corpus case mcap_stamp_overflow).
    ("OverflowError", "put_message"): "jointstate_cdr: stamps beyond int64 nanoseconds",
}
"""(exception type, dynid function it escapes from) → reported defect; see _fuzz_common."""


def fuzz_one_input(data: bytes) -> None:
    try:
        _check(data)
    except Exception as exc:
        if not is_known(exc, KNOWN_BUGS):
            raise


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
    atheris.Setup(sys.argv, fuzz_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
