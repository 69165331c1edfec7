"""Generate the bad-input corpus: small awkward files and a manifest of what dynid must say about them.

Run from the repository root (deterministic: same bytes every run, no clock, seeded noise)::

    .venv/bin/python tests/corpus/make_corpus.py          # rewrite tests/corpus/cases/ and cases.toml
    .venv/bin/python tests/corpus/make_corpus.py --check  # exit 1 if the committed files differ

Each case is one file (or folder) under ``cases/`` named after the case id, and one ``[[case]]``
table in ``cases.toml``:

- ``id``, ``category``, ``description`` (one line);
- ``args``: the dynid command line. Placeholders: ``{cases}`` (this folder's ``cases/``),
  ``{robots}`` (``sample_data/robots``), ``{out}`` (an empty folder the test creates for outputs),
  and ``{good_model}``, ``{good_states}``, ``{good_stack}`` (made by the test from ``good_log.csv``
  with the real pipeline, so they always match the current file formats);
- ``exit_code``: 1 for bad input unless the case documents otherwise (2: click usage error;
  0: an awkward file dynid must read, e.g. an unchunked MCAP);
- ``message``: fragments (case-insensitive) the ``Error:`` line (or, for exit 0, stderr) must
  contain; ``names``: the file name the error line must name;
- ``output``: "absent" (no file may be left under ``{out}``) or "present" (exit-0 cases);
- ``forbid`` (optional): fragments the error line must not contain (wrong or unsafe advice).

Only numpy, the mcap writer, rosbags' ROS 1 writer and dynid's nominal inverse dynamics (for
consistent torques) are used to make the files, so they do not depend on the readers under test
(one Parquet file is kept as bytes: see `PARQUET_MISSING_COLUMN`).

This script is the entry point; the cases are made by the package beside it, ``corpus_builder/``
(the case registry, the file writers, one module per family of cases, and the manifest).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The generator's modules are the package beside this script (corpus_builder/). Its folder is on
# sys.path when the script runs; put it there too when tests load the script by path.
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from corpus_builder.cases_readers import PARQUET_MISSING_COLUMN  # noqa: E402
from corpus_builder.manifest import build, expected_files, manifest_text  # noqa: E402
from corpus_builder.mcap_files import (  # noqa: E402
    ARM_STATE_MSGDEF,
    JOINTSTATE_IDL,
    JOINTSTATE_MSGDEF,
    STRING_MSGDEF,
    Topic,
    arm_messages,
    jointstate,
    mcap_bytes,
    mcap_records,
    ros1_bag_bytes,
)
from corpus_builder.registry import CASES_DIR, JOINTS, MANIFEST, REPO, ROBOT, Case  # noqa: E402
from corpus_builder.robot_files import (  # noqa: E402
    BASE_LINK,
    TWO_JOINTS,
    TWO_LINKS,
    joint,
    link,
    toml_robot,
    urdf,
)
from corpus_builder.signals import canonical, csv_text, motion, torques  # noqa: E402

# What tests import from this script (tests/helpers/corpus.py loads it): the writers and signals
# the corpus is made of, and the generator itself.
__all__ = [
    "ARM_STATE_MSGDEF",
    "BASE_LINK",
    "CASES_DIR",
    "JOINTS",
    "JOINTSTATE_IDL",
    "JOINTSTATE_MSGDEF",
    "MANIFEST",
    "PARQUET_MISSING_COLUMN",
    "REPO",
    "ROBOT",
    "STRING_MSGDEF",
    "TWO_JOINTS",
    "TWO_LINKS",
    "Case",
    "Topic",
    "arm_messages",
    "build",
    "canonical",
    "csv_text",
    "expected_files",
    "joint",
    "jointstate",
    "link",
    "main",
    "manifest_text",
    "mcap_bytes",
    "mcap_records",
    "motion",
    "ros1_bag_bytes",
    "toml_robot",
    "torques",
    "urdf",
]


def _committed_files() -> dict[Path, bytes]:
    """The corpus files on disk now: every file under cases/, and the manifest."""
    have = {p: p.read_bytes() for p in CASES_DIR.rglob("*") if p.is_file()} if CASES_DIR.exists() else {}
    if MANIFEST.exists():
        have[MANIFEST] = MANIFEST.read_bytes()
    return have


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed corpus differs")
    args = parser.parse_args(argv)
    want = expected_files()
    have = _committed_files()
    stale = sorted(str(p.relative_to(HERE)) for p in set(want) | set(have) if want.get(p) != have.get(p))
    if args.check:
        if stale:
            print(
                f"tests/corpus: {len(stale)} file(s) stale ({', '.join(stale[:5])}); "
                "run tests/corpus/make_corpus.py",
                file=sys.stderr,
            )
            return 1
        return 0
    for p in set(have) - set(want):
        p.unlink()
    for p, data in want.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        if have.get(p) != data:
            p.write_bytes(data)
    print(
        f"tests/corpus: {len(want) - 1} files, {want[MANIFEST].decode().count('[[case]]')} cases; "
        f"{len(stale)} rewritten",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
