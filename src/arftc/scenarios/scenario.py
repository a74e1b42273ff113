"""A runnable scenario: everything one closed-loop run needs, with its provenance."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .._validation import ConfigError
from ..controllers.base import Controller
from ..faults import FaultSchedule
from ..plant import Plant
from ..reference import Reference
from ..simulate.closed_loop import ClosedLoop
from ..simulate.implementation import Implementation
from ..simulate.integrate import SimulationOptions, check_run_memory, default_config, simulate
from ..simulate.result import Result
from ..simulate.sampled import simulate_sampled

__all__ = ["Scenario"]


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
        x0 = np.asarray(self.x0, dtype=float).ravel()
        bound = self.options.max_state
        for i, v in enumerate(x0):
            if not np.isfinite(v) or abs(v) > bound:
                raise ConfigError(
                    f"x0[{i}]",
                    f"{v:g} is beyond simulation.max_state = {bound:g} (the bound of divergence)",
                )

    @cached_property
    def loop(self) -> ClosedLoop:
        """The closed loop; its size is checked against the memory limit before any run."""
        loop = ClosedLoop(self.plant, self.controller, self.reference, self.faults)
        check_run_memory(loop, self.options)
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
        options: SimulationOptions | None = None,
    ) -> Result:
        """Simulate and return the typed result (with this scenario's configuration)."""
        opts = options or self.options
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
