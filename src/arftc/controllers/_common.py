"""Pieces the ARFTC and RAC controllers share: validation, K-filters, Gamma, initial state."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from math import comb
from typing import Any

import casadi as ca
import numpy as np

from .._validation import ConfigError
from ..blocks.kfilters import KFilters
from ..core.layout import StateLayout
from ..plant import KnownModel
from .backstepping import known_rate, partial
from .base import ControllerExpressions

__all__ = [
    "alpha_rates",
    "build_filters",
    "gamma_diagonal",
    "initial_state",
    "per_step",
    "theta_vector",
]


def per_step(name: str, value: Any, rho: int, positive: bool = True) -> tuple[float, ...]:
    """A per-step design constant (scalar broadcast to ``rho`` steps), validated."""
    arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if arr.size == 1:
        arr = np.full(rho, arr[0])
    if arr.size != rho:
        raise ConfigError(f"controller.{name}", f"expected 1 or rho = {rho} values, got {arr.size}")
    if not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)) or np.any(arr < 0):
        raise ConfigError(
            f"controller.{name}", "must be finite and > 0" if positive else "must be >= 0"
        )
    return tuple(float(v) for v in arr)


def build_filters(model: Any, rbf: Sequence[Any], stuck_basis: Sequence[Any], q: Any) -> KFilters:
    """K-filters for ``model``; default ``q``: coefficients of ``(s + 1)^n`` (eigenvalues at -1)."""
    if not isinstance(model, KnownModel):
        raise ConfigError("controller.model", "must be a KnownModel (use plant.known)")
    n = model.n
    qg = q if q is not None else [comb(n, i) for i in range(1, n + 1)]
    return KFilters(model, tuple(rbf), tuple(stuck_basis), tuple(qg))


def gamma_diagonal(filters: KFilters, params: Any) -> np.ndarray:
    """Diagonal of ``Gamma``: ``params.Gamma`` if given, else the per-block gains.

    ``Gamma``'s entries are finite and >= 0 by their field's type; only the size, which
    depends on the filters, is checked here."""
    p = filters.n_theta
    if params.Gamma is not None:
        G = np.asarray(params.Gamma, dtype=float).ravel()
        if G.size != p:
            raise ConfigError(
                "controller.Gamma", f"expected {p} entries (one per theta entry), got {G.size}"
            )
        return G
    tb = filters.theta_blocks
    return np.concatenate(
        [
            np.full(tb["W"], params.gamma_W),
            np.full(tb["kappa"], params.gamma_kappa),
            np.full(tb["mu"], params.gamma_mu),
            np.full(tb["nu"], params.gamma_nu),
        ]
    )


def theta_vector(filters: KFilters, spec: Any, field_name: str) -> np.ndarray:
    """A theta vector from ``None`` (zeros), a full vector, or a dict of blocks."""
    p = filters.n_theta
    out = np.zeros(p)
    if spec is None:
        return out
    if isinstance(spec, dict):
        sl = filters.theta_slices()
        for key, val in spec.items():  # each block: one value for all, or one per entry
            if key not in sl:
                raise ConfigError(
                    f"{field_name}.{key}", f"unknown theta block; blocks are {list(sl)}"
                )
            v, size = np.asarray(val, dtype=float).ravel(), sl[key].stop - sl[key].start
            if v.size not in (1, size):
                reason = f"expected 1 or {size} values (the size of the {key} block), got {v.size}"
                raise ConfigError(f"{field_name}.{key}", reason)
            out[sl[key]] = v
        return out
    arr = np.asarray(spec, dtype=float).ravel()
    if arr.size != p:
        raise ConfigError(field_name, f"expected {p} entries (the size of theta), got {arr.size}")
    return arr


def alpha_rates(
    alpha: Sequence[ca.SX],
    y: ca.SX,
    state: dict[str, ca.SX],
    rates: dict[str, Any],
    yr: ca.SX,
    t: ca.SX,
) -> tuple[Callable[[ca.SX], ca.SX], ...]:
    """``alpha_i'`` along a given ``y'`` for each non-final alpha (derivative diagnostics)."""

    def make(a: ca.SX) -> Callable[[ca.SX], ca.SX]:
        return lambda ydot: partial(a, y) * ydot + known_rate(a, state, rates, yr, t)

    return tuple(make(a) for a in alpha[:-1])


def initial_state(
    layout: StateLayout,
    values: dict[str, Any],
    expr: ControllerExpressions | None,
    t0: float,
    y0: float,
    yr0: np.ndarray,
    offset: Callable[[int], float],
) -> np.ndarray:
    """Flat initial state: zeros, then ``values``; with ``expr``, match ``z_2(0) = ... = 0``.

    ``v_m`` rows 2..rho are set in order to ``alpha_{i-1}(0) + offset(i)`` (``alpha_{i-1}``
    depends only on rows < i), so the error coordinates start at zero.
    """
    parts: dict[str, Any] = {name: np.zeros(shape) for name, shape in layout.blocks}
    parts.update(
        {k: np.asarray(v, dtype=float).reshape(layout.shape(k)) for k, v in values.items()}
    )
    x = layout.flatten(parts)
    if expr is not None:
        fn = expr.function("alpha", [expr.signals["alpha"]])
        vm = layout.slices()["v_kappa"]
        yr0 = np.asarray(yr0, dtype=float).ravel()
        rho = expr.yr.numel() - 1
        for i in range(2, rho + 1):
            a = np.asarray(fn(t0, y0, yr0, x)).ravel()
            x[vm.start + i - 1] = a[i - 2] + offset(i)
    return x
