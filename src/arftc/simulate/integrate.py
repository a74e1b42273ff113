"""Piecewise integration of the closed loop with CasADi (CVODES or fixed-step RK).

Fault onsets split the horizon into segments; within a segment the fault
parameters are constant, so the right-hand side never tests ``t``. Each
segment is integrated in chunks of output points; states are checked after
every chunk, so a run that blows up stops with a structured failure and keeps
everything before it.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, cast, get_args

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import (
    CONFIG,
    INTEGER,
    Finite,
    Flag,
    Index,
    NonNegative,
    Positive,
    check_fields,
    hint,
    number,
)
from .._limits import check_limit, memory_mib
from .._validation import ConfigError
from .._version import __version__
from .cache import CACHE
from .closed_loop import ClosedLoop
from .diagnose import (
    capped_output,
    describe_row,
    locate_nonfinite,
    simulation_times,
    solver_clock,
)
from .lean import lean, select_outputs
from .result import Failure, Result, Status

__all__ = ["DIAGNOSTICS", "Method", "SimulationOptions", "cache_info", "logged_names", "simulate"]

#: Signals of the loop's outputs that are diagnostics: logged only on request
#: (``SimulationOptions(signals=("default", "alpha_dot"))`` or ``("all",)``).
DIAGNOSTICS: tuple[str, ...] = ("alpha_dot",)
#: Group names in ``SimulationOptions.signals``.
SIGNAL_GROUPS: tuple[str, ...] = ("default", "all")


Method = Literal["cvodes", "rk", "dopri5"]
"""An integrator of :class:`SimulationOptions` (campaigns and studies default to dopri5)."""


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
    method : {"cvodes", "rk", "dopri5"}
        CVODES (variable step and order; default), CasADi's fixed-step RK4, or the
        compiled Dormand-Prince 5(4) lane integrator (:mod:`~arftc.simulate.dopri5`:
        adaptive steps, ``rtol`` and ``atol`` as for CVODES, always compiled; runs of one
        structure can be integrated together by
        :func:`~arftc.simulate.batch.simulate_batch`, which campaigns and tuning do). A
        sampled loop (``[implementation]``) integrates its plant between samples with
        fixed-step RK4 for ``"rk"`` and with CVODES otherwise (``"dopri5"`` included).
    multistep : {"adams", "bdf"}
        CVODES scheme: Adams with functional iteration (default: measured 12x
        faster on the paper's 172-state loop, which is oscillatory rather than
        stiff) or BDF with Newton iteration and a dense Jacobian (for stiff loops).
    rtol, atol : float
        CVODES tolerances.
    rk_substeps : int
        RK4 steps per output interval (``method="rk"``), at most 1000: the steps are
        unrolled into the integrator (per sample in a sampled loop), so a huge count hangs
        or overflows CasADi's step counter rather than adding accuracy.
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
        Wall-clock budget of one run (s), checked between integration chunks,
        which then grow from one output point, doubling up to ``chunk`` (so the
        limit is overrun by at most one chunk's integration; a smaller ``chunk``
        checks it more often); when it is used up the run stops with status
        TIMEOUT and a failure of signal ``"wall_clock"``, keeping what was
        computed. ``0`` (default): no limit. (A number rather than ``None`` for "no limit", because the
        scenario-file schema and its TOML writer take every field's default.)
    max_steps : int
        Budget of CVODES steps for the whole run, checked between integration
        chunks (so it may be exceeded by at most one chunk's ``max_num_steps``);
        when it is used up the run stops with status TIMEOUT and a failure of
        signal ``"step_budget"``. Unlike ``time_limit`` it does not depend on the
        machine or its load, so tuning and campaign results are reproducible.
        With ``method = "dopri5"`` it counts every step attempted (accepted or
        rejected) and is checked after each step, exactly. ``0`` (default): no budget.
    signals : tuple of str
        The signals to log. Empty (default) means ``("default",)``: every signal of
        the loop except the diagnostics in :data:`DIAGNOSTICS` (``alpha_dot``), plus
        the state blocks (``x``, ``theta_hat``, ...) and ``fault_mode``. ``"all"``
        adds the diagnostics; other entries name single signals or state blocks, e.g.
        ``("default", "alpha_dot")`` or just ``("z", "u")`` (then only those, which
        saves the evaluation of the rest and the memory of the blocks). Only the
        requested outputs are evaluated on the output grid.
    """

    __pydantic_config__ = CONFIG
    t_final: Positive = 60.0
    dt: Positive = 0.01
    t0: Finite = 0.0
    method: Method = "cvodes"
    multistep: Literal["adams", "bdf"] = "adams"
    rtol: Positive = 1e-6
    atol: Positive = 1e-8
    rk_substeps: Annotated[int, Field(ge=1, le=1000), INTEGER] = 4
    chunk: Annotated[int, Field(ge=1), INTEGER] = 200
    max_state: Positive = 1e8
    max_num_steps: Annotated[int, Field(ge=1), INTEGER] = 200000
    jit: Flag = False
    time_limit: NonNegative = 0.0
    max_steps: Index = 0
    signals: tuple[Annotated[str, Field(min_length=1)], ...] = ()
    METHODS: ClassVar[tuple[str, ...]] = get_args(Method)

    def __post_init__(self) -> None:
        check_fields(self, "simulation")
        if self.t_final <= self.t0:
            why = f"must be greater than t0 = {number(self.t0)}, got {number(self.t_final)}"
            raise ConfigError("simulation.t_final", why)
        self._check_grid()
        if self.dt > self.t_final - self.t0:
            why = f"is longer than the horizon t_final - t0 = {number(self.t_final - self.t0)}, got {number(self.dt)}"
            raise ConfigError("simulation.dt", why)

    def _check_grid(self) -> None:
        """Refuse a grid that overflows, cannot resolve its times or is too long (no allocation)."""
        t0, t1, dt = self.t0, self.t_final, self.dt
        span = t1 - t0
        field = "simulation.t0" if abs(t0) > abs(t1) else "simulation.t_final"
        if not np.isfinite(span):
            raise ConfigError(
                field, f"the horizon t_final - t0 = {number(t1)} - {number(t0)} overflows"
            )
        field = field if span > 1e6 or abs(t0) > abs(t1) else "simulation.dt"
        check_limit(
            field,
            "grid_points",
            span / dt,
            f"the output grid (t_final - t0) / dt = {span:g} / {dt:g}",
        )
        scale = max(1.0, abs(t0), abs(t1))
        if dt < 1e-9 * scale:
            raise ConfigError(
                "simulation.dt",
                f"{dt:g} is too small for times of magnitude {scale:g}: grid times would not "
                f"differ in floating point (need dt >= {1e-9 * scale:g})",
            )

    def n_points(self) -> int:
        """Points of the output grid (without the fault onsets added to it)."""
        return int(round((self.t_final - self.t0) / self.dt)) + 2

    def grid(self) -> np.ndarray:
        n = int(round((self.t_final - self.t0) / self.dt))
        g = self.t0 + self.dt * np.arange(n + 1)
        if g[-1] < self.t_final - 1e-12 * max(1.0, abs(self.t_final)):
            g = np.append(g, self.t_final)
        g[-1] = self.t_final
        return g

    def to_config(self) -> dict[str, Any]:
        d = asdict(self)
        d["signals"] = list(self.signals)
        return d


