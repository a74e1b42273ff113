"""Loss of effectiveness, ``u_k = eta v_k`` (eq. 4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from pydantic import Field

from .._fields import NonNegative, Positive
from .._validation import ConfigError
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["LossOfEffectiveness"]


@register_fault
@dataclass(frozen=True)
class LossOfEffectiveness(ActuatorFault):
    """Loss of effectiveness, ``u_k = eta v_k`` with ``eta in [eta_min, 1]`` (eq. 4).

    References
    ----------
    Eqs. (2), (4), (10): ``eta`` enters ``kappa_i = sum_k (1 - sigma_k) eta_k b_{i,k}``.
    """

    kind: ClassVar[str] = "loss_of_effectiveness"
    mode: ClassVar[int] = 1

    eta: Annotated[Positive, Field(le=1, description="remaining effectiveness")] = 1.0
    eta_min: Annotated[NonNegative, Field(le=1, description="the known lower bound")] = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.eta < self.eta_min:
            raise ConfigError(
                "fault.eta", f"must lie in [eta_min, 1] = [{self.eta_min}, 1] and be > 0"
            )

    def values(self) -> tuple[float, ...]:
        return (float(self.eta),)

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return p[0] * v

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=float(self.eta))
