"""PRIORITIZEDENUMERATION (Alg. 4, §6.4).

For every set B of active agents (∅ included): build 𝒢_B, walk its vertices in
topological order, learn one cooperative edge policy per outgoing edge from the average
of the reach distributions of the incoming edges (η_ū₀ = the initial state), record each
edge's success probability and reach distribution, compose path policies for every path
from ū₀ to a final vertex, estimate each one's welfare by Monte Carlo, and rank them in a
max-heap. Edge policies are learned once per edge and shared by all paths through it;
vertices no incoming edge ever reached get no outgoing policies (paths through them
cannot start).

The learning runs in waves: a vertex needs only the reach distributions of its incoming
edges, so the vertices of every 𝒢_B at the same depth have their outgoing edges learned (and
then rolled out) together, in one lockstep batch on the vectorized sampler; the welfare
rollouts of all path policies run in lockstep too (``WelfareRollouts``). Each edge learns and
each rollout runs as it would alone; what the batching changes is the order of the random
draws (results/perf.md compares the two orders over 10 seeds).

``PathCandidates`` is this algorithm as a candidate source of HIGHNASHSEARCH
(``search.candidates``): it runs before BFS-ESTIMATE, with the run's generator.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import logging
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..graph.abstract import AbstractGraph
from ..graph.product import ProductGraph, ProductVertex, product_graph
from ..learning.policies import EdgePolicy, PathPolicy
from ..learning.qlearning import EdgeTask, QLearningConfig, learn_edge_policies, reach_distributions
from ..markov.sampler import Sampler
from ..spectrl.reward_machine import JointLabeller, RewardMachine
from ..tables import PairTable
from ..types import AgentID, EnvState
from .candidates import Candidate, CandidateContext, CandidateSource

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


class PathCandidates(CandidateSource):
    """PRIORITIZEDENUMERATION (Alg. 4) as a candidate source: path policies, before BFS-ESTIMATE.

    Its time is the learning phases' (counted by the sampler), so ``seconds`` stays 0.0; its path
    policies are scored by rollouts, not built to pass on M̃ (``accepted_on_model`` False)."""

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

    The runs advance in lockstep on the sampler's vectorized simulator (``Sampler.sample_batch``):
    the runs of several policies at once (``estimate``: policy after policy, ``rollouts`` slots
    each, at most ``MAX_SLOTS`` slots per batch), H batch steps, every slot's step counted. π_ρ
    and the machines are deterministic, so their steps are tables over ids filled the first time
    a pair is seen: (memory, s_t) → a_t and (memory, s_{t+1}) → memory for the policies (one id
    for the memories of all the policies that act alike from there: paths share edges), and
    (q₁ … q_n, s_t) → (q₁' … q_n') for the machines (``JointMachines``, shared by every estimate). Each run is the same process as one played alone; only the order
    of the simulator's draws differs (one batch of draws per time step).

    Args:
        sampler: the counting sampler.
        labeller: the machines of the agents whose J_i are estimated, in that order.
        horizon: H.
        rollouts: runs per estimate.
    """

    MAX_SLOTS = 1 << 15
    """Runs advanced together (at most; a policy's runs are never split)."""

    def __init__(self, sampler: Sampler, labeller: JointLabeller, *, horizon: int, rollouts: int) -> None:
        self.sampler = sampler
        self.machines = JointMachines(labeller, sampler.state_of)
        self.horizon = horizon
        self.rollouts = rollouts

    def __call__(self, policy: PathPolicy) -> list[float]:
        """Ĵ_i(π_ρ) per machine, in the labeller's order."""
        return self.estimate([policy])[0]

    def estimate(self, policies: Sequence[PathPolicy]) -> list[list[float]]:
        """Ĵ_i per machine for every policy, in order."""
        per_batch = max(1, self.MAX_SLOTS // max(self.rollouts, 1))
        memo = _PolicySteps(policies, self.sampler.state_of)
        out: list[list[float]] = []
        for first in range(0, len(policies), per_batch):
            out += self._lockstep(memo, range(first, min(first + per_batch, len(policies))))
        return out

    def _lockstep(self, memo: _PolicySteps, which: range) -> list[list[float]]:
        sampler, n = self.sampler, self.rollouts
        start = sampler.reset()
        sid = np.full(n * len(which), sampler.index(start), dtype=np.int64)
        mid = np.repeat(np.array([memo.start(p, start) for p in which], dtype=np.int64), n)
        qid = np.zeros(len(sid), dtype=np.int64)
        for t in range(self.horizon + 1):
            qid = self.machines.step(qid, sid)  # the machines read s_t
            if t == self.horizon:
                break
            nxt = sampler.sample_batch(sid, memo.actions(mid, sid))
            mid, sid = memo.reads(mid, nxt), nxt
        wins = self.machines.accepting(qid).reshape(len(which), n, -1).sum(axis=1)
        return [[int(w) / n for w in row] for row in wins.tolist()]


class _PolicySteps:
    """The steps of several path policies on ids: memories that act alike (``behaviour_key``)
    share one id, whichever policy they belong to, and (memory, s_t) → a_t, (memory, s_{t+1}) →
    memory are ``PairTable``s over those ids."""

    def __init__(self, policies: Sequence[PathPolicy], state_of: Callable[[int], EnvState]) -> None:
        self.policies = policies
        self.owner: list[int] = []  # memory id → a policy it belongs to
        self.memories: list[Hashable] = []
        self._ids: dict[Hashable, int] = {}
        self.actions = PairTable(lambda m, s: [self._policy(i).action_index(self.memories[i], state_of(j)) for i, j in zip(m.tolist(), s.tolist())])
        self.reads = PairTable(lambda m, s: [self.id(self.owner[i], self._policy(i).read_next(self.memories[i], state_of(j))) for i, j in zip(m.tolist(), s.tolist())])

    def _policy(self, mid: int) -> PathPolicy:
        return self.policies[self.owner[mid]]

    def id(self, p: int, memory: Hashable) -> int:
        """The id of policy ``p``'s ``memory``."""
        key = self.policies[p].behaviour_key(memory)
        mid = self._ids.get(key)
        if mid is None:
            mid = self._ids[key] = len(self.memories)
            self.memories.append(memory)
            self.owner.append(p)
        return mid

    def start(self, p: int, state: EnvState) -> int:
        """The id of policy ``p``'s memory after reading s₀ = ``state``."""
        policy = self.policies[p]
        return self.id(p, policy.read_first(policy.initial_memory(), state))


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
    pgs = [product_graph(graphs, active=active) for active in subsets]
    with sampler.phase("enumeration"):
        learned = _learn_products(sampler, pgs, config=config, default_action=default_action, rng=rng, on_progress=on_progress)
    found: list[tuple[tuple[AgentID, ...], list[ProductVertex], PathPolicy, list[float]]] = []
    num_paths, k = sum(pg.count_paths() for pg in pgs), 0
    for active, pg, edge_policies in zip(subsets, pgs, learned):
        for path in pg.paths():
            k += 1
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
            found.append((active, list(path), policy, [edge_policies[e].success for e in edges]))
        logger.debug("B=%s: %d edges learned", active, len(edge_policies))
    welfare_of = WelfareRollouts(sampler, JointLabeller([rms[a] for a in agents]), horizon=horizon, rollouts=welfare_rollouts)
    with sampler.phase("evaluation"):
        estimates = welfare_of.estimate([policy for _, _, policy, _ in found])
    heap: list[tuple[float, int, PathCandidate]] = []
    for counter, ((active, path, policy, success), values) in enumerate(zip(found, estimates)):
        scores = dict(zip(agents, values))
        welfare = float(np.mean(values))
        heapq.heappush(heap, (-welfare, counter, PathCandidate(active, path, policy, welfare, scores, success)))
    ranked = []
    while heap:
        _, _, cand = heapq.heappop(heap)
        cand.rank = len(ranked)
        ranked.append(cand)
    return ranked


MAX_EDGES_PER_BATCH = 64
"""Edges learned together (at most): their Q-tables share one table of rows per (state, monitor)."""


def _learn_products(
    sampler: Sampler, pgs: Sequence[ProductGraph], *, config: QLearningConfig, default_action: int,
    rng: np.random.Generator, on_progress: Callable[[str, int, int], None] | None = None,
) -> list[dict[tuple[ProductVertex, ProductVertex], EdgePolicy]]:
    """Lines 5-16 of Alg. 4 for every product graph: edge policies in topological order.

    A vertex's outgoing edges need only its reach distributions, i.e. the policies of its
    incoming edges; so the vertices of all graphs are taken in waves by depth (the longest path
    from ū₀), and the edges of a wave are learned together (``learn_edge_policies``, at most
    ``MAX_EDGES_PER_BATCH`` at a time), then rolled out together (``reach_distributions``).
    """
    gammas: list[dict[ProductVertex, list[list[EnvState]]]] = [{v: [] for v in pg.graph.nodes} for pg in pgs]
    waves: dict[int, list[tuple[int, ProductVertex]]] = {}
    for b, pg in enumerate(pgs):
        gammas[b][pg.initial].append([sampler.initial_state])
        depth: dict[ProductVertex, int] = {}
        for u in pg.topological_order():
            depth[u] = 1 + max((depth[p] for p in pg.graph.predecessors(u)), default=-1)
            waves.setdefault(depth[u], []).append((b, u))
    policies: list[dict[tuple[ProductVertex, ProductVertex], EdgePolicy]] = [{} for _ in pgs]
    for w in sorted(waves):
        sampler.report("enumeration", w, len(waves))
        tasks: list[EdgeTask] = []
        keys: list[tuple[int, ProductVertex, ProductVertex]] = []
        for b, u in waves[w]:
            if not gammas[b][u]:
                continue
            eta = _average_distribution(gammas[b][u], max(config.rollouts, 1), rng)
            for v in sorted(pgs[b].graph.successors(u)):
                tasks.append(EdgeTask(pgs[b].monitor((u, v)), eta, {}))
                keys.append((b, u, v))
        for first in range(0, len(tasks), MAX_EDGES_PER_BATCH):
            batch = tasks[first : first + MAX_EDGES_PER_BATCH]
            learned = learn_edge_policies(sampler, batch, config=config, default=default_action, rng=rng)
            reach = reach_distributions(
                sampler, [dataclasses.replace(t, policy=p) for t, p in zip(batch, learned)],
                rollouts=config.rollouts, cap=config.episode_cap, rng=rng,
            )
            for (b, u, v), task, policy, (success, reached) in zip(keys[first:], batch, learned, reach):
                policy.success = success
                policy.feature_cache = task.feature_cache or {}
                policies[b][(u, v)] = policy
                if reached:
                    gammas[b][v].append(reached)
            sampler.report("edges", min(first + MAX_EDGES_PER_BATCH, len(tasks)), len(tasks))
    sampler.report("enumeration", len(waves), len(waves))
    return policies
