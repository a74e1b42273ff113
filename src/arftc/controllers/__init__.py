"""Controllers: the ARFTC scheme and the RAC baseline, on one K-filter backstepping skeleton."""

from .arftc import ARFTC, ARFTCParameters
from .base import CONTROLLER_TYPES, Controller, ControllerExpressions, register_controller
from .kfilter_backstepping import KFilterBackstepping
from .rac import RAC, RACParameters

__all__ = [
    "ARFTC",
    "ARFTCParameters",
    "CONTROLLER_TYPES",
    "Controller",
    "ControllerExpressions",
    "KFilterBackstepping",
    "RAC",
    "RACParameters",
    "register_controller",
]
