"""Cost model of one library run and what sets its CVODES step count.

A run's time is modelled as

    T = n_fevals * c_eval  +  T_cvodes  +  T_signals  +  T_setup  +  T_python

``n_fevals * c_eval`` is the right-hand side's own work (the floor of the integration at
this step count), ``T_cvodes`` CVODES's work per step around it (vector operations,
error control, the MX call around the compiled function), ``T_signals`` the signal logging
on the output grid, ``T_setup`` building or looking up integrators, ``T_python`` the rest
(the chunk loop, checks, the result). Each term is measured on one run (the integrator and
the signal function are wrapped and timed), ``c_eval`` separately in a tight loop inside
CasADi (``mapaccum`` over the compiled function, no Python per evaluation).

The step count: CVODES Adams with functional iteration is limited by the fastest mode of
the right-hand side's Jacobian (its step size h satisfies h |lambda_max| ~ const), not by
the tolerances. :func:`fast_mode` finds that mode along a run (eigenvalues of
``jacobian(rhs, X)`` at logged states) and :func:`step_count` measures how the steps change
with the design constants.

All times are process CPU seconds (``time.process_time``) where stated, else wall seconds:
the development machine's 2 cores are shared, and CPU time is the steadier measure.
"""

from __future__ import annotations

import importlib
import os
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from arftc.config.files import load_scenario
from arftc.simulate.integrate import SimulationOptions, compiled_rhs, lean_rhs
from arftc.simulate.lean import graph_stats, lean

if TYPE_CHECKING:
    import arftc.simulate.integrate as integ
else:  # `arftc.simulate` is the function, so the module is imported by its name
    integ = importlib.import_module("arftc.simulate.integrate")

__all__ = [
    "SENSITIVITY",
    "cost_shares",
    "eval_cost",
    "fast_mode",
    "graph_section",
    "predicted_steps",
    "rhs_costs",
    "run_cost",
    "step_count",
]

