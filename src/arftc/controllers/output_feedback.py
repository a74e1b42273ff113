"""The shared part of the controllers on the measured output alone (PID, SMC)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from .._validation import ConfigError
from ..plant import KnownModel
from .base import Controller

__all__ = ["OutputFeedback"]


@dataclass(frozen=True, eq=False)
class OutputFeedback(Controller):
    """A controller on ``y`` and the reference alone: of the plant's known model it uses only
    ``rho``, ``q`` and ``beta(y)`` (no K-filters, no RBF networks, no stuck basis).

    Subclasses declare ``params_type`` and a ``params`` field of that type.
    """

    params_type: ClassVar[type]

    model: KnownModel
    params: Any

    def __post_init__(self) -> None:
        if not isinstance(self.model, KnownModel):
            raise ConfigError("controller.model", "must be a KnownModel (use plant.known)")
        if not isinstance(self.params, self.params_type):
            raise ConfigError("controller", f"params must be {self.params_type.__name__}")

    @property
    def rho(self) -> int:
        return self.model.rho

    @property
    def q(self) -> int:
        return self.model.q
