"""The sampled-data loop: a digital controller on a continuous plant (hybrid simulation).

One discretisation of the controller serves both this simulator and the step-wise API
(:mod:`arftc.realtime`): :class:`ControllerStep`, RK4 on the controller's ODE over a sample
interval with the measured ``y`` held (``"zoh"``) or linear between the last two samples.

:func:`simulate_sampled` closes the loop of a :class:`~arftc.simulate.closed_loop.ClosedLoop`
under an :class:`~arftc.simulate.implementation.Implementation`. At each sample instant
``t_k = t0 + k h``:

1. the sensor reads ``y(t_k) + n(t_k)`` (noise on a fixed grid, seeded); with a delay of
   ``d`` samples the controller receives the reading of ``t_{k-d}``;
2. the controller's states are advanced from ``t_{k-1}`` to ``t_k`` (:class:`ControllerStep`)
   and it returns its commands ``v_k``;
3. the command is saturated, ``|u_cmd| <= U``, and rate-limited, ``|u_cmd,k - u_cmd,k-1| <= R h``;
4. the plant, the first-order actuator lags (solved exactly: the command is held) and the
   faults are integrated continuously over ``[t_k, t_{k+1}]`` with ``u_cmd,k`` held (ZOH),
   by fixed-step RK4 (``simulation.method = "rk"``, ``rk_substeps`` steps per sample) or by
   CVODES (``"cvodes"``, and ``"dopri5"``, whose lanes are the continuous loop's; the result's
   ``meta["implementation"]["plant_integrator"]`` says which ran); a fault onset inside an
   interval splits it (a breakpoint).

Whole blocks of samples run in one CasADi call (``mapaccum``), so the loop over samples is
not Python's. Signals are logged at the sample instants on the output grid (every
``round(dt * sample_rate)``-th sample): the true ``y`` and the measured ``y_meas``, the
controller's commands ``v``, the held commands ``u_cmd`` and the applied (faulty) ``u``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import numpy as np

from .._validation import ConfigError
from .._version import __version__
from ..controllers.base import Controller
from ..core.parameters import RuntimeParameters
from ..metrics import saturated_samples
from ..reference import Reference
from .closed_loop import ClosedLoop, function_key
from .diagnose import capped_output
from .implementation import Implementation, band_limited_noise, sample_count
from .result import Failure, Result, Status

__all__ = ["ControllerStep", "simulate_sampled"]

#: Most samples in one CasADi call (bounds the memory of a block's logged states).
MAX_BLOCK = 4000


class ControllerStep:
    """The controller's discretisation over one sample interval (RK4).

    Parameters
    ----------
    controller : Controller
    reference : Reference
    hold : {"linear", "zoh"}
        ``y`` between the samples ``t_a`` and ``t_b``: linear from ``y_a`` to ``y_b``, or held
        at ``y_a``.

    Attributes
    ----------
    rk4 : casadi.Function
        ``(t, h, s, y_a, y_b, pc, pr) -> s(t + h)``: one RK4 step with ``y`` linear from
        ``y_a`` at ``t`` to ``y_b`` at ``t + h`` (pass ``y_b = y_a`` to hold).
    command : casadi.Function
        ``(t, y, s, pc, pr) -> (v, u_star)``: the commands at a sample.
    param_values : ndarray
        The controller's runtime parameters ``pc`` then the reference's ``pr``.

    References
    ----------
    The controller's ODE is the paper's eqs. (13)-(16), (29)-(31), (47)-(49); the
    discretisation is not in the paper (a continuous design).
    """

    def __init__(self, controller: Controller, reference: Reference, hold: str = "linear") -> None:
        if hold not in ("linear", "zoh"):
            raise ConfigError("implementation.hold", f"must be 'linear' or 'zoh', got {hold!r}")
        e = controller.expressions()
        self.hold = hold
        self.n_pc = int(e.param_values.size)
        ps = RuntimeParameters("reference")
        ref = reference.lifted(ps)
        self.n_pr = len(ps.names)
        self.param_values = np.concatenate([e.param_values, ps.values]).astype(float)
        t, pr = ca.SX.sym("t"), ca.SX.sym("pr", self.n_pr)
        yr = ca.substitute(ref.derivatives(t, controller.rho), ps.symbols, pr)
        yr_of = ca.Function("yr", [t, pr], [yr])
        f = e.function("f", [e.derivative], parametric=True)
        out = e.function("v", [e.commands, e.u_star], parametric=True)
        ns = e.state_flat.numel()
        self.n_states = int(ns)
        # MX: the controller's expressions are called, not copied, in each stage
        tm, hm, s = ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("s", ns)
        ya, yb = ca.MX.sym("ya"), ca.MX.sym("yb")
        pc, prm = ca.MX.sym("pc", self.n_pc), ca.MX.sym("pr", self.n_pr)

        def rhs(frac: float, x: Any) -> Any:
            tt = tm + frac * hm
            return f(tt, ya + frac * (yb - ya), yr_of(tt, prm), x, pc)

        k1 = rhs(0.0, s)
        k2 = rhs(0.5, s + 0.5 * hm * k1)
        k3 = rhs(0.5, s + 0.5 * hm * k2)
        k4 = rhs(1.0, s + hm * k3)
        self.rk4 = ca.Function(
            "rk4", [tm, hm, s, ya, yb, pc, prm], [s + hm / 6 * (k1 + 2 * k2 + 2 * k3 + k4)]
        )
        y = ca.MX.sym("y")
        v, ustar = out(tm, y, yr_of(tm, prm), s, pc)
        self.command = ca.Function("command", [tm, y, s, pc, prm], [v, ustar])

    def advance(
        self, t: Any, h: Any, s: Any, y_a: Any, y_b: Any, n: int, p: Any, rk4: Any = None
    ) -> Any:
        """``n`` RK4 steps from ``t`` over ``h`` (symbolic or numeric), ``y`` per :attr:`hold`;
        ``rk4`` replaces :attr:`rk4` (a compiled or buffered copy of it, same arguments)."""
        rk4 = self.rk4 if rk4 is None else rk4
        pc, pr = p[: self.n_pc], p[self.n_pc :]
        for j in range(n):
            a, b = j / n, (j + 1) / n
            if self.hold == "zoh":
                ja = jb = y_a
            else:
                ja, jb = y_a + a * (y_b - y_a), y_a + b * (y_b - y_a)
            s = rk4(t + a * h, h / n, s, ja, jb, pc, pr)
        return s


# ---------------------------------------------------------------------------------------------
# The hybrid step
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layout:
    n: int
    q: int
    ns: int
    d: int

    @property
    def size(self) -> int:
        return self.n + self.q + self.ns + self.q + self.d + 1

    def split(self, Z: Any) -> tuple[Any, ...]:
        n, q, ns, d = self.n, self.q, self.ns, self.d
        i = np.cumsum([0, n, q, ns, q, d, 1])
        return tuple(Z[int(i[j]) : int(i[j + 1])] for j in range(6))


_CACHE: dict[tuple[Any, ...], Any] = {}


def _key(loop: ClosedLoop, impl: Implementation, opts: Any) -> tuple[Any, ...]:
    q = loop.plant.q
    masks = tuple(
        tuple(bool(v) for v in impl.per_actuator(k, q)) for k in ("limits", "rate_limits", "tau")
    )
    solver = (opts.method, opts.rk_substeps, opts.rtol, opts.atol, opts.multistep, opts.jit)
    return (loop.structure_key, impl.hold, impl.substeps, impl.delay, masks, solver)


class _Hybrid:
    """The CasADi functions of one sampled loop's structure (cached by it)."""

    def __init__(self, loop: ClosedLoop, impl: Implementation, opts: Any) -> None:
        plant, sched, ctrl = loop.plant, loop.schedule, loop.controller
        n, m, q = plant.n, plant.m, plant.q
        self.ctrl = ControllerStep(ctrl, loop.reference, impl.hold)
        L = self.L = _Layout(n, q, self.ctrl.n_states, impl.delay)
        nb, nf = (m + 1) * q, sched.n_params
        nP = loop.n_params
        self.substeps = impl.substeps
        lim, rate, lag = (impl.per_actuator(k, q) > 0 for k in ("limits", "rate_limits", "tau"))
        # plant + faults for the actual actuator outputs (SX, called from MX)
        ts, xs, us, Ps = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u", q), ca.SX.sym("P", nP)
        bs = ca.reshape(Ps[:nb], m + 1, q)
        ua_s = sched.actuator_outputs(ts, us, Ps[nb : nb + nf])
        self.faults = ca.Function("faults", [ts, us, Ps], [ua_s])
        xdot = ca.Function("xdot", [ts, xs, us, Ps], [plant.dynamics(ts, xs, ua_s, b=bs)])

        # actuator output over an interval: the exact lag solution for a held command
        ta, hh, x0, a0, c, P = (
            ca.MX.sym(k, z)
            for k, z in (("ta", 1), ("h", 1), ("x", n), ("a", q), ("c", q), ("P", nP))
        )
        tau = ca.MX.sym("tau", q)

        def act(tt: Any) -> Any:  # tt: time since ta
            outs = []
            for k in range(q):
                if lag[k]:
                    outs.append(c[k] + (a0[k] - c[k]) * ca.exp(-tt / tau[k]))
                else:
                    outs.append(c[k])
            return ca.vertcat(*outs)

        if opts.method == "rk":
            M = int(opts.rk_substeps)
            x = x0
            hs = hh / M
            for j in range(M):
                t1 = j * hs

                def f(dt: Any, xx: Any, t1: Any = t1) -> Any:
                    return xdot(ta + t1 + dt, xx, act(t1 + dt), P)

                k1 = f(0, x)
                k2 = f(hs / 2, x + hs / 2 * k1)
                k3 = f(hs / 2, x + hs / 2 * k2)
                k4 = f(hs, x + hs * k3)
                x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x_end = x
        else:
            # normalised time r in [0, 1]: one integrator for every interval length
            xr, r = ca.SX.sym("x", n), ca.SX.sym("r")
            pr = ca.SX.sym("p", 2 + 3 * q + nP)
            ta_s, h_s = pr[0], pr[1]
            a_s, c_s, tau_s, P_s = (
                pr[2 : 2 + q],
                pr[2 + q : 2 + 2 * q],
                pr[2 + 2 * q : 2 + 3 * q],
                pr[2 + 3 * q :],
            )
            u_r = ca.vertcat(
                *[
                    c_s[k] + (a_s[k] - c_s[k]) * ca.exp(-(r * h_s) / tau_s[k]) if lag[k] else c_s[k]
                    for k in range(q)
                ]
            )
            ode = h_s * xdot(ta_s + r * h_s, xr, u_r, P_s)
            cv_opts = {
                "reltol": opts.rtol,
                "abstol": opts.atol,
                "max_num_steps": int(opts.max_num_steps),
            }
            if opts.multistep == "adams":
                cv_opts |= {
                    "linear_multistep_method": "adams",
                    "nonlinear_solver_iteration": "functional",
                }
            intg = ca.integrator(
                "plant", "cvodes", {"x": xr, "p": pr, "t": r, "ode": ode}, 0.0, 1.0, cv_opts
            )
            tau_safe = ca.if_else(tau > 0, tau, 1.0)
            x_end = intg(x0=x0, p=ca.vertcat(ta, hh, a0, c, tau_safe, P))["xf"]
        a_end = act(hh)
        self.interval = ca.Function("interval", [ta, hh, x0, a0, c, tau, P], [x_end, a_end])

        # one sample: measure, advance the controller, command, saturate, integrate
        Z, t, hc, hsamp, hp, nz = (
            ca.MX.sym(k, z)
            for k, z in (("Z", L.size), ("t", 1), ("hc", 1), ("hs", 1), ("hp", 1), ("noise", 1))
        )
        Pa, Pb, frac = ca.MX.sym("Pa", nP), ca.MX.sym("Pb", nP), ca.MX.sym("frac")
        U, R = ca.MX.sym("U", q), ca.MX.sym("R", q)
        xp, ua, s, cprev, buf, yprev = L.split(Z)
        yraw = xp[0] + nz
        if L.d:
            ym = buf[0]
            buf_next = ca.vertcat(*[buf[i] for i in range(1, L.d)], yraw)
        else:
            ym, buf_next = yraw, buf
        pcr = Pa[nP - self.ctrl.n_pc - self.ctrl.n_pr :]
        s_k = self.ctrl.advance(t - hc, hc, s, yprev, ym, impl.substeps, pcr)
        v, _ = self.ctrl.command(t, ym, s_k, pcr[: self.ctrl.n_pc], pcr[self.ctrl.n_pc :])
        cmds = []
        for k in range(q):
            ck = ca.fmin(ca.fmax(v[k], -U[k]), U[k]) if lim[k] else v[k]
            if rate[k]:
                step = R[k] * hsamp
                ck = cprev[k] + ca.fmin(ca.fmax(ck - cprev[k], -step), step)
            cmds.append(ck)
        cmd = ca.vertcat(*cmds)
        u_now = self.faults(t, ca.vertcat(*[ua[k] if lag[k] else cmd[k] for k in range(q)]), Pa)
        head = [xp[0], ym, v, cmd, u_now]

        def build(split: bool) -> ca.Function:
            if split:
                x1, a1 = self.interval(t, frac * hp, xp, ua, cmd, tau, Pa)
                x2, a2 = self.interval(t + frac * hp, (1 - frac) * hp, x1, a1, cmd, tau, Pb)
            else:
                x2, a2 = self.interval(t, hp, xp, ua, cmd, tau, Pa)
            Zn = ca.vertcat(x2, a2, s_k, cmd, buf_next, ym)
            log = ca.vertcat(xp, s_k, *head)
            ins = [Z, t, hc, hsamp, hp, nz, Pa, U, R, tau]
            names = ["Z", "t", "hc", "hs", "hp", "noise", "P", "U", "R", "tau"]
            if split:
                ins, names = [*ins, Pb, frac], [*names, "Pb", "frac"]
            return ca.Function("sample", ins, [Zn, log], names, ["Z_next", "log"])

        self.step = build(False)
        self.step_split = build(True)
        # compiled C, cached on disk by the function's own hash; CVODES cannot be generated
        # as C, so with method "cvodes" the sampled loop runs in CasADi's virtual machine
        self.jit = bool(opts.jit and opts.method == "rk")
        if self.jit:
            from .integrate import compile_function

            for name in ("step", "step_split"):
                fn = getattr(self, name)
                setattr(self, name, compile_function(fn, f"sampled-{function_key(fn)}"))
        self._blocks: dict[int, ca.Function] = {}
        self.n_log = n + L.ns + 2 + 3 * q

    def block(self, N: int) -> ca.Function:
        """``N`` samples in one call (the state accumulated, the logs stacked)."""
        fn = self._blocks.get(N)
        if fn is None:
            fn = self._blocks[N] = self.step.mapaccum("block", N, [0], [0])
        return fn


