"""The scenario registry: games reach marl_spec only through the ``marl_spec.scenarios`` entry points.

Each entry point loads a catalogue object with ``scenarios() -> [(name, k)]`` and
``scenario(name, k, *, variant=None) -> Scenario`` (a scenario has ``name``, ``k``, ``game``,
``specs``, ``title`` and ``variant``); the built-in one is ``games:catalog``, and a user's own
package adds games the same way. Catalogues may also offer ``renderer(name)``: a factory
``(game, specs, title) -> FrameRenderer`` for ``marl_spec.viz``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GROUP", "load_catalogs", "all_scenarios", "find_catalog", "find_scenario"]

GROUP = "marl_spec.scenarios"
"""The entry-point group catalogues register under (``[project.entry-points."marl_spec.scenarios"]``)."""


def load_catalogs() -> list[Any]:
    """Every scenario catalogue registered under ``GROUP``."""
    from importlib.metadata import entry_points  # not needed before a catalogue is read (`-h`)

    return [ep.load() for ep in entry_points(group=GROUP)]


def all_scenarios() -> list[tuple[str, int]]:
    """Every (game name, spec number) of every catalogue, in catalogue order."""
    return [pair for catalog in load_catalogs() for pair in catalog.scenarios()]


def find_catalog(name: str) -> Any:
    """The first catalogue that has game ``name``.

    Raises:
        ValueError: no catalogue has the game (the message lists the games there are).
    """
    known: set[str] = set()
    for catalog in load_catalogs():
        names = {n for n, _ in catalog.scenarios()}
        if name in names:
            return catalog
        known |= names
    raise ValueError(f"unknown game {name!r}; available: {', '.join(sorted(known)) or '(none)'}")


def find_scenario(name: str, k: int, variant: str | None = None) -> Any:
    """Scenario (name, φk) — in reading ``variant`` if given — from the first catalogue with game ``name``.

    Raises:
        ValueError: no catalogue has the game, or it has no such spec number or variant.
    """
    catalog = find_catalog(name)
    if variant is None:
        return catalog.scenario(name, int(k))
    return catalog.scenario(name, int(k), variant=variant)
