"""Batched runs: throughput for 1 and 2 workers and batch sizes 1, 8 and 64, and agreement.

The members are Case 2 runs (60 s) of the campaign family of ``examples/campaign_case2.toml``
(stuck value, onset, amplitude and b2 drawn), ARFTC and RAC on each draw, each built from
its scenario document as a campaign builds it (validation and loop building included in
the times). A *batch* of size B is one :func:`~arftc.simulate.batch.simulate_batch` call
over B runs (``simulation.method = "dopri5"``; its lanes are refilled as runs finish);
batch size 1 is one call per run. Workers: 1 is this process; 2 is a
``ProcessPoolExecutor`` of 2 (worker start-up included), each worker taking whole batches.

Agreement: for the first draws, each batched run against the one-run path with the
library's default settings (CVODES Adams, rtol 1e-6, atol 1e-8, JIT) and against a tight
reference (CVODES, rtol 1e-11, atol 1e-13): same statuses, and each metric's largest
relative difference ``|a - b| / max(1, |b|)``.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import time
from typing import Any

import numpy as np

from arftc.campaign.spec import spec_from_dict
from arftc.metrics import fault_metrics
from arftc.simulate.batch import Job, simulate_batch

METRICS = (
    "rms_z1_after",
    "max_z1_after",
    "rms_z1_settled",
    "post_fault_peak",
    "iae",
    "itae",
    "control_energy",
)

CAMPAIGN = {
    "campaign": {"name": "bench", "base": "paper-case2-v1", "seed": 20240611, "runs": 10000},
    "set": {"simulation.t_final": 60.0},
    "draws": {
        "faults[0].onset": {"dist": "uniform", "low": 20.0, "high": 40.0},
        "faults[0].value": {"dist": "uniform", "low": 3.0, "high": 9.0},
        "faults[0].amplitudes[0]": {
            "dist": "truncnormal", "mean": 2.0, "std": 1.0, "low": 0.0, "high": 4.0,
        },
        "plant.b[0][1]": {"dist": "uniform", "low": 0.15, "high": 0.6},
    },
    "variants": {"ARFTC": {}, "RAC": {"controller.type": "RAC"}},
}  # fmt: skip

_SPEC: Any = None


def _spec() -> Any:
    global _SPEC
    if _SPEC is None:
        _SPEC = spec_from_dict(CAMPAIGN, source="bench", probe=False)
    return _SPEC


def _items(n: int) -> list[tuple[int, str]]:
    """``n`` runs: draws 0, 1, ... with both variants."""
    return [(i // 2, ("ARFTC", "RAC")[i % 2]) for i in range(n)]


def _metrics(sc: Any, r: Any) -> dict[str, float | str]:
    """The run's metrics, its status (a string) among them."""
    row: dict[str, float | str] = {"ok": float(r.ok), "steps": float(r.meta.get("n_steps", 0))}
    if r.t.size >= 2:
        m = dataclasses.asdict(fault_metrics(r.t, r.z1, r["u"], sc.faults.first_onset))
        row |= {k: float(m[k]) for k in METRICS}
    row["status"] = r.status.value
    return row


def _lean(sc: Any, options: dict[str, Any]) -> Any:
    """``sc`` with ``options``, logging only what a campaign worker logs (its record's)."""
    from arftc.campaign.runner import record_signals

    opts = dataclasses.replace(sc.options, signals=record_signals(sc.loop), **options)
    return dataclasses.replace(sc, options=opts)


def run_batch(items: list[tuple[int, str]], **options: Any) -> list[dict[str, float | str]]:
    """Build the runs' scenarios and simulate them in one batch, logging what a campaign
    worker logs; their metrics."""
    spec = _spec()
    scs = [_lean(spec.scenario(run_id, variant), options) for run_id, variant in items]
    jobs = [Job(sc.loop, np.asarray(sc.x0), sc.options) for sc in scs]
    return [_metrics(sc, r) for sc, r in zip(scs, simulate_batch(jobs), strict=True)]


def run_single(items: list[tuple[int, str]], **options: Any) -> list[dict[str, float | str]]:
    """The one-run path (``Scenario.run``), run by run."""
    spec = _spec()
    out = []
    for run_id, variant in items:
        sc = _lean(spec.scenario(run_id, variant), options)
        out.append(_metrics(sc, sc.run()))
    return out


