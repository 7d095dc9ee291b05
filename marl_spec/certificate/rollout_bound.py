"""L_j from fresh rollouts: a lower confidence bound on J_j(π) that no model error enters.

The robust DP (``robust_dp``) bounds J_j(π) from below by taking, at every step of π's run, the
worst distribution in each pair's confidence set: its looseness adds up along the run, so L_j can
sit far below J_j long after the deviation side U_j is tight. But J_j(π) is the probability of an
event of π's own run in the real game, and π ⋈ τ is fixed once the search has chosen it. So N
fresh rollouts of π in the simulator, nobody deviating (τ is then never played), give N i.i.d.
Bernoulli(J_j(π)) outcomes per agent, and the one-sided Clopper-Pearson bound

    L^roll_j = Beta⁻¹(α; c_j, N − c_j + 1),   c_j = the rollouts that satisfy φ_j,

has Pr[L^roll_j > J_j(π)] ≤ α, whatever the samples that chose π (the rollouts are drawn after it).
Its width shrinks like sqrt(J_j (1 − J_j) log(1/α) / N), and to zero near J_j = 1, where most
agents of a high-welfare plan sit: there it certifies agent j at once (U_j ≤ 1), and the rounds of
adaptive estimation sample only for the agents whose deviation bound still binds.

Every rollout step is a simulator step and is counted by the sampler. A rollout stops early once
every agent's reward machine is decided (every run read from its state accepts, or none does:
``robust_dp.value_bounds_of_machine``): the rest of the episode cannot change any outcome.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..markov.sampler import Sampler
from ..policy import JointPolicy
from ..spectrl.reward_machine import RewardMachine
from ..types import EnvState, JointActionTuple
from .confidence import clopper_pearson
from .robust_dp import value_bounds_of_machine

__all__ = ["RolloutBound", "rollout_bound"]


@dataclass(frozen=True)
class RolloutBound:
    """What ``rollout_bound`` measured.

    Attributes:
        lower: per agent, L^roll_j: Pr[L^roll_j > J_j(π)] ≤ ``alpha``.
        successes: per agent, the rollouts that satisfied φ_j.
        rollouts: N.
        samples: the simulator steps the rollouts took.
        alpha: the failure probability of each agent's bound.
    """

    lower: tuple[float, ...]
    successes: tuple[int, ...]
    rollouts: int
    samples: int
    alpha: float


_Key = tuple[EnvState, Hashable, tuple[int, ...]]


def rollout_bound(
    sampler: Sampler, policy: JointPolicy, machines: Sequence[RewardMachine], *, horizon: int, rollouts: int,
    alpha: float, rng: np.random.Generator,
) -> RolloutBound:
    """N = ``rollouts`` episodes of ``policy`` from s₀ in the real game, and L^roll_j per agent.

    The episodes are simulated together: those in the same (state, memory, reward-machine states)
    at step t are one group, whose joint actions are split by one multinomial draw over π's
    distribution and whose successors come from one ``sampler.sample_counts`` call per joint action.

    Args:
        sampler: the run's counting sampler (the steps count in its current phase).
        policy: the joint policy, fixed before any of these draws (π ⋈ τ).
        machines: ℛ_j per agent, in the sampler's agent order.
        horizon: H.
        rollouts: N ≥ 1.
        alpha: each agent's failure probability, 0 < α < 1.
        rng: the generator the policy's action draws come from.
    """
    decided = [_decided(rm) for rm in machines]
    start = sampler.steps
    groups: dict[_Key, int] = {(sampler.initial_state, policy.initial_memory(), tuple(rm.initial for rm in machines)): rollouts}
    successes = np.zeros(len(machines), dtype=np.int64)
    for t in range(horizon + 1):
        nxt: dict[_Key, int] = {}
        for (state, memory, qs), count in groups.items():
            read = tuple(rm.transition(q, state) for rm, q in zip(machines, qs))
            outcome = [d[q] for d, q in zip(decided, read)]
            if t == horizon or all(o is not None for o in outcome):
                final = [rm.is_accepting(q) for rm, q in zip(machines, read)] if t == horizon else outcome
                successes += count * np.asarray(final, dtype=np.int64)
                continue
            for joint, n in _split(policy.action_distribution(memory, state, t), count, rng):
                for succ, k in sampler.sample_counts(state, joint, n).items():
                    key = (succ, policy.next_memory(memory, state, joint, succ, t), read)
                    nxt[key] = nxt.get(key, 0) + k
        groups = nxt
    counts = np.asarray(successes, dtype=np.int64)
    n = np.full(len(counts), rollouts, dtype=np.int64)
    lower, _ = clopper_pearson(counts, n, np.full(len(counts), alpha))
    return RolloutBound(tuple(float(x) for x in lower), tuple(int(c) for c in counts), int(rollouts),
                        int(sampler.steps - start), float(alpha))


def _decided(rm: RewardMachine) -> list[bool | None]:
    """Per RM state q (after reading s_t, t < H): whether every run read from q accepts (True),
    none does (False), or that is still open (None)."""
    lo, hi = value_bounds_of_machine(rm)
    return [bool(lo[q]) if lo[q] == hi[q] else None for q in range(rm.num_states)]


def _split(dist: Any, count: int, rng: np.random.Generator) -> list[tuple[JointActionTuple, int]]:
    """``count`` episodes over the joint actions of ``dist`` (one multinomial draw; none for a point mass)."""
    items = [(tuple(int(x) for x in a), float(p)) for a, p in dict(dist).items() if p > 0]
    if len(items) == 1:
        return [(items[0][0], count)]
    probs = np.asarray([p for _, p in items])
    draws = rng.multinomial(count, probs / probs.sum())
    return [(a, int(k)) for (a, _), k in zip(items, draws) if k]
