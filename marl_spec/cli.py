"""The ``marl-search`` command line.

Games are found through the entry-point group ``marl_spec.scenarios`` (``marl_spec.scenarios``
reads it; ``games:catalog`` is the built-in catalogue), so a user's own package can add games
the same way.

Subcommands:
    marl-search list [--graphs] [--game NAME]   list scenarios (and their graph sizes)
    marl-search run GAME --spec K [...]         run HIGHNASHSEARCH, print a summary, write the result JSON
    marl-search render RESULT.json --out F      replay a result's policy as a GIF / MP4 / PNG strip
    marl-search graph GAME --spec K --out F     draw an abstract graph or a product graph G_B
    marl-search plot RESULTS_DIR [--out DIR]    welfare / ε_min / samples plots beside the thesis' figures
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import logging
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .scenarios import find_scenario, load_catalogs

if TYPE_CHECKING:  # the commands import what they use, so that `-h` starts at once
    from .spectrl.ast import Spec
    from .types import AgentID

__all__ = ["main", "graph_summary"]


def graph_summary(specs: Mapping[AgentID, Spec]) -> dict[str, Any]:
    """Graph sizes of a scenario: |U_i|, Σ_B |Ū_B| and |Ē_B| (Def. 6.2), Σ_B paths, |Q_i| per agent."""
    from .graph.abstract import abstract_graph
    from .graph.product import product_graph
    from .spectrl.reward_machine import reward_machine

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
    """``<root>/policies/<game>/phi<k>/<algorithm>/seed<seed>.json``: single runs with their policy
    (``<root>/runs/`` belongs to the benchmark harness, whose records a single run must not replace)."""
    return Path(root) / "policies" / game / f"phi{k}" / algorithm / f"seed{seed}.json"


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
    if text in ("pac", "adaptive"):
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a positive integer, "pac" or "adaptive", got {text!r}') from None


def _add_search_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per ``SearchConfig`` field (``--edge-steps`` for ``edge_steps``)."""
    from .search.config import SearchConfig

    for f in dataclasses.fields(SearchConfig):
        flag = "--" + f.name.replace("_", "-")
        kind: Any = {"float": float, "int": int}.get(str(f.type), None)
        if f.name == "samples_per_pair":
            kind = _parse_k
        elif f.name == "max_candidates":
            kind = int
        extra: dict[str, Any] = {}
        if f.name == "candidates":
            from .search.config import CANDIDATE_SOURCES

            extra["choices"] = CANDIDATE_SOURCES
        parser.add_argument(
            flag, dest=f.name, type=kind, default=None, help=f"{f.metadata.get('help', '')} (default: {f.default})", **extra
        )


