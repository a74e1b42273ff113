"""The RBF approximation set against the range of y a run visited.

Eq. (8) (``f_i = W_i*^T Phi_i + eps_i`` with ``|eps_i| <= epsbar_i``) holds on a compact set
only; here that set is read as the hull of each network's centres (sect. 4: 25 nodes on
[-4, 4]). Outside it the Gaussian basis decays and the approximation error is not bounded
by the design, so the theorem's robust terms no longer cover it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .report import Finding, fmt

__all__ = ["check_rbf_domain", "rbf_domain", "time_outside"]


def rbf_domain(controller: Any) -> tuple[float, float] | None:
    """The intersection of the networks' centre hulls (``None`` without networks)."""
    nets = [r for r in getattr(controller, "rbf", ()) if r is not None]
    if not nets:
        return None
    lo = max(float(np.min(r.centers)) for r in nets)
    hi = min(float(np.max(r.centers)) for r in nets)
    return lo, hi


def time_outside(t: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float:
    """The fraction of ``[t_0, t_end]`` with ``y`` outside ``[lo, hi]`` (sample-and-hold weights)."""
    if t.size < 2:
        return float(np.any((y < lo) | (y > hi)))
    dt = np.diff(t)
    out = ((y < lo) | (y > hi))[:-1]
    return float(np.sum(dt[out]) / np.sum(dt))


def check_rbf_domain(controller: Any, result: Any | None) -> Finding:
    """PASS when the run's y stayed on the networks' set, FAIL when it left it."""
    title = "RBF approximation set (eq. 8) against the range of y the run visited"
    dom = rbf_domain(controller)
    if dom is None:
        return Finding("rbf_domain", title, "UNKNOWN", "the controller has no RBF networks")
    lo, hi = dom
    if result is None:
        return Finding(
            "rbf_domain",
            title,
            "UNKNOWN",
            f"RBF set y in [{fmt(lo)}, {fmt(hi)}]; needs a run (`--run` or a result file)",
            (),
            {"domain": [lo, hi]},
        )
    try:
        y = np.asarray(result["y"]).ravel()
    except KeyError:  # logged without y (simulation.signals): nothing to judge
        return Finding(
            "rbf_domain", title, "UNKNOWN", "the run did not log y (see simulation.signals)"
        )
    t = np.asarray(result.t)
    ok_pts = np.isfinite(y)
    t, y = t[ok_pts], y[ok_pts]
    if not y.size:
        return Finding("rbf_domain", title, "UNKNOWN", "the run has no finite sample of y")
    frac = time_outside(t, y, lo, hi)
    ymin, ymax = float(np.min(y)), float(np.max(y))
    out = (y < lo) | (y > hi)
    first = float(t[np.argmax(out)]) if out.any() else None
    ok = not out.any()
    return Finding(
        "rbf_domain",
        title,
        "PASS" if ok else "FAIL",
        f"y visited [{fmt(ymin)}, {fmt(ymax)}], RBF set [{fmt(lo)}, {fmt(hi)}]; "
        f"outside for {fmt(100 * frac, 3)} % of the time"
        + ("" if ok else f" (first at t = {fmt(first)})"),  # type: ignore[arg-type]
        (f"{t.size} logged samples over t in [{fmt(float(t[0]))}, {fmt(float(t[-1]))}]",),
        {
            "domain": [lo, hi],
            "y_min": ymin,
            "y_max": ymax,
            "fraction_outside": frac,
            "first_exit": first,
        },
        ()
        if ok
        else (
            f"widen the networks to cover [{fmt(min(ymin, lo))}, {fmt(max(ymax, hi))}] "
            "(e.g. rbf centres on that interval, same spacing)",
        ),
    )
