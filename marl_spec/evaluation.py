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

import math
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import GameCapabilityError
from .markov.sampler import joint_actions_of
from .nash.reward_machine import RewardMachine, reward_machine
from .spec.ast import Spec
from .types import AgentID, EnvState

__all__ = ["Evaluation", "evaluate", "exact_scores", "learned_scores"]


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


def _memo_label(rm: RewardMachine) -> Any:
    """``rm.label`` memoized per state (labels are evaluated once per distinct state)."""
    labels: dict[EnvState, int] = {}

    def label(s: EnvState) -> int:
        lab = labels.get(s)
        if lab is None:
            lab = labels[s] = rm.label(s)
        return lab

    return label


def _exact_agent(
    game: Any, agents: list[AgentID], sizes: tuple[int, ...], rm: RewardMachine, i: int, policy: Any, horizon: int,
    caches: dict[str, Any],
) -> tuple[float, float]:
    """(J_i(π), J_i(π₋ᵢ, br_i(π))) by DP over (s, memory, q_i, t)."""
    s0 = _initial_state(game)
    label = _memo_label(rm)

    dist_cache: dict[tuple[EnvState, tuple[int, ...]], Mapping[EnvState, float]] = caches.setdefault("model", {})

    def model(s: EnvState, a: tuple[int, ...]) -> Mapping[EnvState, float]:
        key = (s, a)
        d = dist_cache.get(key)
        if d is None:
            d = dist_cache[key] = game.transition_distribution(s, a)
        return d

    # forward: reachable nodes per t under every action of i and the policy's support for the others.
    # The policy is a deterministic function of its arguments, so its answers are memoized (the
    # same (memory, s, a, s') recurs for every q_i and every deviation branch).
    layers: list[dict[Node, None]] = [{(s0, policy.initial_memory(), rm.initial): None}]
    mem_cache = caches.setdefault("memory", {})
    act_cache = caches.setdefault("actions", {})

    timeless = bool(getattr(policy, "memory_ignores_time", False))

    def successors(mem: Hashable, s: EnvState, joint: tuple[int, ...], t: int) -> list[tuple[float, EnvState, Hashable]]:
        key = (mem, s, joint) if timeless else (mem, s, joint, t)
        out = mem_cache.get(key)
        if out is None:
            out = [(ps, s2, policy.next_memory(mem, s, joint, s2, t)) for s2, ps in model(s, joint).items()]
            mem_cache[key] = out
        return out

    def actions(mem: Hashable, s: EnvState, t: int) -> tuple[Mapping[tuple[int, ...], float], dict[tuple[int, ...], float]]:
        """π's joint-action distribution and its marginal over the others (cached)."""
        akey = (mem, s, t, i)
        cached = act_cache.get(akey)
        if cached is None:
            dist = policy.action_distribution(mem, s, t)
            others: dict[tuple[int, ...], float] = {}
            for a, pa in dist.items():
                rest = a[:i] + a[i + 1 :]
                others[rest] = others.get(rest, 0.0) + pa
            cached = act_cache[akey] = (dist, others)
        return cached

    # Two passes, so that no successor list is stored per node (memory stays at the size of the
    # layers and of the policy caches): forward, the reachable nodes per t under every action of
    # i (π's support for the others; π's own joint actions are among them); backward, the values.
    for t in range(horizon):
        nxt: dict[Node, None] = {}
        for node in layers[t]:
            s, mem, q = node
            q2 = int(rm.table[q, label(s)])
            _, others = actions(mem, s, t)
            for ai in range(sizes[i]):
                for rest in others:
                    for _, s2, m2 in successors(mem, s, rest[:i] + (ai,) + rest[i:], t):
                        nxt[(s2, m2, q2)] = None
        layers.append(nxt)
    v_on = {n: float(rm.reward_table[n[2], label(n[0])]) for n in layers[horizon]}
    v_br = dict(v_on)
    for t in range(horizon - 1, -1, -1):
        new_on, new_br = {}, {}
        for node in layers[t]:
            s, mem, q = node
            q2 = int(rm.table[q, label(s)])
            r = float(rm.reward_table[q, label(s)])
            dist, others = actions(mem, s, t)
            on = 0.0
            for a, pa in dist.items():
                on += pa * sum(ps * v_on[(s2, m2, q2)] for ps, s2, m2 in successors(mem, s, a, t))
            best = -math.inf
            for ai in range(sizes[i]):
                val = 0.0
                for rest, pr in others.items():
                    val += pr * sum(ps * v_br[(s2, m2, q2)] for ps, s2, m2 in successors(mem, s, rest[:i] + (ai,) + rest[i:], t))
                if val > best:
                    best = val
            new_on[node] = r + on
            new_br[node] = r + best
        v_on, v_br = new_on, new_br
        layers[t + 1] = {}  # no longer needed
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
    caches: dict[str, Any] = {}
    for i, agent in enumerate(agents):
        j, br = _exact_agent(game, agents, sizes, reward_machine(specs[agent]), i, policy, horizon, caches)
        scores[str(agent)], brs[str(agent)] = j, br
    gains = [brs[a] - scores[a] for a in scores]
    return Evaluation(
        welfare=sum(scores.values()) / len(scores),
        scores=scores,
        best_response=brs,
        epsilon_min=max(0.0, max(gains)),
        method="exact",
    )


