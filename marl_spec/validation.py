"""Argument checks shared by every algorithm: one wording for every bad setting.

Each check raises ``ValueError`` naming the argument, the range expected and the value given,
or ``GameCapabilityError`` naming what the game lacks, before any sample is taken.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

from .errors import GameCapabilityError
from .spectrl.ast import Spec
from .types import AgentID

__all__ = ["check_game_and_specs", "in_range", "positive_int"]


def positive_int(name: str, value: Any, *, what: str = "") -> int:
    """``value`` as an int if it is an integer ≥ 1 (booleans refused), else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer{what}, got {value!r}")
    return int(value)


def in_range(name: str, value: Any, low: float, high: float, *, low_open: bool = False) -> float:
    """``value`` as a float if it is a finite number in [low, high] (or (low, high]), else ``ValueError``."""
    ok = (
        isinstance(value, numbers.Real)  # Python and NumPy numbers
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value > low if low_open else value >= low)
        and value <= high
    )
    if not ok:
        raise ValueError(f"{name} must be in {'(' if low_open else '['}{low}, {high}], got {value!r}")
    return float(value)


def check_game_and_specs(game: Any, specs: Mapping[AgentID, Spec], who: str) -> list[AgentID]:
    """The game's agents, after checking that ``specs`` gives exactly one ``Spec`` per agent and
    that the game has what every algorithm needs (``possible_agents`` and a horizon H).

    Args:
        game: the game.
        specs: agent → Spec.
        who: the algorithm's name, for the messages ("HIGHNASHSEARCH", "NVI", ...).

    Raises:
        GameCapabilityError: no ``possible_agents`` or no ``horizon``.
        ValueError: specs not a mapping, unknown or missing agents, or a value that is not a Spec.
    """
    agents = getattr(game, "possible_agents", None)
    if agents is None:
        raise GameCapabilityError(f"{type(game).__name__} has no possible_agents: is it a PettingZoo ParallelEnv?")
    if not isinstance(specs, Mapping):
        raise ValueError(f"specs must map each agent to its Spec, got {type(specs).__name__}")  # noqa: TRY004
    unknown = [a for a in specs if a not in agents]
    missing = [a for a in agents if a not in specs]
    if unknown or missing:
        raise ValueError(
            f"specs must name exactly the game's agents {list(agents)}"
            + (f"; unknown: {unknown}" if unknown else "")
            + (f"; missing: {missing}" if missing else "")
        )
    for agent, spec in specs.items():
        if not isinstance(spec, Spec):
            raise ValueError(f"spec of {agent!r} must be a Spec (use parse_spec), got {type(spec).__name__}")  # noqa: TRY004
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"{who} needs a `horizon` attribute H; {type(game).__name__} has none")
    return list(agents)
