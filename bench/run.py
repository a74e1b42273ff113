"""Benchmarks of the arftc library against a NumPy/SciPy reference and python-control.

How to run (repository root, the project's venv; python-control >= 0.10 for the
python-control rows: ``pip install "control>=0.10"``)::

    python bench/run.py --quick                   # fewer repeats, N = 20 campaign runs
    python bench/run.py                           # default: N = 200, memory 100 vs 1000 runs
    python bench/run.py --full                    # no campaign time cap, memory up to 10000
    python bench/run.py --only single,startup     # some sections (listed below)
    python bench/run.py --out bench/results.json  # where the JSON goes (default)

Run nothing else CPU-heavy meanwhile (the pool section uses both cores of the 2-core
development machine; the script warns when the load average is already up). Wall times
there, library with its JIT path: ``--quick`` ~3 min (4.5 min when another job holds a
core), default ~6-7 min (the python-control interconnect run alone 35-55 s, the 1100
memory-loop runs ~2 min: ``--only memory`` runs that section by itself).

Sections (all times ``time.perf_counter`` wall seconds, medians over repeats after a warm-up):

single
    One 60 s Case 3 run (fault at 30 s + disturbances; 172 states). The library with its
    default settings and with the other settings tried here (CVODES Adams/BDF, fixed-step
    RK, larger ``chunk``; the JIT ones when ``SimulationOptions`` has a ``jit`` field), each
    with max |y - y_tight| against a library run at rtol 1e-10, atol 1e-12; "fastest" is the
    fastest setting with max |y - y_tight| <= ``ACCURACY`` (2e-5: the accuracy class of the
    default settings and of the NumPy/SciPy reference). Then the NumPy/SciPy reference
    (``bench/reference_numpy.py``, ``solve_ivp`` RK45, rtol 1e-6, atol 1e-8, restarted at
    the onset) and the two python-control models of ``bench/control_models.py`` (one
    ``nlsys``; plant + controller ``interconnect``; ``input_output_response``, same
    tolerances, the fault as a time test in the plant). Ratios = their time / library time.
startup
    Fresh interpreters: ``python -c pass``, ``python -c "import arftc"``, and import + build
    + first run of ``paper_scenario(3)`` (also with ``jit=True``, cold and warm disk cache).
campaign
    N runs of Case 2 (60 s) with the stuck value spread over [4, 8], keeping only
    ``fault_metrics``: a plain loop in this process, then ``ProcessPoolExecutor`` over 2
    workers (worker start-up included), with the fastest setting of ``single`` (the JIT one
    when ``single`` is not run) and with the default settings. Without ``--full`` each mode
    stops taking new runs after ``CAMPAIGN_BUDGET`` (20) s; runs/s = completed runs / wall.
memory
    Peak RSS (``resource.getrusage(RUSAGE_SELF).ru_maxrss``, plus VmRSS after the first run
    and at the end) of a child process looping over 100 and 1000 runs (quick: 20 and 100;
    ``--full`` adds 10000) with the campaign's fastest setting, each t_final = 10 s with the
    onset moved to 5 s (so every run has its fault), stuck value varied, metrics kept.
costmodel
    ``bench/cost_model.py``: the right-hand side's graph (operations per evaluation as built,
    after ``casadi.cse`` and after ``simplify`` + cse), its CPU cost per evaluation (VM and
    compiled C at -O1 / -O3 / -O3 -march=native), the cost model of one 60 s Case 3 run
    (steps x cost per evaluation + CVODES + signal logging + setup + Python, each term's
    share, the floor ``n_fevals x c_eval``), and what sets the step count: the fastest
    eigenvalue of the RHS Jacobian along the run and the steps for one-constant changes
    (Gamma_mu, c, the K-filter q, the dynamic gain, rtol); findings in docs/performance.md.
batch
    ``bench/batch.py``: the Case 2 campaign family (ARFTC and RAC on drawn onsets, stuck
    values, amplitudes and b2; scenarios built as a campaign builds them) through
    ``simulate_batch`` (``method = "dopri5"``) for 1 and 2 workers and batch sizes 1, 8, 64:
    simulations per second; and the agreement of the batched runs with the one-run path
    (CVODES defaults) and a tight reference (statuses, largest relative metric differences).
tuning
    A tuning study: Case 2 runs with a new Gamma_mu = Gamma_nu each (a fresh disk cache),
    with CVODES + JIT and with dopri5: trials per minute and the number of compiles (once
    per structure: the design constants are runtime parameters).
probe
    Reading a campaign file whose draws are a grid of onsets (200 values; quick: 50) x 2
    variants (ARFTC, RAC): ``load_spec`` builds and checks each variant's scenario for
    every grid value before any run. With the build memo (a fresh one) and without it
    (``BUILDS.disabled()``); ms per grid cell and the ratio, in the same run.
stepwise
    The step-wise API of a real loop (``arftc.realtime``) on Case 2 at 1 kHz: microseconds per
    ``StepwiseController.step`` (buffered calls, then also ``jit=True``) and per
    ``SampledPlant.advance``, against the baseline of the same run: the controller's RK4 step
    and commands called as plain ``casadi.Function`` calls (NumPy in, DM out), as before the
    buffers. Medians of 5 blocks of 1,000 steps from one state.
breakdown
    Where a library run spends its time: the integration alone (CVODES on ``loop.rhs``,
    with its step and RHS-evaluation counts), the signal logging, the cost of one RHS
    evaluation (CasADi vs the NumPy reference), and a cProfile top list.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import cProfile
import dataclasses
import io
import json
import math
import multiprocessing
import os
import platform
import pstats
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any, TypedDict

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import arftc  # noqa: E402
from arftc.faults import FaultSchedule, StuckActuator  # noqa: E402
from arftc.metrics import fault_metrics  # noqa: E402
from arftc.scenarios.paper import STUCK_SIGNAL, paper_scenario  # noqa: E402
from arftc.simulate.cache import CACHE  # noqa: E402
from arftc.simulate.integrate import SimulationOptions, cache_info  # noqa: E402
from bench import batch, cost_model  # noqa: E402
from bench import reference_numpy as ref  # noqa: E402

cm: ModuleType | None
try:
    from bench import control_models as cm
except ImportError:  # python-control missing: its rows are skipped
    cm = None

HAS_JIT = "jit" in {f.name for f in dataclasses.fields(SimulationOptions)}
ACCURACY = 2e-5


class Tolerances(TypedDict):
    rtol: float
    atol: float


TIGHT: Tolerances = {"rtol": 1e-10, "atol": 1e-12}
ONSET = 30.0
CAMPAIGN_BUDGET = 20.0
SECTIONS = (
    "single", "startup", "campaign", "memory", "costmodel", "batch", "tuning", "probe", "stepwise",
    "breakdown",
)  # fmt: skip
TARGETS = {
    "library_vs_numpy": 50.0,
    "library_vs_python_control": 100.0,
    "campaign_runs_per_s": 40.0,
    "startup_s": 3.0,
}


# -- helpers --------------------------------------------------------------------------------


def log(msg: str) -> None:
    print(msg, flush=True)


def timed(fn, *args, **kwargs) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def summary(times: list[float]) -> dict[str, Any]:
    return {"median": statistics.median(times), "min": min(times), "times": times}


def settings() -> dict[str, dict[str, Any]]:
    """Library settings tried for the single run (keyword arguments of SimulationOptions)."""
    s: dict[str, dict[str, Any]] = {
        "adams (default)": {},
        "adams chunk=6001": {"chunk": 6001},
        "bdf": {"multistep": "bdf"},
        "rk4 x6 chunk=6001": {"method": "rk", "rk_substeps": 6, "chunk": 6001},
        "dopri5": {"method": "dopri5"},
        "dopri5 chunk=6001": {"method": "dopri5", "chunk": 6001},
    }
    if HAS_JIT:
        s.update(
            {
                "adams jit": {"jit": True},
                "adams jit chunk=6001": {"jit": True, "chunk": 6001},
                "rk4 x6 jit chunk=6001": {
                    "method": "rk",
                    "rk_substeps": 6,
                    "chunk": 6001,
                    "jit": True,
                },
            }
        )
    return s


def y_error(res, y_tight: np.ndarray) -> float:
    if not res.ok or res.t.size != y_tight.size:
        return math.inf
    return float(np.max(np.abs(res["y"] - y_tight)))


# -- single Case 3 run ----------------------------------------------------------------------


def bench_single(repeats: int, slow_repeats: int) -> dict[str, Any]:
    out: dict[str, Any] = {"case": 3, "t_final": 60.0, "accuracy_bound": ACCURACY}
    scen = paper_scenario(3)
    wall, tight = timed(scen.run, options=SimulationOptions(**TIGHT))
    assert tight.ok, tight.failure
    y_tight, t_grid = tight["y"], tight.t
    out["tight"] = {"options": TIGHT, "wall": wall}
    log(f"  library tight (rtol 1e-10): {wall:.2f} s (includes building the loop)")

    lib: dict[str, Any] = {}
    for name, kw in settings().items():
        opts = SimulationOptions(**kw)
        first, res = timed(scen.run, options=opts)
        err = y_error(res, y_tight)
        row: dict[str, Any] = {"options": kw, "first": first, "max_dy": err, "status": res.status}
        if res.ok:
            n = 1 if first > 5.0 else repeats  # slow settings: one timed run
            row.update(summary([timed(scen.run, options=opts)[0] for _ in range(n)]))
        else:
            row["failure"] = str(res.failure)
        lib[name] = row
        med = row.get("median", math.nan)
        log(f"  library {name:24s} median {med:7.3f} s  first {first:6.2f} s  max|dy| {err:.2e}")
    out["library"] = lib
    ok = {k: v for k, v in lib.items() if v.get("max_dy", math.inf) <= ACCURACY and "median" in v}
    out["fastest"] = min(ok, key=lambda k: ok[k]["median"]) if ok else None
    out["default"] = "adams (default)"

    # NumPy/SciPy reference: nothing to build; a 1 s run warms imports and caches
    ref.simulate_reference(3, 1.0)
    n_calls = [0]
    rhs0 = ref.reference_rhs

    def counting(*a, **k):
        n_calls[0] += 1
        return rhs0(*a, **k)

    times, err = [], math.nan
    for j in range(slow_repeats):
        ref.reference_rhs = counting if j == 0 else rhs0
        try:
            dt_, (t_ref, X_ref) = timed(ref.simulate_reference, 3, 60.0, t_eval=t_grid)
        finally:
            ref.reference_rhs = rhs0
        times.append(dt_)
        err = float(np.max(np.abs(X_ref[:, 0] - y_tight)))
    out["numpy"] = {**summary(times), "max_dy": err, "rhs_calls": n_calls[0]}
    log(f"  NumPy/SciPy RK45         median {out['numpy']['median']:7.3f} s  max|dy| {err:.2e}")

    if cm is not None:
        for model in ("nlsys", "interconnect"):
            sys_ = cm.closed_loop_nlsys(3) if model == "nlsys" else cm.interconnected(3)
            cm.simulate(model, 3, 0.5, sys=sys_)  # warm-up
            times = []
            for _ in range(1):  # tens of seconds each; spread ~1 %
                dt_, (t_pc, y_pc, _X) = timed(cm.simulate, model, 3, 60.0, sys=sys_)
                times.append(dt_)
            err = float(np.max(np.abs(y_pc - y_tight))) if t_pc.size == t_grid.size else math.inf
            out[model] = {**summary(times), "max_dy": err, "fault": "time test t >= 30"}
            log(
                f"  python-control {model:12s} median {out[model]['median']:7.3f} s  max|dy| {err:.2e}"
            )
    return out


def ratios(single: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Baseline median / library median, per library setting."""
    base = {k: single[k]["median"] for k in ("numpy", "nlsys", "interconnect") if k in single}
    out = {}
    for name, row in single["library"].items():
        if "median" in row:
            out[name] = {f"x_{k}": v / row["median"] for k, v in base.items()}
    return out


