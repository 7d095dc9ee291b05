"""Conformance checks for games following ``marl_spec.markov.protocols`` (reusable for your own games).

- ``restorable_game_test``: snapshots are hashable and complete, ``restore`` round-trips, and
  the same seed gives the same trajectory (Assumption 6.1);
- ``model_agreement_test``: the simulator's next-state frequencies agree with
  ``transition_distribution`` (chi-square goodness of fit);
- ``distribution_sums_to_one``: every ``transition_distribution`` is a probability distribution;
- ``reachable_states``: breadth-first search over the exact model.

Each check raises ``AssertionError`` with a message saying what went wrong.

Example:
    >>> from games import make
    >>> env = make("single-lane")
    >>> restorable_game_test(env)
    >>> len(reachable_states(env))
    125
"""

from __future__ import annotations

import itertools
from collections import Counter, deque
from collections.abc import Hashable, Iterable, Sequence
from typing import Any

import numpy as np
from scipy.special import chdtrc

__all__ = [
    "restorable_game_test",
    "model_agreement_test",
    "factorization_test",
    "distribution_sums_to_one",
    "reachable_states",
    "joint_actions",
    "chisquare_pvalue",
]


def joint_actions(env: Any) -> list[tuple[int, ...]]:
    """All joint actions of ``env`` (Discrete action spaces) as tuples in agent order."""
    sizes = [int(env.action_space(agent).n) for agent in env.possible_agents]
    return list(itertools.product(*(range(n) for n in sizes)))


def _random_actions(env: Any, rng: np.random.Generator) -> dict[Any, int]:
    return {agent: int(rng.integers(env.action_space(agent).n)) for agent in env.possible_agents}


def _rollout(env: Any, seed: int, steps: int) -> list[Hashable]:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    states = [env.snapshot()]
    for _ in range(steps):
        if not env.agents:
            break
        env.step(_random_actions(env, rng))
        states.append(env.snapshot())
    return states


def restorable_game_test(env: Any, *, steps: int = 5, seed: int = 0) -> None:
    """Check snapshot/restore (Assumption 6.1) and seed determinism over ``steps`` random steps.

    Raises:
        AssertionError: a snapshot is unhashable or changes under later steps, ``restore`` does
            not reproduce the snapshot or revive all agents, or a seed does not fix the trajectory.
    """
    states = _rollout(env, seed, steps)
    for state in states:
        try:
            hash(state)
        except TypeError as exc:
            raise AssertionError(f"snapshot {state!r} is not hashable: {exc}") from None
    again = _rollout(env, seed, steps)
    assert again == states, f"the same seed gave different trajectories:\n  {states}\n  {again}"
    for state in states:
        copy_before = repr(state)
        obs = env.restore(state)
        assert env.snapshot() == state, f"restore({state!r}) then snapshot() gave {env.snapshot()!r}"
        assert list(env.agents) == list(env.possible_agents), "restore must make every agent live again"
        assert isinstance(obs, dict) and set(env.agents) <= set(obs), "restore must return every agent's observation"
        env.step(_random_actions(env, np.random.default_rng(seed)))
        assert repr(state) == copy_before, f"snapshot {copy_before} changed when the env stepped on"
    # From a restored state, the same seed gives the same next states.
    first = states[-1]
    outcomes = []
    for _ in range(2):
        env.reset(seed=seed + 1)
        env.restore(first)
        env.step(_random_actions(env, np.random.default_rng(seed)))
        outcomes.append(env.snapshot())
    assert outcomes[0] == outcomes[1], f"restore + step is not deterministic under a fixed seed: {outcomes}"


def model_agreement_test(
    env: Any,
    state: Hashable,
    joint_action: Sequence[int],
    *,
    n: int = 5000,
    seed: int = 0,
    threshold: float = 1e-3,
    method: str = "step",
) -> float:
    """Chi-square test of sampled next states against ``transition_distribution(state, joint_action)``.

    Args:
        env: a game with ``restore``, ``step``, ``snapshot`` and ``transition_distribution``.
        state, joint_action: the pair to test (joint action in agent order).
        n: number of samples.
        seed: seeds the env's generator (``env.reset(seed=seed)``).
        threshold: the smallest acceptable p-value.
        method: ``"step"`` (``restore`` + ``step`` + ``snapshot``, the simulator path) or
            ``"sample_transition"`` (the game's fast sampler).

    Returns:
        The p-value (1.0 when the distribution is deterministic and every sample matches).

    Raises:
        AssertionError: an impossible next state was sampled, or the p-value is below ``threshold``.
    """
    dist = env.transition_distribution(state, tuple(joint_action))
    env.reset(seed=seed)
    actions = dict(zip(env.possible_agents, (int(a) for a in joint_action)))
    counts: Counter[Hashable] = Counter()
    for _ in range(n):
        if method == "step":
            env.restore(state)
            env.step(actions)
            counts[env.snapshot()] += 1
        elif method == "sample_transition":
            counts[env.sample_transition(state, tuple(joint_action))] += 1
        else:
            raise ValueError(f"method must be 'step' or 'sample_transition', got {method!r}")
    impossible = [s for s in counts if dist.get(s, 0.0) <= 0.0]
    assert not impossible, f"sampled next state(s) {impossible[:5]} have probability 0 under the model"
    observed, expected = _pooled(counts, dist, n)
    if len(observed) < 2:
        return 1.0
    p_value = chisquare_pvalue(observed, expected)
    assert p_value > threshold, (
        f"sampled next states from {state!r} under {tuple(joint_action)} disagree with the model "
        f"(chi-square p = {p_value:.3g} <= {threshold}); counts {dict(counts)}, model {dist}"
    )
    return p_value


