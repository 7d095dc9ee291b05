"""``marl-search profile``: where one run's time goes, against the sampling floor.

A sample-based method cannot be faster than drawing its samples. For one (game, φk, algorithm,
seed) this runs the algorithm with the harness' settings and prints, per phase, wall and CPU
time, the simulator steps taken and the **floor**: the CPU time the game's fastest sampler
takes to draw the same number of samples, measured in the same process right after the run.

Phases are the sampler's (``Sampler.phase``: ``enumeration``, ``evaluation``, ``estimation``,
``training``, …), timed exclusively (a phase nested in another is not counted twice), plus
``no sampling``, the rest of the algorithm (planning, min-max value iteration, verification),
and the exact evaluation of the returned policy on the true model (``exact evaluation``), which
takes no samples. Start-up is its own line: ``marl-search -h`` and the imports of a run, each in a
fresh interpreter; the run itself is timed after those imports.

The floor's sampler is the faster per sample of the game's two batch interfaces, both measured:
lockstep trajectories (``Sampler.sample_batch``: the game's ``sample_indexed`` where it has one,
uniform random joint actions, H steps from s₀) and K draws per (state, joint action) pair
(``Sampler.sample_counts`` with K = 2000, the published BFS-ESTIMATE K). Both are measured on
``min(samples, FLOOR_SAMPLES)`` draws and scaled linearly.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..published import ALGORITHMS

if TYPE_CHECKING:
    from ..markov.protocols import RestorableGame

__all__ = [
    "PhaseTime", "Profile", "profile_run", "profile_all", "sampling_floor", "startup_times", "timed_phases",
    "add_profile_parser",
]

FLOOR_SAMPLES = 2_000_000
"""Draws the floor is measured on (at most; scaled linearly to the phase's sample count)."""

FLOOR_K = 2000
"""Draws per (state, joint action) pair for the per-pair floor (the published K of BFS-ESTIMATE)."""


@dataclass
class PhaseTime:
    """Exclusive wall and CPU seconds of one phase, and the simulator steps taken in it."""

    wall: float = 0.0
    cpu: float = 0.0
    samples: int = 0


@dataclass
class Profile:
    """One profiled run: phases in order of first entry, the floor's rates and the start-up times."""

    label: str
    phases: dict[str, PhaseTime] = field(default_factory=dict)
    search_wall: float = 0.0
    search_cpu: float = 0.0
    total_samples: int = 0
    floor_rates: dict[str, float] = field(default_factory=dict)  # sampler → CPU seconds per sample
    floor_measured_on: int = 0
    startup: dict[str, tuple[float, float]] = field(default_factory=dict)  # what → (wall, CPU)
    evaluation: PhaseTime | None = None  # the exact evaluation of the returned policy

    @property
    def floor_per_sample(self) -> float:
        """CPU seconds per sample of the game's fastest sampler."""
        return min(self.floor_rates.values()) if self.floor_rates else float("nan")

    def floor(self, samples: int) -> float:
        """CPU seconds the fastest sampler takes for ``samples`` draws."""
        return samples * self.floor_per_sample

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (``from_json`` reads it back)."""
        return {
            "label": self.label,
            "phases": {name: dataclasses.asdict(ph) for name, ph in self.phases.items()},
            "search_wall": self.search_wall, "search_cpu": self.search_cpu, "total_samples": self.total_samples,
            "floor_rates": self.floor_rates, "floor_measured_on": self.floor_measured_on,
            "startup": {what: list(v) for what, v in self.startup.items()},
            "evaluation": dataclasses.asdict(self.evaluation) if self.evaluation is not None else None,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Profile:
        """The profile ``to_json`` wrote."""
        ev = data.get("evaluation")
        return cls(
            label=data["label"], phases={name: PhaseTime(**ph) for name, ph in data["phases"].items()},
            search_wall=data["search_wall"], search_cpu=data["search_cpu"], total_samples=data["total_samples"],
            floor_rates=dict(data["floor_rates"]), floor_measured_on=data["floor_measured_on"],
            startup={what: (v[0], v[1]) for what, v in data.get("startup", {}).items()},
            evaluation=PhaseTime(**ev) if ev else None,
        )

    def ratio(self, phase: str | None = None) -> float:
        """CPU / floor of ``phase`` (None: the whole search); NaN without samples."""
        cpu, samples = (self.search_cpu, self.total_samples) if phase is None else (self.phases[phase].cpu, self.phases[phase].samples)
        floor = self.floor(samples)
        return cpu / floor if samples and floor > 0 else float("nan")

    def table(self) -> str:
        """The profile as a Markdown table."""
        lines = [
            f"{self.label}",
            "",
            "| phase | wall s | CPU s | samples | floor s | CPU / floor |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for what, (wall, cpu) in self.startup.items():
            lines.append(f"| start-up: {what} | {wall:.2f} | {cpu:.2f} | 0 | — | — |")
        for name, ph in self.phases.items():
            lines.append(_row(name, ph.wall, ph.cpu, ph.samples, self.floor(ph.samples)))
        lines.append(_row("**search total**", self.search_wall, self.search_cpu, self.total_samples, self.floor(self.total_samples)))
        if self.evaluation is not None:
            lines.append(_row("exact evaluation (true model)", self.evaluation.wall, self.evaluation.cpu, 0, 0.0))
        rates = ", ".join(f"{name} {rate * 1e9:.0f} ns" for name, rate in self.floor_rates.items())
        lines += ["", f"floor: CPU per sample measured on {self.floor_measured_on:,} draws each: {rates} (the faster is used)"]
        return "\n".join(lines)


def _row(name: str, wall: float, cpu: float, samples: int, floor: float) -> str:
    ratio = f"{cpu / floor:.1f}" if samples and floor > 0 else "—"
    floor_text = f"{floor:.3f}" if samples else "—"
    return f"| {name} | {wall:.2f} | {cpu:.2f} | {samples:,} | {floor_text} | {ratio} |"


@contextlib.contextmanager
def timed_phases(phases: dict[str, PhaseTime]) -> Iterator[None]:
    """Time every ``Sampler.phase`` block (exclusive of nested ones) while the block runs, adding
    each phase's wall and CPU time to ``phases[name]``; ``Sampler.phase`` is restored on exit,
    also when the block raises."""
    from ..markov.sampler import Sampler

    original = Sampler.phase
    stack: list[list[Any]] = []  # [name, wall0, cpu0, nested wall, nested cpu]

    @contextlib.contextmanager
    def phase(self: Sampler, name: str) -> Iterator[None]:
        stack.append([name, time.perf_counter(), time.process_time(), 0.0, 0.0])
        try:
            with original(self, name):
                yield
        finally:
            _, wall0, cpu0, nested_wall, nested_cpu = stack.pop()
            wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
            entry = phases.setdefault(name, PhaseTime())
            entry.wall += wall - nested_wall
            entry.cpu += cpu - nested_cpu
            if stack:
                stack[-1][3] += wall
                stack[-1][4] += cpu

    Sampler.phase = phase  # type: ignore[method-assign]
    try:
        yield
    finally:
        Sampler.phase = original  # type: ignore[method-assign]


def sampling_floor(game: RestorableGame, samples: int, *, seed: int = 0) -> tuple[dict[str, float], int]:
    """CPU seconds per sample of the game's batch samplers, each measured on ``min(samples,
    FLOOR_SAMPLES)`` draws: ``{"trajectories": …, "per pair": …}`` and the number of draws."""
    import numpy as np

    from ..markov.sampler import Sampler

    n = max(1, min(int(samples), FLOOR_SAMPLES))
    rng = np.random.default_rng(seed)
    sampler = Sampler(game, rng=rng, who="the sampling floor")
    horizon = int(game.horizon)
    n_joint = len(sampler.joint_actions)
    s0 = sampler.index(sampler.initial_state)
    batch = max(1, min(4096, n))
    states = np.full(batch, s0, dtype=np.int64)
    seen: list[np.ndarray] = []
    drawn, t = 0, 0
    cpu0 = time.process_time()
    while drawn < n:
        states = sampler.sample_batch(states, rng.integers(0, n_joint, size=batch))
        drawn += batch
        t += 1
        if len(seen) < 64:
            seen.append(states[:64].copy())
        if t == horizon:
            states = np.full(batch, s0, dtype=np.int64)
            t = 0
    rates = {"trajectories": (time.process_time() - cpu0) / drawn}
    pool = np.unique(np.concatenate(seen))
    pairs = max(1, n // FLOOR_K)
    picks = rng.integers(0, len(pool), size=pairs)
    actions = rng.integers(0, n_joint, size=pairs)
    cpu0 = time.process_time()
    for sid, aid in zip(picks.tolist(), actions.tolist()):
        sampler.sample_counts(sampler.state_of(int(pool[sid])), sampler.joint_actions[aid], FLOOR_K)
    rates["per pair"] = (time.process_time() - cpu0) / (pairs * FLOOR_K)
    return rates, n


def _child(code: str) -> tuple[float, float]:
    """(wall, CPU) seconds of ``python -c code`` in a fresh interpreter."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    wall = time.perf_counter() - wall0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _run_imports(algorithm: str) -> str:
    """The imports a run of ``algorithm`` needs (its start-up, apart from the run), as code.

    The search is imported through its package face (``from marl_spec.search import …``):
    importing the submodule by its dotted name would shadow the face's function.
    """
    entry = {
        "nvi": "from marl_spec.baselines.nvi import nash_value_iteration",
        "maqrm": "from marl_spec.baselines.maqrm import maqrm",
    }.get(algorithm, "from marl_spec.search import high_nash_search")
    return f"{entry}; import marl_spec.evaluation.exact, marl_spec.scenarios as s; s.load_catalogs()"


