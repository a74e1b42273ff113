"""Controllers: ARFTC and the RAC and fixed-gain baselines on one K-filter backstepping
skeleton; the PID and sliding-mode baselines on the output alone."""

from .arftc import ARFTC, ARFTCParameters
from .base import CONTROLLER_TYPES, Controller, ControllerExpressions, register_controller
from .fixed_gain import FixedGainBackstepping, FixedGainParameters
from .kfilter_backstepping import (
    AdaptiveParameters,
    KFilterBackstepping,
    KFilterParameters,
    KnownSignParameters,
)
from .pid import PID, PIDParameters
from .rac import RAC, RACParameters
from .smc import SMC, SMCParameters

__all__ = [
    "ARFTC",
    "ARFTCParameters",
    "AdaptiveParameters",
    "CONTROLLER_TYPES",
    "Controller",
    "ControllerExpressions",
    "FixedGainBackstepping",
    "FixedGainParameters",
    "KFilterBackstepping",
    "KFilterParameters",
    "KnownSignParameters",
    "PID",
    "PIDParameters",
    "RAC",
    "RACParameters",
    "SMC",
    "SMCParameters",
    "register_controller",
]
