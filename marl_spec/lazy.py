"""Package faces that import their submodules on first use (PEP 562).

A package face re-exports names from its submodules; importing them all up front would make
``import marl_spec.cli`` pay for SciPy, NetworkX and the solvers before ``marl-search -h`` can
print a line. ``lazy_face`` gives a face a module ``__getattr__`` that imports the defining
submodule when a name is first read (and caches it in the face), and a ``__dir__`` that lists
the public names. Subpackages and submodules are reachable as attributes too, as after an eager
import.

A re-exported name may be the name of a submodule too (``search.high_nash_search`` is both a
function and the module defining it). After an eager ``from .high_nash_search import
high_nash_search`` the package attribute is the function, whoever imports the submodule later; the
face keeps it so: when the import system binds such a submodule to the package, the face binds the
re-exported object instead.

Example:
    >>> import json
    >>> from marl_spec.lazy import lazy_face
    >>> getattr_, dir_ = lazy_face("json", {"JSONDecoder": ".decoder"})  # any package works
    >>> getattr_("JSONDecoder") is json.decoder.JSONDecoder
    True
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_face"]


def lazy_face(package: str, where: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the face of ``package``.

    Args:
        package: the package's ``__name__``.
        where: public name → the module that defines it, relative to ``package`` (``".common"``,
            ``"..published"``).

    Returns:
        The two module-level functions; assign them to the face's ``__getattr__`` and ``__dir__``.
    """
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is not None:
            value = getattr(importlib.import_module(module, package), name)
        elif not name.startswith("__"):
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    shadowed = {name for name, module in where.items() if module == f".{name}"}
    if shadowed:
        face = sys.modules[package]
        face.__class__ = type("LazyFace", (_LazyFace,), {"_shadowed": frozenset(shadowed)})
    return __getattr__, __dir__


class _LazyFace(types.ModuleType):
    """A package face whose re-exports of the names in ``_shadowed`` are not replaced by the
    submodules of the same name when those are imported."""

    _shadowed: frozenset[str] = frozenset()

    def __setattr__(self, name: str, value: Any) -> None:
        is_submodule = isinstance(value, types.ModuleType) and value.__name__ == f"{self.__name__}.{name}"
        if is_submodule and name in self._shadowed:
            value = getattr(value, name)
        super().__setattr__(name, value)