def startup_times(algorithm: str) -> dict[str, tuple[float, float]]:
    """Start-up in fresh interpreters: ``marl-search -h``, and the imports a run of ``algorithm`` needs."""
    return {
        "marl-search -h": _child("import sys; from marl_spec.cli import main; sys.argv = ['marl-search', '-h']\ntry:\n    main()\nexcept SystemExit:\n    pass"),
        "imports of a run": _child(_run_imports(algorithm)),
    }


def profile_run(game: str, k: int, algorithm: str, *, seed: int = 0, variant: str | None = None,
                evaluate: bool = True, startup: bool = True) -> Profile:
    """Run ``algorithm`` on (game, φk) with the harness' settings and time its phases (module docstring).

    Raises:
        ValueError: an unknown algorithm, game or spec.
    """
    from ..markov.protocols import has_transition_model
    from ..scenarios import find_scenario
    from .runner import RunTask, run_algorithm

    sc = find_scenario(game, k, variant)
    prof = Profile(label=f"{sc.name} φ{sc.k} {algorithm} seed {seed}")
    if startup:
        prof.startup = startup_times(algorithm)
    task = RunTask(game=sc.name, spec=sc.k, algorithm=algorithm, seed=seed, out="", variant=variant)
    exec(_run_imports(algorithm), {})  # the start-up line's imports, so that the run is timed without them
    with timed_phases(prof.phases):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        result, _ = run_algorithm(task, sc)
        prof.search_wall, prof.search_cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    samples = {name: int(v) for name, v in result.samples.items() if name != "total"}
    for name, ph in prof.phases.items():
        ph.samples = samples.get(name, 0)
    rest = PhaseTime(
        prof.search_wall - sum(p.wall for p in prof.phases.values()),
        prof.search_cpu - sum(p.cpu for p in prof.phases.values()),
        int(result.samples["total"]) - sum(p.samples for p in prof.phases.values()),
    )
    prof.phases["no sampling"] = rest
    prof.total_samples = int(result.samples["total"])
    if evaluate and result.found and result.policy is not None and has_transition_model(sc.game):
        from ..evaluation.exact import exact_scores

        wall0, cpu0 = time.perf_counter(), time.process_time()
        exact_scores(sc.game, sc.specs, result.policy)
        prof.evaluation = PhaseTime(time.perf_counter() - wall0, time.process_time() - cpu0, 0)
    prof.floor_rates, prof.floor_measured_on = sampling_floor(find_scenario(game, k, variant).game, prof.total_samples, seed=seed)
    return prof


