"""The paper reproduction: runs, metrics table, Figures 1-4 and report."""

from .reproduce import Reproduction, reproduce

__all__ = ["Reproduction", "reproduce"]
