"""The import graph of marl_spec: no circle, and the layers point one way.

Every import statement counts, also those inside functions (a late import hides a circle, it
does not remove it); only ``if TYPE_CHECKING:`` blocks are left out. ``from pkg import name``
points at the submodule ``pkg.name`` when there is one, else at the package face ``pkg``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

import marl_spec

from .import_scan import imported, package_of

ROOT = Path(marl_spec.__file__).parent

LAYERS = [
    {"errors", "types", "version", "jsonio", "arrays", "tables", "policy_schema", "scenarios", "published", "lazy",
     "progress"},
    {"spectrl", "validation", "rng", "policy", "run_result"},
    {"graph", "markov", "adapters"},
    {"learning", "nash", "certificate"},
    {"search", "evaluation", "baselines"},
    {"bench", "viz", "cli", "cli_support"},
]
"""Bottom to top: a module may import its own layer's or lower layers' modules only (the
package face ``marl_spec/__init__.py`` sits above them all)."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in ROOT.rglob("*.py")}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    guarded = [node for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node)]
    skip = frozenset(id(n) for node in guarded for n in ast.walk(node))
    for _, target, member in imported(package_of(name, path), tree, skip):
        if not member:
            found.add(target)
            continue
        sub = f"{target}.{member}"
        found.add(sub if sub in modules else target)
    return {m for m in found if m in modules and m != name}


def import_graph() -> nx.DiGraph:
    """Module → modules it imports, inside marl_spec."""
    modules = _modules()
    graph = nx.DiGraph()
    for name, path in modules.items():
        graph.add_node(name)
        for target in _imports(name, path, modules):
            graph.add_edge(name, target)
    return graph


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) < 2:
        return None  # the package face
    top = parts[1]
    return next(i for i, layer in enumerate(LAYERS) if top in layer)


def test_every_module_belongs_to_a_layer() -> None:
    tops = {m.split(".")[1] for m in import_graph().nodes if "." in m}
    assert tops <= set().union(*LAYERS), f"modules outside every layer: {sorted(tops - set().union(*LAYERS))}"


def test_no_import_circle() -> None:
    graph = import_graph()
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c + [c[0]]) for c in cycles[:5])


def test_no_module_imports_the_package_face() -> None:
    graph = import_graph()
    offenders = sorted(m for m in graph.predecessors("marl_spec"))
    assert not offenders, f"import marl_spec's own face (import the module that defines the name): {offenders}"


def test_layers_point_down() -> None:
    graph = import_graph()
    upward = [
        (a, b) for a, b in graph.edges
        if _layer(a) is not None and _layer(b) is not None and _layer(b) > _layer(a)  # type: ignore[operator]
    ]
    assert not upward, "imports from a lower layer up: " + ", ".join(f"{a} -> {b}" for a, b in sorted(upward))


INDEPENDENT = [("nash", "learning"), ("learning", "nash")]
"""Rooms of one layer that do not import each other: the verification (nash) and the learners
(learning) share their generic tables through ``marl_spec.tables`` below both."""


@pytest.mark.parametrize(("room", "other"), INDEPENDENT)
def test_independent_rooms_of_a_layer_do_not_import_each_other(room: str, other: str) -> None:
    graph = import_graph()
    found = sorted((a, b) for a, b in graph.edges
                   if a.split(".")[1:2] == [room] and b.split(".")[1:2] == [other])
    assert not found, f"marl_spec.{room} imports marl_spec.{other}: " + ", ".join(f"{a} -> {b}" for a, b in found)


@pytest.mark.parametrize("foreign", ["games", "tests"])
def test_library_does_not_import_game_or_test_code(foreign: str) -> None:
    offenders = []
    for name, path in _modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and not node.level and node.module else []
            )
            if any(m == foreign or m.startswith(foreign + ".") for m in mods):
                offenders.append(name)
    assert not offenders, f"marl_spec modules importing {foreign}: {sorted(set(offenders))}"


def test_the_checker_sees_a_circle() -> None:
    graph = nx.DiGraph([("marl_spec.a", "marl_spec.b"), ("marl_spec.b", "marl_spec.a")])
    assert list(nx.simple_cycles(graph))
