"""An intermittent fault: any other fault, in force from ``onset`` to ``end`` only."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, cast

from pydantic import Field, TypeAdapter, ValidationError

from .._fields import Finite, number
from .._fields import reason as refusal
from .._validation import ConfigError
from .base import FAULT_TYPES, ActuatorEffect, ActuatorFault, register_fault

__all__ = ["Intermittent"]

_NOT_WRAPPED = ("healthy", "intermittent")


@register_fault
@dataclass(frozen=True)
class Intermittent(ActuatorFault):
    """A fault in force on ``[onset, end)`` only; then the actuator is back to what it was.

    Parameters
    ----------
    end : float
        When the fault stops (``> onset``); an integration breakpoint like the onset.
    fault : dict or ActuatorFault
        The fault while in force: a table ``{type = "stuck", value = 3.0, ...}`` of any
        registered type but ``healthy`` and ``intermittent`` (its actuator and onset are
        this fault's), or a fault object (its actuator and onset are replaced).

    Notes
    -----
    After ``end`` the schedule's rule applies again without it: the latest-onset fault
    still in force on the actuator (an earlier one it covered, or a later one, e.g. a
    ``stuck`` at ``onset = end``), else the healthy actuator. Its effect on theta is the
    wrapped fault's while in force and nothing after; so it is in the paper's class exactly
    when the wrapped fault is, with theta jumping at ``onset`` and ``end`` (finitely many
    jumps, as with a repair by ``healthy``): the theorem's bounds hold on each interval
    between jumps. The wrapped fault's numeric fields stay runtime parameters.

    References
    ----------
    Eqs. (2)-(4), (10), (33).
    """

    kind: ClassVar[str] = "intermittent"
    unchecked: ClassVar[tuple[str, ...]] = ("fault",)  # (a table, or the built fault)

    end: Annotated[Finite, Field(description="the fault ends (> onset)")] = 0.0
    fault: Annotated[
        dict[str, Any],
        Field(description="the fault while in force: a table with its type and fields"),
    ] = dataclasses.field(default_factory=lambda: {"type": "float"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.end <= self.onset:
            raise ConfigError(
                "fault.end",
                f"must be finite and > onset = {number(self.onset)}, got {number(self.end)}",
            )
        object.__setattr__(self, "fault", self._inner(self.fault))
        self.check_class()

    @property
    def _wrapped(self) -> ActuatorFault:
        """The wrapped fault: ``fault`` is a table in a file and the fault object once built."""
        return cast(ActuatorFault, self.fault)

    def _inner(self, spec: Any) -> ActuatorFault:
        kind: str | None
        where: dict[str, Any] = {"actuator": self.actuator, "onset": self.onset}
        if isinstance(spec, ActuatorFault):
            kind = spec.kind
        elif isinstance(spec, Mapping):
            kind = spec.get("type")
        else:
            raise ConfigError("fault.fault", f"expected a table with a type, got {spec!r}")
        allowed = sorted(k for k in FAULT_TYPES if k not in _NOT_WRAPPED)
        if kind in _NOT_WRAPPED:
            raise ConfigError(
                "fault.fault.type", f"{kind!r} cannot be wrapped (an end time is given here)"
            )
        if kind not in FAULT_TYPES:
            raise ConfigError(
                "fault.fault.type",
                f"unknown fault type {kind!r}; choose one of {', '.join(allowed)}",
            )
        if isinstance(spec, ActuatorFault):
            return dataclasses.replace(spec, **where)
        for key in ("actuator", "onset"):
            if key in spec:
                raise ConfigError(
                    f"fault.fault.{key}", "not allowed here: it is the intermittent fault's own"
                )
        args = {k: v for k, v in spec.items() if k != "type"}
        args.setdefault("outside_class", self.outside_class)
        try:  # the type's own field annotations check the table, as in a file
            return TypeAdapter(FAULT_TYPES[kind]).validate_python(where | args)
        except ValidationError as exc:
            err = exc.errors()[0]
            cause = (err.get("ctx") or {}).get("error")
            if isinstance(cause, ConfigError):
                field, reason = cause.field.removeprefix("fault."), cause.reason
            else:
                field, reason = ".".join(map(str, err["loc"])), refusal(err)  # a file's words
                if err["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
                    reason = f"unknown key for type {kind!r}"
            # the wrapper's own flag governs the wrapped fault's class
            path = "fault.outside_class" if field == "outside_class" else f"fault.fault.{field}"
            raise ConfigError(path.rstrip("."), reason) from None

    @property
    def mode(self) -> int:  # type: ignore[override]
        """The wrapped fault's code in ``fault_mode``."""
        return self._wrapped.mode

    def class_violation(self) -> str | None:
        reason = self._wrapped.class_violation()
        return None if reason is None else f"the wrapped {self._wrapped.kind}: {reason}"

    def end_time(self) -> float:
        return float(self.end)

    def times(self) -> tuple[float, ...]:
        return tuple(sorted({*self._wrapped.times(), float(self.end)}))

    def values(self) -> tuple[float, ...]:
        return self._wrapped.values()

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return self._wrapped.output(t, v, p)

    def effect_at(self, t: float) -> ActuatorEffect:
        return self._wrapped.effect_at(t)

    def effect(self) -> ActuatorEffect:
        return self._wrapped.effect()

    def to_config(self) -> dict[str, Any]:
        out = super().to_config()
        inner = self._wrapped.to_config()
        for k in ("actuator", "onset", "outside_class"):
            inner.pop(k, None)
        out["fault"] = inner
        return out
