"""Shared fixtures: small predicate registries over integer states for spec-level tests."""

from __future__ import annotations

import numpy as np
import pytest

from marl_spec.spectrl.predicates import PredicateFactory

NUM_STATES = 5


def table_registry(tables: dict[str, list[float]]) -> dict[str, PredicateFactory]:
    """A registry of 0-ary predicates p(s) = tables[p][s] over states 0..len-1."""
    registry = {}
    for name, values in tables.items():
        vals = list(values)
        registry[name] = PredicateFactory(name, (), lambda vals=vals: (lambda s: vals[s]))
    return registry


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
