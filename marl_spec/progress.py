"""Progress of a run's long phases: the one seam between the algorithms and whatever shows it.

An algorithm reports through a *progress callback* ``on_progress(phase, done, total)``: ``done``
units of ``total`` are finished in ``phase``. The library is silent by default (``None``, or
``silent``); ``marl-search`` passes a reporter that draws one tqdm bar per phase and, with
``-v``, logs a line when a phase starts and ends (``PhaseLog``, through ``logging``).

Reports are made per unit of work that is worth a look (a state, a candidate, a step), never per
sample, so a reporter costs nothing measurable. The phases and their units:

=====================  ==================================================================
phase                  done / total
=====================  ==================================================================
enumeration            waves done / waves (Alg. 4 over every 𝒢_B at once: wave d holds the vertices at depth d)
edges                  edges of the current wave learned / its edges (Alg. 4, line 9)
paths                  path policies built / the paths of every 𝒢_B
estimation             states of M̃ expanded / states discovered so far (Alg. 5's BFS)
adaptive estimation    refinement rounds / the rule's rounds
exact model            states of M expanded / states reached so far (``model="exact"``: BFS over the true model)
planning               steps t planned / H (planned candidates)
punishment games       steps of the min-max value iteration V^⊤ / n·H (§6.5.4, every agent j)
verification           candidates verified / candidates (Alg. 6; stops at the first accepted)
exact evaluation       steps of the dynamic programme / 2·n·H (a forward and a backward pass per agent)
backward-induction     layers / H (NVI, Alg. 7)
training               episodes / episodes (MAQRM, Alg. 8)
bench                  runs finished / runs to run
=====================  ==================================================================

Phases nest: ``edges`` and ``paths`` run inside ``enumeration``, ``planning`` and ``punishment
games`` inside ``adaptive estimation`` (``PARENTS``). A phase is over when ``done >= total``, when it is
reported again with a smaller ``done`` (it began anew: the edges of the next 𝒢_B), when its
parent is reported again, or when a phase starts that is neither its child nor its ancestor
(verification after an estimation that stopped early). ``PhaseTracker.close()`` ends the rest.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["PARENTS", "UNITS", "PhaseLog", "PhaseTracker", "ProgressCallback", "Steps", "silent"]

ProgressCallback = Callable[[str, int, int], None]
"""Called by long runs with (phase, done, total)."""

UNITS: dict[str, str] = {
    "enumeration": "waves",
    "edges": "edges",
    "paths": "paths",
    "estimation": "states",
    "adaptive estimation": "rounds",
    "exact model": "states",
    "planning": "steps",
    "punishment games": "steps",
    "verification": "candidates",
    "exact evaluation": "steps",
    "backward-induction": "layers",
    "training": "episodes",
    "bench": "runs",
}
"""The unit each phase counts in (for bars and log lines)."""

PARENTS: dict[str, tuple[str, ...]] = {
    "edges": ("enumeration",),
    "paths": ("enumeration",),
    "planning": ("adaptive estimation",),
    "punishment games": ("adaptive estimation",),
    "estimation": ("adaptive estimation",),
}
"""The phases a phase may run inside (when one of them is open); any other phase is top-level."""

logger = logging.getLogger(__name__)


def silent(phase: str, done: int, total: int) -> None:
    """The library's default reporter: reports nothing."""


class Steps:
    """A counter for one phase: ``tick = Steps(on_progress, "exact evaluation", total)`` reports
    ``(phase, 0, total)``; each ``tick()`` reports one more unit done."""

    __slots__ = ("done", "phase", "report", "total")

    def __init__(self, on_progress: ProgressCallback | None, phase: str, total: int) -> None:
        self.report = on_progress if on_progress is not None else silent
        self.phase, self.total, self.done = phase, int(total), 0
        self.report(phase, 0, self.total)

    def __call__(self, units: int = 1) -> None:
        self.done += units
        self.report(self.phase, self.done, self.total)


@dataclass
class _Open:
    total: int
    done: int = 0
    start: float = field(default_factory=time.perf_counter)


class PhaseTracker:
    """A progress callback that follows phases: which are open, their nesting, when each ends.

    Subclasses draw (``opened``, ``updated``, ``closed``); this class only keeps the books. Call
    ``close()`` when the run is over, so that phases which stopped early are closed too.
    """

    def __init__(self) -> None:
        self.open: dict[str, _Open] = {}  # insertion order = nesting order

    def __call__(self, phase: str, done: int, total: int) -> None:
        state = self.open.get(phase)
        if state is not None:
            self._close_after(phase)  # its children are over
            if done < state.done:  # it began anew (e.g. the edges of the next 𝒢_B)
                self._close(phase)
                state = None
        if state is None:
            keep = self._ancestors(phase)
            for name in reversed(list(self.open)):
                if name not in keep:  # a sibling, or what an earlier phase left open
                    self._close(name)
            state = self.open[phase] = _Open(total=int(total))
            self.opened(phase, state.total)
        state.done, state.total = int(done), int(total)
        self.updated(phase, state.done, state.total)
        if state.done >= state.total:
            self._close(phase)

    def _ancestors(self, phase: str) -> set[str]:
        """The open phases ``phase`` runs inside: its open parent, that one's, and so on."""
        out: set[str] = set()
        todo = [phase]
        while todo:
            for parent in PARENTS.get(todo.pop(), ()):
                if parent in self.open and parent not in out:
                    out.add(parent)
                    todo.append(parent)
        return out

    def _close_after(self, phase: str) -> None:
        names = list(self.open)
        for name in reversed(names[names.index(phase) + 1 :]):
            self._close(name)

    def _close(self, phase: str) -> None:
        state = self.open.pop(phase)
        self.closed(phase, state.done, state.total, time.perf_counter() - state.start)

    def close(self) -> None:
        """End every phase still open (the run is over)."""
        for name in reversed(list(self.open)):
            self._close(name)

    @property
    def depth(self) -> int:
        """Phases open now (the nesting level of the next one)."""
        return len(self.open)

    def opened(self, phase: str, total: int) -> None:
        """A phase starts with ``total`` units."""

    def updated(self, phase: str, done: int, total: int) -> None:
        """``done`` of ``total`` units of ``phase`` are finished."""

    def closed(self, phase: str, done: int, total: int, seconds: float) -> None:
        """A phase is over after ``seconds`` with ``done`` of ``total`` units."""


def _units(phase: str, count: int) -> str:
    unit = UNITS.get(phase, "units")
    return f"{count:,} {unit[:-1] if count == 1 and unit.endswith('s') else unit}"


class PhaseLog(PhaseTracker):
    """A progress callback that logs a line when a phase starts and one when it ends: at INFO for
    top-level phases, at DEBUG for phases inside another one (``edges`` inside ``enumeration``).

    Example::

        logging.basicConfig(level=logging.INFO)
        high_nash_search(game, specs, on_progress=PhaseLog())
    """

    def __init__(self, log: logging.Logger | None = None) -> None:
        super().__init__()
        self.log = log or logger

    def opened(self, phase: str, total: int) -> None:
        depth = self.depth - 1
        self.log.log(logging.DEBUG if depth else logging.INFO, "%s%s: started", "  " * depth, phase)

    def closed(self, phase: str, done: int, total: int, seconds: float) -> None:
        ended = f"done, {_units(phase, total)}" if done >= total else f"stopped at {done:,} of {_units(phase, total)}"
        level = logging.DEBUG if self.depth else logging.INFO
        self.log.log(level, "%s%s: %s in %.1f s", "  " * self.depth, phase, ended, seconds)