def check_run_memory(loop: ClosedLoop, opts: SimulationOptions) -> None:
    """Refuse a run whose logged states and signals would exceed the memory limit.

    The estimate counts the integrated states and every logged signal at each output point,
    eight bytes each, times six (the state list, its array, the mapped outputs, the result's
    arrays and the files' copies).
    """
    width = loop.layout.size + sum(size for _, size in loop.signal_sizes)
    points = opts.n_points() + 2 * len(loop.schedule.faults)
    field = "simulation.dt" if opts.t_final - opts.t0 < 1e6 else "simulation.t_final"
    what = f"the run ({points} output points x {width} logged values)"
    memory_mib(field, 48.0 * points * width, what)


def cache_info() -> dict[str, int]:
    """Counters of the integrator and compiled-code caches (built vs reused)."""
    return CACHE.info()


def cache_dir() -> Path:
    return Path(os.environ.get("ARFTC_CACHE_DIR", Path.home() / ".cache" / "arftc"))


def lean_rhs(loop: ClosedLoop) -> ca.Function:
    """The loop's right-hand side with common subexpressions eliminated (see
    :func:`~arftc.simulate.lean.lean`), cached by structure."""
    key = loop.structure_key
    hit = CACHE.lean.get(key)
    if hit is None:
        hit = CACHE.lean[key] = lean(loop.rhs)
    return hit


def compiled_rhs(loop: ClosedLoop) -> ca.Function:
    """The loop's lean right-hand side as compiled C (see :func:`compile_function`)."""
    return compile_function(lean_rhs(loop), loop.structure_key + "-lean")


#: Compiler flag sets tried in order (after ``ARFTC_CFLAGS``, when set): the first that
#: compiles is used. ``-march=native`` fails on compilers or machines without it.
#: ``-ffp-contract=off``: no fused multiply-adds, so the compiled code rounds like the
#: CasADi VM (with FMA contraction, Case 1's sensitive start-up moved y by 3e-6).
FLAG_SETS: tuple[tuple[str, ...], ...] = (
    ("-O3", "-march=native", "-ffp-contract=off"),
    ("-O3", "-ffp-contract=off"),
    ("-O1",),
)


