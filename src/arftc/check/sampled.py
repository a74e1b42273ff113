"""The linearised closed loop along a run, and the largest stable sample period.

Along a run's states the continuous closed loop ``X' = f(t, X, P)`` is linearised
(Jacobian by CasADi AD) at a set of times: the fastest mode (largest ``|lambda|``) and its
damping ``zeta = -Re(lambda)/|lambda|`` are reported. For the sampled loop of
:mod:`arftc.realtime` (commands held between samples, zero-order hold; the controller
integrated by RK4 with ``y`` interpolated linearly between the last two samples), the
frozen-time linearisation of one sample period ``h`` is the map

    x_{k+1} = Phi_p x_k + Gamma_p v_k,     v_k = G_s s_k + g_y y_k,
    s_{k+1} = R_s s_k + r_0 y_k + r_1 (y_{k+1} - y_k)/h,

with ``Phi_p, Gamma_p`` the exact ZOH discretisation of the plant and ``R_s, r_0, r_1`` the RK4
transition of the controller's linearisation driven by the interpolated ``y`` (RK4 is exact in
the linear input). The estimate is the largest ``h`` for which this map grows no faster than the
continuous loop (its spectral radius ``rho(h)``, ``log(rho)/h <= max(max Re lambda, 0) + 1/s``),
minimised over the linearisation times; :func:`stepwise_run` confirms it with the step-wise API.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla

from .report import Finding, Verdict, fmt

__all__ = ["SampledAnalysis", "check_sampled", "linearise_run", "sampled_period", "stepwise_run"]

GROWTH_TOL = 1.0  # 1/s: frozen-time growth the slow adaptive modes may show without sampling


@dataclass(frozen=True)
class Linearisation:
    """Jacobian blocks at one time of a run (plant at fixed commands; controller)."""

    t: float
    A_full: np.ndarray
    A_p: np.ndarray
    B_p: np.ndarray
    A_c: np.ndarray
    b_c: np.ndarray
    G_s: np.ndarray
    g_y: np.ndarray


class _Jacobians:
    """Compiled Jacobian functions of one scenario's loop (built once)."""

    def __init__(self, scenario: Any) -> None:
        loop = scenario.loop
        plant, ctrl, faults, ref = (
            scenario.plant,
            scenario.controller,
            loop.schedule,
            scenario.reference,
        )
        self.loop = loop
        n = plant.n
        N = loop.layout.size
        t = ca.SX.sym("t")
        X = ca.SX.sym("X", N)
        P = ca.SX.sym("P", loop.n_params)
        self.full = ca.Function("J", [t, X, P], [ca.jacobian(loop.rhs(t, X, P), X)])
        x, v = ca.SX.sym("x", n), ca.SX.sym("v", plant.q)
        pf = ca.SX.sym("pf", faults.n_params)
        xd = plant.dynamics(t, x, faults.actuator_outputs(t, v, pf))
        self.plant = ca.Function("Jp", [t, x, v, pf], [ca.jacobian(xd, x), ca.jacobian(xd, v)])
        e = ctrl.expressions()
        ns = e.state_flat.numel()
        s, y = ca.SX.sym("s", ns), ca.SX.sym("y")
        f = e.function("f", [e.derivative, e.commands])
        sd, cmd = f(t, y, ref.derivatives(t, ctrl.rho), s)
        self.ctrl = ca.Function(
            "Jc",
            [t, y, s],
            [ca.jacobian(sd, s), ca.jacobian(sd, y), ca.jacobian(cmd, s), ca.jacobian(cmd, y)],
        )
        self.cmd = ca.Function("v", [t, y, s], [cmd])
        self.n = n
        self.faults = faults

    def at(self, t: float, X: np.ndarray) -> Linearisation:
        n = self.n
        x, s = X[:n], X[n:]
        P = self.loop.parameters(t)
        v = np.asarray(self.cmd(t, x[0], s)).ravel()
        Ap, Bp = (np.asarray(m) for m in self.plant(t, x, v, self.faults.parameters(t)))
        Ac, bc, Gs, gy = (np.asarray(m) for m in self.ctrl(t, x[0], s))
        return Linearisation(
            float(t), np.asarray(self.full(t, X, P)), Ap, Bp, Ac, bc.ravel(), Gs, gy.ravel()
        )


