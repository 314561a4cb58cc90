"""The package-internal import graph of ``bench`` has no cycle, and nothing inside the package
imports the CLI (``bench.cli`` is a door in, never a library).

Every module under ``bench/`` is parsed with :mod:`ast` (nothing is imported). Every ``import``
statement counts, at module level and inside functions alike: an import hidden in a function to
dodge a cycle is still the cycle. Names resolve to the most specific module: ``from . import x``
and ``from pkg import x`` count as importing ``pkg.x`` when that is a module, else ``pkg``;
``pkg/__init__.py`` is module ``pkg``. Importing a submodule is not counted as importing its parent
package (Python runs the parent first, but a package that imports its own submodules is no cycle).
A registry's ``"bench.module:attr"`` target (a string the registry imports when asked) counts as an
import of that module, so a method that imported the registry back would show as a cycle.
"""
from __future__ import annotations

import ast
import re
import warnings
from pathlib import Path

PACKAGE = "bench"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: (importer, imported) edges that may close a cycle for now. Only cycles inside
#: bench/methods/naricp/ belong here, and only until that package is untangled; an entry that no
#: longer exists fails the test, so the list only shrinks. EMPTY IT, don't grow it.
KNOWN_CYCLE_EDGES: set[tuple[str, str]] = set()

#: the modules allowed to import bench.cli (the entry points); the modules of the bench/cli/ package
#: itself (its subcommands, its parser, its __main__) may import each other: that is the door, not a library
CLI_DOORS = {f"{PACKAGE}.__main__", f"{PACKAGE}.cli"}


def is_cli_door(module: str) -> bool:
    return module in CLI_DOORS or module.startswith(f"{PACKAGE}.cli.")


def module_files() -> dict[str, Path]:
    """``{dotted module name: file}`` of every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


#: a registry target, ``"bench.methods.dcp:DCP"``
TARGET = re.compile(rf"^({PACKAGE}(?:\.\w+)*):\w+$")


def _resolve(name: str, modules: set[str]) -> str | None:
    """``name`` or its longest prefix that is a module of the package (None: not ours)."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(module: str, path: Path, modules: set[str]) -> set[tuple[str, int]]:
    """``{(imported module, line)}``: every package-internal import anywhere in the file (and every
    registry target string)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name, modules)
                if target:
                    out.add((target, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            for alias in node.names:
                full = f"{stem}.{alias.name}"
                target = full if full in modules else _resolve(stem, modules)
                if target:
                    out.add((target, node.lineno))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = TARGET.match(node.value)
            if m and m.group(1) in modules:
                out.add((m.group(1), node.lineno))
    return out


def import_graph() -> tuple[dict[str, set[str]], dict[tuple[str, str], list[int]]]:
    """The graph ``{module: {modules it imports}}`` (self-imports left out) and the lines of each edge."""
    files = module_files()
    modules = set(files)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    lines: dict[tuple[str, str], list[int]] = {}
    for module, path in files.items():
        for target, line in imports_of(module, path, modules):
            if target != module:
                graph[module].add(target)
                lines.setdefault((module, target), []).append(line)
    return graph, lines


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # the package is a few hundred modules: recursion is fine
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _describe(comp: list[str], graph: dict[str, set[str]], lines: dict[tuple[str, str], list[int]]) -> str:
    members = set(comp)
    edges = [f"    {a} -> {b} (line {', '.join(map(str, sorted(lines[a, b])))})"
             for a in comp for b in sorted(graph[a] & members)]
    return "  cycle through " + ", ".join(comp) + ":\n" + "\n".join(edges)


def test_resolution_of_relative_and_submodule_imports():
    graph, _ = import_graph()
    assert "bench.report.paper" in graph["bench.report.paper.page"]  # from . import paper_tables (a name: the package)
    assert "bench.report.robustness" in graph["bench.report.paper.page"]  # from .. import robustness (a submodule)
    assert "bench.report.grid" in graph["bench.report.paper.runtime"]  # from ..grid import ...
    assert "bench.runner.suite" in graph["bench.runner"]  # __init__: from .suite import run (a name: the module)
    assert "bench.metrics" in graph["bench.report.protocol"]  # from .. import metrics as M
    assert "bench.data.semantickitti" in graph["bench.perf.scans"]  # from bench.data import semantickitti (in a function)
    assert "bench.methods.dcp" in graph["bench.registry"]  # the registry target "bench.methods.dcp:DCP"
    assert "bench" not in graph["bench.api"]  # a submodule does not import its package by being one


def test_the_cycle_finder_finds_cycles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"f"}, "f": {"e"}, "g": set()}
    assert cycles(graph) == [["a", "b", "c"], ["e", "f"]]


def test_no_import_cycle():
    graph, lines = import_graph()
    assert all(a.startswith(f"{PACKAGE}.methods.naricp") for a, _ in KNOWN_CYCLE_EDGES), \
        "KNOWN_CYCLE_EDGES is only for bench/methods/naricp/"
    stale = sorted(e for e in KNOWN_CYCLE_EDGES if e[1] not in graph.get(e[0], set()))
    assert not stale, f"KNOWN_CYCLE_EDGES lists edges that no longer exist, remove them: {stale}"
    known = sorted(cycles(graph))
    for a, b in KNOWN_CYCLE_EDGES:
        graph[a].discard(b)
    found = cycles(graph)
    assert not found, "package-internal import cycles:\n" + "\n".join(_describe(c, graph, lines) for c in found)
    if KNOWN_CYCLE_EDGES:
        full, _ = import_graph()
        warnings.warn("known import cycles (KNOWN_CYCLE_EDGES), still to break:\n"
                      + "\n".join(_describe(c, full, lines) for c in known), stacklevel=1)


def test_nothing_inside_imports_the_cli():
    graph, lines = import_graph()
    bad = sorted(f"{m} (line {', '.join(map(str, sorted(lines[m, t])))}) imports {t}"
                 for m, targets in graph.items() if not is_cli_door(m)
                 for t in targets if t == f"{PACKAGE}.cli" or t.startswith(f"{PACKAGE}.cli."))
    assert not bad, "bench.cli is the command line's door, not a library:\n  " + "\n  ".join(bad)
