"""The estimation stage of HIGHNASHSEARCH: M̃ (Alg. 5) and its punishment games, behind one protocol.

``stage`` holds the protocol (``Estimator.estimate(context, propose) -> Estimate``); the estimators
are ``adaptive`` (the default: BFS-ESTIMATE in rounds, sampled where the candidate's ε̄ needs it,
with its ``rule``, ``refinements``, ``pooled`` sets and ``rollouts`` bounds), ``fixed`` (one
BFS-ESTIMATE with K per pair: the reproduction), ``pac`` (the K of Alg. 5, line 2) and ``exact``
(the true model); ``choice.estimator_of`` picks one from a ``SearchConfig``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...lazy import lazy_face

if TYPE_CHECKING:
    from .adaptive import AdaptiveEstimation, estimate_adaptively
    from .choice import estimator_of
    from .exact import ExactModel
    from .fixed import FixedSamples
    from .pac import PacSamples
    from .rule import AdaptiveRule
    from .stage import Estimate, Estimator, Proposer, RoundReport

__all__ = [
    "Estimate", "Estimator", "Proposer", "RoundReport", "estimator_of", "AdaptiveEstimation", "AdaptiveRule",
    "estimate_adaptively", "ExactModel", "FixedSamples", "PacSamples",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["Estimate", "Estimator", "Proposer", "RoundReport"], ".stage"),
    **dict.fromkeys(["AdaptiveEstimation", "estimate_adaptively"], ".adaptive"),
    "estimator_of": ".choice",
    "ExactModel": ".exact",
    "FixedSamples": ".fixed",
    "PacSamples": ".pac",
    "AdaptiveRule": ".rule",
})