def _cmd_profile(args: argparse.Namespace) -> int:
    from ..cli_support import CliError, check_output_dir, check_output_file

    if args.all:
        if args.game is not None or args.spec is not None:
            raise CliError("profile --all profiles every scenario; give no GAME and no --spec")
        _check_games(args.games)
        check_output_dir(args.out)
        print(profile_all(args.out, args.algorithms, seed=args.seed, evaluate=not args.no_evaluate,
                          timeout=args.timeout * 60.0, games=args.games))
        return 0
    if args.game is None or args.spec is None:
        raise CliError("profile needs GAME and --spec K (or --all)")
    if args.json is not None:
        check_output_file(args.json, flag="--json", suffixes=(".json",))  # before the run, not after it
    algorithm = args.algorithm or "high-nash"
    prof = profile_run(args.game, args.spec, algorithm, seed=args.seed, variant=args.variant,
                       evaluate=not args.no_evaluate, startup=not args.no_startup)
    if args.json is not None:
        from ..jsonio import write_json_atomic

        write_json_atomic(args.json, prof.to_json())
    else:
        print(prof.table())
    return 0


def _check_games(games: Sequence[str] | None) -> None:
    """Every name of ``--games`` is a game of a catalogue (``CliError`` naming the first that is not)."""
    from ..cli_support import CliError, did_you_mean
    from ..scenarios import all_scenarios

    known = sorted({game for game, _ in all_scenarios()})
    for name in games or ():
        if name not in known:
            raise CliError(f"--games: unknown game {name!r}{did_you_mean(name, known)}; available: {', '.join(known)}")


