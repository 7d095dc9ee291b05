"""Intersection (thesis §6.7.1).

k cars on two crossing roads. Each car has a position ≥ 0 on its own road: 1 is the
intersection cell, 0 means crossed (absorbing), values ≥ 2 are before the intersection.
North-south (NS) cars come first in the agent order, then east-west (EW) cars.
Actions: 0 = STAY, 1 = MOVE; MOVE lowers the position by 1 with probability
``1 - fail_prob`` (0.95), else the car stays. Cars on the same road do not interact (they
may share a cell). A **collision** happens when some NS car and some EW car are both at
position 1. H = 20; reachable states ∏(start_i + 1); joint actions 2^k.

Snapshot: ``(pos_0, ..., pos_{k-1})`` (ints).

Predicates (Boolean meaning; quantitative semantics in parentheses, > 0 iff true; a minimum
over no cars is +∞):

- ``no_collision``: not (some NS car and some EW car at 1)
  (``max(min_NS |pos - 1|, min_EW |pos - 1|)``);
- ``crossed(i)``: pos_i = 0 (``1 - pos_i``);
- ``before(i, L)``: pos_i = 0 and every j in L has pos_j ≥ 1, i.e. i crossed before all of L
  (``min(1 - pos_i, min_{j∈L} pos_j)``);
- ``lead(i, L)``: pos_i = 0 or every j in L has pos_j > pos_i + 1, i.e. i keeps an empty cell
  between itself and each car of L until it crosses
  (``max(1 - pos_i, min_{j∈L} (pos_j - pos_i - 1))``).

Agents are indices (``0``) or names (``agent_0``); L is a list ``[2, 3]`` not containing i.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt

from marl_spec.errors import PredicateArgumentError
from marl_spec.spectrl.predicates import PredicateFactory, predicate

from .._base import OwnComponentMoves, TabularParallelEnv, check_probability, resolve_agent, resolve_agent_list
from .._frames import cell_frame

__all__ = ["IntersectionEnv", "make", "STAY", "MOVE", "NS", "EW"]

STAY = 0
MOVE = 1
NS = "NS"
EW = "EW"

State = tuple[int, ...]


class IntersectionEnv(OwnComponentMoves, TabularParallelEnv):
    """The Intersection game as a PettingZoo ``ParallelEnv`` with an exact model.

    Args:
        ns_starts: start positions of the north-south cars (agents 0 .. len-1); (3, 3).
        ew_starts: start positions of the east-west cars (the following agents); (2,).
        fail_prob: probability that a MOVE fails and the car stays (0.05).
        horizon: H (20).

    The defaults are the cars of φ1; ``games.intersection.specs.env_kwargs(k)`` gives φk's.

    Example:
        >>> env = IntersectionEnv()
        >>> env.transition_distribution((2, 0, 1), (1, 1, 0))
        {(1, 0, 1): 0.95, (2, 0, 1): 0.05}
    """

    metadata: dict[str, Any] = {"name": "intersection_v0", "render_modes": ["rgb_array"]}

    def __init__(
        self,
        *,
        ns_starts: Sequence[int] = (3, 3),
        ew_starts: Sequence[int] = (2,),
        fail_prob: float = 0.05,
        horizon: int = 20,
        render_mode: str | None = None,
    ) -> None:
        ns_starts, ew_starts = tuple(ns_starts), tuple(ew_starts)
        starts = ns_starts + ew_starts
        if not starts:
            raise ValueError("the intersection needs at least one car (ns_starts and ew_starts are empty)")
        for value in starts:
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"start positions must be non-negative ints, got {starts!r}")
        self.ns_starts = tuple(int(v) for v in ns_starts)
        self.ew_starts = tuple(int(v) for v in ew_starts)
        self.starts = self.ns_starts + self.ew_starts
        self.n = len(self.starts)
        self.ns_agents = tuple(range(len(ns_starts)))
        self.ew_agents = tuple(range(len(ns_starts), self.n))
        self.roads = tuple(NS if i in self.ns_agents else EW for i in range(self.n))
        self.fail_prob = check_probability(fail_prob, "fail_prob")
        space = gymnasium.spaces.MultiDiscrete([s + 1 for s in self.starts], dtype=np.int64)
        self._setup(self.n, 2, space, horizon, self.starts, render_mode)
        self._scene: Any = None  # highway-env's scene of ``render``, made on first use
        self.predicates: dict[str, PredicateFactory] = _make_predicates(self.n, self.ns_agents, self.ew_agents)

    def _validate_state(self, state: Any) -> State:
        try:
            values = tuple(state)
        except TypeError:
            raise ValueError(f"an Intersection state is a tuple of {self.n} positions, got {state!r}") from None
        if len(values) != self.n:
            raise ValueError(f"an Intersection state is a tuple of {self.n} positions, got {state!r}")
        result = []
        for i, value in enumerate(values):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"position of car {i} must be an int, got {value!r} in {state!r}")
            if not 0 <= value <= self.starts[i]:
                raise ValueError(
                    f"position of car {i} must be in 0..{self.starts[i]} (its start), got {value!r} in {state!r}"
                )
            result.append(int(value))
        return tuple(result)

    def _agent_outcomes(self, state: State, i: int, action: int) -> dict[int, float]:
        pos = state[i]
        if action == STAY or pos == 0:
            return {pos: 1.0}
        return {pos - 1: 1.0 - self.fail_prob, pos: self.fail_prob}

    def _observe(self, state: State) -> npt.NDArray[np.int64]:
        return np.array(state, dtype=np.int64)

    def _frame(self, state: State) -> npt.NDArray[np.uint8]:
        """highway-env's intersection scene if the scene extra is installed, else a numpy cross of
        cells: the NS road a column (cars drive up), the EW road a row (cars drive right), the
        crossing where they meet; red-bordered on a collision."""
        if importlib.util.find_spec("highway_env") is not None:
            if self._scene is None:
                from .render import IntersectionRenderer

                self._scene = IntersectionRenderer(self, {}, "")
            return self._scene.scene(state)
        rows, cross_col = max(self.starts) + 1, max((self.starts[j] for j in self.ew_agents), default=1)
        occupants: dict[tuple[int, int], list[int]] = {}
        for i, pos in enumerate(state):
            # position p ≥ 1 is p − 1 cells before the crossing (p = 1), 0 is crossed (one cell beyond)
            cell = (pos, cross_col) if i in self.ns_agents else (1, cross_col - pos + 1 if pos else cross_col + 1)
            occupants.setdefault(cell, []).append(i)
        floor = {(r, cross_col) for r in range(rows)} | {(1, c) for c in range(cross_col + 2)}
        return cell_frame((rows, cross_col + 2), occupants, floor=floor, collision=self.collision(state))

    def collision(self, state: Any) -> bool:
        """Some NS car and some EW car are both in the intersection cell (position 1)."""
        s = self._validate_state(state)
        return any(s[i] == 1 for i in self.ns_agents) and any(s[j] == 1 for j in self.ew_agents)


def _min(values: Any) -> float:
    return min(values, default=math.inf)


def _make_predicates(n: int, ns: tuple[int, ...], ew: tuple[int, ...]) -> dict[str, PredicateFactory]:
    def agent_and_list(i_arg: Any, l_arg: Any, name: str) -> tuple[int, tuple[int, ...]]:
        i = resolve_agent(i_arg, n)
        others = resolve_agent_list(l_arg, n)
        if i in others:
            raise PredicateArgumentError(f"{name}({i_arg!r}, {l_arg!r}): agent {i} cannot be in its own list")
        return i, others

    def no_collision_bool() -> Callable[[State], bool]:
        return lambda s: not (any(s[i] == 1 for i in ns) and any(s[j] == 1 for j in ew))

    @predicate("no_collision", doc="no NS car and EW car are both in the intersection", boolean=no_collision_bool)
    def no_collision() -> Callable[[State], float]:
        return lambda s: float(max(_min(abs(s[i] - 1) for i in ns), _min(abs(s[j] - 1) for j in ew)))

    def crossed_bool(i_arg: Any) -> Callable[[State], bool]:
        i = resolve_agent(i_arg, n)
        return lambda s: s[i] == 0

    @predicate("crossed", "i", doc="car i has crossed the intersection", boolean=crossed_bool)
    def crossed(i_arg: Any) -> Callable[[State], float]:
        i = resolve_agent(i_arg, n)
        return lambda s: float(1 - s[i])

    def before_bool(i_arg: Any, l_arg: Any) -> Callable[[State], bool]:
        i, others = agent_and_list(i_arg, l_arg, "before")
        return lambda s: s[i] == 0 and all(s[j] >= 1 for j in others)

    @predicate("before", "i", "L", doc="car i has crossed and no car of L has", boolean=before_bool)
    def before(i_arg: Any, l_arg: Any) -> Callable[[State], float]:
        i, others = agent_and_list(i_arg, l_arg, "before")
        return lambda s: float(min(1 - s[i], _min(s[j] for j in others)))

    def lead_bool(i_arg: Any, l_arg: Any) -> Callable[[State], bool]:
        i, others = agent_and_list(i_arg, l_arg, "lead")
        return lambda s: s[i] == 0 or all(s[j] > s[i] + 1 for j in others)

    @predicate("lead", "i", "L", doc="car i has crossed or keeps an empty cell ahead of each car of L", boolean=lead_bool)
    def lead(i_arg: Any, l_arg: Any) -> Callable[[State], float]:
        i, others = agent_and_list(i_arg, l_arg, "lead")
        return lambda s: float(max(1 - s[i], _min(s[j] - s[i] - 1 for j in others)))

    return {f.name: f for f in (no_collision, crossed, before, lead)}


def make(**kwargs: Any) -> IntersectionEnv:
    """An Intersection env (keyword arguments as for ``IntersectionEnv``)."""
    return IntersectionEnv(**kwargs)
