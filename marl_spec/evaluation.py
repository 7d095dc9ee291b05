"""Evaluation of any joint policy: J_i, best responses and ε_min (§6.7).

    J_i(π)   = Pr_{ζ ~ D_π}[ζ₀:H ⊨ φ_i]
    ε_min(π) = max_i  J_i(π₋ᵢ, br_i(π)) − J_i(π)

**Exact** (the project's ground truth), for games with ``transition_distribution``: dynamic
programming over (state, policy memory, DFA state of φ_i, t) with the true model. The
best response of i maximizes over i's action at every node while the others draw from the
marginal of the policy's joint action distribution; the policy's memory reads the actual
joint action, so deviations trigger its punishments exactly as in play.

No sampler is involved and no simulator step is taken: this reads the true model, which
algorithms never do.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import GameCapabilityError
from .markov.sampler import joint_actions_of
from .nash.reward_machine import RewardMachine, reward_machine
from .spec.ast import Spec
from .types import AgentID, EnvState

__all__ = ["Evaluation", "evaluate", "exact_scores"]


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


Node = tuple[EnvState, Hashable, int]


def _exact_agent(game: Any, agents: list[AgentID], sizes: tuple[int, ...], rm: RewardMachine, i: int, policy: Any, horizon: int) -> tuple[float, float]:
    """(J_i(π), J_i(π₋ᵢ, br_i(π))) by DP over (s, memory, q_i, t)."""
    s0 = game.initial_state if hasattr(game, "initial_state") else game.snapshot()
    labels: dict[EnvState, int] = {}

    def label(s: EnvState) -> int:
        lab = labels.get(s)
        if lab is None:
            lab = labels[s] = rm.label(s)
        return lab

    dist_cache: dict[tuple[EnvState, tuple[int, ...]], Mapping[EnvState, float]] = {}

    def model(s: EnvState, a: tuple[int, ...]) -> Mapping[EnvState, float]:
        key = (s, a)
        d = dist_cache.get(key)
        if d is None:
            d = dist_cache[key] = game.transition_distribution(s, a)
        return d

    # forward: reachable nodes per t under every action of i and the policy's support for the others
    layers: list[dict[Node, None]] = [{(s0, policy.initial_memory(), rm.initial): None}]
    # per node: list over a_i of list of (prob, next node); and the on-policy list
    br_edges: list[dict[Node, list[list[tuple[float, Node]]]]] = []
    on_edges: list[dict[Node, list[tuple[float, Node]]]] = []
    for t in range(horizon):
        nxt: dict[Node, None] = {}
        br_t: dict[Node, list[list[tuple[float, Node]]]] = {}
        on_t: dict[Node, list[tuple[float, Node]]] = {}
        for node in layers[t]:
            s, mem, q = node
            q2 = int(rm.table[q, label(s)])
            dist = policy.action_distribution(mem, s, t)
            others: dict[tuple[int, ...], float] = {}
            for a, pa in dist.items():
                rest = a[:i] + a[i + 1 :]
                others[rest] = others.get(rest, 0.0) + pa
            per_action = []
            for ai in range(sizes[i]):
                out: list[tuple[float, Node]] = []
                for rest, pr in others.items():
                    joint = rest[:i] + (ai,) + rest[i:]
                    for s2, ps in model(s, joint).items():
                        n2 = (s2, policy.next_memory(mem, s, joint, s2, t), q2)
                        nxt[n2] = None
                        out.append((pr * ps, n2))
                per_action.append(out)
            br_t[node] = per_action
            on: list[tuple[float, Node]] = []
            for a, pa in dist.items():
                for s2, ps in model(s, a).items():
                    n2 = (s2, policy.next_memory(mem, s, a, s2, t), q2)
                    nxt[n2] = None
                    on.append((pa * ps, n2))
            on_t[node] = on
        br_edges.append(br_t)
        on_edges.append(on_t)
        layers.append(nxt)
    v_on = {n: float(rm.reward_table[n[2], label(n[0])]) for n in layers[horizon]}
    v_br = dict(v_on)
    for t in range(horizon - 1, -1, -1):
        new_on, new_br = {}, {}
        for node in layers[t]:
            r = float(rm.reward_table[node[2], label(node[0])])
            new_on[node] = r + sum(p * v_on[n2] for p, n2 in on_edges[t][node])
            new_br[node] = r + max(sum(p * v_br[n2] for p, n2 in out) for out in br_edges[t][node])
        v_on, v_br = new_on, new_br
    root = next(iter(layers[0]))
    return v_on[root], v_br[root]


def exact_scores(game: Any, specs: Mapping[AgentID, Spec], policy: Any, *, horizon: int | None = None) -> Evaluation:
    """Exact J_i, best-response values and ε_min with the game's true model."""
    if not callable(getattr(game, "transition_distribution", None)):
        raise GameCapabilityError(
            f"exact evaluation needs transition_distribution(state, joint_action) (the true model); "
            f"{type(game).__name__} has none — use exact=False"
        )
    agents, sizes = joint_actions_of(game)
    horizon = int(game.horizon if horizon is None else horizon)
    scores, brs = {}, {}
    for i, agent in enumerate(agents):
        j, br = _exact_agent(game, agents, sizes, reward_machine(specs[agent]), i, policy, horizon)
        scores[str(agent)], brs[str(agent)] = j, br
    gains = [brs[a] - scores[a] for a in scores]
    return Evaluation(
        welfare=sum(scores.values()) / len(scores),
        scores=scores,
        best_response=brs,
        epsilon_min=max(0.0, max(gains)),
        method="exact",
    )


def evaluate(
    game: Any, specs: Mapping[AgentID, Spec], policy: Any, *, exact: bool | None = None, episodes: int = 500, seed: int = 0
) -> Evaluation:
    """Evaluate ``policy``: exact when the game has a true model (``exact=None``) or when asked."""
    if exact is None:
        exact = callable(getattr(game, "transition_distribution", None))
    if exact:
        return exact_scores(game, specs, policy)
    raise NotImplementedError(
        "learned evaluation (Monte-Carlo J_i and Q-learning best responses) is not available yet; "
        "use exact=True on a game with transition_distribution"
    )
