"""Deploy a saved equilibrium: drive the PettingZoo env with it, with one agent deviating.

The policy π ⋈ τ returned by HIGHNASHSEARCH is a finite-state joint policy: it keeps a memory
that reads every state and joint action. While everyone follows the plan π, the memory records
no deviator; as soon as an agent plays something else, the memory records it
(``policy.deviator(memory)``) and the other agents switch to their punishment strategy τ,
which holds the deviator to at most what it could get by following the plan (+ ε).

    marl-search run intersection --spec 1 --out results/i1.json
    python examples/deploy_policy.py results/i1.json                               # the plan, followed
    python examples/deploy_policy.py results/i1.json --deviate agent_1 --action 1  # car 1 rushes
    python examples/deploy_policy.py --fast      # no file: search Intersection φ1 first (smoke test)

Without ``--deviate`` (or with ``--deviate none``) everyone follows the plan. On Intersection φ1
the plan lets the east-west car 2 cross first; when car 1 rushes instead (MOVE from step 0), the
memory notices at once, car 2 parks in the crossing, and car 1 drives into it: the trace marks
the collision, and car 1's spec fails, which is why rushing does not pay.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import games
import marl_spec
from marl_spec.run_result import run_record


def load(path: Path, game_name: str, k: int) -> tuple[games.Scenario, dict]:
    """The scenario and the result JSON at ``path`` (``marl-search run`` writes "game" and "spec")."""
    data = json.loads(path.read_text())
    sc = games.scenario(data.get("game") or game_name, int(data.get("spec") or k))
    return sc, data


def main() -> None:
    parser = argparse.ArgumentParser(description="Replay a saved NashPolicy with one agent deviating.")
    parser.add_argument("result", nargs="?", help="result JSON of `marl-search run` (default: search first)")
    parser.add_argument("--game", default="intersection", help="game, if the JSON does not name it")
    parser.add_argument("--spec", type=int, default=1, help="spec number, if the JSON does not name it")
    parser.add_argument("--deviate", default=None, help="the deviating agent (default: none, everyone follows the plan)")
    parser.add_argument("--action", type=int, default=1, help="the deviator's action (1 = MOVE in Intersection)")
    parser.add_argument("--from-step", type=int, default=0, help="first step at which the deviator ignores the plan")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fast", action="store_true", help="small search budgets when no result file is given")
    args = parser.parse_args()

    if args.result is None:  # make a result file first, as `marl-search run` would
        sc = games.scenario(args.game, args.spec)
        budgets = dict(edge_steps=4000, rollouts=200, samples_per_pair=400) if args.fast else {}
        result = marl_spec.high_nash_search(sc.game, sc.specs, seed=args.seed, candidates="paths", **budgets)
        if not result.found:
            raise SystemExit(f"no equilibrium found for {sc.title}; nothing to deploy")
        path = Path(tempfile.mkdtemp()) / "result.json"
        record = run_record(result, game=sc.name, spec=sc.k, variant=sc.variant, seed=args.seed, settings=budgets,
                            include_policy=True)
        marl_spec.write_json_atomic(path, record)
    else:
        path = Path(args.result)
    sc, data = load(path, args.game, args.spec)
    if data.get("policy") is None:
        raise SystemExit(f"{path} holds no policy (no equilibrium found, or written with --no-policy)")
    # Predicates are stored as text and re-resolved through the game's registry.
    policy = marl_spec.policy_from_json(data["policy"], sc.game)
    print(f"{sc.title}: welfare {data.get('welfare_estimate', data.get('welfare')):.3f}, verdict: {data['verdict']}")

    env = sc.game  # a PettingZoo ParallelEnv
    deviator = None if args.deviate in (None, "none") else args.deviate
    collision = getattr(env, "collision", None)  # games that define collisions get them marked
    env.reset(seed=args.seed)
    state = env.snapshot()  # policies read snapshots (the full state), not observations
    memory = policy.initial_memory()
    trajectory = [state]
    rng = np.random.default_rng(args.seed)  # only used if a punishment is mixed
    print(" t  state        plan        played      punishing")
    crashed = False
    for t in range(env.horizon):
        plan = policy.sample(memory, state, t, rng)  # the joint action π ⋈ τ prescribes now
        actions = dict(plan)
        if deviator is not None and t >= args.from_step:
            actions[deviator] = args.action
        punished = policy.deviator(memory)  # None while nobody has deviated
        mark = "  COLLISION" if collision is not None and collision(state) else ""
        crashed = crashed or bool(mark)
        print(f"{t:2d}  {str(state):11s}  {str(tuple(plan.values())):10s}  {str(tuple(actions.values())):10s}  "
              f"{punished or '-'}{mark}")
        env.step(actions)
        next_state = env.snapshot()
        memory = policy.next_memory(memory, state, actions, next_state, t)  # notices a deviation
        if punished is None and policy.deviator(memory) is not None:
            print(f"    -> {policy.deviator(memory)} left the plan at t={t}: the others switch to punishing it")
        state = next_state
        trajectory.append(state)
        if not env.agents:  # truncated at the horizon H
            break
    final = "  COLLISION" if collision is not None and collision(state) else ""
    print(f"{env.horizon:2d}  {state}{final}")
    if crashed or final:
        print("    a collision happened: every spec with `ensuring no_collision` fails")
    for agent, spec in sc.specs.items():  # each spec is judged on the whole trajectory s_0 ... s_H
        print(f"  {agent}: {'satisfied' if spec.holds(trajectory) else 'not satisfied':13s}  {spec}")

if __name__ == "__main__":
    main()
