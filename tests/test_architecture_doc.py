"""docs/architecture.md names every module, every `pipeline/` part and every command.

The doc is cut into sections at its Markdown headings (a section runs to the next heading of the
same or a higher level, so `## The parts of `pipeline/`` holds its `###` parts). A module
`root/[pkg/]name.py` counts as described when its package's section — the heading `` `pkg/` `` for
a part of `pipeline/`, `` `errors.py` `` style headings under "The parts of `pipeline/`" for its
top-level modules, `` `cli/` `` and `` `trajectories/` `` for those roots — holds it in backticks,
bare (`` `name.py` ``) or qualified (`` `pkg/name.py` ``, `` `pipeline/pkg/name.py` ``). Many file
names recur between packages (`simulate.py` is in cli/, sim/ and stages/), so a mention only counts
in the module's own section. Every command of `dynid.cli.main.COMMANDS` must be named in
backticks in the `cli/` section.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from dynid.cli.main import COMMANDS
from helpers.oracles import REPO

DOC = REPO / "docs" / "architecture.md"
ROOTS = ("cli", "pipeline", "trajectories")
PIPELINE_SECTION = "The parts of `pipeline/`"

_HEADING = re.compile(r"^(#+)\s+(.*?)\s*$")
_SPAN = re.compile(r"`([^`\n]+)`")


def _sections(text: str) -> dict[str, str]:
    """Heading text → the section's body (down to the next heading of the same or a higher level)."""
    lines = text.splitlines()
    matches = ((i, _HEADING.match(line)) for i, line in enumerate(lines))
    headings = [(i, len(m.group(1)), m.group(2)) for i, m in matches if m]
    sections: dict[str, str] = {}
    for k, (start, level, title) in enumerate(headings):
        end = next((i for i, lvl, _ in headings[k + 1 :] if lvl <= level), len(lines))
        sections[title] = "\n".join(lines[start:end])
    return sections


def _spans(text: str) -> set[str]:
    return set(_SPAN.findall(text))


def _section_title(path: Path) -> str:
    """The heading of the section that must describe the module at `path` (relative to REPO)."""
    root, *middle, _name = path.parts
    if root != "pipeline":
        return f"`{root}/`"
    return f"`{middle[0]}/`" if middle else PIPELINE_SECTION


def _accepted_spans(path: Path) -> set[str]:
    """The backticked forms that name the module at `path`: bare, inside its package, or from REPO."""
    parts = path.parts
    return {"/".join(parts[k:]) for k in range(len(parts))}


def _modules() -> list[Path]:
    return [
        path.relative_to(REPO)
        for root in ROOTS
        for path in sorted((REPO / root).rglob("*.py"))
        if path.name != "__init__.py"
    ]


def _pipeline_parts() -> list[str]:
    return sorted(p.name for p in (REPO / "pipeline").iterdir() if (p / "__init__.py").is_file())


@pytest.fixture(scope="module")
def sections() -> dict[str, str]:
    return _sections(DOC.read_text(encoding="utf-8"))


def test_sections_are_found(sections: dict[str, str]) -> None:
    """The parser sees the doc's structure (else every check below would pass or fail vacuously)."""
    assert PIPELINE_SECTION in sections
    assert "`stages/`" in sections
    assert "`stages/`" in sections[PIPELINE_SECTION]
    assert "## `cli/`" not in sections[PIPELINE_SECTION]
    assert len(_modules()) > 100


@pytest.mark.parametrize("path", _modules(), ids=str)
def test_every_module_is_described_in_its_section(path: Path, sections: dict[str, str]) -> None:
    title = _section_title(path)
    assert title in sections, f"docs/architecture.md has no section headed {title} (for {path})"
    named = _spans(sections[title]) & _accepted_spans(path)
    assert named, f"docs/architecture.md: section {title} does not name `{path.name}` ({path})"


@pytest.mark.parametrize("part", _pipeline_parts())
def test_every_pipeline_part_has_its_section(part: str, sections: dict[str, str]) -> None:
    assert f"`{part}/`" in sections, f"docs/architecture.md has no `### `{part}/`` section"
    assert f"`{part}/`" in sections["Import direction"], f"`{part}/` is missing from the import order"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_is_named_in_the_cli_section(command: str, sections: dict[str, str]) -> None:
    assert command in _spans(sections["`cli/`"]), f"docs/architecture.md's `cli/` section omits `{command}`"


def test_no_section_names_a_module_that_is_gone(sections: dict[str, str]) -> None:
    """A bare `name.py` in a package's section is one of that package's modules (catches stale names)."""
    stale = []
    for title, package in [("`cli/`", "cli"), ("`trajectories/`", "trajectories")] + [
        (f"`{part}/`", f"pipeline/{part}") for part in _pipeline_parts()
    ]:
        own = {p.name for p in (REPO / package).glob("*.py")}
        for span in _spans(sections.get(title, "")):
            bare_stale = re.fullmatch(r"\w+\.py", span) is not None and span not in own
            qualified_stale = span.endswith(".py") and "/" in span and not _exists(span)
            if bare_stale or qualified_stale:
                stale.append(f"{title}: `{span}`")
    assert not stale, f"docs/architecture.md names modules that do not exist: {stale}"


def _exists(span: str) -> bool:
    """A qualified module path, from REPO or from pipeline/."""
    return (REPO / span).is_file() or (REPO / "pipeline" / span).is_file()