def _hybrid(loop: ClosedLoop, impl: Implementation, opts: Any) -> _Hybrid:
    key = _key(loop, impl, opts)
    hit = _CACHE.get(key)
    if hit is None:
        if len(_CACHE) > 8:
            _CACHE.pop(next(iter(_CACHE)))
        hit = _CACHE[key] = _Hybrid(loop, impl, opts)
    return hit


# ---------------------------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------------------------


def sample_times(t0: float, t_final: float, rate: float) -> np.ndarray:
    """The sample instants ``t0 + k / rate`` up to ``t_final`` (within rounding)."""
    return t0 + np.arange(sample_count(t0, t_final, rate) + 1) / rate


def noise_at(impl: Implementation, times: np.ndarray, run_seed: int | None) -> np.ndarray:
    """The measurement noise at the sample instants (zeros without noise).

    Generated on the fixed grid of :func:`band_limited_noise` (from ``t0 = times[0]``) and
    interpolated linearly, so it depends only on the implementation, the horizon and the
    seeds, never on the solver."""
    if not impl.noise_std:
        return np.zeros(times.size)
    seed = (impl.seed,) if run_seed is None else (impl.seed, int(run_seed))
    tg, vals = band_limited_noise(
        impl.noise_std, impl.noise_bandwidth, float(times[0]), float(times[-1]), seed
    )
    return np.interp(times, tg, vals)


