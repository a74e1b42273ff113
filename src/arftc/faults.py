"""Actuator failures, eqs. (2)-(4) and (10), and the schedule that holds them.

A fault wraps an actuator; it never changes the plant. Each has its own onset
time; onsets are integration breakpoints (the closed loop is integrated
piecewise between them), never a test on ``t`` inside the right-hand side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ._functions import SymbolicFunction
from ._validation import ConfigError

__all__ = [
    "ActuatorFault",
    "FaultSchedule",
    "Healthy",
    "LossOfEffectiveness",
    "StuckActuator",
]


@dataclass(frozen=True)
class ActuatorFault:
    """Base class: a failure of ``actuator`` (0-based) from time ``onset`` on."""

    actuator: int
    onset: float

    def __post_init__(self) -> None:
        if isinstance(self.actuator, bool) or not isinstance(self.actuator, (int, np.integer)):
            raise ConfigError("fault.actuator", f"must be an integer index, got {self.actuator!r}")
        if self.actuator < 0:
            raise ConfigError("fault.actuator", "must be >= 0")
        if not np.isfinite(self.onset) or self.onset < 0:
            raise ConfigError("fault.onset", "must be finite and >= 0")

    def to_config(self) -> dict[str, Any]:
        return {"type": type(self).__name__, "actuator": self.actuator, "onset": self.onset}


@dataclass(frozen=True)
class Healthy(ActuatorFault):
    """Healthy actuator, ``u_k = v_k`` (useful to end a fault: repair at ``onset``)."""


@dataclass(frozen=True)
class LossOfEffectiveness(ActuatorFault):
    """Loss of effectiveness, ``u_k = eta v_k`` with ``eta in [eta_min, 1]`` (eq. 4)."""

    eta: float = 1.0
    eta_min: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (0.0 <= self.eta_min <= 1.0):
            raise ConfigError("fault.eta_min", "must lie in [0, 1]")
        if not (self.eta_min <= self.eta <= 1.0) or self.eta == 0.0:
            raise ConfigError(
                "fault.eta", f"must lie in [eta_min, 1] = [{self.eta_min}, 1] and be > 0"
            )

    def to_config(self) -> dict[str, Any]:
        return {**super().to_config(), "eta": self.eta, "eta_min": self.eta_min}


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
    """

    value: float = 0.0
    amplitudes: tuple[float, ...] = ()
    signals: tuple[Any, ...] = ()
    _signal_fn: SymbolicFunction | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not np.isfinite(self.value):
            raise ConfigError("fault.value", "must be finite")
        amps = tuple(float(a) for a in np.atleast_1d(np.asarray(self.amplitudes, dtype=float)))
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
        object.__setattr__(self, "_signal_fn", fn)

    def basis(self, t: Any) -> ca.SX:
        """The known signals ``f_l(t)`` as a column."""
        if self._signal_fn is None:
            return ca.SX.zeros(0, 1)
        return self._signal_fn(t)

    def to_config(self) -> dict[str, Any]:
        sig = self._signal_fn.to_config() if self._signal_fn is not None else []
        return {
            **super().to_config(),
            "value": self.value,
            "amplitudes": list(self.amplitudes),
            "signals": sig,
        }


