"""The published per-scenario settings of §6.7 (../shared/benchmarks.md), as the harness' defaults.

HIGHNASHSEARCH takes its per-game Q-learning budget from the game (``default_edge_steps``);
the baselines' budgets differ per specification and live here.
"""

from __future__ import annotations

from typing import Any

__all__ = ["ALGORITHMS", "MAQRM_STEPS", "NVI_SAMPLES", "default_settings"]

ALGORITHMS = ("high-nash", "nvi", "maqrm")
"""Algorithm names as the harness, the CLI and the result files spell them."""

MAQRM_STEPS: dict[str, dict[int, int]] = {
    "intersection": {1: 2_000_000, 2: 15_000_000, 3: 15_000_000, 4: 2_200_000, 5: 60_000_000},
    "single-lane": {k: 4_000_000 for k in range(1, 7)},
    "gridworld": {1: 11_500_000, 2: 18_000_000, 3: 21_000_000, 4: 30_000_000, 5: 30_000_000},
}
"""MAQRM step budget N per game and spec (Table "MAQRM step budget")."""

NVI_SAMPLES: dict[str, dict[int, int]] = {
    "intersection": {1: 5000, 2: 3500, 3: 3500, 4: 4250, 5: 3500},
    "single-lane": {k: 5000 for k in range(1, 7)},
    "gridworld": {1: 3500, 2: 5500, 3: 6000, 4: 9000, 5: 14500},
}
"""NVI's BFS-ESTIMATE K per game and spec (Table "NVI K")."""


def default_settings(game: str, k: int, algorithm: str) -> dict[str, Any]:
    """The keyword arguments the harness passes to ``algorithm`` for (game, φk) by default."""
    if algorithm == "high-nash":
        return {}
    if algorithm == "nvi":
        k_nvi = NVI_SAMPLES.get(game, {}).get(k)
        return {} if k_nvi is None else {"samples_per_pair": k_nvi}
    if algorithm == "maqrm":
        steps = MAQRM_STEPS.get(game, {}).get(k)
        return {} if steps is None else {"steps": steps}
    raise ValueError(f"unknown algorithm {algorithm!r}; choose from {', '.join(ALGORITHMS)}")
