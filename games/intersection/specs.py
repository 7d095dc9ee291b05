"""The Intersection specification catalogue (Table 6.2, §6.7).

Every spec is ``... ensuring no_collision``; the cars (and so the number of agents) differ
per spec and are given by ``env_kwargs(k)``. Agents: NS cars first, then EW cars.
There is a single variant, ``"published"``.
"""

from __future__ import annotations

from typing import Any

from .._base import UnknownScenarioError, agent_names

__all__ = ["SPEC_NUMBERS", "VARIANTS", "DEFAULT_VARIANT", "TITLES", "specs_text", "env_kwargs", "title"]

SPEC_NUMBERS: tuple[int, ...] = (1, 2, 3, 4, 5)
VARIANTS: tuple[str, ...] = ("published",)
DEFAULT_VARIANT = "published"

_CARS: dict[int, dict[str, tuple[int, ...]]] = {
    1: {"ns_starts": (3, 3), "ew_starts": (2,)},
    2: {"ns_starts": (2,), "ew_starts": (2, 4, 4)},
    3: {"ns_starts": (2,), "ew_starts": (2, 4, 4)},
    4: {"ns_starts": (3, 3), "ew_starts": (3,)},
    5: {"ns_starts": (2, 3), "ew_starts": (2, 3, 4)},
}

_GOALS: dict[int, tuple[str, ...]] = {
    1: ("achieve before(0, [2])", "achieve before(1, [2])", "achieve before(2, [0, 1])"),
    2: (
        "achieve before(0, [2, 3])",
        "achieve before(1, [0])",
        "achieve before(2, [0])",
        "achieve before(3, [0])",
    ),
    3: (
        "achieve before(0, [2, 3])",
        "(achieve before(1, [0]) ensuring lead(1, [2, 3]))",
        "achieve before(2, [0])",
        "achieve before(3, [0])",
    ),
    4: ("achieve before(0, [1, 2])", "achieve crossed(1)", "achieve before(2, [1])"),
    5: (
        "achieve before(0, [2, 3, 4])",
        "achieve before(1, [2, 3, 4])",
        "achieve before(2, [0, 1])",
        "achieve before(3, [0, 1])",
        "achieve before(4, [0, 1])",
    ),
}

TITLES: dict[int, str] = {
    1: "two NS cars and one EW car; each wants to cross before the other road",
    2: "one NS car (black) against three EW cars (blue, green, orange)",
    3: "as φ2, with the blue car keeping a gap ahead of green and orange (the example of §6.1)",
    4: "two NS cars and one EW car; car 1 only wants to cross",
    5: "two NS cars against three EW cars",
}


def _check(k: Any, variant: str) -> None:
    if isinstance(k, bool) or k not in SPEC_NUMBERS:
        raise UnknownScenarioError(f"intersection has specs {SPEC_NUMBERS[0]}..{SPEC_NUMBERS[-1]}, not {k!r}")
    if variant not in VARIANTS:
        raise UnknownScenarioError(f"unknown intersection variant {variant!r}; available: {', '.join(VARIANTS)}")


def specs_text(k: int, variant: str = DEFAULT_VARIANT) -> dict[str, str]:
    """φk of every car in the SPECTRL text syntax, keyed by agent name."""
    _check(k, variant)
    goals = _GOALS[k]
    return {agent: f"{goal} ensuring no_collision" for agent, goal in zip(agent_names(len(goals)), goals)}


def env_kwargs(k: int) -> dict[str, Any]:
    """The cars of φk: ``{"ns_starts": ..., "ew_starts": ...}``."""
    _check(k, DEFAULT_VARIANT)
    return dict(_CARS[k])


def title(k: int, variant: str = DEFAULT_VARIANT) -> str:
    """A one-line description of φk."""
    _check(k, variant)
    return f"Intersection φ{k}: {TITLES[k]}"
