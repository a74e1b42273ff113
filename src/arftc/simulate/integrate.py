"""Piecewise integration of the closed loop with CasADi (CVODES or fixed-step RK).

Fault onsets split the horizon into segments; within a segment the fault
parameters are constant, so the right-hand side never tests ``t``. Each
segment is integrated in chunks of output points; states are checked after
every chunk, so a run that blows up stops with a structured failure and keeps
everything before it.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import CONFIG, Finite, NonNegative, Positive
from .._validation import ConfigError
from .._version import __version__
from .cache import CACHE
from .closed_loop import ClosedLoop
from .result import Failure, Result, Status

__all__ = ["SimulationOptions", "cache_info", "simulate"]


@dataclass(frozen=True)
class SimulationOptions:
    """Horizon, output grid and integrator settings.

    Parameters
    ----------
    t_final : float
        End time (s).
    dt : float
        Output-grid spacing (s); fault onsets are added to the grid.
    t0 : float
        Start time.
    method : {"cvodes", "rk"}
        CVODES (variable step and order; default) or CasADi's fixed-step RK4.
    multistep : {"adams", "bdf"}
        CVODES scheme: Adams with functional iteration (default: measured 12x
        faster on the paper's 172-state loop, which is oscillatory rather than
        stiff) or BDF with Newton iteration and a dense Jacobian (for stiff loops).
    rtol, atol : float
        CVODES tolerances.
    rk_substeps : int
        RK4 steps per output interval (``method="rk"``).
    chunk : int
        Output intervals per integrator call (the granularity of blow-up checks).
    max_state : float
        A state entry above this magnitude counts as divergence.
    max_num_steps : int
        CVODES step limit per call.
    jit : bool
        Compile the closed-loop right-hand side to C (CasADi code generation +
        the system C compiler) and integrate the compiled function; cached on
        disk by the loop's structure (``ARFTC_CACHE_DIR``, default
        ``~/.cache/arftc``), so repeated runs and campaign workers compile once.
        Measured 3.4x faster per CVODES call on the paper's loop; compiling takes
        about 0.7 s the first time.
    time_limit : float
        Wall-clock budget of one run (s), checked between integration chunks;
        when it is used up the run stops with status TIMEOUT and a failure of
        signal ``"wall_clock"``, keeping what was computed. ``0`` (default): no
        limit. (A number rather than ``None`` for "no limit", because the
        scenario-file schema and its TOML writer take every field's default.)
    max_steps : int
        Budget of CVODES steps for the whole run, checked between integration
        chunks (so it may be exceeded by at most one chunk's ``max_num_steps``);
        when it is used up the run stops with status TIMEOUT and a failure of
        signal ``"step_budget"``. Unlike ``time_limit`` it does not depend on the
        machine or its load, so tuning and campaign results are reproducible.
        ``0`` (default): no budget.
    """

    __pydantic_config__ = CONFIG
    t_final: Positive = 60.0
    dt: Positive = 0.01
    t0: Finite = 0.0
    method: Literal["cvodes", "rk"] = "cvodes"
    multistep: Literal["adams", "bdf"] = "adams"
    rtol: Positive = 1e-6
    atol: Positive = 1e-8
    rk_substeps: Annotated[int, Field(ge=1)] = 4
    chunk: Annotated[int, Field(ge=1)] = 200
    max_state: Positive = 1e8
    max_num_steps: Annotated[int, Field(ge=1)] = 200000
    jit: bool = False
    time_limit: NonNegative = 0.0
    max_steps: Annotated[int, Field(ge=0)] = 0
    METHODS: ClassVar[tuple[str, ...]] = ("cvodes", "rk")

    def __post_init__(self) -> None:
        if self.multistep not in ("adams", "bdf"):
            raise ConfigError("simulation.multistep", "must be 'adams' or 'bdf'")
        if self.method not in self.METHODS:
            raise ConfigError(
                "simulation.method", f"unknown method {self.method!r}; use {self.METHODS}"
            )
        for k in ("t_final", "dt", "rtol", "atol", "max_state"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"simulation.{k}", "must be finite and > 0")
        if not np.isfinite(self.t0) or self.t_final <= self.t0:
            raise ConfigError("simulation.t_final", "must be greater than t0")
        if self.dt > self.t_final - self.t0:
            raise ConfigError("simulation.dt", "is longer than the horizon")
        tl = self.time_limit
        if isinstance(tl, bool) or not isinstance(tl, (int, float)) or not 0 <= tl < np.inf:
            raise ConfigError("simulation.time_limit", "must be a finite number >= 0 (0: no limit)")
        ms = self.max_steps
        if isinstance(ms, bool) or not isinstance(ms, int) or ms < 0:
            raise ConfigError("simulation.max_steps", "must be an integer >= 0 (0: no budget)")
        for k in ("rk_substeps", "chunk", "max_num_steps"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"simulation.{k}", "must be an integer >= 1")

    def grid(self) -> np.ndarray:
        n = int(round((self.t_final - self.t0) / self.dt))
        g = self.t0 + self.dt * np.arange(n + 1)
        if g[-1] < self.t_final - 1e-12 * max(1.0, abs(self.t_final)):
            g = np.append(g, self.t_final)
        g[-1] = self.t_final
        return g

    def to_config(self) -> dict[str, Any]:
        d = asdict(self)
        return d


def cache_info() -> dict[str, int]:
    """Counters of the integrator and compiled-code caches (built vs reused)."""
    return CACHE.info()


def cache_dir() -> Path:
    return Path(os.environ.get("ARFTC_CACHE_DIR", Path.home() / ".cache" / "arftc"))


def compiled_rhs(loop: ClosedLoop) -> ca.Function:
    """The loop's right-hand side as compiled C (see :func:`compile_function`)."""
    return compile_function(loop.rhs, loop.structure_key)


def compile_function(fn: ca.Function, structure_key: str) -> ca.Function:
    """``fn`` as compiled C, from the disk cache when present.

    The cache key is ``structure_key`` (the hash of ``fn`` itself: the loop's
    ``structure_key`` for its right-hand side, ``outputs_key`` for its signals),
    the function's name and the CasADi version, so equal structures (e.g. the
    runs of a campaign, or workers) share one library and compile once.
    """
    key = f"{fn.name()}_{structure_key}-{ca.__version__}"
    hit = CACHE.compiled.get(key)
    if hit is not None:
        return hit
    lib = cache_dir() / "jit" / f"{key}.so"
    if not lib.exists():
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            cg = ca.CodeGenerator("fn.c", {"with_header": False})
            cg.add(fn)
            cg.generate(tmp + os.sep)
            out = Path(tmp) / "fn.so"
            cc = os.environ.get("CC", "gcc")
            cmd = [cc, "-O1", "-fPIC", "-shared", str(Path(tmp) / "fn.c"), "-o", str(out)]
            try:
                subprocess.run(cmd, check=True, capture_output=True)
            except (OSError, subprocess.CalledProcessError) as exc:
                raise RuntimeError(f"jit: compiling {fn.name()} with {cc!r} failed: {exc}") from exc
            os.replace(out, lib)  # atomic: concurrent workers never load a half-written file
        CACHE.stats["jit_compiled"] += 1
    compiled = ca.external(fn.name(), str(lib), {"enable_fd": True})
    CACHE.stats["jit_loaded"] += 1
    CACHE.compiled[key] = compiled
    return compiled


def _integrator(loop: ClosedLoop, opts: SimulationOptions, norm: tuple[float, ...]) -> ca.Function:
    key = (
        loop.structure_key,
        opts.method,
        opts.multistep,
        opts.rtol,
        opts.atol,
        opts.rk_substeps,
        opts.max_num_steps,
        opts.jit,
        norm,
    )
    hit = CACHE.integrators.get(key)
    if hit is not None:
        CACHE.stats["integrator_cache_hits"] += 1
        return hit
    rhs = compiled_rhs(loop) if opts.jit else loop.rhs
    nx = rhs.size1_in(1)
    S = ca.MX if opts.jit else ca.SX
    X = S.sym("X", nx)
    tau = S.sym("tau")
    pa = S.sym("pa", 2 + rhs.size1_in(2))
    t0, h, P = pa[0], pa[1], pa[2:]
    ode = h * rhs(t0 + h * tau, X, P)
    dae = {"x": X, "p": pa, "t": tau, "ode": ode}
    if opts.method == "cvodes":
        io = {"abstol": opts.atol, "reltol": opts.rtol, "max_num_steps": opts.max_num_steps}
        if opts.multistep == "adams":
            io.update(linear_multistep_method="adams", nonlinear_solver_iteration="functional")
    else:
        # norm points are equally spaced for the chunks that use RK
        io = {"number_of_finite_elements": opts.rk_substeps * len(norm)}
    fn = ca.integrator("closed_loop", opts.method, dae, 0.0, list(norm), io)
    CACHE.integrators[key] = fn
    CACHE.stats["integrators_built"] += 1
    return fn


def _worst_block(loop: ClosedLoop, X: np.ndarray) -> str:
    sl = loop.layout.slices()
    bad = ~np.isfinite(X)
    for name, s in sl.items():
        if bad[s].any():
            return name
    mags = {
        name: float(np.max(np.abs(X[s]))) if s.stop > s.start else 0.0 for name, s in sl.items()
    }
    return max(mags, key=mags.__getitem__)


def simulate(
    loop: ClosedLoop,
    x0: Any,
    options: SimulationOptions | None = None,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
) -> Result:
    """Integrate the closed loop and log its signals on the output grid.

    Parameters
    ----------
    loop : ClosedLoop
    x0 : array_like
        Initial plant state.
    options : SimulationOptions
    seed : int, optional
        Recorded in the result (for drawn scenarios).
    config : dict, optional
        Configuration to record; built from the loop's parts if omitted.
    keep_state : bool
        Also return the full integrated state as signal ``"state"``.
    b : array_like, optional
        Override the plant's true gains (same structure, no rebuild).

    Returns
    -------
    Result
        Status OK, DIVERGED (non-finite or above ``max_state``; the offending
        state block is named) or SOLVER_FAILURE (with the solver's message);
        signals up to the last valid time either way.
    """
    opts = options or SimulationOptions()
    wall0 = time.perf_counter()
    schedule = loop.schedule
    X0 = loop.initial_state(x0, opts.t0)
    grid = opts.grid()
    bps = schedule.breakpoints(opts.t_final, opts.t0)
    grid = np.unique(np.concatenate([grid, bps]))
    edges = [opts.t0, *bps, opts.t_final]
    states = [X0]
    times = [grid[0]]
    status, failure = Status.OK, None
    X = X0
    n_steps = 0
    for a_seg, b_seg in zip(edges[:-1], edges[1:], strict=True):
        P = loop.parameters(0.5 * (a_seg + b_seg), b)
        pts = grid[(grid > a_seg) & (grid <= b_seg)]
        start = a_seg
        for c0 in range(0, pts.size, opts.chunk):
            chunk = pts[c0 : c0 + opts.chunk]
            h = float(chunk[-1] - start)
            norm = tuple(np.round((chunk - start) / h, 12))
            try:
                integ = _integrator(loop, opts, norm)
                Xs = np.asarray(integ(x0=X, p=np.concatenate([[start, h], P]))["xf"])
                n_steps += int(integ.stats().get("nsteps", 0))
                fail_msg = None
            except RuntimeError as exc:
                Xs, fail_msg = None, str(exc).strip().splitlines()[-1][:500]
            if Xs is None:
                # localise the failure to one output interval, keeping the good points
                Xs_list, tprev = [], start
                for tj in chunk:
                    try:
                        step = _integrator(loop, opts, (1.0,))
                        xj = np.asarray(
                            step(
                                x0=X if not Xs_list else Xs_list[-1],
                                p=np.concatenate([[tprev, tj - tprev], P]),
                            )["xf"]
                        ).ravel()
                    except RuntimeError as exc:
                        fail_msg = str(exc).strip().splitlines()[-1][:500]
                        break
                    Xs_list.append(xj)
                    tprev = tj
                Xs = np.array(Xs_list).T.reshape(X.size, -1)
                solver_failed = True
            else:
                solver_failed = False
            ok_cols = np.all(np.isfinite(Xs), axis=0) & np.all(np.abs(Xs) <= opts.max_state, axis=0)
            n_ok = int(np.argmin(ok_cols)) if not ok_cols.all() else Xs.shape[1]
            states.extend(Xs[:, :n_ok].T)
            times.extend(chunk[:n_ok])
            if n_ok < Xs.shape[1]:
                bad = Xs[:, n_ok]
                status = Status.DIVERGED
                failure = Failure(
                    float(times[-1]),
                    _worst_block(loop, bad),
                    f"state left the finite bound max_state = {opts.max_state:g} before t = {chunk[n_ok]:g}",
                )
                break
            if solver_failed:
                status = Status.SOLVER_FAILURE
                last = states[-1]
                blk = _worst_block(loop, last)
                big = float(np.max(np.abs(last)))
                failure = Failure(
                    float(times[-1]), blk, f"{fail_msg} (largest |state| = {big:.3g} in {blk!r})"
                )
                if big > 1e6:
                    status = Status.DIVERGED
                break
            X = Xs[:, -1]
            start = float(chunk[-1])
            if opts.max_steps and n_steps > opts.max_steps and start < opts.t_final:
                status = Status.TIMEOUT
                failure = Failure(
                    float(times[-1]),
                    "step_budget",
                    f"step budget max_steps = {opts.max_steps} used up ({n_steps} solver steps)",
                )
                break
            elapsed = time.perf_counter() - wall0
            if opts.time_limit and elapsed > opts.time_limit and start < opts.t_final:
                status = Status.TIMEOUT
                failure = Failure(
                    float(times[-1]),
                    "wall_clock",
                    f"time limit {opts.time_limit:g} s exceeded ({elapsed:.3g} s of wall time)",
                )
                break
        if failure is not None:
            break
    T = np.asarray(times)
    XX = np.asarray(states)
    signals = _signals(loop, T, XX, b, keep_state, opts.jit)
    meta: dict[str, Any] = {
        "wall_time": time.perf_counter() - wall0,
        "n_states": int(X0.size),
        "n_steps": n_steps,
        "breakpoints": list(bps),
        "state_blocks": {k: [s.start, s.stop] for k, s in loop.layout.slices().items()},
    }
    th = getattr(loop.controller, "theta_slices", None)
    if th is not None:
        meta["theta_blocks"] = {k: [s.start, s.stop] for k, s in th().items()}
    cfg = config if config is not None else default_config(loop, x0, opts)
    return Result(T, signals, status, failure, cfg, seed, __version__, meta)


def default_config(loop: ClosedLoop, x0: Any, opts: SimulationOptions) -> dict[str, Any]:
    return {
        "plant": loop.plant.to_config(),
        "controller": loop.controller.to_config(),
        "reference": loop.reference.to_config(),
        "faults": loop.schedule.to_config(),
        "x0": np.asarray(x0, dtype=float).ravel().tolist(),
        "simulation": opts.to_config(),
    }


def _phases(loop: ClosedLoop, T: np.ndarray, b: Any) -> tuple[np.ndarray, np.ndarray]:
    """Parameters P (n_params, N) and fault-mode flags (N, q) at each output time.

    Evaluated once per phase between onsets (an onset time already belongs to
    the new phase), then spread over the grid.
    """
    onsets = np.asarray(sorted({f.onset for f in loop.schedule.faults}), dtype=float)
    starts = np.concatenate([[-np.inf], onsets])
    phase = np.searchsorted(onsets, T, side="right")
    P = np.column_stack(
        [loop.parameters(float(max(s, T[0] if T.size else 0.0)), b) for s in starts]
    )
    flags = np.array([loop.schedule.mode_flags(float(max(s, 0.0))) for s in starts]).reshape(
        len(starts), -1
    )
    return P[:, phase], flags[phase]


def _signals(
    loop: ClosedLoop, T: np.ndarray, XX: np.ndarray, b: Any, keep_state: bool, jit: bool = False
) -> dict[str, np.ndarray]:
    fn, names = loop.outputs
    N = T.size
    Ps, flags = _phases(loop, T, b)
    if N:
        # keyed by structure, not by loop object: a campaign's runs share one mapped function
        key = (loop.outputs_key, N, jit)
        mapped = CACHE.output_maps.get(key)
        if mapped is None:
            base = compile_function(fn, loop.outputs_key) if jit else fn
            mapped = base.map(N)
            CACHE.output_maps[key] = mapped
        vals = mapped(T.reshape(1, -1), XX.T, Ps)
    else:
        vals = [np.zeros((1, 0))] * len(names)
    if len(names) == 1:
        vals = [vals]
    out: dict[str, np.ndarray] = {}
    for name, v in zip(names, vals, strict=True):
        arr = np.asarray(v).T  # (N, k)
        out[name] = arr[:, 0] if arr.shape[1] == 1 else arr
    blocks = loop.layout.unflatten(XX)
    for name in ("x", *loop.controller.logged_blocks()):
        out[name] = blocks[name]
    out["fault_mode"] = flags
    if keep_state:
        out["state"] = XX
    return out
