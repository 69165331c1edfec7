"""'Did you mean ...?': the nearest of the known spellings to a mistyped one (difflib's ratio).

Used wherever a user names something dynid must find: config keys and option values (cli/),
bag topics, joint names and CSV columns (logs/). One cutoff for all, so a suggestion is made
for a typo (``cutof`` → ``cutoff``) and not for an unrelated word.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

CUTOFF = 0.6
"""difflib's similarity ratio a candidate needs to be suggested."""


def nearest(word: str, candidates: Iterable[str]) -> str | None:
    """The candidate closest to `word` (case-insensitive), or None when none is close."""
    pool = {str(c).lower(): str(c) for c in candidates}
    match = difflib.get_close_matches(str(word).lower(), list(pool), n=1, cutoff=CUTOFF)
    return pool[match[0]] if match else None


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"did you mean 'cutoff'?"``, or "" when nothing is close."""
    match = nearest(word, candidates)
    return "" if match is None or match == word else f"did you mean {match!r}?"


_NUMBERED = re.compile(r"^(.*?)(\d+)$")


def numbered_rename(ours: Iterable[str], theirs: Iterable[str]) -> tuple[str, str] | None:
    """A ``FROM{i}=TO{i}`` pattern pair mapping `theirs` onto `ours` when both are one prefix
    followed by the same numbers (``fer_joint1..7`` against ``panda_joint1..7``), else None."""

    def split(names: Iterable[str]) -> tuple[str, set[str]] | None:
        parts = [_NUMBERED.match(n) for n in names]
        if not parts or any(p is None for p in parts):
            return None
        prefixes = {p.group(1) for p in parts if p is not None}
        if len(prefixes) != 1:
            return None
        return prefixes.pop(), {p.group(2) for p in parts if p is not None}

    a, b = split(ours), split(theirs)
    if a is None or b is None or a[0] == b[0] or not a[1] <= b[1]:
        return None
    return f"{b[0]}{{i}}", f"{a[0]}{{i}}"
