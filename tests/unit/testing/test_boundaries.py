"""``companion.testing`` and ``sim_autopilot.testing`` are imported by tests and benchmarks
only, and they import by name (no ``sys.path`` edits, no loading files by path)."""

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


SUPPORT = ("companion.testing", "sim_autopilot.testing")


def _uses(names: set[str], module: str) -> bool:
    return any(n == module or n.startswith(f"{module}.") for n in names)


@pytest.mark.parametrize("package", ["companion", "sim_autopilot"])
def test_the_product_never_imports_the_test_support(package: str) -> None:
    """Outside the two ``testing`` packages nothing imports them; and the companion's
    own doubles (shipped with it) never import the sim (its rigs are the sim's)."""
    support = [ROOT / m.replace(".", "/") for m in SUPPORT]
    offenders = []
    for p in (ROOT / package).rglob("*.py"):
        names = _imports(p)
        if not any(s in p.parents for s in support):
            if any(_uses(names, m) for m in SUPPORT):
                offenders.append(str(p.relative_to(ROOT)))
        elif support[0] in p.parents and _uses(names, "sim_autopilot"):
            offenders.append(str(p.relative_to(ROOT)))
    assert offenders == []


def test_tests_and_benchmarks_do_not_reach_in() -> None:
    words = ("sys.path", "spec_from_file_location", "importlib.util")
    offenders = [str(p.relative_to(ROOT)) for folder in ("tests", "benchmarks")
                 for p in sorted((ROOT / folder).rglob("*.py"))
                 if p != Path(__file__).resolve() and any(w in p.read_text() for w in words)]
    assert offenders == []
