"""A PID baseline on the measured output, with a filtered derivative and anti-windup.

The textbook industrial controller (Astrom and Hagglund 2006, ch. 3): proportional,
integral and filtered-derivative action on ``e = y_r - y``, an output limit ``u_max``, and
back-calculation anti-windup (the integral is driven back by the difference between the
limited and the unlimited output, with the tracking time constant ``t_track``). It knows
nothing of the plant but the sign of the control direction and the known input
nonlinearities ``beta_k(y)`` (each actuator gets ``v_k = u*/beta_k(y)``, as in ARFTC).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, final

import casadi as ca
import numpy as np

from .._fields import CONFIG, NonNegative, Positive, Sign, check_fields, config_of
from ..core.layout import StateLayout
from ..core.parameters import RuntimeParameters
from ..plant import KnownModel
from .base import ControllerExpressions, register_controller
from .output_feedback import OutputFeedback

__all__ = ["PID", "PIDParameters"]


@dataclass(frozen=True)
class PIDParameters:
    """Design constants of the PID baseline (every one a runtime parameter but ``sign``'s use).

    Parameters
    ----------
    kp, ki, kd : float
        ``>= 0``, proportional, integral and derivative gains.
    t_filter : float
        ``> 0``, time constant of the derivative filter ``kd s / (t_filter s + 1)``.
    u_max : float
        ``> 0``, the output limit: ``u* = sat(v, u_max)``.
    t_track : float
        ``> 0``, the back-calculation tracking time constant (smaller: stronger anti-windup).
    sign : {+1, -1}
        The KNOWN sign of the control direction (of ``kappa_m``).
    """

    __pydantic_config__ = CONFIG
    kp: NonNegative = 200.0  # defaults: picked by hand for the paper's example (docs/baselines.md)
    ki: NonNegative = 100.0
    kd: NonNegative = 50.0
    t_filter: Positive = 0.01
    u_max: Positive = 5000.0
    t_track: Positive = 0.1
    sign: Sign = 1

    def __post_init__(self) -> None:
        check_fields(self, "controller")

    def to_config(self) -> dict[str, Any]:
        return config_of(self)


@final
@register_controller
@dataclass(frozen=True, eq=False)
class PID(OutputFeedback):
    """PID with a filtered derivative, an output limit and back-calculation anti-windup.

    With ``e = y_r - y`` and the state blocks ``integral`` (``I``, the integral term) and
    ``d_filter`` (``w``)::

        w' = (e - w) / t_filter                    D = kd (e - w) / t_filter
        v  = kp e + I + D                          u* = sign * sat(v, u_max)
        I' = ki e + (sat(v, u_max) - v) / t_track  (back-calculation)

    so ``D`` is ``kd s / (t_filter s + 1)`` applied to ``e``, and while the output is limited
    the integral term tends to ``u_max - kp e - D + ki t_track e`` instead of growing.
    Each actuator gets ``v_k = u* / beta_k(y)``.

    Parameters
    ----------
    model : KnownModel
        Only ``rho``, ``q`` and ``beta(y)`` are used.
    params : PIDParameters

    References
    ----------
    Astrom and Hagglund, Advanced PID Control (ISA, 2006), sects. 3.3 (derivative filter)
    and 3.5 (back-calculation anti-windup).
    """

    name: ClassVar[str] = "PID"

    params_type: ClassVar[type] = PIDParameters

    model: KnownModel
    params: PIDParameters = field(default_factory=PIDParameters)

    def layout(self) -> StateLayout:
        return StateLayout((("integral", (1, 1)), ("d_filter", (1, 1))))

    def logged_blocks(self) -> tuple[str, ...]:
        return ("integral",)

    @cached_property
    def _expr(self) -> ControllerExpressions:
        prm, T = self.params, self._term
        ps = RuntimeParameters("controller")
        kp, ki, kd = (ps.scalar(k, getattr(prm, k)) for k in ("kp", "ki", "kd"))
        tf, umax, tt = (ps.scalar(k, getattr(prm, k)) for k in ("t_filter", "u_max", "t_track"))
        sign = ps.scalar("sign", prm.sign)
        lay = self.layout()
        s = lay.symbols()
        t, y = ca.SX.sym("t"), ca.SX.sym("y")
        yr = ca.SX.sym("yr", self.rho + 1)
        e = yr[0] - y
        integral, w = s["integral"], s["d_filter"]
        deriv = (e - w) / tf  # the filtered derivative of e
        v = T("u.p", kp * e) + T("u.i", integral) + T("u.d", kd * deriv)
        v_sat = ca.fmin(ca.fmax(v, -umax), umax)
        u_star = T("u.sign", sign) * v_sat
        rates = {
            "integral": T("integral.e", ki * e) + T("integral.windup", (v_sat - v) / tt),
            "d_filter": deriv,
        }
        beta = self.model.lifted(ps).beta(y)  # its named coefficients: runtime too
        return ControllerExpressions(
            t=t,
            y=y,
            yr=yr,
            state=s,
            state_flat=lay.flatten(s),
            derivative=lay.flatten(rates),
            u_star=u_star,
            commands=ca.vertcat(*[u_star / beta[k] for k in range(self.q)]),
            signals={
                "u_star": u_star,
                "z": ca.vertcat(-e, -deriv),  # z_1 = y - y_r and its filtered rate
                "u_unlimited": sign * v,
            },
            params=ps.symbols,
            param_values=ps.values,
            param_names=ps.names,
        )

    def expressions(self) -> ControllerExpressions:
        return self._expr

    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """Zero integral; the derivative filter at rest on ``e(0)`` (no derivative kick)."""
        e0 = float(np.asarray(yr0, dtype=float).ravel()[0]) - float(y0)
        return np.array([0.0, e0])

    def to_config(self) -> dict[str, Any]:
        return {"type": self.name, **self.params.to_config()}
