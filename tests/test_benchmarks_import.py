"""Every benchmark module imports, and every module it names inside its functions exists: a
benchmark is run by hand (`make bench`), so a stale import would otherwise be found only then."""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.mark.parametrize("path", sorted(BENCHMARKS.glob("bench_*.py")), ids=lambda p: p.stem)
def test_a_benchmark_and_what_it_imports_exist(path):
    importlib.import_module(f"benchmarks.{path.stem}")
    tree = ast.parse(path.read_text())
    # An import in an `except ImportError:` handler is the fallback to an older layout (bench_control
    # times 0.9's env from its own tree): it need not exist today.
    fallbacks = {id(node) for handler in ast.walk(tree) if isinstance(handler, ast.ExceptHandler)
                 for node in ast.walk(handler)}
    missing = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pogo_cli") \
                and id(node) not in fallbacks:
            module = importlib.import_module(node.module)
            missing += [f"{node.module}.{a.name}" for a in node.names
                        if not hasattr(module, a.name) and importlib.util.find_spec(f"{node.module}.{a.name}") is None]
    assert missing == []
