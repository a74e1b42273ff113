"""The dynamic-gain conditions of sect. 3.1, eqs. (19)-(26).

With ``xbar = l^-mu L^-1 xtilde`` (``L = diag(1, l, ..., l^(n-1))``, eq. 19), P solving
``P (A - q c^T) + (A - q c^T)^T P = -I`` and ``o_1 I <= D P + P D + 2 mu P <= o_2 I``
(``D = diag(0, 1, ..., n - 1)``, eq. 23), the proof reaches
``V_x' <= -(l/2) |xbar|^2 + ...`` (eq. 26) when

* ``gamma(y) >= 2 |P| gamma_F(y) / o_1`` with ``|L^-1 F(y) L| <= gamma_F(y)`` for all ``l >= 1``
  (eqs. 21, 25-26), and
* ``kappa o_2 < 1/2`` for the bounded law ``l' = l (kappa (1 - l) + gamma(y))``: eq. (25) has
  ``-(1 - e - kappa o_2) l |xbar|^2`` where ``e > 0`` is the Young weight of the disturbance
  term (22); the paper picks ``e = l^-2mu``, giving ``kappa < (1 - 2 l^-2mu)/(2 o_2)``, which is
  negative at ``l = 1``; any ``e`` works for a bounded disturbance, so ``kappa < 1/(2 o_2)`` is
  the bound the proof needs (its supremum over ``e``).

``gamma_F``: the entries of ``L^-1 F L`` are ``f_{j,i}(y) l^(j-i)`` with ``j <= i``, each at
most ``|f_{j,i}(y)|`` in size for ``l >= 1``; the spectral norm is monotone in the absolute
values of the entries, so ``gamma_F(y) = || |F(y)| ||_2`` is valid for every ``l >= 1`` and
attained at ``l = 1`` when F is diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla

from .report import Finding, fmt, fmt_apart, fmt_up

__all__ = [
    "DynamicGainAnalysis",
    "analyse",
    "check_dynamic_gain",
    "gamma_F_values",
    "lyapunov_P",
    "sigma_bounds",
]

#: The forms of gamma(y) that ``--fix`` sizes (name, expression with ``{c}``, basis function).
GAMMA_FORMS = (
    ("c*abs(y)", "{c}*abs(y)", lambda y: np.abs(y)),
    ("c*(1 + y^2)", "{c}*(1 + y^2)", lambda y: 1.0 + y**2),
    ("c*y^2", "{c}*y^2", lambda y: y**2),
)


def lyapunov_P(q_gain: Any) -> np.ndarray:
    """P of ``P (A - q c^T) + (A - q c^T)^T P = -I`` (sect. 3.1, after eq. 19).

    Raises
    ------
    ValueError
        If ``A - q c^T`` is not Hurwitz.
    """
    q = np.asarray(q_gain, dtype=float).ravel()
    n = q.size
    A = np.diag(np.ones(n - 1), 1)
    Aq = A.copy()
    Aq[:, 0] -= q
    if np.max(np.linalg.eigvals(Aq).real) >= 0:
        raise ValueError("A - q c^T is not Hurwitz")
    P = sla.solve_continuous_lyapunov(Aq.T, -np.eye(n))
    return 0.5 * (P + P.T)


def sigma_bounds(P: np.ndarray, mu: float) -> tuple[float, float]:
    """``o_1, o_2``: the extreme eigenvalues of ``D P + P D + 2 mu P`` (eq. 23)."""
    n = P.shape[0]
    D = np.diag(np.arange(n, dtype=float))
    Q = D @ P + P @ D + 2.0 * mu * P
    ev = np.linalg.eigvalsh(0.5 * (Q + Q.T))
    return float(ev[0]), float(ev[-1])


def _grid_fn(expr_of_y: Any, shape: tuple[int, int]) -> Any:
    y = ca.SX.sym("y")
    fn = ca.Function("g", [y], [ca.reshape(expr_of_y(y), shape[0] * shape[1], 1)])
    return lambda ys: np.array(fn.map(len(ys))(np.asarray(ys, dtype=float).reshape(1, -1)))


def gamma_F_values(F: Any, n: int, ys: np.ndarray) -> np.ndarray:
    """``|| |F(y)| ||_2`` at each ``y`` (a valid ``gamma_F`` for every ``l >= 1``, eq. 21)."""
    vals = _grid_fn(F, (n, n))(ys)  # (n*n, len(ys)), column-major entries
    # one stacked SVD for the whole grid; entry (j, r, c) is F(ys[j])[r, c]
    stack = np.abs(vals.T.reshape(len(ys), n, n).transpose(0, 2, 1))
    return np.linalg.norm(stack, 2, axis=(1, 2))


def _symbolic_gamma_F(F: Any, n: int) -> str | None:
    """An exact expression of ``gamma_F`` when F is diagonal with one nonzero entry."""
    y = ca.SX.sym("y")
    Fy = F(y)
    nz = [(i, j) for i in range(n) for j in range(n) if not Fy[i, j].is_zero()]
    if not nz:
        return "0"
    if len(nz) == 1 and nz[0][0] == nz[0][1]:
        return f"abs({Fy[nz[0]]})"
    return None


@dataclass(frozen=True)
class DynamicGainAnalysis:
    """The numbers of sect. 3.1 for one plant and controller (see the module docstring)."""

    P: np.ndarray
    P_norm: float
    mu: float
    sigma1: float
    sigma2: float
    ys: np.ndarray
    gamma_F: np.ndarray
    gamma_F_expr: str | None
    gamma: np.ndarray | None  # the chosen gamma(y) on ys (None: no dynamic gain)
    law: str
    kappa: float | None
    l0: float

    @property
    def gamma_required(self) -> np.ndarray:
        """``2 |P| gamma_F(y) / o_1`` (inf where ``o_1 <= 0``)."""
        if self.sigma1 <= 0:
            return np.full_like(self.ys, np.inf)
        return 2.0 * self.P_norm * self.gamma_F / self.sigma1

    @property
    def kappa_bound(self) -> float:
        """The largest ``kappa`` the proof allows (strict): ``1/(2 o_2)`` for the bounded law,
        ``2/o_2`` for the literal law (its ``kappa`` term is ``kappa o_2 (1 - 1/l) <= l o_2/4``)."""
        if self.law == "literal":
            return 2.0 / self.sigma2
        return 1.0 / (2.0 * self.sigma2)


def analyse(
    model: Any,
    q_gain: Any,
    dynamic_gain: Any | None,
    y_range: tuple[float, float],
    mu: float,
    points: int = 2001,
) -> DynamicGainAnalysis:
    """Compute P, o_1, o_2, gamma_F and the chosen gamma on ``points`` samples of ``y_range``."""
    P = lyapunov_P(q_gain)
    s1, s2 = sigma_bounds(P, mu)
    ys = np.linspace(y_range[0], y_range[1], points)
    n = model.n
    gF = gamma_F_values(model.F, n, ys)
    gamma = law = kappa = None
    l0 = 1.0
    if dynamic_gain is not None:
        law = dynamic_gain.law
        kappa = float(dynamic_gain.kappa)
        l0 = float(dynamic_gain.l0)
        gamma = _grid_fn(lambda y: dynamic_gain.gamma_of(y), (1, 1))(ys).ravel()
    return DynamicGainAnalysis(
        P=P,
        P_norm=float(np.linalg.norm(P, 2)),
        mu=float(mu),
        sigma1=s1,
        sigma2=s2,
        ys=ys,
        gamma_F=gF,
        gamma_F_expr=_symbolic_gamma_F(model.F, n),
        gamma=gamma,
        law=law or "constant",
        kappa=kappa,
        l0=l0,
    )


def _intervals(ys: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """The maximal runs of ``mask`` as closed intervals of ``ys``."""
    out: list[tuple[float, float]] = []
    start = None
    for j, m in enumerate(mask):
        if m and start is None:
            start = j
        if not m and start is not None:
            out.append((float(ys[start]), float(ys[j - 1])))
            start = None
    if start is not None:
        out.append((float(ys[start]), float(ys[-1])))
    return out


def gamma_coefficients(req_fn: Any, ys: np.ndarray) -> list[tuple[str, str, float]]:
    """The smallest ``c`` of each form in :data:`GAMMA_FORMS` with ``c form(y) >= req(y)`` on
    ``ys``; ``inf`` where none exists. The forms vanish only at ``y = 0``: probes at
    ``+-1e-6`` and ``+-1e-9`` decide whether the ratio ``req/form`` is unbounded there."""
    lo, hi = float(ys[0]), float(ys[-1])
    probes = np.array([p for p in (-1e-6, -1e-9, 0.0, 1e-9, 1e-6) if lo <= p <= hi])
    grid = np.concatenate([ys, probes])
    req = req_fn(grid)
    out = []
    for name, template, basis in GAMMA_FORMS:
        b = basis(grid)
        need = req > 1e-300
        if np.any(need & (b <= 0)):
            out.append((name, template, np.inf))
            continue
        ratio = np.where(need, req / np.where(b > 0, b, 1.0), 0.0)
        c = float(np.max(ratio))
        pr = ratio[ys.size :]
        pb = probes
        near = {p: r for p, r in zip(pb, pr, strict=True)}
        for sgn in (-1.0, 1.0):
            r6, r9 = near.get(sgn * 1e-6), near.get(sgn * 1e-9)
            if r6 is not None and r9 is not None and r9 > 10.0 * max(r6, 1e-300) and r9 > 0:
                c = np.inf
        out.append((name, template, c))
    return out


def _mu_scan(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mus = np.geomspace(1e-3, 100.0, 400)
    s = np.array([sigma_bounds(P, m) for m in mus])
    return mus, s[:, 0], s[:, 1]


def check_dynamic_gain(
    model: Any,
    q_gain: Any,
    dynamic_gain: Any | None,
    y_range: tuple[float, float],
    *,
    mu: float = 1.0,
    range_label: str = "",
    l_const: float | None = None,
) -> list[Finding]:
    """The findings of sect. 3.1 (gamma condition, kappa bound; constant l when there is no
    dynamic gain or its law is ``constant``)."""
    a = analyse(model, q_gain, dynamic_gain, y_range, mu)
    where = f"y in [{fmt(y_range[0])}, {fmt(y_range[1])}]" + (
        f" ({range_label})" if range_label else ""
    )
    method = (
        f"gamma_F(y) = {a.gamma_F_expr} (exact: F diagonal), evaluated on {a.ys.size} points of {where}"
        if a.gamma_F_expr is not None
        else f"gamma_F(y) = || |F(y)| ||_2, sampled on {a.ys.size} points of {where}"
    )
    common = {
        "P": a.P,
        "P_norm": a.P_norm,
        "mu": a.mu,
        "sigma1": a.sigma1,
        "sigma2": a.sigma2,
        "y_range": list(y_range),
        "gamma_F_method": "symbolic" if a.gamma_F_expr is not None else "sampled",
        "gamma_F_expr": a.gamma_F_expr,
        "gamma_F_max": float(np.max(a.gamma_F)),
    }
    head = (
        f"P = {_mat(a.P)}, ||P|| = {fmt(a.P_norm)}; "
        f"mu = {fmt(a.mu)} (eq. 19): sigma_1 = {fmt(a.sigma1)}, sigma_2 = {fmt(a.sigma2)} (eq. 23)"
    )
    findings: list[Finding] = []
    if a.sigma1 <= 0:
        return [
            Finding(
                "dynamic_gain.gamma",
                "Dynamic-gain condition gamma(y) >= 2 ||P|| gamma_F(y) / sigma_1 (sect. 3.1, eqs. 23-26)",
                "UNKNOWN",
                f"sigma_1 = {fmt(a.sigma1)} <= 0 at mu = {fmt(mu)}: (23) needs a larger mu",
                (head,),
                common,
            )
        ]
    req = a.gamma_required

    def req_fn(ys: np.ndarray) -> np.ndarray:
        return 2.0 * a.P_norm * gamma_F_values(model.F, model.n, ys) / a.sigma1

    if a.gamma is None or a.law == "constant":
        # constant l: V_x' <= -(l - 2 |P| gamma_F) |xbar|^2 + ..., so -(l/2) needs l >= 4 |P| gamma_F
        l_req = 4.0 * a.P_norm * a.gamma_F
        l_val = a.l0 if dynamic_gain is not None else float("nan" if l_const is None else l_const)
        ok = bool(np.all(l_val >= l_req))
        bad = _intervals(a.ys, l_val < l_req)
        findings.append(
            Finding(
                "dynamic_gain.constant_l",
                "Constant observer gain: l >= 4 ||P|| gamma_F(y) (sect. 3.1, eqs. 20-21 with l' = 0)",
                "PASS" if ok else ("UNKNOWN" if not np.isfinite(l_val) else "FAIL"),
                f"l = {fmt(l_val)}, required up to {fmt(float(np.max(l_req)))} on {where}"
                + ("" if ok else f"; fails on {_fmt_intervals(bad)}"),
                (head, method),
                {**common, "l": l_val, "l_required_max": float(np.max(l_req))},
                () if ok else (f"l >= {fmt_up(float(np.max(l_req)))} on {where}",),
            )
        )
        return findings
    margin = a.gamma - req
    ok = bool(np.all(margin >= -1e-12 * np.maximum(1.0, req)))
    bad = _intervals(a.ys, margin < -1e-12 * np.maximum(1.0, req))
    j = int(np.argmin(margin))
    coef_req = 2.0 * a.P_norm / a.sigma1  # gamma_required = coef_req * gamma_F
    assert dynamic_gain is not None  # a.gamma is computed from it
    summary = (
        f"required gamma(y) >= {fmt_up(coef_req, 6)} * gamma_F(y)"
        + (
            f" = {fmt_up(coef_req, 6)}*{a.gamma_F_expr}"
            if a.gamma_F_expr not in (None, "0")
            else ""
        )
        + f"; chosen gamma(y) = {dynamic_gain.to_config()['gamma']}: "
        + ("holds on the whole range" if ok else f"fails on {_fmt_intervals(bad)}")
    )
    details = [
        head,
        method,
        "worst point y = {}: gamma = {}, required {}".format(
            fmt(float(a.ys[j])), *fmt_apart(float(a.gamma[j]), float(req[j]))
        ),
    ]
    fixes: list[str] = []
    if not ok:
        for name, template, c in gamma_coefficients(req_fn, a.ys):
            fixes.append(
                f'gamma = "{template.format(c=fmt_up(c * (1 + 1e-9)))}" (smallest c of {name} on {where})'
                if np.isfinite(c)
                else f"no gamma of the form {name} satisfies it on {where} (the form vanishes faster than the bound)"
            )
    findings.append(
        Finding(
            "dynamic_gain.gamma",
            "Dynamic-gain condition gamma(y) >= 2 ||P|| gamma_F(y) / sigma_1 (sect. 3.1, eqs. 21-26)",
            "PASS" if ok else "FAIL",
            summary,
            tuple(details),
            {
                **common,
                "gamma_required_coefficient": coef_req,
                "gamma_min_margin": float(margin[j]),
                "worst_y": float(a.ys[j]),
                "fails_on": bad,
                "smallest_coefficients": {
                    name: c for name, _, c in gamma_coefficients(req_fn, a.ys)
                },
            },
            tuple(fixes),
        )
    )
    kb = a.kappa_bound
    kappa = float(a.kappa)  # type: ignore[arg-type]
    ok_k = kappa < kb
    printed_l1 = (1.0 - 2.0) / (2.0 * a.sigma2)
    k_details = [
        head,
        f"law {a.law!r}: the proof needs kappa < "
        + ("2/sigma_2" if a.law == "literal" else "1/(2 sigma_2)")
        + f" = {fmt(kb)} (supremum over the Young weight of eq. 22)",
        f"as printed, kappa < (1 - 2 l^-2mu)/(2 sigma_2): {fmt(printed_l1)} at l = 1 "
        "(negative: the printed form cannot hold at l(0) = 1)",
    ]
    fixes_k: list[str] = []
    mus, s1s, s2s = _mu_scan(a.P)
    valid = s1s > 0
    bounds = np.where(valid, (2.0 / s2s) if a.law == "literal" else 1.0 / (2.0 * s2s), 0.0)
    best = int(np.argmax(bounds))
    if not ok_k:
        k_fix = 0.9 * float(bounds[best])
        usable = valid & (bounds > k_fix)
        mu_fix = float(mus[usable][-1])
        s1f, _ = sigma_bounds(a.P, mu_fix)
        forms = ", ".join(
            f"{name}: c = {fmt_up(c)}"
            for name, _, c in gamma_coefficients(
                lambda ys: 2.0 * a.P_norm * gamma_F_values(model.F, model.n, ys) / s1f, a.ys
            )
            if np.isfinite(c)
        )
        fixes_k.append(
            f"kappa < {fmt(float(bounds[best]))} for every mu (largest at mu = {fmt(float(mus[best]))}); "
            f"e.g. kappa = {fmt(k_fix, 3)}, provable with mu = {fmt(mu_fix)}, where gamma(y) >= "
            f"{fmt_up(2.0 * a.P_norm / s1f)} gamma_F(y) ({forms}); mu is the analysis "
            f"constant of eq. (19), not a design constant: check with --mu {fmt(mu_fix)}"
        )
    findings.append(
        Finding(
            "dynamic_gain.kappa",
            "Dynamic-gain rate kappa below the bound of sect. 3.1 (eqs. 23-26)",
            "PASS" if ok_k else "FAIL",
            f"kappa = {fmt(kappa)} {'<' if ok_k else '>='} {fmt(kb)} (at mu = {fmt(mu)}); "
            f"over all mu the bound is at most {fmt(float(bounds[best]))}",
            tuple(k_details),
            {
                **common,
                "kappa": kappa,
                "kappa_bound": kb,
                "kappa_bound_printed_at_l1": printed_l1,
                "kappa_bound_sup_over_mu": float(bounds[best]),
                "mu_of_sup": float(mus[best]),
            },
            tuple(fixes_k),
        )
    )
    return findings


def _mat(M: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(fmt(float(v)) for v in row) + "]" for row in M) + "]"


def _fmt_intervals(iv: list[tuple[float, float]]) -> str:
    parts = [f"[{fmt(a)}, {fmt(b)}]" for a, b in iv[:4]]
    return ", ".join(parts) + (f" and {len(iv) - 4} more" if len(iv) > 4 else "")
