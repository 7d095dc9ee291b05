"""The Single Lane specification catalogue (Table 6.1, §6.7).

Two readings are offered:

- ``"published"`` (default): the formulas that produced Table 6.1, so our numbers compare with it;
- ``"prose"``: the thesis prose where it differs from the published formula —
  φ2 agent 0 ``achieve reached(1) & not_reached(0)`` (agent 1 arrives first and agent 0 has
  not yet); φ4 agents 0/1 ``achieve reached(i) & not_reached(other)`` (the *first* arrival
  wins); φ5 and φ6 agent 0 ``(achieve at_mid(0) & before_mid(1)) ; achieve reached(0)``
  (agent 0 must also arrive); φ6 agent 2 ``achieve reached(2) & not_reached(0)`` (agent 2
  before agent 0). Everything else is as published.
"""

from __future__ import annotations

from typing import Any

from .._base import UnknownScenarioError, agent_names

__all__ = ["SPEC_NUMBERS", "VARIANTS", "DEFAULT_VARIANT", "TITLES", "specs_text", "env_kwargs", "title"]

SPEC_NUMBERS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
VARIANTS: tuple[str, ...] = ("published", "prose")
DEFAULT_VARIANT = "published"

_REACH_2 = "achieve reached(2)"
_PHASE5_0 = "(achieve at_mid(0) ensuring before_mid(1)) ; achieve at_mid(1)"
_PHASE5_1 = "(achieve reached(1) ensuring not_reached(0)) ; achieve reached(0)"

_PUBLISHED: dict[int, tuple[str, ...]] = {
    1: ("achieve reached(0)", "achieve reached(1)", _REACH_2),
    2: ("achieve reached(1) ensuring not_reached(0)", "achieve reached(1)", _REACH_2),
    3: ("(achieve reached(1) ensuring not_reached(0)) ; achieve reached(0)", "achieve reached(1)", _REACH_2),
    4: (
        "(achieve reached(1) ensuring not_reached(0)) ; achieve reached(0)",
        "(achieve reached(0) ensuring not_reached(1)) ; achieve reached(1)",
        _REACH_2,
    ),
    5: (_PHASE5_0, _PHASE5_1, _REACH_2),
    6: (_PHASE5_0, _PHASE5_1, "(achieve reached(0) ensuring not_reached(2)) ; achieve reached(2)"),
}

_PROSE_MID_0 = "(achieve at_mid(0) & before_mid(1)) ; achieve reached(0)"
_PROSE_OVERRIDES: dict[int, dict[int, str]] = {
    2: {0: "achieve reached(1) & not_reached(0)"},
    4: {0: "achieve reached(0) & not_reached(1)", 1: "achieve reached(1) & not_reached(0)"},
    5: {0: _PROSE_MID_0},
    6: {0: _PROSE_MID_0, 2: "achieve reached(2) & not_reached(0)"},
}

TITLES: dict[int, str] = {
    1: "all agents reach the final state",
    2: "agent 1 before agent 0; agent 2 reaches",
    3: "agent 1 before agent 0; all reach",
    4: "agents 0 and 1 race, only one wins; agent 2 reaches",
    5: "0 at the mid-point before 1; 1 at the destination before 0; all reach",
    6: "0 at the mid-point before 1; 1 and 2 at the destination before 0; all reach",
}


def _check(k: Any, variant: str) -> None:
    if isinstance(k, bool) or k not in SPEC_NUMBERS:
        raise UnknownScenarioError(f"single-lane has specs {SPEC_NUMBERS[0]}..{SPEC_NUMBERS[-1]}, not {k!r}")
    if variant not in VARIANTS:
        raise UnknownScenarioError(f"unknown single-lane variant {variant!r}; available: {', '.join(VARIANTS)}")


def specs_text(k: int, variant: str = DEFAULT_VARIANT) -> dict[str, str]:
    """φk of every agent in the SPECTRL text syntax, keyed by agent name."""
    _check(k, variant)
    texts = list(_PUBLISHED[k])
    if variant == "prose":
        for i, text in _PROSE_OVERRIDES.get(k, {}).items():
            texts[i] = text
    return dict(zip(agent_names(len(texts)), texts))


def env_kwargs(k: int) -> dict[str, Any]:
    """The env keyword arguments of φk (Single Lane uses the defaults for every spec)."""
    _check(k, DEFAULT_VARIANT)
    return {}


def title(k: int, variant: str = DEFAULT_VARIANT) -> str:
    """A one-line description of φk."""
    _check(k, variant)
    return f"Single Lane φ{k}: {TITLES[k]} ({variant} formulas)"
