"""A healthy actuator, ``u_k = v_k``: ends an earlier fault (a repair at ``onset``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["Healthy"]


@register_fault
@dataclass(frozen=True)
class Healthy(ActuatorFault):
    """Healthy actuator, ``u_k = v_k`` (useful to end a fault: repair at ``onset``)."""

    kind: ClassVar[str] = "healthy"
    mode: ClassVar[int] = 0

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return v

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect()
