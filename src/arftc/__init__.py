"""arftc: adaptive robust fault-tolerant control of uncertain nonlinear systems."""

__version__ = "0.1.0"
