"""BFS-ESTIMATE once with a fixed K per pair (Alg. 5): the reproduction's estimation (K = 2000, §6.7)."""

from __future__ import annotations

from dataclasses import dataclass

from ...markov.empirical import EmpiricalGame
from ...markov.estimate import bfs_estimate, heldout_split
from ..candidates import CandidateContext
from .stage import Estimate, Proposer, solve_punishment

__all__ = ["FixedSamples", "estimate_with"]


def estimate_with(context: CandidateContext, samples_per_pair: int) -> EmpiricalGame:
    """BFS-ESTIMATE with K = ``samples_per_pair`` draws per (state, joint action); when the run
    certifies, ``heldout_split(K)`` of each pair's draws fix the cells of its confidence set and the
    rest are held out (``bfs_estimate(split=…)``)."""
    config = context.config
    split = heldout_split(samples_per_pair) if config.certify else 0
    return bfs_estimate(
        context.sampler, samples_per_pair=samples_per_pair, horizon=context.horizon, max_states=config.max_states,
        split=split,
    )


@dataclass(frozen=True)
class FixedSamples:
    """K draws of every (state, joint action) BFS-ESTIMATE reaches, in one pass.

    Attributes:
        samples_per_pair: K.
    """

    samples_per_pair: int

    def estimate(self, context: CandidateContext, propose: Proposer) -> Estimate:
        """M̃ with K draws per pair and its punishment games (``propose`` is not asked)."""
        with context.sampler.phase("estimation"):
            model = estimate_with(context, self.samples_per_pair)
        return Estimate(solve_punishment(context, model), self.samples_per_pair)