def chisquare_pvalue(observed: Sequence[float], expected: Sequence[float]) -> float:
    """The p-value of Pearson's chi-square statistic Σ (O − E)² / E with ``len(observed)`` − 1
    degrees of freedom (what ``scipy.stats.chisquare`` returns, without importing scipy.stats)."""
    obs, exp = np.asarray(observed, dtype=float), np.asarray(expected, dtype=float)
    return float(chdtrc(len(obs) - 1, float(((obs - exp) ** 2 / exp).sum())))


def _pooled(counts: Counter[Hashable], dist: dict[Hashable, float], n: int) -> tuple[list[float], list[float]]:
    """Observed and expected counts, outcomes with expected count < 5 pooled into one bin."""
    total = sum(dist.values())
    observed, expected = [], []
    small_obs = small_exp = 0.0
    for outcome, prob in dist.items():
        exp = n * prob / total
        if exp < 5.0:
            small_obs += counts.get(outcome, 0)
            small_exp += exp
        else:
            observed.append(float(counts.get(outcome, 0)))
            expected.append(exp)
    if small_exp > 0.0:
        observed.append(small_obs)
        expected.append(small_exp)
    return observed, expected


def distribution_sums_to_one(
    env: Any, states: Iterable[Hashable], *, actions: Iterable[Sequence[int]] | None = None, atol: float = 1e-9
) -> int:
    """Check that ``transition_distribution`` is a distribution for every state and joint action.

    Returns:
        The number of (state, joint action) pairs checked.

    Raises:
        AssertionError: a probability is not positive and finite, or they do not sum to 1.
    """
    action_list = list(joint_actions(env) if actions is None else actions)
    checked = 0
    for state in states:
        for action in action_list:
            dist = env.transition_distribution(state, tuple(action))
            bad = {s: p for s, p in dist.items() if not (np.isfinite(p) and 0.0 < p <= 1.0 + atol)}
            assert not bad, f"transition_distribution({state!r}, {tuple(action)}) has invalid probabilities {bad}"
            total = float(sum(dist.values()))
            assert abs(total - 1.0) <= atol, (
                f"transition_distribution({state!r}, {tuple(action)}) sums to {total!r}, not 1"
            )
            checked += 1
    return checked


def reachable_states(env: Any, start: Hashable | None = None, *, limit: int = 1_000_000) -> set[Hashable]:
    """The states reachable from ``start`` (default: the env's initial state) under the exact model."""
    if start is None:
        env.reset()
        start = env.snapshot()
    actions = joint_actions(env)
    seen = {start}
    queue = deque([start])
    while queue:
        state = queue.popleft()
        for action in actions:
            for nxt in env.transition_distribution(state, action):
                if nxt not in seen:
                    seen.add(nxt)
                    if len(seen) > limit:
                        raise AssertionError(f"more than {limit} reachable states")
                    queue.append(nxt)
    return seen


def factorization_test(env: Any, states: Iterable[Hashable] | None = None, *, atol: float = 1e-9) -> int:
    """Check a ``FactoredTransitions`` declaration against the exact model: for every state of
    ``states`` (default: every reachable one) and joint action, P(s, a, ·) is the product of its
    per-agent marginals over ``state_parts``, and agent i's marginal is the same at every pair with
    the same ``factor_keys`` entry. Returns the number of pairs checked.

    Raises:
        AssertionError: naming the first pair whose distribution is not the declared product, or the
            first key whose marginal differs between two pairs.
    """
    seen: dict[tuple[int, Hashable], tuple[Hashable, tuple[int, ...], dict[Hashable, float]]] = {}
    checked = 0
    for s in sorted(reachable_states(env) if states is None else states, key=repr):
        for a in joint_actions(env):
            dist = env.transition_distribution(s, a)
            parts = {succ: tuple(env.state_parts(succ)) for succ in dist}
            marginals: list[dict[Hashable, float]] = [{} for _ in env.possible_agents]
            for succ, prob in dist.items():
                for i, part in enumerate(parts[succ]):
                    marginals[i][part] = marginals[i].get(part, 0.0) + prob
            for succ, prob in dist.items():
                product = float(np.prod([marginals[i][part] for i, part in enumerate(parts[succ])]))
                assert abs(product - prob) <= atol, (
                    f"P({s!r}, {a!r}, {succ!r}) = {prob:.6g}, but the product of the agents' marginals is "
                    f"{product:.6g}: the transition does not factor over state_parts"
                )
            for i, key in enumerate(env.factor_keys(s, a)):
                before = seen.setdefault((i, key), (s, a, marginals[i]))
                other = before[2]
                assert set(other) == set(marginals[i]) and all(abs(other[k] - marginals[i][k]) <= atol for k in other), (
                    f"agent {i}'s key {key!r}: its next part is distributed as {other} at ({before[0]!r}, {before[1]!r}) "
                    f"but as {marginals[i]} at ({s!r}, {a!r}): the factor key does not determine it"
                )
            checked += 1
    return checked
