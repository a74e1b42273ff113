"""Switching-sigma leakage, eqs. (28)-(29)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .._fields import CONFIG, NonNegative, Positive, check_fields

__all__ = ["SwitchingSigma"]


@dataclass(frozen=True)
class SwitchingSigma:
    """The switching-sigma modification ``sigma(||thetahat||)``.

    ``sigma = 0`` for ``s <= M``, ``sigma0`` for ``s > 2M`` and in between
    either the linear ramp ``sigma0 (s/M - 1)`` (``smooth=False``, eq. 28) or
    the C^1 blend ``sigma0 (3 r^2 - 2 r^3)``, ``r = (s - M)/M`` (``smooth=True``,
    eq. 29), whose derivative is continuous at ``M`` and ``2M``. The C^1 form is
    the default because the stabilising functions are differentiated.

    Parameters
    ----------
    sigma0 : float
        Leakage level (>= 0); 0 switches the leakage off.
    M : float
        Radius ``M_theta`` (> 0) of the parameter set of eq. (27).
    smooth : bool
        C^1 version (eq. 29) if True, the classic switching sigma (eq. 28) if False.

    References
    ----------
    Eqs. (27)-(30); Ioannou's switching sigma.
    """

    __pydantic_config__ = CONFIG
    sigma0: NonNegative = 0.1
    M: Positive = 30.0
    smooth: bool = True

    def __post_init__(self) -> None:
        check_fields(self, "sigma")

    def __call__(self, s: Any) -> Any:
        """sigma as a function of the norm ``s = ||thetahat||``."""
        M, s0 = self.M, self.sigma0
        if isinstance(s, (ca.SX, ca.MX)):
            sym: Any = s  # SX or MX (casadi's stubs type each alone, not their union)
            r = (sym - M) / M
            mid = s0 * (3 * r**2 - 2 * r**3) if self.smooth else s0 * r
            return ca.if_else(sym <= M, 0.0, ca.if_else(sym <= 2 * M, mid, s0))
        s = np.asarray(s, dtype=float)
        r = np.clip((s - M) / M, 0.0, 1.0)
        out = s0 * (3 * r**2 - 2 * r**3) if self.smooth else s0 * r
        return out if out.ndim else float(out)

    def of_vector(self, theta: Any) -> Any:
        """``sigma(||theta||)`` for a CasADi vector, safe to differentiate at ``theta = 0``.

        The norm is taken of ``max(theta^T theta, (M/2)^2)``: below ``M`` sigma is
        zero anyway, and the floor keeps AD of ``sqrt`` away from 0 (no NaN).
        """
        s = ca.sqrt(ca.fmax(ca.dot(theta, theta), (self.M / 2) ** 2))
        return self(s)
