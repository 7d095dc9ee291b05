"""Zero-sum matrix games: the stage games of min-max value iteration (§6.5.4).

The row player (the deviator j) maximizes, the column player (the coalition −j)
minimizes the payoff M[a_j, a_−j]. The value is

    v = max_x min_y xᵀ M y = min_y max_x xᵀ M y        (von Neumann)

and the coalition's optimal strategy y solves the LP

    minimize   v
    subject to Σ_c M[r, c] y_c ≤ v    for every row r      (no deviator action gains more)
               Σ_c y_c = 1,  y ≥ 0

(HiGHS, the solver behind ``scipy.optimize.linprog(method="highs")``); the deviator's optimal
x is minus the duals of the row constraints. The stage games are tiny (at most a few dozen
actions a side) and there are thousands of them, so ``HighsLP`` hands each one to SciPy's
HiGHS binding directly, with the options and the column-wise matrix ``linprog`` would build:
the same solver on the same input, so the same solution bit for bit, without ``linprog``'s
per-call input checking (≈ 90% of its time on a 5 × 5 game). Where that binding is missing
(it is SciPy's own module, not a public API), ``linprog`` itself is used. Importing
``scipy.optimize`` takes longer than a search's LPs on the small games (≈ 0.2-0.4 s, most of it
modules the binding does not use), so while that package is not loaded the binding's extension
module is loaded by itself, under its own name (``highs_binding``). Cheaper exact routes are tried
first, in this order:

1. a pure saddle point (max_r min_c M = min_c max_r M): no LP;
2. a coalition with two actions (N × 2): minimize the upper envelope of N lines in q;
3. a deviator with two actions (2 × N): maximize the lower envelope of N lines in p;
4. otherwise the LP.

``ZeroSumSolver`` solves each distinct matrix once (cache keyed by the matrix bytes). Its
``solve_many`` takes a stack of games of one shape and gives what ``solve`` gives for each, bit
for bit, with the per-game work that is not HiGHS' own (rounding, the saddle-point test, the
column-wise arrays of the LP) done for the whole stack in array operations: on the thousands of
5 × 5 stage games of a punishment game that work costs as much as the LPs themselves.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import SolverError

__all__ = [
    "ZeroSumSolution", "solve_zero_sum", "ZeroSumSolver", "solve_by_lp", "HighsLP", "highs_lp", "linprog_lp",
    "highs_binding", "HIGHS_BINDING", "solve_zero_sum_many",
]

_TOL = 1e-9


@dataclass(frozen=True)
class ZeroSumSolution:
    """Value and optimal strategies of a zero-sum matrix game.

    Attributes:
        value: the min-max value v.
        col_strategy: the minimizer's (coalition's) optimal mixed strategy y.
        row_strategy: the maximizer's (deviator's) optimal mixed strategy x.
        method: "saddle", "n-by-2", "2-by-n" or "lp".
    """

    value: float
    col_strategy: npt.NDArray[np.float64]
    row_strategy: npt.NDArray[np.float64]
    method: str

    @property
    def col_is_pure(self) -> bool:
        """Whether the minimizer's (coalition's) optimal strategy is a single pure action."""
        return int(np.count_nonzero(self.col_strategy > _TOL)) == 1


def _pure(n: int, k: int) -> npt.NDArray[np.float64]:
    x = np.zeros(n)
    x[k] = 1.0
    return x


def _saddle(m: npt.NDArray[np.float64]) -> ZeroSumSolution | None:
    row_mins = m.min(axis=1)
    col_maxs = m.max(axis=0)
    lower, upper = row_mins.max(), col_maxs.min()
    if upper - lower <= _TOL:
        return ZeroSumSolution(
            float(upper), _pure(m.shape[1], int(col_maxs.argmin())), _pure(m.shape[0], int(row_mins.argmax())), "saddle"
        )
    return None


def _n_by_2(m: npt.NDArray[np.float64]) -> ZeroSumSolution:
    """Coalition mixes (q, 1−q): minimize f(q) = max_r (q M[r,0] + (1−q) M[r,1])."""
    a, b = m[:, 0], m[:, 1]  # line r: b_r + q (a_r − b_r)
    slope = a - b
    candidates = [0.0, 1.0]
    ds = slope[:, None] - slope[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        qs = (b[None, :] - b[:, None]) / ds
    ok = np.isfinite(qs) & (qs > 0) & (qs < 1)
    candidates.extend(qs[ok].tolist())
    qarr = np.array(candidates)
    vals = (b[None, :] + qarr[:, None] * slope[None, :]).max(axis=1)
    k = int(vals.argmin())
    q, value = float(qarr[k]), float(vals[k])
    y = np.array([q, 1.0 - q])
    # the deviator's best mix: rows active at q with slopes of opposite sign (or one flat row)
    active = np.flatnonzero(np.abs(b + q * slope - value) <= 1e-9 * max(1.0, abs(value)))
    x = _opposite_mix(active, slope, m.shape[0], q)
    return ZeroSumSolution(value, y, x, "n-by-2")


def _opposite_mix(active: npt.NDArray[np.intp], slope: npt.NDArray[np.float64], n: int, t: float) -> npt.NDArray[np.float64]:
    pos = [r for r in active if slope[r] >= 0]
    neg = [r for r in active if slope[r] <= 0]
    if t <= 0 and neg:
        return _pure(n, int(neg[0]))
    if t >= 1 and pos:
        return _pure(n, int(pos[0]))
    if pos and neg:
        r, s = int(max(pos, key=lambda i: slope[i])), int(min(neg, key=lambda i: slope[i]))
        if slope[r] == slope[s]:
            return _pure(n, r)
        w = -slope[s] / (slope[r] - slope[s])
        x = np.zeros(n)
        x[r] += w
        x[s] += 1 - w
        return x
    return _pure(n, int(active[0]))


def _2_by_n(m: npt.NDArray[np.float64]) -> ZeroSumSolution:
    """Deviator mixes (p, 1−p): maximize g(p) = min_c (p M[0,c] + (1−p) M[1,c])."""
    a, b = m[0], m[1]
    slope = a - b
    candidates = [0.0, 1.0]
    ds = slope[:, None] - slope[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        ps = (b[None, :] - b[:, None]) / ds
    ok = np.isfinite(ps) & (ps > 0) & (ps < 1)
    candidates.extend(ps[ok].tolist())
    parr = np.array(candidates)
    vals = (b[None, :] + parr[:, None] * slope[None, :]).min(axis=1)
    k = int(vals.argmax())
    p, value = float(parr[k]), float(vals[k])
    x = np.array([p, 1.0 - p])
    active = np.flatnonzero(np.abs(b + p * slope - value) <= 1e-9 * max(1.0, abs(value)))
    # coalition: columns active at p*, mixed so the deviator is indifferent (or pure at an end)
    pos = [c for c in active if slope[c] >= 0]
    neg = [c for c in active if slope[c] <= 0]
    n = m.shape[1]
    if p <= 0 and pos:
        y = _pure(n, int(min(pos, key=lambda c: slope[c])))
    elif p >= 1 and neg:
        y = _pure(n, int(max(neg, key=lambda c: slope[c])))
    elif pos and neg:
        c, d = int(min(pos, key=lambda i: slope[i])), int(max(neg, key=lambda i: slope[i]))
        if slope[c] == slope[d]:
            y = _pure(n, c)
        else:
            w = -slope[d] / (slope[c] - slope[d])
            y = np.zeros(n)
            y[c] += w
            y[d] += 1 - w
    else:
        y = _pure(n, int(active[0]))
    return ZeroSumSolution(value, y, x, "2-by-n")


HIGHS_BINDING = "scipy.optimize._highspy._core"
"""The module name of SciPy's HiGHS binding (an extension module)."""


