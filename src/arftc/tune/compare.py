"""``arftc compare``: an equal-effort comparison of controllers, each tuned the same way.

A comparison file is a tuning file whose ``[tune]`` table is called ``[compare]`` and whose
search space is given per controller::

    [compare]                 name, base, trials, seed, sampler, jit, time_limit
    [set], [train], [test], [objective], [constraints], [metrics]    shared, as in tuning
    [controllers.NAME]        sign_neutral (default true)
    [controllers.NAME.set]    overrides of this controller (e.g. "controller.type" = "RAC")
    [controllers.NAME.space."key"]   its search space

Every controller gets the same trial budget, training draws, objective, constraints and
held-out test draws. ``sign_neutral = true`` (one constant set for ``b`` and ``-b``, the
worse counts) is the protocol for a controller that does not know the control direction;
a controller that is told the sign (RAC) runs with ``sign_neutral = false``, and the
report says so: it is that controller's advantage.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from .._fields import CONFIG
from ..config import ScenarioError
from ..config.errors import join, under, validate
from ..core.files import write_json_atomic, write_text_atomic
from ..core.scheduler import scheduler_problem
from .spec import (
    Name,
    SpaceEntry,
    StudyHead,
    StudyTables,
    TuneSpec,
    read_with_sets,
    tune_spec_from_dict,
)
from .study import TuneError, TuneResult, fmt_value, run_tune

__all__ = ["CompareSpec", "compare_report", "load_compare_spec", "run_compare"]

SHARED = ("set", "train", "test", "objective", "constraints", "metrics")


@dataclass(frozen=True)
class CompareSpec:
    """One :class:`~arftc.tune.spec.TuneSpec` per controller, with equal budgets."""

    name: str
    specs: dict[str, TuneSpec]
    source: str = "<compare>"


def load_compare_spec(
    path: str | Path, *, trials: int | None = None, sets: dict[str, Any] | None = None
) -> CompareSpec:
    """Read and validate a comparison file (``FILE: key.path: reason`` on problems)."""
    doc = read_with_sets(path, "comparison file", sets)
    return compare_spec_from_dict(doc, source=str(path), base_dir=Path(path).parent, trials=trials)


class ControllerStudy(BaseModel):
    """``[controllers.NAME]``: one controller's overrides and search space.

    Attributes
    ----------
    sign_neutral : bool
        Score every draw with b and with -b, the worse counting (the controller is not told
        the sign of the control direction).
    space : table of tables
        Scenario key path -> the range or the choice of the tuned constant.
    """

    model_config = CONFIG
    sign_neutral: bool = True
    set: dict[str, Any] = Field({}, description="overrides of this controller's scenario")
    space: dict[str, SpaceEntry] = Field(..., min_length=1)


class CompareDoc(StudyTables):
    """An arftc comparison file (docs/tuning.md): every controller tuned with equal effort.

    Attributes
    ----------
    compare : table
        The study every controller gets: base scenario, budget, sampler.
    controllers : table of tables
        Per controller (its name as a study's: letters, digits, '.', '_' and '-'): its
        overrides, its search space and its sign protocol.
    """

    model_config = ConfigDict(**CONFIG, title="CompareFile")
    compare: StudyHead  # each controller's [tune] table, its sign protocol its own
    # a name of its own, checked here: it joins compare.name in each study's name (and
    # names its directory), whose problem would otherwise be blamed on compare.name
    controllers: dict[Name, ControllerStudy] = Field(..., min_length=1)


def compare_spec_from_dict(
    doc: Any,
    *,
    source: str = "<compare>",
    base_dir: str | Path | None = None,
    trials: int | None = None,
) -> CompareSpec:
    v, problems = validate(CompareDoc, doc)
    if v is None:
        raise ScenarioError(source, problems)
    name = v.compare.name
    specs: dict[str, TuneSpec] = {}
    for cname, c in v.controllers.items():
        tdoc = {k: copy.deepcopy(doc[k]) for k in SHARED if k in doc}
        tdoc["tune"] = {
            **doc["compare"],
            "name": f"{name}-{cname}"[:64],
            "sign_neutral": c.sign_neutral,
        }
        own = doc["controllers"][cname].get("set", {})
        tdoc["set"] = {**tdoc.get("set", {}), **own}
        tdoc["space"] = doc["controllers"][cname]["space"]
        try:
            spec = tune_spec_from_dict(tdoc, source=source, base_dir=base_dir)
            specs[cname] = spec.with_trials(trials)
        except ScenarioError as exc:
            problems += [(_where(p, cname, own), r) for p, r in exc.problems]
    if problems:
        raise ScenarioError(source, list(dict.fromkeys(problems)))
    return CompareSpec(name, specs, source)


def _where(path: str, cname: str, own: dict[str, Any]) -> str:
    """A problem of controller ``cname``'s tuning document as a key path of the comparison
    file (``own``: its ``[controllers.NAME.set]``, merged over the shared ``[set]``)."""
    if any(under(path, join("set", key)) for key in own):  # its own value, not the shared
        return f"controllers.{join('', cname)}.{path}"
    if path.startswith("space"):
        return f"controllers.{join('', cname)}.{path}"
    if path.startswith("tune."):
        key = path[len("tune.") :]
        where = f"controllers.{join('', cname)}" if key == "sign_neutral" else "compare"
        return f"{where}.{key}"
    if path == "tune":
        return "compare"
    return path


def run_compare(
    spec: CompareSpec,
    out: str | Path,
    *,
    workers: int = 1,
    progress: bool = True,
    dask: str | None = None,
) -> dict[str, TuneResult]:
    """Tune every controller with the same budget (``OUT/NAME/``), evaluate each on the same
    held-out draws, and write ``OUT/comparison.md`` and ``comparison.json``."""
    if dask is not None and (why := scheduler_problem(dask)) is not None:
        raise TuneError(f"--dask: {why}")  # before OUT is made
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {
        name: run_tune(s, out / name, workers=workers, progress=progress, dask=dask)
        for name, s in spec.specs.items()
    }
    table = comparison_table(spec, results)
    write_json_atomic(out / "comparison.json", table)
    write_text_atomic(out / "comparison.md", compare_report(spec, table))
    comparison_figure(table, out / "comparison.png")
    return results


#: Per-draw held-out columns of the metrics table: (key in the evaluation, label).
COLUMNS: tuple[tuple[str, str], ...] = (
    ("rms_z1_after", "post-fault RMS z1"),
    ("post_fault_peak", "post-fault peak |z1|"),
    ("recovery_time", "recovery time (s)"),
    ("control_energy", "control energy"),
    ("max_abs_u", "max abs u"),
)


def mean_ci(values: Any) -> dict[str, Any]:
    """Mean and Student-t 95% confidence interval of the finite ``values`` (``n`` of them)."""
    import numpy as np
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    n = int(v.size)
    if n == 0:
        return {"mean": math.nan, "ci95": [math.nan, math.nan], "n": 0}
    mean = float(v.mean())
    half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": mean, "ci95": [mean - half, mean + half], "n": n}


def wilson(successes: int, n: int) -> list[float]:
    """The Wilson 95% interval of a success rate ``successes / n``."""
    if n == 0:
        return [math.nan, math.nan]
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def held_out_columns(ev: dict[str, Any]) -> dict[str, Any]:
    """The metrics table's cells of one held-out evaluation: each column's mean and 95% CI
    over the feasible draws, and the success rate (feasible share) with its Wilson interval."""
    ok = ev.get("feasible_runs") or [False] * int(ev.get("draws", 0))
    cols: dict[str, Any] = {}
    for key, _ in COLUMNS:
        vals = ev.get(key) or []
        cols[key] = mean_ci([v for v, f in zip(vals, ok, strict=False) if f])
    rec = [v for v, f in zip(ev.get("recovery_time") or [], ok, strict=False) if f]
    cols["recovery_time"]["never"] = sum(1 for v in rec if v == math.inf)
    k = sum(bool(f) for f in ok)
    cols["success"] = {"rate": k / len(ok) if ok else math.nan, "ci95": wilson(k, len(ok)),
                       "k": k, "n": len(ok)}  # fmt: skip
    return cols


def comparison_table(spec: CompareSpec, results: dict[str, TuneResult]) -> dict[str, Any]:
    rows = {}
    for name, res in results.items():
        s = spec.specs[name]
        for which, ev in (("tuned", res.test), ("base", res.baseline)):
            rows[f"{name} ({which})"] = {
                "controller": name,
                "constants": which,
                "sign_neutral": s.sign_neutral,
                "mean": ev["mean"],
                "ci95": ev["ci95"],
                "worst": ev["worst"],
                "feasible": ev["feasible"],
                "max_abs_u": max(ev["max_abs_u"], default=math.nan),
                "columns": held_out_columns(ev),
                "best": res.best if which == "tuned" else {},
            }
    any_spec = next(iter(spec.specs.values()))
    return {
        "name": spec.name,
        "metric": any_spec.objective["metric"],
        "aggregate": any_spec.objective["aggregate"],
        # the trials each study ran (finished or pruned), not its budget: a study resumed
        # with a lower --trials keeps the trials it had
        "trials": {
            n: int(r.counts.get("complete", 0) + r.counts.get("pruned", 0))
            for n, r in results.items()
        },
        "budget": {n: s.trials for n, s in spec.specs.items()},
        "train": {"runs": any_spec.train.runs, "seed": any_spec.train.seed},
        "test": {"runs": any_spec.test.runs, "seed": any_spec.test.seed},
        "rows": rows,
    }


def compare_report(spec: CompareSpec, table: dict[str, Any]) -> str:
    """The comparison's table and protocol, every number from ``table``."""
    any_spec = next(iter(spec.specs.values()))
    lines = [
        f"# Equal-effort comparison `{table['name']}`",
        "",
        f"Every controller was tuned with {', '.join(f'{n}: {t}' for n, t in table['trials'].items())} "
        f"trials on the same {table['train']['runs']} training draws (seed {table['train']['seed']}), "
        f"the same objective ({table['aggregate']} of `{table['metric']}`) and the same |u| budget "
        f"({fmt_value(any_spec.constraints['max_abs_u'])}), then evaluated on the same "
        f"{table['test']['runs']} held-out draws (seed {table['test']['seed']}).",
        "",
    ]
    if len(set(table["trials"].values())) > 1:
        most = max(table["trials"].values())
        lines += [
            "**The effort was not equal**: the studies ran different numbers of trials (a "
            "study resumed with a lower `--trials` keeps the trials it ran); run the "
            f"comparison again with `--trials {most}` to even them.",
            "",
        ]
    told = [n for n, s in spec.specs.items() if not s.sign_neutral]
    blind = [n for n, s in spec.specs.items() if s.sign_neutral]
    if blind:
        lines.append(
            f"Sign-neutral (one constant set for b and -b, the worse counts): {', '.join(blind)}."
        )
    if told:
        lines.append(
            f"Told the true sign of the control direction (evaluated with b only; their "
            f"advantage): {', '.join(told)}."
        )
    lines += [
        "",
        "| controller | constants | held-out mean | 95% CI | worst | max abs u | feasible |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in table["rows"].values():
        lo, hi = r["ci95"]
        lines.append(
            f"| {r['controller']} | {r['constants']} | {fmt_value(r['mean'])} | [{fmt_value(lo)}, {fmt_value(hi)}] "
            f"| {fmt_value(r['worst'])} | {fmt_value(r['max_abs_u'])} | {r['feasible']:.0%} |"
        )
    lines += metrics_table(table)
    tuned = {r["controller"]: r for r in table["rows"].values() if r["constants"] == "tuned"}
    lines += conclusions(tuned)
    lines += lowest_mean(tuned, table["test"]["runs"])
    return "\n".join(lines) + "\n"


def _has_ci(r: dict[str, Any]) -> bool:
    return all(math.isfinite(b) for b in r["ci95"])


def lowest_mean(tuned: dict[str, dict[str, Any]], draws: int) -> list[str]:
    """The verdict on the lowest held-out mean after tuning, from finite 95% CIs only.

    With fewer than 2 held-out draws (or a non-finite score) a row has no confidence
    interval, and then nothing is resolved: a comparison with a missing bound is no evidence.
    """
    ranked = [r for r in tuned.values() if math.isfinite(r["mean"])]
    if len(tuned) < 2 or not ranked:
        return []
    best = min(ranked, key=lambda r: r["mean"])
    others = [r for r in tuned.values() if r is not best]
    head = f"Lowest held-out mean after tuning: {best['controller']} ({fmt_value(best['mean'])})"
    missing = [r["controller"] for r in [best, *others] if not _has_ci(r)]
    if missing and draws < 2:
        why = f"not resolved: no 95% confidence interval from {draws} held-out draw"
    elif missing:
        why = f"not resolved: no 95% confidence interval for {', '.join(missing)}"
    elif any(r["ci95"][0] <= best["ci95"][1] for r in others):
        why = (
            "the 95% confidence intervals overlap, so the difference is not resolved by "
            "this many draws"
        )
    else:
        why = "its 95% confidence interval lies below every other controller's"
    return ["", f"{head}; {why}."]


def _cell(c: dict[str, Any]) -> str:
    lo, hi = c["ci95"]
    return f"{fmt_value(c['mean'])} [{fmt_value(lo)}, {fmt_value(hi)}]"


def metrics_table(table: dict[str, Any]) -> list[str]:
    """The held-out metrics of every row: mean [95% CI] over its feasible draws, success rate."""
    rows = [r for r in table["rows"].values() if "columns" in r]
    if not rows:
        return []
    head = " | ".join(label for _, label in COLUMNS)
    out = [
        "",
        "## Held-out metrics",
        "",
        "Mean [Student-t 95% CI] over the feasible held-out draws (of the worse sign when "
        "sign-neutral); success = feasible share with its Wilson 95% interval; recovery time "
        "counts the draws that recovered (the others never fell back below the threshold).",
        "",
        f"| controller | constants | {head} | success |",
        "|---|---|" + "---|" * len(COLUMNS) + "---|",
    ]
    for r in rows:
        c = r["columns"]
        cells = []
        for key, _ in COLUMNS:
            cell = _cell(c[key])
            if key == "recovery_time" and c[key].get("never"):
                cell += f" ({c[key]['never']} never)"
            cells.append(cell)
        s = c["success"]
        succ = f"{s['k']}/{s['n']} [{fmt_value(s['ci95'][0])}, {fmt_value(s['ci95'][1])}]"
        out.append(f"| {r['controller']} | {r['constants']} | {' | '.join(cells)} | {succ} |")
    return out


def _versus(a: dict[str, Any], ref: dict[str, Any]) -> str:
    """``a`` against ``ref`` for one column: the ratio of means and whether the CIs separate."""
    if not (a["n"] and ref["n"]) or not math.isfinite(ref["mean"]) or ref["mean"] == 0:
        return "not comparable (no feasible draws)"
    ratio = a["mean"] / ref["mean"]
    (alo, ahi), (rlo, rhi) = a["ci95"], ref["ci95"]
    if not (_has_ci(a) and _has_ci(ref)):  # a missing bound neither overlaps nor separates
        n = min(x["n"] for x in (a, ref) if not _has_ci(x))
        verdict = f"not resolved: no 95% CI from {n} feasible draw{'s' if n != 1 else ''}"
    elif alo > rhi:
        verdict = "higher, the 95% CIs do not overlap"
    elif ahi < rlo:
        verdict = "lower, the 95% CIs do not overlap"
    else:
        verdict = "the 95% CIs overlap: not resolved by these draws"
    return f"{ratio:.3g}x ({verdict})"


def conclusions(tuned: dict[str, dict[str, Any]]) -> list[str]:
    """Each tuned controller against the first one listed (the reference), from the numbers."""
    rows = [r for r in tuned.values() if "columns" in r]
    if len(rows) < 2:
        return []
    ref, others = rows[0], rows[1:]
    rc = ref["columns"]
    out = ["", f"## Against `{ref['controller']}` (the first controller listed, tuned)", ""]
    for r in others:
        c = r["columns"]
        s, rs = c["success"], rc["success"]
        out.append(
            f"- `{r['controller']}`: post-fault RMS z1 {_versus(c['rms_z1_after'], rc['rms_z1_after'])}; "
            f"peak {_versus(c['post_fault_peak'], rc['post_fault_peak'])}; control energy "
            f"{_versus(c['control_energy'], rc['control_energy'])}; success {s['k']}/{s['n']} "
            f"against {rs['k']}/{rs['n']}."
        )
    return out


def comparison_figure(table: dict[str, Any], path: Path) -> None:
    """Bars of the tuned rows' held-out metrics with their 95% CIs (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..core.files import atomic_path

    rows = [r for r in table["rows"].values() if r["constants"] == "tuned" and "columns" in r]
    if not rows:
        return
    names = [r["controller"] for r in rows]
    keys = [*COLUMNS, ("success", "success rate")]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    x = np.arange(len(rows))
    for ax, (key, label) in zip(axes.ravel(), keys, strict=True):
        cells = [r["columns"][key] for r in rows]
        mid = np.array([c["rate" if key == "success" else "mean"] for c in cells], dtype=float)
        lo = np.array([c["ci95"][0] for c in cells], dtype=float)
        hi = np.array([c["ci95"][1] for c in cells], dtype=float)
        # clipped: a Wilson bound at a rate of 1 can round to just below it
        err = np.clip(np.vstack([np.nan_to_num(mid - lo), np.nan_to_num(hi - mid)]), 0.0, None)
        ax.bar(x, np.nan_to_num(mid), yerr=err, capsize=3, color="tab:blue", alpha=0.8)
        ax.set_xticks(x, names, rotation=35, ha="right", fontsize=8)
        ax.set_title(label, fontsize=10)
        if key != "success" and np.all(mid[np.isfinite(mid)] > 0) and np.any(np.isfinite(mid)):
            ax.set_yscale("log")
    fig.suptitle(f"{table['name']}: held-out metrics of the tuned constants (95% CI)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
