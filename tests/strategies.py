"""Hypothesis strategies: random SPECTRL specs (all four operators, nested) over random
atomic predicates on a small integer state space, and random trajectories."""

from __future__ import annotations

from hypothesis import strategies as st

from marl_spec.spectrl.ast import Achieve, Choice, Ensuring, Sequencing, Spec
from marl_spec.spectrl.predicates import Atom, Conj, Disj, Predicate

NUM_STATES = 4
NUM_ATOMS = 4


@st.composite
def atom_family(draw: st.DrawFn, prefix: str = "p") -> list[Atom]:
    """NUM_ATOMS atoms with random quantitative values (sign = truth) over the states."""
    atoms = []
    for k in range(NUM_ATOMS):
        values = draw(
            st.lists(
                st.one_of(st.floats(0.1, 3.0), st.floats(-3.0, -0.1), st.just(0.0)),
                min_size=NUM_STATES,
                max_size=NUM_STATES,
            )
        )
        atoms.append(Atom(f"{prefix}{k}", (lambda s, v=tuple(values): v[s]), ()))
    return atoms


def predicates_over(atoms: list[Atom]) -> st.SearchStrategy[Predicate]:
    base = st.sampled_from(atoms)
    return st.recursive(
        base,
        lambda children: st.one_of(st.builds(Conj, children, children), st.builds(Disj, children, children)),
        max_leaves=3,
    )


def specs_over(atoms: list[Atom], max_leaves: int = 4) -> st.SearchStrategy[Spec]:
    preds = predicates_over(atoms)
    return st.recursive(
        st.builds(Achieve, preds),
        lambda children: st.one_of(
            st.builds(Ensuring, children, preds),
            st.builds(Sequencing, children, children),
            st.builds(Choice, children, children),
        ),
        max_leaves=max_leaves,
    )


def trajectories(max_len: int = 7) -> st.SearchStrategy[list[int]]:
    return st.lists(st.integers(0, NUM_STATES - 1), min_size=1, max_size=max_len)
