"""Optional test dependencies, checked without importing them at collection.

``pytest.importorskip`` at a module's top imports the package in every xdist worker while
tests are collected, also when the module's tests are deselected (python-control: ~2 s).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util

import pytest
from packaging.version import Version


def requires(module: str, minversion: str | None = None) -> pytest.MarkDecorator:
    """A ``skipif`` mark: ``module`` missing, or its distribution (of the same name) older
    than ``minversion``."""
    reason = f"{module}{f' >= {minversion}' if minversion else ''} is not installed"
    if importlib.util.find_spec(module) is None:
        return pytest.mark.skipif(True, reason=reason)
    if minversion is not None:
        try:
            have = Version(importlib.metadata.version(module))
        except importlib.metadata.PackageNotFoundError:
            return pytest.mark.skipif(True, reason=reason)
        return pytest.mark.skipif(have < Version(minversion), reason=reason)
    return pytest.mark.skipif(False, reason=reason)