def highs_binding() -> Any:
    """SciPy's HiGHS binding, ``scipy.optimize._highspy._core``.

    Where ``scipy.optimize`` is not imported yet, the extension module is loaded from its file by
    itself and entered in ``sys.modules`` under its own name, so a later ``import scipy.optimize``
    finds it there and uses the same module (an extension is initialized once per process); else,
    or when SciPy's layout differs, the ordinary import.

    Raises:
        ImportError: SciPy has no HiGHS binding.
    """
    with _BINDING_LOCK:  # threads that start their first LP together load the extension once
        loaded = sys.modules.get(HIGHS_BINDING)
        if loaded is not None:
            return loaded
        if "scipy.optimize" not in sys.modules:
            module = _load_binding_alone()
            if module is not None:
                return module
        from scipy.optimize._highspy import _core

        return _core


_BINDING_LOCK = threading.Lock()


def _load_binding_alone() -> Any:
    """The binding's extension module loaded from its file without ``scipy.optimize``'s own imports,
    or None where no such file is found or it does not load that way."""
    import scipy

    folder = Path(scipy.__file__).parent / "optimize" / "_highspy"
    path = next((folder / f"_core{sfx}" for sfx in importlib.machinery.EXTENSION_SUFFIXES
                 if (folder / f"_core{sfx}").is_file()), None)
    if path is None:
        return None
    spec = importlib.util.spec_from_file_location(HIGHS_BINDING, path)
    if spec is None or spec.loader is None:
        return None
    try:
        module = importlib.util.module_from_spec(spec)
        sys.modules[HIGHS_BINDING] = module
        spec.loader.exec_module(module)
    except (ImportError, OSError):
        sys.modules.pop(HIGHS_BINDING, None)
        return None
    return module


