"""An actuator with an additive bias, ``u_k = v_k + bias`` (a drifted zero point)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from pydantic import Field

from .._fields import Finite
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["ActuatorBias"]


@register_fault
@dataclass(frozen=True)
class ActuatorBias(ActuatorFault):
    """Bias fault, ``u_k = v_k + bias``: the actuator still obeys, with an unknown offset.

    It enters eq. (10) like the constant part of a stuck failure without losing the
    command: ``b_k beta_k u_k = b_k u* + b_k beta_k bias``, so ``kappa`` keeps ``b_k``
    and ``mu`` gains ``b_k bias`` (eq. 33); the same K-filters and estimates cover it.
    """

    kind: ClassVar[str] = "bias"
    mode: ClassVar[int] = 3

    bias: Annotated[Finite, Field(description="the additive offset")] = 0.0

    def values(self) -> tuple[float, ...]:
        return (float(self.bias),)

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return v + p[0]

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=1.0, offset=float(self.bias))
