"""Planned candidates (search/planner/): promise keeping on a hand-solved game, soundness on random games.

Oracles: the hand-derived equilibrium of ``PromiseGame`` below; on random small games with
M̃ = M, VERIFYNASH on M̃ and the exact evaluator on the true model (Thm. 6.8: the punishment
game's values are the policy's exact values when the model is exact).
"""

from __future__ import annotations

import copy
import itertools
import json
from typing import Any

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import PolicyFormatError, achieve, policy_from_json
from marl_spec.evaluation import exact_scores
from marl_spec.markov.empirical import EmpiricalGame
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.policy_schema import seal
from marl_spec.search import Candidate, high_nash_search, punishment_strategy, verify_candidate
from marl_spec.search.planned_policy import PLAN_VERSION, PlanTables
from marl_spec.search.planner import PlannerConfig, plan_candidates
from marl_spec.search.planner.thresholds import best_other
from marl_spec.spectrl.predicates import Atom
from marl_spec.spectrl.reward_machine import reward_machine

from ...toy_games import ResetToInitial


class TableGame(ResetToInitial):
    """A game given by a transition table {state: {joint action: {next state: probability}}}."""

    def __init__(
        self,
        table: dict[int, dict[tuple[int, ...], dict[int, float]]],
        agents: list[str],
        horizon: int,
        actions: int = 2,
    ) -> None:
        self.table = table
        self.possible_agents = list(agents)
        self.agents = list(agents)
        self.horizon = horizon
        self._actions = actions
        self.initial_state = 0
        self.state = 0
        self.np_random = np.random.default_rng(0)
        self.metadata = {"name": "table"}

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(self._actions)

    def transition_distribution(self, s: int, a: tuple[int, ...]) -> dict[int, float]:
        return dict(self.table[s][tuple(int(x) for x in a)])

    def step(self, actions: dict[str, int]) -> Any:
        dist = self.transition_distribution(self.state, tuple(actions[a] for a in self.possible_agents))
        keys = sorted(dist)
        self.state = keys[int(self.np_random.choice(len(keys), p=[dist[k] for k in keys]))]
        obs = {a: self.state for a in self.agents}
        zero = {a: 0.0 for a in self.agents}
        no = {a: False for a in self.agents}
        return obs, zero, no, no, {a: {} for a in self.agents}

    def snapshot(self) -> int:
        return self.state

    def restore(self, state: int) -> None:
        self.state = state


def exact_model(game: TableGame, scale: int = 1000) -> EmpiricalGame:
    """M̃ = M: an EmpiricalGame whose counts are the true probabilities × ``scale`` (exact for multiples of 1/scale)."""
    n = len(game.possible_agents)
    joint = list(itertools.product(range(game._actions), repeat=n))
    states = sorted(game.table)
    nxt, cnt = [], []
    for s in states:
        rn, rc = [], []
        for a in joint:
            dist = game.table[s][a]
            keys = sorted(dist)
            rn.append(np.array([states.index(k) for k in keys], dtype=np.int64))
            rc.append(np.array([round(dist[k] * scale) for k in keys], dtype=np.int64))
        nxt.append(rn)
        cnt.append(rc)
    return EmpiricalGame(
        list(game.possible_agents), (game._actions,) * n, joint, states, game.horizon, scale, nxt, cnt, 0
    )


