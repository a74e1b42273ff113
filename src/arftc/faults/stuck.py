"""A stuck actuator, ``u_k = ubar + sum_l dbar_l f_l(t)`` (eqs. 2-3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import Expr, Finite
from .._functions import SymbolicFunction
from .._validation import ConfigError
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["StuckActuator"]


@register_fault
@dataclass(frozen=True)
class StuckActuator(ActuatorFault):
    """Stuck actuator, ``u_k = ubar + sum_l dbar_l f_l(t)`` (eqs. 2-3).

    Parameters
    ----------
    value : float
        The constant ``ubar``.
    amplitudes : sequence of float
        The ``dbar_l``.
    signals : sequence
        The known bounded signals ``f_l(t)``: expression strings in ``t`` or callables.

    References
    ----------
    Eqs. (2)-(3), (10): ``ubar`` enters ``mu``, the ``dbar_l`` enter ``nu`` (eq. 33).
    """

    kind: ClassVar[str] = "stuck"
    mode: ClassVar[int] = 2
    unchecked: ClassVar[tuple[str, ...]] = ("amplitudes", "signals")  # (a number; callables)

    value: Annotated[Finite, Field(description="ubar")] = 0.0
    amplitudes: Annotated[tuple[float, ...], Field(description="dbar_l")] = ()
    signals: Annotated[tuple[Expr, ...], Field(description="f_l(t): expressions in t")] = ()
    _signal_fn: SymbolicFunction | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        try:  # (unchecked: one number is accepted for one signal)
            amps = tuple(float(a) for a in np.atleast_1d(np.asarray(self.amplitudes, dtype=float)))
        except (TypeError, ValueError):
            got = self.amplitudes
            raise ConfigError("fault.amplitudes", f"expected numbers, got {got!r}") from None
        sigs = (
            tuple(self.signals)
            if isinstance(self.signals, Sequence) and not isinstance(self.signals, str)
            else (self.signals,)
        )
        if len(amps) != len(sigs):
            raise ConfigError("fault.amplitudes", f"{len(amps)} amplitudes for {len(sigs)} signals")
        if not all(np.isfinite(amps)):
            raise ConfigError("fault.amplitudes", "must be finite")
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "signals", sigs)
        fn = SymbolicFunction(list(sigs), (len(sigs), 1), ("t",), "fault.signals") if sigs else None
        if fn is not None:
            fn(ca.SX.sym("t"))  # parse now: bad input fails before any work
            t0 = float(self.onset)
            fn.check_finite({"t": np.linspace(t0, t0 + 100.0, 401)}, f"t in [{t0:g}, {t0 + 100:g}]")
        object.__setattr__(self, "_signal_fn", fn)

    def basis(self, t: Any) -> ca.SX:
        """The known signals ``f_l(t)`` as a column."""
        if self._signal_fn is None:
            return ca.SX.zeros(0, 1)
        return self._signal_fn(t)

    def values(self) -> tuple[float, ...]:
        return (float(self.value), *self.amplitudes)

    def output(self, t: Any, v: Any, p: Any) -> Any:
        h = len(self.amplitudes)
        return p[0] + (ca.dot(p[1 : 1 + h], self.basis(t)) if h else 0.0)

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=0.0, offset=float(self.value), amplitudes=self.amplitudes)

    def to_config(self) -> dict[str, Any]:
        out = super().to_config()
        out["signals"] = self._signal_fn.to_config() if self._signal_fn is not None else []
        return out
