"""Tests of arftc.blocks.nussbaum.Nussbaum against formulas and quadrature.

The Nussbaum property (eq. 5) is checked numerically: the running mean
``m(s) = (1/s) int_0^s N(k) dk`` is computed here by the trapezoidal rule on a
fine grid and its successive local extrema must alternate in sign and grow in
magnitude. For ``k^2 cos k`` the running mean is ``s sin s + 2 cos s - 2 sin s / s``
(amplitude ~ s), so the extrema pass +-100 only for s beyond ~ 100; the k2 kinds
are therefore scanned on [0, 120] (and, for the growth pattern only, on [0, 60]).
``exp(k^2/2) cos(pi k/2)`` grows so fast that [0, 8] is enough.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, quad

from arftc._validation import ConfigError
from arftc.blocks.nussbaum import Nussbaum

K_POINTS = (-7.3, -2.0, -0.4, 0.0, 0.3, 1.0, math.pi / 2, 2.5, 5.0, 11.7)

FORMULAS = {
    "k2cos": lambda k: k**2 * math.cos(k),
    "k2sin": lambda k: k**2 * math.sin(k),
    "exp_cos": lambda k: math.exp(k**2 / 2) * math.cos(math.pi * k / 2),
}

CLOSED_FORM = {
    # int_0^k s^2 cos s ds and int_0^k s^2 sin s ds, by parts
    "k2cos": lambda k: k**2 * math.sin(k) + 2 * k * math.cos(k) - 2 * math.sin(k),
    "k2sin": lambda k: -(k**2) * math.cos(k) + 2 * k * math.sin(k) + 2 * math.cos(k) - 2,
}


def test_default_kind_is_paper_choice():
    assert Nussbaum().kind == "k2cos"


@pytest.mark.parametrize("kind", Nussbaum.KINDS)
@pytest.mark.parametrize("k", K_POINTS)
def test_values_match_formula(kind, k):
    expected = FORMULAS[kind](k)
    assert Nussbaum(kind)(k) == pytest.approx(expected, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("kind", Nussbaum.KINDS)
def test_values_vectorised(kind):
    ks = np.array(K_POINTS)
    out = Nussbaum(kind)(ks)
    assert out.shape == ks.shape
    np.testing.assert_allclose(out, [FORMULAS[kind](k) for k in ks], rtol=1e-12, atol=1e-14)


def test_specific_values():
    assert Nussbaum("k2cos")(math.pi) == pytest.approx(-(math.pi**2), rel=1e-14)
    assert Nussbaum("k2sin")(math.pi / 2) == pytest.approx(math.pi**2 / 4, rel=1e-14)
    assert Nussbaum("exp_cos")(0.0) == pytest.approx(1.0, rel=1e-15)
    assert Nussbaum("exp_cos")(2.0) == pytest.approx(-math.exp(2.0), rel=1e-14)
    assert Nussbaum("exp_cos")(1.0) == pytest.approx(0.0, abs=1e-15)


def test_symmetry():
    ks = np.linspace(0.1, 9.0, 37)
    np.testing.assert_allclose(Nussbaum("k2cos")(-ks), Nussbaum("k2cos")(ks), rtol=1e-14)
    np.testing.assert_allclose(Nussbaum("k2sin")(-ks), -Nussbaum("k2sin")(ks), rtol=1e-14)
    np.testing.assert_allclose(Nussbaum("exp_cos")(-ks), Nussbaum("exp_cos")(ks), rtol=1e-14)


# ---------------------------------------------------------------------------
# symbolic vs numeric
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", Nussbaum.KINDS)
def test_symbolic_and_numeric_agree(kind):
    k = ca.SX.sym("k")
    expr = Nussbaum(kind)(k)
    assert isinstance(expr, ca.SX)
    fn = ca.Function("N", [k], [expr])
    for kv in K_POINTS:
        expected = FORMULAS[kind](kv)
        assert float(fn(kv)) == pytest.approx(expected, rel=1e-12, abs=1e-14)
        assert float(fn(kv)) == pytest.approx(float(Nussbaum(kind)(kv)), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("kind", Nussbaum.KINDS)
def test_symbolic_derivative_matches_hand_derivative(kind):
    derivs = {
        "k2cos": lambda k: 2 * k * math.cos(k) - k**2 * math.sin(k),
        "k2sin": lambda k: 2 * k * math.sin(k) + k**2 * math.cos(k),
        "exp_cos": lambda k: (
            math.exp(k**2 / 2)
            * (k * math.cos(math.pi * k / 2) - math.pi / 2 * math.sin(math.pi * k / 2))
        ),
    }
    k = ca.SX.sym("k")
    fn = ca.Function("dN", [k], [ca.jacobian(Nussbaum(kind)(k), k)])
    for kv in K_POINTS:
        assert float(fn(kv)) == pytest.approx(derivs[kind](kv), rel=1e-11, abs=1e-13)


def test_dm_input_uses_casadi():
    out = Nussbaum("k2cos")(ca.DM(2.0))
    assert float(out) == pytest.approx(4 * math.cos(2.0), rel=1e-14)


# ---------------------------------------------------------------------------
# antiderivative
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["k2cos", "k2sin"])
@pytest.mark.parametrize("k", K_POINTS)
def test_antiderivative_closed_form_vs_quad(kind, k):
    ref, err = quad(FORMULAS[kind], 0.0, k, limit=200, epsabs=1e-12, epsrel=1e-12)
    got = Nussbaum(kind).antiderivative(k)
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-10)
    assert got == pytest.approx(CLOSED_FORM[kind](k), rel=1e-13, abs=1e-13)


@pytest.mark.parametrize("k", [-3.1, -1.0, 0.0, 0.5, 1.0, 2.2, 3.0, 4.5])
def test_antiderivative_exp_cos_vs_gauss_legendre(k):
    """Independent method: 200-point Gauss-Legendre on [0, k] of the hand formula."""
    x, w = np.polynomial.legendre.leggauss(200)
    nodes = 0.5 * k * (x + 1.0)
    ref = 0.5 * k * np.sum(w * np.exp(nodes**2 / 2) * np.cos(np.pi * nodes / 2))
    got = Nussbaum("exp_cos").antiderivative(k)
    assert isinstance(got, float)
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_antiderivative_exp_cos_array():
    ks = np.array([0.5, 1.5, 2.5])
    got = Nussbaum("exp_cos").antiderivative(ks)
    assert got.shape == (3,)
    expected = [quad(FORMULAS["exp_cos"], 0.0, k, epsabs=1e-13)[0] for k in ks]
    np.testing.assert_allclose(got, expected, rtol=1e-10)


@pytest.mark.parametrize("kind", ["k2cos", "k2sin"])
def test_antiderivative_array(kind):
    ks = np.array(K_POINTS)
    got = Nussbaum(kind).antiderivative(ks)
    assert got.shape == ks.shape
    np.testing.assert_allclose(got, [CLOSED_FORM[kind](k) for k in ks], rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("kind", ["k2cos", "k2sin"])
def test_antiderivative_symbolic_differentiates_to_N(kind):
    k = ca.SX.sym("k")
    nb = Nussbaum(kind)
    fn = ca.Function("F", [k], [nb.antiderivative(k), ca.jacobian(nb.antiderivative(k), k)])
    for kv in K_POINTS:
        val, der = (float(v) for v in fn(kv))
        assert val == pytest.approx(CLOSED_FORM[kind](kv), rel=1e-12, abs=1e-13)
        assert der == pytest.approx(FORMULAS[kind](kv), rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("kind", Nussbaum.KINDS)
def test_antiderivative_zero_at_zero(kind):
    assert Nussbaum(kind).antiderivative(0.0) == pytest.approx(0.0, abs=1e-15)


# ---------------------------------------------------------------------------
# the Nussbaum property, eq. (5)
# ---------------------------------------------------------------------------


def running_mean_extrema(kind: str, s_max: float, points: int) -> np.ndarray:
    s = np.linspace(0.0, s_max, points)
    n_vals = np.asarray(Nussbaum(kind)(s), dtype=float)
    integral = cumulative_trapezoid(n_vals, s, initial=0.0)
    mean = integral[1:] / s[1:]
    slope_sign = np.sign(np.diff(mean))
    idx = np.where(slope_sign[1:] != slope_sign[:-1])[0] + 1
    return mean[idx]


@pytest.mark.parametrize(
    ("kind", "s_max", "points", "min_extrema", "threshold"),
    [
        ("k2cos", 60.0, 200_001, 15, 50.0),
        ("k2sin", 60.0, 200_001, 15, 50.0),
        ("k2cos", 120.0, 400_001, 30, 100.0),
        ("k2sin", 120.0, 400_001, 30, 100.0),
        ("exp_cos", 8.0, 400_001, 3, 100.0),
    ],
)
def test_running_mean_swings_unboundedly(kind, s_max, points, min_extrema, threshold):
    ext = running_mean_extrema(kind, s_max, points)
    assert ext.size >= min_extrema
    # successive extrema alternate in sign ...
    assert np.all(np.sign(ext[1:]) == -np.sign(ext[:-1]))
    # ... and grow in magnitude
    assert np.all(np.abs(ext[1:]) > np.abs(ext[:-1]))
    # both limsup -> +inf and liminf -> -inf are visible
    assert ext.max() > threshold
    assert ext.min() < -threshold


def test_running_mean_k2cos_matches_closed_form():
    """Trapezoid of N agrees with the by-parts antiderivative, so the scan above is sound."""
    s = np.linspace(0.0, 60.0, 200_001)
    integral = cumulative_trapezoid(Nussbaum("k2cos")(s), s, initial=0.0)
    exact = s**2 * np.sin(s) + 2 * s * np.cos(s) - 2 * np.sin(s)
    np.testing.assert_allclose(integral, exact, rtol=0, atol=1e-3)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["k2tan", "", "K2COS", "exp"])
def test_unknown_kind_rejected(kind):
    with pytest.raises(ConfigError) as exc:
        Nussbaum(kind)
    assert exc.value.field == "nussbaum.kind"
    assert repr(kind) in exc.value.reason


# ---------------------------------------------------------------------------
# added for mutation testing (docs/mutation-report.md)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["k2cos", "k2sin", "exp_cos"])
def test_casadi_values_stay_in_casadi(kind):
    """CasADi in, CasADi out, without NumPy's dispatch of CasADi values.

    NumPy functions on CasADi values are deprecated by CasADi (its issue #2959, a
    FutureWarning) and turn a DM into a plain array; the gain must use CasADi's own
    functions for SX, MX and DM arguments.
    """
    import warnings

    nus = Nussbaum(kind)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        for sym in (ca.SX.sym("k"), ca.MX.sym("k")):
            out = nus(sym)
            assert isinstance(out, type(sym))
            fn = ca.Function("N", [sym], [out])
            assert float(fn(1.3)) == pytest.approx(FORMULAS[kind](1.3), rel=1e-14)
            if kind in CLOSED_FORM:
                anti = nus.antiderivative(sym)
                assert isinstance(anti, type(sym))
                fn = ca.Function("A", [sym], [anti])
                assert float(fn(1.3)) == pytest.approx(CLOSED_FORM[kind](1.3), rel=1e-14)
        out = nus(ca.DM(1.3))
        assert isinstance(out, ca.DM)
        assert float(out) == pytest.approx(FORMULAS[kind](1.3), rel=1e-14)
        if kind in CLOSED_FORM:
            anti = nus.antiderivative(ca.DM(1.3))
            assert isinstance(anti, ca.DM)
            assert float(anti) == pytest.approx(CLOSED_FORM[kind](1.3), rel=1e-14)
