"""One training or test run of a trial's constants, scored; and the aggregate over a draw set."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..campaign.spec import CampaignSpec
from ..config import apply_overrides, scenario_from_dict
from ..metrics import fault_metrics
from ..scenarios.scenario import run_scenarios

__all__ = ["RunScore", "aggregate", "evaluate_run", "evaluate_runs", "trial_spec"]


@dataclass(frozen=True)
class RunScore:
    """The score of one run: ``metric + control_weight * control_energy``, or a graded penalty.

    An infeasible run scores ``penalty * (1 + v)``, ``v`` in [0, 1] the violation: the
    share of the horizon it did not complete plus ``log10(max|u| / budget)`` when over the
    |u| budget, capped at 1; a run that could not be built or measured scores
    ``2 * penalty``. Graded, so a sampler can move towards feasibility when no trial is
    feasible yet (a flat penalty gives it nothing to learn from).

    Attributes
    ----------
    run_id, sign : int
        The draw and the sign of ``b`` it ran with (``-1``: ``b`` negated).
    status : str
        The simulation status (``ok``, ``diverged``, ...) or ``error``.
    score : float
        What the objective aggregates (the graded penalty when the run failed or broke a
        constraint).
    metric, control_energy, max_abs_u : float
        The raw numbers (``nan`` when the run could not be measured).
    feasible : bool
        ``ok`` and within every constraint.
    rms_z1_after, post_fault_peak, recovery_time : float
        Those fault metrics of the run (``nan`` when it could not be measured), for the
        held-out tables of ``arftc compare``.
    """

    run_id: int
    sign: int
    status: str
    score: float
    metric: float
    control_energy: float
    max_abs_u: float
    feasible: bool
    wall_time: float
    message: str = ""
    rms_z1_after: float = math.nan
    post_fault_peak: float = math.nan
    recovery_time: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def trial_spec(spec: CampaignSpec, overrides: dict[str, Any]) -> CampaignSpec:
    """``spec`` whose one variant, ``"trial"``, carries ``overrides`` (a trial's constants)."""
    return replace(spec, doc={**spec.doc, "variants": {"trial": dict(overrides)}})


def evaluate_run(
    spec: CampaignSpec,
    run_id: int,
    overrides: dict[str, Any],
    *,
    objective: dict[str, Any],
    constraints: dict[str, Any],
    sign: int = 1,
) -> RunScore:
    """Simulate draw ``run_id`` with the constants ``overrides`` and score it (never raises
    for the run's own problems: a failed build or simulation scores the penalty)."""
    return evaluate_runs(
        spec, [(run_id, sign)], overrides, objective=objective, constraints=constraints
    )[0]


def evaluate_runs(
    spec: CampaignSpec,
    items: list[tuple[int, int]],
    overrides: dict[str, Any],
    *,
    objective: dict[str, Any],
    constraints: dict[str, Any],
) -> list[RunScore]:
    """:func:`evaluate_run` of each ``(run_id, sign)``; the runs with ``simulation.method =
    "dopri5"`` are integrated together (:func:`~arftc.simulate.batch.simulate_batch`), which
    gives each the same result as alone."""
    wall0 = time.perf_counter()
    built: list[Any] = []
    for run_id, sign in items:
        try:
            doc = trial_spec(spec, overrides).scenario_doc(run_id, "trial")
            if sign < 0:
                b = np.asarray(doc["plant"]["b"], dtype=float)
                doc = apply_overrides(doc, {"plant.b": (-b).tolist()})
            sc = scenario_from_dict(doc, source=f"{spec.source} (run {run_id})")
            _ = sc.loop
            built.append(sc)
        except Exception as exc:  # a bad value of a constant, a library error: scored
            built.append(exc)
    ready = [i for i, sc in enumerate(built) if not isinstance(sc, Exception)]
    runs = [(built[i], built[i].options, spec.seed_of(items[i][0])) for i in ready]
    results: list[Any] = [None] * len(items)
    for i, r in zip(ready, run_scenarios(runs), strict=True):
        results[i] = r
    share = (time.perf_counter() - wall0) / max(1, len(items))
    return [
        _score(sc, res, run_id, sign, share, objective, constraints, spec)
        for (run_id, sign), sc, res in zip(items, built, results, strict=True)
    ]


def _score(
    sc: Any,
    result: Any,
    run_id: int,
    sign: int,
    wall: float,
    objective: dict[str, Any],
    constraints: dict[str, Any],
    spec: CampaignSpec,
) -> RunScore:
    penalty = float(constraints["penalty"])
    nan = math.nan

    def fail(status: str, message: str) -> RunScore:
        score = 2.0 * penalty  # the worst grade: nothing could be measured
        return RunScore(run_id, sign, status, score, nan, nan, nan, False, wall, message[:500])

    err = sc if isinstance(sc, Exception) else result if isinstance(result, Exception) else None
    if err is not None:
        return fail("error", " ".join(f"{type(err).__name__}: {err}".split()))
    m = spec.metrics
    fm = None
    if result.t.size >= 2:
        try:
            fm = fault_metrics(
                result.t,
                result.z1,
                result["u"],
                sc.faults.first_onset,
                **m,
            )
        except ValueError:
            fm = None
    if fm is None:
        return fail(result.status.value, result.failure.message if result.failure else "too short")
    metric = float(getattr(fm, objective["metric"]))
    energy = float(fm.control_energy)
    umax = float(max(fm.max_abs_u)) if fm.max_abs_u else 0.0
    budget = constraints.get("max_abs_u")
    feasible = bool(
        result.ok and math.isfinite(metric) and (budget is None or umax <= float(budget))
    )
    if feasible:
        score = metric + float(objective["control_weight"]) * energy
    else:
        opts = sc.options
        missing = 1.0 - (float(result.t[-1]) - opts.t0) / (opts.t_final - opts.t0)
        over = math.log10(umax / float(budget)) if budget is not None and umax > budget else 0.0
        score = penalty * (1.0 + min(1.0, max(0.0, missing) + over))
    msg = "" if feasible else (result.failure.message if result.failure else "over the |u| budget")
    return RunScore(
        run_id, sign, result.status.value, score, metric, energy, umax, feasible, wall, msg[:500],
        rms_z1_after=float(fm.rms_z1_after),
        post_fault_peak=float(fm.post_fault_peak),
        recovery_time=float(fm.recovery_time),
    )  # fmt: skip


def aggregate(scores: list[float], how: str) -> float:
    """``mean`` or ``worst`` (max) of the run scores."""
    if not scores:
        return math.nan
    return float(np.max(scores)) if how == "worst" else float(np.mean(scores))
