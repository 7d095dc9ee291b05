"""The estimator a ``SearchConfig`` names, chosen once per run."""

from __future__ import annotations

from ..config import SearchConfig, resolved_sample_budget, resolved_samples_per_pair
from .adaptive import AdaptiveEstimation
from .exact import ExactModel
from .fixed import FixedSamples
from .pac import PacSamples
from .stage import Estimator

__all__ = ["estimator_of"]


def estimator_of(config: SearchConfig) -> Estimator:
    """Adaptive estimation with ``config.estimation`` and the resolved ``sample_budget`` (the default
    for planned candidates); a fixed K (the published 2000 for ``candidates="paths"``); the PAC K of
    Alg. 5, line 2 (``"pac"``); the true model for ``model="exact"``."""
    if config.model == "exact":
        return ExactModel()
    k = resolved_samples_per_pair(config)
    if k == "adaptive":
        budget = resolved_sample_budget(config)
        return AdaptiveEstimation(config.estimation, budget if budget is not None else "certify")
    if k == "pac":
        return PacSamples()
    return FixedSamples(int(k))
