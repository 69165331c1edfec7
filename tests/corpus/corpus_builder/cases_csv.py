"""CSV layouts dynid must refuse (or read with a warning): columns, cells, time stamps, options."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .registry import Case, Corpus, ingest
from .signals import GoodLog, csv_text


def add_csv_cases(corpus: Corpus, log: GoodLog) -> None:
    """The CSV cases, on the good log's first 200 samples."""
    _table_cases(corpus, log)
    _cell_cases(corpus, log)
    _time_cases(corpus, log)
    _value_cases(corpus, log)
    _option_cases(corpus, log)


def _with_rows(log: GoodLog, mutate: Callable[[np.ndarray], np.ndarray]) -> str:
    """The short log as CSV after `mutate` changed a copy of its rows."""
    return csv_text(log.short_header, mutate(log.short_rows.copy()))


def _cell(log: GoodLog, row: int, col: int, value: str) -> str:
    """The short log as CSV with the text of one cell (row 0: the header) replaced."""
    lines = csv_text(log.short_header, log.short_rows).splitlines()
    parts = lines[row].split(",")
    parts[col] = value
    lines[row] = ",".join(parts)
    return "\n".join(lines) + "\n"


def _nan_run(a: np.ndarray) -> np.ndarray:
    a[40:140, 1] = np.nan
    return a


def _backwards(a: np.ndarray) -> np.ndarray:
    a[100:, 0] -= 0.5
    return a


def _duplicated(a: np.ndarray) -> np.ndarray:
    a[51, 0] = a[50, 0]
    return a


def _all_same_time(a: np.ndarray) -> np.ndarray:
    a[:, 0] = 3.0
    return a


def _deg(a: np.ndarray) -> np.ndarray:
    a[:, 1:3] = np.degrees(a[:, 1:3])
    return a


def _huge(a: np.ndarray) -> np.ndarray:
    a[60, 3] = 1e100
    return a


def _table_cases(corpus: Corpus, log: GoodLog) -> None:
    """An empty file, a header alone, a missing and a duplicated column."""
    sh, srows = log.short_header, log.short_rows
    corpus.add(
        Case("csv_empty", "csv", "an empty (0-byte) CSV", ingest("csv_empty.csv"), message=["empty"]),
        "csv_empty.csv",
        "",
    )
    corpus.add(
        Case(
            "csv_header_only",
            "csv",
            "a CSV with a header and no samples",
            ingest("csv_header_only.csv"),
            message=["no data"],
        ),
        "csv_header_only.csv",
        ",".join(sh) + "\n",
    )
    corpus.add(
        Case(
            "csv_missing_column",
            "csv",
            "the position column of joint2 is missing",
            ingest("csv_missing_column.csv"),
            message=["joint2"],
        ),
        "csv_missing_column.csv",
        csv_text([sh[0], sh[1], sh[3], sh[4]], srows[:, [0, 1, 3, 4]]),
    )
    corpus.add(
        Case(
            "csv_duplicated_column",
            "csv",
            "q_joint1 appears twice in the header",
            ingest("csv_duplicated_column.csv"),
            message=["q_joint1"],
        ),
        "csv_duplicated_column.csv",
        csv_text([*sh, "q_joint1"], np.hstack([srows, srows[:, 1:2] + 0.1])),
    )


def _cell_cases(corpus: Corpus, log: GoodLog) -> None:
    """Cells that are not numbers, a run of NaN, an inf."""
    corpus.add(
        Case(
            "csv_non_numeric",
            "csv",
            "a cell holds 'abc' instead of a number",
            ingest("csv_non_numeric.csv"),
            message=["q_joint2"],
        ),
        "csv_non_numeric.csv",
        _cell(log, 57, 2, "abc"),
    )
    corpus.add(
        Case(
            "csv_non_numeric_time",
            "csv",
            "a time cell holds '12:00:01'",
            ingest("csv_non_numeric_time.csv"),
            message=["t"],
        ),
        "csv_non_numeric_time.csv",
        _cell(log, 90, 0, "12:00:01"),
    )

    corpus.add(
        Case(
            "csv_nan_run",
            "csv",
            "one second of NaN in q_joint1 (longer than the masked-gap limit)",
            ingest("csv_nan_run.csv"),
            message=["gap"],
        ),
        "csv_nan_run.csv",
        _with_rows(log, _nan_run),
    )
    corpus.add(
        Case(
            "csv_inf",
            "csv",
            "an inf torque: the sample is masked, with a warning",
            ingest("csv_inf.csv"),
            exit_code=0,
            message=["dropped"],
            output="present",
        ),
        "csv_inf.csv",
        _cell(log, 33, 3, "inf"),
    )


