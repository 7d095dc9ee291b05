"""How the default search scales with the number of agents: wall time, peak memory per phase,
samples, verdict and welfare of one run per game, each in a fresh process under a memory cap.

The games are the Intersection of §6.7.1 with more cars (``IntersectionEnv(ns_starts, ew_starts)``;
each car's spec is ``achieve before(i, <the other road's cars>) ensuring no_collision``, as in
Table 6.2) and the three-robot Gridworld of Table 6.3 (φ5). A run's peak memory is its process'
maximum resident set size; the peak of each phase is the largest resident set sampled (every
``POLL`` seconds) while that phase was the last one the search reported (``marl_spec.progress``).
A run that exceeds the cap or the time limit is reported with the phase it was in and the memory
it had reached.

    python -m marl_spec.bench.scale --out results            # every game; writes results/scale.md
    python -m marl_spec.bench.scale --out results --games cars-3 cars-4
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..jsonio import write_json_atomic, write_text_atomic

__all__ = ["GAMES", "ScaleGame", "measure", "run_all", "table", "main"]

POLL = 0.05
"""Seconds between two samples of the resident set."""

REPORT = 5.0
"""Seconds between two progress lines of a run (the phase and peaks it has reached, read if it is killed)."""


@dataclass(frozen=True)
class ScaleGame:
    """One game of the scale benchmark: Intersection cars (NS and EW start positions), or a scenario."""

    label: str
    ns_starts: tuple[int, ...] = ()
    ew_starts: tuple[int, ...] = ()
    scenario: tuple[str, int] | None = None

    def build(self) -> tuple[Any, dict[str, Any]]:
        """(game, specs) of this entry."""
        from ..scenarios import find_scenario
        from ..spectrl.parser import parse_spec

        if self.scenario is not None:
            sc = find_scenario(*self.scenario)
            return sc.game, dict(sc.specs)
        # the Intersection game of the scenario catalogue, with these cars
        game = type(find_scenario("intersection", 1).game)(ns_starts=self.ns_starts, ew_starts=self.ew_starts)
        n_ns, n = len(self.ns_starts), len(self.ns_starts) + len(self.ew_starts)
        specs = {}
        for i, agent in enumerate(game.possible_agents):
            others = list(range(n_ns, n)) if i < n_ns else list(range(n_ns))
            specs[agent] = parse_spec(f"achieve before({i}, {others}) ensuring no_collision", game.predicates)
        return game, specs

    def describe(self) -> str:
        if self.scenario is not None:
            return f"{self.scenario[0]} φ{self.scenario[1]}"
        return f"Intersection, NS starts {list(self.ns_starts)}, EW starts {list(self.ew_starts)}"


GAMES: dict[str, ScaleGame] = {g.label: g for g in [
    ScaleGame("cars-3", (3, 3), (2,)),
    ScaleGame("cars-4", (3, 2), (3, 2)),
    ScaleGame("cars-6", (4, 3, 2), (4, 3, 2)),
    ScaleGame("cars-8", (5, 4, 3, 2), (5, 4, 3, 2)),
    ScaleGame("robots-3", scenario=("gridworld", 5)),
]}
"""The benchmark's games by label: 3, 4, 6 and 8 cars (3 cars are Intersection φ1's), and three robots."""


class _PhaseMemory:
    """The largest resident set seen in each phase, sampled by a daemon thread."""

    def __init__(self) -> None:
        self.phase = "start"
        self.peak: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def __call__(self, phase: str, done: float, total: float) -> None:
        if phase != self.phase:  # a phase shorter than POLL still gets its sample
            rss = _resident_gb()
            self.peak[self.phase] = max(self.peak.get(self.phase, 0.0), rss)
            self.peak[phase] = max(self.peak.get(phase, 0.0), rss)
        self.phase = phase

    def _poll(self) -> None:
        start = last = time.perf_counter()
        while not self._stop.wait(POLL):
            rss = _resident_gb()
            if rss > self.peak.get(self.phase, 0.0):
                self.peak[self.phase] = rss
            if time.perf_counter() - last >= REPORT:  # what a run killed from outside has reached
                last = time.perf_counter()
                print(json.dumps({"progress": True, "phase": self.phase, "wall": round(last - start, 1),
                                  "phase_peak_gb": {k: round(v, 3) for k, v in self.peak.items() if k != "start"}}),
                      flush=True)

    def close(self) -> dict[str, float]:
        self._stop.set()
        self._thread.join()
        return {k: round(v, 3) for k, v in self.peak.items() if k != "start"}


def _resident_gb() -> float:
    """This process' resident set now, in GB (from /proc; 0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e9
    except (OSError, ValueError, IndexError):
        return 0.0


