"""Step-wise (sampled) use of a controller, for real loops and hardware in the loop.

:class:`StepwiseController` takes output samples ``(t, y)`` at any rate and returns
the actuator commands, integrating its own filters and estimates between samples
(:class:`~arftc.simulate.sampled.ControllerStep`: fixed-step RK4 on the controller's ODE,
with ``y`` interpolated linearly between the previous and the current sample, so it uses
only data already measured; the same discretisation as the simulator's sampled loop).
:class:`SampledPlant` is the matching plant simulator: it holds the commands
constant over a sample period (zero-order hold) and integrates plant, actuator
faults and disturbances exactly between samples, with fault onsets as breakpoints.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ._validation import ConfigError
from .controllers.base import Controller
from .core.buffered import Buffered
from .faults import FaultSchedule
from .plant import Plant
from .reference import Reference
from .simulate.closed_loop import function_key
from .simulate.integrate import compile_function
from .simulate.sampled import ControllerStep

__all__ = ["SampledPlant", "StepwiseController"]


class StepwiseController:
    """A controller driven by output samples.

    Parameters
    ----------
    controller : Controller
        An ARFTC or RAC controller (its state layout, ``init`` and expressions are used).
    reference : Reference
        ``y_r(t)`` with its derivatives.
    substeps : int
        RK4 steps per sample interval (1 is enough at 1 kHz for the paper's loop).
    max_step : float
        Largest RK4 step (s); longer sample gaps are split (a slow or irregular sampler
        stays stable).
    hold : {"linear", "zoh"}
        ``y`` between two samples in the discretisation (see
        :class:`~arftc.simulate.sampled.ControllerStep`, which this class and the sampled-loop
        simulator, ``[implementation] sample_rate``, share).
    jit : bool
        Compile the step and the commands to C (a few seconds once; cached on disk like the
        simulator's ``jit``): a step of the paper's loop then takes about 60 us instead of
        90 us (``python bench/run.py --only stepwise``).

    Examples
    --------
    >>> ctl = StepwiseController(controller, reference)            # doctest: +SKIP
    >>> v = ctl.reset(t0=0.0, y0=y_measured)                       # doctest: +SKIP
    >>> while running:                                             # doctest: +SKIP
    ...     v = ctl.step(t_now, y_measured)                        # commands v_k
    """

    def __init__(
        self,
        controller: Controller,
        reference: Reference,
        *,
        substeps: int = 1,
        max_step: float = 2e-3,
        hold: str = "linear",
        jit: bool = False,
    ) -> None:
        if substeps < 1:
            raise ConfigError("stepwise.substeps", "must be >= 1")
        if not max_step > 0:
            raise ConfigError("stepwise.max_step", "must be > 0")
        self.controller = controller
        self.reference = reference
        self.substeps = int(substeps)
        self.max_step = float(max_step)
        # the one discretisation, shared with the sampled-loop simulator
        self._disc = ControllerStep(controller, reference, hold)
        p = self._disc.param_values
        self._pc, self._pr = p[: self._disc.n_pc], p[self._disc.n_pc :]
        rk4, command = self._disc.rk4, self._disc.command
        if jit:
            rk4, command = (
                compile_function(f, f"stepwise-{function_key(f)}") for f in (rk4, command)
            )
        # called through bound buffers: a plain call's conversions cost more than the step
        buffered = Buffered(rk4)
        self._rk4 = lambda *a: buffered(*a)[0]  # (advance's rk4: the new state alone)
        self._command = Buffered(command)
        self.layout = controller.layout()
        self.state: np.ndarray | None = None
        self.t: float | None = None
        self.y: float | None = None

    def reset(self, t0: float, y0: float) -> np.ndarray:
        """Initialise at the first sample; returns the first commands ``v``.

        Raises
        ------
        ValueError
            On a non-finite ``t0`` or ``y0`` (the controller is left as it was).
        """
        _check_sample(t0, y0, "t0", "y0")
        yr0 = self.reference(t0, self.controller.rho)[:, 0]
        self.state = self.controller.init(float(t0), float(y0), yr0)
        self.t, self.y = float(t0), float(y0)
        return self.commands()

    def step(self, t: float, y: float) -> np.ndarray:
        """Advance to the sample ``(t, y)`` and return the commands ``v_k`` (q-vector).

        Raises
        ------
        ValueError
            On a non-finite ``t`` or ``y``, or a ``t`` before the last sample's. A refused
            sample leaves the controller as it was: the loop can go on with the next one.
        """
        if self.state is None or self.t is None or self.y is None:
            _check_sample(t, y, "t", "y")
            return self.reset(t, y)
        if not np.isfinite(t):
            raise ValueError(f"non-finite sample time t = {t} (last sample at {self.t})")
        dt = float(t) - self.t
        if dt < 0:
            raise ValueError(f"samples must be in time order: t = {t} after {self.t}")
        if not np.isfinite(y):
            raise ValueError(f"non-finite measurement y = {y} at t = {t}")
        n = max(self.substeps, int(np.ceil(dt / self.max_step))) if dt > 0 else 0
        s = self.state
        if n:
            p = self._disc.param_values
            s = self._disc.advance(self.t, dt, s, self.y, float(y), n, p, self._rk4)
        self.state, self.t, self.y = s, float(t), float(y)
        return self.commands()

    def commands(self) -> np.ndarray:
        """Commands ``v_k = u*/beta_k(y)`` at the current sample."""
        if self.state is None or self.t is None or self.y is None:
            raise RuntimeError("no sample yet: call reset(t0, y0) or step(t, y) first")
        v, _ = self._command(self.t, self.y, self.state, self._pc, self._pr)
        return v

    def estimates(self) -> dict[str, np.ndarray]:
        """The controller's named state blocks at the current sample."""
        if self.state is None:
            raise RuntimeError("no sample yet: call reset(t0, y0) or step(t, y) first")
        return self.layout.unflatten(self.state)


class SampledPlant:
    """A plant with actuator faults, commands held constant between samples (ZOH).

    Parameters
    ----------
    plant : Plant
    faults : FaultSchedule, optional
    x0 : array_like
        Initial state.
    rtol, atol : float
        CVODES tolerances for the exact inter-sample integration.
    """

    def __init__(
        self,
        plant: Plant,
        faults: FaultSchedule | None,
        x0: Any,
        *,
        t0: float = 0.0,
        rtol: float = 1e-8,
        atol: float = 1e-10,
    ) -> None:
        self.plant = plant
        self.faults = faults or FaultSchedule((), plant.q)
        n, q = plant.n, plant.q
        x, v = ca.SX.sym("x", n), ca.SX.sym("v", q)
        pf = ca.SX.sym("pf", self.faults.n_params)
        t0s, h, tau = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("tau")
        t = t0s + h * tau
        u = self.faults.actuator_outputs(t, v, pf)
        ode = h * plant.dynamics(t, x, u)
        p = ca.vertcat(t0s, h, v, pf)
        integrator = ca.integrator(
            "plant",
            "cvodes",
            {"x": x, "p": p, "t": tau, "ode": ode},
            0.0,
            1.0,
            {
                "reltol": rtol,
                "abstol": atol,
                "linear_multistep_method": "adams",
                "nonlinear_solver_iteration": "functional",
            },
        )
        self._u = Buffered(
            ca.Function("u", [t0s, v, pf], [self.faults.actuator_outputs(t0s, v, pf)])
        )
        self._step = Buffered(integrator)  # (x0, z0, p) -> (xf, ...)
        self.x = np.asarray(x0, dtype=float).ravel()
        self.t = float(t0)

    @property
    def y(self) -> float:
        return float(self.x[0])

    def advance(self, t_next: float, v: Any) -> float:
        """Integrate to ``t_next`` with commands ``v`` held; returns ``y(t_next)``.

        Raises
        ------
        ValueError
            On a non-finite ``t_next`` or one before :attr:`t`, or commands ``v`` that are
            not ``q`` finite numbers. The plant's state and time are then left as they were
            (also when the integrator fails).
        """
        if not np.isfinite(t_next):
            raise ValueError(f"non-finite sample time t_next = {t_next} (plant at t = {self.t})")
        if float(t_next) < self.t:
            raise ValueError(f"samples must be in time order: t_next = {t_next} after {self.t}")
        v = self._commands(v)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"non-finite commands v = {v} at t_next = {t_next}")
        x = self.x
        edges = [self.t, *self.faults.breakpoints(t_next, self.t), float(t_next)]
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if b - a <= 1e-12 * max(1.0, abs(b)):
                continue  # a breakpoint within rounding of the sample time
            pf = self.faults.parameters(0.5 * (a + b))
            x = self._step(x, (), np.concatenate([[a, b - a], v, pf]))[0]
        self.x, self.t = x, float(t_next)
        return self.y

    def actuator_outputs(self, v: Any) -> np.ndarray:
        """The actual ``u_k`` the actuators deliver now for commands ``v``."""
        return self._u(self.t, self._commands(v), self.faults.parameters(self.t))[0]

    def _commands(self, v: Any) -> np.ndarray:
        """``v`` as a float q-vector; a ValueError naming ``v`` if it has another length."""
        v = np.asarray(v, dtype=float).ravel()
        if v.size != self.plant.q:
            raise ValueError(
                f"commands v must have q = {self.plant.q} entries (one per actuator), got {v.size}"
            )
        return v


def _check_sample(t: float, y: float, t_name: str, y_name: str) -> None:
    """A ValueError naming the argument if the sample time or the measurement is non-finite."""
    if not np.isfinite(t):
        raise ValueError(f"non-finite sample time {t_name} = {t}")
    if not np.isfinite(y):
        raise ValueError(f"non-finite measurement {y_name} = {y} at {t_name} = {t}")