def _chunks(items: list[Any], size: int) -> list[list[Any]]:
    return [items[k : k + size] for k in range(0, len(items), size)]


def throughput(n: int, workers: int, batch: int, budget: float | None) -> dict[str, Any]:
    """Simulations per second over ``n`` runs in batches of ``batch`` on ``workers``."""
    items = _items(n)
    chunks = _chunks(items, batch)
    t0 = time.perf_counter()
    done: list[dict[str, float | str]] = []
    if workers == 1:
        for c in chunks:
            done += run_batch(c, method="dopri5")
            if budget is not None and time.perf_counter() - t0 > budget:
                break
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as ex:
            futs = [ex.submit(run_batch, c, method="dopri5") for c in chunks]
            try:
                for f in cf.as_completed(futs, timeout=budget):
                    done += f.result()
            except cf.TimeoutError:
                for f in futs:
                    f.cancel()
                done += [r for f in futs if f.done() and not f.cancelled() for r in f.result()]
    wall = time.perf_counter() - t0
    return {
        "workers": workers,
        "batch": batch,
        "runs": len(done),
        "wall": wall,
        "sims_per_s": len(done) / wall,
        "statuses": {s: sum(r["status"] == s for r in done) for s in {r["status"] for r in done}},
    }


def agreement(n: int) -> dict[str, Any]:
    """Batched runs against the one-run path (CVODES defaults) and a tight reference."""
    items = _items(n)
    batched = run_batch(items, method="dopri5")
    default = run_single(items, method="cvodes", jit=True)
    tight = run_single(items, method="cvodes", jit=True, rtol=1e-11, atol=1e-13)

    def worst(a: list[dict], b: list[dict]) -> dict[str, float]:
        both = [(x, y) for x, y in zip(a, b, strict=True) if x["ok"] and y["ok"]]
        return {
            k: max(abs(x[k] - y[k]) / max(1.0, abs(y[k])) for x, y in both) if both else np.nan
            for k in METRICS
        }

    return {
        "runs": n,
        "same_status_vs_default": all(
            x["status"] == y["status"] for x, y in zip(batched, default, strict=True)
        ),
        "same_status_vs_tight": all(
            x["status"] == y["status"] for x, y in zip(batched, tight, strict=True)
        ),
        "batched_vs_default": worst(batched, default),
        "batched_vs_tight": worst(batched, tight),
        "default_vs_tight": worst(default, tight),
        "steps_batched_mean": float(np.mean([r["steps"] for r in batched])),
        "steps_default_mean": float(np.mean([r["steps"] for r in default])),
    }


def breakdown(n: int = 16) -> dict[str, Any]:
    """Where a batch of ``n`` runs spends its time (cProfile, one worker): building the
    scenarios and loops, the compiled integration (``integrate_lanes``' own time: the C
    calls), the signals on the output grid, the rest; per run and as shares."""
    import cProfile
    import pstats

    items = _items(n)
    run_batch(items[:2], method="dopri5")  # warm
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    run_batch(items, method="dopri5")
    prof.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(prof).stats  # type: ignore[attr-defined]

    def cum(name: str, own: bool = False, where: str = "") -> float:
        keys = [k for k in st if k[2] == name and k[0].endswith(where)]
        return sum(st[k][2 if own else 3] for k in keys)

    terms = {
        "build (scenario, loop)": cum("scenario", where="spec.py"),
        "integration (compiled)": cum("call", own=True, where="dopri5.py"),
        "signals": cum("_signals"),
    }
    terms["rest (Python, metrics)"] = max(0.0, wall - sum(terms.values()))
    return {
        "runs": n,
        "wall": wall,
        "per_run_s": {k: v / n for k, v in terms.items()},
        "shares": {k: v / wall for k, v in terms.items()},
    }


def build_memo(n: int = 32) -> dict[str, Any]:
    """Building ``n`` runs' scenarios and loops (validation, plant checks, controller law,
    closed-loop right-hand side and signals) as a campaign worker does, with the memo of
    equal builds (:mod:`arftc.core.memo`) and without it, in this process; per run."""
    from arftc.core.memo import BUILDS

    spec, items = _spec(), _items(n)

    def build_all() -> float:
        t0 = time.perf_counter()
        for r, v in items:
            _ = spec.scenario(r, v).loop.outputs
        return (time.perf_counter() - t0) / n

    with BUILDS.disabled():
        build_all()  # warm the other caches alike
        without = build_all()
    BUILDS.clear()
    with_memo = build_all()
    return {"runs": n, "without_memo_s": without, "with_memo_s": with_memo,
            "speedup": without / with_memo}  # fmt: skip


