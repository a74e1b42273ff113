"""Scenarios: a plant, a controller, a reference, faults and simulation settings, runnable."""

from .scenario import Scenario

__all__ = ["Scenario"]
