"""The import graph of dynid's own modules is a DAG pointing down the stages (docs/architecture.md).

The graph is read from the sources with `ast` (nothing is imported), over every .py file under
cli/, pipeline/ and trajectories/, with their installed names (`dynid.cli`, ...). Every import
counts, at module level or inside a function, except those under `if TYPE_CHECKING:` (annotations
only, never executed). `from package import name` is an edge to the module `package.name` when that
is a module, else to `package`.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from helpers.oracles import REPO

ROOTS = ("cli", "pipeline", "trajectories")

# pipeline/'s parts from the bottom up: a part may import only the parts before it. Parts of one
# tuple do not import each other. A new part is added here and in docs/architecture.md.
PIPELINE_LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors",),
    ("common",),
    ("model",),
    ("dynamics", "logs"),
    ("signal",),
    ("estimation",),
    ("report", "sim"),
    ("analysis",),
    ("stages",),
)


def _modules() -> dict[str, Path]:
    """Installed module name → source file."""
    modules: dict[str, Path] = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            parts = ("dynid", *path.relative_to(REPO).with_suffix("").parts)
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imported_names(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Every dotted name an import statement of `module` may refer to (relative imports resolved)."""
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                package = module.split(".") if is_package else module.split(".")[:-1]
                base = package[: len(package) - (node.level - 1)]
                source = ".".join([*base, node.module] if node.module else base)
            else:
                source = node.module or ""
            names.add(source)
            names.update(f"{source}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return names


def import_graph() -> dict[str, set[str]]:
    """dynid module → the dynid modules it imports (itself excluded)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        targets = set()
        for imported in _imported_names(tree, name, path.name == "__init__.py"):
            # `from pkg import name`: the module pkg.name if there is one, else pkg itself.
            if imported in modules:
                targets.add(imported)
            elif imported.rpartition(".")[0] in modules and imported.startswith("dynid."):
                targets.add(imported.rpartition(".")[0])
        graph[name] = targets - {name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as [m0, m1, ..., m0], or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    for start in sorted(graph):
        if state.get(start):
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            child = next(stack[-1], None)
            if child is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(child) == 1:
                return [*path[path.index(child) :], child]
            elif not state.get(child):
                state[child] = 1
                path.append(child)
                stack.append(iter(sorted(graph[child])))
    return None


def _part(module: str) -> str | None:
    """The pipeline part of a dynid.pipeline module ('model', 'errors', ...), None elsewhere."""
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "pipeline" else None


# --- the oracle of the checks below -----------------------------------------------------------


def test_cycle_finder_finds_a_cycle_and_accepts_a_dag() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) in (
        ["a", "b", "c", "a"],
        ["b", "c", "a", "b"],
        ["c", "a", "b", "c"],
    )
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_graph_reader_resolves_relative_absolute_and_from_imports(tmp_path: Path) -> None:
    tree = ast.parse(
        "from . import b\nfrom .c import x\nfrom dynid.pipeline.model import robot\nimport dynid.cli.main\n"
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from dynid.pipeline import stages\n"
        "def f():\n    from ..common import atomic\n"
    )
    names = _imported_names(tree, "dynid.pipeline.model.a", is_package=False)
    assert {
        "dynid.pipeline.model.b",
        "dynid.pipeline.model.c.x",
        "dynid.pipeline.model.robot",
        "dynid.cli.main",
        "dynid.pipeline.common.atomic",
    } <= names
    assert "dynid.pipeline.stages" not in names


def test_graph_covers_the_real_tree() -> None:
    graph = import_graph()
    assert len(graph) > 50
    # Known edges of the real tree (module-level imports of these files).
    assert "dynid.pipeline.errors" in graph["dynid.pipeline.model.urdf"]
    assert "dynid.pipeline.model.robot" in graph["dynid.pipeline.dynamics.equations"]


# --- the house rules ----------------------------------------------------------------------------


def test_no_import_cycles_among_dynid_modules() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_pipeline_never_imports_cli_or_trajectories() -> None:
    bad = sorted(
        (module, target)
        for module, targets in import_graph().items()
        if module.startswith("dynid.pipeline")
        for target in targets
        if target.startswith(("dynid.cli", "dynid.trajectories"))
    )
    assert bad == [], f"pipeline/ imports the layers above it: {bad}"


def test_nothing_in_pipeline_or_trajectories_imports_cli() -> None:
    bad = sorted(
        (module, target)
        for module, targets in import_graph().items()
        if not module.startswith("dynid.cli")
        for target in targets
        if target.startswith("dynid.cli")
    )
    assert bad == [], f"only cli/ imports cli/: {bad}"


def test_pipeline_parts_import_only_the_parts_below_them() -> None:
    rank = {part: level for level, parts in enumerate(PIPELINE_LAYERS) for part in parts}
    upward = []
    for module, targets in import_graph().items():
        here = _part(module)
        if here is None or here not in rank:
            continue
        for target in targets:
            there = _part(target)
            if there is not None and there != here and there in rank and rank[there] >= rank[here]:
                upward.append(f"{module} -> {target}")
    assert upward == [], "imports that do not point down the stages:\n" + "\n".join(sorted(upward))


@pytest.mark.parametrize(
    "part", sorted({_part(m) for m in _modules() if _part(m) and not _part(m).startswith("__")})
)
def test_every_pipeline_part_has_a_place_in_the_layers_and_the_map(part: str) -> None:
    known = {p for parts in PIPELINE_LAYERS for p in parts}
    assert part in known, f"pipeline/{part}: add it to PIPELINE_LAYERS here and to docs/architecture.md"
    doc = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert f"`{part}/`" in doc or f"`{part}.py`" in doc, f"docs/architecture.md does not describe {part}"
