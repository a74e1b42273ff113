"""Shared helpers of the fault-type tests (tests/test_fault_<name>.py).

``applied_u`` evaluates the schedule's symbolic actuator outputs (eq. 10) at numbers;
``case2`` builds the paper's Case 2 scenario (plant, hand-tuned ARFTC) with other faults.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from arftc.config.scenario import scenario_from_dict, scenario_to_dict
from arftc.faults import ActuatorFault, FaultSchedule
from arftc.scenarios.builtin import get_builtin
from arftc.scenarios.scenario import Scenario


def applied_u(faults: Sequence[ActuatorFault], q: int, t: float, v: Sequence[float]) -> np.ndarray:
    """The applied ``u`` for command ``v`` at time ``t`` under ``faults`` (numbers)."""
    s = FaultSchedule(tuple(faults), q)
    ts, vs, ps = ca.SX.sym("t"), ca.SX.sym("v", q), ca.SX.sym("p", s.n_params)
    fn = ca.Function("u", [ts, vs, ps], [s.actuator_outputs(ts, vs, ps)])
    return np.asarray(fn(t, np.asarray(v, dtype=float), s.parameters(t))).ravel()


def case2(faults: list[dict[str, Any]], t_final: float, **simulation: Any) -> Scenario:
    """``paper-case2-v1`` with ``faults`` (file tables, actuators 1..q) and a short horizon."""
    d = scenario_to_dict(get_builtin("paper-case2-v1"))
    d["faults"] = faults
    d["simulation"] |= {"t_final": t_final, **simulation}
    return scenario_from_dict(d, source="<test>")


def at(result: Any, name: str, t: float) -> np.ndarray:
    """A logged signal at the output time nearest ``t``."""
    i = int(np.argmin(np.abs(result.t - t)))
    return np.asarray(result[name])[i]
