"""The fault protocol: a fault wraps one actuator from its onset on, and a registry of types.

A fault type is one class in one file: it declares its parameters (dataclass fields,
with their ranges as ``pydantic.Field`` annotations), its symbolic output given the
command and the time, and its effect on the unknown-parameter vector theta of
eq. (33). Register it with :func:`register_fault`; the schedule, the configuration
files and the logs use only this protocol.

A fault the paper's theorem does not cover (its :meth:`ActuatorFault.class_violation`
gives the reason) is refused unless built with ``outside_class=True``; the schedule
applies the same rule to Assumption 1 (at most q - 1 actuators lost at once).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

from pydantic import ConfigDict, Field

from .._fields import Flag, Index, NonNegative, check_fields, config_of
from .._validation import ConfigError
from ..core.registry import registrar

__all__ = ["FAULT_TYPES", "ActuatorEffect", "ActuatorFault", "register_fault"]


@dataclass(frozen=True)
class ActuatorEffect:
    """What a fault does to ``b_k beta_k u_k`` in eq. (10), for the true theta of eq. (33).

    ``u_k = gain v_k + offset + sum_l amplitudes_l f_l(t)`` with ``v_k = u*/beta_k``:
    ``gain`` enters ``kappa``, ``offset`` enters ``mu`` and ``amplitudes`` enter ``nu``.
    """

    gain: float = 1.0
    offset: float = 0.0
    amplitudes: tuple[float, ...] = ()

    @property
    def removes_actuator(self) -> bool:
        """The command no longer reaches the plant (a stuck actuator)."""
        return self.gain == 0.0


@dataclass(frozen=True)
class ActuatorFault(abc.ABC):
    """A failure of ``actuator`` (0-based) from time ``onset`` on.

    Subclasses set ``kind`` (the ``type`` of configuration files and the registry key)
    and ``mode`` (the code logged in ``fault_mode``), and define :meth:`values`,
    :meth:`output` and :meth:`effect`.
    """

    kind: ClassVar[str]
    mode: ClassVar[int]
    __pydantic_config__ = ConfigDict(extra="forbid", arbitrary_types_allowed=True)

    unchecked: ClassVar[tuple[str, ...]] = ()
    """Fields Python may give as what no file holds (a callable, a built fault): the type
    checks them itself; every other field is checked against its annotation."""
    actuator: Annotated[Index, Field(description="actuator index (0-based in code)")]
    onset: Annotated[NonNegative, Field(description="failure time")]
    # keyword-only: it follows every type's own fields, positional construction unchanged
    outside_class: Annotated[
        Flag,
        Field(
            description="accept a fault (or a schedule) outside the paper's class: "
            "the theorem does not cover the run",
        ),
    ] = field(default=False, kw_only=True)

    def __post_init__(self) -> None:
        check_fields(self, "fault", skip=self.unchecked)

    def check_class(self) -> None:
        """Refuse a fault outside the paper's class unless ``outside_class`` is set.

        Types that can leave the class call it at the end of their ``__post_init__``
        (after their own fields are validated); the schedule calls it again.
        """
        reason = self.class_violation()
        if reason is not None and not self.outside_class:
            raise ConfigError(
                "fault.outside_class",
                f"{reason}; the paper's theorem does not cover this fault: set "
                "outside_class = true to run it anyway",
            )

    def class_violation(self) -> str | None:
        """Why this fault lies outside the paper's class (eqs. 2-4, 10), or None if inside."""
        return None

    def end_time(self) -> float:
        """When the fault stops being in force (``inf``: never; a later fault may still replace it)."""
        return math.inf

    def times(self) -> tuple[float, ...]:
        """The fault's integration breakpoints: its onset, its end, and any kink of its output."""
        end = self.end_time()
        return (float(self.onset),) + ((float(end),) if math.isfinite(end) else ())

    def effect_at(self, t: float) -> ActuatorEffect:
        """Its contribution to theta at time ``t`` (a time-varying fault's theta moves)."""
        return self.effect()

    def values(self) -> tuple[float, ...]:
        """The fault's runtime parameters (entries of ``P``, changeable without a rebuild)."""
        return ()

    @abc.abstractmethod
    def output(self, t: Any, v: Any, p: Any) -> Any:
        """Actuator output for command ``v`` at time ``t``, with ``p`` the symbols of :meth:`values`."""

    @abc.abstractmethod
    def effect(self) -> ActuatorEffect:
        """Its contribution to theta (eq. 33) while in force."""

    def to_config(self) -> dict[str, Any]:
        """``{"type": kind, <every public field>}`` (actuator 0-based)."""
        return {"type": self.kind, **config_of(self)}


FAULT_TYPES: dict[str, type[ActuatorFault]] = {}
"""Registered fault types by ``kind``."""


_register = registrar(FAULT_TYPES, "kind", "fault")


def register_fault(cls: type[ActuatorFault]) -> type[ActuatorFault]:
    """Class decorator: add a fault type to :data:`FAULT_TYPES` under its ``kind``.

    Raises
    ------
    TypeError
        Without its own ``kind``, or without an integer ``mode`` that no registered type
        has (its code in ``fault_mode``; or a property: each fault's own), or with a
        ``kind`` already registered.
    """
    mode = getattr(cls, "mode", None)
    if isinstance(mode, property):  # each fault's own (an intermittent's: its fault's)
        return _register(cls)
    if not isinstance(mode, int) or isinstance(mode, bool):
        raise TypeError(f"{cls.__name__} needs a class attribute mode: ClassVar[int] (its code)")
    same = [k for k, c in FAULT_TYPES.items() if c.mode == mode and c is not cls]
    if same:
        raise TypeError(f"{cls.__name__}: mode {mode} is that of fault type {same[0]!r}")
    return _register(cls)
