"""Product abstract graphs 𝒢_B (Def. 6.2), edge achievement ζ ⊨_B e (Def. 6.3) and
path achievement ζ ⊨_B ρ (Def. 6.4).

𝒢_B is the asynchronous product of the active agents' abstract graphs: along an edge
at least one agent takes an edge of its own graph (``progress(e)``) and the others stay.
Whether a trajectory achieves a product edge is decided online by an ``EdgeMonitor``,
a small deterministic automaton whose state records, for each progressing agent, which
phases of its edge are still possible (inside the first safe part, inside the second
part of a concatenation 𝒵_{b₁} ∘ 𝒵_{b₂}, or target reached and now under the next
constraint). The monitor decides Def. 6.3 exactly; it is what makes the edge reward of
§6.4.4 Markov in (game state, monitor state).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any

from ..errors import SpecError
from ..spectrl.parser import parse_predicate
from ..spectrl.predicates import TRUE, Predicate, Top, conj
from ..types import AgentID, EnvState
from .abstract import AbstractGraph

__all__ = ["ProductGraph", "product_graph", "EdgeMonitor", "EdgeStatus", "ProductVertex", "ProductEdge"]

ProductVertex = tuple[int, ...]
"""(u_{i₁}, …, u_{i_m}): one vertex per active agent, in the product's agent order."""
ProductEdge = tuple[ProductVertex, ProductVertex]

_P1, _P2, _DONE = 1, 2, 4


class EdgeStatus(IntEnum):
    """Where a trajectory stands with respect to a product edge."""

    RUNNING = 0
    ACHIEVED = 1
    VIOLATED = 2


@dataclass(frozen=True)
class _Track:
    """Def. 6.3 item 1 for one progressing agent i on e_i = u_i → v_i."""

    agent: AgentID
    safe1: int  # feature index of 𝒵_b or of b₁ in 𝒵_{b₁} ∘ 𝒵_{b₂}
    safe2: int | None  # feature index of b₂, None for 𝒵_b
    target: int  # β_i(v_i)
    post: int  # 𝒵_safe^{v_i} (final) or ∧_w First(𝒵_safe^{v_i → w})
    allow_zero: bool  # k_i = 0 allowed (u_i = u₀^i)


class EdgeMonitor:
    """Decides ζ ⊨_B e online (Def. 6.3).

    The monitor reads the states of an edge segment one at a time. Its state is a tuple
    of small bitmasks, one per progressing agent (hashable, so it can index a Q-table).
    Predicates are evaluated once per game state into a feature bitmask
    (``features(state)``), which callers may cache per state.

    Usage::

        m = monitor.start(s0); status = monitor.status(m)
        m = monitor.step(m, s1); ...
    """

    def __init__(self, tracks: Sequence[_Track], stay: int | None, predicates: Sequence[Predicate]) -> None:
        self.tracks = tuple(tracks)
        self.stay = stay
        self.predicates = tuple(predicates)
        self._violated = tuple(0 for _ in self.tracks) if self.tracks else (0,)
        self.violated_state: tuple[int, ...] = self._violated

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: predicates as text (⊤ as null), the tracks and the stay feature."""
        return {
            "predicates": [None if isinstance(p, Top) else str(p) for p in self.predicates],
            "tracks": [asdict(tr) for tr in self.tracks],
            "stay": self.stay,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any) -> EdgeMonitor:
        """The monitor of ``to_json`` output; predicate text is re-resolved through ``predicates``
        (the game or its registry).

        Raises:
            SpecError: a stored predicate does not parse against ``predicates``.
        """
        preds = [TRUE if text is None else parse_predicate(text, predicates) for text in data["predicates"]]
        return cls([_Track(**tr) for tr in data["tracks"]], data["stay"], preds)

    def features(self, state: EnvState) -> int:
        """Bitmask of the predicates this monitor reads, evaluated at ``state``."""
        bits = 0
        for k, pred in enumerate(self.predicates):
            if pred.holds(state):
                bits |= 1 << k
        return bits

    def start_bits(self, bits: int) -> tuple[int, ...]:
        """Monitor state after reading the segment's first state (given its features)."""
        if self.stay is not None and not (bits >> self.stay) & 1:
            return self._violated
        masks = []
        for tr in self.tracks:
            mask = 0
            if (bits >> tr.safe1) & 1:
                mask = _P1
                if tr.safe2 is None and tr.allow_zero and (bits >> tr.target) & 1 and (bits >> tr.post) & 1:
                    mask |= _DONE
            masks.append(mask)
        return tuple(masks) if self.tracks else (1,)

    def step_bits(self, monitor_state: tuple[int, ...], bits: int) -> tuple[int, ...]:
        """Monitor state after reading one more state (given its features)."""
        if self.stay is not None and not (bits >> self.stay) & 1:
            return self._violated
        if not self.tracks:
            return monitor_state
        masks = []
        for tr, mask in zip(self.tracks, monitor_state):
            new = 0
            reach_ok = (bits >> tr.target) & 1 and (bits >> tr.post) & 1
            if tr.safe2 is None:
                if mask & _P1 and (bits >> tr.safe1) & 1:
                    new = _P1 | (_DONE if reach_ok else 0)
            else:
                if mask & _P1 and (bits >> tr.safe1) & 1:
                    new = _P1
                if mask & (_P1 | _P2) and (bits >> tr.safe2) & 1:
                    new |= _P2 | (_DONE if reach_ok else 0)
            if mask & _DONE and (bits >> tr.post) & 1:
                new |= _DONE
            masks.append(new)
        return tuple(masks)

    def start(self, state: EnvState) -> tuple[int, ...]:
        """The monitor state after reading the first state of an edge segment."""
        return self.start_bits(self.features(state))

    def step(self, monitor_state: tuple[int, ...], state: EnvState) -> tuple[int, ...]:
        """The monitor state after reading one more state of the segment."""
        return self.step_bits(monitor_state, self.features(state))

    def status(self, monitor_state: tuple[int, ...]) -> EdgeStatus:
        """ACHIEVED when ζ₀:ₖ ⊨_B e, VIOLATED when no extension can achieve e, else RUNNING."""
        if any(mask == 0 for mask in monitor_state):
            return EdgeStatus.VIOLATED
        if all(mask & _DONE for mask in monitor_state) or not self.tracks:
            return EdgeStatus.ACHIEVED
        return EdgeStatus.RUNNING

    def reached(self, monitor_state: tuple[int, ...]) -> tuple[bool, ...]:
        """For each progressing agent: has it reached its target (with its constraint kept)?"""
        return tuple(bool(mask & _DONE) for mask in monitor_state) if self.tracks else ()

    def achieved_indices(self, trajectory: Sequence[EnvState], start: int = 0) -> list[int]:
        """All k ≥ start with ζ_{start:k} ⊨_B e."""
        result: list[int] = []
        m = self.start(trajectory[start])
        for k in range(start, len(trajectory)):
            if k > start:
                m = self.step(m, trajectory[k])
            status = self.status(m)
            if status is EdgeStatus.VIOLATED:
                break
            if status is EdgeStatus.ACHIEVED:
                result.append(k)
        return result


