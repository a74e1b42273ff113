"""Errors for bad input: each names the field and the reason."""

from __future__ import annotations

__all__ = ["ConfigError", "ExpressionWarning", "HorizonWarning"]


class ConfigError(ValueError):
    """Invalid configuration: ``field`` is the dotted key path, ``reason`` what is wrong."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class ExpressionWarning(UserWarning):
    """An expression that is finite on part of its sampled domain only (see the message)."""


class HorizonWarning(UserWarning):
    """A part of a valid scenario that cannot act within its horizon (a fault whose onset is
    not before ``t_final``)."""
