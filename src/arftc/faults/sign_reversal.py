"""A sign reversal, ``u_k = -eta v_k``: the actuator pushes the wrong way (outside the class)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from pydantic import Field

from .._fields import Positive
from .base import ActuatorEffect, ActuatorFault, register_fault

__all__ = ["SignReversal"]


@register_fault
@dataclass(frozen=True)
class SignReversal(ActuatorFault):
    """Sign reversal, ``u_k = -eta v_k`` (a crossed wire, an inverted valve).

    Outside the paper's class: eq. (4) takes ``eta_k`` in ``(0, 1]``, and here the command's
    gain on actuator ``k`` is ``-eta``, so ``kappa_i = sum_k (1 - sigma_k) eta_k b_{i,k}``
    (eq. 33) is entered with ``-eta b_k`` and may change sign at the onset, while the
    Nussbaum argument (eq. 35) is for a sign that is unknown but constant. It is accepted
    only with ``outside_class=True``; results and summaries then say the theorem does not
    cover the run. ``eta`` is a runtime parameter.

    References
    ----------
    Eqs. (4), (10), (33), (35).
    """

    kind: ClassVar[str] = "sign_reversal"
    mode: ClassVar[int] = 8

    eta: Annotated[Positive, Field(le=1, description="size of the reversed gain")] = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_class()

    def class_violation(self) -> str | None:
        return (
            "a sign reversal u = -eta v has a negative gain, outside eq. (4) (eta_k in (0, 1]); "
            "it can flip the sign of kappa (eq. 33) after the onset, and the Nussbaum "
            "argument (eq. 35) covers an unknown but constant sign"
        )

    def values(self) -> tuple[float, ...]:
        return (float(self.eta),)

    def output(self, t: Any, v: Any, p: Any) -> Any:
        return -p[0] * v

    def effect(self) -> ActuatorEffect:
        return ActuatorEffect(gain=-float(self.eta))
