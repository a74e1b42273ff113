"""The paper example's ARFTC closed loop as python-control (>= 0.10) models, for benchmarks.

Two models of the same 172-state loop, built from the hand-derived NumPy functions of
``bench/reference_numpy.py`` (no CasADi):

(a) :func:`closed_loop_nlsys`: ONE ``control.nlsys`` whose update function is
    ``reference_rhs`` (states = the 172-vector, no inputs, output ``y``);
(b) :func:`interconnected`: a plant block (states ``x1, x2``, inputs the actuator commands
    ``v1, v2``, output ``y``; the actuators and their fault sit inside the plant) and a
    controller block (the 170 controller states, input ``y``, outputs ``v1, v2``), joined by
    ``control.interconnect`` through their signal names (``y -> controller``,
    ``v -> plant``).

Both are integrated by :func:`simulate` with ``control.input_output_response`` (``solve_ivp``
RK45 underneath, ``rtol = 1e-6``, ``atol = 1e-8`` unless told otherwise).

The fault at t = 30 s (cases 2-3) is handled in one of two ways, ``fault=``:

* ``"time"`` (default: what a python-control user writes): the plant's update function tests
  ``t >= 30`` and one ``input_output_response`` call covers the whole horizon. RK45's error
  control then meets the jump in ``u_1`` by rejecting and shrinking steps near t = 30.
* ``"split"``: two calls, ``[0, 30]`` healthy and ``[30, t_final]`` stuck (the system
  parameter ``stuck``), the second one started from the last state of the first; this is the
  reference's (and the library's) piecewise scheme.

The interconnected model does what python-control does for any interconnection: each right-
hand-side evaluation computes the outputs of all blocks until the internal signals stop
changing (3 passes here: the controller has direct feedthrough from ``y``) and then each
block's update, so the controller law is evaluated 4 times per step stage instead of once.
That cost is the point of the comparison, so it is not cached away.
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from bench import reference_numpy as ref

__all__ = ["closed_loop_nlsys", "controller_nlsys", "interconnected", "plant_nlsys", "simulate"]

SOLVE_IVP_KWARGS = {"rtol": 1e-6, "atol": 1e-8}
FAULTS = ("time", "split")


def _stuck(t: float, case: int, params: dict[str, Any]) -> bool:
    """The fault mode: the ``stuck`` parameter if given (``fault="split"``), else ``t >= 30``."""
    flag = params.get("stuck")
    if flag is not None:
        return bool(flag)
    return case in (2, 3) and t >= ref.STUCK_ONSET


def closed_loop_nlsys(case: int) -> ct.NonlinearIOSystem:
    """(a) The whole closed loop as one ``nlsys``: 172 states, no inputs, output ``y``."""

    def updfcn(t, x, u, params):
        return ref.reference_rhs(t, x, case, _stuck(t, case, params))

    def outfcn(t, x, u, params):
        return x[:1]

    return ct.nlsys(
        updfcn,
        outfcn,
        states=ref.N_STATE,
        inputs=0,
        outputs=["y"],
        params={"stuck": None},
        name=f"arftc_case{case}",
    )


def plant_nlsys(case: int) -> ct.NonlinearIOSystem:
    """The plant with its actuators: states ``x1, x2``, inputs ``v1, v2`` (commands), output
    ``y``; actuator 1 is stuck from t = 30 s in cases 2-3 (see ``fault`` in the module doc)."""

    def updfcn(t, x, u, params):
        return ref.plant_block(t, x, u, case, _stuck(t, case, params))

    def outfcn(t, x, u, params):
        return x[:1]

    return ct.nlsys(
        updfcn,
        outfcn,
        states=["x1", "x2"],
        inputs=["v1", "v2"],
        outputs=["y"],
        params={"stuck": None},
        name="plant",
    )


def controller_nlsys() -> ct.NonlinearIOSystem:
    """The ARFTC controller: 170 states, input ``y``, outputs the commands ``v1, v2``."""

    def updfcn(t, s, u, params):
        return ref.controller_block(t, u[0], s)[0]

    def outfcn(t, s, u, params):
        return ref.controller_block(t, u[0], s)[1]

    return ct.nlsys(
        updfcn, outfcn, states=ref.N_CTRL, inputs=["y"], outputs=["v1", "v2"], name="controller"
    )


def interconnected(case: int) -> ct.InterconnectedSystem:
    """(b) Plant and controller joined by signal name; states ``[x; controller states]``
    (the order of ``reference_rhs``), no external inputs, output ``y``."""
    return ct.interconnect(
        [plant_nlsys(case), controller_nlsys()],
        inputs=[],
        outputs=["y"],
        name=f"arftc_case{case}_interconnect",
    )


def simulate(
    model: str,
    case: int,
    t_final: float = 60.0,
    dt: float = 0.01,
    *,
    fault: str = "time",
    solve_ivp_kwargs: dict[str, Any] | None = None,
    sys: ct.InputOutputSystem | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate model ``"nlsys"`` or ``"interconnect"`` with ``input_output_response``.

    Returns ``(t, y, X)`` on the grid ``0, dt, ..., t_final`` (plus the onset for
    ``fault="split"``, where the onset appears once), ``X`` of shape ``(len(t), 172)``.
    ``sys`` reuses a model built before (so that building it is not timed).
    """
    if model not in ("nlsys", "interconnect"):
        raise ValueError("model must be 'nlsys' or 'interconnect'")
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of {FAULTS}")
    if sys is None:
        sys = closed_loop_nlsys(case) if model == "nlsys" else interconnected(case)
    kw = dict(SOLVE_IVP_KWARGS if solve_ivp_kwargs is None else solve_ivp_kwargs)
    n = int(round(t_final / dt))
    grid = np.linspace(0.0, t_final, n + 1)
    X0 = ref.initial_state()
    onset = ref.STUCK_ONSET
    if fault == "time" or case == 1 or t_final <= onset:
        resp = ct.input_output_response(sys, grid, 0.0, X0, return_states=True, solve_ivp_kwargs=kw)
        return resp.time, np.asarray(resp.outputs).ravel(), np.asarray(resp.states).T
    pieces = []
    edges = (0.0, onset, t_final)
    X = X0
    for j, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        pts = grid[(grid >= a) & (grid <= b)]
        pts = np.unique(np.concatenate([[a], pts, [b]]))
        resp = ct.input_output_response(
            sys, pts, 0.0, X, params={"stuck": j == 1}, return_states=True, solve_ivp_kwargs=kw
        )
        states = np.asarray(resp.states).T
        keep = slice(None) if j == 0 else slice(1, None)  # the onset once
        pieces.append((resp.time[keep], np.asarray(resp.outputs).ravel()[keep], states[keep]))
        X = states[-1]
    t, y, XX = (np.concatenate(p) for p in zip(*pieces, strict=True))
    return t, y, XX
