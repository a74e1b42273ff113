"""Tests of arftc.faults, eqs. (2)-(4) and (10).

The main schedule (q = 3): actuator 1 loses effectiveness (eta = 0.4) at t = 10
and actuator 0 sticks at ``ubar + dbar_1 sin t + dbar_2 cos(2t)`` from t = 30.
Expected outputs are written by hand: ``u_k = eta_k v_k`` for healthy / LOE
actuators and ``u_k = ubar + sum_l dbar_l f_l(t)`` for a stuck one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.faults import (
    ActuatorFault,
    FaultSchedule,
    Healthy,
    LossOfEffectiveness,
    StuckActuator,
)

ETA = 0.4
UBAR = 6.0
DBAR = (2.0, -0.5)
SIGNALS = ("sin(t)", "cos(2*t)")


def loe() -> LossOfEffectiveness:
    return LossOfEffectiveness(actuator=1, onset=10.0, eta=ETA, eta_min=0.2)


def stuck() -> StuckActuator:
    return StuckActuator(actuator=0, onset=30.0, value=UBAR, amplitudes=DBAR, signals=SIGNALS)


@pytest.fixture
def schedule() -> FaultSchedule:
    # deliberately given out of onset order
    return FaultSchedule((stuck(), loe()), 3)


def outputs_fn(schedule: FaultSchedule) -> ca.Function:
    t = ca.SX.sym("t")
    v = ca.SX.sym("v", schedule.q)
    p = ca.SX.sym("p", schedule.n_params)
    return ca.Function("u", [t, v, p], [schedule.actuator_outputs(t, v, p)])


def hand_outputs(t: float, v: np.ndarray) -> np.ndarray:
    u = np.array(v, dtype=float)
    if t >= 10.0:
        u[1] = ETA * v[1]
    if t >= 30.0:
        u[0] = UBAR + DBAR[0] * np.sin(t) + DBAR[1] * np.cos(2 * t)
    return u


# ---------------------------------------------------------------------------
# schedule queries
# ---------------------------------------------------------------------------


def test_faults_sorted_by_onset(schedule):
    assert [f.onset for f in schedule.faults] == [10.0, 30.0]
    assert [f for f in schedule.faults if isinstance(f, StuckActuator)] == [stuck()]


def test_breakpoints(schedule):
    assert schedule.breakpoints(60.0) == [10.0, 30.0]
    assert schedule.breakpoints(30.0) == [10.0]  # strictly inside (t0, t_final)
    assert schedule.breakpoints(20.0) == [10.0]
    assert schedule.breakpoints(60.0, t0=10.0) == [30.0]
    assert schedule.breakpoints(5.0) == []


def test_active(schedule):
    assert schedule.active(0.0) == {}
    assert schedule.active(9.999) == {}
    assert schedule.active(10.0) == {1: loe()}
    assert schedule.active(29.0) == {1: loe()}
    assert schedule.active(30.0) == {0: stuck(), 1: loe()}
    assert schedule.active(100.0) == {0: stuck(), 1: loe()}


def test_mode_flags(schedule):
    np.testing.assert_array_equal(schedule.mode_flags(0.0), [0, 0, 0])
    np.testing.assert_array_equal(schedule.mode_flags(10.0), [0, 1, 0])
    np.testing.assert_array_equal(schedule.mode_flags(25.0), [0, 1, 0])
    np.testing.assert_array_equal(schedule.mode_flags(30.0), [2, 1, 0])
    np.testing.assert_array_equal(schedule.mode_flags(59.0), [2, 1, 0])


def test_parameters(schedule):
    # layout: per fault in onset order (active, *values): LOE (eta), stuck (ubar, dbar_1, dbar_2)
    assert schedule.n_params == 2 + 4
    np.testing.assert_array_equal(schedule.parameters(0.0), [0, ETA, 0, UBAR, *DBAR])
    np.testing.assert_array_equal(schedule.parameters(10.0), [1, ETA, 0, UBAR, *DBAR])
    np.testing.assert_array_equal(schedule.parameters(30.0), [1, ETA, 1, UBAR, *DBAR])
    np.testing.assert_array_equal(schedule.parameters(45.0), [1, ETA, 1, UBAR, *DBAR])


def test_no_faults():
    s = FaultSchedule((), 2)
    assert s.breakpoints(60.0) == []
    assert s.active(10.0) == {}
    assert s.n_params == 0
    assert s.parameters(5.0).shape == (0,)
    np.testing.assert_array_equal(s.mode_flags(5.0), [0.0, 0.0])


def test_latest_onset_wins_and_repair():
    faults = (
        LossOfEffectiveness(actuator=0, onset=5.0, eta=0.5),
        StuckActuator(actuator=0, onset=15.0, value=-1.0),
        Healthy(actuator=0, onset=25.0),
    )
    s = FaultSchedule(faults, 2)
    np.testing.assert_array_equal(s.mode_flags(6.0), [1, 0])
    np.testing.assert_array_equal(s.mode_flags(16.0), [2, 0])
    np.testing.assert_array_equal(s.mode_flags(26.0), [0, 0])
    assert s.active(26.0) == {}
    # layout (active, eta), (active, ubar), (active,): at most one block on per actuator;
    # after the repair no block is on (healthy: u = v)
    np.testing.assert_array_equal(s.parameters(16.0), [0.0, 0.5, 1.0, -1.0, 0.0])
    np.testing.assert_array_equal(s.parameters(26.0), [0.0, 0.5, 0.0, -1.0, 0.0])
    np.testing.assert_array_equal(s.parameters(6.0), [1.0, 0.5, 0.0, -1.0, 0.0])


# ---------------------------------------------------------------------------
# actuator outputs, eq. (10)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("t", [0.0, 5.0, 10.0, 17.3, 29.99, 30.0, 33.1, 58.7])
def test_actuator_outputs_match_hand_formula(schedule, t):
    fn = outputs_fn(schedule)
    rng = np.random.default_rng(int(t * 100))
    for _ in range(5):
        v = rng.uniform(-10, 10, size=3)
        got = np.array(fn(t, v, schedule.parameters(t))).ravel()
        np.testing.assert_allclose(got, hand_outputs(t, v), rtol=1e-13, atol=1e-13)


def test_stuck_output_ignores_command(schedule):
    fn = outputs_fn(schedule)
    t = 40.0
    p = schedule.parameters(t)
    u_a = np.array(fn(t, [100.0, 1.0, 1.0], p)).ravel()
    u_b = np.array(fn(t, [-100.0, 1.0, 1.0], p)).ravel()
    assert u_a[0] == u_b[0] == pytest.approx(UBAR + 2.0 * np.sin(t) - 0.5 * np.cos(2 * t))


def test_paper_stuck_fault_output():
    """Eq. (65): u1 = 6 + 2 * 0.5 sin t from t = 30 s, u2 healthy."""
    s = FaultSchedule(
        (
            StuckActuator(
                actuator=0, onset=30.0, value=6.0, amplitudes=(2.0,), signals=("0.5*sin(t)",)
            ),
        ),
        2,
    )
    fn = outputs_fn(s)
    for t in (0.0, 29.0, 30.0, 42.5):
        v = np.array([3.0, -2.0])
        got = np.array(fn(t, v, s.parameters(t))).ravel()
        expected = [6.0 + np.sin(t), -2.0] if t >= 30 else [3.0, -2.0]
        np.testing.assert_allclose(got, expected, rtol=1e-14)


def test_stuck_without_signals_is_constant():
    s = FaultSchedule((StuckActuator(actuator=1, onset=0.0, value=-3.5),), 2)
    assert s.n_params == 2  # (active, ubar)
    fn = outputs_fn(s)
    got = np.array(fn(7.0, [1.5, 9.0], s.parameters(7.0))).ravel()
    np.testing.assert_allclose(got, [1.5, -3.5], rtol=0, atol=0)


def test_stuck_basis_values():
    f = stuck()
    t = ca.SX.sym("t")
    fn = ca.Function("basis", [t], [f.basis(t)])
    for tv in (0.0, 1.3, 7.0):
        np.testing.assert_allclose(
            np.array(fn(tv)).ravel(), [np.sin(tv), np.cos(2 * tv)], rtol=1e-14, atol=1e-15
        )


def test_outputs_through_loe_stuck_repair_sequence():
    faults = (
        LossOfEffectiveness(actuator=0, onset=5.0, eta=0.5),
        StuckActuator(actuator=0, onset=15.0, value=-1.0, amplitudes=(0.3,), signals=("t",)),
        Healthy(actuator=0, onset=25.0),
    )
    s = FaultSchedule(faults, 2)
    fn = outputs_fn(s)
    v = np.array([4.0, -3.0])
    for t, expected in [
        (1.0, [4.0, -3.0]),
        (6.0, [0.5 * 4.0, -3.0]),
        (16.0, [-1.0 + 0.3 * 16.0, -3.0]),
        (26.0, [4.0, -3.0]),
    ]:
        got = np.array(fn(t, v, s.parameters(t))).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-14)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("eta", "eta_min"), [(1.5, 0.0), (-0.1, 0.0), (0.1, 0.2), (0.0, 0.0)])
def test_eta_outside_range(eta, eta_min):
    with pytest.raises(ConfigError) as exc:
        LossOfEffectiveness(actuator=0, onset=1.0, eta=eta, eta_min=eta_min)
    assert exc.value.field == "fault.eta"


def test_eta_at_bounds_accepted():
    assert LossOfEffectiveness(actuator=0, onset=1.0, eta=0.2, eta_min=0.2).eta == 0.2
    assert LossOfEffectiveness(actuator=0, onset=1.0, eta=1.0, eta_min=0.2).eta == 1.0


@pytest.mark.parametrize("eta_min", [-0.1, 1.1])
def test_eta_min_outside_unit_interval(eta_min):
    with pytest.raises(ConfigError) as exc:
        LossOfEffectiveness(actuator=0, onset=1.0, eta=1.0, eta_min=eta_min)
    assert exc.value.field == "fault.eta_min"


@pytest.mark.parametrize("actuator", [3, 7])
def test_fault_on_nonexistent_actuator(actuator):
    with pytest.raises(ConfigError) as exc:
        FaultSchedule((loe(), LossOfEffectiveness(actuator=actuator, onset=5.0, eta=0.5)), 3)
    assert exc.value.field == "faults[1].actuator"


@pytest.mark.parametrize("actuator", [-1, 1.0, True])
def test_bad_actuator_index(actuator):
    with pytest.raises(ConfigError) as exc:
        Healthy(actuator=actuator, onset=0.0)
    assert exc.value.field == "fault.actuator"


def test_not_a_fault():
    with pytest.raises(ConfigError) as exc:
        FaultSchedule((loe(), "stuck"), 3)
    assert exc.value.field == "faults[1]"


def test_too_many_stuck_actuators():
    """Assumption 1: at most q - 1 actuators stuck at any time."""
    faults = (
        StuckActuator(actuator=0, onset=10.0, value=1.0),
        StuckActuator(actuator=1, onset=20.0, value=2.0),
        StuckActuator(actuator=2, onset=30.0, value=3.0),
    )
    with pytest.raises(ConfigError) as exc:
        FaultSchedule(faults, 3)
    assert exc.value.field == "faults"
    assert "Assumption 1" in exc.value.reason
    # two of three stuck is allowed
    assert len(FaultSchedule(faults[:2], 3).faults) == 2


def test_all_stuck_at_time_zero():
    faults = (
        StuckActuator(actuator=0, onset=0.0, value=1.0),
        StuckActuator(actuator=1, onset=0.0, value=2.0),
    )
    with pytest.raises(ConfigError) as exc:
        FaultSchedule(faults, 2)
    assert exc.value.field == "faults"


def test_stuck_then_repaired_does_not_count():
    faults = (
        StuckActuator(actuator=0, onset=10.0, value=1.0),
        Healthy(actuator=0, onset=20.0),
        StuckActuator(actuator=1, onset=30.0, value=2.0),
    )
    s = FaultSchedule(faults, 2)
    np.testing.assert_array_equal(s.mode_flags(35.0), [0, 2])


def test_duplicate_onset_on_one_actuator():
    faults = (
        LossOfEffectiveness(actuator=1, onset=10.0, eta=0.5),
        stuck(),  # (the schedule sorts by onset: the key paths are the order given)
        StuckActuator(actuator=1, onset=10.0, value=1.0),
    )
    with pytest.raises(ConfigError) as exc:
        FaultSchedule(faults, 3)
    # both named, the actuator numbered as files do
    assert exc.value.field == "faults[2]"
    assert exc.value.reason.startswith("same actuator (u_2) and onset (10 s) as faults[0]")


def test_same_onset_on_different_actuators_is_fine():
    faults = (
        LossOfEffectiveness(actuator=0, onset=10.0, eta=0.5),
        LossOfEffectiveness(actuator=1, onset=10.0, eta=0.7),
    )
    s = FaultSchedule(faults, 3)
    assert s.breakpoints(60.0) == [10.0]
    np.testing.assert_array_equal(s.parameters(10.0), [1.0, 0.5, 1.0, 0.7])


@pytest.mark.parametrize("onset", [-1.0, -1e-9, np.inf, np.nan])
def test_bad_onset(onset):
    with pytest.raises(ConfigError) as exc:
        LossOfEffectiveness(actuator=0, onset=onset, eta=0.5)
    assert exc.value.field == "fault.onset"


def test_stuck_amplitude_signal_mismatch():
    with pytest.raises(ConfigError) as exc:
        StuckActuator(actuator=0, onset=1.0, value=1.0, amplitudes=(1.0, 2.0), signals=("sin(t)",))
    assert exc.value.field == "fault.amplitudes"


def test_stuck_bad_signal_expression():
    with pytest.raises(ConfigError) as exc:
        StuckActuator(actuator=0, onset=1.0, amplitudes=(1.0,), signals=("sin(y)",))
    assert exc.value.field.startswith("fault.signals")


def test_stuck_non_finite_value():
    with pytest.raises(ConfigError) as exc:
        StuckActuator(actuator=0, onset=1.0, value=np.inf)
    assert exc.value.field == "fault.value"


def test_base_class_is_shared():
    assert all(isinstance(f, ActuatorFault) for f in (loe(), stuck(), Healthy(0, 0.0)))


# ---------------------------------------------------------------------------
# the fault protocol and registry
# ---------------------------------------------------------------------------


def test_registry_holds_every_type_once_with_distinct_modes():
    from arftc.faults import FAULT_TYPES, ActuatorFault

    assert {"healthy", "loss_of_effectiveness", "stuck"} <= set(FAULT_TYPES)
    for kind, cls in FAULT_TYPES.items():
        assert issubclass(cls, ActuatorFault) and cls.kind == kind
    modes = [cls.mode for cls in FAULT_TYPES.values()]
    assert len(set(modes)) == len(modes)


def test_to_config_rebuilds_every_type():
    from arftc.faults import FAULT_TYPES

    examples = [Healthy(0, 3.0), loe(), stuck()]
    assert {type(f) for f in examples} <= set(FAULT_TYPES.values())
    for f in examples:
        cfg = f.to_config()
        cls = FAULT_TYPES[cfg.pop("type")]
        assert cls(**cfg) == f


def test_effects_give_the_true_theta_inputs(schedule):
    """gain enters kappa, offset mu, amplitudes nu (eq. 33)."""
    e = schedule.effects(45.0)
    assert (e[0].gain, e[0].offset, e[0].amplitudes) == (0.0, UBAR, DBAR)
    assert (e[1].gain, e[1].offset) == (ETA, 0.0) and e[2].gain == 1.0
    assert [x.removes_actuator for x in e] == [True, False, False]


# ---------------------------------------------------------------------------
# the class of the paper: outside_class, end times, time-varying effects
# ---------------------------------------------------------------------------


def test_breaking_assumption_1_needs_outside_class_and_is_reported():
    faults = (
        StuckActuator(actuator=0, onset=10.0, value=1.0),
        StuckActuator(actuator=1, onset=20.0, value=2.0),
    )
    with pytest.raises(ConfigError) as exc:
        FaultSchedule(faults, 2)
    assert "outside_class = true on one of faults[0], faults[1]" in exc.value.reason
    marked = (faults[0], StuckActuator(actuator=1, onset=20.0, value=2.0, outside_class=True))
    s = FaultSchedule(marked, 2)
    assert s.outside_class == (
        "2 actuators lost at t = 20 (faults[0], faults[1]) but at most q - 1 = 1 may be "
        "(Assumption 1)",
    )
    assert FaultSchedule(faults[:1], 2).outside_class == ()


def test_outside_class_must_be_a_boolean():
    with pytest.raises(ConfigError) as exc:
        StuckActuator(actuator=0, onset=1.0, value=1.0, outside_class="yes")
    assert exc.value.field == "fault.outside_class"


class _Pulse(ActuatorFault):
    """Test-only (unregistered): u = 0 on [onset, onset + 2), then out of force."""

    kind = "_pulse"
    mode = 99

    def output(self, t, v, p):
        return 0.0 * v

    def effect(self):
        from arftc.faults import ActuatorEffect

        return ActuatorEffect(gain=0.0)

    def end_time(self):
        return self.onset + 2.0


def test_a_fault_with_an_end_time_hands_back_to_the_one_it_covered():
    pulse = dataclass(frozen=True)(_Pulse)(actuator=1, onset=12.0)
    s = FaultSchedule((loe(), pulse), 3)
    assert s.breakpoints(100.0) == [10.0, 12.0, 14.0] and s.change_times() == [10.0, 12.0, 14.0]
    assert s.active(13.0)[1] is pulse and s.active(14.0)[1] is s.faults[0]  # LOE is back
    np.testing.assert_array_equal(s.parameters(13.0), [0.0, ETA, 1.0])
    np.testing.assert_array_equal(s.parameters(14.0), [1.0, ETA, 0.0])
    assert [e.gain for e in s.effects(13.0)] == [1.0, 0.0, 1.0]


def test_stuck_signals_outside_the_controllers_basis_leave_the_paper_class():
    """Eq. (3): the stuck signals are known shapes f_l(t). A signal the controller's
    stuck_basis does not span is refused unless the fault is marked outside_class; then the
    run's meta says the theorem does not cover it. A basis that spans it (a multiple) is in."""
    from arftc.config import ScenarioError, load_scenario

    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-case2-v1", {"controller.stuck_basis": ["cos(t)"]})
    assert [p for p, _ in info.value.problems] == ["faults[0].signals"]
    assert "0.5*sin(t) is not in the span of controller.stuck_basis (cos(t))" in str(info.value)
    sc = load_scenario(
        "paper-case2-v1",
        {"controller.stuck_basis": ["cos(t)"], "faults[0].outside_class": True},
    )
    assert [r.split(":")[0] for r in sc.loop.outside_class] == ["faults[0] (stuck)"]
    r = sc.run(options={"t_final": 0.5})
    assert r.meta["outside_class"] == list(sc.loop.outside_class)
    spanned = load_scenario("paper-case2-v1", {"controller.stuck_basis": ["2*sin(t)", "cos(t)"]})
    assert spanned.loop.outside_class == ()