# PromiseGame: A (agent 0) and B (agent 1), H = 2. At s0 the plan (wait, go) moves B on (s1, w.p. 0.9)
# or not (s2, w.p. 0.1); A rushing wins at once w.p. 0.05. In s1 B wins surely with (0, 1) and A
# half the time with (1, 0); in s2 B wins w.p. 0.5, A w.p. 0.4. Everything else lands in the dead
# state 5. Best welfare: B in both branches (J_A = 0, J_B = 0.95) — but A gains 0.05 by rushing,
# more than ε − δ = 0.04. The equilibrium pays A in the cheap branch: s1 → B, s2 → A, so
# J_A = 0.1 · 0.4 = 0.04, J_B = 0.9, welfare 0.47 and A's gain 0.01.
S0, S1, S2, WON_A, WON_B, DEAD = range(6)
PROMISE_TABLE: dict[int, dict[tuple[int, ...], dict[int, float]]] = {
    S0: {
        (0, 1): {S1: 0.9, S2: 0.1},
        (1, 1): {WON_A: 0.05, DEAD: 0.95},
        (1, 0): {WON_A: 0.05, DEAD: 0.95},
        (0, 0): {DEAD: 1.0},
    },
    S1: {(0, 1): {WON_B: 1.0}, (1, 0): {WON_A: 0.5, DEAD: 0.5}, (1, 1): {DEAD: 1.0}, (0, 0): {DEAD: 1.0}},
    S2: {(0, 1): {WON_B: 0.5, DEAD: 0.5}, (1, 0): {WON_A: 0.4, DEAD: 0.6}, (1, 1): {DEAD: 1.0}, (0, 0): {DEAD: 1.0}},
}
for _s in (WON_A, WON_B, DEAD):
    PROMISE_TABLE[_s] = {a: {_s: 1.0} for a in itertools.product(range(2), repeat=2)}
PROMISE_SPECS = {
    "A": achieve(Atom("won_A", lambda s: 1.0 if s == WON_A else -1.0)),
    "B": achieve(Atom("won_B", lambda s: 1.0 if s == WON_B else -1.0)),
}


def _plan(
    game: TableGame, specs: dict[str, Any], model: EmpiricalGame, margin: float, config: PlannerConfig | None = None
) -> tuple[list[Any], PunishmentGames]:
    games = PunishmentGames.solve(model, [reward_machine(specs[a]) for a in game.possible_agents], ZeroSumSolver())
    return plan_candidates(model, games.machines, games.tops, margin=margin, labels=games.labels, config=config), games


def _verify(plan: Any, games: PunishmentGames, margin: float) -> Any:
    cand = Candidate(source="planned", rank=0, policy=plan.policy, welfare=plan.welfare, scores=plan.scores)
    return verify_candidate(cand, games, epsilon=margin + 0.01, delta=0.01)


def test_promise_game_equilibrium_is_the_hand_derived_one() -> None:
    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    model = exact_model(game)
    cands, games = _plan(game, PROMISE_SPECS, model, margin=0.04)
    best = cands[0]
    assert best.scores["A"] == pytest.approx(0.04)
    assert best.scores["B"] == pytest.approx(0.9)
    assert best.welfare == pytest.approx(0.47)
    verdict = _verify(best, games, 0.04)
    assert verdict.accepted
    assert verdict.scores == pytest.approx((0.04, 0.9))
    assert verdict.deviations == pytest.approx((0.05, 0.9))
    ev = exact_scores(game, PROMISE_SPECS, punishment_strategy(verdict, games))
    assert ev.welfare == pytest.approx(0.47)
    assert ev.epsilon_min == pytest.approx(0.01)


def test_without_promise_levels_backward_induction_loses_the_equilibrium() -> None:
    """The failure promise keeping fixes: plain backward induction gives the branches to B, then
    finds (wait, go) infeasible at the root and falls back to A's rush (welfare 0.025)."""
    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    cands, _ = _plan(game, PROMISE_SPECS, exact_model(game), margin=0.04, config=PlannerConfig(levels=()))
    assert cands[0].welfare == pytest.approx(0.025)