def lane_cost() -> dict[str, Any]:
    """CPU cost of the lane builds on one 60 s Case 3 run: per evaluation of the
    right-hand side over the lanes and per lane, the steps, and the floor of a run
    (evaluations x cost per evaluation) against its integration time."""
    from arftc.scenarios.paper import paper_scenario
    from arftc.simulate.batch import _lane
    from arftc.simulate.dopri5 import LANES, integrate_lanes, lane_library
    from arftc.simulate.integrate import SimulationOptions, lean_rhs

    sc = paper_scenario(3)
    opts = SimulationOptions(method="dopri5")
    job = Job(sc.loop, np.asarray(sc.x0), opts)
    lane, _ = _lane(job)
    out: dict[str, Any] = {}
    for L in (1, LANES):
        lib = lane_library(lean_rhs(sc.loop), sc.loop.structure_key, L)
        run = functools.partial(
            integrate_lanes,
            lib,
            [lane] * L,
            rtol=opts.rtol,
            atol=opts.atol,
            max_state=opts.max_state,
            max_interval_steps=10**6,
        )
        run()  # warm
        t0 = time.process_time()
        res, nfev = run()
        cpu = time.process_time() - t0
        out[f"lanes_{L}"] = {
            "cpu_per_run": cpu / L,
            "steps": res[0].n_steps,
            "rejected": res[0].n_rejected,
            "evaluations": nfev,
            "us_per_evaluation": 1e6 * cpu / nfev,
            "us_per_lane_evaluation": 1e6 * cpu / nfev / L,
        }
    return out


def compare(
    sizes: tuple[int, ...] = (1, 8, 64),
    *,
    n: int = 128,
    agree: int = 8,
    budget: float | None = None,
    log: Any = print,
) -> dict[str, Any]:
    """The throughput matrix (workers 1 and 2 x ``sizes``) and the agreement check."""
    run_batch(_items(2), method="dopri5")  # warm: compile the lane builds and signals
    run_batch(_items(1), method="dopri5")
    res: dict[str, Any] = {"n": n, "case": 2, "t_final": 60.0, "rows": []}
    for workers in (1, 2):
        for b in sizes:
            row = throughput(n, workers, b, budget)
            res["rows"].append(row)
            log(
                f"  workers {workers}, batch {b:3d}: {row['runs']} runs in {row['wall']:.1f} s "
                f"= {row['sims_per_s']:.2f} sims/s {row['statuses']}"
            )
    res["breakdown"] = breakdown()
    b = res["breakdown"]
    log(
        f"  breakdown of a batch of {b['runs']}: {b['wall'] / b['runs']:.3f} s per run = "
        + ", ".join(f"{k} {1e3 * v:.0f} ms" for k, v in b["per_run_s"].items())
    )
    res["build_memo"] = m = build_memo()
    log(
        f"  building a run (scenario and loop): {1e3 * m['without_memo_s']:.1f} ms afresh, "
        f"{1e3 * m['with_memo_s']:.1f} ms with the memo of equal builds: {m['speedup']:.2f}x"
    )
    res["lane_cost"] = lane_cost()
    for k, v in res["lane_cost"].items():
        log(
            f"  {k}: {v['cpu_per_run']:.3f} CPU s per Case 3 run, {v['steps']} steps, "
            f"{v['us_per_evaluation']:.2f} us per evaluation ({v['us_per_lane_evaluation']:.2f} "
            "per lane)"
        )
    res["agreement"] = agreement(agree)
    a = res["agreement"]
    log(
        f"  agreement over {agree} runs: same statuses {a['same_status_vs_default']}; "
        f"largest relative metric difference batched vs default "
        f"{max(a['batched_vs_default'].values()):.1e}, batched vs tight "
        f"{max(a['batched_vs_tight'].values()):.1e}, default vs tight "
        f"{max(a['default_vs_tight'].values()):.1e}"
    )
    return res
