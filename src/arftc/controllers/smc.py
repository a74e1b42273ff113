"""A sliding-mode baseline with a boundary layer, on the output and its filtered derivatives.

The classic robust fault-tolerant baseline (Slotine and Li 1991, ch. 7; Edwards and
Spurgeon 1998): a sliding variable ``s`` of relative degree one built from the tracking
error ``e = y - y_r`` and its first ``rho - 1`` derivatives, and a discontinuous law
smoothed inside a boundary layer of width ``phi``. The plant is unknown: the derivatives
come from a linear state-variable filter ``1/(t_filter p + 1)^(rho-1)`` of ``e`` (no model,
no observer), and the only plant knowledge used is the sign of the control direction and
the known ``beta_k(y)`` (each actuator gets ``v_k = u*/beta_k(y)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from math import comb
from typing import Any, ClassVar, Literal, final

import casadi as ca
import numpy as np

from .._fields import CONFIG, NonNegative, Positive, Sign, check_fields, config_of
from ..core.layout import StateLayout
from ..core.parameters import RuntimeParameters
from ..plant import KnownModel
from .base import ControllerExpressions, register_controller
from .output_feedback import OutputFeedback

__all__ = ["SMC", "SMCParameters"]


@dataclass(frozen=True)
class SMCParameters:
    """Design constants of the sliding-mode baseline (runtime parameters; ``layer`` is a law).

    Parameters
    ----------
    lam : float
        ``> 0``, the sliding surface ``s = (p + lam)^(rho-1) e``.
    k : float
        ``>= 0``, the switching gain (reaching rate: ``s s' <= -(|b| k - G) |s|``).
    k_s : float
        ``>= 0``, a linear gain on ``s`` added to the switching term.
    phi : float
        ``> 0``, the boundary-layer width.
    t_filter : float
        ``> 0``, time constant of the derivative filter.
    layer : {"sat", "tanh"}
        ``sat(s/phi)`` or ``tanh(s/phi)`` inside the layer.
    sign : {+1, -1}
        The KNOWN sign of the control direction.
    """

    __pydantic_config__ = CONFIG
    lam: Positive = 2.0
    k: NonNegative = 100.0  # defaults: picked by hand for the paper's example (docs/baselines.md)
    k_s: NonNegative = 20.0
    phi: Positive = 0.1
    t_filter: Positive = 0.02
    layer: Literal["sat", "tanh"] = "sat"
    sign: Sign = 1

    def __post_init__(self) -> None:
        check_fields(self, "controller")

    def to_config(self) -> dict[str, Any]:
        return config_of(self)


@final
@register_controller
@dataclass(frozen=True, eq=False)
class SMC(OutputFeedback):
    """Boundary-layer sliding-mode control on filtered output derivatives, any ``rho``.

    With ``r = rho - 1``, ``e = y - y_r`` and the filter state ``w`` (``r`` entries)::

        w_j' = w_{j+1} (j < r),   w_r' = (e - sum_{j<r} C(r,j) T^j w_{j+1}) / T^r
        ehat^(0) = e,   ehat^(j) = w_{j+1} (0 < j < r),   ehat^(r) = w_r'
        s  = sum_{j=0..r} C(r,j) lam^(r-j) ehat^(j)         (s = ehat' + lam e for rho = 2)
        u* = -sign (k_s s + k sat(s / phi))

    ``w_1`` is ``e`` through ``1/(T p + 1)^r`` (``T = t_filter``), ``w_{j+1}`` its derivatives.

    Parameters
    ----------
    model : KnownModel
        Only ``rho``, ``q`` and ``beta(y)`` are used.
    params : SMCParameters

    References
    ----------
    Slotine and Li, Applied Nonlinear Control (1991), sects. 7.1-7.2 (sliding surface,
    reaching condition, boundary layer); Edwards and Spurgeon, Sliding Mode Control (1998).
    """

    name: ClassVar[str] = "SMC"

    params_type: ClassVar[type] = SMCParameters

    model: KnownModel
    params: SMCParameters = field(default_factory=SMCParameters)

    def layout(self) -> StateLayout:
        return StateLayout((("d_filter", (self.rho - 1, 1)),))

    @cached_property
    def _expr(self) -> ControllerExpressions:
        prm, T_ = self.params, self._term
        ps = RuntimeParameters("controller")
        lam, k, ks, phi, tf = (
            ps.scalar(n, getattr(prm, n)) for n in ("lam", "k", "k_s", "phi", "t_filter")
        )
        sign = ps.scalar("sign", prm.sign)
        r = self.rho - 1
        lay = self.layout()
        s = lay.symbols()
        t, y = ca.SX.sym("t"), ca.SX.sym("y")
        yr = ca.SX.sym("yr", self.rho + 1)
        e = y - yr[0]
        w = s["d_filter"]
        top = (e - sum(comb(r, j) * tf**j * w[j] for j in range(r))) / tf**r
        wdot = ca.vertcat(*[w[j + 1] for j in range(r - 1)], top)
        ehat = [e, *[w[j] for j in range(1, r)], top]  # e and its filtered derivatives
        sigma = sum(T_(f"s.e{j}", comb(r, j) * lam ** (r - j) * ehat[j]) for j in range(r + 1))
        ratio = sigma / phi
        sw = ca.tanh(ratio) if prm.layer == "tanh" else ca.fmin(ca.fmax(ratio, -1.0), 1.0)
        u_star = -T_("u.sign", sign) * (T_("u.linear", ks * sigma) + T_("u.switching", k * sw))
        beta = self.model.lifted(ps).beta(y)  # its named coefficients: runtime too
        return ControllerExpressions(
            t=t,
            y=y,
            yr=yr,
            state=s,
            state_flat=lay.flatten(s),
            derivative=lay.flatten({"d_filter": wdot}),
            u_star=u_star,
            commands=ca.vertcat(*[u_star / beta[i] for i in range(self.q)]),
            signals={
                "u_star": u_star,
                "z": ca.vertcat(e, ehat[1]),  # z_1 = y - y_r and its filtered rate
                "s": sigma,
            },
            params=ps.symbols,
            param_values=ps.values,
            param_names=ps.names,
        )

    def expressions(self) -> ControllerExpressions:
        return self._expr

    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """The filter at rest on ``e(0)``: ``w_1 = e(0)``, its derivatives zero."""
        w = np.zeros(self.rho - 1)
        w[0] = float(y0) - float(np.asarray(yr0, dtype=float).ravel()[0])
        return w

    def to_config(self) -> dict[str, Any]:
        return {"type": self.name, **self.params.to_config()}
