"""The bottom layer: what every other module may use and which uses nothing of arftc.

State layouts (named blocks of an integrated state vector).
"""

from .layout import StateLayout

__all__ = ["StateLayout"]
