"""The house plan, held by a test: imports point down the floors and no module cycle exists.

Why: the plan (docs/architecture.md) is what keeps a leaf runnable on a real robot and a
tree runnable on any robot. Floors, top to bottom: ``treehound`` (the application) ->
``sim`` and ``ros2`` (two robots side by side) -> ``trees`` -> ``behaviours`` ->
``robot_api`` -> ``perception``. A module may import its own floor or any floor below,
never one above; ``sim`` and ``ros2`` never import each other. Every ``import`` counts,
also one inside a function: a lazy import up is still an arrow up.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Floor of each room; a module may import rooms of its floor number or lower, except its peers.
FLOORS = {"treehound": 5, "sim": 4, "ros2": 4, "trees": 3, "behaviours": 2, "robot_api": 1, "perception": 0}
#: Rooms on one floor that must not import each other.
PEERS = {("sim", "ros2"), ("ros2", "sim")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for room in FLOORS if (ROOT / room).is_dir()
            for p in (ROOT / room).rglob("*.py") if "__pycache__" not in p.parts}


def _imports(path: Path, name: str, known: dict[str, Path]) -> set[str]:
    """The project modules ``path`` imports (``from pkg import mod`` resolves to ``pkg.mod``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> dict[str, set[str]]:
    known = _modules()
    return {name: _imports(path, name, known) for name, path in known.items()}


def test_imports_point_down_the_floors():
    wrong = []
    for name, targets in _graph().items():
        room = name.split(".")[0]
        for target in targets:
            other = target.split(".")[0]
            if FLOORS[other] > FLOORS[room] or (room, other) in PEERS:
                wrong.append(f"{name} -> {target}")
    assert not wrong, "imports pointing up or sideways:\n" + "\n".join(sorted(wrong))


def test_no_module_import_cycle():
    graph = _graph()
    # A package's __init__ importing its own sub-modules is how a package is made, not a cycle.
    edges = {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in edges.get(node, ()):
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
                cycles.append(sorted(component))

    for module in sorted(edges):
        if module not in index:
            visit(module)
    assert not cycles, f"import cycles: {cycles}"


def test_perception_stays_small_at_its_top_level_and_no_module_is_long():
    top = sorted(p.name for p in (ROOT / "perception").glob("*.py"))
    assert len(top) < 20, top
    every = [*_modules().values(), *(ROOT / "tests").rglob("*.py"), *(ROOT / "bench").rglob("*.py")]
    long = sorted(f"{p.relative_to(ROOT)}: {n}" for p in every if (n := len(p.read_text().splitlines())) > 450)
    assert not long, long


def test_the_graph_is_read_at_all():
    graph = _graph()
    assert len(graph) > 100
    rooms_reaching_perception = {m.split(".")[0] for m, ts in graph.items() if any(t.startswith("perception") for t in ts)}
    assert {"sim", "trees", "behaviours"} <= rooms_reaching_perception
