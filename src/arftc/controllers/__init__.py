"""Controllers: the ARFTC scheme and the RAC baseline, sharing one AD backstepping machinery."""

from .arftc import ARFTC, ARFTCParameters
from .base import Controller, ControllerExpressions
from .rac import RAC, RACParameters

__all__ = [
    "ARFTC",
    "ARFTCParameters",
    "Controller",
    "ControllerExpressions",
    "RAC",
    "RACParameters",
]
