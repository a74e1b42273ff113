"""Assumptions 1-3 of the paper, as far as they can be checked from a scenario.

* Assumption 1 (read q - 1 stuck at most): checked on every set of actuators the fault
  schedule leaves working (healthy or partially effective): the remaining
  ``B(s) = sum_k g_k B_k(s)`` (``g_k`` = 1 healthy, ``eta_k`` partially effective, 0 stuck) must
  keep the degree m (relative degree rho) and be Hurwitz, for the schedule's ``eta`` and over the
  range ``[eta_min, 1]`` a loss of effectiveness declares. With no fault schedule, every nonempty
  set of working actuators is checked (at ``eta`` in {0.1, 0.5, 1}).
* Assumption 2: rho known (the controller is built for the plant's rho) and minimum phase
  (every ``B_k(s)`` Hurwitz).
* Assumption 3: bounded disturbances; sampled over the horizon (and over x in a box when
  ``d`` depends on x, where sampling cannot prove a bound: UNKNOWN).
"""

from __future__ import annotations

import itertools
from typing import Any

import casadi as ca
import numpy as np

from .report import Finding, Verdict, fmt

__all__ = ["check_assumptions", "hurwitz", "working_sets"]

ETA_GRID = (0.1, 0.5, 1.0)


def hurwitz(coeffs_low_to_high: np.ndarray, degree: int) -> tuple[bool, np.ndarray]:
    """``(ok, roots)``: degree ``degree`` kept (leading coefficient nonzero) and every root in
    the open left half plane."""
    c = np.asarray(coeffs_low_to_high, dtype=float)
    if abs(c[degree]) <= 1e-12 * max(1.0, float(np.max(np.abs(c)))):
        return False, np.array([])
    if degree == 0:
        return True, np.array([])
    roots = np.roots(c[: degree + 1][::-1])
    return bool(np.all(roots.real < 0)), roots


def working_sets(faults: Any, q: int) -> list[dict[str, Any]]:
    """The sets of working actuators with their gains: one entry per phase of the schedule
    (t = 0 and each onset), or every nonempty subset when the schedule has no fault."""
    out: list[dict[str, Any]] = []
    if faults is None or not faults.faults:
        for r in range(q, 0, -1):
            for subset in itertools.combinations(range(q), r):
                for etas in itertools.product(ETA_GRID, repeat=r):
                    g = np.zeros(q)
                    g[list(subset)] = etas
                    out.append({"t": None, "gains": g, "label": _label(g)})
        return out
    for t in [0.0, *faults.breakpoints(np.inf)]:
        act = faults.active(t)
        base = np.array([e.gain for e in faults.effects(t)])
        ranges: list[list[float]] = []
        for k in range(q):
            f = act.get(k)
            lo = getattr(f, "eta_min", None) if f is not None else None
            if lo is not None and base[k] > 0:
                ranges.append(sorted({max(lo, 1e-3), float(base[k]), 1.0}))
            else:
                ranges.append([float(base[k])])
        for gains in itertools.product(*ranges):
            ga = np.array(gains, dtype=float)
            out.append({"t": t, "gains": ga, "label": _label(ga)})
    return out


def _label(g: np.ndarray) -> str:
    parts = []
    for k, v in enumerate(g):
        parts.append(f"u{k + 1}:" + ("stuck" if v == 0 else "ok" if v == 1 else f"eta={v:g}"))
    return " ".join(parts)


def check_assumptions(
    plant: Any, controller: Any, faults: Any, t_range: tuple[float, float]
) -> list[Finding]:
    """Findings for Assumptions 1, 2 and 3."""
    return [
        _assumption1(plant, faults),
        _assumption2(plant, controller),
        _assumption3(plant, t_range),
    ]


