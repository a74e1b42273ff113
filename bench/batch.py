"""Prototype: N runs of one structure in one CVODES call over ``rhs.map(N)``.

The members are Case 2 runs (60 s) that differ only in the stuck value (a runtime
parameter), so they share the structure, the compiled right-hand side and the segment
boundaries (onset at 30 s). The stacked state ``vec(X_1 .. X_N)`` is integrated by one
CVODES Adams integrator with the default tolerances; its error test is a weighted RMS
over all members, so the step sequence is shared. Signals and metrics come from each
member's states through the one-run signal path. :func:`compare` measures simulations per
second against the one-run path (JIT, one integrator call per segment) and the agreement
of statuses and metrics.
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from typing import Any

import casadi as ca
import numpy as np

from arftc.faults import FaultSchedule, StuckActuator
from arftc.metrics import fault_metrics
from arftc.scenarios.paper import STUCK_SIGNAL, paper_scenario
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import SimulationOptions, compiled_rhs

integ = importlib.import_module("arftc.simulate.integrate")

ONSET = 30.0
METRICS = (
    "rms_z1_after",
    "max_z1_after",
    "rms_z1_settled",
    "max_z1_settled",
    "post_fault_peak",
    "iae",
    "itae",
    "control_energy",
)


def _diff(a: float, b: float) -> float:
    return 0.0 if (np.isnan(a) and np.isnan(b)) else abs(a - b)


def _scenario(value: float, opts: SimulationOptions) -> Any:
    fault = StuckActuator(
        actuator=0, onset=ONSET, value=value, amplitudes=(2.0,), signals=(STUCK_SIGNAL,)
    )
    base = paper_scenario(2, options=opts)
    return dataclasses.replace(base, faults=FaultSchedule((fault,), 2))


def _metrics(t: np.ndarray, z1: np.ndarray, u: np.ndarray) -> dict[str, float]:
    m = dataclasses.asdict(fault_metrics(t, z1, u, onset=ONSET))
    return {k: float(m[k]) for k in METRICS if k in m}


_INTEGRATORS: dict[tuple[int, tuple[float, ...]], ca.Function] = {}


def _batched_integrator(loop: ClosedLoop, n: int, norm: tuple[float, ...], opts) -> ca.Function:
    key = (n, norm)
    if key not in _INTEGRATORS:
        rhs = compiled_rhs(loop)
        nx, npar = rhs.size1_in(1), rhs.size1_in(2)
        fmap = rhs.map(n)
        X = ca.MX.sym("X", nx * n)
        tau = ca.MX.sym("tau")
        pa = ca.MX.sym("pa", 2 + npar * n)
        t0, h = pa[0], pa[1]
        P = ca.reshape(pa[2:], npar, n)
        ode = h * ca.vec(fmap(ca.repmat(t0 + h * tau, 1, n), ca.reshape(X, nx, n), P))
        io = {
            "abstol": opts.atol,
            "reltol": opts.rtol,
            "max_num_steps": 10**6,
            "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional",
        }
        dae = {"x": X, "p": pa, "t": tau, "ode": ode}
        _INTEGRATORS[key] = ca.integrator("batch", "cvodes", dae, 0.0, list(norm), io)
    return _INTEGRATORS[key]


def run_batch(values: list[float], opts: SimulationOptions) -> tuple[list[dict], dict]:
    """Integrate the members together; return each member's metrics and the solver stats."""
    scens = [_scenario(v, opts) for v in values]
    loops = [s.loop for s in scens]
    loop0 = loops[0]
    n = len(values)
    grid = opts.grid()
    edges = [opts.t0, ONSET, opts.t_final]
    grid = np.unique(np.concatenate([grid, [ONSET]]))
    X = np.concatenate([lp.initial_state(s.x0) for lp, s in zip(loops, scens, strict=True)])
    nx = X.size // n
    states = [X.reshape(n, nx)[:, None, :]]  # (n, k, nx)
    stats = {"nsteps": 0, "nfevals": 0}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        pts = grid[(grid > a) & (grid <= b)]
        h = float(pts[-1] - a)
        norm = tuple(np.round((pts - a) / h, 12))
        P = np.concatenate([lp.parameters(0.5 * (a + b)) for lp in loops])
        F = _batched_integrator(loop0, n, norm, opts)
        st: dict[str, Any] = {}
        (Xs,) = integ.evaluate(F, {"x0": X, "p": np.concatenate([[a, h], P])}, ["xf"], stats=st)
        stats["nsteps"] += int(st["nsteps"])
        stats["nfevals"] += int(st["nfevals"])
        # Xs: (nx * n, k) -> (n, k, nx)
        states.append(Xs.T.reshape(len(pts), n, nx).transpose(1, 0, 2))
        X = Xs[:, -1]
    XX = np.concatenate(states, axis=1)
    out = []
    sel = ("z", "u")
    for lp, Xi in zip(loops, XX, strict=True):
        ok = bool(np.all(np.isfinite(Xi)) and np.all(np.abs(Xi) <= opts.max_state))
        sig = integ._signals(lp, grid, Xi, None, False, opts.jit, sel)
        out.append({"ok": ok, **_metrics(grid, sig["z"][:, 0], sig["u"])})
    return out, stats


