"""No function in cli/, pipeline/ or trajectories/ is longer than 120 lines (docs/architecture.md,
"a function does one job and fits on a screen"). A compiled numba kernel may be longer where
splitting costs speed, and then says so in a comment right above it (`KERNEL_NOTE`)."""

from __future__ import annotations

import ast

from helpers.oracles import REPO

LIMIT = 120
KERNEL_NOTE = "splitting"
"""A longer kernel's comment above its decorator mentions why: splitting it costs speed."""


def _long_functions() -> list[str]:
    out = []
    for root in ("cli", "pipeline", "trajectories"):
        for path in sorted((REPO / root).rglob("*.py")):
            lines = path.read_text(encoding="utf-8").splitlines()
            for node in ast.walk(ast.parse("\n".join(lines))):
                if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length <= LIMIT:
                    continue
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                above = "\n".join(lines[max(0, first - 15) : first - 1]).lower()
                if node.decorator_list and KERNEL_NOTE in above:
                    continue
                out.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name} ({length} lines)")
    return out


def test_no_function_is_longer_than_the_limit():
    assert _long_functions() == []


def test_the_check_finds_a_long_function(tmp_path, monkeypatch):
    """The rule can fail: a 130-line function is reported."""
    import test_function_length as me

    fake = tmp_path / "pipeline"
    fake.mkdir()
    body = "\n".join(f"    x{k} = {k}" for k in range(130))
    (fake / "long.py").write_text(f"def long():\n{body}\n", encoding="utf-8")
    for root in ("cli", "trajectories"):
        (tmp_path / root).mkdir()
    monkeypatch.setattr(me, "REPO", tmp_path)
    assert me._long_functions() == ["pipeline/long.py:1 long (131 lines)"]