class HighsLP:
    """min v s.t. M y − v ≤ 0, Σ y = 1, y ≥ 0 on one reusable HiGHS instance.

    Builds the model exactly as ``scipy.optimize.linprog(method="highs")`` does (constraint
    matrix [[M, −1], [1ᵀ, 0]] in compressed-column form without explicit zeros, the same
    options) and passes it to the same HiGHS, so results are identical to ``linprog``'s. The
    model goes in one ``passModel`` call of its arrays (HiGHS builds the same LP from them), with
    the parts that depend on the shape only built once per shape.
    """

    def __init__(self) -> None:
        _core = highs_binding()  # SciPy's HiGHS binding (private module)
        self._h = _core
        options = _core.HighsOptions()
        # linprog's settings for method="highs" (scipy.optimize._linprog_highs)
        options.presolve = "on"
        options.log_to_console = False
        options.output_flag = False
        options.highs_debug_level = 0
        options.simplex_strategy = 1  # dual simplex
        self._highs = _core._Highs()
        self._highs.passOptions(options)
        self._inf = _core.kHighsInf
        self._colwise = int(_core.MatrixFormat.kColwise)
        self._minimize = int(_core.ObjSense.kMinimize)
        self._shapes: dict[tuple[int, int], tuple[npt.NDArray[Any], ...]] = {}

    def _bounds(self, rows: int, cols: int) -> tuple[npt.NDArray[Any], ...]:
        """Cost, column bounds, row bounds and integrality (none) of a rows × cols game's LP; they
        depend on the shape only, so they are built once per shape."""
        out = self._shapes.get((rows, cols))
        if out is None:
            inf = self._inf
            cost = np.zeros(cols + 1)
            cost[-1] = 1.0
            lower = np.zeros(cols + 1)
            lower[-1] = -inf
            row_lower = np.full(rows + 1, -inf)
            row_lower[-1] = 1.0
            row_upper = np.zeros(rows + 1)
            row_upper[-1] = 1.0
            out = self._shapes[(rows, cols)] = (cost, lower, np.full(cols + 1, inf), row_lower, row_upper,
                                                np.zeros(cols + 1, dtype=np.int32))
        return out

    def solve(self, m: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float, str]:
        """(y and v, the row constraints' duals, v, HiGHS' model status or "" when optimal)."""
        h = self._h
        rows, cols = m.shape
        a = np.empty((cols + 1, rows + 1))  # the constraint matrix, transposed (column-wise)
        a[:cols, :rows] = m.T
        a[cols, :rows] = -1.0
        a[:cols, rows] = 1.0
        a[cols, rows] = 0.0
        nonzero = a != 0
        start = np.zeros(cols + 1, dtype=np.int32)  # where each column starts (HiGHS adds the end)
        np.cumsum(nonzero[:-1].sum(axis=1), out=start[1:])
        value = a[nonzero]
        cost, lower, upper, row_lower, row_upper, integrality = self._bounds(rows, cols)
        self._highs.passModel(cols + 1, rows + 1, len(value), self._colwise, self._minimize, 0.0, cost, lower, upper,
                              row_lower, row_upper, start, np.nonzero(nonzero)[1].astype(np.int32), value, integrality)
        self._highs.run()
        status = self._highs.getModelStatus()
        if status != h.HighsModelStatus.kOptimal:
            return np.zeros(0), np.zeros(0), 0.0, self._highs.modelStatusToString(status)
        solution = self._highs.getSolution()
        x = np.array(solution.col_value)
        return x, np.array(solution.row_dual)[:rows], float(self._highs.getObjectiveValue()), ""

    def solve_many(
        self, games: npt.NDArray[np.float64]
    ) -> list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float, str]]:
        """``solve`` for every game of ``games`` (K, rows, cols), in order: the column-wise matrices of
        all K are built in one pass of array operations (each game's arrays are those ``solve`` builds),
        then each LP is passed and run as by ``solve``."""
        num_g, rows, cols = games.shape
        a = np.empty((num_g, cols + 1, rows + 1))  # per game, the constraint matrix transposed
        a[:, :cols, :rows] = games.transpose(0, 2, 1)
        a[:, cols, :rows] = -1.0
        a[:, :cols, rows] = 1.0
        a[:, cols, rows] = 0.0
        nonzero = a != 0
        per_column = nonzero.sum(axis=2)
        start = np.zeros((num_g, cols + 1), dtype=np.int32)
        np.cumsum(per_column[:, :-1], axis=1, out=start[:, 1:])
        value = a[nonzero]  # game after game, each in its own column-wise order
        index = np.nonzero(nonzero)[2].astype(np.int32)
        ends = np.cumsum(per_column.sum(axis=1)).tolist()
        cost, lower, upper, row_lower, row_upper, integrality = self._bounds(rows, cols)
        highs, optimal = self._highs, self._h.HighsModelStatus.kOptimal
        out = []
        for k, (lo, hi) in enumerate(zip([0, *ends[:-1]], ends)):
            highs.passModel(cols + 1, rows + 1, hi - lo, self._colwise, self._minimize, 0.0, cost, lower, upper,
                            row_lower, row_upper, start[k], index[lo:hi], value[lo:hi], integrality)
            highs.run()
            status = highs.getModelStatus()
            if status != optimal:
                out.append((np.zeros(0), np.zeros(0), 0.0, highs.modelStatusToString(status)))
                continue
            solution = highs.getSolution()
            out.append((np.array(solution.col_value), np.array(solution.row_dual)[:rows],
                        float(highs.getObjectiveValue()), ""))
        return out


