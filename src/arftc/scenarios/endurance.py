"""Endurance scenarios: the paper's plant for an hour, with repeated fault and repair cycles.

Each cycle of ``period`` seconds: actuator 1 sticks at ``6 + 2 (0.5 sin t)`` (the paper's Case 2
failure) at ``+60 s``, is repaired at ``+120 s``, loses half its effectiveness at ``+180 s``
and is repaired at ``+240 s``. The reference varies slowly around the paper's sinusoid:
``y_r = sin(0.5 t) + 0.5 sin(2 pi t / 1200)``. No measurement noise (not available when this
scenario was written). The output grid is coarse (``dt = 0.1 s``) so that the logged record of
an hour stays small; :func:`arftc.simulate.endurance.run_streaming` runs the same loop in
windows on a fine grid with streaming metrics (flat memory).
"""

from __future__ import annotations

import math

from ..controllers.arftc import ARFTC
from ..faults import FaultSchedule, Healthy, LossOfEffectiveness, StuckActuator
from ..reference import SumOfSinusoids
from ..simulate.integrate import SimulationOptions
from .paper import STUCK_SIGNAL, paper_arftc_parameters, paper_plant, paper_rbf
from .scenario import Scenario

__all__ = ["ENDURANCE", "cycle_faults", "endurance_scenario"]

#: Offsets of the events within a cycle: stuck, repair, loss of effectiveness, repair.
EVENTS = (60.0, 120.0, 180.0, 240.0)


def cycle_faults(t_final: float, period: float = 300.0) -> FaultSchedule:
    """Stuck / repair / LOE 50% / repair on actuator 1, every ``period`` s up to ``t_final``."""
    faults = []
    for j in range(int(math.ceil(t_final / period))):
        t0 = j * period
        stuck, rep1, loe, rep2 = (t0 + e for e in EVENTS)
        for f in (
            StuckActuator(0, stuck, 6.0, (2.0,), (STUCK_SIGNAL,)),
            Healthy(0, rep1),
            LossOfEffectiveness(0, loe, 0.5),
            Healthy(0, rep2),
        ):
            if f.onset < t_final:
                faults.append(f)
    return FaultSchedule(tuple(faults), 2)


def endurance_scenario(t_final: float = 3600.0, *, dt: float = 0.1) -> Scenario:
    """The endurance scenario over ``t_final`` seconds (ARFTC, default constants)."""
    plant = paper_plant(2)
    ctrl = ARFTC(plant.known, paper_rbf(), paper_arftc_parameters(), stuck_basis=(STUCK_SIGNAL,))
    return Scenario(
        id="endurance-cycles-v1",
        plant=plant,
        controller=ctrl,
        reference=SumOfSinusoids((1.0, 0.5), (0.5, 2 * math.pi / 1200.0)),
        faults=cycle_faults(t_final),
        x0=(0.0, 1.0),
        options=SimulationOptions(t_final=t_final, dt=dt, jit=True),
        description="Endurance: paper plant, 1 h, stuck/repair/LOE/repair every 300 s, "
        "slowly varying reference (no measurement noise)",
    )


ENDURANCE = {"endurance-cycles-v1": endurance_scenario}