ALL_ALGORITHMS = ("high-nash", "high-nash-planned", "nvi", "maqrm")
"""What ``profile --all`` runs by default: the harness' four algorithms."""


def profile_all(out: str | os.PathLike[str], algorithms: Sequence[str] | None = None, *, seed: int = 0,
                evaluate: bool = False, timeout: float = 3600.0, games: Sequence[str] | None = None) -> str:
    """Profile every scenario of every catalogue (of ``games`` only, if given) with every algorithm,
    one fresh process per run.

    Each run's profile is written to ``<out>/<game>/phi<k>/<algorithm>.json`` (atomically; runs
    already there are not rerun, so an interrupted sweep resumes), start-up once per algorithm to
    ``<out>/startup.json``. A run that fails or exceeds ``timeout`` seconds is recorded as such.

    Returns:
        The Markdown tables: start-up, then one row per (scenario, algorithm).
    """
    from ..jsonio import write_json_atomic
    from ..scenarios import all_scenarios

    root = Path(out)
    algorithms = list(algorithms or ALL_ALGORITHMS)
    startup_path = root / "startup.json"
    startup = json.loads(startup_path.read_text()) if startup_path.exists() else {}
    for algorithm in algorithms:
        if algorithm not in startup:
            startup[algorithm] = {what: list(v) for what, v in startup_times(algorithm).items()}
            write_json_atomic(startup_path, startup)
    rows = []
    for game, k in all_scenarios():
        if games and game not in games:
            continue
        for algorithm in algorithms:
            path = root / game / f"phi{k}" / f"{algorithm}.json"
            if not path.exists():
                cmd = [sys.executable, "-m", "marl_spec.cli", "profile", game, "--spec", str(k), "--algorithm", algorithm,
                       "--seed", str(seed), "--no-startup", "--json", str(path)]
                if not evaluate:
                    cmd.append("--no-evaluate")
                try:
                    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
                    failure = None if done.returncode == 0 else (done.stderr.strip().splitlines() or ["failed"])[-1]
                except subprocess.TimeoutExpired:
                    failure = f"stopped after {timeout / 60:.0f} min"
                if failure is not None:
                    write_json_atomic(path, {"label": f"{game} φ{k} {algorithm} seed {seed}", "failure": failure})
            rows.append((game, k, algorithm, json.loads(path.read_text())))
    return _all_tables(startup, rows)


