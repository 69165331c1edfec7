"""The bad-input corpus generator (tests/corpus/make_corpus.py), loaded once by path.

The generator is a script, not a package module: it is loaded by file path under a fixed name,
registered in sys.modules before its body runs (so one test process has one instance). The script
puts its own folder on sys.path, so its package (tests/corpus/corpus_builder/) imports.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from types import ModuleType

from helpers.oracles import REPO

_NAME = "dynid_tests_make_corpus"


@functools.cache
def make_corpus() -> ModuleType:
    """The `make_corpus` module (one instance per test process)."""
    if _NAME in sys.modules:
        return sys.modules[_NAME]
    spec = importlib.util.spec_from_file_location(_NAME, REPO / "tests" / "corpus" / "make_corpus.py")
    assert spec
    assert spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[_NAME] = module
    spec.loader.exec_module(module)
    return module
