"""Reward machines (§6.5.5): Thm. 6.7 as a property, minimality, and the ±1 rewards."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import achieve, reward_machine, seq
from marl_spec.spectrl.predicates import Atom

from ..strategies import atom_family, specs_over, trajectories

at = {k: Atom("at", (lambda s, k=k: 1.0 if s == k else -1.0), (k,)) for k in range(4)}
low = Atom("low", lambda s: 2.5 - s)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_theorem_6_7_total_reward_is_satisfaction(data: st.DataObject) -> None:
    spec = data.draw(specs_over(data.draw(atom_family()), max_leaves=5))
    rm = reward_machine(spec)
    for _ in range(5):
        traj = data.draw(trajectories(max_len=8))
        assert rm.total(traj) == int(spec.holds(traj)), (str(spec), traj)
        # every prefix too: the running sum tracks satisfaction of s_0..s_k
        q, running = rm.initial, 0
        for k, s in enumerate(traj):
            q, r = rm.step(q, s)
            running += r
            assert running == int(spec.holds(traj[: k + 1]))
            assert rm.is_accepting(q) == spec.holds(traj[: k + 1])


def test_achieve_machine_is_minimal_with_dead_state_only_under_safety() -> None:
    rm = reward_machine(achieve(at[2]))
    assert rm.size == 2 and rm.dead is None
    rm = reward_machine(achieve(at[2]).ensuring(low))
    assert rm.size == 3 and rm.dead is not None
    assert rm.transition(rm.initial, 3) == rm.dead


def test_rewards_enter_and_leave_accepting() -> None:
    rm = reward_machine(achieve(at[1]).ensuring(low))
    q = rm.initial
    assert rm.reward(q, 1) == 1
    q = rm.transition(q, 1)
    assert rm.reward(q, 0) == 0
    assert rm.reward(q, 3) == -1
    assert rm.total([0, 1, 2]) == 1 and rm.total([0, 1, 3]) == 0


def test_sequence_machine_size() -> None:
    rm = reward_machine(seq(achieve(at[1]), achieve(at[2]), achieve(at[3])))
    assert rm.size == 4  # waiting for 1, for 2, for 3, done
    assert rm.total([1, 2, 3]) == 1 and rm.total([1, 3, 2]) == 0
