"""The fault schedule: every actuator failure of one run, as piecewise-constant parameters."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .._fields import number
from .._limits import check_limit
from .._validation import ConfigError
from .base import ActuatorEffect, ActuatorFault

__all__ = ["FaultSchedule"]


@dataclass(frozen=True)
class FaultSchedule:
    """All actuator failures of one run.

    Several faults may hit one actuator (e.g. loss of effectiveness, then stuck);
    the latest onset among the faults in force wins (a fault with an end time, such
    as ``intermittent``, is in force on ``[onset, end)``; after it, the fault it
    covered, or the healthy actuator, is back). The schedule only concatenates its faults: each fault
    contributes ``(active, *fault.values())`` to the parameters ``P`` of the
    closed-loop right-hand side, piecewise constant between breakpoints, and
    ``u_k = (1 - sum active) v_k + sum active * fault.output(t, v_k, values)``.

    Parameters
    ----------
    faults : sequence of ActuatorFault
    q : int
        Number of actuators (faults on non-existent actuators are refused).
    """

    faults: tuple[ActuatorFault, ...]
    q: int
    _outside: tuple[str, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.faults, ActuatorFault) or not hasattr(self.faults, "__iter__"):
            got = type(self.faults).__name__
            raise TypeError(f"FaultSchedule: faults must be a sequence of faults, got {got}")
        if isinstance(self.q, bool) or not isinstance(self.q, (int, np.integer)) or self.q < 1:
            raise ConfigError("plant.q", f"must be an integer >= 1, got {self.q!r}")
        faults = tuple(self.faults)
        check_limit("faults", "faults", len(faults), "the number of faults")
        for j, f in enumerate(faults):
            if not isinstance(f, ActuatorFault):
                raise ConfigError(f"faults[{j}]", f"not an actuator fault: {f!r}")
            if f.actuator >= self.q:
                raise ConfigError(
                    f"faults[{j}].actuator",
                    f"actuator {f.actuator} does not exist (q = {self.q}, 0-based)",
                )
        first: dict[tuple[int, float], int] = {}
        for j, f in enumerate(faults):  # name both faults (actuators 1..q, as files count)
            i = first.setdefault((f.actuator, f.onset), j)
            if i != j:
                raise ConfigError(
                    f"faults[{j}]",
                    f"same actuator (u_{f.actuator + 1}) and onset ({number(f.onset)} s) as "
                    f"faults[{i}]: which of them would be in force is not defined",
                )
        outside = []
        for j, f in enumerate(faults):
            try:
                f.check_class()  # a type that forgot to call it is still held to the rule
            except ConfigError as exc:
                raise ConfigError(f"faults[{j}].outside_class", exc.reason) from None
            reason = f.class_violation()
            if reason is not None:
                outside.append(f"faults[{j}] ({f.kind}): {reason}")
        object.__setattr__(self, "faults", tuple(sorted(faults, key=lambda f: f.onset)))
        # Assumption 1: at most q - 1 actuators lost (stuck) at the same time; more only
        # with outside_class = true on one of the faults that remove them.
        index = {id(f): j for j, f in enumerate(faults)}
        for t in self.breakpoints(np.inf) + [0.0]:
            lost = [f for f in self.active(t).values() if f.effect_at(t).removes_actuator]
            if len(lost) <= self.q - 1:
                continue
            names = ", ".join(f"faults[{index[id(f)]}]" for f in lost)
            what = (
                f"{len(lost)} actuators lost at t = {t:g} ({names}) but at most q - 1 = "
                f"{self.q - 1} may be (Assumption 1)"
            )
            if not any(f.outside_class for f in lost):
                raise ConfigError(
                    "faults",
                    f"{what}; the paper's theorem does not cover it: set outside_class = true "
                    f"on one of {names} to run it anyway",
                )
            outside.append(what)
        object.__setattr__(self, "_outside", tuple(dict.fromkeys(outside)))
        object.__setattr__(self, "_index", index)

    @property
    def outside_class(self) -> tuple[str, ...]:
        """Why the paper's theorem does not cover this schedule (empty: it does).

        One line per fault outside the class (``faults[j] (type): reason``, ``j`` as given)
        and per time Assumption 1 is broken; results and summaries repeat them.
        """
        return self._outside

    def index_of(self, fault: ActuatorFault) -> int:
        """The position of ``fault`` in the faults as given (``faults[j]`` of a file), which
        the schedule keeps sorted by onset."""
        return self._index[id(fault)]  # type: ignore[attr-defined]

    def breakpoints(self, t_final: float, t0: float = 0.0) -> list[float]:
        """Distinct fault times (onsets, ends, kinks) strictly inside ``(t0, t_final)``."""
        return sorted({t for f in self.faults for t in f.times() if t0 < t < t_final})

    def change_times(self) -> list[float]:
        """Every time at which the faults in force (or their parameters) may change."""
        return sorted({t for f in self.faults for t in f.times()})

    @property
    def first_onset(self) -> float | None:
        """The earliest onset of a failure (a return to healthy is no onset); None if none."""
        onsets = [f.onset for f in self.faults if f.mode != 0]
        return float(min(onsets)) if onsets else None

    def active(self, t: float) -> dict[int, ActuatorFault]:
        """The fault in force on each actuator at time ``t`` (onset <= t; healthy ones left out)."""
        out: dict[int, ActuatorFault] = {}
        for f in self.faults:
            if f.onset <= t < f.end_time():
                out[f.actuator] = f
        return {k: f for k, f in out.items() if f.mode != 0}

    def effects(self, t: float) -> list[ActuatorEffect]:
        """Per actuator, the effect in force at ``t`` (for the true theta of eq. 33)."""
        act = self.active(t)
        return [act[k].effect_at(t) if k in act else ActuatorEffect() for k in range(self.q)]

    # -- parameterisation of the right-hand side --------------------------------------
    @property
    def n_params(self) -> int:
        return sum(1 + len(f.values()) for f in self.faults)

    def parameters(self, t: float) -> np.ndarray:
        """Numeric parameter vector in force at time ``t``: per fault ``(active, *values)``."""
        act = self.active(t)
        parts = [np.zeros(0)]
        for f in self.faults:
            on = 1.0 if act.get(f.actuator) is f else 0.0
            parts.append(np.array([on, *f.values()]))
        return np.concatenate(parts)

    def mode_flags(self, t: float) -> np.ndarray:
        """Per actuator, the ``mode`` of the fault in force (0 healthy, 1 LOE, 2 stuck, ...)."""
        flags = np.zeros(self.q)
        for k, f in self.active(t).items():
            flags[k] = float(f.mode)
        return flags

    def actuator_outputs(self, t: Any, v: Any, p: Any) -> ca.SX:
        """Actual outputs ``u_k`` for commands ``v_k`` under symbolic parameters ``p`` (eq. 10)."""
        on_sum = [ca.SX(0.0)] * self.q
        faulty = [ca.SX(0.0)] * self.q
        i = 0
        for f in self.faults:
            h = len(f.values())
            on, vals = p[i], p[i + 1 : i + 1 + h]
            i += 1 + h
            k = f.actuator
            on_sum[k] = on_sum[k] + on
            try:
                out = f.output(t, v[k], vals)
            except RuntimeError as exc:  # e.g. p[1] of a fault whose values() give one
                why = str(exc).strip().splitlines()[-1]
                raise ConfigError(
                    f"faults[{self.index_of(f)}]",
                    f"{type(f).__name__}.output failed on p, the symbols of its {h} values() "
                    f"({why})",
                ) from None
            shape = getattr(out, "shape", ())
            if isinstance(out, (int, float)) or tuple(shape) in ((1, 1), (1,), ()):
                out = ca.SX(out) if not isinstance(out, (ca.SX, ca.MX)) else out
            else:  # a vector would be stacked in as an actuator of its own
                raise ConfigError(
                    f"faults[{self.index_of(f)}]",
                    f"{type(f).__name__}.output must give one value, the actuator's output, "
                    f"got a {'x'.join(map(str, shape))} expression",
                )
            faulty[k] = faulty[k] + on * out
        return ca.vertcat(*[(1 - on_sum[k]) * v[k] + faulty[k] for k in range(self.q)])

    def to_config(self) -> list[dict[str, Any]]:
        return [f.to_config() for f in self.faults]
