"""A hard-over actuator, ``u_k = side * limit``: stuck at one end of its travel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from pydantic import Field

from .._fields import Positive, Sign
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["HardOver"]


@register_fault
@dataclass(frozen=True)
class HardOver(ActuatorFault):
    """Hard-over fault, ``u_k = side * limit``: the actuator runs to its limit and stays.

    The limit is given here explicitly (it is the actuator's own travel, whatever limits
    the simulation applies elsewhere). It is a stuck failure (eqs. 2-3) with
    ``ubar = side * limit``: ``b_k`` leaves ``kappa`` and ``mu`` gains ``b_k side limit``.
    ``limit`` and ``side`` are runtime parameters (a campaign over them never rebuilds).

    References
    ----------
    Eqs. (2)-(3), (10), (33); Assumption 1.
    """

    kind: ClassVar[str] = "hard_over"
    mode: ClassVar[int] = 5

    limit: Annotated[Positive, Field(description="the actuator's limit |u_k| <= limit")] = 1.0
    side: Annotated[Sign, Field(description="+1 (upper limit) or -1 (lower limit)")] = 1

    def values(self) -> tuple[float, ...]:
        return (float(self.limit), float(self.side))

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return p[1] * p[0]

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=0.0, offset=float(self.side * self.limit))
