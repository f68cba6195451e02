"""The import graph: one way between the packages (``sim ← tuning ← verify ← reports``) and no loop inside one.

Every import counts, including those inside functions: an import moved into a function hides a loop from the
interpreter but not from a reader (docs/architecture.md, "Layers").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "tuning", "verify", "reports")        # in the order of the data flow


def _imports(package: str, source: str) -> set[str]:
    """The flexcert modules a module's source imports, as ``package.module`` (a package itself as ``package``)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found |= {f"{package}.{node.module}"} if node.module else {f"{package}.{a.name}" for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("flexcert."):
            found.add(node.module.removeprefix("flexcert."))
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("flexcert.") for a in node.names if a.name.startswith("flexcert.")}
    return found


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    """``{"sim.control": {"sim.autodiff", ...}}`` from ``{"sim.control": source}``: only edges to given modules
    and to the packages themselves."""
    graph = {}
    for module, source in sources.items():
        package = module.split(".")[0]
        graph[module] = {t for t in _imports(package, source) if t in sources or t in PACKAGES} - {module}
    return graph


def loops(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _sources() -> dict[str, str]:
    return {f"{p}.{f.stem}": f.read_text(encoding="utf-8") for p in PACKAGES for f in sorted((ROOT / p).glob("*.py"))
            if f.stem != "__init__"}


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The imports of a package that comes later in the data flow."""
    rank = {p: i for i, p in enumerate(PACKAGES)}
    return sorted((m, t) for m, targets in graph.items() for t in targets
                  if rank[t.split(".")[0]] > rank[m.split(".")[0]])


def test_no_package_imports_one_after_it():
    assert upward(import_graph(_sources())) == []


def test_no_module_imports_itself_through_others():
    assert loops(import_graph(_sources())) == []


@pytest.mark.parametrize("hidden", [
    "def jet():\n    from .control import TorqueJet\n",           # the loop this test was written for
    "import flexcert.sim.control\n",
])
def test_the_loop_finder_sees_a_loop_held_by_an_import_inside_a_function(hidden):
    sources = {"sim.control": "from . import autodiff\n", "sim.autodiff": hidden, "sim.errors": ""}
    assert loops(import_graph(sources)) == [["sim.autodiff", "sim.control"]]


def test_the_direction_check_sees_an_upward_import():
    graph = import_graph({"sim.plant": "def f():\n    from flexcert.verify import certify\n",
                          "verify.lmi": "from flexcert.sim import GainSet\n"})
    assert upward(graph) == [("sim.plant", "verify")]