def linprog_lp(m: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float, str]:
    """``HighsLP.solve``'s LP through ``scipy.optimize.linprog`` (where SciPy's HiGHS binding is
    missing): (y and v, the row constraints' duals, v, a failure message or "" when optimal)."""
    from scipy.optimize import linprog

    rows, cols = m.shape
    c = np.zeros(cols + 1)
    c[-1] = 1.0
    a_ub = np.hstack([m, -np.ones((rows, 1))])
    a_eq = np.zeros((1, cols + 1))
    a_eq[0, :cols] = 1.0
    bounds = [(0, None)] * cols + [(None, None)]
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(rows), A_eq=a_eq, b_eq=[1.0], bounds=bounds, method="highs")
    if res.status != 0:
        return np.zeros(0), np.zeros(0), 0.0, f"status {res.status} ({res.message})"
    return res.x, np.asarray(res.ineqlin.marginals), float(res.x[-1]), ""


_HIGHS = threading.local()  # one HiGHS instance per thread (an instance is not thread-safe)


def highs_lp() -> HighsLP | None:
    """This thread's ``HighsLP`` (created on first use), or None where SciPy has no HiGHS binding."""
    backend = getattr(_HIGHS, "backend", False)
    if backend is False:
        try:
            backend = HighsLP()
        except (ImportError, AttributeError):
            backend = None
        _HIGHS.backend = backend
    return backend


