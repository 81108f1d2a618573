"""``companion.testing`` is imported by tests and benchmarks only, and they import by name
(no ``sys.path`` edits, no loading files by path)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


@pytest.mark.parametrize("package", ["companion", "sim_autopilot"])
def test_the_product_never_imports_companion_testing(package: str) -> None:
    testing = ROOT / "companion" / "testing"
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / package).rglob("*.py")
                 if testing not in p.parents
                 and any(n == "companion.testing" or n.startswith("companion.testing.")
                         for n in _imports(p))]
    assert offenders == []


def test_tests_and_benchmarks_do_not_reach_in() -> None:
    words = ("sys.path", "spec_from_file_location", "importlib.util")
    offenders = [str(p.relative_to(ROOT)) for folder in ("tests", "benchmarks")
                 for p in sorted((ROOT / folder).rglob("*.py"))
                 if p != Path(__file__).resolve() and any(w in p.read_text() for w in words)]
    assert offenders == []