def test_search_rejects_the_rushing_path_candidates_and_accepts_the_planned_one() -> None:
    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    rushing = 0
    for seed in range(4):  # (whether Q-learning finds A's rush within 2000 steps depends on the seed)
        paths = high_nash_search(game, PROMISE_SPECS, seed=seed, edge_steps=2000, rollouts=200, samples_per_pair=400,
                                 candidates="paths")
        high = [c for c in paths.candidates if c["welfare"] > 0.1]
        rushing += len(high)
        assert not any(c["accepted"] for c in high)  # A's rush: B could do better, not an equilibrium
        assert not paths.found or paths.welfare < 0.1  # (a low candidate may fail too: A's 5 % rush, 400 draws)
    assert rushing > 0
    planned = high_nash_search(game, PROMISE_SPECS, seed=0, samples_per_pair=400, candidates="planned")
    assert planned.found and planned.candidates[0]["source"] == "planned"
    assert planned.samples["enumeration"] == 0
    assert planned.welfare > paths.welfare + 0.1
    ev = exact_scores(game, PROMISE_SPECS, planned.policy)
    assert ev.welfare == pytest.approx(0.47, abs=0.03)
    assert ev.epsilon_min <= 0.05


@st.composite
def random_games(draw: Any) -> tuple[TableGame, dict[str, Any], int]:
    """2-3 agents, 2 actions each, 3-5 states, H = 2-3, probabilities in multiples of 1/4; M̃ = M from
    4 or 24 samples per pair (with 4, counts of 1 and so Good–Turing mass and large standard errors)."""
    n = draw(st.integers(2, 3))
    num_s = draw(st.integers(3, 5))
    horizon = draw(st.integers(2, 3))
    table: dict[int, dict[tuple[int, ...], dict[int, float]]] = {}
    for s in range(num_s):
        table[s] = {}
        for a in itertools.product(range(2), repeat=n):
            k = draw(st.integers(1, 2))
            succ = draw(st.lists(st.integers(0, num_s - 1), min_size=k, max_size=k, unique=True))
            if k == 1:
                table[s][a] = {succ[0]: 1.0}
            else:
                w = draw(st.integers(1, 3)) / 4
                table[s][a] = {succ[0]: w, succ[1]: 1 - w}
    agents = [f"p{i}" for i in range(n)]
    goals = draw(st.lists(st.sets(st.integers(0, num_s - 1), min_size=1, max_size=2), min_size=n, max_size=n))
    specs = {
        a: achieve(Atom(f"goal{i}", lambda s, g=frozenset(goal): 1.0 if s in g else -1.0))
        for i, (a, goal) in enumerate(zip(agents, goals))
    }
    return TableGame(table, agents, horizon), specs, draw(st.sampled_from([4, 24]))


@st.composite
def race_games(draw: Any) -> tuple[TableGame, dict[str, Any], int]:
    """Races, where deviations pay: in each of 2-3 open states an agent that pushes (action 1) alone
    wins w.p. q_i; if several push, each wins w.p. c / #pushers; otherwise the race goes on to a drawn
    open state. Wins are absorbing and exclusive, so whoever the plan makes wait would like to push."""
    n = draw(st.integers(2, 3))
    m = draw(st.integers(2, 3))
    horizon = draw(st.integers(2, 3))
    win = {i: m + i for i in range(n)}
    table: dict[int, dict[tuple[int, ...], dict[int, float]]] = {}
    for s in range(m):
        table[s] = {}
        q = [draw(st.integers(1, 3)) / 4 for _ in range(n)]
        c = draw(st.integers(1, 3)) / 4
        for a in itertools.product(range(2), repeat=n):
            pushers = [i for i in range(n) if a[i] == 1]
            nxt = draw(st.integers(0, m - 1))
            if not pushers:
                table[s][a] = {nxt: 1.0}
            elif len(pushers) == 1:
                table[s][a] = {win[pushers[0]]: q[pushers[0]], nxt: 1 - q[pushers[0]]}
            else:
                table[s][a] = {**{win[i]: c / len(pushers) for i in pushers}, nxt: 1 - c}
    for w in win.values():
        table[w] = {a: {w: 1.0} for a in itertools.product(range(2), repeat=n)}
    agents = [f"p{i}" for i in range(n)]
    specs = {a: achieve(Atom(f"won{i}", lambda s, w=win[i]: 1.0 if s == w else -1.0)) for i, a in enumerate(agents)}
    return TableGame(table, agents, horizon), specs, 24  # probabilities in 24ths


