"""Nussbaum-type gain functions, eq. (5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal, get_args

import casadi as ca
import numpy as np

from .._fields import CONFIG, check_fields

__all__ = ["Nussbaum"]


def _lib(k: Any) -> Any:
    return ca if isinstance(k, (ca.SX, ca.MX, ca.DM)) else np


Kind = Literal["k2cos", "k2sin", "exp_cos"]
"""The Nussbaum functions of :class:`Nussbaum`."""


@dataclass(frozen=True)
class Nussbaum:
    """A smooth Nussbaum-type function ``N(k)`` and its antiderivative.

    Both ``limsup (1/s) int_0^s N = +inf`` and ``liminf (1/s) int_0^s N = -inf``
    hold (eq. 5), which lets one adaptive gain handle an unknown control sign.

    Parameters
    ----------
    kind : {"k2cos", "k2sin", "exp_cos"}
        ``k^2 cos k`` (the paper's choice, even), ``k^2 sin k``, or
        ``exp(k^2/2) cos(pi k / 2)``.

    References
    ----------
    Eq. (5) and Lemma 4; step 1 of sect. 3.3, eq. (35).
    """

    __pydantic_config__ = CONFIG
    kind: Kind = "k2cos"
    KINDS: ClassVar[tuple[str, ...]] = get_args(Kind)

    def __post_init__(self) -> None:
        check_fields(self, "nussbaum")

    def __call__(self, k: Any) -> Any:
        m = _lib(k)
        if self.kind == "k2cos":
            return k**2 * m.cos(k)
        if self.kind == "k2sin":
            return k**2 * m.sin(k)
        return m.exp(k**2 / 2) * m.cos(m.pi * k / 2)

    def antiderivative(self, k: Any) -> Any:
        """``int_0^k N(s) ds`` in closed form (k2cos, k2sin) or by quadrature (exp_cos)."""
        if self.kind == "k2cos":
            m = _lib(k)
            return k**2 * m.sin(k) + 2 * k * m.cos(k) - 2 * m.sin(k)
        if self.kind == "k2sin":
            m = _lib(k)
            return -(k**2) * m.cos(k) + 2 * k * m.sin(k) + 2 * m.cos(k) - 2
        from scipy.integrate import quad

        ks = np.atleast_1d(np.asarray(k, dtype=float))
        out = np.array([quad(self.__call__, 0.0, float(v), limit=200)[0] for v in ks])
        return out if np.ndim(k) else float(out[0])
