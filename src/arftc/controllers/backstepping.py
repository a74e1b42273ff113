"""Automatic differentiation for backstepping: the known part of ``alpha_{i-1}'``.

Every stabilising function is defined once, as a CasADi expression of the
controller state, ``y`` and ``y_r, ..., y_r^(i-1)``; its partial derivatives
come from CasADi's AD, so any relative degree works.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca

__all__ = ["assert_independent", "known_rate", "partial"]


def partial(expr: ca.SX, sym: ca.SX) -> ca.SX:
    """``d expr / d sym`` as a row (1 x numel(sym)) for a scalar ``expr``."""
    return ca.jacobian(expr, ca.vec(sym))


def known_rate(
    alpha: ca.SX,
    state: Mapping[str, ca.SX],
    rates: Mapping[str, Any],
    yr: ca.SX,
    t: ca.SX,
) -> ca.SX:
    """``sum_j (d alpha / d s_j) s_j' + sum_j (d alpha / d y_r^(j)) y_r^(j+1) + d alpha / d t``.

    The part of ``alpha'`` the controller can compute: everything except the
    ``(d alpha / d y) y'`` term, whose ``y'`` holds unknowns. ``rates`` gives
    the derivative to use for each state block (tuning functions for the
    estimates).

    References
    ----------
    Eq. (42) (``beta_i``); reading guide sect. 7.
    """
    out = ca.SX(0.0)
    for name, sym in state.items():
        rate = rates[name]
        out += ca.mtimes(partial(alpha, sym), ca.vec(rate))
    nyr = yr.numel()
    if nyr > 1:
        out += ca.mtimes(partial(alpha, yr[: nyr - 1]), yr[1:])
    out += partial(alpha, t)
    return out


def assert_independent(expr: ca.SX, syms: list[ca.SX], what: str) -> None:
    """Raise if ``expr`` depends on any of ``syms`` (structural check, done at build time)."""
    for s in syms:
        if ca.depends_on(expr, s):
            raise RuntimeError(f"backstepping structure violated: {what} depends on {s}")