def _time_cases(corpus: Corpus, log: GoodLog) -> None:
    """Time stamps that go back, repeat or never change."""
    corpus.add(
        Case(
            "csv_time_backwards",
            "csv",
            "time jumps back by 0.5 s at row 101",
            ingest("csv_time_backwards.csv"),
            message=["time"],
        ),
        "csv_time_backwards.csv",
        _with_rows(log, _backwards),
    )

    corpus.add(
        Case(
            "csv_time_duplicated",
            "csv",
            "two samples share a time stamp",
            ingest("csv_time_duplicated.csv"),
            message=["time"],
        ),
        "csv_time_duplicated.csv",
        _with_rows(log, _duplicated),
    )

    corpus.add(
        Case(
            "csv_time_constant",
            "csv",
            "every sample has the same time",
            ingest("csv_time_constant.csv"),
            message=["time"],
        ),
        "csv_time_constant.csv",
        _with_rows(log, _all_same_time),
    )


def _value_cases(corpus: Corpus, log: GoodLog) -> None:
    """Wrong units, a huge value, garbage before the header, a cut last line, random bytes."""
    sh, srows = log.short_header, log.short_rows
    corpus.add(
        Case(
            "csv_degrees",
            "csv",
            "positions in degrees read as radians (far outside the joint limits)",
            ingest("csv_degrees.csv"),
            message=["limit"],
        ),
        "csv_degrees.csv",
        _with_rows(log, _deg),
    )

    corpus.add(
        Case(
            "csv_huge_value", "csv", "a torque of 1e100", ingest("csv_huge_value.csv"), message=["tau_joint1"]
        ),
        "csv_huge_value.csv",
        _with_rows(log, _huge),
    )
    corpus.add(
        Case(
            "csv_garbage_first_line",
            "csv",
            "a garbage line before the header",
            ingest("csv_garbage_first_line.csv"),
            message=["column"],
        ),
        "csv_garbage_first_line.csv",
        "#!@ exported by LabTool v2 ;;; \x7f\n" + csv_text(sh, srows),
    )
    truncated = csv_text(sh, srows)
    corpus.add(
        Case(
            "csv_truncated_last_line",
            "csv",
            "the last line is cut mid-number (a killed logger): that row is masked, with a warning",
            ingest("csv_truncated_last_line.csv"),
            exit_code=0,
            message=["dropped"],
            output="present",
        ),
        "csv_truncated_last_line.csv",
        truncated[: truncated.rstrip("\n").rfind(",") - 3],
    )
    corpus.add(
        Case("csv_binary", "csv", "random bytes with a .csv name", ingest("csv_binary.csv")),
        "csv_binary.csv",
        np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8).tobytes(),
    )


def _option_cases(corpus: Corpus, log: GoodLog) -> None:
    """Unknown joints, and options or --config files that do not fit the file."""
    sh, srows = log.short_header, log.short_rows
    corpus.add(
        Case(
            "csv_unknown_joints",
            "csv",
            "columns for joints the robot does not have (q_a, q_b)",
            ingest("csv_unknown_joints.csv"),
            message=["joint1"],
        ),
        "csv_unknown_joints.csv",
        csv_text(["t", "q_a", "q_b", "tau_a", "tau_b"], srows),
    )
    corpus.add(
        Case(
            "csv_wrong_delimiter",
            "csv",
            "--delimiter ';' on a comma-separated file",
            ingest("csv_wrong_delimiter.csv", "--delimiter", ";"),
            message=["column"],
        ),
        "csv_wrong_delimiter.csv",
        csv_text(sh, srows),
    )
    corpus.add(
        Case(
            "csv_pattern_no_placeholder",
            "csv",
            "--position 'q' has no {i}/{i0}/{joint} placeholder",
            ingest("csv_pattern_no_placeholder.csv", "--position", "q"),
            message=["{i}"],
        ),
        "csv_pattern_no_placeholder.csv",
        csv_text(["t", "q1", "q2"], srows[:, :3]),
    )
    corpus.add(
        Case(
            "csv_config_unknown_key",
            "csv",
            "a --config TOML with a misspelt setting",
            ingest("csv_good_short.csv", "--config", "{cases}/csv_config_unknown_key.toml"),
            message=["postion"],
            names="csv_config_unknown_key.toml",
        ),
        "csv_config_unknown_key.toml",
        '[ingest]\npostion = "q{i}"\n',
        "csv_good_short.csv",
        csv_text(sh, srows),
    )
    corpus.add(
        Case(
            "csv_config_syntax_error",
            "csv",
            "a --config TOML that is not valid TOML",
            ingest("csv_good_short.csv", "--config", "{cases}/csv_config_syntax_error.toml"),
            names="csv_config_syntax_error.toml",
        ),
        "csv_config_syntax_error.toml",
        '[ingest\nposition = "q{i}\n',
    )
    corpus.add(
        Case(
            "csv_bad_time_unit_option",
            "csv",
            "--time-unit fortnight is not a unit (usage error, exit 2)",
            ingest("csv_good_short.csv", "--time-unit", "fortnight"),
            exit_code=2,
            message=["fortnight"],
            names="--time-unit",
        )
    )
