"""The PID baseline: hand-computed steady states, anti-windup, runtime constants, validation."""

from __future__ import annotations

import numpy as np
import pytest

from arftc import ClosedLoop, Plant, SimulationOptions, Sinusoid, simulate
from arftc._validation import ConfigError
from arftc.controllers import PID, PIDParameters

# y'' + 3 y' + 2 y = b u: x1' = x2 - 3 y, x2' = -2 y + b u (poles -1, -2)
STEP = Sinusoid(amplitude=0.0, omega=0.5, offset=1.0)  # y_r = 1


def linear_plant(b: float = 1.0) -> Plant:
    return Plant(n=2, rho=2, q=1, b=[[b]], f=["-3*y", "-2*y"], name="linear")


def run(prm: PIDParameters, b: float = 1.0, t_final: float = 40.0):
    plant = linear_plant(b)
    loop = ClosedLoop(plant, PID(plant.known, prm), STEP)
    return simulate(loop, [0.0, 0.0], SimulationOptions(t_final=t_final, dt=0.01))


def test_integral_action_removes_the_error_and_the_integral_state_is_hand_computed():
    """At rest y = 1, e = 0, the derivative term 0, so u = I = 2 y / b = 2 (b = 1)."""
    r = run(PIDParameters(kp=5.0, ki=2.0, kd=1.0, t_filter=0.05, u_max=100.0))
    assert r.status.value == "ok"
    assert abs(r["y"][-1] - 1.0) < 1e-5
    assert abs(r["integral"][-1] - 2.0) < 1e-5
    assert abs(r["u"][-1] - 2.0) < 1e-5
    # and with b = 0.5 the integral settles at 2 y / b = 4
    r2 = run(PIDParameters(kp=5.0, ki=2.0, kd=1.0, t_filter=0.05, u_max=100.0), b=0.5, t_final=80.0)
    assert abs(r2["integral"][-1] - 4.0) < 1e-5


def test_the_known_sign_flips_the_law():
    """b -> -b with sign = -1 gives the same output."""
    prm = PIDParameters(kp=5.0, ki=2.0, kd=1.0)
    a = run(prm, t_final=10.0)
    m = run(PIDParameters(kp=5.0, ki=2.0, kd=1.0, sign=-1), b=-1.0, t_final=10.0)
    np.testing.assert_allclose(m["y"], a["y"], atol=1e-6)
    # the wrong sign on -b is unstable
    w = run(prm, b=-1.0, t_final=10.0)
    assert w.status.value != "ok" or np.max(np.abs(w["y"])) > 10.0


def test_back_calculation_bounds_the_integral_when_saturated():
    """u_max = 1 cannot hold y = 1 (needs u = 2): y -> u_max / 2 = 0.5, e -> 0.5, and the
    integral term settles where I' = ki e + (u_max - kp e - I) / t_track = 0:
    I = u_max - kp e + ki t_track e = 1 - 2.5 + 0.5 = -1."""
    prm = PIDParameters(kp=5.0, ki=2.0, kd=1.0, u_max=1.0, t_track=0.5)
    r = run(prm)
    assert abs(r["y"][-1] - 0.5) < 1e-5
    assert abs(r["u"][-1] - 1.0) < 1e-9  # the output limit holds
    assert np.max(np.abs(r["u"])) <= 1.0 + 1e-9
    assert abs(r["integral"][-1] - (-1.0)) < 1e-4
    # without anti-windup (t_track huge) the integral winds up: about ki * e * t
    w = run(PIDParameters(kp=5.0, ki=2.0, kd=1.0, u_max=1.0, t_track=1e9))
    assert w["integral"][-1] > 0.9 * 2.0 * 0.5 * 40.0


def test_the_derivative_is_filtered_and_the_law_is_as_written():
    """At one sample: D = kd (e - w)/t_filter, v = kp e + I + D, u* = sign sat(v)."""
    plant = linear_plant()
    prm = PIDParameters(kp=3.0, ki=0.7, kd=2.0, t_filter=0.2, u_max=4.0, t_track=0.3)
    ctrl = PID(plant.known, prm)
    yr = np.array([1.0, 0.0, 0.0])
    s = np.array([0.4, 0.1])  # I, w
    ds, v = ctrl.derivative(0.0, 0.5, s, yr)
    e = 0.5
    d = (e - 0.1) / 0.2
    u = 3.0 * e + 0.4 + 2.0 * d
    np.testing.assert_allclose(v, [min(u, 4.0)], rtol=1e-14)
    np.testing.assert_allclose(ds, [0.7 * e + (min(u, 4.0) - u) / 0.3, d], rtol=1e-14)
    # unsaturated: no back-calculation; negative limit side
    ds2, v2 = ctrl.derivative(0.0, 1.8, np.array([0.0, -0.8]), yr)
    e2 = -0.8
    np.testing.assert_allclose(v2, [max(3.0 * e2 + 0.0, -4.0)], rtol=1e-14)
    np.testing.assert_allclose(ds2, [0.7 * e2, 0.0], atol=1e-14)
    s0 = ctrl.init(0.0, 0.25, yr)
    np.testing.assert_array_equal(s0, [0.0, 0.75])


