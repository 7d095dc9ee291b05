"""Shared pieces of ``marl_spec.viz``: agent colours, result loading, agent names.

The scenario of a result JSON is found through ``marl_spec.scenarios`` (the entry-point
registry the CLI reads too), so ``marl_spec`` never imports ``games``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from typing import Any

__all__ = [
    "AGENT_COLORS",
    "agent_color",
    "agent_color_hex",
    "load_policy_record",
    "load_result",
    "resolve_agent",
    "save_figure",
]

AGENT_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),  # blue
    (214, 39, 40),  # red
    (44, 160, 44),  # green
    (255, 127, 14),  # orange
    (148, 103, 189),  # purple
    (140, 86, 75),  # brown
    (227, 119, 194),  # pink
    (23, 190, 207),  # cyan
)
"""One colour per agent index (RGB 0-255), the same in every picture."""

_INDEX = re.compile(r"0|[1-9][0-9]{0,8}", re.ASCII)
"""An agent index as text: ASCII digits, no leading zero."""


def agent_color(index: int) -> tuple[int, int, int]:
    """The RGB colour of agent ``index`` (cycling through ``AGENT_COLORS``)."""
    return AGENT_COLORS[index % len(AGENT_COLORS)]


def agent_color_hex(index: int) -> str:
    """``agent_color`` as ``#rrggbb`` (for matplotlib)."""
    return "#{:02x}{:02x}{:02x}".format(*agent_color(index))


def load_result(result: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """A result JSON as a dict (``result`` is a path or an already loaded mapping).

    Raises:
        ValueError: naming the file: missing, a folder, not UTF-8, not JSON, nested too deeply
            (``marl_spec.jsonio.read_json_file``) or not a JSON object.
    """
    from ..jsonio import check_json_depth, read_json_file

    if isinstance(result, Mapping):
        check_json_depth(result, "the result")
        return dict(result)
    data = read_json_file(result, "result file")
    if not isinstance(data, dict):
        raise ValueError(f"{str(result)!r} is not a result JSON (expected an object, got {type(data).__name__})")
    return data


def load_policy_record(result: str | os.PathLike[str] | Mapping[str, Any], *, use: str) -> tuple[dict[str, Any], Any, Any]:
    """(the record, its scenario, its policy) of a result JSON written by ``marl-search run``.

    ``use`` names the command in the messages (e.g. "render").

    Raises:
        ValueError: the file is no result JSON, has no game/spec (or one of the wrong kind) or no
            policy, or names an unknown scenario; PolicyFormatError: the policy does not fit the game.
    """
    from ..policy import policy_from_json
    from ..run_result import record_scenario
    from ..scenarios import find_scenario

    data = load_result(result)
    game, k, variant = record_scenario(data)
    if not data.get("policy"):
        raise ValueError(
            f"the result has no policy (status {data.get('status', '?')!r}); {use} a result file of "
            "`marl-search run` written without --no-policy (benchmark records keep numbers only)"
        )
    scenario = find_scenario(game, k, variant)
    return data, scenario, policy_from_json(data["policy"], scenario.game)


def resolve_agent(agent: str | int, agents: list[str]) -> str:
    """An agent id from ``"agent_2"``, ``"2"`` or ``2`` (an index written in ASCII digits, no leading zero).

    Raises:
        ValueError: no such agent.
    """
    text = str(agent).strip()
    if text in agents:
        return text
    if _INDEX.fullmatch(text) and int(text) < len(agents):  # "2", not "02" nor another script's digits
        return agents[int(text)]
    raise ValueError(f"unknown agent {agent!r}; agents are {', '.join(agents)}")


def save_figure(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> None:
    """``fig.savefig`` with SVG text kept as text (``svg.fonttype = 'none'``: searchable, selectable)."""
    import matplotlib

    with matplotlib.rc_context({"svg.fonttype": "none"}):
        fig.savefig(path, **kwargs)