def flag_sets() -> tuple[tuple[str, ...], ...]:
    """Compiler flag sets in order of preference: ``ARFTC_CFLAGS`` (split like a shell
    command line) first when set, then :data:`FLAG_SETS`."""
    env = os.environ.get("ARFTC_CFLAGS")
    user = (tuple(shlex.split(env)),) if env and env.strip() else ()
    return tuple(dict.fromkeys((*user, *FLAG_SETS)))


def _cpu_tag() -> str:
    """What ``-march=native`` compiles for: the CPU's model and feature flags (Linux
    ``/proc/cpuinfo``; else the platform's processor string), hashed."""
    try:
        text = Path("/proc/cpuinfo").read_text()
        lines = [ln for ln in text.splitlines() if ln.startswith(("flags", "model name"))][:2]
        ident = "\n".join(lines)
    except OSError:
        ident = ""
    return ident or f"{platform.machine()} {platform.processor()}"


def flags_tag(cc: str, flags: tuple[str, ...]) -> str:
    """Short hash of the compiler and its flags (and of the CPU when the flags target
    the machine), part of the disk-cache key of compiled code."""
    ident = " ".join((cc, *flags))
    if any(f.startswith(("-march=native", "-mtune=native", "-mcpu=native")) for f in flags):
        ident += "\n" + _cpu_tag()
    return hashlib.sha256(ident.encode()).hexdigest()[:8]


def compile_function(fn: ca.Function, structure_key: str) -> ca.Function:
    """``fn`` as compiled C, from the disk cache when present.

    The cache key is ``structure_key`` (the hash of ``fn`` itself: the loop's
    ``structure_key`` for its right-hand side, ``outputs_key`` for its signals),
    the function's name, the CasADi version and the compiler with its flags
    (:func:`flags_tag`), so equal structures (e.g. the runs of a campaign, or
    workers) share one library and compile once. The flag sets of
    :func:`flag_sets` are tried in order (``-O3 -march=native``, then ``-O3``, then
    ``-O1``); a library already on disk for a preferred set is loaded without
    compiling, and a set that failed to compile is not tried again in this process.
    The flags used are counted in ``CACHE.stats`` (``"jit_flags <flags>"``).
    """

    def write(tmp: Path) -> Path:
        cg = ca.CodeGenerator("fn.c", {"with_header": False})
        cg.add(fn)
        cg.generate(str(tmp) + os.sep)
        return tmp / "fn.c"

    def load(path: str, flags: tuple[str, ...]) -> ca.Function:
        CACHE.stats[f"jit_flags {' '.join(flags)}"] += 1
        return ca.external(fn.name(), path, {"enable_fd": True})

    base = f"{fn.name()}_{structure_key}-{ca.__version__}"  # type: ignore[attr-defined]
    return compile_cached(base, flag_sets(), write, load, f"jit: compiling {fn.name()}")


#: (compiler, flags) that failed to compile in this process.
_FAILED_FLAGS: set[tuple[str, tuple[str, ...]]] = set()


def compile_cached(
    base: str,
    sets: tuple[tuple[str, ...], ...],
    write: Any,
    load: Any,
    what: str,
) -> Any:
    """A compiled library from the process cache, the disk cache or compiled now.

    The key is ``base`` (a structure's hash, names, versions) and the compiler with each
    flag set (:func:`flags_tag`), tried in order: a library on disk for a preferred set is
    loaded without compiling; else ``write(tmp_dir)`` writes the C source and the first
    set that compiles is used (``-l`` entries go to the end of the command line), written
    atomically so that concurrent workers never load a half-written file. A set that fails
    is not tried again in this process. ``load(path, flags)`` turns the library into the
    object cached and returned."""
    cc = os.environ.get("CC", "gcc")
    keys = [(f, f"{base}-{flags_tag(cc, f)}") for f in sets if (cc, f) not in _FAILED_FLAGS]
    for _flags, key in keys:
        hit = CACHE.compiled.get(key)
        if hit is not None:
            return hit
    root = cache_dir() / "jit"
    found = next(((f, k) for f, k in keys if (root / f"{k}.so").exists()), None)
    if found is None:
        root.mkdir(parents=True, exist_ok=True)
        errors = []
        with tempfile.TemporaryDirectory(dir=root) as tmp:
            src, out = write(Path(tmp)), Path(tmp) / "lib.so"
            for flags, key in keys:
                libs = [f for f in flags if f.startswith("-l")]
                opts = [f for f in flags if not f.startswith("-l")]
                cmd = [cc, *opts, "-fPIC", "-shared", str(src), "-o", str(out), *libs]
                try:
                    subprocess.run(cmd, check=True, capture_output=True)
                except (OSError, subprocess.CalledProcessError) as exc:
                    _FAILED_FLAGS.add((cc, flags))
                    err = getattr(exc, "stderr", b"") or b""
                    errors.append(f"{' '.join(flags)}: {exc} {err.decode(errors='replace')[-300:]}")
                    continue
                os.replace(out, root / f"{key}.so")
                CACHE.stats["jit_compiled"] += 1
                found = (flags, key)
                break
        if found is None:
            raise RuntimeError(f"{what} with {cc!r} failed: {'; '.join(errors)}")
    flags, key = found
    lib = load(str(root / f"{key}.so"), flags)
    CACHE.stats["jit_loaded"] += 1
    CACHE.compiled[key] = lib
    return lib


