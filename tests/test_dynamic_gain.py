"""Tests of arftc.blocks.dynamic_gain.DynamicGain, eq. (14).

Hand references:

* bounded: ``l' = l (kappa (1 - l) + gamma(y))``; with ``0 <= gamma <= G`` the set
  ``1 <= l <= 1 + G/kappa`` is invariant (``l' >= 0`` at ``l = 1`` and
  ``l' <= 0`` at ``l = 1 + G/kappa``);
* literal: ``l' = -kappa l + kappa + l gamma(y)``; along ``y = sin(0.5 t)`` with
  ``gamma = 16 y^2`` the mean of ``gamma - kappa`` is ``8 - 0.5 > 0`` so ``l`` grows
  exponentially (about ``exp(7.5 t)``);
* constant: ``l' = 0``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from arftc._validation import ConfigError
from arftc.blocks.dynamic_gain import DynamicGain

POINTS = [(1.0, 0.0), (1.0, 0.7), (2.5, -1.3), (7.0, 2.0), (33.0, 1.0), (1.2, -4.0)]


def derivative_fn(gain: DynamicGain) -> ca.Function:
    l = ca.SX.sym("l")
    y = ca.SX.sym("y")
    return ca.Function("ldot", [l, y], [gain.derivative(l, y)])


def test_defaults():
    g = DynamicGain()
    assert (g.law, g.kappa, g.gamma, g.l0) == ("bounded", 0.5, "y^2", 1.0)


@pytest.mark.parametrize(
    ("kappa", "gamma", "hand_gamma"),
    [
        (0.5, "y^2", lambda y: y**2),
        (2.0, "16*y^2", lambda y: 16 * y**2),
        (0.3, "1 + abs(y)", lambda y: 1 + abs(y)),
    ],
)
def test_bounded_law_formula(kappa, gamma, hand_gamma):
    fn = derivative_fn(DynamicGain("bounded", kappa, gamma))
    for l, y in POINTS:
        expected = l * (kappa * (1 - l) + hand_gamma(y))
        assert float(fn(l, y)) == pytest.approx(expected, rel=1e-13, abs=1e-13)


@pytest.mark.parametrize(
    ("kappa", "gamma", "hand_gamma"),
    [
        (0.5, "y^2", lambda y: y**2),
        (2.0, "16*y^2", lambda y: 16 * y**2),
    ],
)
def test_literal_law_formula(kappa, gamma, hand_gamma):
    fn = derivative_fn(DynamicGain("literal", kappa, gamma))
    for l, y in POINTS:
        expected = -kappa * l + kappa + l * hand_gamma(y)
        assert float(fn(l, y)) == pytest.approx(expected, rel=1e-13, abs=1e-13)


def test_constant_law_is_zero():
    fn = derivative_fn(DynamicGain("constant", 0.5, "16*y^2"))
    for l, y in POINTS:
        assert float(fn(l, y)) == 0.0


def test_callable_and_numeric_gamma():
    fn = derivative_fn(DynamicGain("bounded", 1.5, lambda y: 2 * y**2 + 0.5))
    fn2 = derivative_fn(DynamicGain("bounded", 1.5, 3.0))
    for l, y in POINTS:
        assert float(fn(l, y)) == pytest.approx(l * (1.5 * (1 - l) + 2 * y**2 + 0.5), rel=1e-13)
        assert float(fn2(l, y)) == pytest.approx(l * (1.5 * (1 - l) + 3.0), rel=1e-13)


def test_gamma_of():
    g = DynamicGain("bounded", 0.5, "16*y^2")
    y = ca.SX.sym("y")
    fn = ca.Function("g", [y], [g.gamma_of(y)])
    for yv in (-2.0, 0.0, 0.3, 1.7):
        assert float(fn(yv)) == pytest.approx(16 * yv**2, rel=1e-14)


def test_equilibrium_of_bounded_law():
    kappa, gam = 0.5, 16 * 0.8**2
    fn = derivative_fn(DynamicGain("bounded", kappa, "16*y^2"))
    assert float(fn(1 + gam / kappa, 0.8)) == pytest.approx(0.0, abs=1e-12)
    assert float(fn(1 + gam / kappa + 0.1, 0.8)) < 0
    assert float(fn(1 + gam / kappa - 0.1, 0.8)) > 0


def test_both_laws_non_decreasing_at_l_equal_one():
    """l' >= 0 at l = 1 for any y (so l >= 1 is kept from l(0) >= 1)."""
    for law in ("bounded", "literal"):
        fn = derivative_fn(DynamicGain(law, 0.5, "16*y^2"))
        for y in np.linspace(-3, 3, 13):
            assert float(fn(1.0, y)) >= 0.0


