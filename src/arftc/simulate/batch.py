"""Batched runs: many simulations of one structure integrated together over lanes.

:func:`simulate_batch` takes any number of runs (:class:`Job`), groups those that share a
compiled structure and the lane integrator's settings, integrates each group of up to
:data:`~arftc.simulate.dopri5.LANES` runs in one compiled call
(:mod:`~arftc.simulate.dopri5`), and returns one :class:`~arftc.simulate.result.Result`
per run, in order. A run whose lane diverges or fails stops with its structured failure
while the others go on. Runs that cannot be batched (another method, a sampled
implementation) are simulated one by one.

Because a lane's arithmetic does not depend on the other lanes, each result is the one
:func:`~arftc.simulate.integrate.simulate` gives for the same run with
``method = "dopri5"``, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .closed_loop import ClosedLoop
from .dopri5 import (
    DIVERGED,
    LANES,
    NONFINITE,
    RUNNING,
    STEP_BUDGET,
    STEP_TOO_SMALL,
    TOO_MANY_STEPS,
    Lane,
    LaneOutcome,
    integrate_lanes,
    lane_library,
)
from .integrate import (
    SimulationOptions,
    _explain,
    assemble,
    budget_failure,
    diverged_failure,
    lean_rhs,
    logged_signals,
    solver_failure,
    with_first_nonfinite,
)
from .result import Failure, Result, Status

__all__ = ["Job", "lane_settings", "simulate_batch"]


@dataclass
class Job:
    """One run of :func:`simulate_batch`: the arguments of
    :func:`~arftc.simulate.integrate.simulate`."""

    loop: ClosedLoop
    x0: Any
    options: SimulationOptions
    seed: int | None = None
    config: dict[str, Any] | None = None
    keep_state: bool = False
    b: np.ndarray | None = None
    state0: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def lane_settings(opts: SimulationOptions) -> tuple[Any, ...]:
    """The settings runs must share to be integrated in one lane group."""
    return (opts.rtol, opts.atol, opts.max_state, opts.max_num_steps, opts.max_steps, opts.chunk)


def _lane(job: Job) -> tuple[Lane, list[float]]:
    loop, opts = job.loop, job.options
    X0 = (
        loop.initial_state(job.x0, opts.t0)
        if job.state0 is None
        else np.array(job.state0, dtype=float)
    )
    bps = list(loop.schedule.breakpoints(opts.t_final, opts.t0))
    grid = np.unique(np.concatenate([opts.grid(), bps]))
    edges = [opts.t0, *bps, opts.t_final]
    segment = np.searchsorted(np.asarray(bps, dtype=float), grid[1:], side="left")
    params = np.stack(
        [loop.parameters(0.5 * (a + b), job.b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    )
    return Lane(grid, X0, params, segment.astype(np.intc)), bps


def _status(job: Job, lane: Lane, out: LaneOutcome) -> tuple[Status, Failure | None]:
    """The run's status and failure from its lane's outcome (as the CVODES path words them)."""
    loop, opts = job.loop, job.options
    t_last = float(out.T[-1])
    done = out.T.size == lane.grid.size
    nxt = float(lane.grid[min(out.T.size, lane.grid.size - 1)])
    if out.code == RUNNING:
        if done:
            return Status.OK, None
        msg = f"time limit {opts.time_limit:g} s exceeded (its share of the lanes' time)"
        return Status.TIMEOUT, Failure(t_last, "wall_clock", msg)
    if out.code == DIVERGED:
        return Status.DIVERGED, diverged_failure(loop, t_last, out.last, nxt, opts)
    if out.code == STEP_BUDGET:
        return Status.TIMEOUT, budget_failure(t_last, opts, out.n_steps)
    why = {
        NONFINITE: "the right-hand side is non-finite",
        STEP_TOO_SMALL: f"dopri5: the step size fell to {out.h:.3g}, the error test failing",
        TOO_MANY_STEPS: f"dopri5: more than max_num_steps = {opts.max_num_steps} steps",
    }[out.code]
    last = out.X[-1]
    status, failure = solver_failure(loop, t_last, last, f"{why} after t = {t_last:.6g}")
    P = lane.params[int(lane.segment[min(out.T.size, lane.grid.size - 1) - 1])]
    where = _explain(loop, t_last, last, P, opts)
    return status, failure if where is None else with_first_nonfinite(failure, where)


def _group_key(job: Job) -> tuple[Any, ...] | None:
    if job.options.method != "dopri5":
        return None
    return (job.loop.structure_key, *lane_settings(job.options))


def simulate_batch(jobs: Sequence[Job]) -> list[Result]:
    """Simulate ``jobs``, integrating those of one structure together; results in order.

    Parameters
    ----------
    jobs : sequence of Job

    Returns
    -------
    list of Result
        ``meta["batch"]`` records the lanes of the run's group and the group's wall time;
        ``meta["wall_time"]`` is the group's wall time divided by its runs. A run's
        wall-clock budget ``time_limit`` counts its share of the integration's wall time
        (each compiled call's time divided by the runs in it).
    """
    from .integrate import simulate

    results: list[Result | None] = [None] * len(jobs)
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, job in enumerate(jobs):
        key = _group_key(job)
        if key is None:
            results[i] = simulate(
                job.loop, job.x0, job.options, seed=job.seed, config=job.config,
                keep_state=job.keep_state, b=job.b, state0=job.state0,
            )  # fmt: skip
        else:
            groups.setdefault(key, []).append(i)
    for idx in groups.values():  # one structure: its runs share the lanes
        lanes = 1 if len(idx) == 1 else LANES  # the builds give the same bits
        for i, r in zip(idx, _run_group([jobs[i] for i in idx], lanes), strict=True):
            results[i] = r
    return [r for r in results if r is not None]


def _run_group(jobs: list[Job], lanes: int = LANES) -> list[Result]:
    """Integrate jobs of one structure and lane settings on the ``lanes``-lane build."""
    wall0 = time.perf_counter()
    opts = jobs[0].options
    for job in jobs:
        logged_signals(job.loop, job.options.signals)  # unknown signal names fail before the work
    built = [_lane(job) for job in jobs]
    rhs, key = lean_rhs(jobs[0].loop), jobs[0].loop.structure_key
    lib = lane_library(rhs, key, lanes)
    single = lane_library(rhs, key, 1) if lanes > 1 else None  # for the last run, alone

    def stop(i: int, seconds: float) -> bool:
        limit = jobs[i].options.time_limit
        return bool(limit) and seconds > limit

    results: list[Result | None] = [None] * len(jobs)

    def on_done(i: int, out: LaneOutcome) -> None:  # the states become signals, then go
        job, (lane, bps) = jobs[i], built[i]
        status, failure = _status(job, lane, out)
        meta = {
            "n_steps": out.n_steps,
            "breakpoints": bps,
            "n_rejected": out.n_rejected,
            "batch": {"runs": len(jobs), "lanes": lanes},
            **job.meta,
        }
        t0 = time.perf_counter() - (time.perf_counter() - wall0) / len(jobs)
        results[i] = assemble(
            job.loop, job.x0, job.options, out.T, out.X, status, failure, meta, t0,
            job.seed, job.config, job.keep_state, job.b,
        )  # fmt: skip

    _, nfev = integrate_lanes(
        lib,
        [lane for lane, _ in built],
        rtol=opts.rtol,
        atol=opts.atol,
        max_state=opts.max_state,
        max_interval_steps=opts.max_num_steps,
        max_steps=opts.max_steps,
        chunk=opts.chunk,
        stop=stop,
        on_done=on_done,
        single=single,
    )
    wall = time.perf_counter() - wall0
    done = [r for r in results if r is not None]
    for r in done:
        r.meta["batch"] |= {"wall_time": wall, "rhs_evaluations": nfev}
    return done
