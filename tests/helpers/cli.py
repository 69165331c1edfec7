"""The bad-input contract of a command, checked in one place.

A command given bad input exits 1 with one line on stderr that starts with the offending file,
shows no traceback, and leaves no output file behind (outputs are written atomically).
"""

from __future__ import annotations

from pathlib import Path

from click.testing import Result


def assert_fails_cleanly(result: Result, src: Path, message: str, out_dir: Path) -> None:
    """`result` is exit 1, one stderr line "Error: {src}: ...{message}...", and `out_dir` stayed empty."""
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith(f"Error: {src}: "), result.stderr
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output
    assert list(out_dir.iterdir()) == []
