"""Long runs with flat memory: the horizon in windows, metrics streamed, a coarse log kept.

:func:`~arftc.simulate.integrate.simulate` keeps every state on its output grid
(``O(points x states)``), which is what a figure of a short run needs but grows with the
horizon. :func:`run_streaming` integrates the same loop window by window on the fine grid of
``options.dt``, continuing the full closed-loop state across windows; each window is reduced to
its metrics (peak ``|z1|`` and when, ``int z1^2``, peak ``|u|``, control energy) and to samples
of ``z1`` and the estimates every ``log_every`` seconds, then dropped. Memory is that of one
window whatever the horizon.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .closed_loop import ClosedLoop
from .integrate import SimulationOptions, simulate
from .result import Failure, Status

__all__ = ["StreamRecord", "run_streaming"]

#: The estimate blocks logged (when the controller has them): name -> how it is reduced.
ESTIMATES = ("theta_hat", "psi_hat", "k", "l", "rho_hat")


@dataclass
class StreamRecord:
    """What a streamed run keeps.

    Attributes
    ----------
    t : ndarray
        Times of the coarse log (every ``log_every`` s).
    log : dict of str to ndarray
        ``z1``, ``norm_theta_hat`` (Euclidean norm) and the scalar estimates (``psi_hat``,
        ``k``, ``l``, ``rho_hat``) at those times.
    windows : list of dict
        Per window: ``t0``, ``t1``, ``max_abs_z1``, ``t_max_abs_z1``, ``int_z1_sq`` (trapezoidal
        on the fine grid), ``max_abs_u``, ``control_energy``, ``n_steps``.
    status, failure
        As in :class:`~arftc.simulate.result.Result` (of the first window that failed).
    wall_time : float
    """

    t: np.ndarray
    log: dict[str, np.ndarray]
    windows: list[dict[str, float]]
    status: Status = Status.OK
    failure: Failure | None = None
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    def rms_z1(self, t0: float, t1: float) -> float:
        """RMS of ``z1`` over the windows inside ``[t0, t1]`` (fine-grid integrals)."""
        ws = [w for w in self.windows if w["t0"] >= t0 - 1e-9 and w["t1"] <= t1 + 1e-9]
        span = sum(w["t1"] - w["t0"] for w in ws)
        return float(np.sqrt(sum(w["int_z1_sq"] for w in ws) / span)) if span > 0 else np.nan

    def max_abs_z1(self, t0: float, t1: float) -> float:
        """Peak ``|z1|`` (fine grid) over the windows that overlap ``[t0, t1)``."""
        ws = [w for w in self.windows if w["t1"] > t0 + 1e-9 and w["t0"] < t1 - 1e-9]
        return max((w["max_abs_z1"] for w in ws), default=np.nan)


def run_streaming(
    loop: ClosedLoop,
    x0: Any,
    options: SimulationOptions,
    *,
    window: float = 60.0,
    log_every: float = 1.0,
) -> StreamRecord:
    """Simulate ``[options.t0, options.t_final]`` in windows of ``window`` s (see module doc).

    Parameters
    ----------
    loop : ClosedLoop
    x0 : array_like
        Initial plant state.
    options : SimulationOptions
        The horizon and the fine grid ``dt`` on which the metrics are taken.
    window : float
        Window length (s); fault times inside a window are breakpoints as usual.
    log_every : float
        Spacing of the coarse log (s), a multiple of ``options.dt``.
    """
    wall0 = time.perf_counter()
    stride = int(round(log_every / options.dt))
    if stride < 1 or abs(stride * options.dt - log_every) > 1e-9 * max(1.0, log_every):
        raise ValueError("log_every must be a positive multiple of options.dt")
    blocks = [b for b in ESTIMATES if b in loop.controller.logged_blocks()]
    opts = replace(options, signals=("z", "u", *blocks))
    edges = np.arange(options.t0, options.t_final, window)
    edges = np.append(edges, options.t_final)
    ts: list[np.ndarray] = []
    logs: dict[str, list[np.ndarray]] = {}
    windows: list[dict[str, float]] = []
    state = None
    status, failure = Status.OK, None
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        r = simulate(
            loop, x0, replace(opts, t0=float(a), t_final=float(b)), keep_state=True, state0=state
        )
        t, z1, u = r.t, r.z1, np.atleast_2d(r["u"].T).T
        i = int(np.argmax(np.abs(z1)))
        windows.append(
            {
                "t0": float(a),
                "t1": float(t[-1]),
                "max_abs_z1": float(np.abs(z1[i])),
                "t_max_abs_z1": float(t[i]),
                "int_z1_sq": float(np.trapezoid(z1**2, t)),
                "max_abs_u": float(np.max(np.abs(u))),
                "control_energy": float(np.trapezoid(np.sum(u**2, axis=1), t)),
                "n_steps": int(r.meta["n_steps"]),
            }
        )
        # the coarse log: samples on multiples of log_every (the grid's, not the onsets')
        on = np.isclose(np.mod(t - options.t0 + 1e-9, log_every), 0.0, atol=2e-9)
        if ts:
            on[0] = False  # the previous window's last sample
        ts.append(t[on])
        rows = {"z1": z1[on]}
        for name in blocks:
            v = np.asarray(r[name])
            v = v.reshape(v.shape[0], -1)[on]
            if name == "theta_hat":
                rows["norm_theta_hat"] = np.linalg.norm(v, axis=1)
            else:
                rows[name] = v[:, 0]
        for k, v in rows.items():
            logs.setdefault(k, []).append(v)
        if not r.ok:
            status, failure = r.status, r.failure
            break
        state = r.signals["state"][-1]
        del r
    return StreamRecord(
        np.concatenate(ts),
        {k: np.concatenate(v) for k, v in logs.items()},
        windows,
        status,
        failure,
        time.perf_counter() - wall0,
        {"window": window, "log_every": log_every, "dt": options.dt},
    )
