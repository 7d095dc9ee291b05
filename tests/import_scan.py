"""What a module imports, read from its syntax tree (shared by the import-graph and import-rules tests)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path


def package_of(name: str, path: Path) -> str:
    """The package relative imports of module ``name`` (file ``path``) resolve against."""
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def imported(package: str, tree: ast.AST, skip: frozenset[int] = frozenset()) -> Iterator[tuple[int, str, str]]:
    """(line, module path, imported name or "") of every import in ``tree`` (nodes whose id is in
    ``skip`` left out), relative ones resolved against ``package``."""
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ""
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                yield node.lineno, target, alias.name