def test_a_fault_type_whose_output_is_not_one_value_is_refused_by_name():
    """A fault type (not registered: the schedule needs none) whose ``output`` gives a
    2-vector by mistake: it was stacked in as one more actuator (u with q + 1 entries, the
    second landing on actuator 2) and the run ended ok."""
    from arftc.faults import ActuatorEffect

    @dataclass(frozen=True)
    class TwoValued(ActuatorFault):
        kind: ClassVar[str] = "two_valued_test"
        mode: ClassVar[int] = 16

        def output(self, t, v, p):
            return ca.vertcat(10 * v, 100 + 0 * v)

        def effect(self):
            return ActuatorEffect()

    sched = FaultSchedule([LossOfEffectiveness(0, 0.5, 0.5), TwoValued(1, onset=1.0)], q=2)
    v, p = ca.SX.sym("v", 2), ca.SX.sym("p", sched.n_params)
    with pytest.raises(ConfigError, match=r"faults\[1\]: TwoValued.output must give one value"):
        sched.actuator_outputs(0.0, v, p)
    ok = FaultSchedule([LossOfEffectiveness(0, 0.5, 0.5)], q=2).actuator_outputs(0.0, v, p[:2])
    assert ok.shape == (2, 1)


def test_malformed_fault_types_are_refused_by_name():
    """A type without ``mode`` registered and failed in the schedule's logging
    (AttributeError); one reading ``p[0]`` without ``values()`` failed in a CasADi slice
    assertion; amplitudes that are no numbers gave numpy's error; a wrapped fault's bound
    was told in pydantic's words ("Input should be less than or equal to 1")."""
    from arftc.faults import ActuatorEffect, register_fault
    from arftc.faults.intermittent import Intermittent

    @dataclass(frozen=True)
    class NoMode(ActuatorFault):
        kind: ClassVar[str] = "no_mode_test"

        def output(self, t, v, p):
            return 0.5 * v

        def effect(self):
            return ActuatorEffect(gain=0.5)

    with pytest.raises(TypeError, match="NoMode needs a class attribute mode"):
        register_fault(NoMode)

    @dataclass(frozen=True)
    class SameMode(NoMode):
        kind: ClassVar[str] = "same_mode_test"
        mode: ClassVar[int] = 2

    with pytest.raises(TypeError, match="mode 2 is that of fault type 'stuck'"):
        register_fault(SameMode)

    @dataclass(frozen=True)
    class NoValues(NoMode):
        kind: ClassVar[str] = "no_values_test"
        mode: ClassVar[int] = 99

        def output(self, t, v, p):
            return p[0] * v

    sched = FaultSchedule([NoValues(0, onset=1.0)], q=2)
    with pytest.raises(ConfigError, match=r"faults\[0\]: NoValues.output failed on p, .* 0 values"):
        sched.actuator_outputs(0.0, ca.SX.sym("v", 2), ca.SX.sym("p", sched.n_params))
    with pytest.raises(ConfigError, match=r"fault.amplitudes: expected numbers, got \['a'\]"):
        StuckActuator(0, 1.0, 0.0, ["a"], ["sin(t)"])
    with pytest.raises(ConfigError, match=r"fault.fault.eta: must be <= 1, got 2"):
        Intermittent(0, 1.0, end=2.0, fault={"type": "loss_of_effectiveness", "eta": 2.0})