def _next_chunk(opts: SimulationOptions, points: int) -> int:
    """The output points of the chunk after one of ``points``: ``opts.chunk``, or with a
    ``time_limit`` twice as many, from 1 up to ``opts.chunk``.

    The limit is checked between chunks: a stiff loop may take seconds per output point, and
    one chunk of 200 ran 53 s past a limit of 5 s. The sizes do not depend on the clock, so
    a run (and its ``arftc rerun``) is integrated the same way on any machine."""
    return min(opts.chunk, 2 * points) if opts.time_limit else opts.chunk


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
    rhs = compiled_rhs(loop) if opts.jit else lean_rhs(loop)
    nx = rhs.size1_in(1)
    S: Any = ca.MX if opts.jit else ca.SX  # the same calls build either symbol type
    X = S.sym("X", nx)
    tau = S.sym("tau")
    pa = S.sym("pa", 2 + rhs.size1_in(2))
    t0, h, P = pa[0], pa[1], pa[2:]
    ode = h * rhs(t0 + h * tau, X, P)
    dae = {"x": X, "p": pa, "t": tau, "ode": ode}
    io: dict[str, Any]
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


class EvaluationError(RuntimeError):
    """An :func:`evaluate` through buffers that failed, with what it wrote of its outputs.

    CasADi's integrators write each output time's column of ``xf`` into the caller's
    memory when they reach that time, so after CVODES gives up the columns of the output
    times before the failure hold the states it computed, and the others are NaN.

    Parameters
    ----------
    message : str
        The solver's error.
    outputs : list of ndarray
        As :func:`evaluate` returns them; entries not written are NaN.
    """

    def __init__(self, message: str, outputs: list[np.ndarray]) -> None:
        super().__init__(message)
        self.outputs = outputs


def evaluate(
    fn: ca.Function,
    args: dict[int | str, Any],
    outputs: Any = None,
    stats: dict[str, Any] | None = None,
) -> list[np.ndarray]:
    """``fn``'s outputs for numeric ``args``, through CasADi's buffer interface.

    The inputs are read from and the outputs written to NumPy memory directly, so no
    ``DM`` is built: converting a 172 x 6001 state history to and from ``DM`` took
    ~0.2 s, the same evaluation through buffers ~2 ms. Errors of the evaluation (e.g.
    CVODES failures) raise ``RuntimeError`` as with an ordinary call, through buffers an
    :class:`EvaluationError` with the outputs as far as they were written.

    Parameters
    ----------
    fn : casadi.Function
    args : dict
        Input index or name -> array (reshaped to the input's shape in column-major
        order, like CasADi); inputs not given are zero.
    outputs : iterable of int or str, optional
        The outputs wanted (default: all).
    stats : dict, optional
        Updated with the evaluation's statistics (e.g. CVODES ``nsteps``, ``nfevals``),
        also after a failed evaluation when the solver has them.

    Returns
    -------
    list of ndarray
        Each of the output's shape (a transposed view of column-major memory).

    Raises
    ------
    EvaluationError
        If the evaluation through buffers fails (a ``RuntimeError``).
    """
    idx = list(range(fn.n_out())) if outputs is None else list(outputs)
    ins = {fn.index_in(k) if isinstance(k, str) else int(k): v for k, v in args.items()}
    outs = [fn.index_out(k) if isinstance(k, str) else int(k) for k in idx]
    dense = all(fn.sparsity_in(i).is_dense() for i in ins) and all(
        fn.sparsity_out(i).is_dense() for i in outs
    )
    if not dense:  # not needed by the simulator's functions; the ordinary call
        named = fn.call({fn.name_in(i): ca.DM(np.asarray(v, dtype=float)) for i, v in ins.items()})
        if stats is not None:
            stats.update(fn.stats())
        return [np.asarray(named[fn.name_out(i)]) for i in outs]
    buf, trigger = fn.buffer()
    keep = []
    for i, v in ins.items():
        r, c = fn.size_in(i)
        a = np.ascontiguousarray(np.asarray(v, dtype=float).reshape((r, c), order="F").T)
        keep.append(a)
        # casadi's stub wants a size (the binding takes it from the buffer); numpy's stub has
        # no __buffer__ before Python 3.12
        buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
    res = []
    for i in outs:
        r, c = fn.size_out(i)
        a = np.full((c, r), np.nan)  # NaN until written (what a failed evaluation left)
        buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        res.append(a)
    try:
        trigger()
    except RuntimeError as exc:
        raise EvaluationError(str(exc), [a.T for a in res]) from exc
    finally:
        if stats is not None:
            try:
                stats.update(buf.stats())
            except RuntimeError:  # no statistics (the evaluation failed before any)
                pass
    return [a.T for a in res]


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


