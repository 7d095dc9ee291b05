"""Product abstract graphs (Def. 6.2-6.4): the edge monitor against a direct reading of
Def. 6.3, and Thm. 6.5 (path achievement implies every active spec) as a property."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import abstract_graph, achieve, product_graph, seq
from marl_spec.graph import ProductGraph
from marl_spec.graph.product import EdgeStatus
from marl_spec.spectrl.predicates import Atom

from ..strategies import NUM_STATES, atom_family, specs_over, trajectories


def brute_force_edge(pg: ProductGraph, traj: list[int], edge: tuple) -> bool:
    """ζ₀:ₖ ⊨_B e read literally from Def. 6.3 (existential k_i, explicit segments)."""
    u, v = edge
    k = len(traj) - 1
    for agent, g, ui, vi in zip(pg.agents, pg.graphs.values(), u, v):
        if ui == vi:
            stay = g.stay_constraint(ui)
            if not all(stay.holds(s) for s in traj):
                return False
            continue
        post = g.stay_constraint(vi)
        lo = 0 if ui == g.initial else 1
        if not any(
            g.beta(vi).holds(traj[ki])
            and g.safe(ui, vi).contains(traj, 0, ki)
            and all(post.holds(traj[j]) for j in range(ki, k + 1))
            for ki in range(lo, k + 1)
        ):
            return False
    return True


def test_product_of_two_achieves() -> None:
    a = Atom("a", lambda s: 1.0 if s == 1 else -1.0)
    b = Atom("b", lambda s: 1.0 if s == 2 else -1.0)
    graphs = {"x": abstract_graph(achieve(a)), "y": abstract_graph(seq(achieve(a), achieve(b)))}
    pg = product_graph(graphs)
    assert pg.graph.number_of_nodes() == 2 * 3
    # edges: x alone (3), y alone (2 per x-vertex: 4), both (2) -> 9
    assert pg.graph.number_of_edges() == 3 + 4 + 2
    assert pg.initial == (0, 0) and pg.final == {(1, 2)}
    assert pg.progress(((0, 0), (1, 1))) == {"x", "y"}
    assert pg.count_paths() == len(list(pg.paths()))
    empty = product_graph(graphs, active=[])
    assert empty.initial == () and empty.final == {()} and list(empty.paths()) == [[()]]
    with pytest.raises(ValueError, match="no abstract graph"):
        product_graph(graphs, active=["z"])


def test_k_i_positive_rule_for_non_initial_vertices() -> None:
    a = Atom("a", lambda s: 1.0 if s == 1 else -1.0)
    pg = product_graph({"x": abstract_graph(seq(achieve(a), achieve(a)))})
    # the edge from the middle vertex cannot be achieved at the segment's first state
    assert not pg.achieves_edge([1], ((1,), (2,)))
    assert pg.achieves_edge([1, 1], ((1,), (2,)))
    assert pg.achieves_edge([1], ((0,), (1,)))  # k_i = 0 is fine from u₀


def _random_product(data: st.DataObject, n_agents: int) -> tuple[dict, ProductGraph]:
    specs = {
        f"ag{i}": data.draw(specs_over(data.draw(atom_family(prefix=f"a{i}_")), max_leaves=3)) for i in range(n_agents)
    }
    graphs = {a: abstract_graph(s) for a, s in specs.items()}
    active = data.draw(st.sets(st.sampled_from(sorted(specs)), min_size=1))
    return specs, product_graph(graphs, active=active)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_edge_monitor_decides_definition_6_3(data: st.DataObject) -> None:
    _, pg = _random_product(data, data.draw(st.integers(1, 3)))
    edges = list(pg.graph.edges)
    for _ in range(4):
        edge = data.draw(st.sampled_from(edges))
        traj = data.draw(trajectories(max_len=6))
        monitor = pg.monitor(edge)
        m = monitor.start(traj[0])
        for k in range(len(traj)):
            if k:
                m = monitor.step(m, traj[k])
            expected = brute_force_edge(pg, traj[: k + 1], edge)
            assert (monitor.status(m) is EdgeStatus.ACHIEVED) == expected
            if monitor.status(m) is EdgeStatus.VIOLATED:  # violated is final: no extension helps
                assert not any(brute_force_edge(pg, traj[: j + 1], edge) for j in range(k, len(traj)))


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_theorem_6_5_path_achievement_implies_active_specs(data: st.DataObject) -> None:
    specs, pg = _random_product(data, data.draw(st.integers(1, 3)))
    paths = list(itertools.islice(pg.paths(), 20))
    for _ in range(4):
        traj = data.draw(trajectories(max_len=8))
        for path in paths:
            if pg.achieves_path(traj, path):
                assert all(specs[a].holds(traj) for a in pg.agents), (path, traj)


def test_theorem_6_5_is_exercised() -> None:
    """The property above is not vacuous: on seeded random instances many paths are achieved."""
    rng = np.random.default_rng(0)
    eq = {k: Atom("eq", (lambda s, k=k: 1.0 if s == k else -1.0), (k,)) for k in range(NUM_STATES)}
    not3 = Atom("not3", lambda s: -1.0 if s == 3 else 1.0)
    specs = {
        "x": seq(achieve(eq[1]), achieve(eq[2])).ensuring(not3),
        "y": achieve(eq[0]).ensuring(not3),
    }
    pg = product_graph({a: abstract_graph(s) for a, s in specs.items()})
    achieved = 0
    for _ in range(3000):
        traj = list(rng.integers(0, NUM_STATES, size=rng.integers(1, 9)))
        for path in pg.paths():
            if pg.achieves_path(traj, path):
                achieved += 1
                assert specs["x"].holds(traj) and specs["y"].holds(traj)
    assert achieved > 20