def measure(label: str, seed: int = 0) -> dict[str, Any]:
    """One default search on game ``label`` in this process: its figures as a JSON-ready dict."""
    from ..search.high_nash_search import high_nash_search

    game, specs = GAMES[label].build()
    memory = _PhaseMemory()
    start = time.perf_counter()
    out: dict[str, Any] = {"game": label}
    try:
        result = high_nash_search(game, specs, seed=seed, on_progress=memory)
        out.update(status="ok", samples=int(result.samples["total"]), verdict=result.verdict,
                   welfare=result.welfare, epsilon_bound=result.epsilon_bound)
    except MemoryError:
        out.update(status="out of memory", phase=memory.phase)
    out["wall"] = round(time.perf_counter() - start, 2)
    out["phase_peak_gb"] = memory.close()
    out["peak_gb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9, 3)  # (KiB on Linux)
    return out


def _child(label: str, cap_gb: float, timeout: float) -> dict[str, Any]:
    """``measure(label)`` in a fresh interpreter whose address space is capped at ``cap_gb``."""
    cap = int(cap_gb * 1e9)

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    cmd = [sys.executable, "-m", "marl_spec.bench.scale", "--one", label]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, preexec_fn=limit, check=False)
    except subprocess.TimeoutExpired as over:
        return {"game": label, **_reached(over.stdout), "status": f"over the time limit ({timeout:.0f} s)"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{") and '"progress"' not in ln]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        status = "out of memory" if "MemoryError" in proc.stderr else f"failed: {tail[:200]}"
        return {"game": label, **_reached(proc.stdout), "status": status}
    return dict(json.loads(lines[-1]))


def _reached(stdout: str | bytes | None) -> dict[str, Any]:
    """The last progress line of a run that did not finish: its phase, wall time and peaks."""
    text = stdout.decode(errors="replace") if isinstance(stdout, bytes) else (stdout or "")
    found = [ln for ln in text.splitlines() if ln.startswith('{"progress"')]
    if not found:
        return {}
    last = json.loads(found[-1])
    peaks = last.get("phase_peak_gb", {})
    return {"phase": last["phase"], "wall": last["wall"], "phase_peak_gb": peaks,
            "peak_gb": max(peaks.values(), default=None)}


def run_all(labels: Sequence[str], out: Path, *, cap_gb: float, timeout: float) -> list[dict[str, Any]]:
    """Each game of ``labels`` in its own capped process; writes ``out``/scale.json and scale.md."""
    command = " ".join(["python -m marl_spec.bench.scale", "--out", str(out), "--games", *labels,
                        "--cap-gb", f"{cap_gb:g}", "--timeout", f"{timeout:g}"])
    rows: list[dict[str, Any]] = []
    for label in labels:  # the files are rewritten after every game: a stopped run keeps what it measured
        rows.append(_child(label, cap_gb, timeout))
        print(json.dumps(rows[-1]), flush=True)
        write_json_atomic(out / "scale.json", {"command": command, "runs": rows})
        write_text_atomic(out / "scale.md", table(rows, command, cap_gb))
    return rows


def table(rows: Sequence[dict[str, Any]], command: str, cap_gb: float) -> str:
    """results/scale.md: one line per game, then each run's peak memory per phase."""
    lines = ["# Scale: the default search on larger games", "",
             f"One default run (seed 0) per game, each in a fresh process capped at {cap_gb:g} GB of address space.",
             f"Generated by `{command}`.", "",
             "| game | states × joint actions | status | wall (s) | peak memory (GB) | samples (M) | verdict "
             "| welfare on M̃ | ε̄ |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g = GAMES[r["game"]]
        size = _size(g)
        ok = r.get("status") == "ok"
        cells = [f"{r['game']}: {g.describe()}", size, r.get("status", "?"), _num(r.get("wall"), 1),
                 _num(r.get("peak_gb"), 2), _num(r["samples"] / 1e6, 2) if ok else "—",
                 r.get("verdict", "—") if ok else "—", _num(r.get("welfare"), 3), _num(r.get("epsilon_bound"), 4)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Peak resident memory (GB) per phase (the last phase the search had reported when it was "
              "sampled):", ""]
    for r in rows:
        phases = r.get("phase_peak_gb") or {}
        where = f" (stopped in {r['phase']})" if r.get("status") != "ok" and r.get("phase") else ""
        lines.append(f"- {r['game']}{where}: " + (", ".join(f"{k} {v:.2f}" for k, v in phases.items()) or "—"))
    return "\n".join(lines) + "\n"


def _size(g: ScaleGame) -> str:
    if g.scenario is not None:
        return "—"
    states = 1
    for start in (*g.ns_starts, *g.ew_starts):
        states *= start + 1
    return f"{states:,} × {2 ** (len(g.ns_starts) + len(g.ew_starts))}"


def _num(x: Any, digits: int) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m marl_spec.bench.scale``: see the module docstring."""
    parser = argparse.ArgumentParser(prog="python -m marl_spec.bench.scale", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="folder for scale.md and scale.json")
    parser.add_argument("--games", nargs="+", choices=sorted(GAMES), default=list(GAMES))
    parser.add_argument("--cap-gb", type=float, default=12.0, help="address-space cap per run (default 12)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run (default 900)")
    parser.add_argument("--one", choices=sorted(GAMES), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one is not None:
        print(json.dumps(measure(args.one)), flush=True)
        return 0
    if args.out is None:
        parser.error("--out is required")
    args.out.mkdir(parents=True, exist_ok=True)
    run_all(args.games, args.out, cap_gb=args.cap_gb, timeout=args.timeout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
