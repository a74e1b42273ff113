"""Time-varying loss of effectiveness, ``u_k = eta(t) v_k`` with ``eta(t)`` an expression in t."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import Expr, Positive
from .._functions import SymbolicFunction
from .._validation import ConfigError
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["TimeVaryingEffectiveness"]

#: Points of the sampled check of ``eta(t)`` in ``(0, 1]`` over ``[onset, onset + horizon]``.
SAMPLES = 4001


@register_fault
@dataclass(frozen=True)
class TimeVaryingEffectiveness(ActuatorFault):
    """Loss of effectiveness that varies in time, ``u_k = eta(t) v_k``.

    Parameters
    ----------
    eta : str or float
        ``eta(t)``, an expression in ``t`` (parsed by :mod:`arftc.expressions`, never
        evaluated as code), e.g. ``"0.6 + 0.3*cos(0.5*t)"``.
    horizon : float
        ``eta(t)`` is checked to lie in ``(0, 1]`` on a grid of ``SAMPLES`` points over
        ``[onset, onset + horizon]`` (a sampled check: between the points, and after the
        horizon, it is the file's responsibility). Take ``horizon >= t_final - onset``.

    Notes
    -----
    ``eta(t)`` enters ``kappa_i = sum_k (1 - sigma_k) eta_k b_{i,k}`` (eq. 33). A constant
    ``eta`` is the paper's loss of effectiveness (eq. 4), in the class. An ``eta(t)`` that
    depends on ``t`` makes ``kappa`` time-varying, which the theorem (theta constant between
    fault times) does not cover: accepted only with ``outside_class=True``.

    References
    ----------
    Eqs. (4), (10), (33).
    """

    kind: ClassVar[str] = "time_varying_effectiveness"
    mode: ClassVar[int] = 7

    eta: Annotated[Expr, Field(description="eta(t) in (0, 1]: an expression in t")] = 1.0
    horizon: Annotated[
        Positive, Field(description="eta(t) is checked on [onset, onset + horizon]")
    ] = 100.0
    _spec: Any = field(default=None, init=False, repr=False, compare=False)
    _varies: bool = field(default=False, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        spec = SymbolicFunction([self.eta], (1, 1), ("t",), "fault.eta", scalar=True)
        t = ca.SX.sym("t")
        expr = spec(t)[0]
        fn = ca.Function("eta", [t], [expr])
        grid = np.linspace(self.onset, self.onset + self.horizon, SAMPLES)
        with np.errstate(all="ignore"):
            vals = np.asarray(fn.map(SAMPLES)(grid)).ravel()
        where = f"on t in [{self.onset:g}, {self.onset + self.horizon:g}] ({SAMPLES} samples)"
        bad = ~(np.isfinite(vals) & (vals > 0) & (vals <= 1))
        if bad.any():
            k = int(np.argmax(bad))
            raise ConfigError(
                "fault.eta", f"must lie in (0, 1] {where}, but eta({grid[k]:g}) = {vals[k]:g}"
            )
        object.__setattr__(self, "_spec", spec)
        object.__setattr__(self, "_varies", bool(ca.depends_on(expr, t)))
        self.check_class()

    def class_violation(self) -> str | None:
        if not self._varies:
            return None
        return (
            "eta(t) varies in time: kappa (eq. 33) is then time-varying, but the theorem "
            "takes eta_k constant (eq. 4) between fault times"
        )

    def eta_at(self, t: float) -> float:
        """``eta(t)`` at a number."""
        return float(self._spec.numeric(float(t))[0, 0])

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return self._spec(t)[0] * v

    def effect_at(self, t: float) -> ActuatorEffect:
        return ActuatorEffect(gain=self.eta_at(max(float(t), self.onset)))

    def effect(self) -> ActuatorEffect:
        return self.effect_at(self.onset)