def options_of(
    options: SimulationOptions | Mapping[str, Any] | None, default: SimulationOptions | None = None
) -> SimulationOptions:
    """``options`` as :class:`SimulationOptions`: as given; a dict of some of its fields
    (``{"t_final": 10}``), which change those of ``default``; or ``default`` if None (the
    defaults if no ``default``)."""
    base = default or SimulationOptions()
    if options is None:
        return base
    if isinstance(options, Mapping):
        known = [f for f in SimulationOptions.__dataclass_fields__ if not f.startswith("_")]
        for key in options:
            if key not in known:
                raise ConfigError(f"simulation.{key}", f"unknown key{hint(key, known)}")
        return replace(base, **options)
    if not isinstance(options, SimulationOptions):
        raise TypeError(
            f"options: expected SimulationOptions or a dict of its fields, got {type(options).__name__}"
        )
    return options


def simulate(
    loop: ClosedLoop,
    x0: Any,
    options: SimulationOptions | Mapping[str, Any] | None = None,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
    state0: np.ndarray | None = None,
) -> Result:
    if not isinstance(loop, ClosedLoop):  # (a plant or a scenario: an AttributeError deep inside)
        raise TypeError(f"simulate: loop must be a ClosedLoop, got {type(loop).__name__}")
    opts = options_of(options)
    check_run_memory(loop, opts)  # (a scenario checks its own options; these may be others)
    with capped_output() as solver:
        r = _simulate(loop, x0, opts, seed=seed, config=config, keep_state=True, b=b, state0=state0)
    X = r.signals["state"] if keep_state else r.signals.pop("state")
    if solver.suppressed:
        r.meta["solver_lines_suppressed"] = solver.suppressed
    fail = r.failure
    if fail is not None and r.status is not Status.TIMEOUT and len(X) and solver.nonfinite:
        where = _explain(loop, float(r.t[-1]), X[-1], loop.parameters(float(r.t[-1]), b), opts)
        path = where.split(" = ", 1)[0].split(":", 1)[0] if where else None
        if where is None and solver.row is not None:  # the solver's row: its state block
            found = describe_row(loop, solver.row)
            if found is not None:
                path = next(
                    k for k, sl in loop.layout.slices().items() if sl.start <= solver.row < sl.stop
                )
                where = f"{found} = non-finite after t = {float(r.t[-1]):.6g}"
        if where is not None:
            r = replace(r, failure=with_first_nonfinite(fail, where, path))
    return r


def diverged_failure(
    loop: ClosedLoop, t: float, bad: np.ndarray, before: float, opts: SimulationOptions
) -> Failure:
    """A state left ``max_state`` (or turned non-finite) between ``t`` and ``before``."""
    msg = f"state left the finite bound max_state = {opts.max_state:g} before t = {before:g}"
    return Failure(float(t), _worst_block(loop, bad), msg)


def budget_failure(t: float, opts: SimulationOptions, n_steps: int) -> Failure:
    msg = f"step budget max_steps = {opts.max_steps} used up ({n_steps} solver steps)"
    return Failure(float(t), "step_budget", msg)


def solver_failure(
    loop: ClosedLoop, t: float, last: np.ndarray, why: str
) -> tuple[Status, Failure]:
    """The solver gave up at ``t`` (``why``): DIVERGED if a state is past 1e6, else
    SOLVER_FAILURE, named by the largest state block."""
    blk, big = _worst_block(loop, last), float(np.max(np.abs(last)))
    status = Status.DIVERGED if big > 1e6 else Status.SOLVER_FAILURE
    return status, Failure(float(t), blk, f"{why} (largest |state| = {big:.3g} in {blk!r})")


