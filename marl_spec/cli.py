"""The ``marl-search`` command line.

Games are found through the entry-point group ``marl_spec.scenarios``: each entry point
loads a catalogue object with ``scenarios() -> [(name, k)]`` and
``scenario(name, k) -> Scenario`` (``games:catalog`` is the built-in one), so a user's
own package can add games the same way.

Subcommands:
    marl-search list [--graphs] [--game NAME]   list scenarios (and their graph sizes)
    marl-search run GAME --spec K [...]         run HIGHNASHSEARCH, print a summary, write the result JSON
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import logging
import os
import sys
from pathlib import Path
from collections.abc import Mapping, Sequence
from importlib.metadata import entry_points
from typing import Any

from .graph.abstract import abstract_graph
from .graph.product import product_graph
from .nash.reward_machine import reward_machine
from .spec.ast import Spec
from .types import AgentID

__all__ = ["main", "load_catalogs", "graph_summary"]


def load_catalogs() -> list[Any]:
    """Every scenario catalogue registered under the ``marl_spec.scenarios`` entry-point group."""
    catalogs = []
    for ep in entry_points(group="marl_spec.scenarios"):
        catalogs.append(ep.load())
    return catalogs


def find_scenario(name: str, k: int) -> Any:
    """Scenario ``(name, k)`` from the first catalogue that has game ``name``."""
    known: list[str] = []
    for catalog in load_catalogs():
        names = {n for n, _ in catalog.scenarios()}
        if name in names:
            return catalog.scenario(name, k)
        known.extend(sorted(names))
    raise SystemExit(f"marl-search: unknown game {name!r}; available: {', '.join(sorted(set(known))) or '(none)'}")


def graph_summary(specs: Mapping[AgentID, Spec]) -> dict[str, Any]:
    """Sizes the foundation issue asks for: |U_i|, Σ_B |Ū_B| and |Ē_B|, |Q_i| per agent."""
    graphs = {a: abstract_graph(s) for a, s in specs.items()}
    agents = list(specs)
    vertices = edges = paths = 0
    for r in range(len(agents) + 1):
        for active in itertools.combinations(agents, r):
            pg = product_graph(graphs, active=active)
            vertices += pg.graph.number_of_nodes()
            edges += pg.graph.number_of_edges()
            paths += pg.count_paths()
    rms = {a: reward_machine(s) for a, s in specs.items()}
    return {
        "agents": len(agents),
        "abstract_vertices": {str(a): g.num_vertices for a, g in graphs.items()},
        "product_vertices": vertices,
        "product_edges": edges,
        "product_paths": paths,
        "reward_machine_states": {str(a): rm.size for a, rm in rms.items()},
    }


def _cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for catalog in load_catalogs():
        for name, k in catalog.scenarios():
            if args.game and name != args.game:
                continue
            sc = catalog.scenario(name, k)
            print(f"{name} φ{k}: {sc.title}")
            if args.specs or args.graphs:
                for agent, spec in sc.specs.items():
                    print(f"    {agent}: {spec}")
            if args.graphs:
                s = graph_summary(sc.specs)
                rows.append((name, k, s))
                print(
                    f"    agents={s['agents']} |U_i|={list(s['abstract_vertices'].values())} "
                    f"Σ_B|V(G_B)|={s['product_vertices']} Σ_B|E(G_B)|={s['product_edges']} "
                    f"Σ_B paths={s['product_paths']} |Q_i|={list(s['reward_machine_states'].values())}"
                )
    if not rows and args.graphs and args.game:
        print(f"marl-search: no scenarios for game {args.game!r}", file=sys.stderr)
        return 2
    return 0


def default_run_path(root: str | os.PathLike[str], game: str, k: int, algorithm: str, seed: int) -> Path:
    """``<root>/runs/<game>/phi<k>/<algorithm>/seed<seed>.json`` (the results layout)."""
    return Path(root) / "runs" / game / f"phi{k}" / algorithm / f"seed{seed}.json"


class _Progress:
    """Per-phase progress bars on a terminal (tqdm); silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bars: dict[str, Any] = {}

    def __call__(self, phase: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        bar = self.bars.get(phase)
        if bar is None:
            bar = self.bars[phase] = tqdm(total=total, desc=phase, leave=False, dynamic_ncols=True)
        bar.total = total
        bar.n = done
        bar.refresh()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def _parse_k(text: str) -> int | str:
    if text == "pac":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a positive integer or "pac", got {text!r}') from None


def _add_search_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per ``SearchConfig`` field (``--edge-steps`` for ``edge_steps``)."""
    from .search.driver import SearchConfig

    for f in dataclasses.fields(SearchConfig):
        flag = "--" + f.name.replace("_", "-")
        kind: Any = {"float": float, "int": int}.get(str(f.type), None)
        if f.name == "samples_per_pair":
            kind = _parse_k
        elif f.name == "max_candidates":
            kind = int
        parser.add_argument(flag, dest=f.name, type=kind, default=None, help=f"{f.metadata.get('help', '')} (default: {f.default})")


def _cmd_run(args: argparse.Namespace) -> int:
    from .evaluation import exact_scores
    from .results import write_json_atomic
    from .search.driver import SearchConfig, high_nash_search

    sc = find_scenario(args.game, args.spec) if args.variant is None else _find_variant(args)
    options = {f.name: getattr(args, f.name) for f in dataclasses.fields(SearchConfig) if getattr(args, f.name) is not None}
    interactive = sys.stderr.isatty() and not args.quiet
    progress = _Progress(interactive)
    try:
        result = high_nash_search(sc.game, sc.specs, seed=args.seed, on_progress=progress, **options)
    finally:
        progress.close()
    data = result.to_json(include_policy=not args.no_policy)
    data.update(game=sc.name, spec=sc.k, variant=sc.variant, seed=args.seed)
    data["status"] = "ok" if result.found else "no-equilibrium"
    data["epsilon_min"] = None
    data["epsilon_min_method"] = None
    if not args.quiet:
        print(f"{sc.title}  [seed {args.seed}]")
        print(result.summary())
    if result.found and not args.no_evaluate and callable(getattr(sc.game, "transition_distribution", None)):
        ev = exact_scores(sc.game, sc.specs, result.policy)
        data["epsilon_min"] = ev.epsilon_min
        data["epsilon_min_method"] = "exact"
        data["exact"] = ev.to_json()
        if not args.quiet:
            print(f"exact evaluation on the true model: welfare {ev.welfare:.3f}, ε_min {ev.epsilon_min:.4f}")
    out = Path(args.out) if args.out else default_run_path(args.results, sc.name, sc.k, "high-nash", args.seed)
    write_json_atomic(out, data)
    if not args.quiet:
        print(f"result written to {out}")
    return 0


def _find_variant(args: argparse.Namespace) -> Any:
    for catalog in load_catalogs():
        names = {n for n, _ in catalog.scenarios()}
        if args.game in names:
            return catalog.scenario(args.game, args.spec, variant=args.variant)
    return find_scenario(args.game, args.spec)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="marl-search", description="High-welfare ε-Nash equilibria from SPECTRL specifications (HIGHNASHSEARCH)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list the built-in games and their specifications")
    p_list.add_argument("--game", help="only this game (e.g. intersection)")
    p_list.add_argument("--specs", action="store_true", help="print every agent's specification")
    p_list.add_argument(
        "--graphs", action="store_true", help="also print abstract/product graph sizes and reward-machine sizes"
    )
    p_list.set_defaults(func=_cmd_list)

    p_run = sub.add_parser("run", help="run HIGHNASHSEARCH on a built-in scenario")
    p_run.add_argument("game", help="game name (see `marl-search list`)")
    p_run.add_argument("--spec", type=int, required=True, help="the thesis' spec number k (φk)")
    p_run.add_argument("--variant", default=None, help="spec variant (e.g. prose for single-lane)")
    p_run.add_argument("--seed", type=int, default=0, help="the one seed of the run (default: 0)")
    _add_search_flags(p_run)
    p_run.add_argument("--out", default=None, help="result JSON path (default: results/runs/<game>/phi<k>/high-nash/seed<s>.json)")
    p_run.add_argument("--results", default="results", help="results folder for the default path")
    p_run.add_argument("--no-policy", action="store_true", help="leave the policy out of the JSON")
    p_run.add_argument("--no-evaluate", action="store_true", help="skip exact evaluation on the true model")
    p_run.add_argument("--quiet", action="store_true", help="no summary and no progress bars")
    p_run.set_defaults(func=_cmd_run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``marl-search``."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from .errors import MarlSpecError

    try:
        return int(args.func(args))
    except (MarlSpecError, ValueError) as exc:
        print(f"marl-search: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
