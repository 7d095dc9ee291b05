"""Lazy package faces (``marl_spec.lazy``) give what an eager re-export gives."""

from __future__ import annotations

import subprocess
import sys

import pytest

# (package, name): the package re-exports ``name`` from its submodule of the same name
SHADOWED = [
    ("marl_spec.search", "high_nash_search"),
    ("marl_spec.search", "prioritized_enumeration"),
    ("marl_spec.baselines", "maqrm"),
    ("marl_spec.spectrl", "reward_machine"),
]


@pytest.mark.parametrize(("package", "name"), SHADOWED)
def test_a_re_export_survives_the_import_of_its_submodule(package: str, name: str) -> None:
    # a fresh interpreter: the submodule is imported before anyone reads the face's name
    code = (
        f"import importlib, types; importlib.import_module('{package}.{name}'); "
        f"from {package} import {name}; "
        f"assert callable({name}) and not isinstance({name}, types.ModuleType), {name}; "
        f"import {package}.{name} as alias; assert alias is {name}; "
        f"from {package}.{name} import {name} as defined; assert defined is {name}"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr


def test_other_submodules_stay_modules() -> None:
    import marl_spec.search.verify as verify_module
    from marl_spec import search

    assert search.verify is verify_module and callable(search.verify_candidate)


def test_a_default_search_loads_only_what_it_uses() -> None:
    # NetworkX serves the path search and the drawings, scipy.optimize only linprog: a default (planned)
    # search needs neither, nor the extras
    code = (
        "import sys, games, marl_spec\n"
        "sc = games.scenario('single-lane', 1)\n"
        "marl_spec.high_nash_search(sc.game, sc.specs, seed=0)\n"
        "heavy = ('networkx', 'scipy.optimize', 'scipy.stats', 'matplotlib', 'pygambit', 'ray', 'highway_env',"
        " 'pyspiel')\n"
        "loaded = [m for m in heavy if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
