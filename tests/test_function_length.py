"""Functions stay short: none in marl_spec/ or games/ is longer than ``LIMIT`` lines.

A function's length is counted from its ``def`` line to its last line (docstring and comments
included, decorators not); nested functions and methods count on their own, and their lines count
in the function around them too. The functions already longer are listed in ``KNOWN`` with their
length: the test fails when one grows, and when one is cut to the limit or goes (remove its entry),
so the list only shrinks.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FOLDERS = ("marl_spec", "games")
LIMIT = 80
"""The most lines a function may have."""

KNOWN: dict[str, int] = {
    "marl_spec/viz/graphs.py::draw_graph": 180,
    "marl_spec/baselines/maqrm.py::maqrm": 167,
    "marl_spec/baselines/nvi.py::nash_value_iteration": 133,
    "marl_spec/viz/replay.py::rollout": 84,
}
"""Functions still to be cut into named steps (file::qualified name → their length today)."""


def function_lengths(tree: ast.AST, prefix: str = "") -> Iterator[tuple[str, int]]:
    """(qualified name, lines) of every function in ``tree``, methods and nested functions included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert node.end_lineno is not None
            yield prefix + node.name, node.end_lineno - node.lineno + 1
            yield from function_lengths(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from function_lengths(node, f"{prefix}{node.name}.")
        else:
            yield from function_lengths(node, prefix)


def _long_functions() -> dict[str, int]:
    found = {}
    for folder in FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for name, lines in function_lengths(tree):
                if lines > LIMIT:
                    found[f"{path.relative_to(REPO).as_posix()}::{name}"] = lines
    return found


def test_no_function_is_longer_than_the_limit() -> None:
    found = _long_functions()
    new = {f: n for f, n in found.items() if f not in KNOWN}
    assert not new, f"functions over {LIMIT} lines (cut them into named steps): " + "; ".join(
        f"{f} ({n} lines)" for f, n in sorted(new.items()))
    grown = {f: (KNOWN[f], n) for f, n in found.items() if f in KNOWN and n > KNOWN[f]}
    assert not grown, "listed long functions grew (cut them instead): " + "; ".join(
        f"{f} {old} → {n} lines" for f, (old, n) in sorted(grown.items()))
    stale = sorted(set(KNOWN) - set(found))
    assert not stale, f"no longer over {LIMIT} lines (or gone): remove from KNOWN: {stale}"


@pytest.mark.parametrize(("source", "expected"), [
    ("def f():\n    return 1\n", {"f": 2}),
    ("class A:\n    @property\n    def g(self):\n        '''doc'''\n\n        return 2\n", {"A.g": 4}),
    ("def f():\n    def inner():\n        pass\n    return inner\n", {"f": 4, "f.inner": 2}),
    ("if True:\n    async def h():\n        pass\n", {"h": 2}),
])
def test_the_count_on_examples(source: str, expected: dict[str, int]) -> None:
    assert dict(function_lengths(ast.parse(source))) == expected