@settings(max_examples=25, deadline=None)
@given(
    st.one_of(random_games(), race_games()), st.sampled_from([0.0, 0.04, 0.2]),
    st.sampled_from([PlannerConfig(), PlannerConfig(confidence=2.0), PlannerConfig(smoothing=False)]),
)
def test_planned_candidates_are_equilibria_of_the_model_they_were_planned_on(
    case: Any, margin: float, config: PlannerConfig
) -> None:
    """Whatever the planner's own (smoothed, pessimistic) values, what it returns passes VERIFYNASH on M̃."""
    game, specs, scale = case
    model = exact_model(game, scale=scale)
    cands, games = _plan(game, specs, model, margin=margin, config=config)
    for cand in cands:
        verdict = _verify(cand, games, margin)
        assert verdict.accepted
        assert list(verdict.scores) == pytest.approx(list(cand.scores.values()), abs=1e-9)
        ev = exact_scores(game, specs, punishment_strategy(verdict, games))
        assert [ev.scores[a] for a in game.possible_agents] == pytest.approx(list(verdict.scores), abs=1e-9)
        assert ev.epsilon_min <= margin + 1e-9


def test_intersection_phi2_planned_candidate_beats_the_path_policies() -> None:
    """§6.8's example: the blue car waits in the crossing for the cars behind it (welfare ≈ 0.75 on M̃),
    which no path policy does (they reach 0.50)."""
    import games

    sc = games.scenario("intersection", 2)
    result = high_nash_search(sc.game, sc.specs, seed=0, candidates="planned", samples_per_pair=100)
    assert result.found
    assert result.welfare > 0.6
    assert result.samples["enumeration"] == 0
    assert result.samples["total"] == result.samples["estimation"]


def test_planned_policy_json_round_trip_keeps_every_node_and_value() -> None:
    from marl_spec.nash import NashPolicy

    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    model = exact_model(game)
    cands, games = _plan(game, PROMISE_SPECS, model, margin=0.04)
    nash = punishment_strategy(_verify(cands[0], games, 0.04), games)
    data = json.loads(json.dumps(cands[0].policy.to_json()))
    assert data["plan_version"] == PLAN_VERSION
    back = policy_from_json(data, game)
    assert back.tables == cands[0].policy.tables
    rebuilt = NashPolicy(back, nash.machines, nash.punishments)
    assert exact_scores(game, PROMISE_SPECS, rebuilt).scores == exact_scores(game, PROMISE_SPECS, nash).scores


@pytest.fixture(scope="module")
def promise_plan_json() -> dict[str, Any]:
    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    cands, _ = _plan(game, PROMISE_SPECS, exact_model(game), margin=0.04)
    return json.loads(json.dumps(cands[0].policy.to_json()))