@dataclass(frozen=True)
class FaultSchedule:
    """All actuator failures of one run.

    Several faults may hit one actuator (e.g. loss of effectiveness, then stuck);
    the latest onset wins. The schedule turns into piecewise-constant
    parameters of the closed-loop right-hand side, one set per interval between
    breakpoints.

    Parameters
    ----------
    faults : sequence of ActuatorFault
    q : int
        Number of actuators (faults on non-existent actuators are refused).
    """

    faults: tuple[ActuatorFault, ...]
    q: int

    def __post_init__(self) -> None:
        faults = tuple(self.faults)
        for j, f in enumerate(faults):
            if not isinstance(f, ActuatorFault):
                raise ConfigError(f"faults[{j}]", f"not an actuator fault: {f!r}")
            if f.actuator >= self.q:
                raise ConfigError(
                    f"faults[{j}].actuator",
                    f"actuator {f.actuator} does not exist (q = {self.q}, 0-based)",
                )
        seen = {(f.actuator, f.onset) for f in faults}
        if len(seen) != len(faults):
            raise ConfigError("faults", "two faults on one actuator at the same onset")
        object.__setattr__(self, "faults", tuple(sorted(faults, key=lambda f: f.onset)))
        # Assumption 1: at most q - 1 actuators stuck at the same time.
        for t in self.breakpoints(np.inf) + [0.0]:
            stuck = [k for k, f in self.active(t).items() if isinstance(f, StuckActuator)]
            if len(stuck) > self.q - 1:
                raise ConfigError(
                    "faults",
                    f"{len(stuck)} actuators stuck at t = {t:g} but at most q - 1 = {self.q - 1} "
                    "may be (Assumption 1)",
                )

    @property
    def stuck_faults(self) -> tuple[StuckActuator, ...]:
        return tuple(f for f in self.faults if isinstance(f, StuckActuator))

    def breakpoints(self, t_final: float, t0: float = 0.0) -> list[float]:
        """Distinct onset times strictly inside ``(t0, t_final)``."""
        return sorted({f.onset for f in self.faults if t0 < f.onset < t_final})

    def active(self, t: float) -> dict[int, ActuatorFault]:
        """The fault in force on each actuator at time ``t`` (onset <= t)."""
        out: dict[int, ActuatorFault] = {}
        for f in self.faults:
            if f.onset <= t:
                out[f.actuator] = f
        return {k: f for k, f in out.items() if not isinstance(f, Healthy)}

    # -- parameterisation of the right-hand side --------------------------------------
    @property
    def n_params(self) -> int:
        return self.q + sum(2 + len(f.amplitudes) for f in self.stuck_faults)

    def parameters(self, t: float) -> np.ndarray:
        """Numeric parameter vector in force at time ``t``.

        Layout: ``eta_1..eta_q`` then, per stuck fault, ``(active, ubar, dbar_1..dbar_h)``.
        """
        act = self.active(t)
        eta = np.ones(self.q)
        for k, f in act.items():
            if isinstance(f, LossOfEffectiveness):
                eta[k] = f.eta
        parts = [eta]
        for f in self.stuck_faults:
            on = 1.0 if act.get(f.actuator) is f else 0.0
            parts.append(np.array([on, f.value, *f.amplitudes]))
        return np.concatenate(parts)

    def mode_flags(self, t: float) -> np.ndarray:
        """Per actuator: 0 healthy, 1 loss of effectiveness, 2 stuck."""
        flags = np.zeros(self.q)
        for k, f in self.active(t).items():
            flags[k] = 2.0 if isinstance(f, StuckActuator) else 1.0
        return flags

    def actuator_outputs(self, t: Any, v: Any, p: Any) -> ca.SX:
        """Actual outputs ``u_k`` for commands ``v_k`` under symbolic parameters ``p`` (eq. 10)."""
        q = self.q
        eta = p[:q]
        stuck_on = [ca.SX(0.0)] * q
        stuck_val = [ca.SX(0.0)] * q
        i = q
        for f in self.stuck_faults:
            h = len(f.amplitudes)
            on, ubar, dbar = p[i], p[i + 1], p[i + 2 : i + 2 + h]
            i += 2 + h
            sig = ubar + (ca.dot(dbar, f.basis(t)) if h else 0.0)
            stuck_on[f.actuator] = stuck_on[f.actuator] + on
            stuck_val[f.actuator] = stuck_val[f.actuator] + on * sig
        return ca.vertcat(*[(1 - stuck_on[k]) * eta[k] * v[k] + stuck_val[k] for k in range(q)])

    def to_config(self) -> list[dict[str, Any]]:
        return [f.to_config() for f in self.faults]
