"""Seed handling: the only place a seed becomes a numpy Generator."""

from __future__ import annotations

import numpy as np

__all__ = ["as_generator", "spawn", "child_seed"]


def as_generator(seed: int | np.random.Generator | None) -> np.random.Generator:
    """Turn ``seed`` (int, Generator or None) into a ``numpy.random.Generator``."""
    if isinstance(seed, np.random.Generator):
        return seed
    from .validation import check_seed

    check_seed(seed)
    return np.random.default_rng(seed)


def spawn(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """``n`` independent child generators of ``rng``."""
    return list(rng.spawn(n))


def child_seed(rng: np.random.Generator) -> int:
    """An int seed drawn from ``rng`` (for ``env.reset(seed=...)``)."""
    return int(rng.integers(2**31 - 1))
