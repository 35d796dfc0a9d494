"""The package's import graph: one-way layers, no circle, small modules (issue 19).

import-linter checks the layers contract of pyproject.toml in CI (``lint-imports``); these
tests check what a layers contract does not: that no two modules import each other through
any chain (a circle inside one layer or subpackage), and that no module grows past the size
a reader can hold.
"""

from __future__ import annotations

from pathlib import Path

import pytest

grimp = pytest.importorskip("grimp", reason="grimp comes with the test extra (import-linter)")

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "shapegrasp"
#: the one edge that is not a real dependency: ``from . import _core`` in _native reads as an
#: import of the root package (the compiled core has no source for grimp to see)
IGNORED = {("shapegrasp._native", "shapegrasp")}


def _graph() -> dict[str, set[str]]:
    import sys

    sys.path.insert(0, str(PACKAGE.parent))
    try:
        g = grimp.build_graph("shapegrasp", cache_dir=None)
    finally:
        sys.path.pop(0)
    return {
        m: {t for t in g.find_modules_directly_imported_by(m) if (m, t) not in IGNORED}
        for m in g.modules
        if m != "shapegrasp"  # the facade re-exports every layer by design
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_known_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_in_the_package():
    assert _cycles(_graph()) == []


def test_no_module_over_700_lines():
    sizes = {
        str(p.relative_to(PACKAGE)): len(p.read_text(encoding="utf-8").splitlines())
        for p in PACKAGE.rglob("*.py")
    }
    assert sizes, "no module found"
    assert {k: v for k, v in sizes.items() if v > 700} == {}
