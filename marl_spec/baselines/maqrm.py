"""MAQRM: multi-agent Q-learning with reward machines (Alg. 8, §6.7.2).

Every agent i learns its own Q_i(s, (q₁ … q_n), a_i) by ε-greedy Q-learning on the
reward of its own machine ℛ_i, the others being part of its environment; the returned joint
policy is every agent's greedy action (line 25). MAQRM makes no equilibrium claim: the
harness measures its ε_min like everyone else's.

Reading convention (the project's one, see ``marl_spec.spectrl.reward_machine``): at step t the
reward r_i = δ_r^i(q_i, s_t) is earned while reading s_t and q_i' = δ_u^i(q_i, s_t); an
episode reads s₀ … s_H, so the terminal update (line 14) also adds the reward of reading s_H.
The returns of an episode therefore sum to 1(ζ ⊨ φ_i) exactly (Thm. 6.7).

Implementation: ``envs`` episodes run in lockstep on the game's vectorized simulator
(``Sampler.sample_batch``; a loop of single steps for games without one), with integer ids
for states and all agents' Q-tables in one numpy array (agents × rows × max |A_i|, −∞ in an
agent's missing columns), so that each step is a few array operations whatever n is. Only the
random draws stay per agent, in Alg. 8's order (tie-breaking noise, exploration coin, random
action), so the stream of draws is the one of a per-agent loop. Updates that hit the same (s, q, a_i) entry in one batch are
applied as ``c`` sequential updates towards their mean target — Q ← Q + (1 − (1 − α)^c)(T̄ − Q)
— so a batch of E episodes learns like E episodes played one after the other with slightly
staler targets (the usual vectorized-environment trade). ``envs=1`` is Alg. 8 verbatim.
Every simulator step is counted; the budget ``steps`` is the published N. While learning, ties
among greedy actions are broken at random (with zero-initialized Q-tables a fixed tie-break
would replay action 0 until a reward is first seen); the returned policy takes the lowest.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from ..learning.vectorized import stacked_collision_update as _update
from ..markov.protocols import RestorableGame
from ..markov.sampler import Sampler
from ..rng import as_generator
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import RewardMachine, reward_machine
from ..tables import PairTable
from ..types import AgentID, ProgressCallback
from ..validation import check_callback, check_game_and_specs, check_seed, check_specs_on_state
from .common import BaselineResult, TimedPolicy
from .config import DEFAULT_MAQRM_STEPS, MAQRMConfig

__all__ = ["DEFAULT_MAQRM_STEPS", "maqrm"]



class _Product:
    """Integer-indexed product of the game's states with all agents' RM states."""

    def __init__(self, sampler: Sampler, machines: list[RewardMachine], action_sizes: tuple[int, ...]) -> None:
        self.sampler = sampler
        self.machines = machines
        self.rm_sizes = [rm.num_states for rm in machines]
        self.q_strides = np.array([math.prod(self.rm_sizes[i + 1 :]) for i in range(len(machines))], dtype=np.int64)
        self.num_q = math.prod(self.rm_sizes)
        self.labels = np.zeros((len(machines), 0), dtype=np.int64)
        self.rows = PairTable(self._allocate)
        """``rows(state ids, q indices)``: the Q-table rows of (s, q₁ … q_n), allocated on first sight."""
        self.row_state: list[int] = []
        self.row_q: list[int] = []
        width = max(action_sizes)
        self.pad = np.arange(width)[None, :] >= np.array(action_sizes)[:, None]  # (agents, width)
        self.q = np.zeros((len(machines), 0, width))
        """Every agent's Q_i in one array, shape (agents, rows, max |A_i|); an agent with fewer
        actions has −∞ in its missing columns, so no greedy choice and no maximum sees them."""
        self.scratch = np.empty(0, dtype=np.intp)  # (``stacked_collision_update``'s work space)
        self.labelled = 0

    def ensure(self, sids: npt.NDArray[np.int64]) -> None:
        """Label every state id up to ``max(sids)``."""
        top = int(sids.max())
        have = self.labels.shape[1]
        if top >= have:
            labels = np.zeros((len(self.machines), max(top + 1, 2 * have, 256)), dtype=np.int64)
            labels[:, :have] = self.labels
            self.labels = labels
        for sid in range(self.labelled, top + 1):
            state = self.sampler.state_of(sid)
            for i, rm in enumerate(self.machines):
                self.labels[i, sid] = rm.label(state)
        self.labelled = max(self.labelled, top + 1)

    def _allocate(self, sids: npt.NDArray[np.int64], qidx: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        start = len(self.row_state)
        self.row_state.extend(sids.tolist())
        self.row_q.extend(qidx.tolist())
        total = len(self.row_state)
        if total > self.q.shape[1]:
            grown = np.zeros((self.q.shape[0], max(total, 2 * self.q.shape[1], 1024), self.q.shape[2]))
            grown[:, : self.q.shape[1]] = self.q
            grown[self.pad[:, None, :].repeat(grown.shape[1], axis=1)] = -np.inf
            self.q = grown
            self.scratch = np.empty(grown.size, dtype=np.intp)
        return np.arange(start, total)

    def q_index(self, qs: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """qs: (n agents, E) RM states → one combined index per episode."""
        return (qs * self.q_strides[:, None]).sum(axis=0)


def maqrm(
    game: RestorableGame,
    specs: Mapping[AgentID, Spec],
    *,
    seed: int | np.random.Generator | None = 0,
    steps: int | None = MAQRMConfig.steps,
    exploration: float = MAQRMConfig.exploration,
    learning_rate: float = MAQRMConfig.learning_rate,
    discount: float = MAQRMConfig.discount,
    envs: int = MAQRMConfig.envs,
    rollouts: int = MAQRMConfig.rollouts,
    on_progress: ProgressCallback | None = None,
) -> BaselineResult:
    """Multi-agent QRM (Alg. 8): independent ε-greedy Q-learners on the RM product.

    The settings are the fields of ``baselines.config.MAQRMConfig`` (their defaults are written there).

    Args:
        game: a game following the protocol (resets and steps only; no ``restore`` needed).
        specs: one spec per agent (exactly the game's ``possible_agents``).
        seed: the one seed every random choice flows from.
        steps: the simulator-step budget N (default: the game's ``default_maqrm_steps`` if it
            has one, else 2,000,000). Whole episodes of H steps are played: ⌊N / H⌋ of them.
        exploration, learning_rate, discount: ε of ε-greedy, α, γ (default: the published ones of ``QLearningConfig``).
        envs: episodes run in lockstep on the vectorized simulator (1 = Alg. 8 verbatim). Larger
            batches are faster per step but learn worse: on a one-agent 4×4 reachability task
            (1M steps) 32 and 64 reach the optimum 0.95, 128 reaches 0.91 and 256 only 0.03,
            because every batch starts from s₀ and its collided updates move Q at rate ≈ 1.
        rollouts: greedy-policy episodes for the Monte-Carlo estimate of J_i (counted apart).
        on_progress: called with ("training", episodes done, episodes) now and then.

    Returns:
        A ``BaselineResult`` (algorithm "maqrm", status "ok") whose policy is the greedy joint
        policy, a stationary ``TimedPolicy`` over (s, q₁ … q_n).

    Raises:
        ValueError: a setting out of range or specs that do not match the game's agents.
        GameCapabilityError: the game lacks ``reset``/``step``/``snapshot`` or Discrete actions.
    """
    wall0, cpu0 = time.perf_counter(), time.process_time()
    settings = MAQRMConfig(
        steps=steps, exploration=exploration, learning_rate=learning_rate, discount=discount, envs=envs,
        rollouts=rollouts,
    ).checked(game)
    steps = int(settings.steps)  # type: ignore[arg-type]  # resolved by checked()
    exploration, learning_rate, discount = settings.exploration, settings.learning_rate, settings.discount
    envs, rollouts = settings.envs, settings.rollouts
    check_game_and_specs(game, specs, "MAQRM")
    check_seed(seed)
    check_callback("on_progress", on_progress)
    rng = as_generator(seed)
    sampler = Sampler(game, rng=rng, require_restore=False, who="MAQRM")
    agents = list(sampler.agents)
    check_specs_on_state(specs, sampler.initial_state)
    horizon = int(game.horizon)
    machines = [reward_machine(specs[a]) for a in agents]
    sizes = sampler.action_sizes
    n = len(agents)
    a_strides = np.array([math.prod(sizes[i + 1 :]) for i in range(n)], dtype=np.int64)
    prod = _Product(sampler, machines, sizes)
    # every agent's δ_u and δ_r in one array each, indexed [agent, q, label] (padded with 0)
    q_max, l_max = max(rm.table.shape[0] for rm in machines), max(rm.table.shape[1] for rm in machines)
    trans = np.zeros((n, q_max, l_max), dtype=np.int64)
    rew = np.zeros((n, q_max, l_max))
    for i, rm in enumerate(machines):
        trans[i, : rm.table.shape[0], : rm.table.shape[1]] = rm.table
        rew[i, : rm.table.shape[0], : rm.table.shape[1]] = rm.reward_table
    q0 = np.array([rm.initial for rm in machines], dtype=np.int64)
    s0 = sampler.index(sampler.reset())

    def run(n_episodes: int, explore: float, learn: bool) -> npt.NDArray[np.float64]:
        """Play n_episodes in lockstep; returns each episode's RM return per agent, shape (n, E)."""
        sids = np.full(n_episodes, s0, dtype=np.int64)
        qs = np.repeat(q0[:, None], n_episodes, axis=1)
        returns = np.zeros((n, n_episodes))
        prod.ensure(sids)
        rows = prod.rows(sids, prod.q_index(qs))
        agent_ids = np.arange(n)[:, None]
        for t in range(horizon):
            q_rows = prod.q.take(rows, axis=1)  # (n, E, max |A_i|)
            if learn:  # while learning, ties among the greedy actions are broken at random
                ties = q_rows >= q_rows.max(axis=2, keepdims=True)
                noise = np.zeros(q_rows.shape)
            else:  # the returned policy: the lowest greedy action (deterministic)
                acts = q_rows.argmax(axis=2)
            # the draws, agent by agent in the order of Alg. 8's loop: tie-breaking noise
            # (E × |A_i|), then the exploration coin (E) and the random actions it calls for
            explored = []
            for i in range(n):
                cells = n_episodes * sizes[i] if learn else 0
                if not cells and explore <= 0.0:
                    continue
                u = rng.random(cells + n_episodes) if explore > 0.0 else rng.random(cells)
                if learn:
                    noise[i, :, : sizes[i]] = u[:cells].reshape(n_episodes, sizes[i])
                if explore > 0.0:
                    mask = u[cells:] < explore
                    k = int(np.count_nonzero(mask))
                    if k:
                        explored.append((i, mask, rng.integers(sizes[i], size=(k,))))  # (a tuple: faster, same draws)
            if learn:
                acts = (noise * ties).argmax(axis=2)
            for i, mask, random_actions in explored:
                acts[i, mask] = random_actions
            joint = (acts * a_strides[:, None]).sum(axis=0)
            nxt = sampler.sample_batch(sids, joint)
            prod.ensure(nxt)
            labs = prod.labels[:, sids]
            r = rew[agent_ids, qs, labs]
            q_next = trans[agent_ids, qs, labs]
            last = t == horizon - 1
            if last:  # the episode also reads s_H (terminal update, line 14)
                r += rew[agent_ids, q_next, prod.labels[:, nxt]]
                rows2 = rows
            else:
                rows2 = prod.rows(nxt, prod.q_index(q_next))
            returns += r
            if learn:
                target = r if last else r + discount * prod.q.take(rows2, axis=1).max(axis=2)
                _update(prod.q, np.broadcast_to(rows, acts.shape), acts, target, learning_rate, prod.scratch)
            sids, qs, rows = nxt, q_next, rows2
        return returns

    episodes = steps // horizon
    done = 0
    with sampler.phase("training"):
        while done < episodes:
            batch = min(envs, episodes - done)
            run(batch, exploration, True)
            done += batch
            if on_progress is not None:
                on_progress("training", done, episodes)
    with sampler.phase("evaluation"):
        returns = run(rollouts, 0.0, False)
    scores = {str(a): float(returns[i].mean()) for i, a in enumerate(agents)}
    # line 25: the greedy joint policy on every (s, q) row learned
    table: dict[tuple[None, Any, tuple[int, ...]], dict[tuple[int, ...], float]] = {}
    n_rows = len(prod.row_state)
    if n_rows:
        greedy = prod.q[:, :n_rows].argmax(axis=2).T
        q_combo = np.array(prod.row_q, dtype=np.int64)
        q_parts = np.stack([(q_combo // prod.q_strides[i]) % prod.rm_sizes[i] for i in range(n)], axis=1)
        for row, sid in enumerate(prod.row_state):
            action = tuple(int(x) for x in greedy[row])
            if any(action):  # (0, …, 0) is the default: keep the table small
                table[(None, sampler.state_of(sid), tuple(int(x) for x in q_parts[row]))] = {action: 1.0}
    policy = TimedPolicy(agents, machines, table, (0,) * n, timed=False)
    samples = sampler.counts("training", "evaluation")
    return BaselineResult(
        algorithm="maqrm",
        found=True,
        policy=policy,
        welfare=float(np.mean(list(scores.values()))),
        scores=scores,
        samples=samples,
        wall_time=time.perf_counter() - wall0,
        cpu_time=time.process_time() - cpu0,
        config={**dataclasses.asdict(settings), "episodes": int(episodes)},
        seed=seed if isinstance(seed, int) else None,
        stats={
            "q_rows": n_rows,
            "states_seen": prod.labelled,
            "vectorized_simulator": sampler.vectorized,
            "reward_machine_states": {str(a): rm.num_states for a, rm in zip(agents, machines)},
        },
        specs={str(a): str(s) for a, s in specs.items()},
    )
