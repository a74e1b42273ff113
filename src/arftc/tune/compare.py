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

from ..config import ScenarioError
from ..core.files import write_json_atomic, write_text_atomic
from .spec import TuneSpec, read_with_sets, tune_spec_from_dict
from .study import TuneResult, run_tune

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


def compare_spec_from_dict(
    doc: Any,
    *,
    source: str = "<compare>",
    base_dir: str | Path | None = None,
    trials: int | None = None,
) -> CompareSpec:
    if not isinstance(doc, dict):
        raise ScenarioError(source, [("(document)", "expected a table")])
    problems: list[tuple[str, str]] = []
    unknown = set(doc) - {"compare", "controllers", *SHARED}
    problems += [(k, "unknown table (known: compare, controllers, " + ", ".join(SHARED) + ")")
                 for k in sorted(unknown)]  # fmt: skip
    head = doc.get("compare")
    ctrls = doc.get("controllers")
    if not isinstance(head, dict):
        problems.append(("compare", "missing: this table is required (with base)"))
    if not isinstance(ctrls, dict) or len(ctrls) < 1:
        problems.append(("controllers", "missing: give at least one [controllers.NAME] table"))
    if problems:
        raise ScenarioError(source, problems)
    assert isinstance(head, dict) and isinstance(ctrls, dict)
    name = str(head.get("name", "compare"))
    specs: dict[str, TuneSpec] = {}
    for cname, c in ctrls.items():
        where = f"controllers.{cname}"
        if not isinstance(c, dict):
            problems.append((where, "expected a table"))
            continue
        extra = set(c) - {"sign_neutral", "set", "space"}
        problems += [(f"{where}.{k}", "unknown key (known: sign_neutral, set, space)")
                     for k in sorted(extra)]  # fmt: skip
        tdoc = {k: copy.deepcopy(doc[k]) for k in SHARED if k in doc}
        tdoc["tune"] = {
            **head,
            "name": f"{name}-{cname}"[:64],
            "sign_neutral": c.get("sign_neutral", True),
        }
        tdoc["set"] = {**tdoc.get("set", {}), **c.get("set", {})}
        tdoc["space"] = c.get("space", {})
        try:
            spec = tune_spec_from_dict(tdoc, source=source, base_dir=base_dir)
            specs[cname] = spec.with_trials(trials)
        except ScenarioError as exc:
            problems += [(_where(p, cname), r) for p, r in exc.problems]
    if problems:
        raise ScenarioError(source, list(dict.fromkeys(problems)))
    return CompareSpec(name, specs, source)


def _where(path: str, cname: str) -> str:
    if path.startswith("space"):
        return f"controllers.{cname}.{path}"
    if path.startswith("tune."):
        key = path[len("tune.") :]
        return f"controllers.{cname}.{key}" if key == "sign_neutral" else f"compare.{key}"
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
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {
        name: run_tune(s, out / name, workers=workers, progress=progress, dask=dask)
        for name, s in spec.specs.items()
    }
    table = comparison_table(spec, results)
    write_json_atomic(out / "comparison.json", table)
    write_text_atomic(out / "comparison.md", compare_report(spec, table))
    return results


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
                "best": res.best if which == "tuned" else {},
            }
    any_spec = next(iter(spec.specs.values()))
    return {
        "name": spec.name,
        "metric": any_spec.objective["metric"],
        "aggregate": any_spec.objective["aggregate"],
        "trials": {n: s.trials for n, s in spec.specs.items()},
        "train": {"runs": any_spec.train.runs, "seed": any_spec.train.seed},
        "test": {"runs": any_spec.test.runs, "seed": any_spec.test.seed},
        "rows": rows,
    }


def _f(v: Any) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def compare_report(spec: CompareSpec, table: dict[str, Any]) -> str:
    """The comparison's table and protocol, every number from ``table``."""
    any_spec = next(iter(spec.specs.values()))
    lines = [
        f"# Equal-effort comparison `{table['name']}`",
        "",
        f"Every controller was tuned with {', '.join(f'{n}: {t}' for n, t in table['trials'].items())} "
        f"trials on the same {table['train']['runs']} training draws (seed {table['train']['seed']}), "
        f"the same objective ({table['aggregate']} of `{table['metric']}`) and the same |u| budget "
        f"({_f(any_spec.constraints['max_abs_u'])}), then evaluated on the same "
        f"{table['test']['runs']} held-out draws (seed {table['test']['seed']}).",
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
            f"| {r['controller']} | {r['constants']} | {_f(r['mean'])} | [{_f(lo)}, {_f(hi)}] "
            f"| {_f(r['worst'])} | {_f(r['max_abs_u'])} | {r['feasible']:.0%} |"
        )
    tuned = {r["controller"]: r for r in table["rows"].values() if r["constants"] == "tuned"}
    if len(tuned) >= 2:
        best = min(tuned.values(), key=lambda r: r["mean"])
        others = [r for r in tuned.values() if r is not best]
        overlap = any(r["ci95"][0] <= best["ci95"][1] for r in others)
        lines += [
            "",
            f"Lowest held-out mean after tuning: {best['controller']} ({_f(best['mean'])})"
            + (
                "; the 95% confidence intervals overlap, so the difference is not resolved "
                "by this many draws."
                if overlap
                else "; its 95% confidence interval lies below every other controller's."
            ),
        ]
    return "\n".join(lines) + "\n"
