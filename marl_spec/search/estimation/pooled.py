"""The factored confidence sets of one adaptive run (``certificate.factored``): its estimation
draws in the order drawn, pooled per agent and factor key, for a game that declares
``FactoredTransitions``."""

from __future__ import annotations

import numpy as np

from ...certificate.confidence import ConfidenceSets
from ...certificate.factored import DrawLog, FactorStreams, factored_confidence_sets
from ...markov.empirical import EmpiricalGame
from ...markov.sampler import Sampler

__all__ = ["PooledSets"]


class PooledSets:
    """The sets of every pair of a model, from the draws ``log`` holds so far.

    Args:
        sampler: the run's sampler (its game declares ``FactoredTransitions``); one seed is drawn
            from a child of its generator, for the sets' tie-breaks.
        log: the sampler's draw log (``Sampler.log_draws``), opened before the first draw.
        p: the failure probability the sets get.
    """

    def __init__(self, sampler: Sampler, log: DrawLog, p: float) -> None:
        self.game, self.log, self.p = sampler.game, log, p
        self.streams = FactorStreams(sampler.game)
        self.seed = int(sampler.rng.spawn(1)[0].integers(2**31 - 1))

    def sets(self, model: EmpiricalGame) -> ConfidenceSets:
        """The sets of every pair of ``model`` from the draws so far."""
        self.streams.update(self.log)
        return factored_confidence_sets(model, self.streams, self.game, self.p, seed=self.seed)

    def projected(self, model: EmpiricalGame, totals: dict[int, int], layout: ConfidenceSets) -> ConfidenceSets:
        """A forecast: the sets as if pair f had ``totals[f]`` draws, the new ones with its frequencies,
        on the cells of ``layout`` (the sets the robust problem it is read through was built on)."""
        extra = []
        for f, total in sorted(totals.items()):
            s, a = divmod(f, model.num_joint_actions)
            cnt = model.counts[s][a]
            n_new = int(total) - int(cnt.sum())
            if n_new <= 0:
                continue
            share = np.round(cnt / max(int(cnt.sum()), 1) * n_new).astype(np.int64)
            succ = {model.states[x]: int(c) for x, c in zip(model.next_states[s][a].tolist(), share.tolist()) if c}
            extra.append((model.states[s], model.joint_actions[a], succ))
        self.streams.update(self.log)
        return factored_confidence_sets(model, self.streams, self.game, self.p, seed=self.seed, extra=extra, layout=layout)
