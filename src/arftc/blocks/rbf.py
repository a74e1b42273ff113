"""Gaussian radial-basis-function networks, eq. (7)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .._limits import check_limit
from .._validation import ConfigError

__all__ = ["RBFNetwork"]


@dataclass(frozen=True)
class RBFNetwork:
    """A Gaussian RBF network with scalar input, eq. (7).

    ``Phi_j(y) = exp(-(y - c_j)^2 / eta_j^2)``; the network output is ``W^T Phi(y)``.

    Parameters
    ----------
    centers : sequence of float
        Node centres ``c_j``.
    widths : float or sequence of float
        Node widths ``eta_j`` (> 0); a scalar is used for every node.

    References
    ----------
    Eqs. (7)-(9) of the paper; sect. 4 for the 25-node grid on [-4, 4] with width 1.
    """

    centers: tuple[float, ...]
    widths: tuple[float, ...] = field(default=())

    def __init__(self, centers: Any, widths: Any = 1.0) -> None:
        c = np.atleast_1d(np.asarray(centers, dtype=float)).ravel()
        if c.size == 0:
            raise ConfigError("rbf.centers", "needs at least one centre")
        check_limit("rbf.centers", "rbf_nodes", c.size)
        w_in = np.atleast_1d(np.asarray(widths, dtype=float)).ravel()
        if w_in.size not in (1, c.size):
            raise ConfigError("rbf.widths", f"expected 1 or {c.size} widths, got {w_in.size}")
        w = np.broadcast_to(w_in, c.shape).copy()
        if not np.all(np.isfinite(c)):
            raise ConfigError("rbf.centers", "must be finite")
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ConfigError("rbf.widths", "must be finite and > 0")
        object.__setattr__(self, "centers", tuple(float(v) for v in c))
        object.__setattr__(self, "widths", tuple(float(v) for v in w))

    @classmethod
    def grid(cls, low: float, high: float, nodes: int, width: float = 1.0) -> RBFNetwork:
        """Evenly spaced centres on ``[low, high]`` with a common width."""
        if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)):
            raise ConfigError("rbf.nodes", f"expected an integer, got {nodes!r}")
        if nodes < 1:
            raise ConfigError("rbf.nodes", "must be >= 1")
        check_limit("rbf.nodes", "rbf_nodes", nodes)  # before the centres are allocated
        if not high > low and nodes > 1:
            raise ConfigError("rbf.high", "must be greater than rbf.low")
        return cls(np.linspace(low, high, nodes), width)

    def __repr__(self) -> str:  # 25 centres and widths printed in full fill a screen
        c, w = self.centers, sorted(set(self.widths))
        evenly = len(c) > 2 and np.allclose(np.diff(c), (c[-1] - c[0]) / (len(c) - 1))
        where = f"evenly on [{c[0]:g}, {c[-1]:g}]" if evenly else f"in [{min(c):g}, {max(c):g}]"
        if len(c) == 1:
            return f"RBFNetwork(1 centre at {c[0]:g}, width {w[0]:g})"
        width = f"width {w[0]:g}" if len(w) == 1 else f"widths {w[0]:g} to {w[-1]:g}"
        return f"RBFNetwork({len(c)} centres {where}, {width})"

    @property
    def size(self) -> int:
        """Number of nodes ``l_i``."""
        return len(self.centers)

    def basis(self, y: Any) -> Any:
        """The basis vector ``Phi(y)`` (CasADi column for a symbol, NumPy array otherwise)."""
        if isinstance(y, (ca.SX, ca.MX)):
            # vertcat keeps symbolic centres and widths (runtime parameters) symbolic
            c_sym, w_sym = ca.vertcat(*self.centers), ca.vertcat(*self.widths)
            return ca.exp(-((y - c_sym) ** 2) / w_sym**2)
        c = np.asarray(self.centers)
        w2 = np.asarray(self.widths) ** 2
        y = np.asarray(y, dtype=float)
        return np.exp(-((y[..., None] - c) ** 2) / w2)

    def gradient(self, y: Any) -> np.ndarray:
        """``d Phi / d y`` evaluated numerically."""
        c = np.asarray(self.centers)
        w2 = np.asarray(self.widths) ** 2
        y = np.asarray(y, dtype=float)
        phi = np.exp(-((y[..., None] - c) ** 2) / w2)
        return -2.0 * (y[..., None] - c) / w2 * phi

    def fit(self, y: Any, values: Any) -> np.ndarray:
        """Least-squares weights ``W`` so that ``W^T Phi(y) ~ values`` on sample points."""
        phi = self.basis(np.asarray(y, dtype=float))
        w, *_ = np.linalg.lstsq(phi, np.asarray(values, dtype=float), rcond=None)
        return w

    def to_config(self) -> dict[str, Any]:
        """``{low, high, nodes, width}`` if the centres are :meth:`grid`'s, else the centres and
        widths (the two forms of an RBF table in scenario files)."""
        c, widths = np.asarray(self.centers), set(self.widths)
        if (
            len(widths) == 1
            and c[-1] > c[0]
            and np.array_equal(np.linspace(c[0], c[-1], c.size), c)
        ):
            lo, hi = self.centers[0], self.centers[-1]
            return {"low": lo, "high": hi, "nodes": self.size, "width": widths.pop()}
        return {"centers": list(self.centers), "widths": list(self.widths)}

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> RBFNetwork:
        """The network of either form of :meth:`to_config`."""
        if "centers" in cfg:
            return cls(cfg["centers"], cfg.get("widths", 1.0))
        return cls.grid(cfg["low"], cfg["high"], cfg["nodes"], cfg.get("width", 1.0))
