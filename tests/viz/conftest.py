"""Fixtures of the viz tests: one small HIGHNASHSEARCH result on Intersection φ1 (about a second)."""

from __future__ import annotations

from typing import Any

import pytest

import games
from marl_spec.run_result import run_record
from marl_spec.search import high_nash_search

SMALL = dict(edge_steps=3000, rollouts=100, samples_per_pair=200, candidates="paths")


@pytest.fixture(scope="session")
def intersection_result() -> dict[str, Any]:
    """A result JSON (as a dict, the record `marl-search run` writes) with its policy."""
    sc = games.scenario("intersection", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0, **SMALL)
    assert result.found
    return run_record(result, game=sc.name, spec=sc.k, variant=sc.variant, seed=0, settings=SMALL, include_policy=True)


@pytest.fixture(autouse=True)
def _no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every viz test runs as on a machine without a screen."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
