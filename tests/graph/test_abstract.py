"""Abstract graphs (§5.2.2): the Figure 5.1 example and Lemma 5.5 / Thm. 5.6 as properties."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import abstract_graph, achieve, or_, seq
from marl_spec.graph import SafeSet
from marl_spec.spectrl.predicates import TRUE, Atom, Conj

from ..strategies import atom_family, specs_over, trajectories

s1 = Atom("in_S1", lambda s: 1.0 if s == 1 else -1.0)
s2 = Atom("in_S2", lambda s: 1.0 if s == 2 else -1.0)
s3 = Atom("in_S3", lambda s: 1.0 if s == 3 else -1.0)
avoid = Atom("avoid_O", lambda s: -1.0 if s == 4 else 1.0)


def test_figure_5_1_example() -> None:
    # φ_ex: (achieve S1 or achieve S2) ; achieve S3, all the while avoiding O
    spec = seq(or_(achieve(s1), achieve(s2)), achieve(s3)).ensuring(avoid)
    g = abstract_graph(spec)
    assert g.num_vertices == 4
    assert g.graph.number_of_edges() == 4
    assert g.beta(g.initial) == TRUE
    by_beta = {g.beta(u): u for u in g.vertices}
    u1, u2, u3 = by_beta[Conj(s1, avoid)], by_beta[Conj(s2, avoid)], by_beta[Conj(s3, avoid)]
    assert set(g.edges) == {(g.initial, u1), (g.initial, u2), (u1, u3), (u2, u3)}
    assert g.final == {u3}
    assert g.safe(g.initial, u1) == SafeSet(avoid)
    assert g.safe(u1, u3) == SafeSet(avoid, avoid)  # 𝒵_term,1 ∘ 𝒵_safe,2
    assert g.terminal(u3) == SafeSet(avoid)
    assert g.stay_constraint(g.initial) == avoid


def test_concatenation_membership() -> None:
    z = SafeSet(Atom("le1", lambda s: 1.5 - s), Atom("ge1", lambda s: s - 0.5))
    assert z.contains([0, 1, 2, 3])  # split after 0 or 1
    assert not z.contains([0])  # needs a split i < t
    assert not z.contains([2, 0])


@settings(max_examples=400, deadline=None)
@given(st.data())
def test_lemma_5_5_spec_iff_abstract_graph(data: st.DataObject) -> None:
    spec = data.draw(specs_over(data.draw(atom_family()), max_leaves=5))
    g = abstract_graph(spec)
    assert g.num_vertices <= spec.size + 1  # Thm. 5.6
    for _ in range(5):
        traj = data.draw(trajectories(max_len=8))
        assert spec.holds(traj) == g.satisfies(traj), (str(spec), traj)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_every_edge_safe_set_has_lemma_5_11_form(data: st.DataObject) -> None:
    g = abstract_graph(data.draw(specs_over(data.draw(atom_family()), max_leaves=6)))
    for u, v in g.edges:
        z = g.safe(u, v)
        # edges out of the initial vertex are 𝒵_b; the others are concatenations
        assert z.is_concatenation == (u != g.initial)
    for f in g.final:
        assert not g.terminal(f).is_concatenation
        assert not list(g.graph.successors(f))
