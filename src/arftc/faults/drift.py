"""A drifting stuck actuator, ``u_k = value + rate (t - onset)``, saturating at ``|u_k| = max``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import Finite, Positive
from .._validation import ConfigError
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["Drift"]


@register_fault
@dataclass(frozen=True)
class Drift(ActuatorFault):
    """Drift fault: stuck at a value that ramps, ``u_k = clip(value + rate (t - onset), +-max)``.

    Parameters
    ----------
    value : float
        The stuck value at the onset.
    rate : float
        The ramp's slope (per second).
    max : float, optional
        Where the ramp stops: ``|u_k| <= max`` (``|value| <= max``); None: it never stops.

    Notes
    -----
    The command no longer reaches the plant (``sigma_k = 1``), so ``b_k`` leaves
    ``kappa``; the stuck value enters ``mu`` (eq. 33) but moves with time. With
    ``rate = 0`` it is the constant stuck failure of eq. (2) and in the class. With
    ``rate != 0`` it is a time-varying stuck value outside the known-basis class of
    eq. (3) (``sum_l dbar_l f_l(t)`` with known bounded ``f_l``; the ramp's shape depends on
    the unknown onset and it is unbounded without ``max``): accepted only with
    ``outside_class=True``. (A ramp the controller knows is a ``stuck`` fault with its
    signal in ``stuck_basis``.) ``value``, ``rate``, ``onset`` and ``max`` are runtime
    parameters; the saturation time is an integration breakpoint.

    References
    ----------
    Eqs. (2)-(3), (10), (33).
    """

    kind: ClassVar[str] = "drift"
    mode: ClassVar[int] = 6

    value: Annotated[Finite, Field(description="u_k at the onset")] = 0.0
    rate: Annotated[Finite, Field(description="du_k/dt of the ramp")] = 0.0
    max: Annotated[
        Positive | None, Field(description="the ramp stops at |u_k| = max (none: never)")
    ] = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max is not None and abs(self.value) > self.max:
            raise ConfigError(
                "fault.value", f"|value| = {abs(self.value):g} exceeds max = {self.max:g}"
            )
        self.check_class()

    def class_violation(self) -> str | None:
        if self.rate == 0.0:
            return None
        return (
            "a drift (rate != 0) is a time-varying stuck value outside the known "
            "basis of eq. (3): mu (eq. 33) moves between fault times (write a known ramp as a "
            "stuck fault with its signal in stuck_basis instead)"
        )

    def saturation_time(self) -> float:
        """When the ramp reaches ``+-max`` (``inf`` if it never does)."""
        if self.max is None or self.rate == 0.0:
            return math.inf
        return float(self.onset + (math.copysign(self.max, self.rate) - self.value) / self.rate)

    def times(self) -> tuple[float, ...]:
        ts = self.saturation_time()
        return (float(self.onset),) + ((ts,) if math.isfinite(ts) and ts > self.onset else ())

    def at(self, t: float) -> float:
        """The output at time ``t >= onset`` (numbers)."""
        u = self.value + self.rate * (t - self.onset)
        return u if self.max is None else float(np.clip(u, -self.max, self.max))

    def values(self) -> tuple[float, ...]:
        lim = () if self.max is None else (float(self.max),)
        return (float(self.value), float(self.rate), float(self.onset), *lim)

    def output(self, t: Any, v: Any, p: Any) -> Any:
        u = p[0] + p[1] * (t - p[2])
        return u if self.max is None else ca.fmin(ca.fmax(u, -p[3]), p[3])

    def effect_at(self, t: float) -> ActuatorEffect:
        return ActuatorEffect(gain=0.0, offset=self.at(max(float(t), self.onset)))

    def effect(self) -> ActuatorEffect:
        return self.effect_at(self.onset)