def run_single(values: list[float], opts: SimulationOptions) -> list[dict]:
    """The one-run path, member by member."""
    out = []
    for v in values:
        r = _scenario(v, opts).run(options=opts)
        out.append({"ok": r.ok, **_metrics(r.t, r.z1, r["u"])})
    return out


def compare(sizes: tuple[int, ...] = (1, 8, 64), log=print) -> dict[str, Any]:
    """Simulations per second (CPU) of the batched path for each N against the one-run
    path, and the largest metric difference."""
    opts = SimulationOptions(t_final=60.0, dt=0.01, jit=True, chunk=6001, signals=("z", "u"))
    res: dict[str, Any] = {"options": "adams jit chunk=6001, metrics from z and u", "rows": {}}
    n_single = max(8, min(sizes[-1], 16))
    values = list(np.linspace(4.0, 8.0, max(sizes)))
    run_single(values[:1], opts)  # warm: compile
    t0 = time.process_time()
    single = run_single(values[:n_single], opts)
    w = time.process_time() - t0
    res["single"] = {"runs": n_single, "cpu": w, "sims_per_cpu_s": n_single / w}
    log(f"  one-run path: {n_single} runs, {n_single / w:.2f} sims per CPU s")
    for n in sizes:
        vals = values[:n]
        run_batch(vals[: min(n, 2)], opts)  # warm the compiled function
        t0 = time.process_time()
        batch, st = run_batch(vals, opts)
        w = time.process_time() - t0
        m = min(n, n_single)  # compared with the one-run path on the first m members
        pairs = list(zip(batch[:m], single[:m], strict=True))
        diff = max(_diff(b[k], r[k]) for b, r in pairs for k in METRICS if k in b)
        worst = {
            k: max(_diff(b[k], r[k]) / max(1.0, abs(r[k])) for b, r in pairs)
            for k in METRICS
            if k in batch[0]
        }
        same = all(b["ok"] == r["ok"] for b, r in pairs)
        res["rows"][n] = {
            "cpu": w,
            "sims_per_cpu_s": n / w,
            "speedup_vs_single": (n / w) / res["single"]["sims_per_cpu_s"],
            "nsteps": st["nsteps"],
            "nfevals_per_member": st["nfevals"],
            "max_metric_diff": diff,
            "max_rel_diff_by_metric": worst,
            "same_status": same,
        }
        log(
            f"  batch N = {n:3d}: {n / w:6.2f} sims per CPU s "
            f"(x{res['rows'][n]['speedup_vs_single']:.2f} the one-run path), "
            f"{st['nsteps']} shared steps, max metric diff {diff:.1e}, same statuses {same}"
        )
    return res