def _segments(
    loop: ClosedLoop, times: np.ndarray
) -> tuple[list[int], dict[int, tuple[float, float]]]:
    """Interval indices where the fault phase changes, and intervals split by an onset
    (index -> fraction of the interval before the onset, the onset)."""
    h = times[1] - times[0] if times.size > 1 else 1.0
    starts: set[int] = set()
    split: dict[int, tuple[float, float]] = {}
    for f in loop.schedule.breakpoints(float(times[-1]), float(times[0])):
        x = (f - times[0]) / h
        j = int(round(x))
        if abs(x - j) <= 1e-9 * max(1.0, abs(x)):
            starts.add(j)  # on a sample instant: the new phase from that interval on
        else:
            j = int(np.floor(x))
            split[j] = (float(x - j), float(f))
            starts.add(j + 1)
    return sorted(starts), split


def _growth_onset(t: np.ndarray, env: np.ndarray, window: float = 0.1) -> float:
    """When the final growth of the command envelope began.

    ``env`` (max ``|v_k|`` per sample) is reduced to its maximum per ``window`` seconds; the
    onset is the start of the first window from which the envelope never falls back to
    twice the median of the windows before it (so a start-up transient that decays is not
    the onset); ``nan`` without samples.
    """
    if t.size == 0:
        return float("nan")
    edges = np.arange(t[0], t[-1] + window, window)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, edges.size - 1)
    w_max = np.full(edges.size, -np.inf)
    np.maximum.at(w_max, idx, env)
    used = np.unique(idx)
    w = w_max[used]
    suffix_min = np.minimum.accumulate(w[::-1])[::-1]
    for j in range(1, w.size):
        if suffix_min[j] > 2.0 * np.median(w[:j]):
            return float(edges[used[j]])
    return float(edges[used[-1]])