def _cmd_run(args: argparse.Namespace) -> int:
    from .evaluation import exact_scores
    from .jsonio import write_json_atomic
    from .markov.protocols import has_transition_model
    from .search import SearchConfig, high_nash_search

    sc = find_scenario(args.game, args.spec, args.variant)
    options = {f.name: getattr(args, f.name) for f in dataclasses.fields(SearchConfig) if getattr(args, f.name) is not None}
    interactive = sys.stderr.isatty() and not args.quiet
    progress = _Progress(interactive)
    try:
        result = high_nash_search(sc.game, sc.specs, seed=args.seed, on_progress=progress, **options)
    finally:
        progress.close()
    data = result.to_json(include_policy=not args.no_policy)
    data.update(game=sc.name, spec=sc.k, variant=sc.variant, seed=args.seed)
    data["status"] = result.status
    data["epsilon_min"] = None
    data["epsilon_min_method"] = None
    if not args.quiet:
        print(f"{sc.title}  [seed {args.seed}]")
        print(result.summary())
    if result.found and not args.no_evaluate and has_transition_model(sc.game):
        ev = exact_scores(sc.game, sc.specs, result.policy)
        data["epsilon_min"] = ev.epsilon_min
        data["epsilon_min_method"] = "exact"
        data["exact"] = ev.to_json()
        if not args.quiet:
            print(f"exact evaluation on the true model: welfare {ev.welfare:.3f}, ε_min {ev.epsilon_min:.4f}")
    out = Path(args.out) if args.out else default_run_path(args.results, sc.name, sc.k, result.algorithm, args.seed)
    write_json_atomic(out, data)
    if not args.quiet:
        print(f"result written to {out}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from .viz.render import render_rollout

    select = [int(k) for k in args.frames.split(",") if k.strip()] if args.frames else None
    rendered = render_rollout(
        args.result, out=args.out, seed=args.seed, deviate=args.deviate, deviation_step=args.deviation_step,
        deviation_action=args.deviation_action, fps=args.fps, select=select, columns=args.columns,
    )
    replay = rendered.rollout
    count = len(select) if select is not None else len(rendered.frames)
    print(f"{count} of {len(rendered.frames)} frames (H = {replay.horizon}) written to {rendered.path}")
    if replay.deviator is not None:
        when = f"from step {replay.deviation_step}" if replay.deviation_step is not None else "never (it matched the policy)"
        punished = next((p for p in replay.punished if p is not None), None)
        print(f"{replay.deviator} deviates ({replay.mode}) {when}; punishment {'started' if punished else 'not triggered'}")
    return 0


def _cmd_graph(args: argparse.Namespace) -> int:
    from .viz.graphs import draw_graph, graph_for

    sc = find_scenario(args.game, args.spec, args.variant)
    agents = list(sc.specs)
    active = None
    if args.active is not None:
        active = [_agent_name(a, agents) for a in args.active.split(",") if a.strip()]
    agent = _agent_name(args.agent, agents) if args.agent is not None else None
    picture = graph_for(sc.specs, agent=agent, active=active, result=args.result)
    draw_graph(picture, out=args.out, layout=args.layout, edge_labels=not args.no_edge_labels)
    print(f"{picture.title} written to {args.out}")
    return 0


def _agent_name(text: str, agents: list[str]) -> str:
    text = text.strip()
    if text in agents:
        return text
    if text.isdigit() and int(text) < len(agents):
        return agents[int(text)]
    raise ValueError(f"unknown agent {text!r}; agents are {', '.join(agents)}")


def _cmd_plot(args: argparse.Namespace) -> int:
    from .viz.plots import plot_results

    out = args.out if args.out is not None else os.path.join(args.results_dir, "plots")
    formats = [f.strip().lstrip(".") for f in args.formats.split(",") if f.strip()]
    written = plot_results(args.results_dir, out, formats=formats)
    if not written:
        print(f"marl-search: no run files under {args.results_dir} (expected runs/<game>/phi<k>/<algorithm>/seed<s>.json)", file=sys.stderr)
        return 1
    for game, paths in written.items():
        print(f"{game}: {', '.join(str(p) for p in paths)}")
    return 0


def _add_viz_parsers(sub: Any) -> None:
    """The ``render``, ``graph`` and ``plot`` subcommands (``marl_spec.viz``)."""
    p_render = sub.add_parser("render", help="replay a result's policy in its game and write an animation")
    p_render.add_argument("result", help="a result JSON written by `marl-search run`")
    p_render.add_argument("--out", required=True, help="output file: .gif, .mp4 or .png (a strip of frames)")
    p_render.add_argument("--seed", type=int, default=0, help="seed of the replay (default: 0)")
    p_render.add_argument("--deviate", default=None, help="an agent (agent_2 or 2) that deviates")
    p_render.add_argument("--deviation-step", type=int, default=0, help="the step from which it deviates (default: 0)")
    p_render.add_argument(
        "--deviation-action", type=int, default=None,
        help="the action it plays from then on (default: its exact best response, first step forced off the policy)",
    )
    p_render.add_argument("--fps", type=float, default=2.0, help="frames per second (default: 2)")
    p_render.add_argument("--frames", default=None, help="only these frames, e.g. 0,1,2,3 (default: all H+1)")
    p_render.add_argument("--columns", type=int, default=7, help="frames per row of a .png strip (default: 7)")
    p_render.set_defaults(func=_cmd_render)

    p_graph = sub.add_parser("graph", help="draw an agent's abstract graph or a product graph G_B")
    p_graph.add_argument("game", help="game name (see `marl-search list`)")
    p_graph.add_argument("--spec", type=int, required=True, help="the thesis' spec number k (φk)")
    p_graph.add_argument("--variant", default=None, help="spec variant (e.g. prose for single-lane)")
    which = p_graph.add_mutually_exclusive_group()
    which.add_argument("--agent", default=None, help="draw this agent's abstract graph")
    which.add_argument("--active", default=None, help="draw G_B for these agents, e.g. agent_0,agent_2 or 0,2")
    p_graph.add_argument("--result", default=None, help="highlight the path of this result's policy (and its edge successes)")
    p_graph.add_argument("--layout", choices=("auto", "dot", "layered"), default="auto",
                         help="auto: Graphviz dot if installed, else a layered networkx layout")
    p_graph.add_argument("--no-edge-labels", action="store_true", help="leave the safe sets off the edges")
    p_graph.add_argument("--out", required=True, help="output file: .svg, .png or .pdf")
    p_graph.set_defaults(func=_cmd_graph)

    p_plot = sub.add_parser("plot", help="plot welfare, ε_min and samples per game beside the thesis' figures")
    p_plot.add_argument("results_dir", help="results folder holding runs/<game>/phi<k>/<algorithm>/seed<s>.json")
    p_plot.add_argument("--out", default=None, help="output folder (default: RESULTS_DIR/plots)")
    p_plot.add_argument("--formats", default="png,svg", help="file formats (default: png,svg)")
    p_plot.set_defaults(func=_cmd_plot)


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
    p_run.add_argument("--out", default=None, help="result JSON path (default: results/policies/<game>/phi<k>/high-nash/seed<s>.json)")
    p_run.add_argument("--results", default="results", help="results folder for the default path")
    p_run.add_argument("--no-policy", action="store_true", help="leave the policy out of the JSON")
    p_run.add_argument("--no-evaluate", action="store_true", help="skip exact evaluation on the true model")
    p_run.add_argument("--quiet", action="store_true", help="no summary and no progress bars")
    p_run.set_defaults(func=_cmd_run)
    _add_viz_parsers(sub)
    from .bench.command import add_bench_parser
    from .bench.profile import add_profile_parser

    add_bench_parser(sub)
    add_profile_parser(sub)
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
