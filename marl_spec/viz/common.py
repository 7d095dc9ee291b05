"""Shared pieces of ``marl_spec.viz`` and the CLI's viewing commands: result loading, agent
names, figure saving (the agent colours are ``marl_spec.viz.colors``).

The scenario of a result JSON is found through ``marl_spec.scenarios`` (the entry-point
registry the CLI reads too), so ``marl_spec`` never imports ``games``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from typing import Any

__all__ = [
    "check_result_specs",
    "load_policy_record",
    "load_result",
    "resolve_agent",
    "save_figure",
]

_INDEX = re.compile(r"0|[1-9][0-9]{0,8}", re.ASCII)
"""An agent index as text: ASCII digits, no leading zero."""


def load_result(result: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """A result JSON as a dict (``result`` is a path or an already loaded mapping).

    Raises:
        ValueError: naming the file: missing, a folder, not UTF-8, not JSON, nested too deeply
            (``marl_spec.jsonio.read_json_file``) or not a JSON object.
        TypeError: ``result`` is neither a path nor a mapping.
    """
    from ..jsonio import check_json_depth, read_json_file

    if isinstance(result, Mapping):
        check_json_depth(result, "the result")
        return dict(result)
    if not isinstance(result, (str, os.PathLike)):
        raise TypeError(f"a result must be a path or a loaded result JSON (a mapping), got {type(result).__name__}")
    data = read_json_file(result, "result file")
    if not isinstance(data, dict):
        raise ValueError(f"{str(result)!r} is not a result JSON (expected an object, got {type(data).__name__})")
    return data


def check_result_specs(data: Mapping[str, Any], specs: Mapping[Any, Any], predicates: Any) -> None:
    """The result record ``data`` is one of ``specs``: the specs it records (its ``specs`` field)
    and those its policy was computed for, when it has them.

    Raises:
        PolicyFormatError: naming the agent whose spec differs.
    """
    from ..policy import check_policy_specs

    recorded = data.get("specs")
    if isinstance(recorded, Mapping):
        check_policy_specs({"specs": list(recorded.values())}, specs, predicates)
    if isinstance(data.get("policy"), Mapping):
        check_policy_specs(data["policy"], specs, predicates)


def load_policy_record(result: str | os.PathLike[str] | Mapping[str, Any], *, use: str) -> tuple[dict[str, Any], Any, Any]:
    """(the record, its scenario, its policy) of a result JSON written by ``marl-search run``.

    ``use`` names the command in the messages (e.g. "render").

    Raises:
        ValueError: the file is no result JSON, has no game/spec (or one of the wrong kind) or no
            policy, or names an unknown scenario; PolicyFormatError: the policy does not fit the game,
            or was computed for other specs than the record's scenario has.
    """
    from ..errors import PolicyFormatError
    from ..policy import check_policy_specs, policy_from_json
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
    policy = data["policy"]
    if isinstance(policy, Mapping):  # the record's scenario is the policy's (not only a game it loads into)
        try:
            check_policy_specs(policy, scenario.specs, scenario.game)
        except PolicyFormatError as exc:
            raise PolicyFormatError(
                exc.path, f"the result names {scenario.title} (its game and spec fields), but {exc}"
            ) from None
    return data, scenario, policy_from_json(policy, scenario.game)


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