def _all_tables(startup: dict[str, dict[str, list[float]]], rows: list[tuple[str, int, str, dict[str, Any]]]) -> str:
    lines = ["| start-up (fresh interpreter) | wall s | CPU s |", "|---|---:|---:|"]
    seen: set[str] = set()
    for algorithm, times in startup.items():
        for what, (wall, cpu) in times.items():
            label = what if what == "marl-search -h" else f"{what}: {algorithm}"
            if label not in seen:
                seen.add(label)
                lines.append(f"| {label} | {wall:.2f} | {cpu:.2f} |")
    phases = ("enumeration", "evaluation", "estimation", "training")
    lines += [
        "",
        "| scenario | algorithm | search CPU s | samples | floor s | CPU / floor | "
        + " | ".join(f"{p}: CPU s (× floor)" for p in phases) + " | no sampling CPU s | exact evaluation CPU s |",
        "|---|---|---:|---:|---:|---:|" + "---:|" * (len(phases) + 2),
    ]
    for game, k, algorithm, data in rows:
        if "failure" in data:
            lines.append(f"| {game} φ{k} | {algorithm} | {data['failure']} |" + " |" * (len(phases) + 5))
            continue
        prof = Profile.from_json(data)
        cells = []
        for name in phases:
            ph = prof.phases.get(name)
            cells.append("—" if ph is None or not ph.samples else f"{ph.cpu:.2f} ({prof.ratio(name):.1f})")
        rest = prof.phases.get("no sampling", PhaseTime())
        ev = f"{prof.evaluation.cpu:.2f}" if prof.evaluation is not None else "—"
        lines.append(
            f"| {game} φ{k} | {algorithm} | {prof.search_cpu:.2f} | {prof.total_samples:,} | "
            f"{prof.floor(prof.total_samples):.3f} | {prof.ratio():.1f} | " + " | ".join(cells) + f" | {rest.cpu:.2f} | {ev} |"
        )
    return "\n".join(lines)


def add_profile_parser(sub: Any) -> None:
    """The ``profile`` subcommand."""
    p = sub.add_parser("profile", help="time one run's phases against the sampling floor",
                       description=__doc__.split("\n\n")[1] if __doc__ else None)
    p.add_argument("game", nargs="?", default=None, help="game name (see `marl-search list`)")
    p.add_argument("--spec", type=int, default=None, help="the thesis' spec number k (φk)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default=None, help="default: high-nash")
    p.add_argument("--seed", type=int, default=0, help="the run's seed (default: 0)")
    p.add_argument("--variant", default=None, help="spec variant (e.g. prose for single-lane)")
    p.add_argument("--no-evaluate", action="store_true", help="skip the exact evaluation of the returned policy")
    p.add_argument("--no-startup", action="store_true", help="skip the start-up measurements")
    p.add_argument("--json", default=None, metavar="FILE", help="write the profile as JSON to FILE instead of printing it")
    p.add_argument("--all", action="store_true",
                   help="every scenario with every algorithm of --algorithms, one process each; prints one table")
    p.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=None,
                   help=f"with --all (default: {' '.join(ALL_ALGORITHMS)})")
    p.add_argument("--out", default="results/profile", help="with --all: the folder of the runs' JSON (resumes; default: results/profile)")
    p.add_argument("--games", nargs="+", default=None, help="with --all: only these games")
    p.add_argument("--timeout", type=float, default=60.0, help="with --all: minutes per run (default: 60)")
    p.set_defaults(func=_cmd_profile)
