"""Tests of arftc.blocks.sigma.SwitchingSigma, eqs. (28)-(29).

Hand reference: ``sigma(s) = 0`` for ``s <= M``, ``sigma0`` for ``s > 2M`` and in
between ``sigma0 (s/M - 1)`` (classic, eq. 28) or ``sigma0 (3 r^2 - 2 r^3)``,
``r = (s - M)/M`` (C^1, eq. 29). The classic ramp is continuous at both M and 2M
(it reaches sigma0 at 2M), but its slope jumps from 0 to sigma0/M at M and from
sigma0/M to 0 at 2M; the C^1 blend has zero slope at both ends.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.blocks.sigma import SwitchingSigma

SIGMA0 = 0.4
M = 3.0


def hand_sigma(s: float, smooth: bool, sigma0: float = SIGMA0, m: float = M) -> float:
    if s <= m:
        return 0.0
    if s > 2 * m:
        return sigma0
    r = (s - m) / m
    return sigma0 * (3 * r**2 - 2 * r**3) if smooth else sigma0 * (s / m - 1)


def hand_dsigma(s: float, smooth: bool, sigma0: float = SIGMA0, m: float = M) -> float:
    if s <= m or s > 2 * m:
        return 0.0
    r = (s - m) / m
    return sigma0 * (6 * r - 6 * r**2) / m if smooth else sigma0 / m


S_POINTS = (0.0, 1.0, 2.999, 3.0, 3.2, 4.0, 4.5, 5.1, 5.999, 6.0, 6.001, 7.5, 100.0)


def symbolic(sig: SwitchingSigma) -> ca.Function:
    s = ca.SX.sym("s")
    expr = sig(s)
    return ca.Function("sig", [s], [expr, ca.jacobian(expr, s)])


# ---------------------------------------------------------------------------
# values
# ---------------------------------------------------------------------------


def test_defaults():
    sig = SwitchingSigma()
    assert (sig.sigma0, sig.M, sig.smooth) == (0.1, 30.0, True)


@pytest.mark.parametrize("smooth", [True, False])
@pytest.mark.parametrize("s", S_POINTS)
def test_numeric_values_match_hand_formula(smooth, s):
    got = SwitchingSigma(SIGMA0, M, smooth)(s)
    assert isinstance(got, float)
    assert got == pytest.approx(hand_sigma(s, smooth), rel=1e-13, abs=1e-15)


@pytest.mark.parametrize("smooth", [True, False])
def test_zero_below_M_and_sigma0_above_2M(smooth):
    sig = SwitchingSigma(SIGMA0, M, smooth)
    below = np.linspace(0.0, M, 50)
    above = np.linspace(2 * M + 1e-9, 50 * M, 50)
    assert np.all(sig(below) == 0.0)
    np.testing.assert_allclose(sig(above), SIGMA0, rtol=1e-15)


def test_classic_ramp_is_linear():
    sig = SwitchingSigma(SIGMA0, M, smooth=False)
    s = np.linspace(M, 2 * M, 31)
    np.testing.assert_allclose(sig(s), SIGMA0 * (s / M - 1), rtol=1e-13, atol=1e-15)


def test_smooth_blend_values():
    sig = SwitchingSigma(SIGMA0, M, smooth=True)
    s = np.linspace(M, 2 * M, 31)
    r = (s - M) / M
    np.testing.assert_allclose(sig(s), SIGMA0 * (3 * r**2 - 2 * r**3), rtol=1e-13, atol=1e-15)
    # midpoint of the C^1 blend is exactly sigma0 / 2
    assert sig(1.5 * M) == pytest.approx(SIGMA0 / 2, rel=1e-14)


@pytest.mark.parametrize("smooth", [True, False])
def test_numeric_vectorised_shape(smooth):
    s = np.array([[0.0, 4.0], [5.0, 9.0]])
    out = SwitchingSigma(SIGMA0, M, smooth)(s)
    assert out.shape == (2, 2)
    expected = np.vectorize(lambda v: hand_sigma(v, smooth))(s)
    np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-15)


def test_sigma0_zero_switches_leakage_off():
    sig = SwitchingSigma(0.0, M)
    assert np.all(sig(np.linspace(0, 10 * M, 41)) == 0.0)


# ---------------------------------------------------------------------------
# continuity and smoothness
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("smooth", [True, False])
@pytest.mark.parametrize("point", [M, 2 * M])
def test_continuous_at_switch_points(smooth, point):
    sig = SwitchingSigma(SIGMA0, M, smooth)
    eps = 1e-9
    left, right = sig(point - eps), sig(point + eps)
    assert abs(left - right) < 1e-8
    assert sig(point) == pytest.approx(hand_sigma(point, smooth), abs=1e-15)


def one_sided_slopes(fun, point: float, h: float = 1e-6) -> tuple[float, float]:
    left = (fun(point) - fun(point - h)) / h
    right = (fun(point + h) - fun(point)) / h
    return left, right


@pytest.mark.parametrize("point", [M, 2 * M])
def test_smooth_version_derivative_continuous(point):
    sig = SwitchingSigma(SIGMA0, M, smooth=True)
    left, right = one_sided_slopes(sig, point)
    # slope of the blend near its ends is O(h) -> both ~ 0
    assert abs(left) < 1e-5
    assert abs(right) < 1e-5
    assert abs(left - right) < 1e-5


@pytest.mark.parametrize("point", [M, 2 * M])
def test_classic_version_derivative_jumps(point):
    sig = SwitchingSigma(SIGMA0, M, smooth=False)
    left, right = one_sided_slopes(sig, point)
    jump = SIGMA0 / M
    if point == M:
        assert left == pytest.approx(0.0, abs=1e-9)
        assert right == pytest.approx(jump, rel=1e-5)
    else:
        assert left == pytest.approx(jump, rel=1e-5)
        assert right == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("point", [M, 2 * M])
def test_smooth_version_casadi_derivative_continuous(point):
    fn = symbolic(SwitchingSigma(SIGMA0, M, smooth=True))
    for s in (point - 1e-7, point, point + 1e-7):
        assert abs(float(fn(s)[1])) < 1e-6


def test_classic_version_casadi_derivative_jumps_at_M():
    fn = symbolic(SwitchingSigma(SIGMA0, M, smooth=False))
    assert float(fn(M - 1e-7)[1]) == 0.0
    assert float(fn(M + 1e-7)[1]) == pytest.approx(SIGMA0 / M, rel=1e-12)


# ---------------------------------------------------------------------------
# symbolic vs numeric
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("smooth", [True, False])
def test_symbolic_matches_numeric_and_hand(smooth):
    sig = SwitchingSigma(SIGMA0, M, smooth)
    fn = symbolic(sig)
    for s in S_POINTS:
        val, der = (float(v) for v in fn(s))
        assert val == pytest.approx(hand_sigma(s, smooth), rel=1e-13, abs=1e-15)
        assert val == pytest.approx(sig(s), rel=1e-13, abs=1e-15)
        assert der == pytest.approx(hand_dsigma(s, smooth), rel=1e-12, abs=1e-14)


def test_symbolic_mx_input():
    sig = SwitchingSigma(SIGMA0, M)
    s = ca.MX.sym("s")
    fn = ca.Function("sig", [s], [sig(s)])
    for v in S_POINTS:
        assert float(fn(v)) == pytest.approx(hand_sigma(v, True), rel=1e-13, abs=1e-15)


# ---------------------------------------------------------------------------
# of_vector
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("smooth", [True, False])
def test_of_vector_no_nan_at_zero(smooth):
    sig = SwitchingSigma(SIGMA0, M, smooth)
    theta = ca.SX.sym("theta", 4)
    expr = sig.of_vector(theta)
    fn = ca.Function("sv", [theta], [expr, ca.gradient(expr, theta), ca.hessian(expr, theta)[0]])
    val, grad, hess = (np.array(v) for v in fn(np.zeros(4)))
    assert np.all(np.isfinite(val)) and np.all(np.isfinite(grad)) and np.all(np.isfinite(hess))
    assert val.item() == 0.0
    np.testing.assert_array_equal(grad, 0.0)


@pytest.mark.parametrize("smooth", [True, False])
def test_of_vector_equals_sigma_of_norm(smooth):
    sig = SwitchingSigma(SIGMA0, M, smooth)
    theta = ca.SX.sym("theta", 3)
    expr = sig.of_vector(theta)
    fn = ca.Function("sv", [theta], [expr, ca.gradient(expr, theta)])
    rng = np.random.default_rng(7)
    for norm in (0.51 * M, 0.9 * M, 1.2 * M, 1.5 * M, 1.95 * M, 2.5 * M, 10 * M):
        direction = rng.normal(size=3)
        th = norm * direction / np.linalg.norm(direction)
        val, grad = (np.array(v).ravel() for v in fn(th))
        s = np.linalg.norm(th)
        assert val[0] == pytest.approx(hand_sigma(s, smooth), rel=1e-12, abs=1e-15)
        # chain rule: d sigma(||theta||) / d theta = sigma'(s) theta / s
        np.testing.assert_allclose(grad, hand_dsigma(s, smooth) * th / s, rtol=1e-10, atol=1e-14)


def test_of_vector_zero_inside_half_radius():
    sig = SwitchingSigma(SIGMA0, M)
    theta = ca.SX.sym("theta", 2)
    fn = ca.Function("sv", [theta], [sig.of_vector(theta)])
    for th in ([0.0, 0.0], [0.1, -0.2], [0.3 * M, 0.3 * M]):
        assert float(fn(th)) == 0.0


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("sigma0", [-0.1, -1e-12, np.nan, np.inf])
def test_rejects_bad_sigma0(sigma0):
    with pytest.raises(ConfigError) as exc:
        SwitchingSigma(sigma0, M)
    assert exc.value.field == "sigma.sigma0"


@pytest.mark.parametrize("m", [0.0, -1.0, np.nan, np.inf])
def test_rejects_bad_M(m):
    with pytest.raises(ConfigError) as exc:
        SwitchingSigma(SIGMA0, m)
    assert exc.value.field == "sigma.M"


# ---------------------------------------------------------------------------
# added for mutation testing (docs/mutation-report.md)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [0.25, 0.5, 1.0, 30.0])
@pytest.mark.parametrize("smooth", [True, False])
def test_radius_scaling(radius, smooth):
    """sigma depends on s only through s/M: sigma_M(s) = sigma_1(s/M), for any M > 0."""
    unit = SwitchingSigma(SIGMA0, 1.0, smooth)
    sig = SwitchingSigma(SIGMA0, radius, smooth)
    ratios = np.linspace(0.0, 3.0, 61)
    np.testing.assert_allclose(sig(radius * ratios), unit(ratios), rtol=1e-13, atol=1e-16)
    fn = symbolic(sig)
    for r in ratios:
        assert float(fn(radius * r)[0]) == pytest.approx(float(unit(r)), rel=1e-13, abs=1e-16)


@pytest.mark.parametrize("radius", [0.25, 1.0, 30.0])
@pytest.mark.parametrize("smooth", [True, False])
def test_of_vector_equals_sigma_of_norm_for_any_radius(radius, smooth):
    """The AD floor on ||theta|| never changes sigma or its gradient, whatever M is."""
    sig = SwitchingSigma(SIGMA0, radius, smooth)
    theta = ca.SX.sym("theta", 3)
    expr = sig.of_vector(theta)
    fn = ca.Function("sv", [theta], [expr, ca.gradient(expr, theta)])
    direction = np.array([0.6, -0.8, 0.0])
    for norm in radius * np.linspace(0.05, 2.95, 59):
        val, grad = (np.array(v).ravel() for v in fn(norm * direction))
        assert val[0] == pytest.approx(
            hand_sigma(norm, smooth, SIGMA0, radius), rel=1e-12, abs=1e-15
        )
        expect = hand_dsigma(norm, smooth, SIGMA0, radius) * direction
        np.testing.assert_allclose(grad, expect, rtol=1e-10, atol=1e-14)


def test_scalar_in_float_out_and_exact_number_types():
    from decimal import Decimal
    from fractions import Fraction

    sig = SwitchingSigma(SIGMA0, M)
    for s in (4.5, Fraction(9, 2), Decimal("4.5"), np.float32(4.5)):
        out = sig(s)
        assert type(out) is float
        assert out == pytest.approx(hand_sigma(4.5, True), rel=1e-15)
    arr = sig([Decimal("1"), Decimal("4.5"), Decimal("7")])
    assert isinstance(arr, np.ndarray) and arr.dtype == float and arr.shape == (3,)
    np.testing.assert_allclose(arr, [hand_sigma(v, True) for v in (1.0, 4.5, 7.0)], rtol=1e-15)
