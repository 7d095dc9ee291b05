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
import numpy.typing as npt

from ..graph.abstract import AbstractGraph
from ..graph.product import ProductGraph, ProductVertex, product_graph
from ..learning.policies import EdgePolicy, PathPolicy
from ..learning.qlearning import QLearningConfig, learn_edge_policy, reach_distribution
from ..learning.vectorized import PairTable
from ..markov.sampler import Sampler
from ..spectrl.reward_machine import JointLabeller, RewardMachine
from ..types import AgentID, EnvState
from .candidates import Candidate, CandidateContext

__all__ = ["PathCandidate", "PathCandidates", "prioritized_enumeration", "estimate_welfare", "WelfareRollouts", "JointMachines"]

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


class JointMachines:
    """ℛ₁ … ℛ_n read on state ids: joint machine states (q₁ … q_n) interned as ids (0 = the
    initial one), (joint id, state id) → joint id after reading the state tabulated once per pair
    (``PairTable``), and which machines accept in each joint state.

    Args:
        labeller: the machines, in agent order, with their labels per state.
        state_of: the state of a state id (``Sampler.state_of``).
    """

    def __init__(self, labeller: JointLabeller, state_of: Callable[[int], EnvState]) -> None:
        self.labeller = labeller
        self.states: list[tuple[int, ...]] = [tuple(rm.initial for rm in labeller.machines)]
        self._ids = {self.states[0]: 0}
        self.step = PairTable(self._advance)
        """``step(joint ids, state ids)``: the joint ids after reading the states."""
        self._state_of = state_of

    def _advance(self, qids: npt.NDArray[np.int64], sids: npt.NDArray[np.int64]) -> list[int]:
        out = []
        for q, s in zip(qids.tolist(), sids.tolist()):
            qs = self.labeller.advance(self.states[q], self._state_of(s))
            qid = self._ids.get(qs)
            if qid is None:
                qid = self._ids[qs] = len(self.states)
                self.states.append(qs)
            out.append(qid)
        return out

    def accepting(self, qids: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """(len(qids), n): whether machine i accepts in joint state qids[k]."""
        flags = np.array([[rm.is_accepting(q) for rm, q in zip(self.labeller.machines, qs)] for qs in self.states], dtype=bool)
        return flags[qids]


class WelfareRollouts:
    """EstimatePolicyWelfare (Alg. 4): J_i(π_ρ) by Monte Carlo over ``rollouts`` runs s₀ … s_H.

    The runs advance in lockstep on the sampler's vectorized simulator (``Sampler.sample_batch``,
    ``rollouts`` steps counted per batch step, H batch steps per policy). π_ρ and the machines are
    deterministic, so their steps are tables over ids filled the first time a pair is seen:
    (memory, s_t) → a_t and (memory, s_{t+1}) → memory for the policy (one table pair per policy),
    (q₁ … q_n, s_t) → (q₁' … q_n') for the machines (``JointMachines``, shared by every policy
    this object estimates). Each run is the same process as one played alone; only the order of
    the simulator's draws differs (one batch of ``rollouts`` draws per time step).

    Args:
        sampler: the counting sampler.
        labeller: the machines of the agents whose J_i are estimated, in that order.
        horizon: H.
        rollouts: runs per estimate.
    """

    def __init__(self, sampler: Sampler, labeller: JointLabeller, *, horizon: int, rollouts: int) -> None:
        self.sampler = sampler
        self.machines = JointMachines(labeller, sampler.state_of)
        self.horizon = horizon
        self.rollouts = rollouts

    def __call__(self, policy: PathPolicy) -> list[float]:
        """Ĵ_i(π_ρ) per machine, in the labeller's order."""
        sampler, state_of = self.sampler, self.sampler.state_of
        start = sampler.reset()
        memories = [policy.read_first(policy.initial_memory(), start)]
        ids = {memories[0]: 0}

        def memory_id(memory: Hashable) -> int:
            mid = ids.get(memory)
            if mid is None:
                mid = ids[memory] = len(memories)
                memories.append(memory)
            return mid

        act = PairTable(lambda m, s: [policy.action_index(memories[i], state_of(j)) for i, j in zip(m.tolist(), s.tolist())])
        read = PairTable(lambda m, s: [memory_id(policy.read_next(memories[i], state_of(j))) for i, j in zip(m.tolist(), s.tolist())])
        sid = np.full(self.rollouts, sampler.index(start), dtype=np.int64)
        mid = np.zeros(self.rollouts, dtype=np.int64)
        qid = np.zeros(self.rollouts, dtype=np.int64)
        for t in range(self.horizon + 1):
            qid = self.machines.step(qid, sid)  # the machines read s_t
            if t == self.horizon:
                break
            nxt = sampler.sample_batch(sid, act(mid, sid))
            mid, sid = read(mid, nxt), nxt
        wins = self.machines.accepting(qid).sum(axis=0)
        return [int(w) / self.rollouts for w in wins.tolist()]


def estimate_welfare(
    sampler: Sampler,
    policy: PathPolicy,
    rms: Mapping[AgentID, RewardMachine],
    *,
    horizon: int,
    rollouts: int,
    labeller: JointLabeller | None = None,
) -> dict[AgentID, float]:
    """EstimatePolicyWelfare: J_i(π) by Monte Carlo over ``rollouts`` runs s₀ … s_H (``WelfareRollouts``;
    ``labeller``: the machines of ``rms``, in that order, with the labels read so far)."""
    if labeller is None:
        labeller = JointLabeller(list(rms.values()))
    scores = WelfareRollouts(sampler, labeller, horizon=horizon, rollouts=rollouts)(policy)
    return dict(zip(rms, scores))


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
    welfare_of = WelfareRollouts(sampler, JointLabeller([rms[a] for a in agents]), horizon=horizon, rollouts=welfare_rollouts)
    counter = itertools.count()
    for b_index, active in enumerate(subsets):
        pg = product_graph(graphs, active=active)
        with sampler.phase("enumeration"):
            edge_policies = _learn_product(sampler, pg, config=config, default_action=default_action, rng=rng)
        for path in pg.paths():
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
                scores = dict(zip(agents, welfare_of(policy)))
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
            if reached:
                gamma[v].append(reached)
    return policies

