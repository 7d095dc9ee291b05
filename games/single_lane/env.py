"""Single Lane (thesis §6.7.1).

Three agents (by default) drive along one lane of cells ``0 .. length-1`` (0..4); all start
at 0 and the last cell is the destination, which is absorbing. Actions: 0 = stay,
1 = forward; forward succeeds with probability ``1 - fail_prob`` (0.95), else the agent stays.
Agents do not interact physically (they may share a cell): the coupling is only in the
specifications. H = 20; 5³ = 125 reachable states, 8 joint actions.

Snapshot: ``(pos_0, ..., pos_{n-1})`` (ints).

Predicates (Boolean meaning; quantitative semantics in parentheses, > 0 iff true):

- ``reached(i)``: pos_i = destination (``pos_i - destination + 1``);
- ``not_reached(i)``: pos_i < destination (``destination - pos_i``);
- ``at_mid(i)``: pos_i = mid (``1 - |pos_i - mid|``);
- ``before_mid(i)``: pos_i < mid (``mid - pos_i``).

``i`` is an agent index (``0``) or name (``agent_0``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt

from marl_spec.spectrl.predicates import PredicateFactory, predicate

from .._base import OwnComponentMoves, TabularParallelEnv, check_probability, resolve_agent
from .._frames import cell_frame

__all__ = ["SingleLaneEnv", "make", "STAY", "FORWARD"]

STAY = 0
FORWARD = 1

State = tuple[int, ...]


class SingleLaneEnv(OwnComponentMoves, TabularParallelEnv):
    """The Single Lane game as a PettingZoo ``ParallelEnv`` with an exact model.

    Args:
        n_agents: number of agents (3).
        length: number of cells; the destination is cell ``length - 1`` (5 cells, 0..4).
        mid: the mid-point cell used by ``at_mid``/``before_mid`` (default ``length // 2`` = 2).
        starts: start cell of each agent (all 0).
        fail_prob: probability that a forward move fails and the agent stays (0.05).
        horizon: H (20).

    Example:
        >>> env = SingleLaneEnv()
        >>> env.transition_distribution((0, 0, 4), (1, 0, 1))
        {(1, 0, 4): 0.95, (0, 0, 4): 0.05}
    """

    metadata: dict[str, Any] = {"name": "single_lane_v0", "render_modes": ["rgb_array"]}

    def __init__(
        self,
        *,
        n_agents: int = 3,
        length: int = 5,
        mid: int | None = None,
        starts: Sequence[int] | None = None,
        fail_prob: float = 0.05,
        horizon: int = 20,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 1:
            raise ValueError(f"n_agents must be a positive integer, got {n_agents!r}")
        if isinstance(length, bool) or not isinstance(length, int) or length < 2:
            raise ValueError(f"length must be an integer >= 2, got {length!r}")
        self.n = n_agents
        self.length = length
        self.destination = length - 1
        self.mid = length // 2 if mid is None else int(mid)
        if not 0 <= self.mid < length:
            raise ValueError(f"mid must be a cell in 0..{length - 1}, got {mid!r}")
        self.fail_prob = check_probability(fail_prob, "fail_prob")
        starts = (0,) * n_agents if starts is None else tuple(starts)
        space = gymnasium.spaces.MultiDiscrete([length] * n_agents, dtype=np.int64)
        self._setup(n_agents, 2, space, horizon, starts, render_mode)
        self.predicates: dict[str, PredicateFactory] = _make_predicates(self.n, self.destination, self.mid)

    def _validate_state(self, state: Any) -> State:
        try:
            values = tuple(state)
        except TypeError:
            raise ValueError(f"a Single Lane state is a tuple of {self.n} positions, got {state!r}") from None
        if len(values) != self.n:
            raise ValueError(f"a Single Lane state is a tuple of {self.n} positions, got {state!r}")
        result = []
        for i, value in enumerate(values):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"position of agent {i} must be an int, got {value!r} in {state!r}")
            if not 0 <= value <= self.destination:
                raise ValueError(f"position of agent {i} must be in 0..{self.destination}, got {value!r} in {state!r}")
            result.append(int(value))
        return tuple(result)

    def _agent_outcomes(self, state: State, i: int, action: int) -> dict[int, float]:
        pos = state[i]
        if action == STAY or pos == self.destination:
            return {pos: 1.0}
        return {pos + 1: 1.0 - self.fail_prob, pos: self.fail_prob}

    def _observe(self, state: State) -> npt.NDArray[np.int64]:
        return np.array(state, dtype=np.int64)

    def _frame(self, state: State) -> npt.NDArray[np.uint8]:
        """The lane left to right, one row per agent (they may share a cell), the destination outlined."""
        occupants = {(i, pos): [i] for i, pos in enumerate(state)}
        goals = [(i, self.destination) for i in range(self.n)]
        return cell_frame((self.n, self.length), occupants, goals=goals)


def _make_predicates(n: int, destination: int, mid: int) -> dict[str, PredicateFactory]:
    def of_agent(test: Callable[[int], Any]) -> Callable[[Any], Callable[[State], Any]]:
        """A builder ``arg -> (s -> test(s[i]))`` for the agent i that ``arg`` names."""

        def build(arg: Any) -> Callable[[State], Any]:
            i = resolve_agent(arg, n)
            return lambda s: test(s[i])

        return build

    def position(name: str, doc: str, holds: Callable[[int], bool], margin: Callable[[int], float]) -> PredicateFactory:
        """A predicate of agent i's position x: boolean ``holds(x)``, quantitative ``margin(x)`` (> 0 iff it holds)."""
        return predicate(name, "i", doc=doc, boolean=of_agent(holds))(of_agent(margin))

    dest = destination
    factories = [
        position("reached", "agent i is at the destination", lambda x: x == dest, lambda x: float(x - dest + 1)),
        position("not_reached", "agent i is not yet at the destination", lambda x: x < dest, lambda x: float(dest - x)),
        position("at_mid", "agent i is at the mid-point", lambda x: x == mid, lambda x: float(1 - abs(x - mid))),
        position(
            "before_mid", "agent i has not yet reached the mid-point", lambda x: x < mid, lambda x: float(mid - x)
        ),
    ]
    return {f.name: f for f in factories}


def make(**kwargs: Any) -> SingleLaneEnv:
    """A Single Lane env (keyword arguments as for ``SingleLaneEnv``)."""
    return SingleLaneEnv(**kwargs)
