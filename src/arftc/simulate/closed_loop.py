"""Plant + actuators (with faults) + controller as one ODE over named state blocks."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from .._validation import ConfigError
from ..controllers.base import Controller
from ..core.layout import StateLayout
from ..core.memo import BUILDS
from ..core.parameters import RuntimeParameters
from ..faults import FaultSchedule
from ..plant import Plant
from ..reference import Reference

__all__ = ["ClosedLoop"]


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The closed loop as one symbolic right-hand side ``X' = f(t, X, P)``.

    ``X = [x; s]`` (plant state, controller state); ``P = [vec(b); fault
    parameters; controller; reference; plant coefficients]``, piecewise constant
    between fault onsets (the last block: the named coefficients of the plant's
    expressions, ``parameters.a1``, so drawing them never recompiles). The controller
    receives only ``y = x_1``, ``t`` and ``y_r`` with its derivatives.

    Parameters
    ----------
    plant : Plant
    controller : Controller
    reference : Reference
    faults : FaultSchedule, optional
    """

    plant: Plant
    controller: Controller
    reference: Reference
    faults: FaultSchedule | None = None

    def __post_init__(self) -> None:
        for name, kind in (("plant", Plant), ("controller", Controller), ("reference", Reference)):
            if not isinstance(getattr(self, name), kind):
                got = type(getattr(self, name)).__name__
                raise TypeError(f"ClosedLoop: {name} must be a {kind.__name__}, got {got}")
        if isinstance(self.faults, (list, tuple)):  # the faults themselves: their schedule
            object.__setattr__(self, "faults", FaultSchedule(tuple(self.faults), self.plant.q))
        if not isinstance(self.faults, (FaultSchedule, type(None))):
            got = type(self.faults).__name__
            raise TypeError(
                f"ClosedLoop: faults must be a FaultSchedule or a list of faults, got {got}"
            )
        if self.controller.q != self.plant.q:
            raise ConfigError(
                "controller", f"drives {self.controller.q} actuators, plant has {self.plant.q}"
            )
        if self.controller.rho != self.plant.rho:
            raise ConfigError(
                "controller", "was designed for another relative degree than the plant's"
            )
        if self.faults is None:
            object.__setattr__(self, "faults", FaultSchedule((), self.plant.q))
        elif self.faults.q != self.plant.q:
            raise ConfigError(
                "faults", f"schedule is for q = {self.faults.q}, plant has q = {self.plant.q}"
            )
        object.__setattr__(self, "_outside", self.schedule.outside_class + self._unknown_signals())

    def _unknown_signals(self) -> tuple[str, ...]:
        """Stuck signals outside the span of the controller's ``stuck_basis`` (eq. 3: the
        paper's class has the stuck parts ``sum_l dbar_l f_l(t)`` of known ``f_l``): refused
        unless the fault has ``outside_class``; else the reasons the theorem does not hold."""
        flt = getattr(self.controller, "filters", None)
        if flt is None or not hasattr(flt, "basis_signals"):
            return ()  # a law that does not model stuck signals: no claim to check
        t = ca.SX.sym("t")
        fn = ca.Function("basis", [t], [flt.basis_signals(t)])
        outside = []
        for f in self.schedule.faults:
            sig, names = getattr(f, "basis", None), tuple(getattr(f, "signals", ()))
            if sig is None or not names:
                continue
            ts = np.linspace(float(f.onset), float(f.onset) + 100.0, 401)
            B = np.asarray(fn.map(ts.size)(ts.reshape(1, -1))).T  # (K, L)
            F = np.asarray(ca.Function("f", [t], [sig(t)]).map(ts.size)(ts.reshape(1, -1))).T
            for k, name in enumerate(names):
                col = F[:, k]
                fit = np.linalg.lstsq(B, col, rcond=None)[0] if B.shape[1] else np.zeros(0)
                resid = col - (B @ fit if B.shape[1] else 0.0)
                if np.linalg.norm(resid) <= 1e-6 * (1.0 + np.linalg.norm(col)):
                    continue
                j = self.schedule.index_of(f)
                basis = ", ".join(map(str, flt.stuck_basis)) or "none"
                why = (
                    f"signal {name} is not in the span of controller.stuck_basis ({basis}); "
                    "the paper's class knows the stuck signals' shapes (eq. 3)"
                )
                if not f.outside_class:
                    raise ConfigError(
                        f"faults[{j}].signals",
                        f"{why}: set outside_class = true on faults[{j}] to run it anyway",
                    )
                outside.append(f"faults[{j}] ({f.kind}): {why}")
        return tuple(outside)

    @property
    def outside_class(self) -> tuple[str, ...]:
        """Why the paper's theorem does not cover this loop (empty: it does): the schedule's
        reasons (:attr:`FaultSchedule.outside_class`) and stuck signals the controller's
        ``stuck_basis`` does not span."""
        return self._outside  # type: ignore[attr-defined]

    @property
    def schedule(self) -> FaultSchedule:
        assert self.faults is not None
        return self.faults

    @cached_property
    def layout(self) -> StateLayout:
        """Blocks ``x`` (plant) followed by the controller's blocks."""
        return StateLayout((("x", (self.plant.n, 1)), *self.controller.layout().blocks))

    @cached_property
    def signal_sizes(self) -> tuple[tuple[str, int], ...]:
        """``(name, size)`` of each signal of :attr:`outputs`, in order.

        Memoised by the controller's value and the plant's ``n`` and ``q``, on which alone
        the signals depend: a campaign's probe checks each run of a grid (which differ only
        in runtime parameters) without building its loop's graph.
        """
        key = (self.controller, self.plant.n, self.plant.q)
        return BUILDS.get("signal sizes", key, self._signal_sizes)

    def _signal_sizes(self) -> tuple[tuple[str, int], ...]:
        fn, names = self.outputs
        return tuple((k, fn.numel_out(i)) for i, k in enumerate(names))

    @property
    def n_params(self) -> int:
        return (self.plant.m + 1) * self.plant.q + self.schedule.n_params + self._n_runtime

    @property
    def _n_runtime(self) -> int:
        return (
            self.controller.expressions().param_values.size
            + len(self._reference_params)
            + len(self.plant.parameters)
        )

    @property
    def _coefficients(self) -> tuple[str, ...]:
        """The plant's named coefficients in ``P`` order (sorted: the structure does not
        depend on the order a file lists them in)."""
        return tuple(sorted(self.plant.parameters))

    @cached_property
    def _lifted_reference(self) -> tuple[Reference, RuntimeParameters]:
        """The reference with its parameters as symbols, and those parameters."""
        ps = RuntimeParameters("reference")
        return self.reference.lifted(ps), ps

    @property
    def _reference_params(self) -> RuntimeParameters:
        return self._lifted_reference[1]

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        """Key paths of the entries of ``P``: ``b``, the fault values, then the runtime
        parameters of the controller and the reference (``controller.c[1]``, ...)."""
        m1, q = self.plant.m + 1, self.plant.q
        names = [f"plant.b[{i}][{k}]" for k in range(q) for i in range(m1)]
        names += [f"faults.p[{j}]" for j in range(self.schedule.n_params)]
        names += [*self.controller.expressions().param_names, *self._reference_params.names]
        return (*names, *(f"parameters.{k}" for k in self._coefficients))

    def parameters(self, t: float, b: np.ndarray | None = None) -> np.ndarray:
        """Numeric ``P`` in force at time ``t``: ``[vec(b); faults; controller; reference]``."""
        bb = np.asarray(self.plant.b if b is None else b, dtype=float)
        return np.concatenate(
            [
                bb.reshape(-1, order="F"),
                self.schedule.parameters(t),
                self.controller.expressions().param_values,
                self._reference_params.values,
                np.array([self.plant.parameters[k] for k in self._coefficients], dtype=float),
            ]
        )

    @cached_property
    def _symbolic(self) -> dict[str, Any]:
        plant, ctrl = self.plant, self.controller
        n, m, q, rho = plant.n, plant.m, plant.q, plant.rho
        e = ctrl.expressions()
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", n)
        s = ca.SX.sym("s", e.state_flat.numel())
        P = ca.SX.sym("P", self.n_params)
        nb, nf, nc = (m + 1) * q, self.schedule.n_params, e.param_values.size
        b = ca.reshape(P[:nb], m + 1, q)
        pf = P[nb : nb + nf]
        pc = P[nb + nf : nb + nf + nc]
        ref, ref_ps = self._lifted_reference
        yr = ref.derivatives(t, rho)
        self._one_reference_value(yr.numel(), yr.shape[1])
        nr = len(ref_ps)
        yr = ca.substitute(yr, ref_ps.symbols, P[nb + nf + nc : nb + nf + nc + nr])
        coeffs = P[nb + nf + nc + nr :]
        plant_ps = {k: coeffs[j] for j, k in enumerate(self._coefficients)}
        y = x[0]
        sig_names = list(e.signals)
        if e.commands.shape != (q, 1):  # (a slice error deep inside CasADi otherwise)
            raise ConfigError(
                "controller",
                f"{type(ctrl).__name__} gives {e.commands.numel()} commands for q = {q} "
                "actuators: one command per actuator is needed",
            )
        ctrl_fn = e.function(
            "controller",
            [e.derivative, e.u_star, e.commands, *[e.signals[k] for k in sig_names]],
            parametric=True,
        )
        sdot, u_star, v, *sig_vals = ctrl_fn(t, y, yr, s, pc)
        u = self.schedule.actuator_outputs(t, v, pf)
        xdot = plant.dynamics(t, x, u, b=b, parameters=plant_ps)
        X = ca.vertcat(x, s)
        Xdot = ca.vertcat(xdot, sdot)
        signals: dict[str, ca.SX] = {
            "y": y,
            "y_r": yr[0],
            "u_star": u_star,
            "v": v,
            "u": u,
        }
        signals.update(
            {k: val for k, val in zip(sig_names, sig_vals, strict=True) if k != "u_star"}
        )
        if "xhat" in signals:
            signals["x_tilde"] = x - signals["xhat"]
        # d alpha_{i}/dt along the true y' (diagnostic; logged, never in the RHS)
        if (rate_fn := e.alpha_rate_function) is not None:
            signals["alpha_dot"] = rate_fn(t, y, yr, s, pc, xdot[0])
        return {"t": t, "X": X, "P": P, "Xdot": Xdot, "signals": signals}

    @cached_property
    def rhs(self) -> ca.Function:
        """``f(t, X, P) -> X'``."""
        sym = self._symbolic
        return ca.Function(
            "closed_loop", [sym["t"], sym["X"], sym["P"]], [sym["Xdot"]], ["t", "x", "p"], ["ode"]
        )

    @cached_property
    def outputs(self) -> tuple[ca.Function, tuple[str, ...]]:
        """``g(t, X, P) -> signals`` (evaluated on accepted states only)."""
        sym = self._symbolic
        names = tuple(sym["signals"])
        fn = ca.Function(
            "signals", [sym["t"], sym["X"], sym["P"]], [sym["signals"][k] for k in names]
        )
        return fn, names

    def initial_state(self, x0: Any, t0: float = 0.0) -> np.ndarray:
        """``X(0) = [x0; controller.init(...)]``."""
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (self.plant.n,) or not np.all(np.isfinite(x0)):
            raise ConfigError(
                "simulation.x0", f"expected {self.plant.n} finite values, got {x0.tolist()}"
            )
        yr0 = self.reference_at(t0)
        return np.concatenate([x0, self.controller.init(t0, float(x0[0]), yr0)])

    def reference_at(self, t0: float) -> np.ndarray:
        """``[y_r, ..., y_r^(rho)]`` at ``t0``, where the filters start from it.

        Raises
        ------
        ConfigError
            On ``reference``: an expression of more than one value, or a value that is not
            finite there.
        """
        yr0 = self.reference(t0, self.plant.rho)[:, 0]
        self._one_reference_value(yr0.size)
        bad = np.flatnonzero(~np.isfinite(yr0))
        if bad.size:  # (the filters start from it: the first right-hand side would blame them)
            j = int(bad[0])
            which = "y_r" if j == 0 else f"y_r^({j})"
            raise ConfigError(
                "reference",
                f"{which} = {yr0[j]} at t0 = {t0:g}, where the run starts: y_r and its first "
                f"rho = {self.plant.rho} derivatives must be finite there",
            )
        return yr0

    def _one_reference_value(self, size: int, columns: int = 1) -> None:
        """Refuse a reference whose expression is not one value: ``y_r`` and its ``rho``
        derivatives are ``rho + 1`` values (a vector would reach the controller's ``alpha``
        as a CasADi shape error)."""
        rho = self.plant.rho
        if size != rho + 1 or columns != 1:
            raise ConfigError(
                "reference",
                f"{type(self.reference).__name__}.expression must give one value, y_r(t), "
                f"got {size // (rho + 1)} values",
            )

    @cached_property
    def structure_key(self) -> str:
        """Hash of the serialised right-hand side: equal structures share compiled code."""
        return function_key(self.rhs)

    @cached_property
    def outputs_key(self) -> str:
        """Hash of the serialised signal function (two loops may share a right-hand side
        but log different signals)."""
        return function_key(self.outputs[0])


def function_key(fn: ca.Function) -> str:
    """The hash of a function's serialised form: the disk-cache key of its compiled C."""
    import hashlib

    return hashlib.sha256(fn.serialize().encode()).hexdigest()[:16]
