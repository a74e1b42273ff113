"""Tests of arftc.blocks.rbf.RBFNetwork against hand-written Gaussians.

Reference values are computed here with NumPy loops over the nodes,
``Phi_j(y) = exp(-(y - c_j)^2 / w_j^2)`` and ``Phi_j'(y) = -2 (y - c_j) / w_j^2 Phi_j(y)``,
never by calling the network twice.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from arftc._limits import set_limit
from arftc._validation import ConfigError
from arftc.blocks.rbf import RBFNetwork

CENTERS = (-1.5, -0.2, 0.0, 0.7, 2.0)
WIDTHS = (0.5, 1.0, 1.3, 0.8, 2.0)
Y_POINTS = (-3.0, -1.5, -0.37, 0.0, 0.5, 1.1, 2.0, 4.2)


def gauss(y: float, c: float, w: float) -> float:
    return math.exp(-((y - c) ** 2) / w**2)


def gauss_prime(y: float, c: float, w: float) -> float:
    return -2.0 * (y - c) / w**2 * math.exp(-((y - c) ** 2) / w**2)


def hand_basis(y: float, centers=CENTERS, widths=WIDTHS) -> np.ndarray:
    return np.array([gauss(y, c, w) for c, w in zip(centers, widths, strict=True)])


@pytest.fixture
def net() -> RBFNetwork:
    return RBFNetwork(CENTERS, WIDTHS)


# ---------------------------------------------------------------------------
# construction
# ---------------------------------------------------------------------------


def test_stores_centers_and_widths(net):
    assert net.centers == CENTERS
    assert net.widths == WIDTHS
    assert net.size == len(CENTERS)


def test_scalar_width_is_broadcast():
    net = RBFNetwork([0.0, 1.0, 2.0], 0.7)
    assert net.widths == (0.7, 0.7, 0.7)
    assert net.size == 3


def test_single_scalar_centre():
    net = RBFNetwork(0.5, 2.0)
    assert net.centers == (0.5,)
    np.testing.assert_allclose(net.basis(1.5), [math.exp(-0.25)], rtol=1e-14)


def test_to_config_round_trip(net):
    cfg = net.to_config()
    assert cfg == {"centers": list(CENTERS), "widths": list(WIDTHS)}
    assert RBFNetwork(**cfg) == net == RBFNetwork.from_config(cfg)


def test_a_grid_is_written_as_a_grid():
    grid = RBFNetwork.grid(-4.0, 4.0, 25, 1.0)
    cfg = grid.to_config()
    assert cfg == {"low": -4.0, "high": 4.0, "nodes": 25, "width": 1.0}
    assert all(type(cfg[k]) is float for k in ("low", "high", "width"))
    assert RBFNetwork.from_config(cfg) == grid
    assert RBFNetwork.from_config({"low": 0.0, "high": 1.0, "nodes": 2}).widths == (1.0, 1.0)
    assert RBFNetwork.from_config({"centers": [0.0, 3.0]}).widths == (1.0, 1.0)  # the default


@pytest.mark.parametrize(
    ("centers", "widths"),
    [
        ([0.0, 1.0, 2.0], [1.0, 1.0, 0.5]),  # evenly spaced, but the widths differ
        ([0.0, 1.0, 3.0], 1.0),  # one width, uneven centres
        ([2.0, 1.0, 0.0], 1.0),  # evenly spaced, decreasing: no grid gives them
        ([0.5], 1.0),  # one node
        ([1.0, 1.0], 1.0),  # a repeated centre
    ],
)
def test_what_no_grid_gives_is_written_by_centres(centers, widths):
    net = RBFNetwork(centers, widths)
    cfg = net.to_config()
    assert set(cfg) == {"centers", "widths"}
    assert RBFNetwork.from_config(cfg) == net


# ---------------------------------------------------------------------------
# basis values
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("y", Y_POINTS)
def test_basis_numeric_matches_gaussian(net, y):
    out = net.basis(y)
    assert out.shape == (len(CENTERS),)
    np.testing.assert_allclose(out, hand_basis(y), rtol=1e-13, atol=0)


def test_basis_numeric_vectorised(net):
    ys = np.array(Y_POINTS)
    out = net.basis(ys)
    assert out.shape == (ys.size, len(CENTERS))
    expected = np.array([hand_basis(y) for y in ys])
    np.testing.assert_allclose(out, expected, rtol=1e-13, atol=0)


def test_basis_peak_is_one_at_each_centre(net):
    for j, c in enumerate(CENTERS):
        assert net.basis(c)[j] == pytest.approx(1.0, abs=1e-15)


def test_basis_symbolic_matches_gaussian(net):
    y = ca.SX.sym("y")
    phi = net.basis(y)
    assert isinstance(phi, ca.SX)
    assert phi.shape == (len(CENTERS), 1)
    fn = ca.Function("phi", [y], [phi])
    for yv in Y_POINTS:
        np.testing.assert_allclose(np.array(fn(yv)).ravel(), hand_basis(yv), rtol=1e-13, atol=0)


def test_basis_symbolic_weighted_output(net):
    """The network output W^T Phi(y) built symbolically equals the hand sum."""
    weights = np.array([0.3, -1.2, 2.5, 0.0, 4.0])
    y = ca.SX.sym("y")
    out = ca.Function("out", [y], [ca.dot(ca.DM(weights), net.basis(y))])
    for yv in Y_POINTS:
        expected = sum(
            wj * gauss(yv, c, w) for wj, c, w in zip(weights, CENTERS, WIDTHS, strict=True)
        )
        assert float(out(yv)) == pytest.approx(expected, rel=1e-13, abs=1e-15)


# ---------------------------------------------------------------------------
# gradient
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("y", Y_POINTS)
def test_gradient_matches_hand_formula(net, y):
    expected = np.array([gauss_prime(y, c, w) for c, w in zip(CENTERS, WIDTHS, strict=True)])
    np.testing.assert_allclose(net.gradient(y), expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("y", Y_POINTS)
def test_gradient_matches_central_differences(net, y):
    h = 1e-5
    fd = (hand_basis(y + h) - hand_basis(y - h)) / (2 * h)
    # central-difference truncation error ~ h^2 |Phi'''| / 6, Phi''' <= ~ 8/w^3
    np.testing.assert_allclose(net.gradient(y), fd, rtol=0, atol=1e-8)


def test_gradient_matches_casadi_ad_of_symbolic_basis(net):
    y = ca.SX.sym("y")
    jac = ca.Function("dphi", [y], [ca.jacobian(net.basis(y), y)])
    for yv in Y_POINTS:
        np.testing.assert_allclose(
            net.gradient(yv), np.array(jac(yv)).ravel(), rtol=1e-12, atol=1e-15
        )


def test_gradient_vectorised(net):
    ys = np.array(Y_POINTS)
    out = net.gradient(ys)
    assert out.shape == (ys.size, len(CENTERS))
    expected = np.array(
        [[gauss_prime(y, c, w) for c, w in zip(CENTERS, WIDTHS, strict=True)] for y in ys]
    )
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)


def test_gradient_zero_at_centres(net):
    for j, c in enumerate(CENTERS):
        assert net.gradient(c)[j] == 0.0


# ---------------------------------------------------------------------------
# grid
# ---------------------------------------------------------------------------


def test_grid_paper_layout():
    """Sect. 4: 25 nodes evenly spaced on [-4, 4] with width 1 -> spacing 1/3."""
    net = RBFNetwork.grid(-4.0, 4.0, 25, 1.0)
    c = np.array(net.centers)
    assert net.size == 25
    assert c[0] == pytest.approx(-4.0, abs=1e-15)
    assert c[-1] == pytest.approx(4.0, abs=1e-15)
    np.testing.assert_allclose(np.diff(c), np.full(24, 8.0 / 24), rtol=1e-12)
    assert net.widths == (1.0,) * 25


@pytest.mark.parametrize(("low", "high", "nodes", "width"), [(0, 1, 2, 0.3), (-2, 5, 8, 2.5)])
def test_grid_spacing_and_widths(low, high, nodes, width):
    net = RBFNetwork.grid(low, high, nodes, width)
    expected = [low + j * (high - low) / (nodes - 1) for j in range(nodes)]
    np.testing.assert_allclose(net.centers, expected, rtol=1e-13, atol=1e-14)
    assert net.widths == (float(width),) * nodes


def test_grid_default_width_is_one():
    assert RBFNetwork.grid(-1.0, 1.0, 3).widths == (1.0, 1.0, 1.0)


def test_grid_single_node():
    net = RBFNetwork.grid(2.0, 2.0, 1)
    assert net.centers == (2.0,)


def test_grid_rejects_zero_nodes():
    with pytest.raises(ConfigError) as exc:
        RBFNetwork.grid(-1.0, 1.0, 0)
    assert exc.value.field == "rbf.nodes"


def test_network_size_is_limited_before_allocation():
    set_limit("rbf_nodes", 3)
    try:
        assert RBFNetwork.grid(-1.0, 1.0, 3).size == RBFNetwork([0.0, 1.0, 2.0]).size == 3
        with pytest.raises(ConfigError) as exc:
            RBFNetwork.grid(-1.0, 1.0, 10**12)  # refused before linspace could allocate it
        assert exc.value.field == "rbf.nodes" and "limit 3" in exc.value.reason
        with pytest.raises(ConfigError) as exc:
            RBFNetwork([0.0, 1.0, 2.0, 3.0])
        assert exc.value.field == "rbf.centers" and "is 4, above the limit" in exc.value.reason
    finally:
        set_limit("rbf_nodes", None)


@pytest.mark.parametrize(("low", "high"), [(1.0, 1.0), (2.0, -1.0)])
def test_grid_rejects_empty_interval(low, high):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork.grid(low, high, 5)
    assert exc.value.field == "rbf.high"


# ---------------------------------------------------------------------------
# fit
# ---------------------------------------------------------------------------


def test_fit_reproduces_function_in_span():
    centers = np.linspace(-2.0, 2.0, 5)
    widths = np.array([0.9, 1.1, 1.0, 1.2, 0.8])
    net = RBFNetwork(centers, widths)
    w_true = np.array([0.5, -1.0, 2.0, 0.25, -0.75])
    ys = np.linspace(-3.0, 3.0, 121)
    values = np.array([w_true @ hand_basis(y, centers, widths) for y in ys])
    w = net.fit(ys, values)
    assert w.shape == (5,)
    np.testing.assert_allclose(w, w_true, rtol=0, atol=1e-8)
    # the fitted network reproduces the target at fresh points, too
    fresh = np.array([-2.7, -0.33, 0.0, 1.9, 2.95])
    pred = np.array([w @ hand_basis(y, centers, widths) for y in fresh])
    exact = np.array([w_true @ hand_basis(y, centers, widths) for y in fresh])
    np.testing.assert_allclose(pred, exact, rtol=0, atol=1e-9)


def test_fit_least_squares_normal_equations():
    """For a target outside the span the residual is orthogonal to every basis column."""
    net = RBFNetwork.grid(-4.0, 4.0, 9, 1.0)
    ys = np.linspace(-4.0, 4.0, 200)
    values = 3 * ys**2 + 1.2 * ys - np.sin(ys)
    w = net.fit(ys, values)
    phi = np.array([hand_basis(y, net.centers, net.widths) for y in ys])
    residual = values - phi @ w
    np.testing.assert_allclose(phi.T @ residual, 0.0, atol=1e-7 * np.abs(values).sum())


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("centers", [[], (), np.array([])])
def test_rejects_empty_centres(centers):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork(centers)
    assert exc.value.field == "rbf.centers"


@pytest.mark.parametrize("widths", [0.0, -1.0, [1.0, 0.0, 1.0], [1.0, 1.0, -0.5]])
def test_rejects_nonpositive_widths(widths):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork([0.0, 1.0, 2.0], widths)
    assert exc.value.field == "rbf.widths"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_rejects_nonfinite_centres(bad):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork([0.0, bad, 2.0])
    assert exc.value.field == "rbf.centers"


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_rejects_nonfinite_widths(bad):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork([0.0, 1.0], [1.0, bad])
    assert exc.value.field == "rbf.widths"


def test_config_error_is_value_error():
    with pytest.raises(ValueError, match="rbf.widths"):
        RBFNetwork([0.0], -2.0)


def test_rejects_widths_of_wrong_length():
    with pytest.raises(ConfigError) as exc:
        RBFNetwork([0.0, 1.0, 2.0], [1.0, 2.0])
    assert exc.value.field == "rbf.widths"


# ---------------------------------------------------------------------------
# added for mutation testing (docs/mutation-report.md)
# ---------------------------------------------------------------------------


def test_constructor_default_width_is_one():
    """The paper's width (sect. 4) is the default of the constructor too, not only of grid()."""
    net = RBFNetwork([-1.0, 0.0, 2.0])
    assert net.widths == (1.0, 1.0, 1.0)
    np.testing.assert_allclose(net.basis(0.5), hand_basis(0.5, net.centers, (1.0, 1.0, 1.0)))


