"""Boolean and quantitative semantics of SPECTRL (§4.2, §4.3) on hand-made trajectories."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import SpecError, achieve, or_, seq
from marl_spec.spectrl.predicates import Atom

from ..strategies import atom_family, specs_over, trajectories

at = {k: Atom("at", (lambda s, k=k: 1.0 if s == k else -1.0), (k,)) for k in range(5)}
low = Atom("low", lambda s: 2.5 - s)  # s <= 2


def test_achieve_is_eventually() -> None:
    assert achieve(at[3]).holds([0, 1, 3, 0])
    assert not achieve(at[3]).holds([0, 1, 2])
    assert achieve(at[0]).holds([0])


def test_ensuring_covers_whole_trajectory_including_after_goal() -> None:
    spec = achieve(at[1]).ensuring(low)
    assert spec.holds([0, 1, 2])
    assert not spec.holds([0, 1, 3])  # violated after the goal


def test_sequence_second_part_starts_strictly_later() -> None:
    # φ1 ; φ2 needs ζ_{0:i} ⊨ φ1 and ζ_{i+1:t} ⊨ φ2 with i < t
    spec = seq(achieve(at[1]), achieve(at[1]))
    assert not spec.holds([1])
    assert spec.holds([1, 1])
    assert not seq(achieve(at[1]), achieve(at[2])).holds([2, 1])


def test_choice() -> None:
    spec = or_(achieve(at[4]), achieve(at[2]))
    assert spec.holds([0, 2]) and spec.holds([4]) and not spec.holds([0, 1])


def test_empty_trajectory_is_an_error() -> None:
    with pytest.raises(SpecError, match="at least one state"):
        achieve(at[0]).holds([])


def test_quantitative_values() -> None:
    assert achieve(at[2]).robustness([0, 2]) == 1.0
    assert achieve(at[2]).ensuring(low).robustness([0, 2]) == pytest.approx(0.5)
    assert seq(achieve(at[0]), achieve(at[0])).robustness([0]) == -math.inf


def test_size_counts_operators() -> None:
    spec = seq(achieve(at[1]).ensuring(low), or_(achieve(at[2]), achieve(at[3])))
    assert spec.size == 6


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_quantitative_semantics_agrees_with_boolean(data: st.DataObject) -> None:
    atoms = data.draw(atom_family())
    spec = data.draw(specs_over(atoms))
    traj = data.draw(trajectories())
    assert spec.holds(traj) == (spec.robustness(traj) > 0)
