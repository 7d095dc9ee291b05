"""The marl_spec exception hierarchy: one class per kind of failure a user can act on."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "MarlSpecError",
    "SpecError",
    "SpecSyntaxError",
    "UnknownPredicateError",
    "PredicateArgumentError",
    "GameCapabilityError",
    "GameModelError",
    "PolicyFormatError",
    "EstimationError",
    "StateBudgetExceeded",
    "SolverError",
    "DependencyNotInstalled",
]


class MarlSpecError(Exception):
    """Base class of every error raised by marl_spec."""


class SpecError(MarlSpecError, ValueError):
    """An ill-formed specification or an ill-used predicate."""


class SpecSyntaxError(SpecError):
    """The spec text does not parse: carries the line, column, offending token and what was expected."""

    def __init__(self, text: str, line: int, column: int, token: str, expected: str) -> None:
        self.text = text
        self.line = line
        self.column = column
        self.token = token
        self.expected = expected
        lines = text.split("\n")
        src_line = lines[line - 1] if 0 < line <= len(lines) else ""
        src_line, caret_at = _window(src_line, column - 1)
        shown = "end of input" if not token else repr(token if len(token) <= _TOKEN_SHOWN else token[:_TOKEN_SHOWN] + "…")
        super().__init__(
            f"line {line}, column {column}: expected {expected}, found {shown}\n  {src_line}\n  {' ' * caret_at}^"
        )


_TOKEN_SHOWN = 40
_WINDOW = 72


def _window(src_line: str, index: int) -> tuple[str, int]:
    """At most ``_WINDOW`` characters of ``src_line`` around ``index``, and the caret's offset in them
    (so a message about a huge spec stays a few lines long)."""
    if len(src_line) <= _WINDOW:
        return src_line, index
    start = max(0, min(index - _WINDOW // 2, len(src_line) - _WINDOW))
    piece = src_line[start : start + _WINDOW]
    prefix = "…" if start > 0 else ""
    suffix = "…" if start + _WINDOW < len(src_line) else ""
    return prefix + piece + suffix, index - start + len(prefix)


class UnknownPredicateError(SpecError):
    """A predicate name is not in the game's registry; lists the names that are."""

    def __init__(self, name: str, known: Iterable[str], line: int | None = None, column: int | None = None) -> None:
        self.name = name
        self.known = sorted(known)
        self.line = line
        self.column = column
        where = f"line {line}, column {column}: " if line is not None else ""
        shown = repr(name) if len(name) <= 80 else f"{name[:60]!r}… ({len(name)} characters)"
        super().__init__(
            f"{where}unknown predicate {shown}; known predicates: {', '.join(self.known) or '(none)'}"
        )


class PredicateArgumentError(SpecError):
    """A predicate got the wrong number or kind of arguments (e.g. an unknown agent)."""


class GameCapabilityError(MarlSpecError, TypeError):
    """The game lacks a capability the algorithm needs (the message names it)."""


class GameModelError(MarlSpecError, ValueError):
    """A game's true model is broken (e.g. a ``transition_distribution`` that does not sum to 1)."""


class PolicyFormatError(MarlSpecError, ValueError):
    """A policy's JSON is malformed, of another format version, or altered; ``path`` is the JSON
    path of the offending entry (e.g. ``policy.punishments[1][7]``)."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(message)


class EstimationError(MarlSpecError):
    """The estimated model cannot answer a query (e.g. a reachable state has no samples)."""


class StateBudgetExceeded(EstimationError):
    """BFS-ESTIMATE discovered more states than its ``max_states`` bound allows."""


class SolverError(MarlSpecError):
    """A linear program or equilibrium solver failed (carries the solver's status)."""


class DependencyNotInstalled(MarlSpecError, ImportError):
    """An optional dependency is missing; the message gives the pip command."""
