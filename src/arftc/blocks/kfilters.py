"""K-filters with the dynamic observer gain, eqs. (13)-(18), full-order form."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .._functions import SymbolicFunction
from .._validation import ConfigError
from ..core.layout import StateLayout
from ..plant import KnownModel
from .rbf import RBFNetwork

__all__ = ["KFilters"]


@dataclass(frozen=True)
class KFilters:
    """The full set of Kreisselmeier filters with ``F(y)`` in every filter.

    With ``A0(l) = A - L q c^T`` and ``L = diag(l, ..., l^n)``::

        xi'        = (A0 + F) xi + L q y + phi0(y)
        Xi'        = (A0 + F) Xi + Phi(y)^T
        v_i'       = (A0 + F) v_i + e_{n-i} u*                    (kappa_i)
        v_{i,k}'   = (A0 + F) v_{i,k} + e_{n-i} beta_k(y)          (mu_{i,k})
        v_{i,k,l}' = (A0 + F) v_{i,k,l} + e_{n-i} beta_k(y) f_l(t) (nu_{i,k,l})

    and ``xhat = xi + Xi W + sum kappa_i v_i + sum mu v + sum nu v`` makes
    ``x - xhat`` obey ``xtilde' = (A0 + F) xtilde + Delta`` exactly (eq. 18)
    for any ``F(y)`` and any time-varying ``l``. (The reduced-order filters
    (15)-(16) are exact only when ``F = 0`` and ``l`` is constant, so they are
    not used.)

    Parameters
    ----------
    model : KnownModel
    rbf : sequence of RBFNetwork or None, length n
        Network approximating ``f_i``; None where ``f_i`` is known to be 0.
    stuck_basis : sequence
        Known signals ``f_l(t)`` of time-varying stuck failures (eq. 3), shared
        by every actuator; strings in ``t`` or callables.
    q_gain : sequence of float
        ``q`` with ``A - q c^T`` Hurwitz.

    References
    ----------
    Eqs. (11)-(18), (31)-(33).
    """

    model: KnownModel
    rbf: tuple[RBFNetwork | None, ...]
    stuck_basis: tuple[Any, ...]
    q_gain: tuple[float, ...]

    def __post_init__(self) -> None:
        n = self.model.n
        rbf = tuple(self.rbf)
        if len(rbf) != n:
            raise ConfigError(
                "controller.rbf", f"expected {n} entries (one per f_i), got {len(rbf)}"
            )
        for i, r in enumerate(rbf):
            if r is not None and not isinstance(r, RBFNetwork):
                raise ConfigError(f"controller.rbf[{i}]", "must be an RBFNetwork or None")
        object.__setattr__(self, "rbf", rbf)
        qg = np.asarray(self.q_gain, dtype=float).ravel()
        if qg.shape != (n,) or not np.all(np.isfinite(qg)):
            got = np.asarray(self.q_gain, dtype=float).tolist()
            raise ConfigError("controller.q", f"expected {n} finite gains (n = {n}), got {got}")
        A = np.diag(np.ones(n - 1), 1)
        c = np.zeros((1, n))
        c[0, 0] = 1
        eig = np.linalg.eigvals(A - qg.reshape(-1, 1) @ c)
        if not np.all(eig.real < -1e-9):
            raise ConfigError("controller.q", f"A - q c^T must be Hurwitz; eigenvalues {eig}")
        object.__setattr__(self, "q_gain", tuple(float(v) for v in qg))
        basis = (
            tuple(self.stuck_basis)
            if not isinstance(self.stuck_basis, str)
            else (self.stuck_basis,)
        )
        object.__setattr__(self, "stuck_basis", basis)
        fn = (
            SymbolicFunction(list(basis), (len(basis), 1), ("t",), "controller.stuck_basis")
            if basis
            else None
        )
        if fn is not None:
            fn(ca.SX.sym("t"))
        object.__setattr__(self, "_basis_fn", fn)

    # -- sizes --------------------------------------------------------------------------
    @property
    def n_weights(self) -> int:
        return sum(r.size for r in self.rbf if r is not None)

    @property
    def h(self) -> int:
        return len(self.stuck_basis)

    @property
    def theta_blocks(self) -> dict[str, int]:
        """Sizes of the blocks of theta, eq. (33): W, kappa_m..kappa_0, mu, nu."""
        m, q = self.model.m, self.model.q
        return {"W": self.n_weights, "kappa": m + 1, "mu": (m + 1) * q, "nu": (m + 1) * q * self.h}

    @property
    def n_theta(self) -> int:
        return sum(self.theta_blocks.values())

    def theta_slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for k, v in self.theta_blocks.items():
            out[k] = slice(i, i + v)
            i += v
        return out

    @property
    def kappa_m_index(self) -> int:
        """Index of ``kappa_m`` in theta (first entry of the kappa block)."""
        return self.n_weights

    def layout(self) -> StateLayout:
        n = self.model.n
        tb = self.theta_blocks
        blocks = [
            ("xi", (n, 1)),
            ("Xi", (n, tb["W"])),
            ("v_kappa", (n, tb["kappa"])),
            ("v_mu", (n, tb["mu"])),
        ]
        if tb["nu"]:
            blocks.append(("v_nu", (n, tb["nu"])))
        return StateLayout(tuple(blocks))

    # -- symbolic pieces ----------------------------------------------------------------
    def basis_signals(self, t: Any) -> ca.SX:
        return self._basis_fn(t) if self._basis_fn is not None else ca.SX.zeros(0, 1)  # type: ignore[attr-defined]

    def Phi_T(self, y: Any) -> ca.SX:
        """``Phi(y)^T`` (n x p_W): row i carries ``Phi_i(y)`` in block i."""
        n = self.model.n
        out = ca.SX.zeros(n, self.n_weights)
        j = 0
        for i, r in enumerate(self.rbf):
            if r is None:
                continue
            out[i, j : j + r.size] = r.basis(y).T
            j += r.size
        return out

    def A0F(self, l: Any, y: Any) -> ca.SX:
        """``A0(l) + F(y)``."""
        n = self.model.n
        M = ca.SX.zeros(n, n)
        for i in range(n - 1):
            M[i, i + 1] = 1
        for i in range(n):
            M[i, 0] -= self.q_gain[i] * l ** (i + 1)
        return M + self.model.F(y)

    def derivative(
        self, s: dict[str, Any], y: Any, l: Any, u_star: Any, t: Any
    ) -> dict[str, ca.SX]:
        """Time derivatives of the filter blocks."""
        n, m, q = self.model.n, self.model.m, self.model.q
        M = self.A0F(l, y)
        Lq = ca.vertcat(*[self.q_gain[i] * l ** (i + 1) for i in range(n)])
        out: dict[str, ca.SX] = {
            "xi": ca.mtimes(M, s["xi"]) + Lq * y + self.model.phi0(y),
            "Xi": ca.mtimes(M, s["Xi"]) + self.Phi_T(y),
        }
        beta = self.model.beta(y)
        fb = self.basis_signals(t)
        inp_k = ca.SX.zeros(n, m + 1)
        inp_mu = ca.SX.zeros(n, (m + 1) * q)
        inp_nu = ca.SX.zeros(n, (m + 1) * q * self.h)
        for j in range(m + 1):
            row = self.model.input_row(m - j)  # column j <-> b_{m-j}
            inp_k[row, j] = u_star
            for k in range(q):
                inp_mu[row, j * q + k] = beta[k]
                for l_ in range(self.h):
                    inp_nu[row, (j * q + k) * self.h + l_] = beta[k] * fb[l_]
        out["v_kappa"] = ca.mtimes(M, s["v_kappa"]) + inp_k
        out["v_mu"] = ca.mtimes(M, s["v_mu"]) + inp_mu
        if self.h:
            out["v_nu"] = ca.mtimes(M, s["v_nu"]) + inp_nu
        return out

    def regressor(self, s: dict[str, Any], y: Any) -> tuple[ca.SX, ca.SX]:
        """``(omega_0, omega)`` of eq. (33): ``y' = omega_0 + omega^T theta + Delta_1 + xtilde_2``."""
        parts = [self.Phi_T(y)[0, :].T + s["Xi"][1, :].T, s["v_kappa"][1, :].T, s["v_mu"][1, :].T]
        if self.h:
            parts.append(s["v_nu"][1, :].T)
        omega0 = s["xi"][1] + self.model.phi0(y)[0]
        return omega0, ca.vertcat(*parts)

    def state_estimate(self, s: dict[str, Any], theta: Any) -> ca.SX:
        """``xhat = xi + Xi W + v_kappa kappa + v_mu mu + v_nu nu`` (eq. 17)."""
        sl = self.theta_slices()
        xhat = s["xi"] + ca.mtimes(s["Xi"], theta[sl["W"]])
        xhat += ca.mtimes(s["v_kappa"], theta[sl["kappa"]]) + ca.mtimes(s["v_mu"], theta[sl["mu"]])
        if self.h:
            xhat += ca.mtimes(s["v_nu"], theta[sl["nu"]])
        return xhat

    def true_theta(
        self, b: np.ndarray, schedule: Any, t: float, weights: Sequence[Any]
    ) -> np.ndarray:
        """The true theta of eq. (33) in force at time ``t`` for gains ``b`` and a fault schedule.

        ``weights`` gives the ideal RBF weights per f_i (ignored entries for None networks).
        Needs the schedule's stuck signals to match ``stuck_basis`` one to one.
        """
        m, q, h = self.model.m, self.model.q, self.h
        b = np.asarray(b, dtype=float)
        effects = schedule.effects(t) if schedule is not None else []
        eta = np.ones(q)  # the command's gain on each actuator: (1 - sigma_k) eta_k
        ubar = np.zeros(q)
        dbar = np.zeros((q, h))
        for k, e in enumerate(effects):
            eta[k], ubar[k] = e.gain, e.offset
            if e.amplitudes:
                if len(e.amplitudes) != h:
                    raise ValueError("stuck fault signals must match the controller's stuck_basis")
                dbar[k] = e.amplitudes
        W = (
            np.concatenate(
                [
                    np.asarray(w, dtype=float).ravel()
                    for w, r in zip(weights, self.rbf, strict=True)
                    if r is not None
                ]
            )
            if self.n_weights
            else np.zeros(0)
        )
        kappa = np.array([np.sum(eta * b[m - j]) for j in range(m + 1)])
        mu = np.array([b[m - j, k] * ubar[k] for j in range(m + 1) for k in range(q)])
        nu = np.array(
            [b[m - j, k] * dbar[k, l] for j in range(m + 1) for k in range(q) for l in range(h)]
        )
        return np.concatenate([W, kappa, mu, nu])

    def to_config(self) -> dict[str, Any]:
        cfg = self._basis_fn.to_config() if self._basis_fn is not None else []  # type: ignore[attr-defined]
        return {
            "rbf": [r.to_config() if r is not None else None for r in self.rbf],
            "stuck_basis": cfg,
            "q": list(self.q_gain),
        }
