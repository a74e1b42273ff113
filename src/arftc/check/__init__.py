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
    "result_mismatches",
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


def result_mismatches(scenario: Any, result: Any) -> list[tuple[str, str]]:
    """Why ``result`` is no run of ``scenario``'s loop, as ``(key, reason)`` pairs (empty:
    it may be): the plant's ``n``, ``rho`` and ``q``, the controller's type, the state's
    blocks and each logged signal's size, the run's against the scenario's.

    The checks of a run read its signals with the scenario's loop: a run of another loop
    gives findings about numbers that mean something else (a PASS of its y range), or
    none at all. Constants (and the scenario's ID) may differ: a run of the same loop.

    Parameters
    ----------
    scenario : Scenario
    result : Result

    Returns
    -------
    list of (str, str)
    """
    import numpy as np

    def table(v: Any) -> dict[str, Any]:  # (a damaged or foreign result: no table)
        return v if isinstance(v, dict) else {}

    cfg = table(result.config)
    out: list[tuple[str, str]] = []
    run_plant, run_ctrl = table(cfg.get("plant")), table(cfg.get("controller"))
    for k in ("n", "rho", "q"):
        have, want = run_plant.get(k), getattr(scenario.plant, k)
        if have != want:
            out.append((f"plant.{k}", f"{have} in the run, {want} in the scenario"))
    ctrl = table(scenario.config().get("controller")).get("type")
    if run_ctrl.get("type") != ctrl:
        out.append(
            ("controller.type", f"{run_ctrl.get('type')} in the run, {ctrl} in the scenario")
        )
    if out:  # (the loop's signals then differ as well: these say why)
        return out
    loop, q = scenario.loop, scenario.plant.q
    blocks = {k: s.stop - s.start for k, s in loop.layout.slices().items()}
    ran = table(result.meta.get("state_blocks"))  # (absent from old results: not compared)
    ran = {
        k: v[1] - v[0]
        for k, v in ran.items()
        if isinstance(v, list) and len(v) == 2 and all(type(i) is int for i in v)
    }
    for k in dict.fromkeys([*ran, *blocks]) if ran else ():
        if ran.get(k) != blocks.get(k):
            have, want = (f"{v} entries" if v else "none" for v in (ran.get(k), blocks.get(k)))
            out.append((f"state.{k}", f"{have} in the run's state, {want} in the scenario's loop"))
    sizes = dict(loop.signal_sizes) | {k: r * c for k, (r, c) in loop.layout.blocks}
    sizes |= {"fault_mode": q, "y_meas": 1, "u_cmd": q, "saturated": q}  # (sampled runs)
    for name, v in result.signals.items():
        got = int(np.prod(np.shape(v)[1:], dtype=int))
        if name in sizes and got != sizes[name] and f"state.{name}" not in dict(out):
            why = f"{got} entries in the run, {sizes[name]} in the scenario's loop"
            out.append((f"signals.{name}", why))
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
    """Every check: the static ones, and those of a run when ``result`` is given.

    Raises
    ------
    ValueError
        If ``result`` is no run of ``scenario``'s loop (:func:`result_mismatches`).
    """
    if result is not None and (bad := result_mismatches(scenario, result)):
        raise ValueError(
            f"the result is no run of scenario {scenario.id}: "
            + "; ".join(f"{k}: {why}" for k, why in bad)
        )
    out = static_findings(scenario, y_range=y_range, mu=mu, result=result)
    out.append(check_rbf_domain(scenario.controller, result))
    out += check_sampled(scenario, result, confirm=confirm, sample_rate=sample_rate)
    return out