# ---------------------------------------------------------------------------
# integration along y(t) = sin(0.5 t)
# ---------------------------------------------------------------------------


def integrate(law: str, t_end: float, **kw):
    kappa = 0.5
    fn = derivative_fn(DynamicGain(law, kappa, "16*y^2", 1.0))

    def rhs(t, l):
        return [float(fn(l[0], np.sin(0.5 * t)))]

    return solve_ivp(rhs, (0.0, t_end), [1.0], rtol=1e-9, atol=1e-12, max_step=0.05, **kw)


def test_bounded_law_stays_bounded_along_sinusoid():
    kappa = 0.5
    sol = integrate("bounded", 60.0)
    assert sol.success
    l = sol.y[0]
    assert np.all(l >= 1.0 - 1e-9)
    assert np.all(l <= 1.0 + 16.0 / kappa + 1e-9)
    # the gain does react: it rises well above 1 when |y| is large
    assert l.max() > 5.0

    # and agrees with an independent hand-written right-hand side
    def hand(t, lv):
        return [lv[0] * (kappa * (1 - lv[0]) + 16 * np.sin(0.5 * t) ** 2)]

    ref = solve_ivp(hand, (0.0, 60.0), [1.0], rtol=1e-10, atol=1e-12, t_eval=sol.t)
    np.testing.assert_allclose(l, ref.y[0], rtol=1e-6)


def test_literal_law_grows_without_bound():
    def big(t, l):
        return l[0] - 1e3

    big.terminal = True
    big.direction = 1
    sol = integrate("literal", 10.0, events=big)
    assert sol.status == 1, "l did not reach 1e3 within 10 s"
    assert sol.t_events[0][0] < 10.0
    assert sol.y[0][-1] >= 1e3 - 1e-6


def test_constant_law_stays_at_l0():
    sol = integrate("constant", 10.0)
    np.testing.assert_array_equal(sol.y[0], 1.0)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("l0", [0.99, 0.0, -1.0, np.nan, np.inf])
def test_rejects_l0_below_one(l0):
    with pytest.raises(ConfigError) as exc:
        DynamicGain("bounded", 0.5, "y^2", l0)
    assert exc.value.field == "dynamic_gain.l0"


@pytest.mark.parametrize("gamma", ["16*y", "y^3", "cos(y)", -1.0, lambda y: y - 5])
def test_rejects_gamma_negative_somewhere(gamma):
    with pytest.raises(ConfigError) as exc:
        DynamicGain("bounded", 0.5, gamma)
    assert exc.value.field == "dynamic_gain.gamma"


@pytest.mark.parametrize("gamma", ["1/y^2", "sqrt(y)", "sqrt(y^2 - 1)"])
def test_rejects_gamma_not_finite(gamma):
    with pytest.raises(ConfigError) as exc:
        DynamicGain("bounded", 0.5, gamma)
    assert exc.value.field == "dynamic_gain.gamma"


def test_rejects_gamma_unknown_variable():
    with pytest.raises(ConfigError) as exc:
        DynamicGain("bounded", 0.5, "t^2")
    assert exc.value.field.startswith("dynamic_gain.gamma")


@pytest.mark.parametrize("kappa", [0.0, -0.5, np.nan])
def test_rejects_bad_kappa(kappa):
    with pytest.raises(ConfigError) as exc:
        DynamicGain("bounded", kappa)
    assert exc.value.field == "dynamic_gain.kappa"


def test_rejects_unknown_law():
    with pytest.raises(ConfigError) as exc:
        DynamicGain("praly")
    assert exc.value.field == "dynamic_gain.law"


def test_to_config():
    cfg = DynamicGain("literal", 0.7, "16*y^2", 2.0).to_config()
    assert cfg == {"law": "literal", "kappa": 0.7, "gamma": "16*y^2", "l0": 2.0}


# ---------------------------------------------------------------------------
# added for mutation testing (docs/mutation-report.md)
# ---------------------------------------------------------------------------


def test_to_config_of_a_callable_gamma_names_the_callable():
    def gamma(y):
        return y**2

    cfg = DynamicGain(gamma=gamma).to_config()
    assert cfg["gamma"].startswith("<python callable") and "gamma" in cfg["gamma"]


@pytest.mark.parametrize("gamma", ["z*y", "y +"])
def test_a_bad_gamma_is_named_by_its_key_not_an_entry_of_it(gamma):
    """gamma is one expression (``dynamic_gain.gamma``), not a list (``...gamma[0]``)."""
    with pytest.raises(ConfigError) as exc:
        DynamicGain(gamma=gamma)
    assert exc.value.field == "dynamic_gain.gamma"
