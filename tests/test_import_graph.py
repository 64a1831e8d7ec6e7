"""Dependencies between chembt's subpackages run one way: no cycle, counting every import.

The graph is read from the source with ast, so imports inside functions (which hide a cycle
from Python until the function runs) count as much as those at the top of a module. A unit is
a subpackage (chembt/devices) or a top-level module (chembt/errors.py). Drivers, emulators and
their serial settings (chembt.devices) must import nothing of the backends, the lab layout
or the simulator.
"""

from __future__ import annotations

import ast
import functools
from collections import defaultdict
from pathlib import Path

import chembt

PACKAGE = Path(chembt.__file__).parent


def _module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imported(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The modules an import statement names; ``from chembt import sim`` names chembt.sim."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    if node.level:  # relative: resolved against this module's package
        base = module.split(".")
        base = base[: len(base) - node.level + (1 if is_package else 0)]
        origin = ".".join(base + ([node.module] if node.module else []))
    else:
        origin = node.module or ""
    return [origin] + [f"{origin}.{alias.name}" for alias in node.names]


def _unit(module: str, package: Path) -> str | None:
    parts = module.split(".")
    if parts[0] != "chembt" or len(parts) < 2:
        return None
    name = parts[1]
    if (package / name).is_dir() or (package / f"{name}.py").exists():
        return name
    return None


@functools.lru_cache(maxsize=4)
def import_edges(package: Path = PACKAGE) -> dict[tuple[str, str], list[str]]:
    """(from unit, to unit) -> the "file:line" of every import between two different units."""
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for path in sorted(package.rglob("*.py")):
        module = _module_name(path, package)
        source = _unit(module, package)
        if source is None:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):  # every import, at the top or inside a function
            units = {_unit(target, package) for target in _imported(node, module, path.name == "__init__.py")}
            for unit in sorted(u for u in units if u is not None and u != source):
                edges[(source, unit)].append(f"{path.relative_to(package.parent)}:{node.lineno}")
    return edges


def cycles(edges) -> list[list[str]]:
    """The strongly connected components with more than one unit (Tarjan)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for a, b in edges:
        graph[a].add(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(set(graph) | {w for ws in graph.values() for w in ws}):
        if v not in index:
            visit(v)
    return found


def test_no_cycle_between_subpackages():
    edges = import_edges()
    found = cycles(edges)
    where = [
        f"{a} -> {b}: {', '.join(sites[:3])}"
        for component in found
        for (a, b), sites in sorted(edges.items())
        if a in component and b in component
    ]
    assert not found, (
        "import cycles between chembt's subpackages: "
        + "; ".join(" <-> ".join(c) for c in found)
        + "\n"
        + "\n".join(where)
    )


def test_drivers_import_nothing_of_backends_layouts_or_the_simulator():
    edges = import_edges()
    bad = {
        f"devices -> {b}": sites
        for (a, b), sites in edges.items()
        if a == "devices" and b in ("backends", "world", "sim")
    }
    assert not bad, bad


def test_the_capabilities_import_no_driver_simulator_backend_or_executive():
    edges = import_edges()
    assert {b for (a, b) in edges if a == "capabilities"} <= {"errors"}


def test_the_walk_finds_a_cycle_hidden_inside_a_function(tmp_path):
    package = tmp_path / "chembt"
    for name, text in {
        "__init__.py": "",
        "a/__init__.py": "import chembt.b\n",
        "b/__init__.py": "def later():\n    from chembt.a import x\n",
        "c.py": "from . import a\n",
        "d.py": "from chembt import c\n",
    }.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(text)
    edges = import_edges(package)
    assert edges[("b", "a")] == ["chembt/b/__init__.py:2"]
    assert ("c", "a") in edges  # a relative import counts too
    assert ("d", "c") in edges  # and so does a module imported from the package
    assert cycles(edges) == [["a", "b"]]
