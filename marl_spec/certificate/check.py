"""Re-certifying a saved policy from fresh samples: ε̄ of π ⋈ τ, independent of the search's samples.

A search's ε̄ is built from the very samples it chose π from; (★) of ``confidence`` makes that
sound, but a user who receives a policy may want the bound from draws of their own:

    M̃' ← BFS-ESTIMATE(M, K) with a held-out split (Alg. 5; a tenth of each pair's draws fixes its
         cells, the rest count them)
    ε̄  ← certify(M̃', π, ℛ⃗, p)                     # ``certify``: max_j (U_j − L_j)

With ``reachable=True`` the estimate is restricted to the pairs the bound can use: those that π, or
a unilateral deviation from π, plays at a (state, memory, t) node reachable that way
(``reachable_estimate``); every other pair keeps zero draws and the whole simplex as its set.

The fresh draws come from a generator of their own (``check_generator``), never from the stream a
search with the same seed used, so the check is a second, independent look at the game. With
probability ≥ 1 − p over these draws, ε̄ ≥ ε_min(π): "certified" (ε̄ ≤ ε) then means π is an
ε-Nash equilibrium of the real game at confidence 1 − p.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import StateBudgetExceeded
from ..markov.budget import DEFAULT_MAX_STATES
from ..markov.empirical import EmpiricalGame
from ..markov.estimate import bfs_estimate, heldout_split
from ..markov.protocols import RestorableGame
from ..markov.sampler import Sampler
from ..policy import JointPolicy
from ..spectrl.ast import Spec
from ..spectrl.reward_machine import reward_machine
from ..types import AgentID
from ..validation import check_game_and_specs, check_policy, check_seed, check_specs_on_state, in_range, positive_int
from .certify import Certificate, certify

__all__ = ["CheckReport", "check_result", "check_generator", "reachable_estimate", "CHECK_STREAM"]

CHECK_STREAM = 0x636865636B
"""The spawn key of the check's generator ("check" in ASCII): seed S of a check and seed S of a
search draw from different streams."""


def check_generator(seed: int) -> np.random.Generator:
    """The generator of a check with ``seed``: ``SeedSequence(seed, spawn_key=(CHECK_STREAM,))``, a
    stream no search (``default_rng(seed)``) shares."""
    check_seed(seed)
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(CHECK_STREAM,)))


def reachable_estimate(
    sampler: Sampler, policy: JointPolicy, *, samples_per_pair: int, split: int, horizon: int,
    max_states: int = DEFAULT_MAX_STATES,
) -> EmpiricalGame:
    """BFS-ESTIMATE (Alg. 5) on the pairs π and its unilateral deviations play, K draws each.

    Forward over the layers t = 0 … H − 1 of nodes (s, m) reached from (s₀, m₀): at each node the
    joint actions of π's support and every one-agent change of them (the rows ``robust_dp`` reads),
    each pair sampled once (``split`` draws fixing its cells, then K − split held out), the memory
    advanced on each successor seen. A pair never played keeps no draw: its set is the whole
    simplex, which holds with probability 1, so the estimate declares the levels (0, K) and (★)
    of ``confidence`` splits its failure budget over both.

    Raises:
        StateBudgetExceeded: more than ``max_states`` states were discovered.
    """
    k = samples_per_pair
    sizes = sampler.action_sizes
    joints = sampler.joint_actions
    index = {j: i for i, j in enumerate(joints)}
    start = sampler.steps
    states = [sampler.initial_state]
    ids = {states[0]: 0}
    drawn: dict[tuple[int, int], tuple[dict[int, int], dict[int, int]]] = {}

    def sample(s: int, a: int) -> dict[int, int]:
        if (s, a) not in drawn:
            first = sampler.sample_counts(states[s], joints[a], split)
            held = sampler.sample_counts(states[s], joints[a], k - split)
            for succ in (*first, *held):
                if succ not in ids:
                    if len(states) >= max_states:
                        raise StateBudgetExceeded(
                            f"the check discovered more than max_states={max_states} states; raise max_states"
                        )
                    ids[succ] = len(states)
                    states.append(succ)
            total: dict[int, int] = {}
            for succ, c in (*first.items(), *held.items()):
                total[ids[succ]] = total.get(ids[succ], 0) + c
            drawn[(s, a)] = (total, {ids[x]: c for x, c in held.items()})
        return drawn[(s, a)][0]

    layer = {(0, policy.initial_memory())}
    for t in range(horizon):
        following: set[tuple[int, Any]] = set()
        for s, m in layer:
            played: set[tuple[int, ...]] = set()
            for joint, pr in policy.action_distribution(m, states[s], t).items():
                if pr > 0:
                    joint = tuple(int(x) for x in joint)
                    played.update(joint[:j] + (alt,) + joint[j + 1 :] for j in range(len(sizes)) for alt in range(sizes[j]))
            for joint in played:
                for s2 in sample(s, index[joint]):
                    following.add((s2, policy.next_memory(m, states[s], joint, states[s2], t)))
        layer = following
    empty = np.zeros(0, dtype=np.int64)

    def arrays(counts: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
        keys = np.asarray(sorted(counts), dtype=np.int64)
        return keys, np.asarray([counts[int(x)] for x in keys], dtype=np.int64)

    rows = [[arrays(drawn[(s, a)][0]) if (s, a) in drawn else (empty, empty) for a in range(len(joints))] for s in range(len(states))]
    held_rows = [[arrays(drawn[(s, a)][1]) if (s, a) in drawn else (empty, empty) for a in range(len(joints))] for s in range(len(states))]
    return EmpiricalGame(
        agents=list(sampler.agents), action_sizes=sizes, joint_actions=list(joints), states=states, horizon=horizon,
        samples_per_pair=k, next_states=[[r[0] for r in row] for row in rows], counts=[[r[1] for r in row] for row in rows],
        num_samples=sampler.steps - start, index=ids, heldout_next=[[r[0] for r in row] for row in held_rows],
        heldout_counts=[[r[1] for r in row] for row in held_rows], levels=(0, k),
    )


@dataclass
class CheckReport:
    """What ``check_result`` measured (JSON: ``to_json``).

    Attributes:
        certificate: ε̄ and its parts (per agent L_j ≤ J_j and U_j ≥ j's best deviation).
        epsilon: the Nash factor ε the verdict compares ε̄ with (None: no verdict).
        samples: simulator steps of the fresh BFS-ESTIMATE (every one counted by its ``Sampler``).
        samples_per_pair: K of that estimate; ``split``: draws per pair that fixed the cells.
        states: states the estimate discovered.
        seed: the check's seed (its draws: ``check_generator(seed)``).
        reachable: whether only the pairs π and its unilateral deviations play were sampled.
        exact_epsilon_min: the exact ε_min(π) on the true model, when the caller computed it
            (``marl_spec.evaluation.exact_scores``); None otherwise.
    """

    certificate: Certificate
    epsilon: float | None
    samples: int
    samples_per_pair: int
    split: int
    states: int
    seed: int
    reachable: bool = False
    exact_epsilon_min: float | None = None
    exact: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def epsilon_bound(self) -> float:
        """ε̄ ≥ ε_min(π) with probability ≥ 1 − p."""
        return self.certificate.epsilon_bound

    @property
    def pairs_sampled(self) -> int:
        """Pairs with K fresh draws."""
        return self.samples // self.samples_per_pair

    @property
    def certified(self) -> bool:
        """ε̄ ≤ ε (False when no ε was given)."""
        return self.epsilon is not None and self.certificate.certifies(self.epsilon)

    @property
    def sound(self) -> bool | None:
        """ε̄ ≥ the exact ε_min (None without the exact value); False would be a failure of (★),
        an event of probability ≤ p, or a bug."""
        if self.exact_epsilon_min is None:
            return None
        return self.epsilon_bound >= self.exact_epsilon_min - 1e-9

    def verdict(self) -> str:
        """"certified" / "not certified" at ε, or "no ε given"."""
        if self.epsilon is None:
            return "no ε given"
        p = self.certificate.p
        if self.certified:
            return f"certified: ε̄ = {self.epsilon_bound:.4f} ≤ ε = {self.epsilon:g} with probability ≥ {1 - p:g}"
        return f"not certified: ε̄ = {self.epsilon_bound:.4f} > ε = {self.epsilon:g} (at confidence {1 - p:g})"

    def summary(self) -> str:
        """Lines for a terminal: ε̄, per agent L_j, U_j and U_j − L_j, the samples, the verdict."""
        c = self.certificate
        lines = [
            f"ε̄ = {c.epsilon_bound:.4f} (an upper bound on ε_min with probability ≥ {1 - c.p:g})",
        ]
        for agent, b in c.agents.items():
            lines.append(
                f"  {agent}: J ≥ {b['J_lower']:.4f}  dev ≤ {b['deviation_upper']:.4f}  gain ≤ {b['gain_upper']:.4f}"
            )
        lines.append(
            f"samples: {self.samples / 1e6:.3f}M fresh (K={self.samples_per_pair} per pair over {self.pairs_sampled} "
            f"{'reachable ' if self.reachable else ''}pairs "
            f"of {self.states} states, {c.heldout_samples / 1e6:.3f}M held out; seed {self.seed})"
        )
        if self.exact_epsilon_min is not None:
            lines.append(
                f"exact ε_min on the true model: {self.exact_epsilon_min:.4f} "
                f"({'ε̄ ≥ ε_min: sound' if self.sound else 'ε̄ < ε_min: THE BOUND FAILED'})"
            )
        lines.append(self.verdict())
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        data = {k: v for k, v in asdict(self).items() if k not in ("certificate", "exact")}
        data["certificate"] = self.certificate.to_json()
        data["epsilon_bound"] = self.epsilon_bound
        data["certified"] = self.certified
        if self.exact is not None:
            data["exact"] = self.exact
        return data


def check_result(
    game: RestorableGame, specs: Mapping[AgentID, Spec], policy: JointPolicy, *, samples_per_pair: int = 2000,
    p: float = 0.05, seed: int = 0, epsilon: float | None = None, max_states: int = DEFAULT_MAX_STATES,
    reachable: bool = False,
) -> CheckReport:
    """ε̄ of ``policy`` from a fresh BFS-ESTIMATE of ``game`` (module docstring).

    Args:
        game: a game following the protocol (``marl_spec.markov.protocols``), with ``restore``;
            only its sampling interface is used.
        specs: one spec per agent (those the policy was found for).
        policy: any ``JointPolicy`` for the game's agents (e.g. a result's π ⋈ τ).
        samples_per_pair: K ≥ 2 of the fresh estimate (a tenth of it, at least one, fixes the cells).
        p: failure probability of the bound, 0 < p < 1.
        seed: seeds the check's own stream (``check_generator``).
        epsilon: the Nash factor of the verdict (None: report ε̄ only).
        max_states: BFS-ESTIMATE's state budget; the union bound is split over its
            ``max_states · |A|`` labels.
        reachable: sample only the pairs π and its unilateral deviations play
            (``reachable_estimate``) instead of every pair BFS-ESTIMATE reaches.

    Returns:
        A ``CheckReport`` (``exact_epsilon_min`` left None: exact evaluation is the caller's).

    Raises:
        ValueError: bad K, p, ε, seed, or specs that do not match the game's agents.
        StateBudgetExceeded: the game has more reachable states than ``max_states``.
    """
    k = positive_int("samples_per_pair", samples_per_pair)
    if k < 2:
        raise ValueError("samples_per_pair must be at least 2 (some draws fix the cells, the others count them), got 1")
    in_range("p", p, 0.0, 1.0, low_open=True)
    if p >= 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    if epsilon is not None:
        in_range("epsilon", epsilon, 0.0, 1.0, low_open=True)
    positive_int("max_states", max_states)
    check_game_and_specs(game, specs, "check")
    check_policy(game, policy, "check")
    sampler = Sampler(game, rng=check_generator(seed), who="check")
    check_specs_on_state(specs, sampler.initial_state)
    machines = [reward_machine(specs[a]) for a in sampler.agents]
    split = heldout_split(k)  # K ≥ 2: at least one
    with sampler.phase("check"):
        if reachable:
            model = reachable_estimate(sampler, policy, samples_per_pair=k, split=split, horizon=int(game.horizon), max_states=max_states)
        else:
            model = bfs_estimate(sampler, samples_per_pair=k, horizon=int(game.horizon), max_states=max_states, split=split)
    certificate = certify(model, policy, machines, p=p, max_pairs=max_states * model.num_joint_actions, weights=False)
    return CheckReport(
        certificate=certificate, epsilon=None if epsilon is None else float(epsilon), samples=int(sampler.steps),
        samples_per_pair=k, split=split, states=model.num_states, seed=int(seed), reachable=bool(reachable),
    )
