"""An OpenSpiel game searched by marl_spec: two players crossing a grid in ``pathfinding``.

OpenSpiel's ``pathfinding`` is a simultaneous-move grid game: each player walks (stay, left,
up, right, down) from its start (``a``, ``b``) to its destination (``A``, ``B``); when players
contend for a cell, a chance node decides the order in which their moves resolve. The adapter
(``marl_spec.adapters.openspiel``) turns it into a game of marl_spec's protocol, with predicates
written as functions of the pyspiel state.

    pip install "marl-spec[openspiel]"
    python examples/openspiel_pathfinding.py                    # the grid below
    python examples/openspiel_pathfinding.py --grid "a.B/.../b.A" --horizon 8
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import marl_spec
from marl_spec.adapters.openspiel import agent_index, assert_markov, from_openspiel, plane_cells

GRID = "a..*B/.*.../b...A"
"""Rows separated by '/': '*' is a wall, a/b the starts, A/B the destinations."""


def at_goal(state: Any, player: str) -> bool:
    """the player stands on its destination"""
    n = state.get_game().num_players()
    p = agent_index(player, n)
    # the observation planes of pathfinding: n player planes, n start planes, n destination planes, ...
    return plane_cells(state, p) == plane_cells(state, 2 * n + p)


def main() -> None:
    parser = argparse.ArgumentParser(description="Search OpenSpiel's pathfinding with marl_spec.")
    parser.add_argument("--grid", default=GRID, help="the grid, rows separated by '/'")
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    # The game's own horizon (1000 by default) stays far beyond H: a step counter the snapshot
    # does not hold would make the snapshots non-Markov.
    game = from_openspiel("pathfinding", {"grid": args.grid.replace("/", "\n")}, predicates={"at_goal": at_goal},
                          horizon=args.horizon)
    print(f"Markov check: {assert_markov(game, depth=3, histories=2)} comparisons, no mismatch")
    specs = {agent: marl_spec.parse_spec(f"achieve at_goal({agent})", game) for agent in game.possible_agents}
    start = time.perf_counter()
    result = marl_spec.high_nash_search(game, specs, seed=args.seed)
    print(result.summary())
    print(f"search: {time.perf_counter() - start:.1f} s")
    if result.found:
        exact = marl_spec.evaluate(game, specs, result.policy, exact=True)
        bound = "n/a" if result.epsilon_bound is None else f"{result.epsilon_bound:.4f}"
        print(f"exact: welfare {exact.welfare:.3f}, epsilon_min {exact.epsilon_min:.4f} (certified bound {bound})")


if __name__ == "__main__":
    main()