@pytest.mark.parametrize("nodes", [2, 3, 7])
def test_grid_rejects_empty_interval_for_any_node_count_above_one(nodes):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork.grid(1.0, 1.0, nodes)
    assert exc.value.field == "rbf.high"


def test_exact_number_types_are_coerced_to_float():
    """Centres, widths, inputs and targets given as Fractions act as the equal floats."""
    from fractions import Fraction

    exact = RBFNetwork([Fraction(-3, 2), Fraction(1, 5), Fraction(2)], [Fraction(1, 2)])
    floats = RBFNetwork([-1.5, 0.2, 2.0], 0.5)
    assert exact == floats
    assert all(type(v) is float for v in exact.centers + exact.widths)
    ys = [Fraction(-1, 3), Fraction(0), Fraction(7, 4)]
    yf = [float(v) for v in ys]
    np.testing.assert_array_equal(exact.basis(ys), floats.basis(yf))
    np.testing.assert_array_equal(exact.gradient(ys), floats.gradient(yf))
    targets = [Fraction(1, 7), Fraction(-2), Fraction(5, 3)]
    np.testing.assert_allclose(
        exact.fit(ys, targets), floats.fit(yf, [float(v) for v in targets]), rtol=1e-12
    )


def test_the_repr_summarises_the_centres_and_widths():
    assert (
        repr(RBFNetwork.grid(-4.0, 4.0, 25)) == "RBFNetwork(25 centres evenly on [-4, 4], width 1)"
    )
    assert repr(RBFNetwork([0.0, 1.0, 5.0], [1.0, 2.0, 3.0])) == (
        "RBFNetwork(3 centres in [0, 5], widths 1 to 3)"
    )
    assert repr(RBFNetwork([2.0], 0.5)) == "RBFNetwork(1 centre at 2, width 0.5)"
    # two centres are no evidence of a grid; three evenly spaced are one
    assert repr(RBFNetwork([0.0, 1.0])) == "RBFNetwork(2 centres in [0, 1], width 1)"
    assert repr(RBFNetwork.grid(-1.0, 1.0, 3)) == "RBFNetwork(3 centres evenly on [-1, 1], width 1)"


@pytest.mark.parametrize("nodes", [5.5, 5.0, "5", True])
def test_grid_takes_an_integer_count_of_nodes(nodes):
    with pytest.raises(ConfigError) as exc:
        RBFNetwork.grid(0.0, 1.0, nodes)
    assert (exc.value.field, exc.value.reason) == (
        "rbf.nodes",
        f"expected an integer, got {nodes!r}",
    )