def simulate_sampled(
    loop: ClosedLoop,
    x0: Any,
    impl: Implementation,
    options: Any,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
) -> Result:
    from .integrate import check_run_memory

    check_run_memory(loop, options)  # (a scenario checks its own options; these may be others)
    with capped_output() as solver:  # a diverging run's solver messages are capped
        r = _simulate_sampled(
            loop, x0, impl, options, seed=seed, config=config, keep_state=keep_state, b=b
        )
    if solver.suppressed:
        r.meta["solver_lines_suppressed"] = solver.suppressed
    return r


def _simulate_sampled(
    loop: ClosedLoop,
    x0: Any,
    impl: Implementation,
    options: Any,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
    keep_state: bool = False,
    b: np.ndarray | None = None,
) -> Result:
    """Simulate the sampled-data loop (see the module's description).

    Parameters
    ----------
    loop : ClosedLoop
    x0 : array_like
        Initial plant state.
    impl : Implementation
        With ``sample_rate > 0``.
    options : SimulationOptions
        Horizon, output grid (``dt``: logged every ``max(1, round(dt * sample_rate))``
        samples), plant integrator (``method``, ``rk_substeps`` per sample, tolerances),
        ``max_state``, ``time_limit``, ``signals``.
    seed : int, optional
        The run's seed (recorded; also seeds the noise with ``impl.seed``).

    Returns
    -------
    Result
        Signals as :func:`~arftc.simulate.integrate.simulate` gives them, with ``v`` the
        controller's commands, ``u_cmd`` the held (saturated, rate-limited) commands, ``u``
        the applied actuator outputs, ``y`` the true and ``y_meas`` the measured output, and
        ``saturated`` (N, q) the samples whose command exceeded its limit. Status OK;
        UNSTABLE when the sampled loop lost stability (states non-finite or above
        ``max_state``), SATURATED when that happened with an actuator saturated in >= 25% of
        the growth; TIMEOUT. ``meta["implementation"]`` holds the saturation counts and times,
        the rate-limited counts and ``unstable_from`` (start of the final growth of the
        commands), ``failure`` the last good time, the block and the reason.
    """
    from .integrate import _signals, _worst_block, default_config

    opts = options
    wall0 = time.perf_counter()
    q = loop.plant.q
    impl.check(q)
    impl.check_samples(opts.t0, opts.t_final)
    hy = _hybrid(loop, impl, opts)
    L = hy.L
    times = sample_times(opts.t0, opts.t_final, impl.sample_rate)
    K = times.size - 1
    h = impl.period
    noise = noise_at(impl, times, seed)
    U = impl.per_actuator("limits", q)
    R = impl.per_actuator("rate_limits", q)
    tau = impl.per_actuator("tau", q)
    every = max(1, int(round(opts.dt * impl.sample_rate)))
    starts, split = _segments(loop, times)

    x0 = np.asarray(x0, dtype=float).ravel()
    X0 = loop.initial_state(x0, opts.t0)  # checks x0
    y0 = x0[0] + noise[0]  # the first reading (also what a delayed sensor shows until t_d)
    yr0 = loop.reference(opts.t0, loop.plant.rho)[:, 0]
    s0 = loop.controller.init(float(opts.t0), float(y0), yr0)
    Z = np.concatenate([x0, np.zeros(q), s0, np.zeros(q), np.full(L.d, y0), [y0]])
    del X0

    def loop_state(Z: np.ndarray) -> np.ndarray:
        """``[x; s]`` of a hybrid state ``Z = [x; u held; s; ...]`` (the first log rows)."""
        return np.concatenate([Z[: L.n], Z[L.n + q : L.n + q + L.ns]])

    logs: list[np.ndarray] = []  # logged columns at output points
    log_t: list[float] = []
    sat = np.zeros(q, dtype=np.int64)
    rate_n = np.zeros(q, dtype=np.int64)
    env_t: list[np.ndarray] = []  # per-sample max |v| (for the growth onset)
    env_v: list[np.ndarray] = []
    sat_flags: list[np.ndarray] = []  # per sample: an actuator held saturated (same sign)
    sat_any: list[np.ndarray] = []  # per sample: an actuator saturated
    last_sign = np.zeros(q)
    status, failure = Status.OK, None
    lim = U > 0
    n = L.n
    i_y = n + L.ns
    k = 0
    bounds = sorted({*starts, *split, *(j + 1 for j in split), K + 1})
    cols: np.ndarray  # this block's logged columns
    nxt: np.ndarray | None  # the state after it (None: the solver failed)
    err: str | None  # the solver's message
    while k <= K:
        hc = np.where(np.arange(k, k + 1) == 0, 0.0, h)
        if k in split:  # the phase at t_k until the onset, the new one from it
            frac, onset = split[k]
            P, Pb = loop.parameters(float(times[k]), b), loop.parameters(onset, b)
            args = [Z, times[k], hc[0], h, h, noise[k], P, U, R, tau, Pb, frac]
            try:
                Zn, lg = (np.asarray(v) for v in hy.step_split(*args))
                cols, nxt, err = lg, Zn.ravel(), None
            except RuntimeError as exc:
                cols, nxt, err = np.zeros((hy.n_log, 0)), None, str(exc)
            N = 1
        else:
            P = loop.parameters(float(times[k] + 0.5 * h), b)
            end = min(b_ for b_ in bounds if b_ > k)
            N = min(end - k, MAX_BLOCK)
            tk = times[k : k + N]
            hcs = np.where(np.arange(k, k + N) == 0, 0.0, h)
            hps = np.where(np.arange(k, k + N) == K, 0.0, h)  # the last sample: no step beyond
            err, fn = None, hy.block(N)
            try:
                Zs, cols = (
                    np.asarray(v)
                    for v in fn(
                        Z,
                        tk.reshape(1, -1),
                        hcs.reshape(1, -1),
                        h,
                        hps.reshape(1, -1),
                        noise[k : k + N].reshape(1, -1),
                        P,
                        U,
                        R,
                        tau,
                    )
                )
                nxt = Zs[:, -1]
            except RuntimeError as exc:  # CVODES gave up: localise sample by sample
                err, cols_l, nxt, Zc = str(exc), [], None, Z
                for j in range(N):
                    try:
                        Zc, lg = (
                            np.asarray(v).ravel()
                            for v in hy.step(
                                Zc, tk[j], hcs[j], h, hps[j], noise[k + j], P, U, R, tau
                            )
                        )
                    except RuntimeError as exc2:
                        err = str(exc2)
                        break
                    cols_l.append(lg)
                cols = np.array(cols_l).T.reshape(hy.n_log, -1)
        ok = np.all(np.isfinite(cols), axis=0) & np.all(np.abs(cols) <= opts.max_state, axis=0)
        n_ok = int(np.argmin(ok)) if not ok.all() else cols.shape[1]
        good = cols[:, :n_ok]
        kk = np.arange(k, k + n_ok)
        v = good[i_y + 2 : i_y + 2 + q]
        cmd = good[i_y + 2 + q : i_y + 2 + 2 * q]
        s_flag = lim[:, None] & (np.abs(v) > U[:, None])
        sat += saturated_samples(v.T, U)
        clipped = np.where(lim[:, None], np.clip(v, -U[:, None], U[:, None]), v)
        r_flag = (R[:, None] > 0) & (np.abs(cmd - clipped) > 1e-12 * np.maximum(1, np.abs(cmd)))
        rate_n += r_flag.sum(axis=1)
        env_t.append(times[kk])
        env_v.append(np.max(np.abs(v), axis=0) if v.size else np.zeros(0))
        signed = np.sign(v) * s_flag
        prev = np.column_stack([last_sign, signed[:, :-1]]) if signed.size else signed
        sat_flags.append(cast(np.ndarray, ((signed != 0) & (signed == prev)).any(axis=0)))
        sat_any.append(cast(np.ndarray, s_flag.any(axis=0)))
        if signed.size:
            last_sign = signed[:, -1]
        pick = (kk % every == 0) | (kk == K)
        logs.append(good[:, pick])
        log_t.extend(times[kk[pick]])
        if n_ok < cols.shape[1] or err is not None or nxt is None:
            t_bad = float(times[k + n_ok]) if k + n_ok <= K else float(times[-1])
            last = good[:, -1] if n_ok else loop_state(Z)  # (none good: the block's start)
            blk = _worst_block(loop, last[: n + L.ns])
            why = (
                f"the plant integrator failed ({err.strip().splitlines()[-1][:300]})"
                if err
                else f"a state left the finite bound max_state = {opts.max_state:g}"
            )
            failure = (t_bad, blk, why)
            status = Status.UNSTABLE
            break
        Z = nxt
        k += N
        if opts.time_limit and time.perf_counter() - wall0 > opts.time_limit and k <= K:
            status = Status.TIMEOUT
            failure = (
                float(times[k - 1]),
                "wall_clock",
                f"time limit {opts.time_limit:g} s exceeded",
            )
            break

    if not log_t:  # the first sample failed: keep the initial state (its commands unknown)
        first = np.concatenate([loop_state(Z), [Z[0], y0], np.full(3 * q, np.nan)])
        logs, log_t = [first[:, None]], [float(times[0])]
    T = np.asarray(log_t)
    C = np.concatenate(logs, axis=1)
    et, ev = np.concatenate(env_t), np.concatenate(env_v)
    sf, sa = np.concatenate(sat_flags), np.concatenate(sat_any)
    info: dict[str, Any] = {
        **impl.to_config(),
        "samples": int(et.size),
        "saturated_samples": sat.tolist(),
        "saturated_time": (sat * h).tolist(),
        "rate_limited_samples": rate_n.tolist(),
        "unstable_from": None,
        "plant_integrator": "rk4" if opts.method == "rk" else "cvodes",
        "noise_seed": [impl.seed] if seed is None else [impl.seed, int(seed)],
    }
    fail = None
    if failure is not None and status is Status.UNSTABLE:
        t_last, blk, why = failure
        onset = _growth_onset(et, ev) if et.size else float("nan")
        # (None, as without a failure, where no sample tells it: a NaN is saved as "nan")
        info["unstable_from"] = onset if np.isfinite(onset) else None
        growing = et >= onset
        frac = float(sa[growing].mean()) if growing.any() else 0.0
        held = float(sf[growing].mean()) if growing.any() else 0.0
        info["saturated_fraction_during_growth"] = frac
        info["held_saturated_fraction_during_growth"] = held
        rate_txt = f"{impl.sample_rate:g} Hz, {impl.hold}"
        if frac >= 0.25:  # lost while saturated: the limit is part of the story
            status = Status.SATURATED
            how = (
                f"held at its limit in {held:.0%}"
                if held >= frac / 2
                else f"at its limit, its sign alternating, in {frac:.0%}"
            )
            msg = (
                f"control lost with an actuator saturated in {frac:.0%} of the samples since "
                f"the commands began to grow at t = {onset:.4g} s ({how}; {rate_txt}); {why} "
                f"after t = {t_last:.6g}"
            )
        elif not et.size:  # no sample was completed: nothing grew
            msg = f"the sampled loop ({rate_txt}) failed in its first sample: {why} after t = {t_last:.6g}"
        else:
            msg = (
                f"the sampled loop ({rate_txt}) lost stability: the commands grew from "
                f"t = {onset:.4g} s; {why} after t = {t_last:.6g}"
            )
        fail = Failure(float(T[-1]) if T.size else t_last, blk, msg)
    elif failure is not None:
        fail = Failure(*failure)

    XX = C[: n + L.ns].T
    signals = _signals(loop, T, XX, b, keep_state, False, opts.signals)
    named = {
        "y": C[i_y],
        "y_meas": C[i_y + 1],
        "v": C[i_y + 2 : i_y + 2 + q].T,
        "u_cmd": C[i_y + 2 + q : i_y + 2 + 2 * q].T,
        "u": C[i_y + 2 + 2 * q : i_y + 2 + 3 * q].T,
    }
    for name, val in named.items():
        if name in signals or name in ("y_meas", "u_cmd"):
            signals[name] = val
    signals["saturated"] = (lim[None, :] & (np.abs(named["v"]) > U[None, :])).astype(float)
    meta: dict[str, Any] = {
        "wall_time": time.perf_counter() - wall0,
        "n_states": int(n + L.ns),
        "n_steps": int(et.size),
        "breakpoints": list(loop.schedule.breakpoints(opts.t_final, opts.t0)),
        "state_blocks": {k_: [s_.start, s_.stop] for k_, s_ in loop.layout.slices().items()},
        "implementation": info,
        "jit": hy.jit,
    }
    th = getattr(loop.controller, "theta_slices", None)
    if th is not None:
        meta["theta_blocks"] = {k_: [s_.start, s_.stop] for k_, s_ in th().items()}
    cfg = config if config is not None else default_config(loop, x0, opts)
    cfg = {**cfg, "implementation": impl.to_config()}
    return Result(T, signals, status, fail, cfg, seed, __version__, meta)


simulate_sampled.__doc__ = _simulate_sampled.__doc__
