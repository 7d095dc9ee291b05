"""Evaluation of any joint policy: J_i, best responses and ε_min (§6.7).

    J_i(π)   = Pr_{ζ ~ D_π}[ζ₀:H ⊨ φ_i]
    ε_min(π) = max_i  J_i(π₋ᵢ, br_i(π)) − J_i(π)

**Exact** (the project's ground truth, ``marl_spec.exact``), for games with
``transition_distribution``: dynamic programming over (state, policy memory, DFA state of φ_i,
t) with the true model; no simulator step is taken.

**Learned** (the thesis' way): J_i by Monte Carlo, br_i by tabular Q-learning against the
fixed policy (its memory tracked), every step counted by a ``Sampler``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import GameCapabilityError
from .exact import BestResponse, exact_best_response, exact_scores
from .nash.reward_machine import reward_machine
from .spec.ast import Spec
from .types import AgentID
from .validation import check_game_and_specs, check_policy, check_specs_on_state, in_range, positive_int

__all__ = ["BestResponse", "Evaluation", "evaluate", "exact_best_response", "exact_scores", "learned_scores"]


@dataclass
class Evaluation:
    """J_i, best-response values and ε_min of a joint policy."""

    welfare: float
    scores: dict[str, float]
    best_response: dict[str, float]
    epsilon_min: float
    method: str
    samples: int = 0
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}

    @classmethod
    def of(cls, scores: dict[str, float], best_response: dict[str, float], method: str, **extra: Any) -> Evaluation:
        """From J_i and J_i(π₋ᵢ, br_i): welfare = mean J_i, ε_min = max(0, max_i gain_i)."""
        gains = [best_response[a] - scores[a] for a in scores]
        return cls(
            welfare=sum(scores.values()) / len(scores), scores=scores, best_response=best_response,
            epsilon_min=max(0.0, max(gains)), method=method, **extra,
        )


def learned_scores(
    game: Any,
    specs: Mapping[AgentID, Spec],
    policy: Any,
    *,
    episodes: int = 500,
    br_steps: int = 300_000,
    exploration: float = 0.15,
    learning_rate: float = 0.1,
    seed: int | np.random.Generator | None = 0,
) -> Evaluation:
    """J_i by Monte Carlo and br_i by single-agent Q-learning against the fixed policy (§6.7, the thesis' way).

    For each agent i, tabular ε-greedy Q-learning over (t, s, policy memory, q_i) — the policy's
    memory reads the joint action actually played, so deviations trigger its punishments —
    for ``br_steps`` simulator steps (undiscounted, finite horizon, reward from ℛ_i); the greedy
    response is then evaluated by ``episodes`` rollouts. The learned best response is a lower
    bound on the true one, so the learned ε_min tends to underestimate the exact one. Every
    simulator step is counted in ``samples``.

    Raises:
        ValueError: ``episodes`` or ``br_steps`` not positive.
        GameCapabilityError: the game cannot be reset and stepped (or has no horizon).
    """
    from .markov.sampler import Sampler
    from .rng import as_generator

    positive_int("episodes", episodes)
    positive_int("br_steps", br_steps)
    in_range("exploration", exploration, 0.0, 1.0)
    in_range("learning_rate", learning_rate, 0.0, 1.0, low_open=True)
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"evaluation needs the game's horizon H; {type(game).__name__} has no `horizon`")
    check_game_and_specs(game, specs, "learned evaluation")
    check_policy(game, policy, "learned evaluation")
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, require_restore=False, who="learned evaluation")
    agents, sizes = sampler.agents, sampler.action_sizes
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    machines = [reward_machine(specs[a]) for a in agents]
    s0 = sampler.initial_state

    def rollout() -> list[int]:
        """One on-policy episode s₀ … s_H; each agent's RM return (1 iff its spec holds)."""
        s, mem = s0, policy.initial_memory()
        qs = [rm.initial for rm in machines]
        total = [0] * len(machines)
        for t in range(horizon + 1):
            for k, rm in enumerate(machines):
                qs[k], r = rm.step(qs[k], s)
                total[k] += r
            if t == horizon:
                break
            a = tuple(policy.sample(mem, s, t, rng).values())
            s2 = sampler.sample(s, a)
            mem = policy.next_memory(mem, s, a, s2, t)
            s = s2
        return total

    with sampler.phase("evaluation"):
        on_policy = np.array([rollout() for _ in range(episodes)], dtype=float)
    scores = {str(a): float(on_policy[:, i].mean()) for i, a in enumerate(agents)}
    brs: dict[str, float] = {}
    for i, agent in enumerate(agents):
        rm = machines[i]
        q_table: dict[Any, list[float]] = {}
        zeros = [0.0] * sizes[i]
        with sampler.phase("best-response"):
            steps = 0
            while steps < br_steps:
                s, mem, q = s0, policy.initial_memory(), rm.initial
                for t in range(horizon):
                    q_next, r = rm.step(q, s)
                    key = (t, s, mem, q)
                    row = q_table.get(key)
                    if row is None:
                        row = q_table[key] = list(zeros)
                    ai = int(rng.integers(sizes[i])) if rng.random() < exploration else row.index(max(row))
                    joint = list(policy.sample(mem, s, t, rng).values())
                    joint[i] = ai
                    a = tuple(joint)
                    s2 = sampler.sample(s, a)
                    steps += 1
                    mem2 = policy.next_memory(mem, s, a, s2, t)
                    if t == horizon - 1:
                        target = r + rm.reward(q_next, s2)
                    else:
                        nxt = q_table.get((t + 1, s2, mem2, q_next))
                        target = r + (max(nxt) if nxt is not None else 0.0)
                    row[ai] += learning_rate * (target - row[ai])
                    s, mem, q = s2, mem2, q_next
                    if steps >= br_steps:
                        break
        with sampler.phase("evaluation"):
            returns = []
            for _ in range(episodes):
                s, mem, q = s0, policy.initial_memory(), rm.initial
                total = 0
                for t in range(horizon + 1):
                    q_next, r = rm.step(q, s)
                    total += r
                    if t == horizon:
                        break
                    joint = list(policy.sample(mem, s, t, rng).values())
                    row = q_table.get((t, s, mem, q))
                    if row is not None:
                        joint[i] = row.index(max(row))
                    a = tuple(joint)
                    s2 = sampler.sample(s, a)
                    mem = policy.next_memory(mem, s, a, s2, t)
                    s, q = s2, q_next
                returns.append(total)
        brs[str(agent)] = float(np.mean(returns))
    return Evaluation.of(
        scores, brs, "learned",
        samples=int(sampler.steps),
        details={"episodes": int(episodes), "br_steps": int(br_steps), "samples_by_phase": dict(sampler.by_phase)},
    )


def evaluate(
    game: Any,
    specs: Mapping[AgentID, Spec],
    policy: Any,
    *,
    exact: bool | None = None,
    episodes: int = 500,
    br_steps: int = 300_000,
    seed: int | np.random.Generator | None = 0,
) -> Evaluation:
    """Evaluate ``policy``: J_i, best-response values and ε_min = max_i J_i(π₋ᵢ, br_i) − J_i(π).

    Args:
        game: the game (exact evaluation needs its ``transition_distribution``).
        specs: one spec per agent.
        policy: any ``JointPolicy`` (HIGHNASHSEARCH's, NVI's, MAQRM's, your own).
        exact: True = dynamic programming on the true model (``exact_scores``); False = the
            thesis' learned evaluation (``learned_scores``: Monte Carlo and Q-learning best
            responses, ``episodes`` rollouts and ``br_steps`` steps each); None = exact when the
            game has a true model.
        seed: seeds the learned evaluation.

    Raises:
        GameCapabilityError: ``exact=True`` on a game without a true model.
    """
    if exact is not None and not isinstance(exact, bool):
        raise ValueError(f"exact must be True, False or None, got {exact!r}")
    if exact is None:
        exact = callable(getattr(game, "transition_distribution", None))
    if exact:
        return exact_scores(game, specs, policy)
    return learned_scores(game, specs, policy, episodes=episodes, br_steps=br_steps, seed=seed)