# -- startup --------------------------------------------------------------------------------


def _python(code: str, env: dict[str, str] | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env
    )
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"child failed: {p.stderr[-2000:]}")
    return wall, p.stdout


FIRST_RUN = """
import json, time
t0 = time.perf_counter()
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions
t1 = time.perf_counter()
r = paper_scenario(3).run(options=SimulationOptions({kw}))
t2 = time.perf_counter()
assert r.ok
print(json.dumps({{"import": t1 - t0, "first_run": t2 - t1}}))
"""


def bench_startup(repeats: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, code in (("python -c pass", "pass"), ('python -c "import arftc"', "import arftc")):
        out[name] = summary([_python(code)[0] for _ in range(repeats)])
        log(f"  {name:44s} median {out[name]['median']:.3f} s")
    variants: list[tuple[str, str, str | None]] = [("default", "", None)]
    if HAS_JIT:
        variants += [("jit cold cache", "jit=True", "cold"), ("jit warm cache", "jit=True", "warm")]
    for name, kw, cache in variants:
        times, inner = [], []
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ)
            if cache is not None:
                env["ARFTC_CACHE_DIR"] = tmp
                if cache == "warm":
                    _python(FIRST_RUN.format(kw=kw), env)
            for _ in range(max(1, repeats // 2)):
                if cache == "cold":
                    for p in Path(tmp).glob("**/*"):
                        if p.is_file():
                            p.unlink()
                wall, stdout = _python(FIRST_RUN.format(kw=kw), env)
                times.append(wall)
                inner.append(json.loads(stdout.strip().splitlines()[-1]))
        key = f"import + first Case 3 run ({name})"
        out[key] = {
            **summary(times),
            "import_in_child": statistics.median(d["import"] for d in inner),
            "first_run_in_child": statistics.median(d["first_run"] for d in inner),
        }
        log(f"  {key:44s} median {out[key]['median']:.3f} s")
    return out


# -- campaigns ------------------------------------------------------------------------------

_BASE: dict[tuple[Any, ...], Any] = {}


def campaign_run(
    value: float, t_final: float = 60.0, onset: float = ONSET, options: dict | None = None
) -> dict[str, float]:
    """One Case 2 run with actuator 1 stuck at ``value + 2 * 0.5 sin t`` from ``onset``
    (``options``: keyword arguments of SimulationOptions); returns only the fault metrics."""
    kw = dict(options or {})
    key = (t_final, tuple(sorted(kw.items())))
    if key not in _BASE:
        _BASE[key] = paper_scenario(2, options=SimulationOptions(t_final=t_final, **kw))
    fault = StuckActuator(
        actuator=0, onset=onset, value=value, amplitudes=(2.0,), signals=(STUCK_SIGNAL,)
    )
    scen = dataclasses.replace(_BASE[key], faults=FaultSchedule((fault,), 2))
    r = scen.run()
    m = fault_metrics(r.t, r.z1, r["u"], onset=onset)
    row = {k: v for k, v in dataclasses.asdict(m).items() if isinstance(v, float)}
    row["ok"] = float(r.ok)
    row["pid"] = float(os.getpid())
    row["jit_compiled"] = float(cache_info()["jit_compiled"])  # this process, so far
    return row


def campaign_settings(single: dict[str, Any] | None) -> list[str]:
    """The fastest setting of the single-run section (else the JIT one, if any), and the
    default settings."""
    names = settings()
    best = single.get("fastest") if single else None
    if best is None:
        best = "adams jit" if "adams jit" in names else "adams (default)"
    return list(dict.fromkeys([best, "adams (default)"]))


def bench_campaign(n: int, budget: float | None, names: list[str]) -> dict[str, Any]:
    values = np.linspace(4.0, 8.0, n)
    out: dict[str, Any] = {"n": n, "case": 2, "t_final": 60.0, "budget_s": budget, "runs": {}}
    for name in names:
        kw = settings()[name]
        row: dict[str, Any] = {"options": kw}
        c0 = cache_info()["jit_compiled"]
        campaign_run(6.0, options=kw)  # warm-up: builds the loop and the integrators once
        row["compiles_warmup"] = cache_info()["jit_compiled"] - c0
        c1 = cache_info()["jit_compiled"]
        t0 = time.perf_counter()
        rows = []
        for v in values:
            rows.append(campaign_run(float(v), options=kw))
            if budget is not None and time.perf_counter() - t0 > budget:
                break
        wall = time.perf_counter() - t0
        row["serial"] = {"runs": len(rows), "wall": wall, "runs_per_s": len(rows) / wall}
        row["serial"]["all_ok"] = all(r["ok"] == 1.0 for r in rows)
        row["serial"]["compiles"] = cache_info()["jit_compiled"] - c1
        log(f"  {name}: serial loop {len(rows)} runs in {wall:.1f} s = {len(rows) / wall:.2f}/s")

        t0 = time.perf_counter()
        ctx = multiprocessing.get_start_method()
        # forked workers inherit this process's counter: their compiles are counted above it
        inherited = cache_info()["jit_compiled"] if ctx == "fork" else 0
        ex = cf.ProcessPoolExecutor(max_workers=2)
        futures = [ex.submit(campaign_run, float(v), options=kw) for v in values]
        try:
            for _ in cf.as_completed(futures, timeout=budget):
                pass
        except cf.TimeoutError:
            pass  # the budget is spent: drop the runs not started yet
        finally:
            ex.shutdown(wait=True, cancel_futures=True)  # runs in progress finish and count
        wall = time.perf_counter() - t0
        done = [f.result() for f in futures if f.done() and not f.cancelled()]
        row["pool"] = {
            "workers": 2,
            "start_method": ctx,
            "runs": len(done),
            "wall": wall,
            "runs_per_s": len(done) / wall,
            "all_ok": all(r["ok"] == 1.0 for r in done),
            # each worker's counter is cumulative: its last value is its number of compiles
            "compiles": int(
                sum(
                    max(r["jit_compiled"] for r in done if r["pid"] == pid) - inherited
                    for pid in {r["pid"] for r in done}
                )
            ),
        }
        log(
            f"  {name}: pool x2 ({ctx}) {len(done)} runs in {wall:.1f} s = {len(done) / wall:.2f}/s"
        )
        out["runs"][name] = row
    return out


# -- memory ---------------------------------------------------------------------------------


def _rss_kib() -> int:
    """Current resident set size (Linux ``/proc``; -1 elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def memory_child(n: int, options: dict) -> None:
    """Loop over ``n`` 10 s runs keeping only the metrics; print RSS figures (KiB) as JSON."""
    kept = [campaign_run(6.0, 10.0, 5.0, options)]
    rss_first = _rss_kib()
    max_first = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    kept += [campaign_run(4.0 + 4.0 * (j % 97) / 96, 10.0, 5.0, options) for j in range(n - 1)]
    wall = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "runs": n,
                "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                "maxrss_after_first_run_kib": max_first,
                "rss_after_first_run_kib": rss_first,
                "rss_end_kib": _rss_kib(),
                "wall": wall,
                "metrics_kept": len(kept),
                "all_ok": all(r["ok"] == 1.0 for r in kept),
            }
        )
    )


def bench_memory(sizes: list[int], name: str) -> dict[str, Any]:
    kw = settings()[name]
    rows = []
    for n in sizes:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-child", str(n)]
        p = subprocess.run(
            [*cmd, "--memory-options", json.dumps(kw)], capture_output=True, text=True, cwd=ROOT
        )
        if p.returncode != 0:
            raise RuntimeError(p.stderr[-2000:])
        row = json.loads(p.stdout.strip().splitlines()[-1])
        rows.append(row)
        log(
            f"  {n:6d} runs: peak RSS {row['maxrss_kib'] / 1024:.1f} MiB (after the first run "
            f"{row['maxrss_after_first_run_kib'] / 1024:.1f}), RSS at the end "
            f"{row['rss_end_kib'] / 1024:.1f} MiB, {row['wall']:.1f} s"
        )
    # the peak is set while the first run builds the loop, so a slow leak would hide under
    # it for a while: the RSS at the end of the loop is checked too
    growth = (rows[-1]["maxrss_kib"] - rows[0]["maxrss_kib"]) / 1024
    end_growth = (rows[-1]["rss_end_kib"] - rows[0]["rss_end_kib"]) / 1024
    bound = max(10.0, 0.05 * rows[0]["maxrss_kib"] / 1024)
    return {
        "setting": name,
        "options": kw,
        "t_final": 10.0,
        "onset": 5.0,
        "rows": rows,
        "growth_mib": growth,
        "end_rss_growth_mib": end_growth,
        "end_rss_kib_per_run": 1024 * end_growth / (rows[-1]["runs"] - rows[0]["runs"]),
        "bound_mib": bound,
        "flat": growth <= bound and end_growth <= bound,
    }


# -- cost model -----------------------------------------------------------------------------


def bench_costmodel(quick: bool) -> dict[str, Any]:
    """The cost model of one 60 s Case 3 run and what sets its step count."""
    scen = paper_scenario(3)
    loop = scen.loop
    out: dict[str, Any] = {"graph": cost_model.graph_section(loop)}
    g = out["graph"]
    log(
        f"  RHS operations per evaluation: as built {g['rhs']['operations']}, cse "
        f"{g['rhs_cse']['operations']}, simplify + cse {g['rhs_simplify_cse']['operations']} "
        f"(exp {g['rhs']['by_op'].get('exp', 0)} -> {g['rhs_cse']['by_op'].get('exp', 0)}); "
        f"signals {g['signals_all']['operations']} -> {g['signals_all_cse']['operations']} "
        f"(default selection {g['signals_default_cse']['operations']})"
    )
    X0 = loop.initial_state(scen.x0)
    out["eval_us"] = cost_model.rhs_costs(loop, X0, loop.parameters(40.0), 3 if quick else 7)
    for name, row in out["eval_us"].items():
        comp = f", compile {row['compile_s']:.2f} s" if row["compile_s"] else ""
        log(f"  {name:28s} {row['us_min']:6.2f} us/eval (median {row['us_median']:.2f}){comp}")
    ev = out["eval_us"]
    c_eval = ev.get("C cse -O3 -march=native", ev["C cse -O3"])["us_min"]
    runs = {}
    for name in ("adams jit", "adams jit chunk=6001", "adams (default)"):
        opts = SimulationOptions(**settings()[name])
        c = c_eval if opts.jit else ev["VM cse"]["us_min"]
        runs[name] = cost_model.run_cost(scen, opts, c, 3 if quick else 5)
        r = runs[name]
        shares = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["shares"].items())
        log(
            f"  {name}: {r['cpu_total']:.3f} s CPU, {r['nsteps']} steps, {r['nfevals']} evals x "
            f"{c:.2f} us = floor {r['floor_s']:.3f} s; {shares}"
        )
    out["runs"] = runs
    log("  step count (CVODES Adams, one call per segment):")
    out["steps"] = cost_model.sensitivity(quick)
    st = out["steps"]
    for name, row in st["constants"].items():
        blocks = ", ".join(f"{k} {v:.2f}" for k, v in row["eigvec_blocks"].items())
        log(
            f"    {name:62s} {row['nsteps']:6d} steps (predicted {row['predicted_nsteps']:6.0f}); "
            f"mean |lambda| {row['lambda_abs_mean']:6.0f}, sqrt|dx2'/dy| "
            f"{row['sqrt_abs_dx2dy_mean']:5.0f}; mode in {blocks}"
        )
    for k, row in st["rtol (atol = rtol/100)"].items():
        log(f"    rtol {k:6s} {row['nsteps']:6d} steps")
    for k, row in st["case2"].items():
        log(f"    Case 2, {k:28s} {row['nsteps']:6d} steps")
    return out


# -- tuning ---------------------------------------------------------------------------------


def _tuning_trial(gamma: float, t_final: float, method: str = "cvodes") -> dict[str, Any]:
    from arftc.config.files import load_scenario

    over: dict[str, object] = {
        "controller.gamma_mu": gamma,
        "controller.gamma_nu": gamma,
        "simulation.jit": True,
    }
    over["simulation.method"] = method
    over["simulation.t_final"] = t_final
    t0 = time.perf_counter()
    r = load_scenario("paper-case2-v1", over).run()
    m = fault_metrics(r.t, r.z1, r["u"], onset=ONSET)
    return {"gamma": gamma, "ok": r.ok, "wall": time.perf_counter() - t0, "rms": m.rms_z1_after}


def bench_tuning(n: int) -> dict[str, Any]:
    """``n`` Case 2 trials, each with a new Gamma_mu = Gamma_nu, for CVODES + JIT and for
    dopri5, each with a fresh disk cache."""
    out = {m: _bench_tuning(n, m) for m in ("cvodes", "dopri5")}
    return {**out["cvodes"], "dopri5": out["dopri5"]}


def _bench_tuning(n: int, method: str) -> dict[str, Any]:
    gammas = np.linspace(20.0, 60.0, n)
    old = os.environ.get("ARFTC_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["ARFTC_CACHE_DIR"] = tmp
        CACHE.clear()  # nothing compiled in this process counts: the study compiles afresh
        try:
            c0 = cache_info()["jit_compiled"]
            t0 = time.perf_counter()
            rows = [_tuning_trial(float(g), 60.0, method) for g in gammas]
            wall = time.perf_counter() - t0
            compiles = cache_info()["jit_compiled"] - c0
        finally:
            if old is None:
                os.environ.pop("ARFTC_CACHE_DIR", None)
            else:
                os.environ["ARFTC_CACHE_DIR"] = old
    out = {
        "method": method,
        "trials": n,
        "wall": wall,
        "trials_per_min": 60.0 * n / wall,
        "compiles": compiles,
        "distinct_values": n,
        "all_ok": all(r["ok"] for r in rows),
        "rows": rows,
    }
    log(
        f"  {method}: {n} trials (Gamma_mu = Gamma_nu in [20, 60]) in {wall:.1f} s = "
        f"{out['trials_per_min']:.1f} trials/min, {compiles} compiles"
    )
    return out


# -- breakdown ------------------------------------------------------------------------------


PROBE_TOML = """
[campaign]
name = "probe"
base = "paper-case2-v1"
seed = 1
runs = 1

[draws."faults[0].onset"]
dist = "grid"
values = [{values}]

[variants.ARFTC]
[variants.RAC]
"controller.type" = "RAC"
"""


def bench_probe(values: int) -> dict[str, Any]:
    """``load_spec`` of a ``values``-point grid x 2 variants, with and without the memo."""
    from arftc.campaign.spec import load_spec
    from arftc.core.memo import BUILDS

    grid = ", ".join(f"{20.0 + 20.0 * i / values:.6g}" for i in range(values))
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "probe.toml"
        path.write_text(PROBE_TOML.format(values=grid))
        load_spec(path)  # imports and first builds out of the timings
        BUILDS.clear()
        memo, _ = timed(load_spec, path)
        with BUILDS.disabled():
            fresh, _ = timed(load_spec, path)
    cells = 2 * values
    out = {
        "values": values,
        "cells": cells,
        "memo_s": memo,
        "fresh_s": fresh,
        "ms_per_cell_memo": 1e3 * memo / cells,
        "ms_per_cell_fresh": 1e3 * fresh / cells,
        "fresh_over_memo": fresh / memo,
    }
    log(
        f"  {cells} cells: {out['ms_per_cell_memo']:.1f} ms each with the memo, "
        f"{out['ms_per_cell_fresh']:.1f} ms without ({out['fresh_over_memo']:.2f}x)"
    )
    return out


def bench_stepwise(blocks: int = 5, steps: int = 1000) -> dict[str, Any]:
    """Microseconds per sample of the step-wise API, buffered and compiled, against plain calls."""
    from arftc.realtime import SampledPlant, StepwiseController

    sc = paper_scenario(2)

    def per_step(fn) -> float:
        fn()  # warm-up
        times = []
        for _ in range(blocks):
            t0 = time.perf_counter()
            for _ in range(steps):
                fn()
            times.append(time.perf_counter() - t0)
        return 1e6 * statistics.median(times) / steps

    out: dict[str, Any] = {}
    for jit in (False, True):
        ctl = StepwiseController(sc.controller, sc.reference, jit=jit)
        ctl.reset(0.0, float(sc.x0[0]))
        assert ctl.state is not None
        s0 = ctl.state.copy()

        def step(ctl=ctl, s0=s0) -> None:
            ctl.state, ctl.t, ctl.y = s0, 0.0, float(sc.x0[0])
            ctl.step(1e-3, float(sc.x0[0]))

        out["step_jit_us" if jit else "step_us"] = per_step(step)
    d = ctl._disc
    pc, pr = ctl._pc, ctl._pr

    def plain() -> None:  # the baseline: the same two functions, called plainly
        s = np.asarray(d.rk4(0.0, 1e-3, s0, float(sc.x0[0]), float(sc.x0[0]), pc, pr)).ravel()
        np.asarray(d.command(1e-3, float(sc.x0[0]), s, pc, pr)[0]).ravel()

    out["step_plain_us"] = per_step(plain)
    plant = SampledPlant(sc.plant, sc.faults, sc.x0)
    v, x0 = np.ones(sc.plant.q), plant.x.copy()

    def advance() -> None:
        plant.x, plant.t = x0, 0.0
        plant.advance(1e-3, v)

    out["plant_advance_us"] = per_step(advance)
    out["plain_over_buffered"] = out["step_plain_us"] / out["step_us"]
    out["plain_over_jit"] = out["step_plain_us"] / out["step_jit_us"]
    log(
        f"  step {out['step_us']:.0f} us buffered, {out['step_jit_us']:.0f} us compiled, "
        f"{out['step_plain_us']:.0f} us as plain calls ({out['plain_over_buffered']:.2f}x, "
        f"{out['plain_over_jit']:.2f}x); plant advance {out['plant_advance_us']:.0f} us"
    )
    return out


def bench_breakdown() -> dict[str, Any]:
    import casadi as ca

    out: dict[str, Any] = {}
    scen = paper_scenario(3)
    loop = scen.loop
    scen.run()
    out["run_wall"] = statistics.median(timed(scen.run)[0] for _ in range(3))
    total = out["run_wall"]

    # the integration alone: CVODES Adams (the default's scheme) on loop.rhs (and on the
    # compiled rhs when the library has a JIT path), over the two segments of Case 3
    variants: list[tuple[str, Any, Any]] = [("vm", loop.rhs, ca.SX)]
    if HAS_JIT:
        try:
            from arftc.simulate.integrate import compiled_rhs

            variants.append(("jit", compiled_rhs(loop), ca.MX))
        except (ImportError, RuntimeError) as exc:
            out["jit_error"] = str(exc)
    io_: dict[str, float | str] = {
        "abstol": 1e-8,
        "reltol": 1e-6,
        "max_num_steps": 200000,
        "linear_multistep_method": "adams",
        "nonlinear_solver_iteration": "functional",
    }
    for tag, rhs, S in variants:
        X = S.sym("X", rhs.size1_in(1))
        P = S.sym("P", rhs.size1_in(2))
        t = S.sym("t")
        dae = {"x": X, "p": P, "t": t, "ode": rhs(t, X, P)}
        X0 = loop.initial_state(scen.x0)
        segs = []
        for a, b in ((0.0, ONSET), (ONSET, 60.0)):
            grid = list(np.linspace(a, b, 3001)[1:])
            F = ca.integrator("bench", "cvodes", dae, a, grid, io_)
            F(x0=X0, p=loop.parameters(0.5 * (a + b)))  # warm-up
            w, res = timed(F, x0=X0, p=loop.parameters(0.5 * (a + b)))
            st = F.stats()
            segs.append({"wall": w, "nsteps": int(st["nsteps"]), "nfevals": int(st["nfevals"])})
            X0 = np.asarray(res["xf"])[:, -1]
        integ = sum(sg["wall"] for sg in segs)
        nfev = sum(sg["nfevals"] for sg in segs)
        out[f"integration_{tag}"] = {
            "wall": integ,
            "segments": segs,
            "nfevals": nfev,
            "us_per_rhs_eval": 1e6 * integ / nfev,
        }
        log(
            f"  integration alone ({tag}): {integ:.3f} s, {nfev} RHS evals, "
            f"{1e6 * integ / nfev:.1f} us each (incl. CVODES' own work)"
        )

    # signal logging: the outputs function over the 6001-point grid
    res = scen.run(keep_state=True)
    XX = res["state"]
    cost_model.integ._signals(loop, res.t, XX, None, False)
    out["signals_wall"] = timed(cost_model.integ._signals, loop, res.t, XX, None, False)[0]

    # one RHS evaluation: CasADi (VM, mapped over 2000 states) vs the NumPy reference
    n = 2000
    Xs = np.tile(loop.initial_state(scen.x0)[:, None], (1, n))
    fm = loop.rhs.map(n)
    args = (np.zeros((1, n)), Xs, np.tile(loop.parameters(0.0)[:, None], (1, n)))
    fm(*args)
    out["rhs_us_casadi"] = 1e6 * statistics.median(timed(fm, *args)[0] for _ in range(5)) / n
    out["rhs_instructions"] = int(loop.rhs.n_instructions())
    x0 = ref.initial_state()
    w = statistics.median(
        timed(lambda: [ref.reference_rhs(1.0, x0, 3) for _ in range(500)])[0] for _ in range(3)
    )
    out["rhs_us_numpy"] = 1e6 * w / 500
    log(
        f"  run {total:.3f} s; signal logging {out['signals_wall']:.3f} s; one RHS eval: "
        f"CasADi VM {out['rhs_us_casadi']:.1f} us (mapped), NumPy {out['rhs_us_numpy']:.1f} us"
    )

    profiles: dict[str, dict[str, Any]] = {"adams (default)": {}}
    if HAS_JIT:
        profiles["adams jit chunk=6001"] = settings()["adams jit chunk=6001"]
    for name, kw in profiles.items():
        opts = SimulationOptions(**kw)
        scen.run(options=opts)
        prof = cProfile.Profile()
        prof.enable()
        scen.run(options=opts)
        prof.disable()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(8)
        out[f"cprofile_top_tottime {name}"] = [
            line.strip() for line in s.getvalue().splitlines() if line.strip()[:1].isdigit()
        ][:8]
    return out


# -- report ---------------------------------------------------------------------------------


def targets(res: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    single = res.get("single")
    if single:
        best = single["fastest"] or single["default"]
        lib = single["library"][best]["median"]
        if "numpy" in single:
            v = single["numpy"]["median"] / lib
            out["library_vs_numpy"] = {"setting": best, "measured": v}
        pcs = [single[k]["median"] for k in ("nlsys", "interconnect") if k in single]
        if pcs:
            v = min(pcs) / lib
            out["library_vs_python_control"] = {"setting": best, "measured": v, "vs": "nlsys"}
    camp, bat = res.get("campaign"), res.get("batch")
    if camp or bat:
        modes = []
        for name, row in (camp or {}).get("runs", {}).items():
            modes.append((row["pool"]["runs_per_s"], f"one run per call, pool x2, {name}"))
        for r in (bat or {}).get("rows", []):
            how = f"simulate_batch, batch {r['batch']}, {r['workers']} worker(s)"
            modes.append((r["sims_per_s"], how))
        best = max(modes)
        out["campaign_runs_per_s"] = {"measured": best[0], "mode": best[1]}
    start = res.get("startup")
    if start:
        k = "import + first Case 3 run (default)"
        out["startup_s"] = {"measured": start[k]["median"], "what": k}
    for k, row in out.items():
        goal = TARGETS[k]
        row["target"] = goal
        row["met"] = row["measured"] < goal if k == "startup_s" else row["measured"] >= goal
    return out


def print_table(res: dict[str, Any]) -> None:
    single = res.get("single")
    if single:
        base = [k for k in ("numpy", "nlsys", "interconnect") if k in single]
        head = (
            f"{'one 60 s Case 3 run':30s} {'median s':>9s} {'min s':>8s} {'max|dy|':>9s}"
            + "".join(f" {'x ' + k:>14s}" for k in base)
        )
        log("\n" + head + "\n" + "-" * len(head))
        rat = ratios(single)
        for name, row in single["library"].items():
            med, lo = row.get("median", math.nan), row.get("min", math.nan)
            line = f"{'library ' + name:30s} {med:9.3f} {lo:8.3f} {row['max_dy']:9.1e}"
            line += "".join(f" {rat.get(name, {}).get('x_' + k, math.nan):14.1f}" for k in base)
            log(line + ("  <- fastest" if name == single["fastest"] else ""))
        for k in base:
            row = single[k]
            line = f"{k:30s} {row['median']:9.3f} {row['min']:8.3f} {row['max_dy']:9.1e}"
            line += "".join(f" {single[b]['median'] / row['median']:14.2f}" for b in base)
            log(line)
    if res.get("startup"):
        log("\nstartup (fresh interpreter)")
        for k, row in res["startup"].items():
            log(f"  {k:48s} {row['median']:7.3f} s")
    camp = res.get("campaign")
    if camp:
        cap = f", at most {camp['budget_s']:g} s per mode" if camp["budget_s"] else ""
        log(f"\ncampaign (Case 2, 60 s, N = {camp['n']}{cap})")
        for name, row in camp["runs"].items():
            for k in ("serial", "pool"):
                r = row[k]
                log(
                    f"  {name:24s} {k:7s} {r['runs']:4d} runs {r['wall']:7.1f} s "
                    f"{r['runs_per_s']:7.2f} runs/s, {r.get('compiles', 0)} compiles"
                )
    mem = res.get("memory")
    if mem:
        log(f"\nmemory (10 s runs, metrics kept, {mem['setting']})")
        for r in mem["rows"]:
            log(
                f"  {r['runs']:6d} runs  peak RSS {r['maxrss_kib'] / 1024:8.1f} MiB  "
                f"RSS after run 1 {r['rss_after_first_run_kib'] / 1024:8.1f} MiB, "
                f"at the end {r['rss_end_kib'] / 1024:8.1f} MiB"
            )
        log(
            f"  growth: peak {mem['growth_mib']:.1f} MiB, end RSS {mem['end_rss_growth_mib']:.1f} "
            f"MiB ({mem['end_rss_kib_per_run']:.2f} KiB/run) -> "
            f"{'flat' if mem['flat'] else 'NOT flat'} (bound {mem['bound_mib']:.0f} MiB)"
        )
    cmod = res.get("costmodel")
    if cmod:
        g = cmod["graph"]
        log(
            f"\ncost model (one 60 s Case 3 run, CPU s): RHS {g['rhs']['operations']} -> "
            f"{g['rhs_cse']['operations']} operations per evaluation with cse"
        )
        for name, r in cmod["runs"].items():
            log(
                f"  {name:24s} {r['cpu_total']:.3f} s = floor {r['floor_s']:.3f} s "
                f"({r['nfevals']} evals x {r['c_eval_us']:.2f} us) + overhead; shares: "
                + ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["shares"].items())
            )
        st = cmod["steps"]
        first = next(iter(st["constants"].values()))  # the default constants
        log(
            f"  steps: {first['nsteps']} (h = {1e3 * first['h_mean']:.2f} ms); h |lambda_max| = "
            f"{st['h_lambda_default']:.2f} (stability-limited: rtol 1e-5 .. 1e-8 changes the "
            "steps by a few %)"
        )
    bat = res.get("batch")
    if bat:
        log(f"\nbatched runs (Case 2 family, 60 s, dopri5, N = {bat['n']})")
        for r in bat["rows"]:
            log(
                f"  workers {r['workers']} batch {r['batch']:3d}: {r['runs']:4d} runs "
                f"{r['wall']:7.1f} s {r['sims_per_s']:7.2f} sims/s"
            )
        a = bat["agreement"]
        for k in ("batched_vs_default", "batched_vs_tight", "default_vs_tight"):
            log(
                f"  {k:20s} largest relative metric difference "
                + ", ".join(f"{m} {v:.1e}" for m, v in a[k].items())
            )
        log(f"  same statuses batched / default: {a['same_status_vs_default']}")
    tun = res.get("tuning")
    if tun:
        for t in (tun, tun.get("dopri5")):
            if t:
                log(
                    f"\ntuning ({t['method']}): {t['trials']} trials, "
                    f"{t['trials_per_min']:.1f} trials/min, {t['compiles']} compiles for "
                    f"{t['distinct_values']} distinct Gamma_mu values"
                )
    pro = res.get("probe")
    if pro:
        log(
            f"\ncampaign probe ({pro['values']}-value grid x 2 variants): "
            f"{pro['ms_per_cell_memo']:.1f} ms per cell with the build memo, "
            f"{pro['ms_per_cell_fresh']:.1f} ms without ({pro['fresh_over_memo']:.2f}x)"
        )
    if res.get("targets"):
        log("\ntargets")
        for k, r in res["targets"].items():
            log(
                f"  {k:28s} measured {r['measured']:9.3f}  target {r['target']:g}  "
                f"{'met' if r['met'] else 'MISSED'}"
            )


def environment() -> dict[str, Any]:
    import casadi
    import scipy

    env = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "arftc": arftc.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,  # type: ignore[attr-defined]  # not in casadi's stubs
        "jit_option": HAS_JIT,
        "loadavg_start": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if cm is not None:
        env["control"] = cm.ct.__version__
    return env


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, N = 20")
    ap.add_argument("--full", action="store_true", help="no campaign cap, 10000-run memory loop")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.json"))
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    ap.add_argument("--memory-child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--memory-options", default="{}", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.memory_child is not None:
        memory_child(a.memory_child, json.loads(a.memory_options))
        return 0
    sections = {s.strip() for s in a.only.split(",") if s.strip()}
    if unknown := sorted(sections - set(SECTIONS)):
        ap.error(
            f"--only: unknown section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}"
        )
    mode = "quick" if a.quick else "full" if a.full else "default"
    repeats, slow = (3, 1) if a.quick else (5, 2)
    n_campaign = 20 if a.quick else 200
    budget = None if a.full else CAMPAIGN_BUDGET
    mem_sizes = [20, 100] if a.quick else [100, 1000] + ([10000] if a.full else [])
    res: dict[str, Any] = {"mode": mode, "environment": environment()}
    load = res["environment"]["loadavg_start"][0]
    if load > 0.5:
        log(f"warning: load average {load:.2f} at the start: other work shares the CPUs")
    t_all = time.perf_counter()
    if "single" in sections:
        log("single Case 3 run")
        res["single"] = bench_single(repeats, slow)
        res["ratios"] = ratios(res["single"])
    if "startup" in sections:
        log("startup")
        res["startup"] = bench_startup(5 if not a.quick else 3)
    if "campaign" in sections:
        log("campaign")
        res["campaign"] = bench_campaign(n_campaign, budget, campaign_settings(res.get("single")))
    if "memory" in sections:
        log("memory")
        res["memory"] = bench_memory(mem_sizes, campaign_settings(res.get("single"))[0])
    if "costmodel" in sections:
        log("cost model")
        res["costmodel"] = bench_costmodel(a.quick)
    if "batch" in sections:
        log("batch")
        n_batch, agree = (64, 6) if a.quick else (256, 20)
        res["batch"] = batch.compare((1, 8, 64), n=n_batch, agree=agree, log=log)
    if "tuning" in sections:
        log("tuning")
        res["tuning"] = bench_tuning(4 if a.quick else 12)
    if "probe" in sections:
        log("probe")
        res["probe"] = bench_probe(50 if a.quick else 200)
    if "stepwise" in sections:
        log("stepwise")
        res["stepwise"] = bench_stepwise()
    if "breakdown" in sections:
        log("breakdown")
        res["breakdown"] = bench_breakdown()
    res["targets"] = targets(res)
    res["environment"]["loadavg_end"] = os.getloadavg()
    res["wall_total"] = time.perf_counter() - t_all
    print_table(res)
    env = res["environment"]
    log(
        f"\ntotal {res['wall_total']:.0f} s (load average {env['loadavg_start'][0]:.2f} at the "
        f"start, {env['loadavg_end'][0]:.2f} at the end); written to {a.out}"
    )
    Path(a.out).write_text(json.dumps(res, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
