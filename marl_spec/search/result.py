"""What HIGHNASHSEARCH (Alg. 3) returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..nash.nash_policy import NashPolicy
from ..run_result import RunResult

__all__ = ["SearchResult"]


@dataclass(kw_only=True)
class SearchResult(RunResult):
    """What ``high_nash_search`` returns (``to_json`` adds ``"algorithm": "high-nash"``, ``"status"``
    and ``"version"``).

    Attributes:
        found: whether a candidate passed VERIFYNASH.
        policy: π ⋈ τ (a ``NashPolicy``) when found, else None.
        welfare: mean of ``scores`` (the accepted or, if none, the best candidate).
        scores: Ĵ_i(π) per agent, exact on the estimated model.
        scores_mc: the source's own estimates of J_i(π) (Monte Carlo for path policies, the
            planner's values on M̃ for planned ones).
        deviations: dev_j per agent (min-max value of the punishment game).
        candidates: every verified candidate in verification order (``CandidateVerdict.record``: its
            rank, source and the source's fields, Ĵ_j, dev_j, |M| and whether it was accepted).
        samples: simulator steps per phase (enumeration, estimation, evaluation) and total.
        verdict: "PAC-certified" (ε̄ ≤ ε), "not certified: ε̄ = … > ε = …; …" (passed VERIFYNASH on
            M̃ only; it names the samples the bound projects to certify) or "no equilibrium found";
            with ``model="exact"``: "exact ε-Nash equilibrium (ε_min = …)" or "not an ε-Nash
            equilibrium: exact ε_min = … > ε".
        epsilon_bound: ε̄, an upper bound on the real game's ε_min(π ⋈ τ) that holds with
            probability ≥ 1 − p over the estimation samples (``marl_spec.certificate``); None when
            nothing was accepted or the run kept no held-out draws (``certify=False``); with
            ``model="exact"``, ε_min(π ⋈ τ) itself.
        certificate: what ε̄ is made of: per agent the bounds L_j ≤ J_j and U_j ≥ the best
            deviation's value, the confidence method, p and the samples used (or None); with
            ``model="exact"``: ``{"method": "exact", "epsilon_min", "agents", "samples": 0}``.
        certified_delta: the δ that the K used certifies at p (Lemma 6.9 / Thm. 6.10 inverted).
        a_priori_samples_per_pair: the K per (state, joint action) that Thm. 6.10 needs for the requested
            δ at p (Alg. 5, line 2, with this run's |S̃|, |M|, |Q|, H and |A|): the a-priori bound, beside
            which ε̄ is measured from the samples actually drawn.
        requested_delta: the δ asked for (the acceptance margin is ε − δ).
        samples_per_pair: the K used by BFS-ESTIMATE.
        punishments_pure: whether every punishment strategy is pure (None when not found).
        wall_time, cpu_time: seconds.
        config: the ``SearchConfig`` as a dict; seed: the seed (None for a Generator).
        stats: sizes and solver counters (model states, candidates enumerated, stage games, …).
        game: the game's name, when the caller sets it (``marl-search run`` writes it into the
            JSON; ``high_nash_search`` leaves it empty).
        specs: agent → its spec as text.
    """

    algorithm: str = "high-nash"
    policy: NashPolicy | None
    scores_mc: dict[str, float]
    deviations: dict[str, float]
    candidates: list[dict[str, Any]]
    verdict: str
    epsilon_bound: float | None = None
    certificate: dict[str, Any] | None = None
    certified_delta: float
    a_priori_samples_per_pair: int | None = None
    requested_delta: float
    samples_per_pair: int
    punishments_pure: bool | None

    def verdict_text(self) -> str:
        """``verdict``: "PAC-certified", "not certified: ε̄ = … > ε = …; …" or "no equilibrium found"."""
        return self.verdict

    def summary(self) -> str:
        """A few lines for a terminal: verdict, welfare, J/dev/gain per agent, samples, candidates and time."""
        lines = [f"verdict: {self.verdict} (ε={self.config['epsilon']}, δ={self.requested_delta})"]
        if self.certificate is not None and self.certificate.get("method") == "exact":
            lines.append(f"exact: ε_min = {self.certificate['epsilon_min']:.4f} on the true model (no samples)")
        elif self.certificate is not None and self.epsilon_bound is not None:
            c = self.certificate
            draws = "held-out factor draws pooled over" if "pooled" in str(c.get("method", "")) else "held-out draws,"
            rolled = f", {c['rollouts']} rollouts" if c.get("rollouts") else ""
            lines.append(
                f"certificate: ε̄ = {self.epsilon_bound:.3f} with probability ≥ {1 - c['p']:g} "
                f"({c['heldout_samples'] / 1e6:.3f}M {draws} {c['pairs']} pairs{rolled})"
            )
            if self.epsilon_bound > self.config["epsilon"] and self.config.get("sample_budget") == "verify":
                lines.append('  sample_budget="certify" (the default) samples until ε̄ ≤ ε where that is in reach')
        else:
            lines.append("certificate: none")
        if self.a_priori_samples_per_pair is not None:
            pairs = self.stats.get("model_states", 0) * self.stats.get("joint_actions", 0)
            lines.append(
                f"a-priori bound (Thm. 6.10): δ={self.requested_delta} at p={self.config['p']} would need "
                f"K={self.a_priori_samples_per_pair:.3g} samples per (state, joint action), "
                f"{self.a_priori_samples_per_pair * pairs:.3g} in all"
            )
        lines.append(f"welfare: {self.welfare:.3f}")
        source = self.candidates[-1].get("source", "path") if self.candidates else "path"
        label = "MC" if source == "path" else "planner"
        for agent in self.scores:
            lines.append(
                f"  {agent}: J={self.scores[agent]:.3f} ({label} {self.scores_mc.get(agent, float('nan')):.3f})  "
                f"dev={self.deviations[agent]:.3f}  gain={self.deviations[agent] - self.scores[agent]:+.3f}"
            )
        s = self.samples
        lines.append(
            f"samples: {s['total'] / 1e6:.3f}M (enumeration {s['enumeration'] / 1e6:.3f}M, "
            f"estimation {s['estimation'] / 1e6:.3f}M, evaluation {s['evaluation'] / 1e6:.3f}M)"
        )
        lines.append(f"candidates verified: {len(self.candidates)}; time: {self.wall_time:.1f}s wall, {self.cpu_time:.1f}s CPU")
        if self.punishments_pure is not None:
            lines.append(f"punishments: {'all pure' if self.punishments_pure else 'some mixed (correlated among punishers)'}")
        return "\n".join(lines)
