"""The published numbers of §6.7: every setting behind the thesis' experiments and its figures.

One module for the harness (``bench``), the tables and the plots: MAQRM's step budget and NVI's
K per game and spec (the tables "MAQRM step budget" and "NVI K" of §6.7.2), and the thesis'
Tables 6.1-6.3. HIGHNASHSEARCH's per-game Q-learning budget is the game's own
``default_edge_steps`` (``markov.protocols.GameDefaults``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["ALGORITHMS", "DEFAULT_ALGORITHMS", "MAQRM_STEPS", "NVI_SAMPLES", "default_settings", "ThesisFigure", "THESIS_FIGURES"]

DEFAULT_ALGORITHMS: tuple[str, ...] = ("high-nash", "high-nash-planned", "nvi", "maqrm")
"""The algorithms ``marl-search bench`` runs unless told otherwise."""

ALGORITHMS: tuple[str, ...] = DEFAULT_ALGORITHMS + ("high-nash-exact",)
"""Algorithm names as the harness, the CLI and the result files spell them (also the plotting order).
``high-nash`` is HIGHNASHSEARCH with path candidates (the thesis' algorithm); ``high-nash-planned``
the same search with planned candidates (``search.planner``), which the thesis does not have;
``high-nash-exact`` plans and verifies them on the true model (``model="exact"``, no samples): the
best a planned plan reaches on each scenario, the reference for the sampled rows."""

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
        return {"candidates": "paths"}
    if algorithm == "high-nash-planned":
        return {"candidates": "planned"}
    if algorithm == "high-nash-exact":
        return {"candidates": "planned", "model": "exact"}
    if algorithm == "nvi":
        k_nvi = NVI_SAMPLES.get(game, {}).get(k)
        return {} if k_nvi is None else {"samples_per_pair": k_nvi}
    if algorithm == "maqrm":
        steps = MAQRM_STEPS.get(game, {}).get(k)
        return {} if steps is None else {"steps": steps}
    raise ValueError(f"unknown algorithm {algorithm!r}; choose from {', '.join(ALGORITHMS)}")


@dataclass(frozen=True)
class ThesisFigure:
    """One cell of Tables 6.1-6.3: welfare (± std where given), ε_min, runs terminated of 10,
    samples in millions."""

    welfare: float
    epsilon_min: float
    runs_terminated: int
    samples_millions: float
    welfare_std: float | None = None


def _t(welfare: float, eps: float, runs: int, samples: float, std: float | None = None) -> ThesisFigure:
    return ThesisFigure(welfare, eps, runs, samples, std)


THESIS_FIGURES: dict[str, dict[int, dict[str, ThesisFigure | None]]] = {
    "single-lane": {
        1: {"high-nash": _t(1.00, 0.00, 10, 3.02), "nvi": _t(1.00, 0.00, 10, 5.00), "maqrm": _t(1.00, 0.01, 10, 4.00)},
        2: {"high-nash": _t(1.00, 0.00, 10, 3.01), "nvi": _t(1.00, 0.00, 10, 5.00), "maqrm": _t(0.66, 0.99, 10, 4.00)},
        3: {"high-nash": _t(1.00, 0.00, 10, 3.50), "nvi": _t(1.00, 0.00, 8, 5.00), "maqrm": _t(0.81, 0.56, 10, 4.00)},
        4: {"high-nash": _t(0.67, 0.00, 10, 3.03), "nvi": _t(0.33, 0.00, 10, 5.00), "maqrm": _t(0.63, 0.57, 10, 4.00)},
        5: {"high-nash": _t(1.00, 0.00, 10, 3.60), "nvi": _t(0.33, 0.00, 10, 5.00), "maqrm": _t(0.62, 0.47, 10, 4.00)},
        6: {"high-nash": _t(1.00, 0.00, 10, 3.68), "nvi": _t(0.00, 0.00, 10, 5.00), "maqrm": _t(0.44, 0.55, 10, 4.00)},
    },
    "intersection": {
        1: {"high-nash": _t(0.33, 0.00, 10, 1.78), "nvi": _t(0.32, 0.00, 10, 1.92), "maqrm": _t(0.18, 0.51, 10, 2.00)},
        2: {"high-nash": _t(0.55, 0.01, 10, 11.53, 0.10), "nvi": _t(0.04, 0.02, 10, 12.60), "maqrm": _t(0.12, 0.20, 10, 15.00)},
        3: {"high-nash": _t(0.49, 0.00, 10, 11.26), "nvi": _t(0.45, 0.00, 10, 12.60), "maqrm": _t(0.11, 0.22, 10, 15.00)},
        4: {"high-nash": _t(0.90, 0.00, 10, 2.16, 0.15), "nvi": _t(0.98, 0.00, 4, 2.18), "maqrm": _t(0.23, 0.39, 10, 2.00)},
        5: {"high-nash": _t(0.58, 0.00, 10, 62.17), "nvi": _t(0.05, 0.01, 7, 80.64), "maqrm": None},
    },
    "gridworld": {
        1: {"high-nash": _t(0.95, 0.00, 10, 18.86), "nvi": _t(1.00, 0.00, 10, 22.40), "maqrm": None},
        2: {"high-nash": _t(0.99, 0.00, 10, 29.74), "nvi": _t(1.00, 0.00, 8, 38.40), "maqrm": None},
        3: {"high-nash": _t(0.98, 0.00, 10, 48.40), "nvi": _t(1.00, 0.00, 4, 57.60), "maqrm": None},
        4: {"high-nash": _t(0.94, 0.00, 10, 65.91), "nvi": _t(0.94, 0.00, 7, 92.80), "maqrm": None},
        5: {"high-nash": _t(0.86, 0.00, 10, 87.05), "nvi": _t(0.13, 0.00, 10, 128.00), "maqrm": None},
    },
}
"""The thesis' Tables 6.1-6.3 (§6.7.3): game → φk → algorithm → figure; None = timeout."""
