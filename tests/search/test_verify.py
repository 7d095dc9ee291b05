"""VERIFYNASH and PUNSTRAT (``search.verify``): the acceptance test of Alg. 6 at its margin, the
verification loop's order and stops, and π ⋈ τ keyed by the model's states."""

from __future__ import annotations

import numpy as np
import pytest

from marl_spec.markov.estimate import exact_model
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.nash_policy import NashPolicy
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.search import Candidate
from marl_spec.search.verify import nash_policy_of, punishment_strategy, verify_candidate, verify_nash
from marl_spec.spectrl.reward_machine import reward_machine

from ..certificate.random_games import HashedPlan, TableGame


Setting = tuple[PunishmentGames, list[Candidate], list[float]]


@pytest.fixture(scope="module")
def setting() -> Setting:
    """The punishment games of a small table game's true model, eight candidates (``HashedPlan``s)
    and each one's largest deviation gain max_j (dev_j − Ĵ_j)."""
    game = TableGame(4, states=4, actions=3, branching=3, horizon=3)
    model = exact_model(Sampler(game, rng=np.random.default_rng(0)), horizon=game.horizon)
    specs = game.specs()
    punishment = PunishmentGames.solve(model, [reward_machine(specs[a]) for a in game.possible_agents], ZeroSumSolver())
    candidates = [Candidate("test", k, HashedPlan(seed, 3), 0.0, {}) for k, seed in enumerate(range(8))]
    gains = []
    for c in candidates:
        v = verify_candidate(c, punishment, epsilon=1.0, delta=0.0)
        gains.append(max(d - s for d, s in zip(v.deviations, v.scores)))
    return punishment, candidates, gains


def test_a_candidate_is_accepted_exactly_when_every_gain_fits_the_margin(setting: Setting) -> None:
    punishment, candidates, gains = setting
    k = int(np.argmax(gains))
    assert gains[k] > 1e-3  # deviating pays for this candidate
    delta = 0.02
    above = verify_candidate(candidates[k], punishment, epsilon=gains[k] + delta + 1e-6, delta=delta)
    below = verify_candidate(candidates[k], punishment, epsilon=gains[k] + delta - 1e-6, delta=delta)
    assert above.accepted and not below.accepted
    assert above.scores == below.scores and above.deviations == below.deviations
    assert above.welfare == pytest.approx(float(np.mean(above.scores)))
    record = above.record(["a0", "a1"], rank=3)
    assert record["rank"] == 3 and record["accepted"] is True and record["memory_states"] == above.memory_states
    assert record["deviations"] == {"a0": above.deviations[0], "a1": above.deviations[1]}
    assert 1 <= above.memory_states <= 8  # HashedPlan's memories: (steps read ≤ 3, parity)


def test_the_loop_stops_at_the_first_accepted_candidate(setting: Setting) -> None:
    punishment, candidates, gains = setting
    order = sorted(range(len(candidates)), key=lambda k: -gains[k])  # the worst first
    threshold = sorted(gains)[len(gains) // 2]  # about half of them pass
    ordered = [candidates[k] for k in order]
    calls: list[tuple[str, int, int]] = []
    verdicts = verify_nash(ordered, punishment, epsilon=threshold + 1e-9, delta=0.0,
                           on_progress=lambda *c: calls.append(c))
    accepted = [gains[k] <= threshold for k in order]
    first = accepted.index(True)
    assert first > 0  # rejections come first
    assert [v.accepted for v in verdicts] == accepted[: first + 1]
    assert [v.candidate for v in verdicts] == ordered[: first + 1]
    assert calls == [("verification", n, len(ordered)) for n in range(first + 2)]
    assert len(verify_nash(ordered, punishment, epsilon=threshold, delta=0.0, max_candidates=1)) == 1


def test_a_known_verdict_is_reused_not_recomputed(setting: Setting) -> None:
    punishment, candidates, _ = setting
    known = verify_candidate(candidates[2], punishment, epsilon=1.0, delta=0.0)
    verdicts = verify_nash(candidates[2:4], punishment, epsilon=1.0, delta=0.0, known=known)
    assert verdicts == [known]
    assert verdicts[0] is known


def test_punstrat_needs_an_accepted_verdict_and_keys_tau_by_state(setting: Setting) -> None:
    punishment, candidates, gains = setting
    k = int(np.argmax(gains))
    rejected = verify_candidate(candidates[k], punishment, epsilon=0.0, delta=0.0)
    with pytest.raises(ValueError, match="accepted candidate"):
        punishment_strategy(rejected, punishment)
    accepted = verify_candidate(candidates[k], punishment, epsilon=1.0, delta=0.0)
    policy = punishment_strategy(accepted, punishment)
    assert isinstance(policy, NashPolicy) and policy.path_policy is candidates[k].policy
    same = nash_policy_of(rejected, punishment)  # the tables do not depend on the decision
    assert same.punishments == policy.punishments
    states = set(punishment.model.states)
    for j, table in enumerate(policy.punishments):
        assert table, f"no punishment for agent {j}"
        for (t, state, q), dist in table.items():
            assert 0 <= t < punishment.model.horizon and state in states
            assert 0 <= q < punishment.machines[j].num_states
            assert sum(dist.values()) == pytest.approx(1.0) and all(len(c) == 1 for c in dist)


@pytest.mark.parametrize(("seed", "base"), [(9, 12), (15, 12)])
def test_pi_join_tau_punishes_on_every_state_a_composed_cell_leads_to(seed: int, base: int) -> None:
    """Given factored sets, τ[j]'s tables are closed under their composed cells too: from every ⊤
    state (t, s, q_j) in the table, every action of j against τ[j]'s support and every composed
    successor s' of that pair lead to a ⊤ state in the table (the certificate's graph punishes
    there); without the sets, some of them are missing."""
    from tests.certificate.random_games import verified_on_a_factored_estimate

    punishment, verdict, sets = verified_on_a_factored_estimate(seed, base)
    model = punishment.model
    with_sets, without = nash_policy_of(verdict, punishment, sets), nash_policy_of(verdict, punishment)
    composed = ~np.asarray(sets.observed)
    index = {x: k for k, x in enumerate(model.states)}
    missing_without = 0
    for j, (table, punisher) in enumerate(zip(with_sets.punishments, punishment.deviated_values)):
        for (t, state, q), dist in table.items():
            if t + 1 >= model.horizon:
                continue
            s = index[state]
            q2 = int(punisher.next_q[q, s])
            for coalition in dist:
                for a_j in range(model.action_sizes[j]):
                    f = s * model.num_joint_actions + model.joint_action_index((*coalition[:j], a_j, *coalition[j:]))
                    for c in range(int(sets.ptr[f]), int(sets.ptr[f + 1])):
                        if composed[c]:
                            key = (t + 1, model.states[int(sets.cells[c])], q2)
                            assert key in table
                            missing_without += key not in without.punishments[j]
    assert missing_without > 0