def _assumption1(plant: Any, faults: Any) -> Finding:
    b = np.asarray(plant.b, dtype=float)  # (m + 1, q)
    m, q = plant.m, plant.q
    sets = working_sets(faults, q)
    bad = []
    worst = np.inf
    for s in sets:
        total = b @ s["gains"]
        ok, roots = hurwitz(total, m)
        margin = -float(np.max(roots.real)) if roots.size else abs(float(total[m]))
        worst = min(worst, margin if ok else -np.inf)
        if not ok:
            bad.append(s)
    scope = (
        "every nonempty set of working actuators, eta in {0.1, 0.5, 1} (no fault schedule given)"
        if faults is None or not faults.faults
        else "each phase of the fault schedule (t = 0 and every onset), eta over [eta_min, 1]"
    )
    details = [f"checked {len(sets)} combinations: {scope}"]
    details += [
        f"not Hurwitz / degree lost: {s['label']}"
        + ("" if s["t"] is None else f" (from t = {fmt(s['t'])})")
        + f": B(s) coefficients {np.round(b @ s['gains'], 6).tolist()}"
        for s in bad[:6]
    ]
    return Finding(
        "assumption1",
        "Assumption 1: at most q - 1 actuators stuck, and what remains keeps B(s) Hurwitz of degree m",
        "FAIL" if bad else "PASS",
        f"{len(sets) - len(bad)} of {len(sets)} combinations keep sum_k g_k B_k(s) Hurwitz of degree {m}"
        + ("" if bad else f" (smallest stability margin {fmt(worst)})"),
        tuple(details),
        {
            "combinations": len(sets),
            "failing": [{"t": s["t"], "gains": s["gains"], "label": s["label"]} for s in bad],
            "min_margin": worst if not bad else None,
        },
        tuple(
            "a fault schedule that never leaves only this set working: " + s["label"]
            for s in bad[:3]
        ),
    )


def _assumption2(plant: Any, controller: Any) -> Finding:
    b = np.asarray(plant.b, dtype=float)
    m = plant.m
    zeros = []
    ok = controller.rho == plant.rho
    for k in range(plant.q):
        hk, roots = hurwitz(b[:, k], m)
        ok = ok and hk
        zeros.append(roots)
    zs = "; ".join(
        f"B_{k + 1}: " + (", ".join(f"{z:.4g}" for z in r) if r.size else "no zeros (m = 0)")
        for k, r in enumerate(zeros)
    )
    return Finding(
        "assumption2",
        "Assumption 2: relative degree rho known, plant minimum phase (every B_k(s) Hurwitz)",
        "PASS" if ok else "FAIL",
        f"controller built for rho = {controller.rho}, plant rho = {plant.rho}; zeros: {zs}",
        (),
        # each zero as [re, im]: complex zeros (m >= 2) are the rule, and JSON has no complex
        {
            "rho": plant.rho,
            "controller_rho": controller.rho,
            "zeros": [[[float(z.real), float(z.imag)] for z in r] for r in zeros],
        },
    )


def _assumption3(plant: Any, t_range: tuple[float, float]) -> Finding:
    n = plant.n
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    d = plant.disturbance(t, x)
    depends_x = any(s.name() != "t" for s in ca.symvar(d))
    fn = ca.Function("d", [t, x], [d])
    ts = np.linspace(t_range[0], t_range[1], 4001)
    if depends_x:
        rng = np.random.default_rng(0)
        xs = rng.uniform(-10.0, 10.0, size=(n, ts.size))
    else:
        xs = np.zeros((n, ts.size))
    vals = np.abs(np.array(fn.map(ts.size)(ts.reshape(1, -1), xs)))
    sup = vals.max(axis=1)
    finite = bool(np.all(np.isfinite(vals)))
    verdict: Verdict
    if not depends_x:
        verdict = "PASS" if finite else "FAIL"
        how = f"d depends on t only: sampled on {ts.size} points of t in [{fmt(t_range[0])}, {fmt(t_range[1])}]"
    else:
        verdict = "UNKNOWN" if finite else "FAIL"
        how = (
            f"d depends on x: sampled on {ts.size} points (t, x uniform in [-10, 10]^n); "
            "a bound for all x cannot be shown by sampling"
        )
    return Finding(
        "assumption3",
        "Assumption 3: bounded disturbances |d_i| <= dbar_i",
        verdict,
        f"sup |d_i| sampled = {[fmt(float(v)) for v in sup]}",
        (
            how,
            "the approximation error eps of eq. (8) joins Delta only on the RBF set (see rbf_domain)",
        ),
        {"sup_sampled": sup, "depends_on_x": depends_x},
    )
