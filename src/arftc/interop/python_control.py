"""python-control interop: arftc plants and controllers as ``control.NonlinearIOSystem`` blocks.

Needs the optional extra ``arftc[control]``. The blocks evaluate arftc's CasADi functions,
so a python-control user can interconnect them with their own blocks::

    from arftc.interop.python_control import controller_system, plant_system
    P = plant_system(plant, faults)                  # inputs v[k], output y
    C = controller_system(controller, reference)      # input y, outputs v[k]
    loop = control.interconnect([P, C], inplist=[], outlist=["y"])

python-control integrates with ``solve_ivp`` and has no breakpoints: a fault onset inside a
block is a time test in its update function, exactly as a python-control user would write it
(give ``t_eval``/``max_step`` small enough around the onsets).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..controllers.base import Controller
from ..faults import FaultSchedule
from ..plant import Plant
from ..reference import Reference

__all__ = ["controller_system", "plant_system"]


def _control() -> Any:
    try:
        import control
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("python-control is needed: pip install 'arftc[control]'") from exc
    return control


def plant_system(plant: Plant, faults: FaultSchedule | None = None, *, name: str = "plant") -> Any:
    """The plant with its actuators (and faults) as a ``NonlinearIOSystem``.

    Inputs ``v[0..q-1]`` (actuator commands), output ``y``, states ``x[0..n-1]``.
    """
    ct = _control()
    sched = faults or FaultSchedule((), plant.q)
    t, x, v = ca.SX.sym("t"), ca.SX.sym("x", plant.n), ca.SX.sym("v", plant.q)
    p = ca.SX.sym("p", sched.n_params)
    f = ca.Function("plant", [t, x, v, p], [plant.dynamics(t, x, sched.actuator_outputs(t, v, p))])

    def updfcn(tt: float, xx: np.ndarray, uu: np.ndarray, params: Any) -> np.ndarray:
        return np.asarray(f(tt, xx, uu, sched.parameters(tt))).ravel()

    def outfcn(tt: float, xx: np.ndarray, uu: np.ndarray, params: Any) -> np.ndarray:
        return np.array([xx[0]])

    return ct.nlsys(
        updfcn,
        outfcn,
        name=name,
        states=[f"x[{i}]" for i in range(plant.n)],
        inputs=[f"v[{k}]" for k in range(plant.q)],
        outputs=["y"],
    )


def controller_system(
    controller: Controller, reference: Reference, *, name: str = "controller"
) -> Any:
    """The controller as a ``NonlinearIOSystem``: input ``y``, outputs ``v[k]``.

    Its states are the controller's named blocks, flattened; start it from
    ``controller.init(t0, y0, reference(t0, rho)[:, 0])``.
    """
    ct = _control()
    e = controller.expressions()
    rho = controller.rho
    ts = ca.SX.sym("t")
    yr = ca.Function("yr", [ts], [reference.derivatives(ts, rho)])
    f = e.function("ctrl", [e.derivative, e.commands])
    ns = e.state_flat.numel()

    def updfcn(tt: float, ss: np.ndarray, uu: np.ndarray, params: Any) -> np.ndarray:
        return np.asarray(f(tt, uu[0], yr(tt), ss)[0]).ravel()

    def outfcn(tt: float, ss: np.ndarray, uu: np.ndarray, params: Any) -> np.ndarray:
        return np.asarray(f(tt, uu[0], yr(tt), ss)[1]).ravel()

    return ct.nlsys(
        updfcn,
        outfcn,
        name=name,
        states=ns,
        inputs=["y"],
        outputs=[f"v[{k}]" for k in range(controller.q)],
    )
