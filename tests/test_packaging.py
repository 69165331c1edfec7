"""The built wheel: every module of cli/, pipeline/ and trajectories/ is in it as `dynid.*`, and imports.

setup.py maps the three folders to `dynid.cli`, `dynid.pipeline` and `dynid.trajectories` and finds
their sub-packages itself; these tests catch a sub-package or module that a build would drop (the
editable install used by the rest of the suite reads the source folders and would not notice), and
any generic top-level name (`cli`, `pipeline`) leaking into site-packages.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
ROOTS = ("cli", "pipeline", "trajectories")
# What the wheel build reads: the metadata, the files pyproject names, and the three folders.
BUILD_INPUTS = ("pyproject.toml", "setup.py", "README.md", "LICENSE")


def _source_modules() -> dict[str, str]:
    """Module name → path inside the wheel, for every .py file under the three folders and the
    root package's own folder `dynid/` (`__main__` for ``python -m dynid``)."""
    modules: dict[str, str] = {}
    for path in sorted((REPO / "dynid").glob("*.py")):
        name = "dynid" if path.stem == "__init__" else f"dynid.{path.stem}"
        modules[name] = f"dynid/{path.name}"
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO)
            parts = ("dynid", *rel.with_suffix("").parts)
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = "dynid/" + rel.as_posix()
    return modules


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build the wheel from a copy of the sources (the build writes build/ and *.egg-info next to them)."""
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    src.mkdir()
    for name in BUILD_INPUTS:
        shutil.copy2(REPO / name, src / name)
    for root in (*ROOTS, "dynid"):
        shutil.copytree(REPO / root, src / root, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = work / "dist"
    # No build isolation: the venv's own setuptools (a test dependency) builds offline.
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        str(src),
        "--no-deps",
        "--no-build-isolation",
        "-w",
        str(out),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=work)
    assert proc.returncode == 0, f"wheel build failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    (built,) = out.glob("dynid-*.whl")
    return built


def test_source_tree_has_the_modules_the_other_tests_rely_on() -> None:
    # Guards the oracle below: an empty or misread source list would make the wheel checks vacuous.
    modules = _source_modules()
    for name in (
        "dynid.cli.main",
        "dynid.pipeline.errors",
        "dynid.pipeline.model.robot",
        "dynid.trajectories",
    ):
        assert name in modules
    assert len(modules) > 50


def test_wheel_holds_every_module_under_the_dynid_namespace_only(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        console = zf.read(entry_points).decode()
    py_files = {n for n in names if n.endswith(".py")}
    missing = sorted(set(_source_modules().values()) - py_files)
    assert missing == [], f"modules missing from the wheel: {missing}"
    top_level = {n.split("/")[0] for n in names}
    dist_info = {t for t in top_level if t.endswith(".dist-info")}
    assert top_level - dist_info == {"dynid"}, f"the wheel installs other top-level names: {top_level}"
    assert "dynid = dynid.cli.main:cli" in console


def test_every_module_imports_from_the_wheel(wheel: Path, tmp_path: Path) -> None:
    # Installing a pure-python wheel is unpacking it into a folder on the path. (zipimport cannot
    # read it in place: `dynid` is a namespace package, with no __init__.py, which zipimport does
    # not support.) `-S` keeps site-packages' .pth files, the editable install's finder among
    # them, out; the dependencies come from the venv's site-packages folders, added after it.
    target = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(target)
    modules = sorted(_source_modules())
    site_dirs = dict.fromkeys(sysconfig.get_path(k) for k in ("purelib", "platlib"))
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(target), *site_dirs]),
        "MPLBACKEND": "Agg",
    }
    script = """
import importlib, json, sys
target, modules = sys.argv[1], json.loads(sys.argv[2])
outside = []
for name in modules:
    module = importlib.import_module(name)
    origin = getattr(module, "__file__", None) or ""
    if not origin.startswith(target):
        outside.append((name, origin))
generic = []
for name in ("cli", "pipeline", "trajectories"):
    try:
        importlib.import_module(name)
    except ModuleNotFoundError:
        continue
    generic.append(name)
print(json.dumps({"outside": outside, "generic": generic}))
"""
    proc = subprocess.run(
        [sys.executable, "-S", "-c", script, str(target), json.dumps(modules)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["outside"] == [], "modules imported from outside the installed wheel"
    assert result["generic"] == [], "generic top-level names are importable"


def test_ci_runs_exactly_the_readme_development_commands() -> None:
    # `.ci/run` is what CI executes; the README's Development block is what a contributor runs.
    ci = [line.strip() for line in (REPO / ".ci" / "run").read_text().splitlines()]
    ci_make = [line for line in ci if line.startswith("make ")]
    readme = (REPO / "README.md").read_text()
    block = readme.split("## Development", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    documented = [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]
    assert ci_make == ["make lint", "make test"]
    assert documented[: len(ci_make)] == ci_make
    assert "ruff check" in (REPO / "Makefile").read_text().split("\nlint:", 1)[1].split("\n\n", 1)[0]