def _initial_state(game: Any) -> EnvState:
    """s₀: the game's ``initial_state`` or, failing that, the snapshot after a reset."""
    s0 = getattr(game, "initial_state", None)
    if s0 is not None:
        return s0
    game.reset()
    return game.snapshot()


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

    for name, value in (("episodes", episodes), ("br_steps", br_steps)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"evaluation needs the game's horizon H; {type(game).__name__} has no `horizon`")
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, require_restore=False, who="learned evaluation")
    agents, sizes = sampler.agents, sampler.action_sizes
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
    gains = [brs[a] - scores[a] for a in scores]
    return Evaluation(
        welfare=sum(scores.values()) / len(scores),
        scores=scores,
        best_response=brs,
        epsilon_min=max(0.0, max(gains)),
        method="learned",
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
    if exact is None:
        exact = callable(getattr(game, "transition_distribution", None))
    if exact:
        return exact_scores(game, specs, policy)
    return learned_scores(game, specs, policy, episodes=episodes, br_steps=br_steps, seed=seed)


# --- exact best-response *actions* (used by ``marl_spec.viz`` to replay a deviation) ---------


@dataclass
class BestResponse:
    """The exact best response br_i(π) of one agent, as action values per DP node.

    A node is ``(t, state, memory, q)``: the step t, the state s_t, the policy's memory
    having read s₀ … s_t, and q the agent's reward-machine state having read s₀ … s_{t−1}
    (the same nodes as ``exact_scores``). ``q_values[node][a]`` is the probability that φ_i
    ends up satisfied when the agent plays ``a`` at the node and best-responds afterwards
    while the others keep drawing from the policy (whose memory sees the deviation).

    Attributes:
        agent: the deviating agent.
        index: its position in the joint action.
        value: J_i(π₋ᵢ, br_i(π)) from the initial node (equals ``exact_scores``' best_response).
        machine: the agent's reward machine (to track q along a rollout).
        q_values: node → one value per action of the agent.
    """

    agent: str
    index: int
    value: float
    machine: RewardMachine
    q_values: dict[tuple[int, EnvState, Hashable, int], tuple[float, ...]]

    def action(self, t: int, state: EnvState, memory: Hashable, q: int, *, prefer: int | None = None,
               exclude: int | None = None, tolerance: float = 1e-12) -> int:
        """A best action at a node: ``prefer`` if it attains the maximum, else the smallest maximizer.

        With ``exclude``, the best action other than ``exclude`` (a forced deviation).

        Raises:
            KeyError: the node was not reachable (in the forward pass) under any deviation.
        """
        values = self.q_values[(t, state, memory, q)]
        candidates = [a for a in range(len(values)) if a != exclude] or list(range(len(values)))
        best = max(values[a] for a in candidates)
        if prefer is not None and prefer in candidates and values[prefer] >= best - tolerance:
            return prefer
        return next(a for a in candidates if values[a] >= best - tolerance)


def exact_best_response(game: Any, spec: Spec, policy: Any, agent: AgentID, *, horizon: int | None = None) -> BestResponse:
    """br_i(π) with the game's true model: the action values behind ``exact_scores``' best response.

    The recurrence is the one of ``exact_scores`` (finite-horizon DP over (s, memory, q_i, t)):

        Q_t(n, a_i) = δ_r(q, s) + Σ_{a₋ᵢ} π₋ᵢ(a₋ᵢ | n) Σ_{s'} P(s' | s, (a_i, a₋ᵢ)) V_{t+1}(n')
        V_t(n)      = max_{a_i} Q_t(n, a_i),   V_H(n) = δ_r(q, s_H)

    Args:
        game: a game with ``transition_distribution`` (and ``initial_state`` or ``snapshot``).
        spec: the agent's specification φ_i.
        policy: a ``JointPolicy``.
        agent: the deviating agent.
        horizon: H (default ``game.horizon``).

    Raises:
        GameCapabilityError: the game has no true model.
        ValueError: ``agent`` is not one of the game's agents.
    """
    if not callable(getattr(game, "transition_distribution", None)):
        raise GameCapabilityError(
            f"exact best responses need transition_distribution(state, joint_action); {type(game).__name__} has none"
        )
    agents, sizes = joint_actions_of(game)
    if agent not in agents:
        raise ValueError(f"unknown agent {agent!r}; agents are {list(agents)}")
    i = list(agents).index(agent)
    rm = reward_machine(spec)
    horizon = int(game.horizon if horizon is None else horizon)
    s0 = _initial_state(game)
    label = _memo_label(rm)

    layers: list[dict[Node, None]] = [{(s0, policy.initial_memory(), rm.initial): None}]
    edges: list[dict[Node, list[list[tuple[float, Node]]]]] = []
    for t in range(horizon):
        nxt: dict[Node, None] = {}
        per_node: dict[Node, list[list[tuple[float, Node]]]] = {}
        for node in layers[t]:
            s, mem, q = node
            q2 = int(rm.table[q, label(s)])
            others: dict[tuple[int, ...], float] = {}
            for a, pa in policy.action_distribution(mem, s, t).items():
                rest = tuple(a[:i]) + tuple(a[i + 1 :])
                others[rest] = others.get(rest, 0.0) + pa
            per_action = []
            for ai in range(sizes[i]):
                out: list[tuple[float, Node]] = []
                for rest, pr in others.items():
                    joint = rest[:i] + (ai,) + rest[i:]
                    for s2, ps in game.transition_distribution(s, joint).items():
                        n2 = (s2, policy.next_memory(mem, s, joint, s2, t), q2)
                        nxt[n2] = None
                        out.append((pr * ps, n2))
                per_action.append(out)
            per_node[node] = per_action
        edges.append(per_node)
        layers.append(nxt)
    values = {n: float(rm.reward_table[n[2], label(n[0])]) for n in layers[horizon]}
    q_values: dict[tuple[int, EnvState, Hashable, int], tuple[float, ...]] = {}
    for t in range(horizon - 1, -1, -1):
        new_values = {}
        for node in layers[t]:
            r = float(rm.reward_table[node[2], label(node[0])])
            qs = tuple(r + sum(p * values[n2] for p, n2 in out) for out in edges[t][node])
            q_values[(t, node[0], node[1], node[2])] = qs
            new_values[node] = max(qs)
        values = new_values
    root = next(iter(layers[0]))
    return BestResponse(str(agent), i, values[root], rm, q_values)


__all__ += ["BestResponse", "exact_best_response"]