#: One-constant changes of the paper's Case 3 (``--set`` key paths), for the step counts.
SENSITIVITY: dict[str, dict[str, Any]] = {
    "default (Gamma_mu = Gamma_nu = 55, c = [1, 12], q = 1, kappa_l = 0.5)": {},
    "Gamma_mu = Gamma_nu = 10": {"controller.gamma_mu": 10.0, "controller.gamma_nu": 10.0},
    "Gamma_mu = Gamma_nu = 200": {"controller.gamma_mu": 200.0, "controller.gamma_nu": 200.0},
    "Gamma_mu = 10 only": {"controller.gamma_mu": 10.0},
    "c_2 = 6": {"controller.c": [1.0, 6.0]},
    "c_2 = 24": {"controller.c": [1.0, 24.0]},
    "c_1 = 2": {"controller.c": [2.0, 12.0]},
    "K-filter q = 0.5": {"controller.q": [0.5, 0.5]},
    "K-filter q = 2": {"controller.q": [2.0, 2.0]},
    "dynamic gain l0 = 2": {"controller.dynamic_gain.l0": 2.0},
    "dynamic gain kappa = 2": {"controller.dynamic_gain.kappa": 2.0},
    "d = 1": {"controller.d": 1.0},
}
QUICK_SENSITIVITY = (
    "default (Gamma_mu = Gamma_nu = 55, c = [1, 12], q = 1, kappa_l = 0.5)",
    "Gamma_mu = Gamma_nu = 10",
    "Gamma_mu = Gamma_nu = 200",
    "c_2 = 24",
    "K-filter q = 2",
    "dynamic gain kappa = 2",
)
RTOLS = (1e-5, 1e-6, 1e-8)
ADAMS = {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"}


def _cpu(fn: Callable[[], Any]) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


# -- the right-hand side's graph and cost per evaluation ----------------------------------


def graph_section(loop: Any) -> dict[str, Any]:
    """Operations per evaluation of the right-hand side and of the signal function:
    as built, after ``casadi.cse`` (:func:`arftc.simulate.lean.lean`), and after
    ``casadi.simplify`` followed by cse."""
    rhs = loop.rhs
    ins = rhs.sx_in()
    simp = ca.Function("simplified", ins, [ca.cse(ca.simplify(e)) for e in rhs.call(ins)])
    fn, names = loop.outputs
    default = [i for i, n in enumerate(names) if n not in integ.DIAGNOSTICS]
    from arftc.simulate.lean import select_outputs

    out = {
        "rhs": graph_stats(rhs),
        "rhs_cse": graph_stats(lean(rhs)),
        "rhs_simplify_cse": graph_stats(simp),
        "signals_all": graph_stats(fn),
        "signals_all_cse": graph_stats(lean(fn)),
        "signals_default_cse": graph_stats(select_outputs(fn, default)),
    }
    return out


def eval_cost(fn: ca.Function, X0: np.ndarray, P0: np.ndarray, n: int = 20000) -> float:
    """CPU microseconds per evaluation of ``fn(t, X, P)``: ``n`` chained evaluations in one
    CasADi call (``mapaccum``; the state moves by ``1e-7 f`` each time, so nothing is
    constant-folded and no Python runs between evaluations)."""
    X = ca.MX.sym("X", X0.size)
    t = ca.MX.sym("t")
    step = ca.Function("step", [X, t], [X + 1e-7 * fn(t, X, P0)])
    T = ca.MX.sym("T", 1, n)
    loop = ca.Function("chain", [X, T], [step.mapaccum("acc", n)(X, T)[:, -1]])
    grid = np.linspace(0.0, 60.0, n)[None, :]
    loop(X0, grid)
    return 1e6 * _cpu(lambda: loop(X0, grid)) / n


def _compile(fn: ca.Function, flags: list[str], tmp: str, tag: str) -> tuple[ca.Function, float]:
    cg = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
    cg.add(fn)
    cg.generate(tmp + os.sep)
    so = str(Path(tmp) / f"{tag}.so")
    cc = os.environ.get("CC", "gcc")
    t0 = time.perf_counter()
    subprocess.run(
        [cc, *flags, "-fPIC", "-shared", str(Path(tmp) / f"{tag}.c"), "-o", so], check=True
    )
    return ca.external(fn.name(), so), time.perf_counter() - t0


def rhs_costs(loop: Any, X0: np.ndarray, P0: np.ndarray, repeats: int = 7) -> dict[str, Any]:
    """CPU microseconds per right-hand-side evaluation: CasADi VM and compiled C, as built
    and lean, at the flag sets of the JIT path (and the old ``-O1`` on the function as
    built). Variants are timed interleaved, ``repeats`` rounds; min and median."""
    rhs, lrhs = loop.rhs, lean_rhs(loop)
    variants: dict[str, ca.Function] = {"VM as built": rhs, "VM cse": lrhs}
    compile_s: dict[str, float] = {}
    flag_sets = {
        "-O1": ["-O1"],
        "-O3": ["-O3", "-ffp-contract=off"],
        "-O3 -march=native": ["-O3", "-march=native", "-ffp-contract=off"],
    }
    with tempfile.TemporaryDirectory() as tmp:
        for fname, fn in (("as built", rhs), ("cse", lrhs)):
            for label, flags in flag_sets.items():
                if fname == "as built" and label != "-O1":
                    continue
                name = f"C {fname} {label}"
                tag = f"f{len(variants)}"
                try:
                    variants[name], compile_s[name] = _compile(fn, flags, tmp, tag)
                except (OSError, subprocess.CalledProcessError):
                    continue  # e.g. no -march=native here
        times: dict[str, list[float]] = {k: [] for k in variants}
        for _ in range(repeats):
            for name, fn in variants.items():
                times[name].append(eval_cost(fn, X0, P0))
    return {
        name: {
            "us_min": min(ts),
            "us_median": statistics.median(ts),
            "compile_s": compile_s.get(name),
        }
        for name, ts in times.items()
    }


# -- one run, term by term -----------------------------------------------------------------


class _Recorder:
    """Wraps the simulator's integrator lookup, integrator calls and signal logging,
    timing each (CPU seconds) and summing the integrators' step counts."""

    def __init__(self) -> None:
        self.t_setup = self.t_int = self.t_sig = 0.0
        self.calls = self.nsteps = self.nfevals = 0
        self._integrator = integ._integrator
        self._signals = integ._signals
        self._evaluate = integ.evaluate

    def integrator(self, *a: Any, **k: Any) -> ca.Function:
        t0 = time.process_time()
        try:
            return self._integrator(*a, **k)
        finally:
            self.t_setup += time.process_time() - t0

    def evaluate(
        self,
        fn: ca.Function,
        args: dict[int | str, Any],
        outputs: Any = None,
        stats: dict[str, Any] | None = None,
    ) -> list[np.ndarray]:
        if fn.name() != "closed_loop":  # the signal map: timed by signals()
            return self._evaluate(fn, args, outputs, stats)
        t1 = time.process_time()
        st = {} if stats is None else stats  # the simulator's own dict, when it passes one
        try:
            return self._evaluate(fn, args, outputs, stats=st)
        finally:
            self.t_int += time.process_time() - t1
            self.calls += 1
            self.nsteps += int(st.get("nsteps", 0))
            self.nfevals += int(st.get("nfevals", 0))

    def signals(self, *a: Any, **k: Any) -> Any:
        t0 = time.process_time()
        try:
            return self._signals(*a, **k)
        finally:
            self.t_sig += time.process_time() - t0

    def __enter__(self) -> _Recorder:
        integ._integrator, integ._signals = self.integrator, self.signals
        integ.evaluate = self.evaluate
        return self

    def __exit__(self, *exc: Any) -> None:
        integ._integrator, integ._signals = self._integrator, self._signals
        integ.evaluate = self._evaluate


def cost_shares(terms: Mapping[str, float], total: float) -> dict[str, float]:
    """Each term's share of ``total`` (the Python term is what the others leave)."""
    named = {k: max(0.0, v) for k, v in terms.items()}
    named["python and the rest"] = max(0.0, total - sum(named.values()))
    return {k: v / total for k, v in named.items()}


def run_cost(scen: Any, opts: SimulationOptions, c_eval_us: float, repeats: int = 3) -> dict:
    """The cost model of ``scen.run(options=opts)`` (warm caches): each term in CPU
    seconds, its share, the step and evaluation counts and the floor
    ``n_fevals * c_eval``."""
    scen.run(options=opts)  # warm: integrators and compiled code built
    rows = []
    for _ in range(repeats):
        t0 = time.process_time()
        with _Recorder() as rec:
            r = scen.run(options=opts)
        total = time.process_time() - t0
        assert r.ok, r.failure
        rows.append((total, rec))
    total, rec = sorted(rows, key=lambda tr: tr[0])[len(rows) // 2]  # the median run
    rhs_work = rec.nfevals * c_eval_us * 1e-6
    terms = {
        "rhs evaluations (n_fevals x c_eval)": rhs_work,
        "cvodes around them": rec.t_int - rhs_work,
        "signal logging": rec.t_sig,
        "integrator setup / lookup": rec.t_setup,
    }
    return {
        "options": {k: v for k, v in opts.to_config().items() if k in ("jit", "chunk", "signals")},
        "cpu_total": total,
        "wall_total_of_last": r.meta["wall_time"],
        "nsteps": rec.nsteps,
        "nfevals": rec.nfevals,
        "fevals_per_step": rec.nfevals / max(1, rec.nsteps),
        "integrator_calls": rec.calls,
        "c_eval_us": c_eval_us,
        "integration_cpu": rec.t_int,
        "cvodes_us_per_step": 1e6 * (rec.t_int - rhs_work) / max(1, rec.nsteps),
        "terms_s": {**terms, "python and the rest": total - sum(terms.values())},
        "shares": cost_shares(terms, total),
        "floor_s": rhs_work,
    }


# -- what sets the step count --------------------------------------------------------------


def _scenario(sid: str, over: Mapping[str, Any]) -> Any:
    return load_scenario(sid, dict(over))


def step_count(
    sid: str = "paper-case3-v1",
    over: Mapping[str, Any] | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
) -> dict[str, Any]:
    """CVODES Adams steps and RHS evaluations for the scenario's run, one integrator call
    per segment between fault onsets (the compiled lean right-hand side)."""
    sc = _scenario(sid, over or {})
    loop = sc.loop
    rhs = compiled_rhs(loop)
    X = ca.MX.sym("X", rhs.size1_in(1))
    P = ca.MX.sym("P", rhs.size1_in(2))
    t = ca.MX.sym("t")
    dae = {"x": X, "p": P, "t": t, "ode": rhs(t, X, P)}
    io: dict[str, float | str] = {"abstol": atol, "reltol": rtol, "max_num_steps": 10**6, **ADAMS}
    t_final = sc.options.t_final
    edges = [0.0, *sc.faults.breakpoints(t_final, 0.0), t_final]
    Xk = loop.initial_state(sc.x0)
    ns = nf = 0
    t0 = time.process_time()
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        grid = list(np.linspace(a, b, max(2, round((b - a) / sc.options.dt)) + 1)[1:])
        F = ca.integrator("steps", "cvodes", dae, a, grid, io)
        res = F(x0=Xk, p=loop.parameters(0.5 * (a + b)))
        st = F.stats()
        ns, nf = ns + int(st["nsteps"]), nf + int(st["nfevals"])
        Xk = np.asarray(res["xf"])[:, -1]
    return {"nsteps": ns, "nfevals": nf, "cpu": time.process_time() - t0, "h_mean": t_final / ns}


def fast_mode(
    sid: str = "paper-case3-v1", over: Mapping[str, Any] | None = None, n: int = 40
) -> dict[str, Any]:
    """The fastest eigenvalue of ``jacobian(rhs, X)`` at ``n`` logged states of a run, the
    state blocks of its eigenvector, and the plant's loop gain ``d x2'/d y`` (whose square
    root the fast mode's magnitude follows)."""
    sc = _scenario(sid, over or {})
    loop = sc.loop
    r = sc.run(keep_state=True)
    rhs = lean_rhs(loop)
    X = ca.SX.sym("X", rhs.size1_in(1))
    P = ca.SX.sym("P", rhs.size1_in(2))
    t = ca.SX.sym("t")
    J = ca.Function("J", [t, X, P], [ca.jacobian(rhs(t, X, P), X)])
    sl = loop.layout.slices()
    idx = np.linspace(0, r.t.size - 1, n).astype(int)
    lam, gain, share = [], [], dict.fromkeys(sl, 0.0)
    for i in idx:
        ti = float(r.t[i])
        M = np.asarray(J(ti, r["state"][i], loop.parameters(ti)))
        w, V = np.linalg.eig(M)
        k = int(np.argmax(np.abs(w)))
        lam.append(w[k])
        gain.append(M[1, 0] if loop.plant.n > 1 else M[0, 0])
        v = np.abs(V[:, k]) ** 2
        v /= v.sum()
        for name, s in sl.items():
            share[name] += float(v[s].sum()) / n
    lam_a = np.array(lam)
    mag = np.abs(lam_a)
    return {
        "lambda_abs_mean": float(mag.mean()),
        "lambda_abs_median": float(np.median(mag)),
        "lambda_abs_max": float(mag.max()),
        "lambda_example": [float(lam_a[n // 2].real), float(abs(lam_a[n // 2].imag))],
        "imag_over_abs_median": float(np.median(np.abs(lam_a.imag) / mag)),
        "sqrt_abs_dx2dy_mean": float(np.mean(np.sqrt(np.abs(gain)))),
        "eigvec_blocks": {
            k: v for k, v in sorted(share.items(), key=lambda kv: -kv[1]) if v > 0.01
        },
    }


def predicted_steps(lambda_abs_mean: float, t_span: float, h_lambda: float) -> float:
    """Steps of a stability-limited integrator: ``t_span * |lambda| / (h |lambda|)``."""
    return t_span * lambda_abs_mean / h_lambda


def sensitivity(quick: bool) -> dict[str, Any]:
    """Step counts and the fast mode for one-constant changes of Case 3, then rtol."""
    names = QUICK_SENSITIVITY if quick else tuple(SENSITIVITY)
    rows: dict[str, Any] = {}
    for name in names:
        over = SENSITIVITY[name]
        row = {"set": over, **step_count("paper-case3-v1", over)}
        row.update(fast_mode("paper-case3-v1", over, 24 if quick else 40))
        rows[name] = row
    base = rows[names[0]]
    h_lam = base["h_mean"] * base["lambda_abs_mean"]
    for row in rows.values():
        row["predicted_nsteps"] = predicted_steps(row["lambda_abs_mean"], 60.0, h_lam)
    rt = {f"{r:g}": step_count("paper-case3-v1", {}, r, r * 1e-2) for r in RTOLS}
    case2 = {
        f"Gamma_mu = Gamma_nu = {g:g}": step_count(
            "paper-case2-v1", {"controller.gamma_mu": g, "controller.gamma_nu": g}
        )
        for g in (12.0, 55.0)
    }
    return {
        "constants": rows,
        "h_lambda_default": h_lam,
        "rtol (atol = rtol/100)": rt,
        "case2": case2,
    }