def solve_by_lp(m: npt.NDArray[np.float64]) -> ZeroSumSolution:
    """The zero-sum game M solved by its LP whatever its shape (``solve_zero_sum`` without the
    saddle-point and two-action fast paths): direct HiGHS where SciPy has the binding, else
    ``linprog_lp``.

    Raises:
        SolverError: the LP was not solved to optimality.
    """
    backend = highs_lp()
    return _lp_solution(m, *(backend.solve(m) if backend is not None else linprog_lp(m)))


def _lp_solution(
    m: npt.NDArray[np.float64], xs: npt.NDArray[np.float64], duals: npt.NDArray[np.float64], _value: float,
    failure: str,
) -> ZeroSumSolution:
    """The game's solution from its LP's (y and v, the row constraints' duals, v, failure).

    Raises:
        SolverError: ``failure`` is set (the LP was not solved to optimality).
    """
    rows, cols = m.shape
    if failure:
        raise SolverError(f"zero-sum LP failed: {failure} for a {rows}x{cols} game")
    y = np.maximum(xs[:cols], 0.0)  # np.clip(·, 0, None) is this very ufunc call
    y /= np.add.reduce(y)
    x = np.maximum(-duals, 0.0)
    total = np.add.reduce(x)
    x = x / total if total > 0 else _pure(rows, int((m @ y).argmax()))
    return ZeroSumSolution(float(xs[-1]), y, x, "lp")


def _prefer_pure(m: npt.NDArray[np.float64], sol: ZeroSumSolution) -> ZeroSumSolution:
    """Where a pure coalition action achieves the value (within 1e-9), use it."""
    return sol if sol.col_is_pure else _pure_where_optimal(m.max(axis=0), sol)


def _pure_where_optimal(col_maxs: npt.NDArray[np.float64], sol: ZeroSumSolution) -> ZeroSumSolution:
    """``_prefer_pure`` given the game's column maxima ``col_maxs``."""
    if sol.col_is_pure:
        return sol
    k = int(col_maxs.argmin())
    if col_maxs[k] <= sol.value + _TOL:
        return ZeroSumSolution(sol.value, _pure(len(col_maxs), k), sol.row_strategy, sol.method)
    return sol


def solve_zero_sum(payoffs: npt.ArrayLike) -> ZeroSumSolution:
    """Solve the zero-sum game with payoff matrix M (row player maximizes).

    Args:
        payoffs: M, shape (|A_j|, |A_−j|).

    Returns:
        value, the coalition's optimal mixed strategy (pure where a pure action attains the
        value), the deviator's optimal mixed strategy, and which method was used.

    Example:
        >>> round(solve_zero_sum([[1, 0], [0, 1]]).value, 6)   # matching pennies (0/1 payoffs)
        0.5
    """
    m = np.asarray(payoffs, dtype=np.float64)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"payoffs must be a non-empty 2-D matrix, got shape {m.shape}")
    sol = _saddle(m)
    if sol is None:
        if m.shape[1] == 2:
            sol = _n_by_2(m)
        elif m.shape[0] == 2:
            sol = _2_by_n(m)
        else:
            sol = solve_by_lp(m)
    return _prefer_pure(m, sol)


