"""Output paths that cannot be written."""

from __future__ import annotations

from .registry import ROBOT, Case, Corpus


def add_output_cases(corpus: Corpus) -> None:
    """-o paths under a file, or naming a folder where a file is wanted (and the reverse)."""
    corpus.add(
        Case(
            "output_parent_is_a_file",
            "output",
            "-o under a path that is a regular file (good_log.csv/log.csv)",
            ["ingest", ROBOT, "{cases}/good_log.csv", "-o", "{cases}/good_log.csv/log.csv"],
            message=["good_log.csv"],
            names="",
        )
    )
    corpus.add(
        Case(
            "output_is_a_directory",
            "output",
            "-o names an existing folder (usage error, exit 2)",
            ["ingest", ROBOT, "{cases}/good_log.csv", "-o", "{out}"],
            exit_code=2,
            message=["directory"],
            names="",
        )
    )
    corpus.add(
        Case(
            "identify_output_is_a_file",
            "output",
            "identify -o names an existing file, not a folder (usage error, exit 2)",
            ["identify", ROBOT, "{cases}/good_log.csv", "-o", "{cases}/good_log.csv"],
            exit_code=2,
            message=["file"],
            names="good_log.csv",
        )
    )