def _rk4_transition(M: np.ndarray, h: float, steps: int) -> np.ndarray:
    X = M * (h / steps)
    X2 = X @ X
    R = np.eye(M.shape[0]) + X + X2 / 2 + X2 @ X / 6 + X2 @ X2 / 24
    return np.linalg.matrix_power(R, steps)


def sampled_map(lin: Linearisation, h: float, max_step: float = 2e-3) -> np.ndarray:
    """The frozen-time linear map of one sample period ``h`` (module docstring)."""
    n, q = lin.A_p.shape[0], lin.B_p.shape[1]
    ns = lin.A_c.shape[0]
    Z = np.zeros((n + q, n + q))
    Z[:n, :n], Z[:n, n:] = lin.A_p, lin.B_p
    E = sla.expm(Z * h)
    Phi_p, Gam_p = E[:n, :n], E[:n, n:]
    M = np.zeros((ns + 2, ns + 2))
    M[:ns, :ns] = lin.A_c
    M[:ns, ns] = lin.b_c
    M[ns, ns + 1] = 1.0
    R = _rk4_transition(M, h, max(1, int(np.ceil(h / max_step))))
    Rs, r0, r1 = R[:ns, :ns], R[:ns, ns], R[:ns, ns + 1] / h
    C = np.zeros(n)
    C[0] = 1.0
    Mx = np.hstack([Phi_p + Gam_p @ np.outer(lin.g_y, C), Gam_p @ lin.G_s])  # x_{k+1}
    y_next = C @ Mx  # y_{k+1} as a row over [x_k, s_k]
    Ms = np.hstack([np.outer(r0 - r1, C), Rs]) + np.outer(r1, y_next)
    return np.vstack([Mx, Ms])


def _growth(lin: Linearisation, h: float) -> float:
    ev = np.linalg.eigvals(sampled_map(lin, h))
    return float(np.log(max(np.max(np.abs(ev)), 1e-300)) / h)


def sampled_period(lin: Linearisation, h_lo: float = 1e-6, h_hi: float = 0.2) -> float:
    """The largest ``h`` (bisection on a log scale) at which the sampled map grows no faster
    than ``max(max Re lambda, 0) + GROWTH_TOL``; ``h_hi`` when even that is stable."""
    alpha = max(float(np.max(np.linalg.eigvals(lin.A_full).real)), 0.0) + GROWTH_TOL

    def stable(h: float) -> bool:
        return _growth(lin, h) <= alpha

    if stable(h_hi):
        return h_hi
    if not stable(h_lo):
        return h_lo
    lo, hi = np.log(h_lo), np.log(h_hi)
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        if stable(float(np.exp(mid))):
            lo = mid
        else:
            hi = mid
    return float(np.exp(lo))


@dataclass(frozen=True)
class SampledAnalysis:
    times: np.ndarray
    fastest: np.ndarray  # complex, per time
    max_real: np.ndarray
    h_max: float
    h_time: float
    rule_of_thumb: float
    t_fast: float
    mode: complex