class ProductGraph:
    """𝒢_B = (Ū, Ē, ū₀, F̄, β̄, 𝒵̄_safe) for a set B of active agents (Def. 6.2).

    Attributes:
        agents: the active agents, in the order of the ``graphs`` mapping.
        graphs: each active agent's abstract graph.
        graph: ``networkx.DiGraph`` over product vertices; edge attribute ``progress``.
        initial: ū₀.
        final: F̄ = ∏ F_i.
    """

    def __init__(self, graphs: Mapping[AgentID, AbstractGraph], active: Sequence[AgentID] | frozenset[AgentID]):
        active_set = frozenset(active)
        unknown = active_set - set(graphs)
        if unknown:
            raise ValueError(f"active agents {sorted(map(str, unknown))} have no abstract graph; known: {list(graphs)}")
        self.agents: tuple[AgentID, ...] = tuple(a for a in graphs if a in active_set)
        self.graphs = {a: graphs[a] for a in self.agents}
        import networkx as nx  # on first use: the default (planned) search builds no product graph

        self.graph = nx.DiGraph()
        gs = [self.graphs[a] for a in self.agents]
        self.initial: ProductVertex = tuple(g.initial for g in gs)
        for vertex in itertools.product(*(sorted(g.vertices) for g in gs)):
            self.graph.add_node(vertex)
        for vertex in list(self.graph.nodes):
            choices = [[None, *g.outgoing(u)] for g, u in zip(gs, vertex)]
            for moves in itertools.product(*choices):
                if all(m is None for m in moves):
                    continue
                target = tuple(u if m is None else m for u, m in zip(vertex, moves))
                progress = frozenset(a for a, m in zip(self.agents, moves) if m is not None)
                self.graph.add_edge(vertex, target, progress=progress)
        self.final = frozenset(v for v in self.graph.nodes if all(u in g.final for g, u in zip(gs, v)))
        self._monitors: dict[ProductEdge, EdgeMonitor] = {}

    @property
    def active(self) -> frozenset[AgentID]:
        """B, the set of active agents this product is built for."""
        return frozenset(self.agents)

    def progress(self, edge: ProductEdge) -> frozenset[AgentID]:
        """progress(e): the agents whose component of e is an edge of their graph."""
        return self.graph.edges[edge]["progress"]

    def component(self, vertex: ProductVertex, agent: AgentID) -> int:
        """The vertex of ``agent``'s own abstract graph inside product vertex ``vertex``."""
        return vertex[self.agents.index(agent)]

    def topological_order(self) -> list[ProductVertex]:
        """Vertices in a topological order (ū₀ first)."""
        import networkx as nx

        return list(nx.lexicographical_topological_sort(self.graph))

    def paths(self) -> Iterator[list[ProductVertex]]:
        """All paths from ū₀ to a final product vertex (a length-0 path when ū₀ ∈ F̄)."""
        for f in sorted(self.final):
            if f == self.initial:
                yield [f]
            else:
                import networkx as nx

                yield from nx.all_simple_paths(self.graph, self.initial, f)

    def count_paths(self) -> int:
        """Number of paths from ū₀ to F̄ (dynamic programming over the DAG)."""
        count: dict[ProductVertex, int] = {v: 0 for v in self.graph.nodes}
        count[self.initial] = 1
        for v in self.topological_order():
            for w in self.graph.successors(v):
                count[w] += count[v]
        return sum(count[f] for f in self.final)

    # --- Def. 6.3
    def monitor(self, edge: ProductEdge) -> EdgeMonitor:
        """The online decision procedure of ζ ⊨_B e for ``edge``."""
        edge = (tuple(edge[0]), tuple(edge[1]))
        if edge in self._monitors:
            return self._monitors[edge]
        if not self.graph.has_edge(*edge):
            raise KeyError(f"{edge} is not an edge of the product graph over {self.agents}")
        u, v = edge
        preds: list[Predicate] = []

        def feature(pred: Predicate) -> int:
            if pred not in preds:
                preds.append(pred)
            return preds.index(pred)

        tracks = []
        stay_preds = []
        for agent, g, ui, vi in zip(self.agents, self.graphs.values(), u, v):
            if ui == vi:
                stay_preds.append(g.stay_constraint(ui))
                continue
            safe = g.safe(ui, vi)
            tracks.append(
                _Track(
                    agent=agent,
                    safe1=feature(safe.first),
                    safe2=None if safe.second is None else feature(safe.second),
                    target=feature(g.beta(vi)),
                    post=feature(g.stay_constraint(vi)),
                    allow_zero=ui == g.initial,
                )
            )
        stay = feature(conj(*stay_preds)) if stay_preds else None
        monitor = EdgeMonitor(tracks, stay, preds)
        self._monitors[edge] = monitor
        return monitor

    def achieves_edge(self, trajectory: Sequence[EnvState], edge: ProductEdge) -> bool:
        """ζ ⊨_B e for the whole trajectory ζ = s₀ … s_k (Def. 6.3)."""
        traj = list(trajectory)
        if not traj:
            raise SpecError("a trajectory has at least one state")
        return (len(traj) - 1) in self.monitor(edge).achieved_indices(traj)

    # --- Def. 6.4
    def terminal_constraint(self, vertex: ProductVertex) -> Predicate:
        """∧_{i ∈ B} First(𝒵_safe^{u_i}) at a final product vertex (item iii of Def. 6.4)."""
        return conj(*(g.terminal(u).first_part() for g, u in zip(self.graphs.values(), vertex)))

    def achieves_path(self, trajectory: Sequence[EnvState], path: Sequence[ProductVertex]) -> bool:
        """ζ ⊨_B ρ (Def. 6.4): indices 0 = k₀ ≤ … ≤ k_ℓ ≤ t with each segment achieving its edge."""
        traj = list(trajectory)
        if not traj:
            raise SpecError("a trajectory has at least one state")
        path = [tuple(v) for v in path]
        if not path or path[0] != self.initial:
            raise ValueError(f"a path must start at the initial vertex {self.initial}")
        if path[-1] not in self.final:
            return False
        positions = {0}
        for u, v in zip(path, path[1:]):
            monitor = self.monitor((u, v))
            nxt: set[int] = set()
            for k in positions:
                nxt.update(monitor.achieved_indices(traj, k))
            positions = nxt
            if not positions:
                return False
        final_pred = self.terminal_constraint(path[-1])
        t = len(traj) - 1
        return any(all(final_pred.holds(traj[k]) for k in range(start, t + 1)) for start in positions)

    def describe(self) -> str:
        """A one-line summary: agents, numbers of vertices, edges, final vertices and paths."""
        return (
            f"product graph over {list(self.agents)}: {self.graph.number_of_nodes()} vertices, "
            f"{self.graph.number_of_edges()} edges, {len(self.final)} final, {self.count_paths()} paths"
        )

    def __repr__(self) -> str:
        return f"ProductGraph(B={list(self.agents)}, |Ū|={self.graph.number_of_nodes()}, |Ē|={self.graph.number_of_edges()})"


def product_graph(graphs: Mapping[AgentID, AbstractGraph], active: Sequence[AgentID] | frozenset[AgentID] | None = None) -> ProductGraph:
    """The product abstract graph 𝒢_B of Def. 6.2 (B = all agents when ``active`` is None).

    Args:
        graphs: agent → its abstract graph 𝒢_i (the mapping order fixes the vertex order).
        active: the set B of active agents (any subset, ∅ included).

    Raises:
        ValueError: an active agent without a graph.
    """
    return ProductGraph(graphs, list(graphs) if active is None else active)