def _resealed(data: dict[str, Any], edit: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    edit(out)
    return seal(out)


def test_a_version_1_plan_is_refused_with_the_way_out(promise_plan_json: dict[str, Any]) -> None:
    def as_version_1(d: dict[str, Any]) -> None:  # what plan_version 1 wrote: one successor map per node
        for key in ["plan_version", "root", *PlanTables.arrays()]:
            del d[key]
        d.update({"t": [0], "state": [0], "action": [1], "succ_offsets": [0, 0], "succ_state": [], "succ_node": []})

    with pytest.raises(
        PolicyFormatError, match=r"policy\.plan_version: expected PlannedPolicy tables of version 2 \(rerun the search"
    ):
        policy_from_json(_resealed(promise_plan_json, as_version_1), None)


@pytest.mark.parametrize(
    ("edit", "path"),
    [
        (lambda d: d["node_action"].__setitem__(0, 4), r"policy\.node_action\[0\]"),
        (lambda d: d["node_state"].__setitem__(0, 99), r"policy\.node_state\[0\]"),
        (
            lambda d: d["node_offsets"].__setitem__(1, d["node_offsets"][-1] + 1),
            r"policy\.node_offsets: expected non-decreasing",
        ),
        (lambda d: d.__setitem__("root", 10**6), r"policy\.root"),
        (lambda d: d["node_q"].__setitem__(0, True), r"policy\.node_q\[0\]"),
        (lambda d: d["states"].append(d["states"][0]), r"policy\.states\[\d+\]: expected each state once"),
    ],
)
def test_plan_schema_errors_name_the_json_path(promise_plan_json: dict[str, Any], edit: Any, path: str) -> None:
    with pytest.raises(PolicyFormatError, match=path):
        policy_from_json(_resealed(promise_plan_json, edit), None)


def test_an_edited_plan_is_refused_by_its_checksum(promise_plan_json: dict[str, Any]) -> None:
    data = copy.deepcopy(promise_plan_json)
    data["node_action"][0] = 1 - data["node_action"][0]
    with pytest.raises(PolicyFormatError, match="checksum"):
        policy_from_json(data, None)


# SmoothingGame: A and B, H = 1, both want to reach G. M̃'s samples: (0, 0) "steady" reaches G 17
# times in 20 (X otherwise), (1, 1) "fast" 9 times in 10 (X once); a lone mover lands in D. Fast
# looks better (0.9 > 0.85), but one of its ten samples met something new (Good–Turing unseen mass
# 1/10), while steady's twenty did not. With smoothing the planner moves that mass to the mean over
# s₀'s successors under any action (G, X, D: welfare 2/3 for the pair): fast is worth
# 0.9 · 1.8 + 0.1 · 2/3 = 1.687 < 1.7 = steady. In the real game fast crashes (D) w.p. 0.1.
G, X, D = 1, 2, 3
SMOOTHING_TRUE = {
    0: {(0, 0): {G: 0.85, X: 0.15}, (1, 1): {G: 0.8, X: 0.1, D: 0.1}, (0, 1): {D: 1.0}, (1, 0): {D: 1.0}},
    **{s: {a: {s: 1.0} for a in itertools.product(range(2), repeat=2)} for s in (G, X, D)},
}
SMOOTHING_SPECS = {a: achieve(Atom("at_goal", lambda s: 1.0 if s == G else -1.0)) for a in ("A", "B")}


def _smoothing_model() -> EmpiricalGame:
    joint = list(itertools.product(range(2), repeat=2))
    counts = {(0, 0): {G: 17, X: 3}, (1, 1): {G: 9, X: 1}, (0, 1): {D: 20}, (1, 0): {D: 20}}
    nxt, cnt = [[] for _ in range(4)], [[] for _ in range(4)]
    for a in joint:
        nxt[0].append(np.array(sorted(counts[a]), dtype=np.int64))
        cnt[0].append(np.array([counts[a][k] for k in sorted(counts[a])], dtype=np.int64))
        for s in (G, X, D):
            nxt[s].append(np.array([s], dtype=np.int64))
            cnt[s].append(np.array([20], dtype=np.int64))
    return EmpiricalGame(["A", "B"], (2, 2), joint, [0, G, X, D], 1, 20, nxt, cnt, 0)


@pytest.mark.parametrize(("smoothing", "action", "welfare"), [(False, (1, 1), 0.9), (True, (0, 0), 0.85)])
def test_smoothing_trusts_less_the_pair_whose_samples_met_something_new(
    smoothing: bool, action: tuple[int, int], welfare: float
) -> None:
    game = TableGame(SMOOTHING_TRUE, ["A", "B"], horizon=1)
    config = PlannerConfig(confidence=0.0, smoothing=smoothing)
    cands, games = _plan(game, SMOOTHING_SPECS, _smoothing_model(), margin=0.04, config=config)
    best = cands[0]
    assert best.policy.action(best.policy.initial_memory(), 0) == action
    assert best.welfare == pytest.approx(welfare)  # the candidate's welfare is M̃'s, never the pessimistic one
    verdict = _verify(best, games, 0.04)
    assert verdict.accepted
    ev = exact_scores(game, SMOOTHING_SPECS, punishment_strategy(verdict, games))
    assert ev.welfare == pytest.approx(0.85 if smoothing else 0.8)


class _WithoutIndexed:
    """The same planned policy without its ``indexed`` capability (σ and α asked one key at a time)."""

    def __init__(self, policy: Any) -> None:
        self._policy = policy

    def __getattr__(self, name: str) -> Any:
        if name == "indexed":
            raise AttributeError(name)
        return getattr(self._policy, name)


def _check_indexed(model: EmpiricalGame, games: PunishmentGames, cands: list[Any]) -> None:
    from marl_spec.nash.punishment import support_graph

    states = model.states
    for cand in cands:
        policy = cand.policy
        ix = policy.indexed(states)
        ids = {ix.memory(i): i for i in range(ix.num_memories)}
        assert ix.memory(ix.first(0)) == policy.read_first(policy.initial_memory(), states[0])
        m, s, s2 = (
            x.ravel()
            for x in np.meshgrid(
                np.arange(ix.num_memories), np.arange(len(states)), np.arange(len(states)), indexing="ij"
            )
        )
        assert ix.action(m, s).tolist() == [
            policy.action_index(ix.memory(a), states[b]) for a, b in zip(m.tolist(), s.tolist())
        ]
        want = [
            ids[policy.advance(ix.memory(a), states[b], states[c])]
            for a, b, c in zip(m.tolist(), s.tolist(), s2.tolist())
        ]
        assert ix.advance(m, s, s2).tolist() == want
        fast = support_graph(model, policy, games.machines, games.labels)
        slow = support_graph(model, _WithoutIndexed(policy), games.machines, games.labels)
        assert fast.layers == slow.layers
        for name in ("state", "action", "source", "target", "prob"):
            for x, y in zip(getattr(fast, name), getattr(slow, name)):
                np.testing.assert_array_equal(x, y)


@settings(max_examples=20, deadline=None)
@given(st.one_of(random_games(), race_games()), st.sampled_from([0.0, 0.04]))
def test_indexed_plan_answers_as_the_plan_does(case: Any, margin: float) -> None:
    """``PlannedPolicy.indexed``: σ and α on arrays equal ``action_index`` and ``advance`` for every
    memory and pair of states, and the support graph built with it is the one built without."""
    game, specs, scale = case
    model = exact_model(game, scale=scale)
    cands, games = _plan(game, specs, model, margin=margin)
    _check_indexed(model, games, cands)


def test_indexed_plan_follows_the_promise_plans_exception() -> None:
    """The promise game's plan keeps its promise through an exception (a successor to another option)."""
    game = TableGame(PROMISE_TABLE, ["A", "B"], horizon=2)
    model = exact_model(game)
    cands, games = _plan(game, PROMISE_SPECS, model, margin=0.04)
    assert cands[0].policy.tables.exception_plan
    _check_indexed(model, games, cands)


@pytest.mark.parametrize("sizes", [(5, 5), (2, 3), (3, 2, 4), (2,)])
def test_best_other_is_the_best_other_action_of_the_agent(sizes: tuple[int, ...]) -> None:
    rng = np.random.default_rng(0)
    joint = list(itertools.product(*(range(k) for k in sizes)))
    w = rng.integers(0, 3, size=(6, len(joint))).astype(np.float64)  # ties between actions
    w[rng.random(w.shape) < 0.1] = -np.inf
    for j in range(len(sizes)):
        want = np.array([[max((w[r, b] for b, other in enumerate(joint)
                               if other[j] != a[j] and all(other[k] == a[k] for k in range(len(sizes)) if k != j)),
                              default=-np.inf) for a in joint] for r in range(len(w))])
        np.testing.assert_array_equal(best_other(w, sizes, j), want)

