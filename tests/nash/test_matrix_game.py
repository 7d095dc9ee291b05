"""Zero-sum stage games: known values, and every fast path checked against its guarantees."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from marl_spec.nash.matrix_game import (
    ZeroSumSolver, highs_lp, linprog_lp, solve_by_lp, solve_zero_sum, solve_zero_sum_many,
)


def _check_optimal(m: np.ndarray, sol) -> None:  # noqa: ANN001
    # the coalition's y holds every deviator action to ≤ v, the deviator's x guarantees ≥ v
    assert (m @ sol.col_strategy).max() <= sol.value + 1e-7
    assert (sol.row_strategy @ m).min() >= sol.value - 1e-7
    assert sol.col_strategy.sum() == pytest.approx(1.0) and sol.col_strategy.min() >= -1e-12
    assert sol.row_strategy.sum() == pytest.approx(1.0) and sol.row_strategy.min() >= -1e-12


def test_matching_pennies_value_one_half() -> None:
    m = np.array([[1.0, 0.0], [0.0, 1.0]])
    sol = solve_zero_sum(m)
    assert sol.value == pytest.approx(0.5)
    assert sol.col_strategy == pytest.approx([0.5, 0.5])
    assert sol.row_strategy == pytest.approx([0.5, 0.5])
    assert not sol.col_is_pure


def test_dominated_strategy_game_has_pure_saddle() -> None:
    # row 1 dominates row 0; against row 1 the coalition picks column 2
    m = np.array([[0.1, 0.2, 0.0], [0.6, 0.9, 0.4]])
    sol = solve_zero_sum(m)
    assert sol.method == "saddle"
    assert sol.value == pytest.approx(0.4)
    assert sol.col_strategy == pytest.approx([0, 0, 1])


def test_two_by_n_by_hand() -> None:
    # g(p) = min(3p, 2 − p, 1 + 0p): 3p = 1 at p = 1/3 → value 1; columns 0 and 2 mix
    m = np.array([[3.0, 1.0, 1.0], [0.0, 2.0, 1.0]])
    sol = solve_zero_sum(m)
    assert sol.value == pytest.approx(1.0)
    _check_optimal(m, sol)
    # a pure coalition action (column 2) already holds the deviator to 1: it is preferred
    assert sol.col_is_pure and sol.col_strategy[2] == 1


def test_two_by_n_mixed_by_hand() -> None:
    # value 1.5 at p = 1/2 from columns 0 (3p) and 1 (3 − 3p); coalition mixes 1/2-1/2
    m = np.array([[3.0, 0.0, 5.0], [0.0, 3.0, 5.0]])
    sol = solve_zero_sum(m)
    assert sol.method == "2-by-n"
    assert sol.value == pytest.approx(1.5)
    assert sol.col_strategy == pytest.approx([0.5, 0.5, 0.0])


@pytest.mark.parametrize("shape", [(2, 2), (2, 7), (5, 2), (3, 3), (4, 6), (2, 16), (16, 2)])
def test_fast_paths_agree_with_lp(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    for _ in range(40):
        m = rng.integers(0, 4, size=shape).astype(float) / 3.0
        sol = solve_zero_sum(m)
        assert sol.value == pytest.approx(solve_by_lp(m).value, abs=1e-7)
        _check_optimal(m, sol)


@pytest.mark.parametrize("kind", ["uniform", "ties", "sparse"])
def test_direct_highs_is_linprog_bit_for_bit(kind: str) -> None:
    # the direct HiGHS call builds linprog's model with linprog's options: same y, duals and v
    backend = highs_lp()
    if backend is None:
        pytest.skip("this SciPy has no HiGHS binding: linprog itself is used")
    rng = np.random.default_rng(len(kind))
    for _ in range(60):
        rows, cols = rng.integers(2, 8, size=2)
        m = rng.random((rows, cols))
        if kind == "ties":
            m = rng.integers(0, 3, size=(rows, cols)) / 2.0
        elif kind == "sparse":
            m = np.round(m, 2) * (rng.random((rows, cols)) < 0.5)
        x, duals, value, failure = backend.solve(m)
        x_ref, duals_ref, value_ref, failure_ref = linprog_lp(m)
        assert failure == failure_ref == ""
        assert np.array_equal(x, x_ref) and np.array_equal(duals, duals_ref) and value == value_ref


def test_the_binding_loads_alone_and_scipy_optimize_shares_it() -> None:
    # a fresh interpreter: the first LP loads SciPy's HiGHS extension without scipy.optimize; a later
    # import of scipy.optimize uses that same module, and linprog gives the same numbers bit for bit
    code = (
        "import sys, numpy as np\n"
        "from marl_spec.nash.matrix_game import HIGHS_BINDING, highs_lp, linprog_lp\n"
        "m = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 0.0], [2.0, 0.0, 1.0], [0.5, 0.5, 0.25]])\n"
        "x, duals, value, failure = highs_lp().solve(m)\n"
        "assert failure == '' and 'scipy.optimize' not in sys.modules, sorted(sys.modules)\n"
        "import scipy.optimize\n"
        "from scipy.optimize._highspy import _core\n"
        "assert _core is sys.modules[HIGHS_BINDING]\n"
        "x_ref, duals_ref, value_ref, _ = linprog_lp(m)\n"
        "assert np.array_equal(x, x_ref) and np.array_equal(duals, duals_ref) and value == value_ref\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr


def test_solver_cache_solves_each_distinct_matrix_once() -> None:
    solver = ZeroSumSolver()
    m = np.array([[1.0, 0.0], [0.0, 1.0]])
    for _ in range(5):
        solver.solve(m.copy())
    solver.solve(np.eye(3))
    assert solver.calls == 6 and solver.solved == 2


@pytest.mark.parametrize("shape", [(4, 5), (5, 5), (2, 4), (4, 2), (1, 3)])
def test_solving_many_games_at_once_is_solving_each_bit_for_bit(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(3)
    games = rng.integers(0, 4, size=(40, *shape)).astype(np.float64) / 3  # saddle points, ties, duplicates
    games[5] = games[2]
    one, many = ZeroSumSolver(), ZeroSumSolver()
    singles = [one.solve(g) for g in games]
    for a, b in zip(singles, many.solve_many(games)):
        assert a.method == b.method and a.value == b.value
        assert a.col_strategy.tobytes() == b.col_strategy.tobytes()
        assert a.row_strategy.tobytes() == b.row_strategy.tobytes()
    assert (one.calls, one.solved, one.by_method) == (many.calls, many.solved, many.by_method)
    assert [s.value for s in solve_zero_sum_many(games)] == [solve_zero_sum(g).value for g in games]
    assert many.solve_many(np.zeros((0, *shape))) == []


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="2-D"):
        solve_zero_sum([1.0, 2.0])