def linearise_run(
    scenario: Any, result: Any, points: int = 61
) -> tuple[_Jacobians, list[Linearisation]]:
    """Linearisations at ``points`` times of ``result`` (which must keep its state)."""
    if "state" not in result.signals:
        raise ValueError("the result has no closed-loop state (run with keep_state=True)")
    jac = _Jacobians(scenario)
    T, X = result.t, result["state"]
    idx = np.linspace(0, T.size - 1, points).round().astype(int)
    # and where the control moves fastest and is largest (start-up sweeps, failures)
    if "u_star" in result.signals and T.size > 2:
        u = np.nan_to_num(np.asarray(result["u_star"], dtype=float).ravel())
        du = np.abs(np.gradient(u, T))
        idx = np.concatenate(
            [idx, np.argsort(-du)[: points // 3], np.argsort(-np.abs(u))[: points // 3]]
        )
    idx = np.unique(idx)
    lins = []
    for j in idx:
        if np.all(np.isfinite(X[j])):
            lins.append(jac.at(float(T[j]), X[j]))
    return jac, lins


def analyse_sampled(
    scenario: Any, result: Any, points: int = 61, candidates: int = 5
) -> SampledAnalysis:
    _, lins = linearise_run(scenario, result, points)
    fast, maxre = [], []
    for lin in lins:
        ev = np.linalg.eigvals(lin.A_full)
        fast.append(ev[int(np.argmax(np.abs(ev)))])
        maxre.append(float(np.max(ev.real)))
    fast_a = np.array(fast)
    order = np.argsort(-np.abs(fast_a))[:candidates]
    # the fastest modes, and where the frozen loop is least stable (start-up sweeps)
    cand = np.unique(np.concatenate([order, np.argsort(-np.array(maxre))[:candidates]]))
    hs = [(sampled_period(lins[j]), lins[j].t) for j in cand]
    h, th = min(hs)
    jf = int(order[0])
    mode = complex(fast_a[jf])
    zeta = -mode.real / abs(mode)
    return SampledAnalysis(
        np.array([ln.t for ln in lins]),
        fast_a,
        np.array(maxre),
        h,
        th,
        2.0 * zeta / abs(mode) if zeta > 0 else float("nan"),
        lins[jf].t,
        mode,
    )


def stepwise_run(
    scenario: Any, h: float, t_end: float, *, threshold: float | None = None, jit: bool = False
) -> dict[str, Any]:
    """Close the loop with :mod:`arftc.realtime` at sample period ``h`` up to ``t_end``
    (``jit``: the controller's step compiled, see
    :class:`~arftc.realtime.StepwiseController`).

    Diverged: a non-finite or exploding sample, or ``|y - y_r|`` beyond ``threshold``
    (default: 1 + 10 x the continuous run's largest ``|z_1|`` is up to the caller; here 5).
    """
    from ..core.buffered import Buffered
    from ..realtime import SampledPlant, StepwiseController

    thr = 5.0 if threshold is None else threshold
    ctl = StepwiseController(scenario.controller, scenario.reference, jit=jit)
    y_r = Buffered(scenario.reference.numeric(0))
    plant = SampledPlant(scenario.plant, scenario.faults, scenario.x0)
    t0 = scenario.options.t0 if hasattr(scenario.options, "t0") else 0.0
    v = ctl.reset(t0, plant.y)
    steps = int(np.ceil((t_end - t0) / h))
    worst = 0.0
    for k in range(1, steps + 1):
        tk = t0 + k * h
        try:
            y = plant.advance(tk, v)
            z1 = abs(y - float(y_r(tk)[0][0]))
            worst = max(worst, z1)
            if not np.isfinite(y) or z1 > thr:
                return {"h": h, "diverged": True, "t": tk, "max_abs_z1": worst}
            v = ctl.step(tk, y)
            if not np.all(np.isfinite(v)) or np.max(np.abs(v)) > 1e9:
                return {"h": h, "diverged": True, "t": tk, "max_abs_z1": worst}
        except (RuntimeError, ValueError):
            return {"h": h, "diverged": True, "t": tk, "max_abs_z1": worst}
    return {"h": h, "diverged": False, "t": t_end, "max_abs_z1": worst}


def check_sampled(
    scenario: Any,
    result: Any | None,
    *,
    confirm: bool = False,
    points: int = 61,
    sample_rate: float | None = 1000.0,
) -> list[Finding]:
    """Findings: fastest mode along the run, and the sampled-period estimate (confirmed with
    the step-wise API when ``confirm``); FAIL when ``1/sample_rate`` exceeds the estimate."""
    title = (
        "Linearised closed loop along the run: fastest mode, damping, largest stable sample period"
    )
    if result is None or "state" not in result.signals:
        return [
            Finding(
                "sampled",
                title,
                "UNKNOWN",
                "needs a run with its state: `arftc check SCENARIO --run`",
            )
        ]
    a = analyse_sampled(scenario, result, points)
    zeta = -a.mode.real / abs(a.mode)
    details = [
        f"linearised at {a.times.size} times of t in [{fmt(float(a.times[0]))}, {fmt(float(a.times[-1]))}] "
        "(uniform, and where u* is largest and moves fastest; Jacobian by AD)",
        f"fastest mode {a.mode.real:.4g} {'+-' if a.mode.imag else '+'} {abs(a.mode.imag):.4g}i at t = {fmt(a.t_fast)}: "
        f"|lambda| = {fmt(abs(a.mode))} rad/s, damping zeta = {fmt(zeta)}",
        f"largest real part over the run: {fmt(float(np.max(a.max_real)))} 1/s (frozen-time, adaptive "
        "modes near 0 included)",
        f"sampled-period estimate (frozen-time ZOH + RK4 map): h_max = {fmt(a.h_max)} s "
        f"({fmt(1.0 / a.h_max)} Hz), deciding time t = {fmt(a.h_time)}; rule of thumb "
        + (
            f"2 zeta/|lambda| = {fmt(a.rule_of_thumb)} s"
            if np.isfinite(a.rule_of_thumb)
            else "2 zeta/|lambda|: n/a (the fastest frozen mode is unstable)"
        ),
    ]
    numbers: dict[str, Any] = {
        "fastest_mode": [a.mode.real, a.mode.imag],
        "fastest_abs": abs(a.mode),
        "damping": zeta,
        "t_fastest": a.t_fast,
        "h_max_estimate": a.h_max,
        "h_time": a.h_time,
        "rule_of_thumb": a.rule_of_thumb,
        "max_real": float(np.max(a.max_real)),
    }
    verdict: Verdict
    if sample_rate is None:
        verdict = "UNKNOWN"
        details.append("no target sample rate given (--sample-rate HZ)")
    else:
        verdict = "PASS" if 1.0 / sample_rate <= a.h_max else "FAIL"
        details.append(
            f"target sample rate {fmt(sample_rate)} Hz (h = {fmt(1.0 / sample_rate)} s): "
            + ("inside" if verdict == "PASS" else "beyond")
            + " the estimate"
        )
    numbers["sample_rate"] = sample_rate
    if confirm:
        t_end = min(float(result.t[-1]), a.h_time + 1.0)
        below = stepwise_run(scenario, a.h_max / 2, t_end)
        above = stepwise_run(scenario, a.h_max * 2, t_end)
        numbers["confirm"] = {"below": below, "above": above}
        ok = (not below["diverged"]) and above["diverged"]
        details.append(
            f"step-wise API to t = {fmt(t_end)}: h = {fmt(below['h'])} s "
            + ("diverged" if below["diverged"] else "stable")
            + f" (max |z1| {fmt(below['max_abs_z1'])}); h = {fmt(above['h'])} s "
            + (f"diverged at t = {fmt(above['t'])}" if above["diverged"] else "stable")
            + (": estimate confirmed within a factor of 2" if ok else ": NOT confirmed")
        )
        if not ok:
            verdict = "UNKNOWN"
    summary = (
        (f"at {fmt(sample_rate)} Hz: " if sample_rate else "")
        + f"fastest mode |lambda| = {fmt(abs(a.mode))} rad/s (zeta = {fmt(zeta, 3)}); sampled controller "
        f"stable for h < ~{fmt(a.h_max, 3)} s ({fmt(1.0 / a.h_max, 3)} Hz)"
    )
    fix = (
        f"sample at {fmt(2.0 / a.h_max, 3)} Hz or faster, or lower the gains that set the fast mode "
        "(docs/stepwise.md: Gamma_mu = Gamma_nu)",
    )
    return [Finding("sampled", title, verdict, summary, tuple(details), numbers, fix)]
