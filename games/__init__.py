"""The benchmark games of the thesis' experiments (§6.7.1, Tables 6.1-6.3).

Three games, each a PettingZoo ``ParallelEnv`` with an exact transition model, and their
specification catalogues (definitions: thesis §6.7.1 and Tables 6.1-6.3):

- ``single-lane`` (φ1..φ6), ``intersection`` (φ1..φ5), ``gridworld`` (φ1..φ5).

Example:
    >>> sc = scenario("intersection", 3)
    >>> sc.game.possible_agents
    ['agent_0', 'agent_1', 'agent_2', 'agent_3']
    >>> str(sc.specs["agent_1"])
    'achieve before(1, [0]) ensuring lead(1, [2, 3]) ensuring no_collision'
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from marl_spec.spectrl.ast import Spec
from marl_spec.spectrl.parser import parse_spec

from . import gridworld, intersection, single_lane
from ._base import OwnComponentMoves, TabularParallelEnv, UnknownScenarioError
from .gridworld import GridworldEnv
from .intersection import IntersectionEnv
from .single_lane import SingleLaneEnv

__all__ = [
    "catalog",
    "Scenario",
    "scenario",
    "scenarios",
    "make",
    "GAMES",
    "UnknownScenarioError",
    "TabularParallelEnv",
    "OwnComponentMoves",
    "SingleLaneEnv",
    "IntersectionEnv",
    "GridworldEnv",
]

GAMES: dict[str, ModuleType] = {
    "gridworld": gridworld,
    "intersection": intersection,
    "single-lane": single_lane,
}
"""Game name → its package (with ``make``, ``renderer`` and a ``specs`` catalogue module)."""

_BY_METADATA_NAME: dict[str, ModuleType] = {
    env.metadata["name"]: module
    for env, module in ((GridworldEnv, gridworld), (IntersectionEnv, intersection), (SingleLaneEnv, single_lane))
}
"""The env's ``metadata["name"]`` (what ``marl_spec.viz`` looks renderers up by) → its package."""


@dataclass(frozen=True)
class Scenario:
    """One benchmark: a game with its parameters for φk and every agent's specification.

    Attributes:
        name: the game's name (``"single-lane"``, ``"intersection"``, ``"gridworld"``).
        k: the spec number (φk).
        game: a fresh env configured for φk (start positions, horizon).
        specs: agent name → parsed ``Spec``.
        title: a one-line description.
        text: agent name → the spec in the SPECTRL text syntax.
        variant: which reading of the catalogue (e.g. ``"published"``, ``"prose"``).
    """

    name: str
    k: int
    game: Any = field(compare=False)
    specs: dict[str, Spec]
    title: str
    text: dict[str, str]
    variant: str


_BY_ENV_ID: dict[str, str] = {
    metadata_name.replace("_", "-"): module.__name__.rsplit(".", 1)[-1].replace("_", "-")
    for metadata_name, module in _BY_METADATA_NAME.items()
}
"""An env id (``metadata["name"]`` with ``-`` for ``_``, e.g. ``"single-lane-v0"``) → the game's name."""


def _game_module(name: Any) -> tuple[str, ModuleType]:
    key = name.strip().lower().replace("_", "-") if isinstance(name, str) else name
    key = _BY_ENV_ID.get(key, key)
    if key not in GAMES:
        raise UnknownScenarioError(f"unknown game {name!r}; available: {', '.join(sorted(GAMES))}")
    return key, GAMES[key]


def make(name: str, **kwargs: Any) -> TabularParallelEnv:
    """A bare env of game ``name`` (keyword arguments as for its env class, e.g. ``render_mode="rgb_array"``).

    ``name`` is a game's name (``"single-lane"``) or its env's ``metadata["name"]``
    (``"single_lane_v0"``, also spelt ``"single-lane-v0"``); case and ``_``/``-`` do not matter.

    Example:
        >>> make("single_lane_v0").metadata["name"] == make("Single-Lane").metadata["name"]
        True
    """
    _, module = _game_module(name)
    return module.make(**kwargs)


def scenario(name: str, k: int, *, variant: str | None = None, **env_kwargs: Any) -> Scenario:
    """The benchmark (name, φk): the env configured for φk and every agent's parsed spec.

    Args:
        name: ``"single-lane"``, ``"intersection"`` or ``"gridworld"``.
        k: the spec number.
        variant: the catalogue reading (default: the game's default; see its ``specs`` module).
        **env_kwargs: overrides of the env parameters φk uses (e.g. ``fail_prob``, ``horizon``).

    Raises:
        UnknownScenarioError: (a ``ValueError`` and ``KeyError``) unknown name, number or variant.
    """
    key, module = _game_module(name)
    catalogue = module.specs
    variant = catalogue.DEFAULT_VARIANT if variant is None else variant
    text = catalogue.specs_text(k, variant)
    game = module.make(**{**catalogue.env_kwargs(k), **env_kwargs})
    specs = {agent: parse_spec(spec_text, game.predicates) for agent, spec_text in text.items()}
    return Scenario(key, k, game, specs, catalogue.title(k, variant), text, variant)


def scenarios() -> list[tuple[str, int]]:
    """Every (game name, spec number) of the catalogue (16 in all)."""
    return [(name, k) for name in sorted(GAMES) for k in GAMES[name].specs.SPEC_NUMBERS]


class _Catalog:
    """The built-in scenario catalogue, registered under the ``marl_spec.scenarios`` entry point."""

    def scenarios(self) -> list[tuple[str, int]]:
        return scenarios()

    def scenario(self, name: str, k: int, **kwargs: Any) -> Scenario:
        return scenario(name, k, **kwargs)

    def renderer_names(self) -> list[str]:
        """The ``metadata["name"]`` of every built-in game (each has a renderer)."""
        return sorted(_BY_METADATA_NAME)

    def renderer(self, metadata_name: str) -> Any:
        """The frame-renderer factory of the game whose ``metadata["name"]`` is ``metadata_name``, or None."""
        module = _BY_METADATA_NAME.get(metadata_name)
        return None if module is None else module.renderer()


catalog = _Catalog()
"""What ``marl-search`` loads through the ``marl_spec.scenarios`` entry-point group."""
