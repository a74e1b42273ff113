"""Tests of arftc.reference: values and derivatives up to order 3 vs hand formulas.

``Reference.__call__(t, order)`` returns shape ``(order + 1, len(t))`` with row j the
j-th derivative. The hand-derived formulas used here:

* ``a sin(w t + p) + c``: derivatives ``a w^j sin(w t + p + j pi/2)``;
* smooth step ``h (1 + tanh(u))/2``, ``u = (t - T)/tau``, ``g = 1 - tanh(u)^2``:
  ``y' = h g / (2 tau)``, ``y'' = -h tanh(u) g / tau^2``,
  ``y''' = h g (6 tanh(u)^2 - 2) / (2 tau^3)``;
* ``sum_j c_j t^j``: ``sum_j c_j j!/(j-r)! t^(j-r)``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.reference import (
    ExpressionReference,
    Polynomial,
    Reference,
    Sinusoid,
    SmoothSteps,
    SumOfSinusoids,
)

T_POINTS = np.array([0.0, 0.37, 1.0, 2.5, math.pi, 7.9, 30.0, 59.99])


def sin_derivs(t, a, w, p, c=0.0):
    """Rows: a sin(w t + p) + c and its first three derivatives."""
    return np.array(
        [
            c + a * np.sin(w * t + p),
            a * w * np.cos(w * t + p),
            -a * w**2 * np.sin(w * t + p),
            -a * w**3 * np.cos(w * t + p),
        ]
    )


def step_derivs(t, T, h, tau):
    th = np.tanh((t - T) / tau)
    g = 1 - th**2
    return np.array(
        [
            h * (1 + th) / 2,
            h * g / (2 * tau),
            -h * th * g / tau**2,
            h * g * (6 * th**2 - 2) / (2 * tau**3),
        ]
    )


def poly_derivs(t, coeffs):
    out = np.zeros((4, np.size(t)))
    for r in range(4):
        for j, c in enumerate(coeffs):
            if j >= r:
                out[r] += c * math.factorial(j) / math.factorial(j - r) * t ** (j - r)
    return out


def check(ref: Reference, expected: np.ndarray, t=T_POINTS, rtol=1e-12, atol=1e-12):
    got = ref(t, 3)
    assert got.shape == (4, np.size(t))
    np.testing.assert_allclose(got, expected, rtol=rtol, atol=atol)


# ---------------------------------------------------------------------------
# Sinusoid
# ---------------------------------------------------------------------------


def test_sinusoid_default_is_paper_reference():
    check(Sinusoid(), sin_derivs(T_POINTS, 1.0, 0.5, 0.0))


@pytest.mark.parametrize(
    ("a", "w", "p", "c"), [(1.0, 0.5, 0.0, 0.0), (2.5, 3.0, 0.4, -1.2), (-0.7, 1.7, -2.0, 0.3)]
)
def test_sinusoid_derivatives(a, w, p, c):
    check(Sinusoid(a, w, p, c), sin_derivs(T_POINTS, a, w, p, c))


def test_sinusoid_order_zero_and_scalar_t():
    got = Sinusoid(2.0, 0.5)(1.3)
    assert got.shape == (1, 1)
    assert got[0, 0] == pytest.approx(2.0 * math.sin(0.65), rel=1e-14)


def test_sinusoid_specific_values():
    y = Sinusoid(1.0, 0.5)(math.pi, 3)[:, 0]
    # sin(pi/2) = 1, cos = 0
    np.testing.assert_allclose(y, [1.0, 0.0, -0.25, 0.0], atol=1e-15)


def test_sinusoid_rejects_non_finite():
    with pytest.raises(ConfigError) as exc:
        Sinusoid(amplitude=np.inf)
    assert exc.value.field == "reference.amplitude"
    with pytest.raises(ConfigError) as exc:
        Sinusoid(omega=np.nan)
    assert exc.value.field == "reference.omega"


# ---------------------------------------------------------------------------
# SumOfSinusoids
# ---------------------------------------------------------------------------


def test_sum_of_sinusoids_derivatives():
    a, w, p = (1.0, 0.5, -0.25), (0.5, 2.0, 7.0), (0.0, 1.0, -0.3)
    ref = SumOfSinusoids(a, w, p, offset=0.8)
    expected = sum(sin_derivs(T_POINTS, *args) for args in zip(a, w, p, strict=True))
    expected[0] += 0.8
    check(ref, expected, rtol=1e-11, atol=1e-11)


def test_sum_of_sinusoids_default_phases_zero():
    ref = SumOfSinusoids((1.0, 2.0), (1.0, 3.0))
    assert ref.phases == (0.0, 0.0)
    expected = sin_derivs(T_POINTS, 1.0, 1.0, 0.0) + sin_derivs(T_POINTS, 2.0, 3.0, 0.0)
    check(ref, expected)


@pytest.mark.parametrize(
    ("a", "w", "p"), [((), (), ()), ((1.0,), (1.0, 2.0), ()), ((1.0,), (1.0,), (0.0, 1.0))]
)
def test_sum_of_sinusoids_length_mismatch(a, w, p):
    with pytest.raises(ConfigError) as exc:
        SumOfSinusoids(a, w, p)
    assert exc.value.field.startswith("reference.")  # names the key: amplitudes, omegas, phases


# ---------------------------------------------------------------------------
# SmoothSteps
# ---------------------------------------------------------------------------


def test_smooth_steps_derivatives():
    times, heights, tau = (5.0, 20.0, 31.0), (1.0, -2.0, 0.5), 0.7
    ref = SmoothSteps(times, heights, tau, offset=0.25)
    t = np.concatenate([T_POINTS, [4.8, 5.0, 5.3, 19.5, 20.0, 31.2]])
    expected = sum(step_derivs(t, T, h, tau) for T, h in zip(times, heights, strict=True))
    expected[0] += 0.25
    check(ref, expected, t=t, rtol=1e-11, atol=1e-12)


def test_smooth_step_midpoint_and_limits():
    ref = SmoothSteps((10.0,), (3.0,), tau=0.5)
    y = ref([0.0, 10.0, 40.0], 3)
    # far before: 0; at T: h/2 with slope h/(2 tau) and zero curvature; far after: h
    np.testing.assert_allclose(y[0], [0.0, 1.5, 3.0], atol=1e-15)
    np.testing.assert_allclose(y[1], [0.0, 3.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(y[2, 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(y[3, 1], 3.0 * (-2) / (2 * 0.5**3), rtol=1e-14)


def test_smooth_steps_validation():
    with pytest.raises(ConfigError) as exc:
        SmoothSteps((1.0, 2.0), (1.0,))
    assert exc.value.field == "reference.heights"
    with pytest.raises(ConfigError) as exc:
        SmoothSteps((1.0,), (1.0,), tau=0.0)
    assert exc.value.field == "reference.tau"


# ---------------------------------------------------------------------------
# Polynomial
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "coeffs",
    [(2.0,), (1.0, -3.0), (0.5, 0.0, 2.0), (1.0, 2.0, 3.0, 4.0), (0.0, 0.1, -0.02, 0.003, 1e-4)],
)
def test_polynomial_derivatives(coeffs):
    t = np.array([0.0, 0.5, 1.0, 2.0, -1.5, 3.7])
    check(Polynomial(coeffs), poly_derivs(t, coeffs), t=t, rtol=1e-12, atol=1e-12)


def test_polynomial_constant_has_zero_derivatives():
    y = Polynomial((4.2,))([0.0, 1.0, 9.0], 3)
    np.testing.assert_array_equal(y[0], 4.2)
    np.testing.assert_array_equal(y[1:], 0.0)


def test_polynomial_rejects_empty_or_non_finite():
    for bad, field in (
        ((), "reference.coefficients"),
        ((1.0, np.nan), "reference.coefficients[1]"),
    ):
        with pytest.raises(ConfigError) as exc:
            Polynomial(bad)
        assert exc.value.field == field


# ---------------------------------------------------------------------------
# ExpressionReference
# ---------------------------------------------------------------------------


def test_expression_reference_sin():
    check(ExpressionReference("sin(0.5*t)"), sin_derivs(T_POINTS, 1.0, 0.5, 0.0))


def test_expression_reference_matches_sinusoid():
    np.testing.assert_allclose(
        ExpressionReference("sin(0.5*t)")(T_POINTS, 3), Sinusoid(1.0, 0.5)(T_POINTS, 3), rtol=1e-14
    )


def test_expression_reference_polynomial_text():
    check(ExpressionReference("1 + 2*t - t^3"), poly_derivs(T_POINTS, (1.0, 2.0, 0.0, -1.0)))


def test_expression_reference_callable():
    ref = ExpressionReference(lambda t: 2 * ca.cos(3 * t))
    check(ref, sin_derivs(T_POINTS, 2.0, 3.0, math.pi / 2), rtol=1e-11, atol=1e-11)


def test_expression_reference_bad_text():
    with pytest.raises(ConfigError) as exc:
        ExpressionReference("sin(0.5*y)")
    assert exc.value.field.startswith("reference.expression")


# ---------------------------------------------------------------------------
# symbolic derivatives and config
# ---------------------------------------------------------------------------


def test_symbolic_derivatives_vector():
    t = ca.SX.sym("t")
    d = Sinusoid(1.5, 2.0, 0.1).derivatives(t, 2)
    assert d.shape == (3, 1)
    fn = ca.Function("d", [t], [d])
    for tv in (0.0, 1.1, 4.0):
        np.testing.assert_allclose(
            np.array(fn(tv)).ravel(), sin_derivs(tv, 1.5, 2.0, 0.1)[:3], rtol=1e-13, atol=1e-14
        )


@pytest.mark.parametrize(
    ("ref", "kind"),
    [
        (Sinusoid(), "sinusoid"),
        (SumOfSinusoids((1.0,), (2.0,)), "sum_of_sinusoids"),
        (SmoothSteps((1.0,), (2.0,)), "smooth_steps"),
        (Polynomial((1.0, 2.0)), "polynomial"),
        (ExpressionReference("sin(0.5*t)"), "expression"),
    ],
)
def test_to_config_type(ref, kind):
    assert ref.to_config()["type"] == kind


def test_expression_to_config_keeps_text():
    assert ExpressionReference("sin(0.5*t)").to_config() == {
        "type": "expression",
        "expression": "sin(0.5*t)",
    }


def test_numeric_values_are_built_once_per_value_and_order():
    """``ref(t)`` reuses the numeric function of an equal reference (a real loop calls it at
    every sample: it was rebuilt each time, 0.3 ms a call); equal-valued references share it,
    and a reference or an order that differs gets its own."""
    from arftc.core.memo import NUMERIC

    a, b, c = Sinusoid(2.0, 0.5), Sinusoid(2.0, 0.5), Sinusoid(2.0, 0.7)
    before = NUMERIC.stats["reference_reused"]
    ya = a(1.3, 2)
    assert NUMERIC.stats["reference_reused"] >= before  # (built, or found from an earlier test)
    mid = NUMERIC.stats["reference_reused"]
    np.testing.assert_array_equal(b(1.3, 2), ya)
    assert NUMERIC.stats["reference_reused"] == mid + 1
    np.testing.assert_allclose(
        c(1.3, 2)[:, 0], [2 * math.sin(0.91), 1.4 * math.cos(0.91), -0.98 * math.sin(0.91)]
    )
    assert a(1.3, 1).shape == (2, 1) and a([1.3, 2.0], 2).shape == (3, 2)
    np.testing.assert_array_equal(a([1.3, 2.0], 2)[:, :1], ya)


def test_a_custom_reference_done_wrong_is_named():
    """A reference subclass whose expression is a 2-vector got as far as the controller's
    ``alpha`` (a CasADi shape error); one without ``expression`` raised an empty
    NotImplementedError."""
    from dataclasses import dataclass, replace

    from arftc.scenarios.builtin import get_builtin

    @dataclass(frozen=True)
    class TwoRows(Reference):
        kind = "two_rows_test"

        def expression(self, t):
            return ca.vertcat(ca.sin(t), ca.cos(t))

    @dataclass(frozen=True)
    class Forgot(Reference):
        kind = "forgot_test"

    sc = get_builtin("paper-case1-v1")
    with pytest.raises(ConfigError, match="reference: TwoRows.expression must give one value"):
        replace(sc, reference=TwoRows()).run(options={"t_final": 0.1})
    with pytest.raises(NotImplementedError, match="Forgot must define expression"):
        Forgot()(0.0)
