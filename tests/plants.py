"""Plants of the class used by several closed-loop tests."""

from __future__ import annotations

import numpy as np

from arftc import math as am
from arftc.blocks.rbf import RBFNetwork
from arftc.plant import Plant

GRID = RBFNetwork.grid(-3.0, 3.0, 9, 1.0)


def span_function(weights: np.ndarray, rbf: RBFNetwork = GRID):
    """A function exactly in the span of ``rbf``: ``W^T Phi(y)``."""
    c = np.asarray(rbf.centers)
    w2 = np.asarray(rbf.widths) ** 2

    def f(y):
        return sum(
            float(wj) * am.exp(-((y - cj) ** 2) / s2)
            for wj, cj, s2 in zip(weights, c, w2, strict=True)
        )

    return f


def span_plant(n: int, rho: int, q: int, b, weights, F=None, name="span") -> Plant:
    """A plant whose unknown f_i are exactly W_i^T Phi(y) (no approximation error)."""
    fs = [span_function(w) for w in weights]
    return Plant(
        n=n,
        rho=rho,
        q=q,
        b=b,
        f=lambda y: [f(y) for f in fs],
        F=F if F is not None else [[0.0] * n for _ in range(n)],
        beta=["1 + 0.5*sin(y)^2"] * q,  # smooth: rho >= 3 differentiates beta
        name=name,
    )


RNG = np.random.default_rng(7)
W2 = 0.3 * RNG.standard_normal((2, GRID.size))
W3 = 0.3 * RNG.standard_normal((3, GRID.size))

F2 = [[0.0, 0.0], [0.0, "0.5*sin(y)"]]
F3 = [[0.0, 0.0, 0.0], [0.0, "0.2*sin(y)", 0.0], [0.0, "0.3*cos(y)", "0.1*y^2/(1+y^2)"]]


def rho2_span_plant() -> Plant:
    return span_plant(2, 2, 2, [[1.0, 0.5]], W2, F2, "rho2-span")


def rho3_span_plant() -> Plant:
    return span_plant(3, 3, 2, [[1.0, 0.5]], W3, F3, "rho3-span")


def rho2_m1_span_plant() -> Plant:
    """n = 3, rho = 2, m = 1 (B_k(s) = b_1 s + b_0 Hurwitz), F(y) != 0, q = 3."""
    return span_plant(3, 2, 3, [[2.0, 1.5, 1.0], [1.0, 0.8, 0.5]], W3, F3, "rho2-m1-span")
