"""Bring your own game: two robots in a narrow corridor, written from scratch.

Two robots start at opposite ends of a one-lane corridor and each must reach the other end.
The corridor is too narrow to pass except at a *passing bay* beside cell 2, so one robot has to
step aside and let the other through. Layout (cells 0 and 5 are docks, where any number of
robots may wait; cells 1-4 hold one robot)::

    dock 0 | 1 | 2 | 3 | 4 | dock 5        robot "left"  starts at 0, wants to reach 5
                [bay]                       robot "right" starts at 5, wants to reach 0

This file shows everything a game needs to be searched by marl_spec:

1. a PettingZoo ``ParallelEnv`` with ``Discrete`` action spaces (``reset``, ``step``, spaces);
2. ``horizon`` (H) and ``snapshot()`` / ``restore(state)`` (Assumption 6.1: the algorithm may
   resume from any state it has seen);
3. a ``predicates`` registry that the spec parser resolves names through;
4. optionally ``transition_distribution(state, joint_action)``, the exact model, which enables
   exact evaluation; ``step`` then samples from that same table, so the two cannot drift, and
   the search's sampler draws from the table directly (every draw still counted as a step).

    python examples/custom_game.py           # published-size budgets (a few seconds)
    python examples/custom_game.py --fast    # small budgets, for the smoke test
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

import marl_spec
from games.conformance import model_agreement_test, restorable_game_test
from marl_spec import predicate

# Actions. Action 0 matters: it is what learned policies play in states they never visited, and
# Q-learning breaks ties toward it, so make it the natural default (here: keep going).
FORWARD, STAY, BAY = 0, 1, 2  # BAY steps into the bay from cell 2, or back out to cell 2
BAY_CELL = 2  # the corridor cell the bay is attached to
IN_BAY = 6  # position code of "in the bay"
DOCKS = (0, 5)


class CorridorEnv(ParallelEnv):
    """Two robots crossing a narrow corridor from opposite ends (a PettingZoo ``ParallelEnv``).

    State (the snapshot): ``(pos_left, pos_right, crashed)``; positions 0..5, or 6 in the bay.
    Each move succeeds with probability ``1 - slip`` (else the robot stays). A crash (both
    robots in the same corridor cell, both in the bay, or swapping cells) is absorbing.
    """

    metadata = {"name": "corridor_v0", "render_modes": []}

    def __init__(self, slip: float = 0.1, horizon: int = 14) -> None:
        self.possible_agents = ["left", "right"]
        self.agents: list[str] = []
        self.horizon = horizon  # H: trajectories are s_0 ... s_H
        self.slip = slip
        self.direction = {"left": +1, "right": -1}
        self.goal = {"left": 5, "right": 0}
        self.initial_state = (0, 5, 0)  # exact evaluation starts here
        self.predicates = _predicates(self)  # the registry the spec parser reads
        self._state = self.initial_state
        self._t = 0
        self.np_random = np.random.default_rng()

    # -- PettingZoo spaces -------------------------------------------------------------
    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(3)

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        return gymnasium.spaces.MultiDiscrete([7, 7, 2])

    # -- the exact model: P(s, a, .) ------------------------------------------------------
    def _intended(self, agent: str, pos: int, action: int) -> int:
        """Where ``agent`` ends up at ``pos`` under ``action`` if the move does not slip."""
        if action == BAY:
            return IN_BAY if pos == BAY_CELL else (BAY_CELL if pos == IN_BAY else pos)
        if action == FORWARD and pos != self.goal[agent]:
            start = BAY_CELL if pos == IN_BAY else pos
            return start + self.direction[agent]
        return pos

    def transition_distribution(self, state: Any, joint_action: Any) -> dict[tuple[int, int, int], float]:
        """``{next_state: probability}`` for a joint action (a tuple in agent order or a dict)."""
        if isinstance(joint_action, dict):
            joint_action = tuple(joint_action[a] for a in self.possible_agents)
        p_left, p_right, crashed = state
        if crashed:
            return {state: 1.0}
        # independent slips: each robot moves as intended with probability 1 - slip
        outcomes: dict[tuple[int, int, int], float] = {}
        left_moves = {self._intended("left", p_left, joint_action[0]): 1 - self.slip}
        left_moves[p_left] = left_moves.get(p_left, 0.0) + self.slip
        right_moves = {self._intended("right", p_right, joint_action[1]): 1 - self.slip}
        right_moves[p_right] = right_moves.get(p_right, 0.0) + self.slip
        for new_left, pl in left_moves.items():
            for new_right, pr in right_moves.items():
                same_cell = new_left == new_right and new_left not in DOCKS
                swapped = (new_left, new_right) == (p_right, p_left) and p_left != p_right
                nxt = (new_left, new_right, int(same_cell or swapped))
                outcomes[nxt] = outcomes.get(nxt, 0.0) + pl * pr
        return outcomes

    # -- Assumption 6.1 --------------------------------------------------------------------
    def snapshot(self) -> tuple[int, int, int]:
        return self._state  # hashable, immutable and complete: everything step() reads

    def restore(self, state: tuple[int, int, int]) -> dict[str, np.ndarray]:
        self._state = tuple(int(x) for x in state)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._observations()

    # -- the PettingZoo API ----------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)  # all env randomness goes through this
        return self.restore(self.initial_state), {a: {} for a in self.possible_agents}

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        dist = self.transition_distribution(self._state, actions)  # sample from the model itself
        outcomes = list(dist)
        self._state = outcomes[self.np_random.choice(len(outcomes), p=list(dist.values()))]
        self._t += 1
        done = self._t >= self.horizon
        agents = list(self.agents)
        if done:
            self.agents = []
        rewards = {a: 0.0 for a in agents}  # no rewards: the specs define the goals
        terminations = {a: False for a in agents}
        truncations = {a: done for a in agents}  # every episode is cut at the horizon
        return self._observations(agents), rewards, terminations, truncations, {a: {} for a in agents}

    def _observations(self, agents: list[str] | None = None) -> dict[str, np.ndarray]:
        return {a: np.array(self._state, dtype=np.int64) for a in (agents or self.agents)}


def _predicates(env: CorridorEnv) -> dict[str, marl_spec.PredicateFactory]:
    """Atomic predicates over snapshots. Each returns a *quantitative* value: > 0 means true."""

    def robot(name: Any) -> int:
        if name not in env.possible_agents:
            raise marl_spec.PredicateArgumentError(f"robot must be one of {env.possible_agents}, got {name!r}")
        return env.possible_agents.index(name)

    @predicate("at_goal", "robot", doc="the robot has reached the far dock")
    def at_goal(name: Any):  # noqa: ANN202
        i, goal = robot(name), env.goal[name]
        # 1 at the goal, <= 0 elsewhere (minus the distance still to go)
        return lambda s: 1.0 - abs(goal - (BAY_CELL if s[i] == IN_BAY else s[i]))

    # Not used by the specs below; try e.g. "(achieve in_bay(right) ; achieve at_goal(right)) ensuring safe".
    @predicate("in_bay", "robot", doc="the robot is in the passing bay")
    def in_bay(name: Any):  # noqa: ANN202
        i = robot(name)
        return lambda s: 1.0 if s[i] == IN_BAY else -1.0

    @predicate("safe", doc="no crash has happened")
    def safe():  # noqa: ANN202
        return lambda s: -1.0 if s[2] else 1.0

    return {f.name: f for f in (at_goal, in_bay, safe)}


def main() -> None:
    parser = argparse.ArgumentParser(description="Search a hand-written corridor game.")
    parser.add_argument("--fast", action="store_true", help="small budgets (quicker, less accurate)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = CorridorEnv()
    # Check the protocol first: snapshot/restore round trips, seeding, and that step() agrees with
    # transition_distribution (these are the checks the built-in games pass; they raise AssertionError).
    restorable_game_test(env)
    model_agreement_test(env, (1, 4, 0), (FORWARD, FORWARD), n=2000)
    print("conformance checks passed")
    # Specs in the SPECTRL text syntax; the parser resolves names through env.predicates.
    specs = {
        "left": marl_spec.parse_spec("achieve at_goal(left) ensuring safe", env),
        "right": marl_spec.parse_spec("achieve at_goal(right) ensuring safe", env),
    }
    for agent, spec in specs.items():
        print(f"{agent}: {spec}  (abstract graph: {marl_spec.abstract_graph(spec).num_vertices} vertices)")

    budgets = dict(edge_steps=10_000, rollouts=100, samples_per_pair=100) if args.fast else {}
    result = marl_spec.high_nash_search(env, specs, seed=args.seed, **budgets)
    print(result.summary())
    if result.found:
        # Exact evaluation on the true model (it needs transition_distribution).
        ev = marl_spec.evaluate(env, specs, result.policy)
        scores = {agent: round(v, 3) for agent, v in ev.scores.items()}
        print(f"exact: welfare {ev.welfare:.3f}, scores {scores}, epsilon_min {ev.epsilon_min:.4f}")
        # Who yields? Play π ⋈ τ once: the policy's memory must see every state and joint action.
        rng = np.random.default_rng(args.seed)
        env.reset(seed=args.seed)
        state, memory, used_bay = env.snapshot(), result.policy.initial_memory(), set()
        for t in range(env.horizon):
            actions = result.policy.sample(memory, state, t, rng)
            env.step(actions)
            memory = result.policy.next_memory(memory, state, actions, env.snapshot(), t)
            state = env.snapshot()
            used_bay |= {agent for i, agent in enumerate(env.possible_agents) if state[i] == IN_BAY}
        print(f"one rollout: final state {state}; robot(s) that waited in the bay: {sorted(used_bay) or 'none'}")


if __name__ == "__main__":
    main()
