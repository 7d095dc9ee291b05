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
