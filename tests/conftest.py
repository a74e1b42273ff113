"""Test-session configuration shared by every test module.

With pytest-xdist's ``--dist loadgroup`` (the default in ``pyproject.toml``), tests are spread
over the workers one by one, except those with an ``xdist_group`` mark, which run on one worker
per group. Every test that uses a module-scoped fixture (a reproduction, a set of 60 s runs, ...)
is put in its module's group here, so the fixture is built once, not once per worker; the other
tests of the module stay free to balance the load.
"""

from __future__ import annotations

import os
import sys

import pytest

# Bytecode caches on, whatever the environment says (PYTHONDONTWRITEBYTECODE): otherwise each
# xdist worker, and each `python -m arftc` or campaign worker a test starts, compiles the
# package (and the rewritten test modules) again, about 1.5 s an interpreter.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False


def _uses_module_fixture(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    for name in info.names_closure:
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope == "module":
            return True
    return False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):  # e.g. `-p no:xdist`: the mark is unknown
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is None and _uses_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