def test_commands_divide_by_beta():
    plant = Plant(n=2, rho=2, q=2, b=[[1.0, 0.5]], f=[0, 0], beta=["1 + y^2", "2"])
    ctrl = PID(plant.known, PIDParameters(kp=1.0, ki=0.0, kd=0.0))
    _, v = ctrl.derivative(0.0, 0.5, np.array([0.0, 0.5]), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(v, [0.5 / 1.25, 0.5 / 2.0], rtol=1e-14)


def test_constants_are_runtime_parameters():
    plant = linear_plant()
    a = ClosedLoop(plant, PID(plant.known, PIDParameters()), STEP)
    b = ClosedLoop(plant, PID(plant.known, PIDParameters(kp=1.0, ki=3.0, kd=0.5, u_max=7.0)), STEP)
    assert a.structure_key == b.structure_key
    names = PID(plant.known, PIDParameters()).expressions().param_names
    assert names == tuple(
        f"controller.{k}" for k in ("kp", "ki", "kd", "t_filter", "u_max", "t_track", "sign")
    )


@pytest.mark.parametrize(
    ("key", "value"),
    [("kp", -1.0), ("ki", float("nan")), ("t_filter", 0.0), ("u_max", -2.0), ("t_track", 0.0),
     ("sign", 0), ("kd", True)],
)  # fmt: skip
def test_bad_constants_are_refused_by_key_path(key, value):
    with pytest.raises(ConfigError, match=f"controller.{key}"):
        PIDParameters(**{key: value})


TERMS = ("u.p", "u.i", "u.d", "u.sign", "integral.e", "integral.windup")


@pytest.mark.parametrize("term", TERMS)
def test_every_named_term_enters_the_law(term):
    """Removing any one named term (Controller._term) changes (s', v) at a saturated sample."""

    class Without(PID):
        def _term(self, name, value):
            return 0 * value if name == term else value

    plant = linear_plant()
    prm = PIDParameters(kp=3.0, ki=0.7, kd=2.0, t_filter=0.2, u_max=2.0, t_track=0.3)
    args = (0.0, 0.5, np.array([0.4, 0.1]), np.array([1.0, 0.0, 0.0]))
    full = np.concatenate(PID(plant.known, prm).derivative(*args))
    cut = np.concatenate(Without(plant.known, prm).derivative(*args))
    assert np.max(np.abs(full - cut)) > 1e-3


def test_to_config_lists_every_field():
    from dataclasses import asdict

    prm = PIDParameters(kp=3.0, ki=0.7, kd=2.0, t_filter=0.2, u_max=2.0, t_track=0.3, sign=-1)
    cfg = PID(linear_plant().known, prm).to_config()
    assert cfg == {"type": "PID", **asdict(prm)}
    assert PIDParameters(**{k: v for k, v in cfg.items() if k != "type"}) == prm


def test_named_coefficients_of_beta_are_runtime_parameters():
    """beta's coefficient g ([parameters]) is `controller.known.g`: same structure, new value."""
    plants = [
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=[0, 0], beta=["1 + g*y^2"], parameters={"g": g})
        for g in (1.0, 3.0)
    ]
    ctrls = [PID(p.known, PIDParameters(kp=1.0, ki=0.0, kd=0.0)) for p in plants]
    assert "controller.known.g" in ctrls[0].expressions().param_names
    keys = {ClosedLoop(p, c, STEP).structure_key for p, c in zip(plants, ctrls, strict=True)}
    assert len(keys) == 1
    v = [c.derivative(0.0, 0.5, np.array([0.0, 0.5]), np.array([1.0, 0.0, 0.0]))[1] for c in ctrls]
    np.testing.assert_allclose(np.concatenate(v), [0.5 / 1.25, 0.5 / 1.75], rtol=1e-14)


def test_output_feedback_refuses_a_wrong_model_or_parameter_type():
    """The shared output-feedback base (controllers/output_feedback.py): PID and SMC take the
    plant's known model and their own parameter type, nothing else."""
    from arftc.controllers import SMC, SMCParameters

    known = linear_plant().known
    for cls, own, other in (
        (PID, PIDParameters(), SMCParameters()),
        (SMC, SMCParameters(), PIDParameters()),
    ):
        ctrl = cls(known, own)
        assert (ctrl.rho, ctrl.q) == (known.rho, known.q)
        with pytest.raises(ConfigError, match=r"^controller\.model: must be a KnownModel"):
            cls(linear_plant(), own)
        with pytest.raises(
            ConfigError, match=rf"^controller: params must be {type(own).__name__}$"
        ):
            cls(known, other)
