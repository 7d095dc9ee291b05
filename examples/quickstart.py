"""Quickstart: search a built-in scenario for a high-welfare ε-Nash equilibrium.

Loads Intersection φ1 (two north-south cars and one east-west car, each wanting to cross
before the other road), runs HIGHNASHSEARCH, prints the verdict, welfare, per-agent scores and
deviation values, checks the policy exactly on the true model, then saves the policy as JSON
and loads it back.

    python examples/quickstart.py            # the published settings (a few seconds)
    python examples/quickstart.py --fast     # smaller budgets, for the smoke test
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import games
import marl_spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="intersection", help="built-in game (see `marl-search list`)")
    parser.add_argument("--spec", type=int, default=1, help="spec number k of φk")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fast", action="store_true", help="small budgets (less accurate, much quicker)")
    parser.add_argument("--out", default=None, help="where to save the policy JSON (default: a temporary file)")
    args = parser.parse_args()

    # 1. A scenario bundles a game (a PettingZoo ParallelEnv) with one SPECTRL spec per agent.
    sc = games.scenario(args.game, args.spec)
    print(sc.title)
    for agent, spec in sc.specs.items():
        print(f"  {agent}: {spec}")

    # 2. Search. Budgets: Q-learning steps per product edge, rollouts per estimate, and K, the
    #    samples per (state, joint action) of the model estimate used for verification.
    budgets = dict(edge_steps=4000, rollouts=200, samples_per_pair=400) if args.fast else {}
    result = marl_spec.high_nash_search(sc.game, sc.specs, epsilon=0.05, delta=0.01, seed=args.seed, **budgets)

    # 3. The outcome. "No equilibrium found" is a normal result (found=False, policy=None).
    print(f"verdict: {result.verdict}")
    print(f"welfare: {result.welfare:.3f}")
    for agent in result.scores:
        # J_i: agent i's satisfaction probability under the policy; dev_i: the best it can get by
        # deviating while the others punish it. Accepted when dev_i <= J_i + ε - δ for every i.
        print(f"  {agent}: J={result.scores[agent]:.3f}  dev={result.deviations[agent]:.3f}")
    if not result.found:
        return

    # 4. Ground truth: these games expose their exact model, so evaluate the policy exactly.
    ev = marl_spec.evaluate(sc.game, sc.specs, result.policy)
    print(f"exact: welfare {ev.welfare:.3f}, epsilon_min {ev.epsilon_min:.4f}")

    # 5. Save the policy as plain JSON and load it back (predicates are re-resolved by name).
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp()) / "policy.json"
    marl_spec.write_json_atomic(out, result.to_json())
    data = json.loads(out.read_text())
    policy = marl_spec.policy_from_json(data["policy"], sc.game)
    again = marl_spec.evaluate(sc.game, sc.specs, policy)
    same = abs(again.welfare - ev.welfare) < 1e-12
    print(f"saved to {out}; reloaded policy welfare {again.welfare:.3f} (same: {same})")


if __name__ == "__main__":
    main()
