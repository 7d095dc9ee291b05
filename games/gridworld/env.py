"""Gridworld (thesis §6.7.1).

Two agents on a 4×4 grid of cells (row, col); row is vertical: (0,0) is bottom-left,
(0,3) bottom-right, (3,0) top-left, (3,3) top-right. Agent 0 starts at (0,0), agent 1 at
(3,3). Actions: 0 stay, 1 up (+1,0), 2 right (0,+1), 3 down (−1,0), 4 left (0,−1);
positions are clipped to the grid. With probability ``noise`` (0.2) an agent's action is
replaced by one drawn uniformly from all 5, independently per agent (so the intended move
happens with probability 0.84). Both agents move simultaneously; a **collision** is both
agents in the same cell (passing through each other is not one). 256 reachable states,
25 joint actions. The horizon depends on the specification (20, 20, 30, 40, 45).

Snapshot: ``((row_0, col_0), (row_1, col_1))``; observation ``[r0, c0, r1, c1]``.

Predicates (published quantitative semantics, > 0 iff true):

- ``at(i, cell)``: agent i is at ``cell = (row, col)`` (``1 - Manhattan distance``);
- ``safe``: no two agents share a cell (the Manhattan distance between the agents; the
  minimum over pairs if there are more than two).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt

from marl_spec.errors import PredicateArgumentError
from marl_spec.spectrl.predicates import ListArg, PredicateFactory, predicate

from .._base import OwnComponentMoves, TabularParallelEnv, check_probability, resolve_agent
from .._frames import cell_frame

__all__ = ["GridworldEnv", "make", "STAY", "UP", "RIGHT", "DOWN", "LEFT", "MOVES"]

STAY, UP, RIGHT, DOWN, LEFT = range(5)
MOVES: tuple[tuple[int, int], ...] = ((0, 0), (1, 0), (0, 1), (-1, 0), (0, -1))
"""(Δrow, Δcol) of each action."""

Cell = tuple[int, int]
State = tuple[Cell, ...]


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


class GridworldEnv(OwnComponentMoves, TabularParallelEnv):
    """The Gridworld game as a PettingZoo ``ParallelEnv`` with an exact model.

    Args:
        rows, cols: grid size (4 × 4).
        starts: start cell of each agent (((0, 0), (3, 3))); the number of agents is its length.
        noise: probability that an agent's action is replaced by a uniformly random one (0.2).
        horizon: H (20; the specs use 20, 20, 30, 40, 45).

    Example:
        >>> env = GridworldEnv()
        >>> dist = env.transition_distribution(((0, 0), (3, 3)), (UP, STAY))
        >>> round(dist[((1, 0), (3, 3))], 4), round(dist[((0, 0), (3, 3))], 4)
        (0.7728, 0.1104)
    """

    metadata: dict[str, Any] = {"name": "gridworld_v0", "render_modes": ["rgb_array"]}
    default_edge_steps: int = 600_000
    """Q-learning steps per product edge used for the published Gridworld figures."""

    def __init__(
        self,
        *,
        rows: int = 4,
        cols: int = 4,
        starts: Sequence[Sequence[int]] = ((0, 0), (3, 3)),
        noise: float = 0.2,
        horizon: int = 20,
        render_mode: str | None = None,
    ) -> None:
        for name, value in (("rows", rows), ("cols", cols)):
            if not _is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.rows, self.cols = int(rows), int(cols)
        self.noise = check_probability(noise, "noise")
        starts = tuple(tuple(cell) for cell in starts)
        self.n = len(starts)
        if self.n < 1:
            raise ValueError("the gridworld needs at least one agent (starts is empty)")
        space = gymnasium.spaces.MultiDiscrete([self.rows, self.cols] * self.n, dtype=np.int64)
        self._setup(self.n, len(MOVES), space, horizon, starts, render_mode)
        self.predicates: dict[str, PredicateFactory] = _make_predicates(self.n, self.rows, self.cols)
        self._outcome_memo: dict[tuple[Cell, int], dict[Cell, float]] = {}  # (cell, action) → next cells

    def _validate_state(self, state: Any) -> State:
        def expected() -> ValueError:  # (the message is formatted only when raised)
            return ValueError(f"a Gridworld state is a tuple of {self.n} cells (row, col), e.g. ((0, 0), (3, 3)); "
                              f"got {state!r}")

        try:
            cells = tuple(state)
        except TypeError:
            raise expected() from None
        if len(cells) != self.n:
            raise expected()
        result = []
        for i, cell in enumerate(cells):
            try:
                pair = tuple(cell)
            except TypeError:
                raise expected() from None
            if len(pair) != 2 or not all(_is_int(v) for v in pair):
                raise expected()
            row, col = int(pair[0]), int(pair[1])
            if not (0 <= row < self.rows and 0 <= col < self.cols):
                raise ValueError(
                    f"cell of agent {i} must lie in the {self.rows}x{self.cols} grid, got {cell!r} in {state!r}"
                )
            result.append((row, col))
        return tuple(result)

    def move(self, cell: Cell, action: int) -> Cell:
        """The cell reached from ``cell`` by ``action`` without noise (clipped to the grid)."""
        d_row, d_col = MOVES[action]
        return (min(max(cell[0] + d_row, 0), self.rows - 1), min(max(cell[1] + d_col, 0), self.cols - 1))

    def _agent_outcomes(self, state: State, i: int, action: int) -> dict[Cell, float]:
        """Agent i's next cell → probability; it reads the agent's own cell only, so each (cell, action)
        is worked out once (the exact model asks for every pair of cells)."""
        cell = state[i]
        outcomes = self._outcome_memo.get((cell, action))
        if outcomes is None:
            outcomes = {}
            replaced = self.noise / len(MOVES)
            for actual in range(len(MOVES)):
                prob = replaced + (1.0 - self.noise if actual == action else 0.0)
                nxt = self.move(cell, actual)
                outcomes[nxt] = outcomes.get(nxt, 0.0) + prob
            self._outcome_memo[(cell, action)] = outcomes
        return outcomes

    def _observe(self, state: State) -> npt.NDArray[np.int64]:
        return np.array([v for cell in state for v in cell], dtype=np.int64)

    def _frame(self, state: State) -> npt.NDArray[np.uint8]:
        """The grid with row 0 at the bottom (as in the thesis), red-bordered on a collision."""
        occupants: dict[tuple[int, int], list[int]] = {}
        for i, (row, col) in enumerate(state):
            occupants.setdefault((self.rows - 1 - row, col), []).append(i)
        return cell_frame((self.rows, self.cols), occupants, collision=self.collision(state))

    def collision(self, state: Any) -> bool:
        """Two agents share a cell."""
        s = self._validate_state(state)
        return len(set(s)) < len(s)


def _make_predicates(n: int, rows: int, cols: int) -> dict[str, PredicateFactory]:
    def cell_arg(arg: Any) -> Cell:
        if (
            not isinstance(arg, tuple)
            or isinstance(arg, ListArg)
            or len(arg) != 2
            or not all(_is_int(v) for v in arg)
        ):
            raise PredicateArgumentError(f"a cell must be written (row, col) with two ints, got {arg!r}")
        row, col = int(arg[0]), int(arg[1])
        if not (0 <= row < rows and 0 <= col < cols):
            raise PredicateArgumentError(
                f"cell {arg!r} lies outside the {rows}x{cols} grid (rows 0..{rows - 1}, cols 0..{cols - 1})"
            )
        return row, col

    def at_bool(i_arg: Any, cell: Any) -> Callable[[State], bool]:
        i, target = resolve_agent(i_arg, n), cell_arg(cell)
        return lambda s: s[i] == target

    @predicate("at", "i", "cell", doc="agent i is at cell (row, col)", boolean=at_bool)
    def at(i_arg: Any, cell: Any) -> Callable[[State], float]:
        i, (row, col) = resolve_agent(i_arg, n), cell_arg(cell)
        return lambda s: float(1 - abs(s[i][0] - row) - abs(s[i][1] - col))

    pairs = list(itertools.combinations(range(n), 2))

    def safe_bool() -> Callable[[State], bool]:
        return lambda s: len(set(s)) == len(s)

    @predicate("safe", doc="no two agents share a cell", boolean=safe_bool)
    def safe() -> Callable[[State], float]:
        def distance(s: State) -> float:
            return float(
                min((abs(s[i][0] - s[j][0]) + abs(s[i][1] - s[j][1]) for i, j in pairs), default=math.inf)
            )

        return distance

    return {f.name: f for f in (at, safe)}


def make(**kwargs: Any) -> GridworldEnv:
    """A Gridworld env (keyword arguments as for ``GridworldEnv``)."""
    return GridworldEnv(**kwargs)
