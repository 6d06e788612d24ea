"""The package's layers, read from its import graph (imports inside functions counted).

Every ``import``/``from ... import`` of a cellshape module anywhere in a module's source
(top level, functions, methods; not ``if TYPE_CHECKING:`` blocks, which never run) is an
edge from that module to the module imported (``from . import x`` names the module
``x`` when it is one, else the package).  The graph must be acyclic, and every edge must
point to the module's own layer or one below it (`LAYERS`, bottom to top): each module can
be read, and tested, knowing only the modules below it.  Only the scenario layer reads
YAML; no installed module imports the tests' oracles; no module is over 500 lines.
"""
from __future__ import annotations

import ast
from pathlib import Path

import cellshape

PACKAGE = Path(cellshape.__file__).resolve().parent

#: The layers, bottom to top: a module may import its own layer and the layers below.
LAYERS = ("support", "params", "geometry", "cells", "contact", "fields", "simulation",
          "observation", "scenario", "output", "runs", "studies", "top")
#: The package's own modules: the public API and the command line (top), and the version
#: (support: it imports nothing, and the files it is written into are below the top).
OWN = {"cellshape": "top", "cellshape.__main__": "top", "cellshape.api": "top",
       "cellshape.cli": "top", "cellshape._version": "support"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def _imports(tree: ast.AST) -> list[ast.AST]:
    skip = _type_checking_nodes(tree)
    return [n for n in ast.walk(tree)
            if isinstance(n, (ast.Import, ast.ImportFrom)) and id(n) not in skip]


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _imports(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod
                           for a in node.names]
            for t in targets:
                while t and t not in modules:          # a name inside a module
                    t = t.rpartition(".")[0]
                if t and t != name:
                    graph[name].add(t)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 20 and "cellshape.fields.substrate.core" in graph
    assert "cellshape.params.model" in graph["cellshape.fields.substrate.params"]  # edges found
    assert "cellshape.runs.warmup" in graph["cellshape"]        # the package namespace is counted
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_lazy_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def layer(module: str) -> str:
    """The layer of a module: its first package under cellshape, or "top"."""
    if module in OWN or module.startswith("cellshape.cli."):
        return OWN.get(module, "top")
    name = module.split(".")[1]
    assert name in LAYERS[:-1], f"{module} is in no layer (cellshape.<layer>.*): {LAYERS}"
    return name


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    rank = {name: k for k, name in enumerate(LAYERS)}
    return sorted(f"{m} ({layer(m)}) imports {t} ({layer(t)})" for m, targets in graph.items()
                  for t in targets if rank[layer(t)] > rank[layer(m)])


def test_every_module_imports_only_its_layer_and_below():
    graph = import_graph()
    assert "cellshape.geometry.polygon" in graph["cellshape.cells.cell"]    # edges are found
    bad = upward_imports(graph)
    assert not bad, "imports up the layers:\n" + "\n".join(bad)


def test_the_layer_check_finds_an_upward_import_inside_a_function():
    assert upward_imports({"cellshape.cells.cell": {"cellshape.scenario.schema"},
                           "cellshape.scenario.schema": {"cellshape.cells.cell"}}) == [
        "cellshape.cells.cell (cells) imports cellshape.scenario.schema (scenario)"]


def test_only_the_scenario_layer_reads_yaml():
    readers = set()
    for name, path in _modules().items():
        for node in _imports(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""])
            if any(m == "yaml" or m.startswith("yaml.") for m in mods):
                readers.add(name)
    assert readers and all(layer(m) == "scenario" for m in readers), sorted(readers)


def test_no_installed_module_imports_the_tests_oracles():
    oracles = {p.stem for p in Path(__file__).parent.glob("oracle*.py")}
    assert oracles, "the oracles live in tests/oracle*.py"
    for name, path in _modules().items():
        for node in _imports(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""])
            assert not {m.split(".")[0] for m in mods} & oracles, (name, mods)
    assert not list(PACKAGE.rglob("reference.py")), "the oracles are not shipped"


def test_modules_are_short_and_the_top_level_small():
    lines = {name: len(path.read_text().splitlines()) for name, path in _modules().items()}
    long = {name: n for name, n in lines.items() if n > 500}
    assert not long, f"modules over 500 lines: {long}"
    assert lines["cellshape.simulation.loop"] <= 400
    top = [p.name for p in PACKAGE.glob("*.py")]
    assert len(top) <= 10, top
