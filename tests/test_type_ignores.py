"""Every mypy suppression names what it silences and says why.

A bare ignore hides every error of its line, today's and tomorrow's; one with an error code
but no reason leaves the next reader to guess whether it still holds. The form asked for is
the error code in brackets, then a comment on the same line: `ignore[attr-defined]  # numba
adds .py_func` after the `type:` marker. Only real comments count (read with tokenize), so the
marker inside a string, as in this file, is not taken for one.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("cli", "pipeline", "trajectories", "tests", "benchmarks")

_MARKER = re.compile(r"type:\s*ignore\b")
_WELL_FORMED = re.compile(r"type:\s*ignore\[[a-z][a-z-]*(,\s*[a-z][a-z-]*)*\]\s+#\s*\S")


def _sources() -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py"))


def _comments(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every comment in the file."""
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline)
    return [(tok.start[0], tok.string) for tok in tokens if tok.type == tokenize.COMMENT]


def _malformed(path: Path) -> list[tuple[int, str]]:
    """(line, comment) of each suppression in the file without an error code or a reason after it."""
    return [
        (line, text)
        for line, text in _comments(path)
        if _MARKER.search(text) and not _WELL_FORMED.search(text)
    ]


def test_the_checker_tells_good_from_bad(tmp_path: Path) -> None:
    marker = "# type" + ": ignore"  # split, so that this line is no suppression itself
    cases = {
        f"x = f()  {marker}[attr-defined]  # numba adds .py_func\n": True,
        f"x = f()  {marker}[union-attr, arg-type]  # JSON: checked above\n": True,
        f"x = f()  {marker}\n": False,
        f"x = f()  {marker}[attr-defined]\n": False,
        f"x = f()  {marker}  # no code\n": False,
        f'x = "{marker}"\n': True,  # a string, not a comment
    }
    for i, (source, good) in enumerate(cases.items()):
        path = tmp_path / f"case{i}.py"
        path.write_text(source, encoding="utf-8")
        assert (_malformed(path) == []) is good, source


def test_every_type_ignore_has_a_code_and_a_reason() -> None:
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {text}" for path in _sources() for line, text in _malformed(path)
    ]
    assert not bad, "suppressions without [error-code] and a `# reason` after it:\n" + "\n".join(bad)
