"""BFS-ESTIMATE with the K of Alg. 5, line 2: the thesis' PAC sample size, refused beyond a budget.

K depends on |S| (unknown before the first BFS), so a probe BFS-ESTIMATE with ``PROBE_SAMPLES``
draws per pair counts the states first; |M| is the largest memory bound of the candidates known
before the model, |Q| the largest reward machine. For any real game K is astronomically large
(about 1.4·10¹⁶ for Intersection φ1), so the run is refused unless K · |S̃| · |A| is within
``SearchConfig.max_pac_samples``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...markov.estimate import bfs_estimate, pac_samples_per_pair
from ..candidates import CandidateContext
from .fixed import estimate_with
from .stage import Estimate, Proposer, solve_punishment

__all__ = ["PacSamples", "PROBE_SAMPLES"]

PROBE_SAMPLES = 64
"""Draws per pair of the probe BFS-ESTIMATE that counts |S̃| for line 2."""


@dataclass(frozen=True)
class PacSamples:
    """K of Alg. 5, line 2, for the run's δ and p."""

    def estimate(self, context: CandidateContext, propose: Proposer) -> Estimate:
        """The probe, then M̃ with the PAC K per pair, and its punishment games.

        Raises:
            ValueError: the PAC K would take more than ``config.max_pac_samples`` simulator steps.
        """
        config, sampler = context.config, context.sampler
        with sampler.phase("estimation"):
            probe = bfs_estimate(sampler, samples_per_pair=PROBE_SAMPLES, horizon=context.horizon,
                                 max_states=config.max_states)
            k = pac_samples_per_pair(
                delta=config.delta, p=config.p, num_states=probe.num_states, memory_states=propose.memory_states,
                rm_states=max(rm.size for rm in context.machines), horizon=context.horizon,
                joint_actions=probe.num_joint_actions,
            )
            total = float(k) * probe.num_states * probe.num_joint_actions
            if total > config.max_pac_samples:
                raise ValueError(
                    f'samples_per_pair="pac" needs K = {k:.3g} samples per (state, joint action), '
                    f"{total:.3g} simulator steps for |S̃|={probe.num_states}, |A|={probe.num_joint_actions}; "
                    f"that exceeds max_pac_samples={config.max_pac_samples:.3g}. Use an integer K (the result "
                    "reports the δ it certifies) or raise max_pac_samples"
                )
            model = estimate_with(context, int(k))
        return Estimate(solve_punishment(context, model), int(k))
