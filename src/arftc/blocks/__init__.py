"""Building blocks of the ARFTC controller, one concept per module."""

from .dynamic_gain import DynamicGain
from .kfilters import KFilters
from .nussbaum import Nussbaum
from .rbf import RBFNetwork
from .sigma import SwitchingSigma

__all__ = ["DynamicGain", "KFilters", "Nussbaum", "RBFNetwork", "SwitchingSigma"]
