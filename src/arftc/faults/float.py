"""A floating actuator, ``u_k = 0``: it goes limp and no longer acts on the plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["FloatingActuator"]


@register_fault
@dataclass(frozen=True)
class FloatingActuator(ActuatorFault):
    """Float fault, ``u_k = 0``: the actuator goes limp (no command, no force).

    It is the stuck failure of eqs. (2)-(3) with ``ubar = 0`` and no time-varying part:
    ``sigma_k = 1`` removes ``b_k`` from ``kappa`` and ``mu`` gains nothing, so it lies in
    the paper's class as long as Assumption 1 holds for what remains (the schedule refuses
    a schedule that floats or sticks all ``q`` actuators at once unless ``outside_class``).

    References
    ----------
    Eqs. (2)-(4), (10), (33); Assumption 1.
    """

    kind: ClassVar[str] = "float"
    mode: ClassVar[int] = 4

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return 0.0 * v  # an SX zero of v's shape, kept in the graph

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=0.0, offset=0.0)
