"""Nash value iteration (NVI, Alg. 7 of the thesis, the first baseline of §6.7.2).

    M̃ ← BFS-ESTIMATE(M, K)                                   # Alg. 5, once, through the Sampler
    M̃' ← M̃ × ℛ_φ₁ × … × ℛ_φₙ, restricted to what (s₀, q₀) reaches
    V_i^H(s, q) = r_i(q_i, s)
    for t = H−1 … 0, for every product state (s, q) reachable at time t:
        G_{s,q}^t(a) = r_i(q_i, s) + Σ_{s'} P̃(s' | s, a) · V_i^{t+1}(s', δ(q, s))   for each player i
        σ_t(s, q)    = BEST-NASH-GENERAL-SUM(G_{s,q}^t)                             # Alg. 7, line 9
        V_i^t(s, q)  = E_{a ~ σ_t(s, q)} G_{s,q}^t(a)_i

Conventions (those of ``marl_spec.spectrl.reward_machine`` and ``baselines.common``): q is the tuple
of the agents' reward-machine states *before* reading s_t, r_i(q_i, s) = δ_r^i(s, q_i) is the
reward earned while reading s, and the rewards over s₀ … s_H sum to 1 iff the trajectory
satisfies φ_i. So V_i^0(s₀, q₀) is agent i's satisfaction probability on the estimated model
under σ, and σ is a (subgame-perfect) Nash equilibrium of M̃' up to the step-game search.

The step games are solved by ``marl_spec.baselines.general_sum.StepGameSolver`` (its module
docstring gives the solver policy: constant / dominance / pure / pygambit enummixed or enumpoly in
a worker process with a hard timeout / fallbacks). Each layer t is handled with numpy: the
payoff arrays of all its product states come from one sparse product, identical arrays
(rounded) are grouped and each distinct game is solved once over the whole run.
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ..arrays import unique_rows
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate
from ..markov.protocols import RestorableGame
from ..markov.sampler import Sampler
from ..rng import as_generator
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..types import AgentID, JointActionTuple, ProgressCallback
from ..validation import check_callback, check_game_and_specs, check_seed, check_specs_on_state
from .common import BaselineResult, TimedPolicy
from .config import DEFAULT_NVI_SAMPLES, NVIConfig
from .general_sum import ROUND_DECIMALS, MixedSolver, StepGameSolver, StepSolution

__all__ = ["DEFAULT_NVI_SAMPLES", "nash_value_iteration"]

logger = logging.getLogger(__name__)


_CONSTANT_TOL = 1e-9


def _children_cpu() -> float:
    times = os.times()
    return float(times.children_user + times.children_system)


class _Product:
    """The reachable part of M̃ × ℛ₁ × … × ℛ_n, integer-indexed.

    Attributes:
        env: env-state index of each product state z.
        rm: (|Z|, n) reward-machine states of z (before reading its env state).
        reward: (|Z|, n) r_i(q_i, s).
        transitions: CSR matrix (|Z|·|A|, |Z|), row z·|A| + a: P̃(z' | z, a).
        successors: CSR 0/1 matrix (|Z|, |Z|): z' follows z under some joint action.
    """

    def __init__(self, model: EmpiricalGame, machines: list[RewardMachine]) -> None:
        n, num_actions = len(machines), model.num_joint_actions
        labels = np.stack([rm.labels_of(model.states) for rm in machines])  # (n, |S|)
        matrix = model.matrix
        indptr, indices, data = matrix.indptr, matrix.indices, matrix.data
        # successors of each env state under any joint action
        succ_any = [
            np.unique(indices[indptr[s * num_actions] : indptr[(s + 1) * num_actions]]) for s in range(model.num_states)
        ]
        # BFS over product states: z = (s, q) → z' = (s', δ(q, s)) for s' in succ_any[s]
        z_index: dict[tuple[int, tuple[int, ...]], int] = {}
        env: list[int] = []
        rms: list[tuple[int, ...]] = []
        nexts: list[tuple[int, ...]] = []
        start = (0, tuple(rm.initial for rm in machines))
        z_index[start] = 0
        env.append(0)
        rms.append(start[1])
        k = 0
        while k < len(env):
            s, q = env[k], rms[k]
            qn = tuple(int(rm.table[qi, labels[i, s]]) for i, (rm, qi) in enumerate(zip(machines, q)))
            nexts.append(qn)
            for s2 in succ_any[s].tolist():
                key = (s2, qn)
                if key not in z_index:
                    z_index[key] = len(env)
                    env.append(s2)
                    rms.append(qn)
            k += 1
        self.size = len(env)
        self.env = np.asarray(env, dtype=np.int64)
        self.rm = np.asarray(rms, dtype=np.int64).reshape(self.size, n)
        self.reward = np.stack(
            [machines[i].reward_table[self.rm[:, i], labels[i, self.env]] for i in range(n)], axis=1
        ).astype(np.float64)
        # product transition matrix: env successors mapped through "env state → z" for q' = δ(q, s)
        lookup: dict[tuple[int, ...], npt.NDArray[np.int64]] = {}
        for (s, q), z in z_index.items():
            arr = lookup.get(q)
            if arr is None:
                arr = lookup[q] = np.full(model.num_states, -1, dtype=np.int64)
            arr[s] = z
        row_lengths, cols, vals = [], [], []
        for z in range(self.size):
            s = env[z]
            lo, hi = indptr[s * num_actions], indptr[(s + 1) * num_actions]
            row_lengths.append(np.diff(indptr[s * num_actions : (s + 1) * num_actions + 1]))
            cols.append(lookup[nexts[z]][indices[lo:hi]])
            vals.append(data[lo:hi])
        t_indptr = np.concatenate([[0], np.cumsum(np.concatenate(row_lengths))])
        self.transitions = sp.csr_matrix(
            (np.concatenate(vals), np.concatenate(cols), t_indptr), shape=(self.size * num_actions, self.size)
        )
        adjacency = self.transitions.copy()
        adjacency.data[:] = 1.0
        # rows z·|A| + a → z: sum the |A| rows of each z
        collapse = sp.csr_matrix(
            (np.ones(self.size * num_actions), np.repeat(np.arange(self.size), num_actions), np.arange(self.size * num_actions + 1)),
            shape=(self.size * num_actions, self.size),
        )
        self.successors = (collapse.T @ adjacency).tocsr()
        self.successors.data[:] = 1.0

    def layers(self, horizon: int) -> list[npt.NDArray[np.int64]]:
        """The product states reachable at exactly t steps, t = 0 … H."""
        out = [np.array([0], dtype=np.int64)]
        successors_t = self.successors.T.tocsr()
        for _ in range(horizon):
            indicator = np.zeros(self.size)
            indicator[out[-1]] = 1.0
            out.append(np.flatnonzero(successors_t @ indicator > 0).astype(np.int64))
        return out


def nash_value_iteration(
    game: RestorableGame,
    specs: Mapping[AgentID, Spec],
    *,
    seed: int | None = 0,
    samples_per_pair: int | None = NVIConfig.samples_per_pair,
    step_timeout: float = NVIConfig.step_timeout,
    solver_budget: float | None = NVIConfig.solver_budget,
    max_states: int = NVIConfig.max_states,
    regret_tol: float = NVIConfig.regret_tol,
    on_progress: ProgressCallback | None = None,
    mixed_solver: MixedSolver | None = None,
    fallback_solver: MixedSolver | None = None,
    worker_start_method: str | None = NVIConfig.worker_start_method,
) -> BaselineResult:
    """Nash value iteration on the estimated model × the agents' reward machines (Alg. 7).

    The settings are the fields of ``baselines.config.NVIConfig`` (their defaults are written there).

    Args:
        game: a game following ``marl_spec.markov.protocols`` with ``snapshot``/``restore`` and
            ``horizon``; only its sampler is used (the true model is never read).
        specs: one SPECTRL spec per agent (exactly the game's ``possible_agents``).
        seed: the one seed every random choice (the BFS-ESTIMATE samples) flows from.
        samples_per_pair: K of BFS-ESTIMATE (default: the game's ``default_nvi_samples`` if it
            has one, else ``DEFAULT_NVI_SAMPLES``; ``marl_spec.published.NVI_SAMPLES`` has the thesis' K).
        step_timeout: hard wall-clock limit (s) of one pygambit call on one step game.
        solver_budget: total seconds the full equilibrium enumeration may use (None: no limit);
            step games after that keep the best pure equilibrium (counted as incomplete).
        max_states: BFS-ESTIMATE stops with ``StateBudgetExceeded`` beyond this many states.
        regret_tol: a solver's profile counts as an equilibrium when its max regret is below this.
        on_progress: called with (phase, done, total) (``marl_spec.progress``): ("estimation", states
            expanded, states discovered), then ("backward-induction", k, H) after each layer.
        mixed_solver / fallback_solver: replace the pygambit enumeration / logit fallback (they
            run in the worker process: module-level functions, see ``general_sum.MixedSolver``).
        worker_start_method: multiprocessing start method of the step-game worker (default: "fork"
            where available — cheap restarts after a timeout; use "spawn" or "forkserver" inside
            heavily multi-threaded hosts).

    Returns:
        A ``BaselineResult`` (algorithm "nvi") whose policy is a timed ``TimedPolicy``; ``scores``
        are V_i^0 at (s₀, q₀) on the estimated model. ``found`` is False (status
        "no-equilibrium") when some reachable step game got no equilibrium at all;
        ``stats["incomplete_step_games"]`` counts those where the search for the best one was cut short
        (a timeout depends on the machine's speed and load, so only then can two runs with the
        same seed differ).

    Raises:
        ValueError: bad K, timeout, budget, ``max_states`` or specs (the message names the argument).
        GameCapabilityError: the game lacks ``snapshot``/``restore``/``horizon`` or has non-Discrete actions.
        StateBudgetExceeded: BFS-ESTIMATE found more than ``max_states`` states.
    """
    settings = NVIConfig(
        samples_per_pair=samples_per_pair, step_timeout=step_timeout, solver_budget=solver_budget,
        max_states=max_states, regret_tol=regret_tol, worker_start_method=worker_start_method,
    ).checked(game)
    k, max_states = int(settings.samples_per_pair), settings.max_states  # type: ignore[arg-type]  # resolved
    check_callback("on_progress", on_progress)
    check_game_and_specs(game, specs, "NVI")
    check_seed(seed)
    solver = StepGameSolver(
        timeout=settings.step_timeout, budget=settings.solver_budget, regret_tol=settings.regret_tol,
        mixed_solver=mixed_solver, fallback_solver=fallback_solver, start_method=settings.worker_start_method,
    )
    config = {
        "samples_per_pair": k, "step_timeout": settings.step_timeout, "solver_budget": solver_budget,
        "max_states": max_states, "regret_tol": settings.regret_tol, "round_decimals": ROUND_DECIMALS,
        "horizon": int(game.horizon) if hasattr(game, "horizon") else None,
        "mixed_solver": getattr(solver.mixed_solver, "__name__", repr(solver.mixed_solver)),
        "fallback_solver": getattr(solver.fallback_solver, "__name__", repr(solver.fallback_solver)),
    }
    wall0, cpu0, children0 = time.perf_counter(), time.process_time(), _children_cpu()
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, who="NVI", on_progress=on_progress)
    agents = list(sampler.agents)
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    specs = {a: specs[a] for a in agents}
    machines = [reward_machine(specs[a]) for a in agents]
    with sampler.phase("estimation"):
        model = bfs_estimate(sampler, samples_per_pair=k, horizon=horizon, max_states=max_states)
    estimation_time = time.perf_counter() - wall0
    try:
        t0 = time.perf_counter()
        product = _Product(model, machines)
        layers = product.layers(horizon)
        product_time = time.perf_counter() - t0
        table, values, counts = _backward_induction(model, product, layers, solver, horizon, on_progress)
        induction_time = time.perf_counter() - t0 - product_time
    finally:
        solver.close()
    scores = {str(a): float(v) for a, v in zip(agents, values)}
    found = counts["non_equilibrium"] == 0
    policy = TimedPolicy(agents, machines, table, default=(0,) * len(agents), timed=True)
    samples = sampler.counts("estimation")
    stats: dict[str, Any] = {
        "model_states": model.num_states,
        "joint_actions": model.num_joint_actions,
        "reward_machine_states": {str(a): rm.size for a, rm in zip(agents, machines)},
        "product_states": product.size,
        "step_games": counts["step_games"],
        "constant_step_games": counts["constant"],
        "step_games_by_method": dict(sorted(counts["by_method"].items())),
        "incomplete_step_games": counts["incomplete"],
        "restricted_step_games": counts["restricted"],
        "non_equilibrium_step_games": counts["non_equilibrium"],
        **solver.stats(),
        "time": {
            "estimation": round(estimation_time, 3),
            "product": round(product_time, 3),
            "induction": round(induction_time, 3),
        },
    }
    if stats["incomplete_step_games"]:
        logger.info(
            "NVI: the equilibrium search was incomplete in %d step games (%s); used: %s",
            stats["incomplete_step_games"], stats["incomplete_reasons"], stats["step_games_by_method"],
        )
    return BaselineResult(
        algorithm="nvi",
        found=found,
        policy=policy,
        welfare=float(np.mean(values)),
        scores=scores,
        samples=samples,
        wall_time=time.perf_counter() - wall0,
        cpu_time=time.process_time() - cpu0 + (_children_cpu() - children0),  # + the (reaped) worker
        config=config,
        seed=int(seed) if isinstance(seed, (int, np.integer)) else None,
        stats=stats,
        game=str(getattr(game, "metadata", {}).get("name", type(game).__name__)),
        specs={str(a): str(s) for a, s in specs.items()},
    )


def _backward_induction(
    model: EmpiricalGame,
    product: _Product,
    layers: list[npt.NDArray[np.int64]],
    solver: StepGameSolver,
    horizon: int,
    on_progress: ProgressCallback | None,
) -> tuple[dict[Any, Mapping[JointActionTuple, float]], npt.NDArray[np.float64], dict[str, Any]]:
    """Alg. 7 over the layers; returns the policy table, V^0(s₀, q₀) and counters."""
    n = product.rm.shape[1]
    num_actions = model.num_joint_actions
    shape = tuple(model.action_sizes)
    arange_a = np.arange(num_actions)
    values_next = product.reward.copy()  # V^H(z) = r(z); only the layer-H entries are ever read
    table: dict[Any, Mapping[JointActionTuple, float]] = {}
    counts: dict[str, Any] = {"step_games": 0, "constant": 0, "incomplete": 0, "restricted": 0, "non_equilibrium": 0, "by_method": Counter()}
    constant_dist = {(0,) * n: 1.0}
    constant_joint = np.zeros(num_actions)
    constant_joint[0] = 1.0
    # id(solution) → (its distribution, shared by every table entry using it; its joint vector)
    distributions: dict[int, tuple[Mapping[JointActionTuple, float], npt.NDArray[np.float64]]] = {}
    env_states = model.states
    rm_tuples = [tuple(int(x) for x in row) for row in product.rm]
    for t in range(horizon - 1, -1, -1):
        layer = layers[t]
        rows = (layer[:, None] * num_actions + arange_a).reshape(-1)
        future = product.transitions[rows] @ values_next  # (|layer|·|A|, n)
        payoffs = future.reshape(len(layer), num_actions, n) + product.reward[layer][:, None, :]
        rounded = np.round(payoffs, ROUND_DECIMALS) + 0.0
        constant = np.all(rounded.max(axis=1) - rounded.min(axis=1) <= _CONSTANT_TOL, axis=1)
        joint = np.empty((len(layer), num_actions))
        joint[constant] = constant_joint
        dists: list[Mapping[JointActionTuple, float] | None] = [constant_dist if c else None for c in constant]
        varying = np.flatnonzero(~constant)
        if len(varying):
            flat = rounded[varying].reshape(len(varying), -1)
            unique, inverse = unique_rows(flat)
            inverse = np.asarray(inverse).reshape(-1)
            # (|A|, n) → (n, |A_1|, …, |A_n|): joint actions are in lexicographic (C) order
            games = unique.reshape(len(unique), num_actions, n).transpose(0, 2, 1).reshape((len(unique), n, *shape))
            solutions: list[StepSolution] = solver.solve_many(games)
            for sol in solutions:
                if id(sol) not in distributions:
                    distributions[id(sol)] = (sol.distribution(), sol.joint)
            sol_joint = np.stack([distributions[id(sol)][1] for sol in solutions])
            joint[varying] = sol_joint[inverse]
            per_row = np.bincount(inverse, minlength=len(solutions))
            for sol, m in zip(solutions, per_row.tolist()):
                counts["by_method"][sol.method] += m
                if not sol.complete:
                    counts["incomplete"] += m
                if sol.restricted:
                    counts["restricted"] += m
                if not sol.is_equilibrium:
                    counts["non_equilibrium"] += m
            for pos, j in zip(varying.tolist(), inverse.tolist()):
                dists[pos] = distributions[id(solutions[j])][0]
        counts["step_games"] += len(layer)
        counts["constant"] += int(constant.sum())
        counts["by_method"]["constant"] += int(constant.sum())
        # V^t(z) = E_{a ~ σ} G(a), on the unrounded payoffs
        values_t = np.zeros_like(values_next)
        values_t[layer] = np.einsum("la,lai->li", joint, payoffs)
        values_next = values_t
        for z, dist in zip(layer.tolist(), dists):
            table[(t, env_states[product.env[z]], rm_tuples[z])] = dist  # type: ignore[assignment]
        if on_progress is not None:
            on_progress("backward-induction", horizon - t, horizon)
    return table, values_next[0], counts
