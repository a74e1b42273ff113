"""A runnable scenario: everything one closed-loop run needs, with its provenance."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .._fields import number
from .._validation import ConfigError, HorizonWarning
from ..controllers.base import Controller
from ..faults import FaultSchedule
from ..plant import Plant
from ..reference import Reference
from ..simulate.batch import Job, simulate_batch
from ..simulate.closed_loop import ClosedLoop
from ..simulate.implementation import Implementation
from ..simulate.integrate import (
    SimulationOptions,
    check_run_memory,
    default_config,
    logged_signals,
    options_of,
    simulate,
)
from ..simulate.result import Result
from ..simulate.sampled import simulate_sampled

__all__ = ["Scenario", "run_scenarios"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop experiment.

    Parameters
    ----------
    id : str
        Versioned identifier (``paper-case1-v1``); published results cite it.
    plant, controller, reference, faults
        The parts of the loop.
    x0 : sequence of float
        Initial plant state.
    options : SimulationOptions
    description : str
    implementation : Implementation
        Sampling, actuator and sensor models (default: the continuous ideal loop).
    """

    id: str
    plant: Plant
    controller: Controller
    reference: Reference
    faults: FaultSchedule
    x0: tuple[float, ...]
    options: SimulationOptions = field(default_factory=SimulationOptions)
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    implementation: Implementation = field(default_factory=Implementation)

    def __post_init__(self) -> None:
        self.implementation.check(self.plant.q)
        self.implementation.check_samples(self.options.t0, self.options.t_final)
        x0 = np.asarray(self.x0, dtype=float).ravel()
        bound = self.options.max_state
        for i, v in enumerate(x0):
            if not np.isfinite(v) or abs(v) > bound:
                raise ConfigError(
                    f"x0[{i}]",
                    f"{number(v)} is beyond simulation.max_state = {number(bound)} (the bound of divergence)",
                )
        t_final = self.options.t_final
        schedule = self.faults  # (kept sorted by onset: named by their place as given)
        for f in sorted(schedule.faults, key=schedule.index_of):
            if f.onset >= t_final:  # a run cannot show what was meant to be tested
                warnings.warn(
                    f"faults[{schedule.index_of(f)}].onset = {number(f.onset)} s is not before "
                    f"simulation.t_final = {number(t_final)} s: this fault never acts",
                    HorizonWarning,
                    stacklevel=3,
                )

    def __repr__(self) -> str:  # a summary: the parts' own reprs run to kilobytes
        p, o = self.plant, self.options
        fs = self.faults.faults
        faults = ", ".join(
            f"{getattr(f, 'kind', type(f).__name__)} u{f.actuator + 1} at {f.onset:g} s"
            for f in fs[:4]
        ) + (f", ... ({len(fs)} in all)" if len(fs) > 4 else "")
        ctrl = getattr(self.controller, "name", type(self.controller).__name__)
        ref = getattr(self.reference, "kind", type(self.reference).__name__)
        return (
            f"Scenario({self.id!r}, plant n={p.n} rho={p.rho} q={p.q}, controller {ctrl}, "
            f"faults [{faults}], reference {ref}, t in [{o.t0:g}, {o.t_final:g}])"
        )

    @cached_property
    def loop(self) -> ClosedLoop:
        """The closed loop; its size is checked against the memory limit before any run."""
        loop = ClosedLoop(self.plant, self.controller, self.reference, self.faults)
        check_run_memory(loop, self.options)
        logged_signals(loop, self.options.signals)  # a name this loop has no signal of
        loop.reference_at(self.options.t0)  # one not finite where the run starts
        return loop

    def config(self) -> dict[str, Any]:
        cfg = default_config(self.loop, self.x0, self.options)
        if self.implementation.active:  # absent for the continuous loop: its results unchanged
            cfg["implementation"] = self.implementation.to_config()
        return {"id": self.id, "description": self.description, **cfg, **self.extra}

    def run(
        self,
        *,
        keep_state: bool = False,
        seed: int | None = None,
        options: SimulationOptions | Mapping[str, Any] | None = None,
    ) -> Result:
        """Simulate and return the typed result (with this scenario's configuration);
        ``options`` (or a dict of some of their fields) replace the scenario's."""
        opts = options_of(options, self.options)
        cfg = self.config()
        cfg["simulation"] = opts.to_config()
        if self.implementation.active:
            return simulate_sampled(
                self.loop,
                np.asarray(self.x0),
                self.implementation,
                opts,
                seed=seed,
                config=cfg,
                keep_state=keep_state,
            )
        return simulate(
            self.loop, np.asarray(self.x0), opts, seed=seed, config=cfg, keep_state=keep_state
        )


def run_scenarios(
    runs: Sequence[tuple[Scenario, SimulationOptions, int | None]],
) -> list[Result | Exception]:
    """:meth:`Scenario.run` of each ``(scenario, options, seed)``, in order; the runs with
    ``method = "dopri5"`` and no sampled implementation integrated together
    (:func:`~arftc.simulate.batch.simulate_batch`, which gives each the bits it gives
    alone), the others one by one. Never raises for the runs' own problems: a run that
    raises (or a batch that does, for each of its runs) gives its exception instead."""
    out: list[Result | Exception | None] = [None] * len(runs)
    batch = [
        i
        for i, (sc, opts, _) in enumerate(runs)
        if opts.method == "dopri5" and not sc.implementation.active
    ]
    jobs = []
    for i in list(batch):
        sc, opts, seed = runs[i]
        try:
            cfg = sc.config()
            cfg["simulation"] = opts.to_config()
            jobs.append(Job(sc.loop, np.asarray(sc.x0), opts, seed=seed, config=cfg))
        except Exception as exc:  # this run's own problem (e.g. its loop cannot be built)
            out[i] = exc
            batch.remove(i)
    if batch:
        try:
            for i, r in zip(batch, simulate_batch(jobs), strict=True):
                out[i] = r
        except Exception as exc:  # a library error: every run of the batch records it
            for i in batch:
                out[i] = exc
    for i, (sc, opts, seed) in enumerate(runs):
        if out[i] is None:
            try:
                out[i] = sc.run(seed=seed, options=opts)
            except Exception as exc:
                out[i] = exc
    return [r for r in out if r is not None]
