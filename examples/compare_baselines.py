"""One scenario through HIGHNASHSEARCH and the two baselines of §6.7.2, NVI and MAQRM.

Prints one table: the exact welfare and ε_min of each algorithm's returned joint policy
(evaluated on the game's true model, the same yardstick for all three), the simulator steps
each used, and its wall time. ε_min = max_i (best-response value of i) − J_i: 0 means no agent
can gain by deviating; HIGHNASHSEARCH guarantees ≤ ε on the estimated model, the baselines
make weaker or no claims.

    python examples/compare_baselines.py                   # Intersection φ1, published budgets
    python examples/compare_baselines.py --game single-lane --spec 4
    python examples/compare_baselines.py --fast            # small budgets, for the smoke test
"""

from __future__ import annotations

import argparse
import time

import games
import marl_spec
from marl_spec import baselines
from marl_spec.published import default_settings


def main() -> None:
    parser = argparse.ArgumentParser(description="Compare HIGHNASHSEARCH, NVI and MAQRM on one scenario.")
    parser.add_argument("--game", default="intersection")
    parser.add_argument("--spec", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fast", action="store_true", help="small budgets (quick, less accurate)")
    args = parser.parse_args()

    # Budgets: the published settings of this scenario (what `marl-search bench` runs: NVI's K and
    # MAQRM's steps per spec, marl_spec.published), or small ones with --fast.
    if args.fast:
        settings = {"high-nash": dict(edge_steps=4000, rollouts=200, samples_per_pair=400, candidates="paths"),
                    "nvi": dict(samples_per_pair=200), "maqrm": dict(steps=100_000)}
    else:
        settings = {name: default_settings(args.game, args.spec, name) for name in ("high-nash", "nvi", "maqrm")}
    runs = {
        "high-nash": lambda g, s: marl_spec.high_nash_search(g, s, seed=args.seed, **settings["high-nash"]),
        "nvi": lambda g, s: baselines.nash_value_iteration(g, s, seed=args.seed, **settings["nvi"]),
        "maqrm": lambda g, s: baselines.maqrm(g, s, seed=args.seed, **settings["maqrm"]),
    }
    title = games.scenario(args.game, args.spec).title
    print(title)
    print("settings: " + "; ".join(f"{name} {opts or 'defaults'}" for name, opts in settings.items()))
    print(f"{'algorithm':10s} {'status':15s} {'welfare':>8s} {'eps_min':>8s} {'samples':>10s} {'time':>7s}")
    for name, run in runs.items():
        sc = games.scenario(args.game, args.spec)  # a fresh env per algorithm
        start = time.perf_counter()
        result = run(sc.game, sc.specs)
        seconds = time.perf_counter() - start
        status = result.status
        if result.policy is None:  # e.g. HIGHNASHSEARCH found no equilibrium
            print(f"{name:10s} {status:15s} {'-':>8s} {'-':>8s} {result.samples['total'] / 1e6:9.2f}M {seconds:6.1f}s")
            continue
        ev = marl_spec.evaluate(sc.game, sc.specs, result.policy)  # exact: ground truth for every algorithm
        print(f"{name:10s} {status:15s} {ev.welfare:8.3f} {ev.epsilon_min:8.3f} "
              f"{result.samples['total'] / 1e6:9.2f}M {seconds:6.1f}s")


if __name__ == "__main__":
    main()
