"""arftc: adaptive robust fault-tolerant control of uncertain nonlinear systems.

The curated public API; everything else lives in its own module.
"""

from ._validation import ConfigError, ExpressionWarning, HorizonWarning
from ._version import __version__
from .blocks import DynamicGain, KFilters, Nussbaum, RBFNetwork, SwitchingSigma
from .controllers import ARFTC, ARFTCParameters, Controller
from .faults import FaultSchedule, Healthy, LossOfEffectiveness, StuckActuator
from .plant import KnownModel, Plant
from .reference import (
    ExpressionReference,
    Polynomial,
    Reference,
    Sinusoid,
    SmoothSteps,
    SumOfSinusoids,
)
from .scenarios import Scenario
from .simulate.closed_loop import ClosedLoop
from .simulate.integrate import SimulationOptions, simulate
from .simulate.result import Failure, Result, Status

__all__ = [
    "ARFTC",
    "ARFTCParameters",
    "ClosedLoop",
    "ConfigError",
    "Controller",
    "DynamicGain",
    "ExpressionReference",
    "ExpressionWarning",
    "Failure",
    "FaultSchedule",
    "Healthy",
    "HorizonWarning",
    "KFilters",
    "KnownModel",
    "LossOfEffectiveness",
    "Nussbaum",
    "Plant",
    "Polynomial",
    "RBFNetwork",
    "Reference",
    "Result",
    "Scenario",
    "SimulationOptions",
    "Sinusoid",
    "SmoothSteps",
    "Status",
    "StuckActuator",
    "SumOfSinusoids",
    "SwitchingSigma",
    "simulate",
    "__version__",
]
