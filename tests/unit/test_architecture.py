"""The import graph of ``companion`` and ``sim_autopilot`` against docs/architecture.md.

The graph is read from the sources with ``ast``, not by importing them: every ``import``
and ``from ... import`` of a module counts, at the top of the file or inside a function,
except those under ``if TYPE_CHECKING:`` (type-only, never executed). Two checks:

* no import cycles between modules (a lazy import inside a function closes a cycle at
  run time just as surely as a top-level one, only later);
* every import follows the "may import" column of the layers table in
  docs/architecture.md, so that table is the single source of what may import what.

The table is parsed as written (see ``parse_layers``); edit the markdown, not this file.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("companion", "sim_autopilot")
DOC = ROOT / "docs" / "architecture.md"
DOC_NAME = "docs/architecture.md"


# --- the import graph ---------------------------------------------------------------


@dataclass(frozen=True)
class Edge:
    """One import statement's dependency of ``source`` on ``target`` (both modules)."""

    source: str
    target: str
    where: str  # path:line of the import statement
    names: tuple[str, ...] = ()  # the names a ``from target import ...`` takes

    def __str__(self) -> str:
        return f"{self.where}: {self.source} -> {self.target}"


@cache
def modules() -> dict[str, Path]:
    """Every module of the two packages, by dotted name (a package by its own name)."""
    found: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_nodes(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement that can execute: all but the body of ``if TYPE_CHECKING:``."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def _owner(name: str) -> str | None:
    """The module of ours that a dotted name lies in (its longest known prefix)."""
    known = modules()
    while name:
        if name in known:
            return name
        name = name.rpartition(".")[0]
    return None


def _edges_of(module: str, path: Path) -> Iterator[Edge]:
    """The edges of one module. ``from P import n`` depends on the submodule ``P.n`` when
    there is one, else on ``P`` itself; a parent package's ``__init__``, which Python runs
    first anyway, is not counted as a dependency of its submodules."""
    rel = path.relative_to(ROOT).as_posix()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
    for node in _import_nodes(tree):
        taken: dict[str, list[str]] = {}  # target -> the names taken from it
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _owner(alias.name)
                if target is not None:
                    taken.setdefault(target, [])
        else:
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                anchor = parts[: len(parts) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules():
                    taken.setdefault(sub, [])
                elif (target := _owner(base)) is not None:
                    taken.setdefault(target, []).append(alias.name)
        for target, names in taken.items():
            if target != module:
                yield Edge(module, target, f"{rel}:{node.lineno}", tuple(names))


@cache
def edges() -> tuple[Edge, ...]:
    return tuple(e for module, path in modules().items() for e in _edges_of(module, path))


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module: each is a set
    of modules that import one another, directly or around a loop."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return out


# --- the layers table -----------------------------------------------------------------

#: Phrases the "may import" column understands, besides plain names (backticked or not):
#:   ``everything``                 any module of either package
#:   ``everything above``           the packages of every row above this one in the table
#:   ``the public names of `P` ...`` any module of P whose dotted path has no ``_``-prefixed
#:                                  part, taking no ``_``-prefixed name (a remark in
#:                                  parentheses after it is ignored)
#:   ``nothing``                    no other row
#: and, after a ``;``, rules about the row's importers:
#:   ``imported by nothing in `P` `` no module of P outside this row imports this row.
#: "May import" is read down the table: a row may import what it names and whatever those
#: may import in turn (so `types`, named by the rows below, need not be repeated above).
#: Its own modules always import one another freely (cycles aside).
#: A plain name is a package or module of ours (``maths`` means ``companion.maths`` in a
#: ``companion`` row: names are tried as written, then under the row's root package), or a
#: third-party distribution (``numpy``), which documents but is not checked. A name that
#: is neither is a parse error, so a typo cannot switch a check off.
EVERYTHING = re.compile(r"^everything$")
ABOVE = re.compile(r"^everything above$")
PUBLIC = re.compile(r"^the public names of (?P<pkg>[\w.]+)(\s*\(.*\))?$")
NOTHING = re.compile(r"^nothing$")
NOT_IMPORTED = re.compile(r"^imported by nothing in (?P<pkg>[\w.]+)$")


@dataclass
class Row:
    """One row of the table: the packages it names and what they may import."""

    line: int
    names: list[str]
    allowed: list[str] = field(default_factory=list)  # package prefixes
    public: list[str] = field(default_factory=list)  # packages whose public names may go
    anything: bool = False
    forbidden_importers: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        return ", ".join(f"`{n}`" for n in self.names)

    def covers(self, module: str) -> int:
        """Length of the longest of this row's names that ``module`` lies in, else 0."""
        return max((len(n) for n in self.names if _within(module, n)), default=0)


#: A table name ending so names a package's own ``__init__`` module, not what lies in it.
INIT = ".__init__"


def _within(module: str, package: str) -> bool:
    if package.endswith(INIT):
        return module == package.removesuffix(INIT)
    return module == package or module.startswith(package + ".")


def _resolve(name: str, root: str) -> str | None:
    """A name of the table as a package or module of ours, or None for a third party."""
    for candidate in (name, f"{root}.{name}"):
        if any(_within(m, candidate) for m in modules()) and (
            not candidate.endswith(INIT) or (ROOT / candidate.replace(".", "/")).with_suffix(
                ".py").exists()
        ):
            return candidate
    return None


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def parse_layers(text: str) -> list[Row]:
    """The rows of the table whose header has the columns "package" and "may import".
    Column 1: the packages, as backticked names; the first is absolute, the rest may be
    short (``errors`` beside `companion.types` is `companion.errors`). The "may import"
    column: a comma list of names and phrases (see the comment above), optionally
    followed by ``;`` and importer rules. Raises ValueError, with the line, on anything
    it cannot read."""
    lines = text.splitlines()
    start = next(
        (i for i, ln in enumerate(lines)
         if ln.startswith("|") and [c.lower() for c in _cells(ln)][:1] == ["package"]
         and "may import" in [c.lower() for c in _cells(ln)]),
        None,
    )
    if start is None:
        raise ValueError(f"{DOC_NAME}: no table with the columns 'package' and 'may import'")
    column = [c.lower() for c in _cells(lines[start])].index("may import")
    rows: list[Row] = []
    for number in range(start + 2, len(lines)):
        line = lines[number]
        if not line.startswith("|"):
            break
        cells = _cells(line)
        where = f"{DOC_NAME}:{number + 1}"
        names = re.findall(r"`([^`]+)`", cells[0])
        if not names or not names[0].startswith(PACKAGES):
            raise ValueError(f"{where}: the first cell must start with a package of ours, "
                             f"backticked, e.g. `companion.maths`; got {cells[0]!r}")
        root = names[0].split(".")[0]
        full = [names[0]] + [n if n.startswith(PACKAGES) else f"{root}.{n}" for n in names[1:]]
        for n in full:
            if _resolve(n, root) != n:
                raise ValueError(f"{where}: `{n}` is no module or package of the tree")
        row = Row(number + 1, full)
        clauses = cells[column].split(";")
        for item in (i.strip() for i in clauses[0].split(",")):
            plain = item.replace("`", "").strip()
            bare = re.sub(r"\s*\(.*\)$", "", plain)
            if EVERYTHING.match(plain):
                row.anything = True
            elif ABOVE.match(plain):
                row.allowed.extend(n for r in rows for n in r.names)
            elif match := PUBLIC.match(plain):
                pkg = _resolve(match["pkg"], root)
                if pkg is None:
                    raise ValueError(f"{where}: `{match['pkg']}` is no package of ours")
                row.public.append(pkg)
            elif NOTHING.match(plain) or not plain:
                pass
            elif (resolved := _resolve(bare, root)) is not None:
                row.allowed.append(resolved)
            elif not re.fullmatch(r"[\w.]+", bare) or bare.split(".")[0] not in (
                packages_distributions()
            ):
                raise ValueError(f"{where}: cannot read {item!r} in the 'may import' column "
                                 "(a package of ours, an installed distribution, or a phrase "
                                 "tests/unit/test_architecture.py knows)")
        for clause in (c.replace("`", "").strip() for c in clauses[1:]):
            if match := NOT_IMPORTED.match(clause):
                pkg = _resolve(match["pkg"], root)
                if pkg is None:
                    raise ValueError(f"{where}: `{match['pkg']}` is no package of ours")
                row.forbidden_importers.append(pkg)
            else:
                raise ValueError(f"{where}: cannot read the rule {clause!r}")
        rows.append(row)
    return rows


@cache
def layers() -> tuple[Row, ...]:
    return tuple(parse_layers(DOC.read_text(encoding="utf-8")))


def row_of(module: str) -> Row | None:
    """The row naming the module most specifically (`companion.mavlink.vehicle` is in
    `companion.mavlink`'s row unless a row names it or a package between)."""
    best = max(layers(), key=lambda r: r.covers(module))
    return best if best.covers(module) else None


def _is_public(edge: Edge) -> bool:
    return not any(p.startswith("_") for p in edge.target.split(".")) and not any(
        n.startswith("_") for n in edge.names
    )


def _referenced(prefix: str) -> list[Row]:
    """The rows a "may import" name brings in: the row it lies in, and rows inside it."""
    inside = [r for r in layers() if any(_within(n, prefix) for n in r.names)]
    own = row_of(prefix)
    return inside if own is None or own in inside else [own, *inside]


def permitted(row: Row) -> tuple[list[str], list[str], bool]:
    """What a row may import, read down the table: (package prefixes, packages whose public
    names it may import, anything at all)."""
    prefixes: list[str] = []
    public: list[str] = []
    anything = False
    seen = [row]
    stack = [row]
    while stack:
        current = stack.pop()
        prefixes += current.allowed
        public += current.public
        anything = anything or current.anything
        for prefix in current.allowed:
            for reached in _referenced(prefix):
                if not any(reached is r for r in seen):
                    seen.append(reached)
                    stack.append(reached)
                    prefixes += reached.names
    return prefixes, public, anything


def violations() -> list[str]:
    """Every import the table does not allow, one line each, with the statement's place."""
    out = []
    for edge in edges():
        source, target = row_of(edge.source), row_of(edge.target)
        if source is None or target is None or source is target:
            continue  # uncovered modules are test_every_module_has_a_row's report
        for pkg in target.forbidden_importers:
            if _within(edge.source, pkg):
                out.append(f"{edge}: {target.label} is imported by nothing in `{pkg}` "
                           f"({DOC_NAME}:{target.line})")
        prefixes, public, anything = permitted(source)
        allowed = (
            anything
            or any(_within(edge.target, p) for p in prefixes)
            or any(_within(edge.target, p) and _is_public(edge) for p in public)
        )
        if not allowed:
            taken = f" (takes {', '.join(edge.names)})" if edge.names else ""
            out.append(f"{edge}{taken}: {source.label} may not import {target.label} "
                       f"({DOC_NAME}:{source.line})")
    return out


# --- the tests ------------------------------------------------------------------------


def test_the_layers_table_parses() -> None:
    assert layers(), f"{DOC_NAME}: the layers table has no rows"


def test_every_module_has_a_row() -> None:
    missing = [m for m in modules() if row_of(m) is None]
    assert not missing, (
        f"modules that no row of {DOC_NAME}'s layers table names (add a row, or a name "
        "to a row):\n  " + "\n  ".join(missing)
    )


def test_no_import_cycles() -> None:
    graph: dict[str, set[str]] = {}
    for edge in edges():
        graph.setdefault(edge.source, set()).add(edge.target)
    report = []
    for component in strongly_connected(graph):
        inside = [e for e in edges() if e.source in component and e.target in component]
        report.append(
            "modules importing one another: " + ", ".join(component) + "\n    "
            + "\n    ".join(str(e) for e in sorted(inside, key=lambda e: e.where))
        )
    assert not report, "import cycles (lazy imports count; TYPE_CHECKING ones do not):\n  " + (
        "\n  ".join(report)
    )


def test_imports_follow_the_layers_table() -> None:
    found = violations()
    assert not found, f"imports that {DOC_NAME}'s 'may import' column does not allow:\n  " + (
        "\n  ".join(found)
    )


@pytest.mark.parametrize(
    ("cell", "error"),
    [
        ("`companion.maths` | x | `types`, frobnicate_xyz |", "cannot read 'frobnicate_xyz'"),
        ("`companion.nosuch` | x | types |", "no module or package"),
        ("`companion.maths` | x | types; read by all |", "cannot read the rule"),
    ],
)
def test_the_parser_rejects_what_it_cannot_read(cell: str, error: str) -> None:
    """A typo in the table fails loudly rather than switching a check off."""
    text = "| package | job | may import |\n|---|---|---|\n| " + cell + "\n"
    with pytest.raises(ValueError, match=error):
        parse_layers(text)


def test_the_parser_reads_phrases() -> None:
    text = (
        "| package | job | may import |\n|---|---|---|\n"
        "| `companion.types`, `errors` | data | numpy |\n"
        "| `sim_autopilot` | sim | the public names of `companion` (never an underscore) |\n"
        "| `companion.testing` | doubles | everything above; imported by nothing in "
        "`companion` |\n"
    )
    types, sim, testing = parse_layers(text)
    assert types.names == ["companion.types", "companion.errors"] and types.allowed == []
    assert sim.public == ["companion"]
    assert testing.allowed == ["companion.types", "companion.errors", "sim_autopilot"]
    assert testing.forbidden_importers == ["companion"]
