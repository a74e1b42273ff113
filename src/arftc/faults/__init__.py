"""Actuator failures, eqs. (2)-(4) and (10), and the schedule that holds them.

A fault wraps an actuator; it never changes the plant. Each has its own onset
time; onsets are integration breakpoints (the closed loop is integrated
piecewise between them), never a test on ``t`` inside the right-hand side.
Each fault type is one module of this package, registered in :data:`FAULT_TYPES`
when the package is imported (every module here is imported, so a new type is
one new file).
"""

import importlib
import pkgutil

from .base import FAULT_TYPES, ActuatorEffect, ActuatorFault, register_fault
from .healthy import Healthy
from .loss_of_effectiveness import LossOfEffectiveness
from .schedule import FaultSchedule
from .stuck import StuckActuator

__all__ = [
    "FAULT_TYPES",
    "ActuatorEffect",
    "ActuatorFault",
    "FaultSchedule",
    "Healthy",
    "LossOfEffectiveness",
    "StuckActuator",
    "register_fault",
]

for _mod in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_mod.name}")
