"""The Gridworld specification catalogue (Table 6.3, §6.7).

Variants:

- ``"corrected"`` (default): agent 1's second choice in φ2..φ5 is ``at(1, (0, 3))``;
- ``"published"``: reproduces the published typo ``at(0, (0, 3))`` (agent 0's predicate) there.

The horizon depends on the spec: H = 20, 20, 30, 40, 45 for φ1..φ5 (``env_kwargs(k)``);
the published NVI baseline used H = 20 for all of them.
"""

from __future__ import annotations

from typing import Any

from .._base import UnknownScenarioError

__all__ = ["SPEC_NUMBERS", "VARIANTS", "DEFAULT_VARIANT", "HORIZONS", "TITLES", "specs_text", "env_kwargs", "title"]

SPEC_NUMBERS: tuple[int, ...] = (1, 2, 3, 4, 5)
VARIANTS: tuple[str, ...] = ("corrected", "published")
DEFAULT_VARIANT = "corrected"
HORIZONS: dict[int, int] = {1: 20, 2: 20, 3: 30, 4: 40, 5: 45}

TITLES: dict[int, str] = {
    1: "swap corners",
    2: "reach one of the other corners",
    3: "another corner, then swap",
    4: "another corner, swap, then back home",
    5: "another corner, swap, back home, then swap again",
}

_HOME = {0: "(0, 0)", 1: "(3, 3)"}
_AWAY = {0: "(3, 3)", 1: "(0, 0)"}


def _check(k: Any, variant: str) -> None:
    if isinstance(k, bool) or k not in SPEC_NUMBERS:
        raise UnknownScenarioError(f"gridworld has specs {SPEC_NUMBERS[0]}..{SPEC_NUMBERS[-1]}, not {k!r}")
    if variant not in VARIANTS:
        raise UnknownScenarioError(f"unknown gridworld variant {variant!r}; available: {', '.join(VARIANTS)}")


def _agent_text(i: int, k: int, variant: str) -> str:
    def reach(cell: str) -> str:
        return f"(achieve at({i}, {cell}) ensuring safe)"

    if k == 1:
        return f"achieve at({i}, {_AWAY[i]}) ensuring safe"
    second = 0 if (i == 1 and variant == "published") else i
    text = f"(achieve at({i}, (3, 0)) or achieve at({second}, (0, 3))) ensuring safe"
    phases = [_AWAY[i], _HOME[i], _AWAY[i]][: k - 2]
    for cell in phases:
        text = f"{text} ; {reach(cell)}"
    return text


def specs_text(k: int, variant: str = DEFAULT_VARIANT) -> dict[str, str]:
    """φk of both agents in the SPECTRL text syntax, keyed by agent name."""
    _check(k, variant)
    return {f"agent_{i}": _agent_text(i, k, variant) for i in (0, 1)}


def env_kwargs(k: int) -> dict[str, Any]:
    """The env keyword arguments of φk: ``{"horizon": H}``."""
    _check(k, DEFAULT_VARIANT)
    return {"horizon": HORIZONS[k]}


def title(k: int, variant: str = DEFAULT_VARIANT) -> str:
    """A one-line description of φk."""
    _check(k, variant)
    return f"Gridworld φ{k}: {TITLES[k]} ({variant} formulas)"
