"""The import structure of the packages (the project's rules, /work/shared/STYLE.md): no import
cycle between modules, layers importing downward only, no module over 600 lines.

Imports are read with ``ast`` from the source (module-level imports, those inside functions and
classes, and those under ``if TYPE_CHECKING``), resolved to the module they load: ``from p import
name`` is the submodule ``p.name`` when there is one, else the package ``p`` itself; a relative
import is resolved against the importing module's package. The oracle is the source text, not
the import system: nothing here is imported.

Layers, lowest first (a module may import from its own layer or a lower one):

* packages: exodyn <- arc <- sim <- benchmarks;
* inside sim: runtime <- results <- model <- loop <- backends <- api <- analysis <- report <-
  batch <- view <- cli, with ``sim/__init__.py`` and the entry-point shims at the top level of
  ``sim/`` (``sim/zn_experiment.py``) above them all (so no layer may import the facade
  ``sim``; ``from sim import backends`` is the subpackage, not the facade).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("exodyn", "arc", "sim", "benchmarks")
SIM_LAYERS = (
    "runtime",
    "results",
    "model",
    "loop",
    "backends",
    "api",
    "analysis",
    "report",
    "batch",
    "view",
    "cli",
)
MAX_LINES = 600

#: Imports that break the layer order today, each with its reason; every other one fails.
#: Keep this empty unless a violation cannot be fixed (say why next to it).
LAYER_ALLOWED: dict[tuple[str, str], str] = {}
#: Files allowed to exceed MAX_LINES today (path: reason); the rule is for every module.
LONG_ALLOWED: dict[str, str] = {}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_files() -> dict[str, Path]:
    files = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            files[module_name(path)] = path
    return files


FILES = package_files()


def is_package(name: str) -> bool:
    return FILES[name].name == "__init__.py"


def imports_of(name: str) -> set[str]:
    """The package modules that module ``name`` imports, anywhere in its source."""
    tree = ast.parse(FILES[name].read_text(), str(FILES[name]))
    base = name.split(".") if is_package(name) else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = alias.name
                while target and target not in FILES:
                    target = target.rpartition(".")[0]
                if target:
                    found.add(target)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - node.level + 1]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                sub = f"{mod}.{alias.name}"
                target = sub if sub in FILES else mod
                while target and target not in FILES:
                    target = target.rpartition(".")[0]
                if target:
                    found.add(target)
    found.discard(name)
    return found


GRAPH = {name: imports_of(name) for name in FILES}


def rank(name: str) -> tuple[int, int]:
    """(package layer, layer inside sim): sim's facade and shims above every sim layer."""
    parts = name.split(".")
    top = PACKAGES.index(parts[0])
    if parts[0] != "sim":
        return top, 0
    if len(parts) > 1 and parts[1] in SIM_LAYERS:
        return top, SIM_LAYERS.index(parts[1])
    return top, len(SIM_LAYERS)  # sim itself, sim.zn_experiment, ...


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the components with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            advanced = False
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    advanced = True
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == node:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def cycle_path(component: list[str]) -> list[str]:
    """One shortest cycle through the component's first module, for the message."""
    members, start = set(component), component[0]
    prev: dict[str, str] = {start: ""}
    frontier = [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(GRAPH[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return [*reversed(path), start]
                if child not in prev:
                    prev[child] = node
                    nxt.append(child)
        frontier = nxt
    return component  # pragma: no cover - a component always holds a cycle


# ------------------------------------------------------------------ the analysis itself
def test_the_parser_resolves_imports_as_python_does():
    """Known imports of the tree, in each form the resolver handles."""
    assert "exodyn.errors" in GRAPH["exodyn.leg"]  # from .errors import (relative)
    assert "sim.backends" in GRAPH["sim.api"]  # from sim import backends: the subpackage
    assert "arc.gains" in GRAPH["arc"]  # a package's __init__ re-exporting
    assert rank("sim") > rank("sim.cli.main") > rank("sim.batch.sweep") > rank("sim.results")
    assert rank("benchmarks.suite") > rank("sim") > rank("arc.gains") > rank("exodyn.leg")
    # Tarjan on a graph with a known answer: a-b-c a cycle, d on its own, e <-> f
    toy = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"}}
    assert strongly_connected(toy) == [["a", "b", "c"], ["e", "f"]]


def test_no_import_cycle():
    cycles = [" -> ".join(cycle_path(c)) for c in strongly_connected(GRAPH)]
    assert not cycles, "import cycles (module-level or inside functions):\n" + "\n".join(cycles)


def test_layers_import_downward_only():
    bad = []
    for name, targets in sorted(GRAPH.items()):
        for target in sorted(targets):
            if rank(target) > rank(name) and (name, target) not in LAYER_ALLOWED:
                bad.append(f"{name} imports {target}")
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def test_allow_lists_hold_only_what_is_still_needed():
    stale = [k for k in LAYER_ALLOWED if k[1] not in GRAPH.get(k[0], ())]
    stale += [p for p in LONG_ALLOWED if len((ROOT / p).read_text().splitlines()) <= MAX_LINES]
    assert not stale, f"allowed exceptions that no longer occur: {stale}"


@pytest.mark.parametrize("folder", [*PACKAGES, "tests"])
def test_no_module_over_600_lines(folder):
    long = {
        str(p.relative_to(ROOT)): n
        for p in sorted((ROOT / folder).rglob("*.py"))
        if (n := len(p.read_text().splitlines())) > MAX_LINES
        and str(p.relative_to(ROOT)) not in LONG_ALLOWED
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"
