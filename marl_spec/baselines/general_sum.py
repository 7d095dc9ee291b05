"""BEST-NASH-GENERAL-SUM: the highest-welfare Nash equilibrium of an n-player strategic game.

The step games of Nash value iteration (Alg. 7, line 9, §6.7.2) are solved here. A game is
a payoff array ``u`` of shape (n, |A_1|, …, |A_n|): ``u[i][a]`` is player i's payoff for the
joint action a. Among the equilibria found, the one with the highest welfare W(σ) = Σ_i u_i(σ)
is returned (ties: the first in a fixed order, pure equilibria first, in lexicographic order).

Solver policy, cheapest first (each step states when the answer is known to be the best):

0. **vectorized pre-pass** (``StepGameSolver.solve_many``, over all cache misses at once): a
   *constant* game (every player's payoff the same for all joint actions) → (0, …, 0); a game
   whose best pure equilibrium reaches max_a W(a) over *all* joint actions → that one ("pure",
   for the reason given in 3). Most step games of the benchmarks end here.
1. **constant**: the same test, for games reaching the scalar path directly.
2. **iterated elimination of strictly dominated (pure) strategies** (IESDS). It keeps the
   equilibrium set unchanged, so everything below works on the reduced game; players left with
   one action are fixed and drop out. One profile left → the unique equilibrium ("dominance").
3. **pure equilibria** of the reduced game by enumeration (the job of pygambit's
   ``enumpure_solve``, done on the numpy array: no game object to build). The welfare of any
   mixed profile is a convex combination of W(a) over the joint actions of its support, all of
   which survive IESDS, so it is at most UB = max_a W(a) over the reduced game. If the best pure
   equilibrium reaches UB no mixed one can beat it, and we stop ("pure"). This also covers games
   with at most one free player (its surviving actions all tie).
3b. **indifferent players** — free players whose payoff is constant on the reduced game (in NVI:
   agents whose outcome is already decided, e.g. a failed spec) make the equilibrium set a
   continuum, on which ``enumpoly_solve`` typically runs unbounded. Each pure profile of theirs is
   tried and the others' induced game is solved by this same procedure (fewer players: often
   ``enummixed`` or trivial); the best of these and of the pure equilibria is taken. This is
   exact among the equilibria where indifferent players play pure actions; one where their
   randomizing helps the others coordinate is not searched for (``StepSolution.restricted``).
4. Otherwise (no pure equilibrium, or one with welfare below UB) the **full enumeration** runs
   on the reduced game in a worker process with a hard timeout: pygambit's ``enummixed_solve``
   for 2 free players (all extreme equilibria; welfare is bilinear, so its maximum over the
   equilibrium set is attained at one of them) and ``enumpoly_solve(use_strategic=True)`` for
   3 or more (all supports; can return nothing or run unbounded on degenerate games). Every
   returned profile is checked (max regret ≤ ``regret_tol`` on the full game); the best of
   these and the pure ones is taken ("enummixed" / "enumpoly", or "pure" if a pure one wins).
5. **Incomplete search** (timeout, crash, error, nothing verified, or ``budget`` spent): the answer
   is marked incomplete and is, in order of preference, the best pure equilibrium ("pure-fallback"), the
   one equilibrium ``logit_solve`` finds (same worker, same timeout; "logit-fallback"), or —
   when even that fails — the welfare-maximizing joint action, which is **not** an equilibrium
   ("joint-action-fallback"; ``StepSolution.is_equilibrium`` is False).

The C++ solvers cannot be interrupted by signals, so steps 4-5 run in one persistent worker
process (``gambit_worker``) that is killed and restarted lazily when a call exceeds ``timeout``.
The numpy kernels (regret, pure equilibria, IESDS) are ``marl_spec.nash.normal_form``. ``StepGameSolver`` caches solutions by the rounded payoff array, so
identical step games are solved once. Pure answers are equilibria by construction (regret ≤
1e-9 on the rounded game); mixed ones from a solver are accepted when their regret ≤ ``regret_tol``.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Self

import numpy as np
import numpy.typing as npt

from ..errors import DependencyNotInstalled
from ..nash.normal_form import (
    TOL,
    FloatArray,
    eliminate_dominated,
    joint_distribution,
    max_regret,
    pure_equilibria,
    pure_strategies,
)
from ..types import JointActionTuple
from .gambit_worker import (
    PYGAMBIT_MISSING,
    MixedSolver,
    Worker,
    gambit_all_equilibria,
    gambit_logit_equilibrium,
    pygambit_available,
)

__all__ = ["StepGameSolver", "StepSolution", "best_nash_general_sum"]

logger = logging.getLogger(__name__)

Strategies = list[FloatArray]
_TOL = TOL

ROUND_DECIMALS = 10
"""Payoffs are rounded to this many decimals for the cache key and for the solvers."""


@dataclass(frozen=True)
class StepSolution:
    """The equilibrium chosen for one step game.

    Attributes:
        strategies: one probability vector per player (over its own actions).
        values: u_i(σ) per player (on the payoff array that was solved).
        welfare: Σ_i values.
        method: "constant", "dominance", "pure", "enummixed", "enumpoly", "pure-fallback",
            "logit-fallback" or "joint-action-fallback" (see the module docstring).
        complete: whether σ is known to be a highest-welfare equilibrium.
        is_equilibrium: False only for "joint-action-fallback".
        regret: max regret of σ (0 for pure answers up to rounding).
        note: why the search was incomplete ("timeout", "crash", "error: …", "none found", "budget").
        restricted: the game had indifferent players, and only equilibria in which they play pure
            actions were searched (``complete`` then means: the best of those).
    """

    strategies: tuple[FloatArray, ...]
    values: FloatArray
    welfare: float
    method: str
    complete: bool
    is_equilibrium: bool = True
    regret: float = 0.0
    note: str = ""
    restricted: bool = False

    @property
    def joint(self) -> FloatArray:
        """σ as a distribution over joint actions (lexicographic order)."""
        return joint_distribution(self.strategies)

    def distribution(self, min_prob: float = 1e-12) -> dict[JointActionTuple, float]:
        """σ as {joint action tuple: probability} (entries below ``min_prob`` dropped, renormalized)."""
        support = [np.flatnonzero(s > min_prob) for s in self.strategies]
        out: dict[JointActionTuple, float] = {}
        for a in itertools.product(*support):
            p = 1.0
            for s, ai in zip(self.strategies, a):
                p *= float(s[ai])
            out[tuple(int(x) for x in a)] = p
        total = sum(out.values())
        return {a: p / total for a, p in out.items()}


class StepGameSolver:
    """BEST-NASH-GENERAL-SUM with a cache, a worker process and counters.

    Args:
        timeout: hard wall-clock limit (s) of one worker call (full enumeration or logit).
        budget: total seconds the full enumeration may use over the solver's life (None: no
            limit); once spent, step 4 is skipped and the search counted incomplete ("budget").
        regret_tol: a profile returned by a solver is accepted when its max regret is below this.
        mixed_solver: the full enumeration (runs in the worker; default ``gambit_all_equilibria``).
        fallback_solver: the one-equilibrium fallback (worker; default ``gambit_logit_equilibrium``).
        start_method: multiprocessing start method of the worker (default: fork where available).

    Attributes:
        solved: distinct games solved (cache misses).
        by_method: distinct games per ``StepSolution.method``.
        incomplete: distinct games whose search was incomplete; ``incomplete_notes`` says why.
        restricted: distinct games with indifferent players (searched among their pure actions).
        worker_calls / worker_time / timeouts / crashes / errors: worker statistics.
    """

    def __init__(
        self,
        *,
        timeout: float = 2.0,
        budget: float | None = None,
        regret_tol: float = 1e-6,
        mixed_solver: MixedSolver | None = None,
        fallback_solver: MixedSolver | None = None,
        start_method: str | None = None,
    ) -> None:
        if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and timeout > 0):
            raise ValueError(f"step_timeout must be a number of seconds > 0, got {timeout!r}")
        if budget is not None and not (isinstance(budget, (int, float)) and budget >= 0):
            raise ValueError(f"solver_budget must be None or a number of seconds ≥ 0, got {budget!r}")
        if not (isinstance(regret_tol, (int, float)) and regret_tol > 0):
            raise ValueError(f"regret_tol must be > 0, got {regret_tol!r}")
        self.timeout = float(timeout)
        self.budget = None if budget is None else float(budget)
        self.regret_tol = float(regret_tol)
        self.mixed_solver: MixedSolver = mixed_solver or gambit_all_equilibria
        self.fallback_solver: MixedSolver = fallback_solver or gambit_logit_equilibrium
        self._worker = Worker(start_method)
        self._cache: dict[bytes, StepSolution] = {}
        self.solved = 0
        self.by_method: Counter[str] = Counter()
        self.incomplete = 0
        self.restricted = 0
        self.incomplete_notes: Counter[str] = Counter()
        self.worker_calls = 0
        self.worker_time = 0.0
        self.full_search_time = 0.0
        self.timeouts = 0
        self.crashes = 0
        self.errors = 0
        self.max_regret = 0.0
        self.solvers_used: set[str] = set()
        """The worker solvers that ran (e.g. "pygambit enummixed/enumpoly"); none: numpy alone."""

    # -- public ---------------------------------------------------------------------------------

    def solve(self, payoffs: npt.ArrayLike) -> StepSolution:
        """The chosen equilibrium of the game ``payoffs`` (shape (n, |A_1|, …, |A_n|)), cached."""
        u = self._check(payoffs)
        return self.solve_many(u[None])[0]

    def solve_many(self, games: npt.ArrayLike) -> list[StepSolution]:
        """``solve`` for a stack of games of one shape, (m, n, |A_1|, …, |A_n|).

        Cache misses first go through a vectorized pass that settles every game whose best pure
        equilibrium reaches the welfare bound of the unreduced game (steps 1-2 of the module
        docstring); the rest are solved one by one.
        """
        stack = np.asarray(games, dtype=np.float64)
        if stack.ndim < 3 or len(stack) == 0:
            raise ValueError(f"games must have shape (m ≥ 1, n, |A_1|, ..., |A_n|), got {stack.shape}")
        self._check(stack[0])
        if not np.all(np.isfinite(stack)):
            raise ValueError("payoffs must be finite")
        rounded = np.round(stack, ROUND_DECIMALS) + 0.0  # + 0.0 turns −0.0 into 0.0 for the key
        suffix = repr(rounded.shape[1:]).encode()
        keys = [row.tobytes() + suffix for row in rounded]
        out: list[StepSolution | None] = [self._cache.get(key) for key in keys]
        missing = [k for k, hit in enumerate(out) if hit is None]
        if missing:
            fast = self._pure_pass(rounded[missing])
            for k, solution in zip(missing, fast):
                key = keys[k]
                if key in self._cache:  # a duplicate within this stack
                    out[k] = self._cache[key]
                    continue
                if solution is None:
                    solution = self._solve(rounded[k])
                self._record(key, solution)
                out[k] = solution
        return out  # type: ignore[return-value]

    def _record(self, key: bytes, hit: StepSolution) -> None:
        self._cache[key] = hit
        self.solved += 1
        self.by_method[hit.method] += 1
        if hit.restricted:
            self.restricted += 1
        if not hit.complete:
            self.incomplete += 1
            self.incomplete_notes[hit.note] += 1
        self.max_regret = max(self.max_regret, hit.regret)

    def _pure_pass(self, stack: FloatArray) -> list[StepSolution | None]:
        """Steps 1-2, vectorized over games: constant games, and best pure equilibrium = max W."""
        m, n = stack.shape[:2]
        shape = stack.shape[2:]
        mask = np.ones((m, *shape), dtype=bool)
        for i in range(n):
            mask &= stack[:, i] >= stack[:, i].max(axis=1 + i, keepdims=True) - _TOL
        welfare = stack.sum(axis=1).reshape(m, -1)
        upper = welfare.max(axis=1)
        masked = np.where(mask.reshape(m, -1), welfare, -np.inf)
        best = masked.argmax(axis=1)  # the first of the maxima: lexicographic order
        settled = masked[np.arange(m), best] >= upper - _TOL
        spread = stack.reshape(m, n, -1)
        constant = np.all(spread.max(axis=2) - spread.min(axis=2) <= _TOL, axis=1)
        out: list[StepSolution | None] = []
        for g in range(m):
            if not settled[g]:
                out.append(None)
                continue
            action = (0,) * n if constant[g] else np.unravel_index(int(best[g]), shape)
            values = spread[g][:, int(np.ravel_multi_index(action, shape))].copy()
            strategies = pure_strategies(shape, [int(a) for a in action])
            out.append(StepSolution(strategies, values, float(values.sum()), "constant" if constant[g] else "pure", True))
        return out

    def stats(self) -> dict[str, Any]:
        return {
            "step_game_solver": " + ".join(["numpy constant/IESDS/pure", *sorted(self.solvers_used)]),
            "distinct_step_games_solved": self.solved,
            "by_method": dict(sorted(self.by_method.items())),
            "incomplete_distinct": self.incomplete,
            "restricted_distinct": self.restricted,
            "incomplete_reasons": dict(sorted(self.incomplete_notes.items())),
            "worker_calls": self.worker_calls,
            "worker_time": round(self.worker_time, 4),
            "worker_starts": self._worker.starts,
            "timeouts": self.timeouts,
            "crashes": self.crashes,
            "errors": self.errors,
            "max_regret_accepted": self.max_regret,
        }

    def close(self) -> None:
        """Stop the worker process (it is restarted if ``solve`` is called again)."""
        self._worker.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ------------------------------------------------------------------------------

    @staticmethod
    def _check(payoffs: npt.ArrayLike) -> FloatArray:
        u = np.asarray(payoffs, dtype=np.float64)
        if u.ndim < 2 or u.shape[0] != u.ndim - 1 or min(u.shape[1:]) < 1:
            raise ValueError(
                f"payoffs must have shape (n, |A_1|, ..., |A_n|) with n players, got shape {u.shape}"
            )
        if not np.all(np.isfinite(u)):
            raise ValueError("payoffs must be finite")
        return u

    def _call(self, solver: MixedSolver, payoffs: FloatArray) -> tuple[list[Strategies], str]:
        """Run ``solver`` in the worker; (profiles, "" | failure note).

        Raises:
            DependencyNotInstalled: ``solver`` is one of pygambit's and pygambit is missing (the
                step game needs a mixed equilibrium; the pure / IESDS steps never get here).
        """
        if solver in (gambit_all_equilibria, gambit_logit_equilibrium) and not pygambit_available():
            raise DependencyNotInstalled(PYGAMBIT_MISSING)
        self.solvers_used.add(_solver_name(solver))
        self.worker_calls += 1
        start = time.perf_counter()
        status, value = self._worker.call(solver, payoffs, self.timeout)
        self.worker_time += time.perf_counter() - start
        if status == "ok":
            try:
                return [[np.asarray(s, dtype=np.float64) for s in eq] for eq in value], ""
            except (TypeError, ValueError) as exc:
                self.errors += 1
                return [], f"error: bad solver output ({exc})"
        if status == "timeout":
            self.timeouts += 1
            logger.debug("step-game solver %s timed out after %.1fs", getattr(solver, "__name__", solver), self.timeout)
            return [], "timeout"
        if status == "crash":
            self.crashes += 1
            return [], "crash"
        self.errors += 1
        logger.debug("step-game solver failed: %s", value)
        return [], f"error: {value}"

    def _solution(
        self, u: FloatArray, strategies: Sequence[FloatArray], method: str, complete: bool, note: str = "",
        *, eq: bool = True, restricted: bool = False,
    ) -> StepSolution:
        strategies = tuple(np.asarray(s, dtype=np.float64) for s in strategies)
        values = u.reshape(u.shape[0], -1) @ joint_distribution(strategies)
        pure = all(np.count_nonzero(s) == 1 for s in strategies)
        regret = max_regret(u, strategies) if (eq and not pure) else 0.0  # pure ones: ≤ tol by construction
        return StepSolution(strategies, values, float(values.sum()), method, complete, eq, regret, note, restricted)

    def _solve(self, u: FloatArray) -> StepSolution:
        n, shape = u.shape[0], u.shape[1:]
        flat = u.reshape(n, -1)
        # 1. constant game
        if float(np.max(flat.max(axis=1) - flat.min(axis=1))) <= _TOL:
            return self._solution(u, pure_strategies(shape, [0] * n), "constant", True)
        # 2. IESDS
        alive = eliminate_dominated(u, _TOL)
        reduced = u[np.ix_(np.arange(n), *alive)]
        if all(len(a) == 1 for a in alive):
            return self._solution(u, pure_strategies(shape, [int(a[0]) for a in alive]), "dominance", True)
        # 3. pure equilibria of the reduced game (= those of the full game)
        welfare = reduced.sum(axis=0)
        upper = float(welfare.max())
        pures = pure_equilibria(reduced)
        candidates: list[tuple[float, tuple[FloatArray, ...], str]] = []  # the best pure one first
        if pures:
            best_pure = pures[int(np.argmax([welfare[a] for a in pures]))]  # the first of the maxima
            strategies = pure_strategies(shape, [int(alive[i][best_pure[i]]) for i in range(n)])
            if welfare[best_pure] >= upper - _TOL:
                return self._solution(u, strategies, "pure", True)
            candidates.append((float(welfare[best_pure]), strategies, "pure"))
        free = [i for i in range(n) if len(alive[i]) > 1]
        # 3b. indifferent players (payoff constant on the reduced game): try each of their pure
        # profiles and solve the others' induced game (recursively). The full enumeration would
        # face a continuum of equilibria there (enumpoly then typically runs unbounded).
        indifferent = [i for i in free if float(np.ptp(reduced[i])) <= _TOL]
        if indifferent:
            return self._solve_with_indifferent(u, alive, reduced, free, indifferent, candidates)
        # 4. full enumeration over the free players of the reduced game (the others are fixed)
        fixed: tuple[Any, ...] = tuple(slice(None) if i in free else 0 for i in range(n))
        sub = np.stack([reduced[i][fixed] for i in free])
        name = "enummixed" if len(free) == 2 else "enumpoly"
        if self.budget is not None and self.full_search_time >= self.budget:
            note = "budget"
        else:
            start = time.perf_counter()
            profiles, note = self._call(self.mixed_solver, sub)
            self.full_search_time += time.perf_counter() - start
            found = self._accept(u, alive, free, profiles)
            if not note and not found:
                note = "none found"
            candidates += [(w, st, name) for w, st in found]
        if candidates:
            k = _pick(candidates)
            if not note:  # the enumeration finished: this is a highest-welfare equilibrium
                return self._solution(u, candidates[k][1], candidates[k][2], True)
            # 5. incomplete: the best of what was found
            return self._solution(u, candidates[k][1], f"{candidates[k][2]}-fallback", False, note)
        return self._last_resort(u, alive, free, sub, note)

    def _solve_with_indifferent(
        self,
        u: FloatArray,
        alive: list[npt.NDArray[np.int64]],
        reduced: FloatArray,
        free: list[int],
        indifferent: list[int],
        candidates: list[tuple[float, tuple[FloatArray, ...], str]],
    ) -> StepSolution:
        n, shape = u.shape[0], u.shape[1:]
        others = [i for i in free if i not in indifferent]  # non-empty: else step 3 returned
        notes: list[str] = []
        for profile in itertools.product(*(range(len(alive[i])) for i in indifferent)):
            choice = dict(zip(indifferent, profile))
            index = tuple(slice(None) if i in others else choice.get(i, 0) for i in range(n))
            sol = self._solve(np.stack([reduced[j][index] for j in others]))
            if sol.note:
                notes.append(sol.note)
            if not sol.is_equilibrium:
                continue
            strategies = []
            for i in range(n):
                s = np.zeros(shape[i])
                if i in others:
                    s[alive[i]] = sol.strategies[others.index(i)]
                else:
                    s[alive[i][choice.get(i, 0)]] = 1.0
                strategies.append(s)
            if max_regret(u, strategies) > self.regret_tol:
                continue
            w = float(u.sum(axis=0).reshape(-1) @ joint_distribution(strategies))
            candidates.append((w, tuple(strategies), f"{sol.method}+indifferent"))
        note = notes[0] if notes else ""
        if candidates:
            k = _pick(candidates)
            tag = candidates[k][2]
            method = tag if (not note or "fallback" in tag) else f"{tag}-fallback"
            return self._solution(u, candidates[k][1], method, not note, note, restricted=True)
        fixed: tuple[Any, ...] = tuple(slice(None) if i in free else 0 for i in range(n))
        return self._last_resort(u, alive, free, np.stack([reduced[i][fixed] for i in free]), note or "none found")

    def _last_resort(
        self, u: FloatArray, alive: list[npt.NDArray[np.int64]], free: list[int], sub: FloatArray, note: str
    ) -> StepSolution:
        """5. Nothing found: logit's one equilibrium, else the best joint action (not an equilibrium)."""
        profiles, logit_note = self._call(self.fallback_solver, sub)
        found = self._accept(u, alive, free, profiles)
        if found:
            return self._solution(u, found[_pick(found)][1], "logit-fallback", False, note)
        logger.warning(
            "no equilibrium found for a step game (%s; logit: %s); playing the best-welfare joint action",
            note, logit_note or "none found",
        )
        best = np.unravel_index(int(np.argmax(u.sum(axis=0))), u.shape[1:])
        return self._solution(
            u, pure_strategies(u.shape[1:], [int(a) for a in best]), "joint-action-fallback", False, note, eq=False
        )

    def _accept(
        self, u: FloatArray, alive: list[npt.NDArray[np.int64]], free: list[int], profiles: list[Strategies]
    ) -> list[tuple[float, tuple[FloatArray, ...]]]:
        """Lift the free players' profiles to full strategies; keep those with regret ≤ tol."""
        n, shape = u.shape[0], u.shape[1:]
        out = []
        for profile in profiles:
            if len(profile) != len(free):
                continue
            strategies = []
            k = 0
            ok = True
            for i in range(n):
                s = np.zeros(shape[i])
                if i in free:
                    p = np.clip(np.asarray(profile[k], dtype=np.float64), 0.0, None)
                    k += 1
                    if p.shape != (len(alive[i]),) or p.sum() <= 0:
                        ok = False
                        break
                    s[alive[i]] = p / p.sum()
                else:
                    s[alive[i][0]] = 1.0
                strategies.append(s)
            if not ok or max_regret(u, strategies) > self.regret_tol:
                continue
            joint = joint_distribution(strategies)
            out.append((float(u.sum(axis=0).reshape(-1) @ joint), tuple(strategies)))
        return out


def _solver_name(solver: MixedSolver) -> str:
    if solver is gambit_all_equilibria:
        return "pygambit enummixed/enumpoly"
    if solver is gambit_logit_equilibrium:
        return "pygambit logit"
    return getattr(solver, "__name__", repr(solver))


def _pick(candidates: Sequence[tuple[Any, ...]]) -> int:
    """Index of the first candidate whose welfare is within tolerance of the best."""
    best = max(c[0] for c in candidates)
    return next(k for k, c in enumerate(candidates) if c[0] >= best - _TOL)


def best_nash_general_sum(payoffs: npt.ArrayLike, **options: Any) -> StepSolution:
    """Solve one game with a fresh ``StepGameSolver(**options)`` (its worker is closed afterwards)."""
    with StepGameSolver(**options) as solver:
        return solver.solve(payoffs)