def with_first_nonfinite(failure: Failure, where: str, path: str | None = None) -> Failure:
    """``failure`` named by the first non-finite signal ``where`` (see :func:`_explain`)."""
    path = path or where.split(" = ", 1)[0].split(":", 1)[0]
    return Failure(failure.time, path, f"{where} (the first non-finite signal); {failure.message}")


simulate.__doc__ = None  # set below, from _simulate


def _explain(
    loop: ClosedLoop, t: float, X: np.ndarray, P: np.ndarray, opts: SimulationOptions
) -> str | None:
    """Where the right-hand side turns non-finite: at the last good state or just after it."""
    where = locate_nonfinite(loop, t, X, P)
    if where is not None:
        return where
    with np.errstate(all="ignore"):
        dX = np.asarray(loop.rhs(t, X, P)).ravel()
        if not np.all(np.isfinite(dX)):
            return None
        for s in opts.dt * np.geomspace(1e-4, 1.0, 25):
            where = locate_nonfinite(loop, t + s, X + s * dX, P)
            if where is not None:
                return where
    return None


_RHS_FLAGS = ("CV_ILL_INPUT", "RHSFUNC")
"""CVODES's flags of a right-hand side that failed (non-finite): it may then have written
states it did not integrate (a solver pinned at the edge of the valid domain)."""


def _rhs_failed(message: str) -> bool:
    return any(flag in message for flag in _RHS_FLAGS)


def _verified(
    loop: ClosedLoop,
    opts: SimulationOptions,
    P: np.ndarray,
    X: np.ndarray,
    start: float,
    chunk: np.ndarray,
    Xs: np.ndarray,
) -> int:
    """How many of the columns ``Xs`` that CVODES wrote, on the times ``chunk`` after a start
    at ``(start, X)``, hold what integrating the loop gives.

    After a right-hand side turned non-finite, CVODES may go on writing states that are no
    solution (``y`` pinned at ``0+`` past the edge of ``sqrt(y)``'s domain while ``y' =
    -1.2``, for 20 ms) before it gives up. Written intervals are integrated again from their
    written start, the last first: the columns kept end with the last interval that lands on
    its written end (a restart is another computation: within 1e3 times the tolerances).
    What CVODES wrote before its trouble began is its own solution, so the search stops at
    the first interval that agrees.
    """
    step = _integrator(loop, opts, (1.0,))
    for j in range(Xs.shape[1] - 1, -1, -1):
        prev_t, prev_x = (start, X) if j == 0 else (float(chunk[j - 1]), Xs[:, j - 1])
        tj = float(chunk[j])
        try:
            args: dict[int | str, Any] = {
                "x0": prev_x,
                "p": np.concatenate([[prev_t, tj - prev_t], P]),
            }
            with solver_clock(prev_t, tj - prev_t):
                xj = evaluate(step, args, ("xf",))[0].ravel()
        except RuntimeError:
            continue
        if np.allclose(xj, Xs[:, j], rtol=1e3 * opts.rtol, atol=1e3 * opts.atol):
            return j + 1
    return 0


def _solver_message(exc: RuntimeError, t0: float, scale: float) -> str:
    """The last line of the solver's error, its times on the simulation's axis (an integration
    of ``[t0, t0 + scale]`` on normalised time)."""
    return simulation_times(str(exc).strip().splitlines()[-1][:500], t0, scale)


