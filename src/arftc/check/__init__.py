"""``arftc check``: does a design satisfy the hypotheses of the paper's Theorem?

One module per check: :mod:`.dynamic_gain` (sect. 3.1, eqs. 19-26), :mod:`.assumptions`
(Assumptions 1-3), :mod:`.rbf_domain` (eq. 8 against a run), :mod:`.sampled` (the linearised
loop along a run and the largest stable sample period); :mod:`.report` formats the findings.
"""

from __future__ import annotations

from typing import Any

from .assumptions import check_assumptions
from .dynamic_gain import check_dynamic_gain
from .rbf_domain import check_rbf_domain, rbf_domain
from .report import Finding, exit_code, findings_json, format_findings
from .sampled import check_sampled

__all__ = [
    "Finding",
    "check_scenario",
    "exit_code",
    "findings_json",
    "format_findings",
    "static_findings",
]


def _y_range(scenario: Any, result: Any | None, y_range: tuple[float, float] | None):
    if y_range is not None:
        return y_range, "given"
    if result is not None:
        import numpy as np

        try:
            y = np.asarray(result["y"]).ravel()
        except KeyError:  # simulation.signals may leave y out
            y = np.empty(0)
        y = y[np.isfinite(y)]
        if y.size:
            return (float(y.min()), float(y.max())), "the range the run visited"
    dom = rbf_domain(scenario.controller)
    if dom is not None:
        return dom, "the RBF set"
    return (-10.0, 10.0), "the validation range"


def static_findings(
    scenario: Any,
    *,
    y_range: tuple[float, float] | None = None,
    mu: float = 1.0,
    result: Any | None = None,
) -> list[Finding]:
    """The checks that need no run: sect. 3.1 and Assumptions 1-3."""
    ctrl = scenario.controller
    params = getattr(ctrl, "params", None)
    dg = getattr(params, "dynamic_gain", None)
    l_const = getattr(params, "l", None)
    yr, label = _y_range(scenario, result, y_range)
    out: list[Finding] = []
    filters = getattr(ctrl, "filters", None)
    if filters is None:
        out.append(
            Finding(
                "dynamic_gain.gamma",
                "Dynamic-gain condition (sect. 3.1)",
                "UNKNOWN",
                f"controller {type(ctrl).__name__} has no K-filters",
            )
        )
    else:
        out += check_dynamic_gain(
            scenario.plant.known,
            filters.q_gain,
            dg,
            yr,
            mu=mu,
            range_label=label,
            l_const=None if l_const is None else float(l_const),
        )
    opts = scenario.options
    out += check_assumptions(
        scenario.plant, ctrl, scenario.faults, (float(opts.t0), float(opts.t_final))
    )
    return out


def check_scenario(
    scenario: Any,
    result: Any | None = None,
    *,
    y_range: tuple[float, float] | None = None,
    mu: float = 1.0,
    confirm: bool = False,
    sample_rate: float | None = 1000.0,
) -> list[Finding]:
    """Every check: the static ones, and those of a run when ``result`` is given."""
    out = static_findings(scenario, y_range=y_range, mu=mu, result=result)
    out.append(check_rbf_domain(scenario.controller, result))
    out += check_sampled(scenario, result, confirm=confirm, sample_rate=sample_rate)
    return out
