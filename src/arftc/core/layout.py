"""Named blocks of an integrated state vector."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["StateLayout"]


@dataclass(frozen=True)
class StateLayout:
    """An ordered set of named blocks ``(name, (rows, cols))`` stored column-major."""

    blocks: tuple[tuple[str, tuple[int, int]], ...]

    @property
    def size(self) -> int:
        return sum(r * c for _, (r, c) in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.blocks)

    def shape(self, name: str) -> tuple[int, int]:
        return dict(self.blocks)[name]

    def slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, (r, c) in self.blocks:
            out[name] = slice(i, i + r * c)
            i += r * c
        return out

    def symbols(self, prefix: str = "") -> dict[str, ca.SX]:
        """One SX symbol per block (so dependencies and Jacobians are per block)."""
        return {n: ca.SX.sym(prefix + n, r, c) for n, (r, c) in self.blocks}

    def flatten(self, parts: dict[str, Any]) -> Any:
        """Concatenate block values (SX or arrays) in layout order, column-major."""
        items = [parts[n] for n in self.names]
        if any(isinstance(v, (ca.SX, ca.MX)) for v in items):
            parts_sym = [ca.vec(ca.SX(v) if not isinstance(v, ca.MX) else v) for v in items]
            return ca.vertcat(*parts_sym)  # type: ignore[arg-type]  # stubs: one symbol type a call
        return np.concatenate([np.asarray(v, dtype=float).reshape(-1, order="F") for v in items])

    def unflatten_symbolic(self, x: ca.SX) -> dict[str, ca.SX]:
        """Split a symbolic flat state into its blocks, each reshaped to ``(rows, cols)``."""
        return {name: ca.reshape(x[sl], *self.shape(name)) for name, sl in self.slices().items()}

    def unflatten(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Split a (size,) or (N, size) array into blocks of shape (N, rows, cols) or (rows, cols).

        Column vectors come back as (N, rows); scalars as (N,).
        """
        x = np.asarray(x)
        lead = x.shape[:-1]
        out: dict[str, np.ndarray] = {}
        for name, sl in self.slices().items():
            r, c = self.shape(name)
            blk = x[..., sl]
            if c == 1:
                blk = blk.reshape(*lead, r) if r > 1 else blk.reshape(lead)
            else:
                blk = blk.reshape(*lead, c, r).swapaxes(-1, -2)
            out[name] = blk
        return out