def _simulate(
    loop: ClosedLoop,
    x0: Any,
    options: SimulationOptions | None = None,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
    state0: np.ndarray | None = None,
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
    state0 : array_like, optional
        The full closed-loop state at ``options.t0`` (continues an earlier run, e.g. the
        windows of :func:`~arftc.simulate.endurance.run_streaming`); ``x0`` is then only
        recorded.

    Returns
    -------
    Result
        Status OK, DIVERGED (non-finite or above ``max_state``; the offending
        state block is named) or SOLVER_FAILURE (with the solver's message, at
        the last output time the solver reached); signals up to the last valid
        time either way. When the right-hand side turned non-finite, the failure
        names the first non-finite signal in data-flow order by its key path
        (``plant.f[0]``, ``faults[0]``, ...; see
        :func:`~arftc.simulate.diagnose.locate_nonfinite`). Solver messages are
        capped (:func:`~arftc.simulate.diagnose.capped_output`) and give
        simulation times (:func:`~arftc.simulate.diagnose.solver_clock`).
    """
    opts = options or SimulationOptions()
    if opts.method == "dopri5":  # the compiled lane integrator, one lane used
        from .batch import Job, _run_group

        job = Job(loop, x0, opts, seed, config, keep_state, b, state0)
        return _run_group([job], lanes=1)[0]
    wall0 = time.perf_counter()
    logged_signals(loop, opts.signals)  # unknown names fail before the integration
    schedule = loop.schedule
    X0 = loop.initial_state(x0, opts.t0) if state0 is None else np.array(state0, dtype=float)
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
        c0, size = 0, 1 if opts.time_limit else opts.chunk
        while c0 < pts.size:
            chunk = pts[c0 : c0 + size]
            c0 += chunk.size
            h = float(chunk[-1] - start)
            norm = tuple(np.round((chunk - start) / h, 12))
            try:
                F = _integrator(loop, opts, norm)
                st: dict[str, Any] = {}
                args: dict[int | str, Any] = {"x0": X, "p": np.concatenate([[start, h], P])}
                # CVODES's time is the fraction of the chunk: its messages give the real time
                with solver_clock(start, h):
                    Xs = evaluate(F, args, ("xf",), stats=st)[0]
                n_steps += int(st.get("nsteps", 0))
                solver_failed, fail_msg = False, None
            except RuntimeError as exc:
                fail_msg = _solver_message(exc, start, h)
                # keep the output times CVODES reached before it gave up (the columns it
                # wrote): integrating again from the chunk's start, restarting the solver on
                # each output interval (its step size and order from scratch each time), is
                # another computation, which gave up elsewhere (at 14.01 s for a pass that
                # had reached 14.57 s) or not at all
                got = exc.outputs[0] if isinstance(exc, EvaluationError) else np.zeros((X.size, 0))
                written = ~np.all(np.isnan(got), axis=0)
                Xs = got[:, : int(np.argmin(written)) if not written.all() else written.size]
                if _rhs_failed(str(exc)):
                    Xs = Xs[:, : _verified(loop, opts, P, X, start, chunk, Xs)]
                solver_failed = True
            ok_cols = np.all(np.isfinite(Xs), axis=0) & np.all(np.abs(Xs) <= opts.max_state, axis=0)
            n_ok = int(np.argmin(ok_cols)) if not ok_cols.all() else Xs.shape[1]
            states.extend(Xs[:, :n_ok].T)
            times.extend(chunk[:n_ok])
            if n_ok < Xs.shape[1]:
                status = Status.DIVERGED
                before = cast(float, chunk[n_ok])  # a grid time
                failure = diverged_failure(loop, times[-1], Xs[:, n_ok], before, opts)
                break
            if solver_failed:
                status, failure = solver_failure(loop, times[-1], states[-1], str(fail_msg))
                break
            X = Xs[:, -1]
            start = float(chunk[-1])
            size = _next_chunk(opts, chunk.size)
            if opts.max_steps and n_steps > opts.max_steps and start < opts.t_final:
                status = Status.TIMEOUT
                failure = budget_failure(times[-1], opts, n_steps)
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
    meta = {"n_steps": n_steps, "breakpoints": list(bps)}
    return assemble(
        loop, x0, opts, T, XX, status, failure, meta, wall0, seed, config, keep_state, b
    )


def assemble(
    loop: ClosedLoop,
    x0: Any,
    opts: SimulationOptions,
    T: np.ndarray,
    XX: np.ndarray,
    status: Status,
    failure: Failure | None,
    meta: dict[str, Any],
    wall0: float,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
) -> Result:
    """The :class:`Result` of integrated states ``XX`` on the times ``T``: the requested
    signals evaluated on them, and the metadata (``meta`` first)."""
    jit = opts.jit or opts.method == "dopri5"  # the lane integrator is compiled anyway
    signals = _signals(loop, T, XX, b, keep_state, jit, opts.signals)
    meta = {
        "wall_time": time.perf_counter() - wall0,
        "n_states": int(XX.shape[1]) if XX.ndim == 2 else loop.layout.size,
        **meta,
        "outside_class": list(loop.outside_class),  # empty: the theorem covers them
        "state_blocks": {k: [s.start, s.stop] for k, s in loop.layout.slices().items()},
    }
    th = getattr(loop.controller, "theta_slices", None)
    if th is not None:
        meta["theta_blocks"] = {k: [s.start, s.stop] for k, s in th().items()}
    cfg = config if config is not None else default_config(loop, x0, opts)
    return Result(T, signals, status, failure, cfg, seed, __version__, meta)


simulate.__doc__ = _simulate.__doc__


def default_config(loop: ClosedLoop, x0: Any, opts: SimulationOptions) -> dict[str, Any]:
    return {
        "plant": loop.plant.to_config(),
        "controller": loop.controller.to_config(),
        "reference": loop.reference.to_config(),
        "faults": loop.schedule.to_config(),
        "x0": np.asarray(x0, dtype=float).ravel().tolist(),
        "simulation": opts.to_config(),
        # (scenario files number them from 1: arftc.config.scenario_from_config reads this)
        "actuators_numbered_from": 0,
    }


def _phases(loop: ClosedLoop, T: np.ndarray, b: Any) -> tuple[np.ndarray, np.ndarray]:
    """Parameters P (n_params, N) and fault-mode flags (N, q) at each output time.

    Evaluated once per phase between onsets (an onset time already belongs to
    the new phase), then spread over the grid.
    """
    onsets = np.asarray(loop.schedule.change_times(), dtype=float)  # onsets and ends
    starts = np.concatenate([[-np.inf], onsets])
    phase = np.searchsorted(onsets, T, side="right")
    first = float(T[0]) if T.size else 0.0  # the phase before every onset: at the grid's start
    P = np.column_stack([loop.parameters(max(float(s), first), b) for s in starts])
    flags = np.array([loop.schedule.mode_flags(max(float(s), first)) for s in starts]).reshape(
        len(starts), -1
    )
    return P[:, phase], flags[phase]


def logged_names(
    names: tuple[str, ...], blocks: tuple[str, ...], requested: tuple[str, ...] = ()
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The outputs and state blocks to log for ``SimulationOptions.signals``.

    Parameters
    ----------
    names : tuple of str
        The loop's output signals (``loop.outputs[1]``).
    blocks : tuple of str
        The loggable state blocks (``x``, the controller's logged blocks) and
        ``fault_mode``.
    requested : tuple of str
        ``SimulationOptions.signals``: group names (``"default"``: all but the
        :data:`DIAGNOSTICS`, with every block; ``"all"``: everything) and single
        names; empty means ``("default",)``.

    Returns
    -------
    tuple of str, tuple of str
        The outputs (in the loop's order) and the blocks to log.

    Raises
    ------
    ConfigError
        For a name that is neither a group, an output nor a block of this loop.
    """
    req = requested or ("default",)
    outs: set[str] = set()
    blks: set[str] = set()
    for r in req:
        if r == "all":
            outs.update(names)
            blks.update(blocks)
        elif r == "default":
            outs.update(n for n in names if n not in DIAGNOSTICS)
            blks.update(blocks)
        elif r in names:
            outs.add(r)
        elif r in blocks:
            blks.add(r)
        else:
            have = ", ".join((*SIGNAL_GROUPS, *names, *blocks))
            raise ConfigError("simulation.signals", f"unknown signal {r!r}; this loop has {have}")
    return tuple(n for n in names if n in outs), tuple(b for b in blocks if b in blks)


def logged_signals(loop: ClosedLoop, requested: tuple[str, ...]) -> tuple[tuple[str, ...], ...]:
    """:func:`logged_names` of ``loop``: its outputs and its state blocks (ConfigError for a
    name it does not have)."""
    blocks = ("x", *loop.controller.logged_blocks(), "fault_mode")
    return logged_names(tuple(k for k, _ in loop.signal_sizes), blocks, requested)


def _signals(
    loop: ClosedLoop,
    T: np.ndarray,
    XX: np.ndarray,
    b: Any,
    keep_state: bool,
    jit: bool = False,
    requested: tuple[str, ...] = (),
) -> dict[str, np.ndarray]:
    fn, names = loop.outputs
    state_blocks = ("x", *loop.controller.logged_blocks())
    want, want_blocks = logged_signals(loop, requested)
    N = T.size
    Ps, flags = _phases(loop, T, b)
    if N and want:
        # keyed by structure, not by loop object: a campaign's runs share one mapped function
        key = (loop.outputs_key, want, N, jit)
        mapped = CACHE.output_maps.get(key)
        if mapped is None:
            sub_key = (loop.outputs_key, want)
            sub = CACHE.lean.get(sub_key)
            if sub is None:
                sub = CACHE.lean[sub_key] = select_outputs(
                    fn, [names.index(n) for n in want], "signals"
                )
            tag = hashlib.sha256(" ".join(want).encode()).hexdigest()[:8]
            base = compile_function(sub, f"{loop.outputs_key}-{tag}") if jit else sub
            mapped = base.map(N)
            CACHE.output_maps[key] = mapped
        vals = evaluate(mapped, dict(enumerate((T.reshape(1, -1), XX.T, Ps))), range(len(want)))
    else:
        vals = [np.zeros((1, 0))] * len(want)
    out: dict[str, np.ndarray] = {}
    for name, v in zip(want, vals, strict=True):
        arr = np.asarray(v).T  # (N, k)
        out[name] = arr[:, 0] if arr.shape[1] == 1 else arr
    blocks = loop.layout.unflatten(XX)
    for name in state_blocks:
        if name in want_blocks:
            out[name] = blocks[name]
    if "fault_mode" in want_blocks:
        out["fault_mode"] = flags
    if keep_state:
        out["state"] = XX
    return out
