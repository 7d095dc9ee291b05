"""Abstract graphs of SPECTRL specifications (Def. 5.1 / Def. 6.1, construction of §5.2.2).

𝒢_φ = (U, E, u₀, F, β, 𝒵_safe) is a DAG whose vertices are subgoal regions β(u) and
whose edges carry the safe trajectories 𝒵_safe^e; the terminal safe trajectories 𝒵_term^f
of each final vertex are kept beside them, as Def. 6.1 folds them into 𝒵_safe.
Every safe set has the form 𝒵_b or 𝒵_{b₁} ∘ 𝒵_{b₂} (Lemma 5.11), represented by
``SafeSet``. ζ ⊨ φ ⇔ ζ ⊨ (𝒢_φ, 𝒵_term) (Lemma 5.5) and |U| ≤ |φ| + 1 (Thm. 5.6).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import SpecError
from ..spectrl.ast import Achieve, Choice, Ensuring, Sequencing, Spec
from ..spectrl.predicates import TRUE, Predicate, conj
from ..types import EnvState

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["SafeSet", "AbstractGraph", "abstract_graph"]


@dataclass(frozen=True)
class SafeSet:
    """𝒵_b (``second is None``) or the concatenation 𝒵_{b₁} ∘ 𝒵_{b₂}.

    𝒵_b = {ζ | ∀k. s_k ⊨ b};  𝒵₁ ∘ 𝒵₂ = {ζ | ∃ i < t. ζ₀:ᵢ ∈ 𝒵₁ ∧ ζᵢ₊₁:t ∈ 𝒵₂}.
    """

    first: Predicate
    second: Predicate | None = None

    @property
    def is_concatenation(self) -> bool:
        """Whether this is 𝒵_{b₁} ∘ 𝒵_{b₂} rather than a plain 𝒵_b."""
        return self.second is not None

    def first_part(self) -> Predicate:
        """First(𝒵'): b for 𝒵_b, b₁ for 𝒵_{b₁} ∘ 𝒵_{b₂} (§6.4.2)."""
        return self.first

    def intersect(self, safe: Predicate) -> SafeSet:
        """𝒵' ∩ 𝒵_b: 𝒵_{b'∧b}, or 𝒵_{b₁∧b} ∘ 𝒵_{b₂∧b}."""
        if self.second is None:
            return SafeSet(conj(self.first, safe))
        return SafeSet(conj(self.first, safe), conj(self.second, safe))

    def contains(self, trajectory: Sequence[EnvState], start: int = 0, end: int | None = None) -> bool:
        """Whether the segment ζ_{start:end} (inclusive) belongs to the set."""
        end = len(trajectory) - 1 if end is None else end
        if end < start:
            raise SpecError(f"empty segment [{start}, {end}]")
        if self.second is None:
            return all(self.first.holds(trajectory[k]) for k in range(start, end + 1))
        # ∃ split i ∈ [start, end): b₁ on [start, i], b₂ on [i+1, end]
        ok1 = [self.first.holds(trajectory[k]) for k in range(start, end + 1)]
        ok2 = [self.second.holds(trajectory[k]) for k in range(start, end + 1)]
        n = end - start + 1
        prefix_ok = list(itertools.accumulate(ok1, lambda a, b: a and b))
        suffix_ok = [True] * (n + 1)
        for k in range(n - 1, -1, -1):
            suffix_ok[k] = suffix_ok[k + 1] and ok2[k]
        return any(prefix_ok[i] and suffix_ok[i + 1] for i in range(n - 1))

    def __str__(self) -> str:
        if self.second is None:
            return f"Z[{self.first}]"
        return f"Z[{self.first}] ∘ Z[{self.second}]"


class AbstractGraph:
    """𝒢 = (U, E, u₀, F, β, 𝒵_safe).

    Vertices are ints ``0 … |U|-1`` (``initial`` is 0). Vertex attributes: ``beta``
    (Predicate), ``final`` (bool), ``terminal`` (SafeSet, final vertices only). Edge
    attribute: ``safe`` (SafeSet). The graph is kept in plain dicts; ``graph`` gives it as a
    ``networkx.DiGraph`` (NetworkX is imported on first use: a search never needs it).

    Args:
        vertices: vertex → its attributes, in vertex order.
        edges: (u, v) → 𝒵_safe^{u→v}, each vertex's edges in the order of its successors.
        initial: u₀.
        spec: the specification the graph was built from.
    """

    def __init__(
        self, vertices: Mapping[int, Mapping[str, Any]], edges: Mapping[tuple[int, int], SafeSet], initial: int,
        spec: Spec | None = None,
    ) -> None:
        self._vertices = {u: dict(data) for u, data in vertices.items()}
        self._succ: dict[int, dict[int, SafeSet]] = {u: {} for u in self._vertices}
        for (u, v), z in edges.items():
            self._succ[u][v] = z
        self.initial = initial
        self.spec = spec
        self.final = frozenset(u for u, data in self._vertices.items() if data["final"])
        self._graph: nx.DiGraph | None = None

    @property
    def graph(self) -> nx.DiGraph:
        """The graph as a ``networkx.DiGraph`` with the vertex and edge attributes above (built once)."""
        if self._graph is None:
            import networkx as nx

            graph = nx.DiGraph()
            for u, data in self._vertices.items():
                graph.add_node(u, **data)
            for u, succ in self._succ.items():
                for v, z in succ.items():
                    graph.add_edge(u, v, safe=z)
            self._graph = graph
        return self._graph

    # --- Def. 5.1 accessors
    @property
    def vertices(self) -> list[int]:
        """The vertex ids U (ints; ``initial`` is u₀)."""
        return list(self._vertices)

    @property
    def edges(self) -> list[tuple[int, int]]:
        """The edges E as (u, v) pairs; each is a subtask with safe set ``safe(u, v)``."""
        return [(u, v) for u, succ in self._succ.items() for v in succ]

    @property
    def num_vertices(self) -> int:
        """|U|, the number of vertices."""
        return len(self._vertices)

    def beta(self, u: int) -> Predicate:
        """β(u) as a predicate (⊤ for the initial vertex, the whole state space)."""
        return self._vertices[u]["beta"]

    def safe(self, u: int, v: int) -> SafeSet:
        """𝒵_safe^{u→v}."""
        return self._succ[u][v]

    def terminal(self, u: int) -> SafeSet:
        """𝒵_safe^f for a final vertex f (𝒵_term^f of Def. 5.4)."""
        if u not in self.final:
            raise KeyError(f"vertex {u} is not final")
        return self._vertices[u]["terminal"]

    def outgoing(self, u: int) -> list[int]:
        """The successors of vertex ``u`` (raises ``KeyError`` for an unknown vertex)."""
        return list(self._succ[u])

    def stay_constraint(self, u: int) -> Predicate:
        """What must hold while an agent sits at u without progressing (Def. 6.3, item 2).

        ∧_{w ∈ outgoing(u)} First(𝒵_safe^{u→w}) for a non-final u, First(𝒵_safe^u) for a final u.
        """
        if u in self.final:
            return self.terminal(u).first_part()
        return conj(*(self.safe(u, w).first_part() for w in self.outgoing(u)))

    # --- Def. 5.4
    def satisfies(self, trajectory: Sequence[EnvState]) -> bool:
        """ζ ⊨ (𝒢, 𝒵_term) by Def. 5.4 (indices 0 = i₀ ≤ i₁ < … < i_k ≤ t)."""
        traj = list(trajectory)
        if not traj:
            raise SpecError("a trajectory has at least one state")
        t = len(traj) - 1
        reach: dict[int, set[int]] = {u: set() for u in self._vertices}
        if self.beta(self.initial).holds(traj[0]):
            reach[self.initial].add(0)
        for u in sorted(self._vertices):  # vertex ids are a topological order (``abstract_graph``)
            for i in sorted(reach[u]):
                lo = i if u == self.initial else i + 1
                for v in self._succ[u]:
                    safe = self.safe(u, v)
                    beta_v = self.beta(v)
                    for j in range(lo, t + 1):
                        if j not in reach[v] and beta_v.holds(traj[j]) and safe.contains(traj, i, j):
                            reach[v].add(j)
        return any(self.terminal(f).contains(traj, i, t) for f in self.final for i in reach[f])

    def paths(self) -> Iterator[list[int]]:
        """All paths from u₀ to a final vertex."""
        import networkx as nx

        for f in sorted(self.final):
            yield from nx.all_simple_paths(self.graph, self.initial, f) if f != self.initial else iter([[f]])

    def describe(self) -> str:
        """A readable listing of vertices and edges."""
        lines = [f"abstract graph of {self.spec}" if self.spec is not None else "abstract graph"]
        for u in sorted(self._vertices):
            tag = " (initial)" if u == self.initial else ""
            if u in self.final:
                tag += f" (final, terminal {self.terminal(u)})"
            lines.append(f"  u{u}: β = {self.beta(u)}{tag}")
        for u, v in sorted(self.edges):
            lines.append(f"  u{u} -> u{v}: {self.safe(u, v)}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"AbstractGraph(|U|={self.num_vertices}, |E|={len(self.edges)}, F={sorted(self.final)})"


@dataclass
class _Parts:
    """The pieces of (𝒢_φ, 𝒵_term) during construction, vertices numbered globally."""

    beta: dict[int, Predicate]
    edges: dict[tuple[int, int], SafeSet]
    initial: int
    final: list[int]
    terminal: dict[int, SafeSet]


def _build(spec: Spec, fresh: Iterator[int]) -> _Parts:
    if isinstance(spec, Achieve):
        u0, ub = next(fresh), next(fresh)
        return _Parts({u0: TRUE, ub: spec.reach}, {(u0, ub): SafeSet(TRUE)}, u0, [ub], {ub: SafeSet(TRUE)})
    if isinstance(spec, Ensuring):
        p = _build(spec.spec, fresh)
        b = spec.safe
        beta = {u: (pred if u == p.initial else conj(pred, b)) for u, pred in p.beta.items()}
        edges = {e: z.intersect(b) for e, z in p.edges.items()}
        terminal = {u: z.intersect(b) for u, z in p.terminal.items()}
        return _Parts(beta, edges, p.initial, p.final, terminal)
    if isinstance(spec, Sequencing):
        p1 = _build(spec.first, fresh)
        p2 = _build(spec.second, fresh)
        beta = {**p1.beta, **{u: b for u, b in p2.beta.items() if u != p2.initial}}
        edges = dict(p1.edges)
        edges.update({(u, v): z for (u, v), z in p2.edges.items() if u != p2.initial})
        for f in p1.final:
            term = p1.terminal[f]
            for (u, v), z in p2.edges.items():
                if u == p2.initial:
                    if term.is_concatenation or z.is_concatenation:  # pragma: no cover - Lemma 5.11
                        raise AssertionError("Lemma 5.11 violated: nested concatenation")
                    edges[(f, v)] = SafeSet(term.first, z.first)
        return _Parts(beta, edges, p1.initial, list(p2.final), dict(p2.terminal))
    if isinstance(spec, Choice):
        p1 = _build(spec.left, fresh)
        p2 = _build(spec.right, fresh)
        u0 = next(fresh)
        beta = {u0: TRUE}
        edges: dict[tuple[int, int], SafeSet] = {}
        for p in (p1, p2):
            beta.update({u: b for u, b in p.beta.items() if u != p.initial})
            for (u, v), z in p.edges.items():
                edges[(u0 if u == p.initial else u, v)] = z
        return _Parts(beta, edges, u0, p1.final + p2.final, {**p1.terminal, **p2.terminal})
    raise SpecError(f"not a SPECTRL specification: {spec!r}")


def abstract_graph(spec: Spec) -> AbstractGraph:
    """Build 𝒢_φ with its terminal safe sets (§5.2.2, Def. 6.1).

    Args:
        spec: a SPECTRL specification.

    Returns:
        The abstract graph; vertices are renumbered ``0 … |U|-1`` in topological order with
        the initial vertex 0.

    Raises:
        SpecError: ``spec`` is not a ``Spec`` (parse text with ``parse_spec`` first).

    Example:
        >>> from marl_spec.spectrl.predicates import Atom
        >>> from marl_spec.spectrl.ast import achieve
        >>> a, b = Atom("a", lambda s: s - 1), Atom("b", lambda s: -s)
        >>> g = abstract_graph(achieve(a).then(achieve(b)))
        >>> g.num_vertices, sorted(g.edges)
        (3, [(0, 1), (1, 2)])
    """
    if not isinstance(spec, Spec):
        raise SpecError(f"abstract_graph expects a Spec, got {type(spec).__name__}")
    parts = _build(spec, itertools.count())
    order = _lexicographic_topological_order(parts.beta, parts.edges, key=lambda u: (u != parts.initial, u))
    index = {u: k for k, u in enumerate(order)}
    finals = set(parts.final)
    vertices: dict[int, dict[str, Any]] = {}
    for u in order:
        attrs: dict[str, Any] = {"beta": parts.beta[u], "final": u in finals}
        if u in finals:
            attrs["terminal"] = parts.terminal[u]
        vertices[index[u]] = attrs
    edges = {(index[u], index[v]): z for (u, v), z in parts.edges.items()}
    return AbstractGraph(vertices, edges, index[parts.initial], spec)


def _lexicographic_topological_order(
    vertices: Mapping[int, Any], edges: Mapping[tuple[int, int], Any], key: Any
) -> list[int]:
    """The topological order that takes, of the vertices whose predecessors are all placed, the one
    with the smallest ``key`` first (``networkx.lexicographical_topological_sort``'s order).

    Raises:
        SpecError: the edges have a cycle (an abstract graph is a DAG, Thm. 5.6).
    """
    import heapq

    succ: dict[int, list[int]] = {u: [] for u in vertices}
    indegree = dict.fromkeys(vertices, 0)
    for u, v in edges:
        succ[u].append(v)
        indegree[v] += 1
    heap = [(key(u), u) for u, d in indegree.items() if d == 0]
    heapq.heapify(heap)
    order: list[int] = []
    while heap:
        _, u = heapq.heappop(heap)
        order.append(u)
        for v in succ[u]:
            indegree[v] -= 1
            if indegree[v] == 0:
                heapq.heappush(heap, (key(v), v))
    if len(order) != len(indegree):  # pragma: no cover - the construction builds a DAG
        raise SpecError("the abstract graph has a cycle")
    return order
