"""PRIORITIZEDENUMERATION (Alg. 4, §6.4).

For every set B of active agents (∅ included): build 𝒢_B, walk its vertices in
topological order, learn one cooperative edge policy per outgoing edge from the average
of the reach distributions of the incoming edges (η_ū₀ = the initial state), record each
edge's success probability and reach distribution, compose path policies for every path
from ū₀ to a final vertex, estimate each one's welfare by Monte Carlo, and rank them in a
max-heap. Edge policies are learned once per edge and shared by all paths through it;
vertices no incoming edge ever reached get no outgoing policies (paths through them
cannot start).

``PathCandidates`` is this algorithm as a candidate source of HIGHNASHSEARCH
(``search.candidates``): it runs before BFS-ESTIMATE, with the run's generator.
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass

import numpy as np

from ..graph.abstract import AbstractGraph
from ..graph.product import ProductGraph, ProductVertex, product_graph
from ..learning.policies import EdgePolicy, PathPolicy
from ..learning.qlearning import QLearningConfig, learn_edge_policy, reach_distribution
from ..markov.sampler import Sampler
from ..spectrl.reward_machine import JointLabeller, RewardMachine
from ..types import AgentID, EnvState, JointActionTuple
from .candidates import Candidate, CandidateContext

__all__ = ["PathCandidate", "PathCandidates", "prioritized_enumeration", "estimate_welfare"]

logger = logging.getLogger(__name__)


@dataclass
class PathCandidate:
    """A path policy π_ρ with its Monte-Carlo welfare estimate (an entry of the max-heap)."""

    active: tuple[AgentID, ...]
    path: list[ProductVertex]
    policy: PathPolicy
    welfare: float
    scores: dict[AgentID, float]
    edge_success: list[float]
    rank: int = -1

    def label(self) -> str:
        """``B={...} path=u->v->...``, a readable name for logs."""
        b = "{" + ",".join(str(a) for a in self.active) + "}"
        return f"B={b} path={'->'.join(str(v) for v in self.path)}"

    def candidate(self) -> Candidate:
        """This path policy as a HIGHNASHSEARCH candidate (source ``"path"``)."""
        return Candidate(
            source=PathCandidates.name, rank=self.rank, policy=self.policy, welfare=self.welfare,
            scores=self.scores, memory_bound=len(self.path),
            record={
                "active": list(self.active),
                "path": [list(v) for v in self.path],
                "welfare_mc": self.welfare,
                "scores_mc": dict(self.scores),
                "edge_success": self.edge_success,
            },
        )


class PathCandidates:
    """PRIORITIZEDENUMERATION (Alg. 4) as a candidate source: path policies, before BFS-ESTIMATE."""

    name = "path"
    needs_model = False

    def candidates(self, context: CandidateContext) -> list[Candidate]:
        """Every path policy of every 𝒢_B, best Monte-Carlo welfare first."""
        found = prioritized_enumeration(
            context.sampler, context.graphs, dict(zip(context.agents, context.machines)),
            horizon=context.horizon, config=context.config.qlearning, welfare_rollouts=context.config.rollouts,
            default_action=context.default_action, rng=context.rng, on_progress=context.on_progress,
        )
        return [c.candidate() for c in found]


def _average_distribution(dists: list[list[EnvState]], size: int, rng: np.random.Generator) -> list[EnvState]:
    """AverageDistribution: a sample of the uniform mixture of the incoming reach distributions."""
    if len(dists) == 1:
        return list(dists[0])
    which = rng.integers(0, len(dists), size=size)
    return [dists[w][int(rng.integers(0, len(dists[w])))] for w in which]


def estimate_welfare(
    sampler: Sampler,
    policy: PathPolicy,
    rms: Mapping[AgentID, RewardMachine],
    *,
    horizon: int,
    rollouts: int,
    labeller: JointLabeller,
) -> dict[AgentID, float]:
    """EstimatePolicyWelfare: J_i(π) by Monte Carlo over ``rollouts`` runs s₀ … s_H (``labeller``:
    the machines of ``rms``, in that order, with the labels read so far)."""
    agents = list(rms)
    machines = labeller.machines
    wins = [0] * len(agents)
    joint_actions = sampler.joint_actions
    # π_ρ and the machines are deterministic: their steps are memoized over the rollouts (the
    # simulator is still called once per step, in the same order, so the draws are the same)
    rm_step: dict[tuple[tuple[int, ...], EnvState], tuple[int, ...]] = {}
    act: dict[tuple[Hashable, EnvState], tuple[Hashable, JointActionTuple]] = {}
    adv: dict[tuple[Hashable, EnvState, EnvState], Hashable] = {}
    for _ in range(rollouts):
        s = sampler.reset()
        mem = policy.initial_memory()
        qs = tuple(rm.initial for rm in machines)
        for t in range(horizon + 1):
            key = (qs, s)
            qs2 = rm_step.get(key)
            if qs2 is None:
                qs2 = rm_step[key] = labeller.advance(qs, s)
            qs = qs2
            if t == horizon:
                break
            played = act.get((mem, s))
            if played is None:
                read = policy.read_first(mem, s)
                played = act[(mem, s)] = (read, joint_actions[policy.action_index(read, s)])
            mem = played[0]
            s2 = sampler.sample(s, played[1])
            step = (mem, s, s2)
            nxt = adv.get(step)
            if nxt is None:
                nxt = adv[step] = policy.advance(mem, s, s2)
            mem = nxt
            s = s2
        for k, (rm, q) in enumerate(zip(machines, qs)):
            wins[k] += rm.is_accepting(q)
    return {a: w / rollouts for a, w in zip(agents, wins)}


def prioritized_enumeration(
    sampler: Sampler,
    graphs: Mapping[AgentID, AbstractGraph],
    rms: Mapping[AgentID, RewardMachine],
    *,
    horizon: int,
    config: QLearningConfig,
    welfare_rollouts: int,
    default_action: int,
    rng: np.random.Generator,
    on_progress: Callable[[str, int, int], None] | None = None,
) -> list[PathCandidate]:
    """Path-policy candidates, best estimated welfare first (Alg. 4 + the max-heap), ranks 0, 1, …

    Steps are counted by the sampler under the phases "enumeration" (Q-learning and
    edge-success rollouts) and "evaluation" (welfare rollouts).
    """
    agents = list(graphs)
    subsets = [tuple(c) for r in range(len(agents), -1, -1) for c in itertools.combinations(agents, r)]
    heap: list[tuple[float, int, PathCandidate]] = []
    labeller = JointLabeller([rms[a] for a in agents])
    counter = itertools.count()
    for b_index, active in enumerate(subsets):
        sampler.report("enumeration", b_index, len(subsets))
        pg = product_graph(graphs, active=active)
        with sampler.phase("enumeration"):
            edge_policies = _learn_product(sampler, pg, config=config, default_action=default_action, rng=rng)
        num_paths = pg.count_paths()
        for k, path in enumerate(pg.paths(), 1):
            sampler.report("paths", k, num_paths)
            edges = list(zip(path, path[1:]))
            if any(e not in edge_policies for e in edges):
                continue
            policy = PathPolicy(
                sampler.agents,
                sampler.joint_actions,
                path,
                [pg.monitor(e) for e in edges],
                [edge_policies[e] for e in edges],
                default=default_action,
                active=active,
                feature_cache=[edge_policies[e].feature_cache for e in edges],
            )
            with sampler.phase("evaluation"):
                scores = estimate_welfare(
                    sampler, policy, rms, horizon=horizon, rollouts=welfare_rollouts, labeller=labeller
                )
            welfare = float(np.mean(list(scores.values())))
            cand = PathCandidate(active, list(path), policy, welfare, scores, [edge_policies[e].success for e in edges])
            heapq.heappush(heap, (-welfare, next(counter), cand))
        if on_progress is not None:
            on_progress("enumeration", b_index + 1, len(subsets))
        logger.debug("B=%s: %d edges learned, heap size %d", active, len(edge_policies), len(heap))
    ranked = []
    while heap:
        _, _, cand = heapq.heappop(heap)
        cand.rank = len(ranked)
        ranked.append(cand)
    return ranked


def _learn_product(
    sampler: Sampler, pg: ProductGraph, *, config: QLearningConfig, default_action: int, rng: np.random.Generator
) -> dict[tuple[ProductVertex, ProductVertex], EdgePolicy]:
    """Lines 5-16 of Alg. 4 for one product graph: edge policies in topological order."""
    gamma: dict[ProductVertex, list[list[EnvState]]] = {v: [] for v in pg.graph.nodes}
    gamma[pg.initial].append([sampler.initial_state])
    policies: dict[tuple[ProductVertex, ProductVertex], EdgePolicy] = {}
    for u in pg.topological_order():
        if not gamma[u]:
            continue
        eta = _average_distribution(gamma[u], max(config.rollouts, 1), rng)
        for v in sorted(pg.graph.successors(u)):
            monitor = pg.monitor((u, v))
            cache: dict[EnvState, int] = {}
            policy = learn_edge_policy(
                sampler, monitor, eta, config=config, default=default_action, rng=rng, feature_cache=cache
            )
            success, reached = reach_distribution(
                sampler, monitor, policy, eta, rollouts=config.rollouts, cap=config.episode_cap, rng=rng,
                feature_cache=cache,
            )
            policy.success = success
            policy.feature_cache = cache
            policies[(u, v)] = policy
            sampler.report("edges", len(policies), pg.graph.number_of_edges())
            if reached:
                gamma[v].append(reached)
    return policies