class ZeroSumSolver:
    """``solve_zero_sum`` with a cache: each distinct matrix is solved once.

    Attributes:
        calls: matrices asked for; ``solved``: distinct ones actually solved;
        by_method: how the distinct ones were solved.
    """

    def __init__(self, decimals: int = 12) -> None:
        self.decimals = decimals
        self._cache: dict[tuple[tuple[int, ...], bytes], ZeroSumSolution] = {}
        self.calls = 0
        self.by_method: dict[str, int] = {}

    @property
    def solved(self) -> int:
        """Number of distinct matrices solved so far (the cache size)."""
        return len(self._cache)

    def solve(self, payoffs: npt.NDArray[np.float64]) -> ZeroSumSolution:
        """The solution of ``payoffs`` (rows: maximizer, columns: minimizer), from the cache if seen.

        Matrices are compared after rounding to ``decimals`` places.

        Args:
            payoffs: the payoff matrix to the maximizer (the deviator).

        Returns:
            The ``ZeroSumSolution`` (value and both optimal strategies).

        Raises:
            SolverError: the linear program could not be solved.
        """
        self.calls += 1
        m = np.round(np.asarray(payoffs, dtype=np.float64), self.decimals) + 0.0
        key = (m.shape, m.tobytes())
        sol = self._cache.get(key)
        if sol is None:
            sol = solve_zero_sum(m)
            self._cache[key] = sol
            self.by_method[sol.method] = self.by_method.get(sol.method, 0) + 1
        return sol

    def solve_many(self, payoffs: npt.NDArray[np.float64]) -> list[ZeroSumSolution]:
        """``solve`` for every game of ``payoffs`` (K, rows, cols), in order: the same solutions (and
        counters) as K calls of ``solve``, the games new to the cache solved together
        (``solve_zero_sum_many``).

        Raises:
            SolverError: a linear program could not be solved.
        """
        games = np.round(np.asarray(payoffs, dtype=np.float64), self.decimals) + 0.0
        self.calls += len(games)
        shape = tuple(int(x) for x in games.shape[1:])
        keys = [(shape, game.tobytes()) for game in games]
        new: dict[tuple[tuple[int, ...], bytes], int] = {}
        for k, key in enumerate(keys):
            if key not in self._cache and key not in new:
                new[key] = k
        if new:
            for key, sol in zip(new, solve_zero_sum_many(games[list(new.values())])):
                self._cache[key] = sol
                self.by_method[sol.method] = self.by_method.get(sol.method, 0) + 1
        return [self._cache[key] for key in keys]


def solve_zero_sum_many(payoffs: npt.NDArray[np.float64]) -> list[ZeroSumSolution]:
    """``solve_zero_sum`` for every game of ``payoffs`` (K, rows, cols), in order, with the same results:
    the games that need the LP have their saddle-point test and column maxima computed together and
    their LPs built together (``HighsLP.solve_many``); the others go to ``solve_zero_sum`` one by one."""
    games = np.asarray(payoffs, dtype=np.float64)
    num_g, rows, cols = games.shape
    out: list[ZeroSumSolution | None] = [None] * num_g
    backend = highs_lp() if num_g and rows != 2 and cols != 2 else None
    if backend is not None:
        col_maxs = games.max(axis=1)
        lp = np.flatnonzero(col_maxs.min(axis=1) - games.min(axis=2).max(axis=1) > _TOL)  # no saddle point
        for k, result in zip(lp.tolist(), backend.solve_many(games[lp])):
            out[k] = _pure_where_optimal(col_maxs[k], _lp_solution(games[k], *result))
    return [sol if sol is not None else solve_zero_sum(game) for sol, game in zip(out, games)]

