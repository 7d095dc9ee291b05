"""Test doubles shared by the test modules: what every small hand-written game repeats."""

from __future__ import annotations

from typing import Any

import numpy as np


class ResetToInitial:
    """``reset`` of a small test game: reseed ``np_random`` when a seed is given, go back to
    ``initial_state``; every agent observes the state itself; no infos."""

    initial_state: Any
    agents: list[str]

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = self.initial_state
        return {a: self.state for a in self.agents}, {a: {} for a in self.agents}
