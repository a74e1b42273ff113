"""Gallery: built-in scenarios of the plant class beyond the paper's example.

Each is documented with its source and the tracking bound its test checks.
"""

from __future__ import annotations

from ..blocks.rbf import RBFNetwork
from ..controllers.arftc import ARFTC, ARFTCParameters
from ..faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from ..plant import Plant
from ..reference import Sinusoid
from ..simulate.integrate import SimulationOptions
from .scenario import Scenario

__all__ = ["GALLERY", "negative_gain_sequence", "redundant_actuators", "third_order"]


def _redundant_plant(sign: float, name: str) -> Plant:
    # Third-order actuator-plus-load model in output-feedback form (n = 3, m = 1, rho = 2): the
    # structure of the electro-hydraulic / DC-motor servo models of the paper's refs. [13]-[15]
    # (position y, a velocity-like x2, a pressure/current-like x3 driven by three redundant
    # actuators with a zero from the load dynamics), with illustrative, not calibrated, numbers.
    return Plant(
        n=3,
        rho=2,
        q=3,
        b=[[sign * 2.0, sign * 1.5, sign * 1.0], [sign * 1.0, sign * 0.8, sign * 0.5]],
        f=["0.5*sin(y) - 0.2*y", "0.3*y^2/(1 + y^2)", "-0.5*y*cos(y)"],
        F=[[0, 0, 0], [0, "-0.2", 0], [0, "0.1*sin(y)", "-0.3"]],
        beta=["1 + 0.2*sin(y)^2"] * 3,
        name=name,
    )


def _faults() -> FaultSchedule:
    return FaultSchedule(
        (LossOfEffectiveness(1, 10.0, 0.4), StuckActuator(0, 20.0, 0.5, (0.5,), ("sin(t)",))), 3
    )


def _controller(plant: Plant) -> ARFTC:
    prm = ARFTCParameters(c=(2.0, 2.0), d=0.5, delta=0.5, gamma_W=0.5, gamma_mu=10.0, gamma_nu=10.0)
    return ARFTC(plant.known, [RBFNetwork.grid(-3, 3, 9, 1.0)] * 3, prm, stuck_basis=("sin(t)",))


def _servo_scenario(sign: float, sid: str, name: str, description: str, bound: float) -> Scenario:
    plant = _redundant_plant(sign, name)
    return Scenario(
        id=sid,
        plant=plant,
        controller=_controller(plant),
        reference=Sinusoid(0.5, 0.5),
        faults=_faults(),
        x0=(0.2, 0.0, 0.0),
        options=SimulationOptions(t_final=40.0, dt=0.01),
        description=description,
        extra={"bound": {"t_from": 5.0, "max_abs_z1": bound}},
    )


def redundant_actuators() -> Scenario:
    """n = 3, rho = 2 (m = 1, minimum phase: every B_k(s) = b_1 s + b_0 Hurwitz), F(y) != 0,
    q = 3 redundant actuators: actuator 2 loses 60% effectiveness at 10 s, actuator 1 sticks at
    0.5 + 0.5 sin t at 20 s. Bound: max |z1| <= 0.01 for t >= 5 s (measured 0.0014)."""
    return _servo_scenario(
        1.0,
        "gallery-redundant-q3-v1",
        "redundant-actuators",
        "Gallery: n=3, rho=2 servo with 3 redundant actuators, LOE then stuck",
        0.01,
    )


def negative_gain_sequence() -> Scenario:
    """The same servo with every gain NEGATED (control direction unknown to the controller,
    identical constants, k(0) = pi on the wrong side): the Nussbaum gain sweeps in the first
    seconds, then actuator 2 loses effectiveness (10 s) and actuator 1 sticks (20 s). Bound:
    max |z1| <= 0.3 for t >= 5 s (measured 0.11, after the stuck failure)."""
    return _servo_scenario(
        -1.0,
        "gallery-negative-gain-v1",
        "negative-gain",
        "Gallery: negative control gains, LOE then stuck, Nussbaum sweep",
        0.3,
    )


def third_order() -> Scenario:
    """n = rho = 3 (m = 0), q = 2: a chain of three integrators with output nonlinearities and a
    known F(y) (the output-feedback form of Krstic, Kanellakopoulos and Kokotovic's examples,
    illustrative numbers). Actuator 1 loses half its effectiveness at 8 s, actuator 2 sticks at
    0.5 + 0.5 sin t at 14 s. rho = 3 backstepping is high-gain (d alpha_2/dy ~ 1e2), so the
    constants are gentler (k(0) = 2, Gamma_mu = 3, d_3 = 1 turns the fastest mode real) and the
    integrator is BDF at rtol 1e-8 (tests/test_generality.py explains the stiffness). Bound:
    max |z1| <= 0.2 for t >= 5 s (measured 0.076, after the stuck failure)."""
    plant = Plant(
        n=3,
        rho=3,
        q=2,
        b=[[1.0, 0.5]],
        f=["0.5*sin(y)", "0.3*y*cos(y)", "-0.2*y^3/(1 + y^2)"],
        F=[[0, 0, 0], [0, "0.2*sin(y)", 0], [0, "0.3*cos(y)", "-0.5"]],
        beta=["1 + 0.3*sin(y)^2"] * 2,
        name="third-order",
    )
    prm = ARFTCParameters(
        c=0.5,
        d=(0.01, 0.01, 1.0),
        delta=5.0,
        gamma_W=0.5,
        gamma_mu=3.0,
        gamma_nu=3.0,
        k0=2.0,
        q=(3.0, 4.0, 2.0),
    )
    ctrl = ARFTC(plant.known, [RBFNetwork.grid(-3, 3, 9, 1.0)] * 3, prm, stuck_basis=("sin(t)",))
    faults = FaultSchedule(
        (LossOfEffectiveness(0, 8.0, 0.5), StuckActuator(1, 14.0, 0.5, (0.5,), ("sin(t)",))), 2
    )
    return Scenario(
        id="gallery-third-order-v1",
        plant=plant,
        controller=ctrl,
        reference=Sinusoid(0.5, 0.5),
        faults=faults,
        x0=(0.0, 0.0, 0.0),
        options=SimulationOptions(t_final=30.0, dt=0.01, multistep="bdf", rtol=1e-8, atol=1e-10),
        description="Gallery: third-order plant, rho = 3, LOE then stuck",
        extra={"bound": {"t_from": 5.0, "max_abs_z1": 0.2}},
    )


GALLERY = {
    "gallery-third-order-v1": third_order,
    "gallery-redundant-q3-v1": redundant_actuators,
    "gallery-negative-gain-v1": negative_gain_sequence,
}
