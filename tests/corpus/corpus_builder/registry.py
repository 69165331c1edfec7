"""A corpus case, the corpus being built (cases and their files), and the command lines they run."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
"""tests/corpus/, where the manifest and the case files live."""
REPO = HERE.parent.parent
CASES_DIR = HERE / "cases"
MANIFEST = HERE / "cases.toml"
ROBOT = "{robots}/planar_2r.toml"
JOINTS = ("joint1", "joint2")


@dataclass
class Case:
    id: str
    category: str
    description: str
    args: list[str]
    exit_code: int = 1
    message: list[str] = field(default_factory=list)
    names: str | None = None
    output: str = "absent"
    forbid: list[str] = field(default_factory=list)


@dataclass
class Corpus:
    """The cases in manifest order and the files they need (relative path under cases/ → bytes)."""

    cases: list[Case] = field(default_factory=list)
    files: dict[str, bytes] = field(default_factory=dict)

    def add(self, case: Case, *named: bytes | str) -> None:
        """Register a case and its files, given as alternating name (under cases/), contents."""
        assert case.id not in {c.id for c in self.cases}, case.id
        assert len(named) % 2 == 0, case.id
        self.cases.append(case)
        for name, data in zip(named[::2], named[1::2], strict=True):
            assert isinstance(name, str)
            self.files[name] = data.encode() if isinstance(data, str) else data


def ingest(src: str, *extra: str) -> list[str]:
    """`dynid ingest` of the 2R on the case file `src`."""
    return ["ingest", ROBOT, f"{{cases}}/{src}", "-o", "{out}/log.csv", *extra]


def identify(src: str, *extra: str, robot: str = ROBOT) -> list[str]:
    """`dynid identify` of `robot` (the 2R by default) on the case file `src`."""
    return ["identify", robot, f"{{cases}}/{src}", "-o", "{out}/run", *extra]
