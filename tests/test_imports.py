"""Import rules of the repository's own code (marl_spec, games and tests), read from the source.

- No private name crosses a module boundary: ``from pkg.mod import _name`` is refused everywhere
  outside ``pkg.mod``. A private *module* (``pkg/_mod.py``) is internal to its package: modules
  inside ``pkg`` may import it (and its public names), code outside ``pkg`` may not.
- No test module imports another test module: shared test code lives in helper modules (names
  not starting with ``test_``), e.g. ``tests/toy_games.py``.

Every import statement counts, also those inside functions and ``if TYPE_CHECKING:`` blocks.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from .import_scan import imported, package_of

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("marl_spec", "games")
"""The packages whose names are checked (imports of third-party code are not)."""
SCANNED = ("marl_spec", "games", "tests")
"""The folders whose modules are scanned."""

KNOWN: dict[str, str] = {}
"""Imports still to be replaced (file → the private name it imports); the test fails once an entry
is gone from its file, so the list only shrinks."""


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for folder in SCANNED for p in sorted((REPO / folder).rglob("*.py"))}


def private_imports(name: str, path: Path, tree: ast.AST, modules: set[str]) -> list[str]:
    """The private names that module ``name`` imports against the rules of the module docstring."""
    found = []
    for line, target, member in imported(package_of(name, path), tree):
        if target.split(".")[0] not in PACKAGES:
            continue
        dotted = f"{target}.{member}" if member else target
        member_is_module = bool(member) and dotted in modules
        module_parts = dotted.split(".") if (not member or member_is_module) else target.split(".")
        for k, part in enumerate(module_parts):
            if _private(part) and not (name + ".").startswith(".".join(module_parts[:k]) + "."):
                found.append(f"{line}: {dotted}")
                break
        else:
            if member and not member_is_module and _private(member) and target != name:
                found.append(f"{line}: {dotted}")
    return found


def _scan() -> dict[str, list[str]]:
    modules = _modules()
    names = set(modules)
    out = {}
    for name, path in modules.items():
        hits = private_imports(name, path, ast.parse(path.read_text(encoding="utf-8")), names)
        if hits:
            out[str(path.relative_to(REPO))] = hits
    return out


def test_no_private_name_is_imported_across_modules() -> None:
    found = _scan()
    unknown = {
        f: [h for h in hits if h.split(": ", 1)[1] != KNOWN.get(f)] for f, hits in found.items()
    }
    unknown = {f: hits for f, hits in unknown.items() if hits}
    assert not unknown, "private names imported across modules (make them public or keep them inside): " + "; ".join(
        f"{f}:{h}" for f, hits in sorted(unknown.items()) for h in hits)
    stale = [f for f, dotted in KNOWN.items() if not any(h.endswith(dotted) for h in found.get(f, []))]
    assert not stale, f"no longer imported, remove from KNOWN: {stale}"


def _check(source: str, name: str = "marl_spec.search.driver", filename: str = "driver.py") -> list[str]:
    modules = {"marl_spec.viz._common", "marl_spec.viz.common", "games._base", "games._frames"}
    return private_imports(name, REPO / "marl_spec" / "search" / filename, ast.parse(source), modules)


@pytest.mark.parametrize(("source", "name", "bad"), [
    ("from marl_spec.bench.runner import _run", "marl_spec.bench.profile", True),
    ("from .runner import _run", "marl_spec.bench.profile", True),
    ("from .viz._common import agent_color", "marl_spec.cli", True),
    ("import marl_spec.viz._common", "games.intersection.render", True),
    ("from games import _frames", "tests.games.test_games", True),
    ("from games._base import TabularParallelEnv", "games.gridworld.env", False),
    ("from .._base import _hidden", "games.gridworld.env", True),
    ("from ._common import load_result", "marl_spec.viz.render", False),
    ("from marl_spec.viz.common import load_result", "marl_spec.cli", False),
    ("from marl_spec import __version__", "marl_spec.cli", False),
    ("from numpy import _core", "marl_spec.nash.matrix_game", False),
])
def test_the_rule_on_examples(source: str, name: str, bad: bool) -> None:
    filename = "__init__.py" if name == "games" else "x.py"
    assert bool(_check(source, name, filename)) is bad


def test_no_test_module_imports_another_test_module() -> None:
    offenders = []
    for name, path in _modules().items():
        if not name.startswith("tests."):
            continue
        for line, target, member in imported(package_of(name, path), ast.parse(path.read_text(encoding="utf-8"))):
            dotted = f"{target}.{member}" if member else target
            if any(part.startswith("test_") for part in dotted.split(".")[1:]) and dotted.startswith("tests."):
                offenders.append(f"{path.relative_to(REPO)}:{line} {dotted}")
    assert not offenders, "test modules importing test modules (move what they share into a helper module): " + (
        ", ".join(offenders))
