"""Tests of arftc.plant.Plant, eq. (1), against hand-written NumPy right-hand sides.

``x' = A x + phi0(y) + f(y) + F(y) x + sum_{i=0..m} e_{n-i} sum_k b_{i,k} beta_k(y) u_k + d(t, x)``
with ``A`` the upper shift matrix and ``e_{n-i}`` the (1-based) row ``n - i``.
The paper example (sect. 4, eq. 63) is written out here from the equations:

    x1' = x2 + 3 y^2 + 1.2 y - sin(y) + Delta_1
    x2' = y^2 - y + y x2 + y^3 + b1 beta(y) u1 + b2 beta(y) u2 + Delta_2

with ``beta = 1 + |y cos y|``, ``b = (1, 0.3)`` and, in case 3,
``Delta = (0.5 sin 3t, 0.3 sin 5t)``.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.plant import KnownModel, Plant
from arftc.scenarios.paper import paper_plant


def dynamics_fn(plant: Plant, b_symbolic: bool = False) -> ca.Function:
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", plant.n)
    u = ca.SX.sym("u", plant.q)
    if b_symbolic:
        b = ca.SX.sym("b", plant.m + 1, plant.q)
        return ca.Function("rhs", [t, x, u, b], [plant.dynamics(t, x, u, b)])
    return ca.Function("rhs", [t, x, u], [plant.dynamics(t, x, u)])


def paper_rhs(t, x, u, case=1, sign=1.0):
    y = x[0]
    beta = 1 + abs(y * np.cos(y))
    d1, d2 = (0.5 * np.sin(3 * t), 0.3 * np.sin(5 * t)) if case == 3 else (0.0, 0.0)
    dx1 = x[1] + 3 * y**2 + 1.2 * y - np.sin(y) + d1
    dx2 = y**2 - y + y * x[1] + y**3 + sign * (1.0 * beta * u[0] + 0.3 * beta * u[1]) + d2
    return np.array([dx1, dx2])


# ---------------------------------------------------------------------------
# the paper example
# ---------------------------------------------------------------------------


def test_paper_plant_structure():
    p = paper_plant()
    assert (p.n, p.rho, p.q, p.m) == (2, 2, 2, 0)
    assert p.b == ((1.0, 0.3),)
    assert p.name == "paper-example"


@pytest.mark.parametrize("case", [1, 2, 3])
def test_paper_dynamics_match_hand_rhs(case):
    fn = dynamics_fn(paper_plant(case))
    rng = np.random.default_rng(case)
    for _ in range(20):
        t = rng.uniform(0, 60)
        x = rng.uniform(-3, 3, size=2)
        u = rng.uniform(-10, 10, size=2)
        got = np.array(fn(t, x, u)).ravel()
        np.testing.assert_allclose(got, paper_rhs(t, x, u, case), rtol=1e-12, atol=1e-12)


def test_paper_dynamics_negated_b():
    fn = dynamics_fn(paper_plant(1, negate_b=True))
    rng = np.random.default_rng(11)
    for _ in range(10):
        t, x, u = rng.uniform(0, 60), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        got = np.array(fn(t, x, u)).ravel()
        np.testing.assert_allclose(got, paper_rhs(t, x, u, 1, -1.0), rtol=1e-12, atol=1e-12)


def test_paper_known_functions():
    known = paper_plant().known
    y = ca.SX.sym("y")
    fn = ca.Function("k", [y], [known.phi0(y), known.F(y), known.beta(y)])
    for yv in (-2.0, 0.0, 0.4, 3.3):
        phi0, F, beta = (np.array(v) for v in fn(yv))
        np.testing.assert_array_equal(phi0, 0.0)
        np.testing.assert_allclose(F, [[0.0, 0.0], [0.0, yv]], rtol=1e-15)
        np.testing.assert_allclose(beta.ravel(), [1 + abs(yv * np.cos(yv))] * 2, rtol=1e-14)


# ---------------------------------------------------------------------------
# a general plant: n = 4, rho = 2 (m = 2), q = 2
# ---------------------------------------------------------------------------

B4 = [[2.0, 1.0], [3.0, 2.0], [1.0, 1.0]]  # B_1 = (s+1)(s+2), B_2 = (s+1)^2


def general_plant() -> Plant:
    return Plant(
        n=4,
        rho=2,
        q=2,
        b=B4,
        f=["y^2", "sin(y)", "0.5*y^3", "-y"],
        phi0=["0.1*y", 0.0, "cos(y)", 1.5],
        F=[
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [0, "y", 0, 0],
            [0, "y^2", "sin(y)", 0],
        ],
        beta=["2 + cos(y)", "-(1 + y^2)"],
        disturbance=["0.1*sin(t)*x2", 0.0, "0.2*cos(2*t)", "0.05*x3*x4"],
        name="general",
    )


def general_rhs(t, x, u):
    y = x[0]
    n = 4
    dx = np.zeros(n)
    dx[:-1] = x[1:]  # A x
    dx += np.array([0.1 * y, 0.0, np.cos(y), 1.5])  # phi0
    dx += np.array([y**2, np.sin(y), 0.5 * y**3, -y])  # f
    F = np.zeros((n, n))
    F[2, 1] = y
    F[3, 1] = y**2
    F[3, 2] = np.sin(y)
    dx += F @ x
    dx += np.array([0.1 * np.sin(t) * x[1], 0.0, 0.2 * np.cos(2 * t), 0.05 * x[2] * x[3]])
    beta = np.array([2 + np.cos(y), -(1 + y**2)])
    b = np.array(B4)
    for i in range(3):  # b_i enters 1-based row n - i, i.e. 0-based row n - i - 1
        dx[n - i - 1] += sum(b[i, k] * beta[k] * u[k] for k in range(2))
    return dx


def test_general_dynamics_match_hand_rhs():
    plant = general_plant()
    assert plant.m == 2
    fn = dynamics_fn(plant)
    rng = np.random.default_rng(42)
    for _ in range(25):
        t = rng.uniform(0, 20)
        x = rng.uniform(-2, 2, size=4)
        u = rng.uniform(-4, 4, size=2)
        np.testing.assert_allclose(
            np.array(fn(t, x, u)).ravel(), general_rhs(t, x, u), rtol=1e-12, atol=1e-12
        )


def test_input_enters_rows_rho_to_n():
    """With everything else zero, u enters rows rho..n (1-based) with b_m first."""
    plant = Plant(n=4, rho=2, q=1, b=[[2.0], [3.0], [1.0]])
    fn = dynamics_fn(plant)
    got = np.array(fn(0.0, np.zeros(4), [1.0])).ravel()
    np.testing.assert_allclose(got, [0.0, 1.0, 3.0, 2.0], rtol=0, atol=0)
    assert [plant.known.input_row(i) for i in range(3)] == [3, 2, 1]


def test_dynamics_with_symbolic_b():
    plant = general_plant()
    fn_sym = dynamics_fn(plant, b_symbolic=True)
    b_other = np.array([[1.0, 0.5], [2.0, 1.0], [1.0, 0.5]])
    rng = np.random.default_rng(3)
    for _ in range(5):
        t, x, u = rng.uniform(0, 5), rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 2)
        got = np.array(fn_sym(t, x, u, b_other)).ravel()
        y = x[0]
        beta = np.array([2 + np.cos(y), -(1 + y**2)])
        expected = general_rhs(t, x, u)
        for i in range(3):  # swap the true b for b_other
            expected[4 - i - 1] += (b_other[i] - np.array(B4)[i]) @ (beta * u)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_callable_functions():
    plant = Plant(
        n=2,
        rho=2,
        q=1,
        b=[[2.0]],
        f=lambda y: [ca.sin(y), y**2],
        beta=lambda y: [3 + ca.cos(y)],
    )
    fn = dynamics_fn(plant)
    t, x, u = 0.3, np.array([0.7, -1.1]), np.array([0.9])
    expected = [x[1] + np.sin(x[0]), x[0] ** 2 + 2.0 * (3 + np.cos(x[0])) * u[0]]
    np.testing.assert_allclose(np.array(fn(t, x, u)).ravel(), expected, rtol=1e-13)


def test_defaults_are_zero_functions_and_unit_beta():
    plant = Plant(n=3, rho=3, q=2, b=[[1.0, 0.5]])
    fn = dynamics_fn(plant)
    x, u = np.array([0.4, -0.2, 1.3]), np.array([2.0, -1.0])
    expected = [x[1], x[2], 1.0 * u[0] + 0.5 * u[1]]
    np.testing.assert_allclose(np.array(fn(1.0, x, u)).ravel(), expected, rtol=1e-14)


# ---------------------------------------------------------------------------
# known model
# ---------------------------------------------------------------------------


def test_known_exposes_only_designer_information():
    plant = general_plant()
    known = plant.known
    assert isinstance(known, KnownModel)
    assert {f.name for f in dataclasses.fields(known)} == {"n", "rho", "q", "phi0", "F", "beta"}
    for hidden in ("f", "b", "disturbance"):
        assert not hasattr(known, hidden)
    assert (known.n, known.rho, known.q, known.m) == (4, 2, 2, 2)
    assert known.phi0 is plant.phi0
    assert known.F is plant.F
    assert known.beta is plant.beta


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


def field_of(**kwargs) -> str:
    with pytest.raises(ConfigError) as exc:
        Plant(**kwargs)
    return exc.value.field


def test_rho_greater_than_n():
    assert field_of(n=2, rho=3, q=1, b=[[1.0]]) == "plant.rho"


def test_rho_less_than_two():
    assert field_of(n=3, rho=1, q=1, b=[[1.0], [1.0], [1.0]]) == "plant.rho"


def test_n_too_small_and_non_integers():
    assert field_of(n=1, rho=1, q=1, b=[[1.0]]) == "plant.n"
    assert field_of(n=2.0, rho=2, q=1, b=[[1.0]]) == "plant.n"
    assert field_of(n=2, rho=True, q=1, b=[[1.0]]) == "plant.rho"
    assert field_of(n=2, rho=2, q=0, b=[[1.0]]) == "plant.q"


@pytest.mark.parametrize(
    ("n", "rho", "q", "b"),
    [
        (2, 2, 1, [[1.0], [1.0]]),  # too many rows for m = 0
        (3, 2, 1, [[1.0]]),  # m = 1 needs two rows
        (2, 2, 1, [1.0]),  # 1-D
        (2, 2, 1, "1"),  # a string
    ],
)
def test_wrong_b_shape(n, rho, q, b):
    assert field_of(n=n, rho=rho, q=q, b=b) == "plant.b"


def test_non_finite_b():
    assert field_of(n=2, rho=2, q=1, b=[[np.nan]]) == "plant.b"


def test_non_hurwitz_numerator():
    # n = 3, rho = 2: B(s) = b0 + b1 s = -1 + s has a root at s = +1
    with pytest.raises(ConfigError) as exc:
        Plant(n=3, rho=2, q=1, b=[[-1.0], [1.0]])
    assert exc.value.field == "plant.b"
    assert "Hurwitz" in exc.value.reason


def test_non_hurwitz_second_order_numerator():
    # B(s) = s^2 + 1 has roots on the imaginary axis (not strictly Hurwitz)
    assert field_of(n=4, rho=2, q=1, b=[[1.0], [0.0], [1.0]]) == "plant.b"


def test_combined_numerator_not_hurwitz():
    # B_1 = 1 + s and B_2 = -(3 + s) are each Hurwitz; the sum -2 + 0 s is not
    with pytest.raises(ConfigError) as exc:
        Plant(n=3, rho=2, q=2, b=[[1.0, -3.0], [1.0, -1.0]])
    assert exc.value.field == "plant.b"
    assert "combined" in exc.value.reason


def test_ragged_b_names_the_row():
    assert field_of(n=3, rho=2, q=2, b=[[1.0, 0.3], [1.0]]) == "plant.b[1]"
    assert field_of(n=2, rho=2, q=2, b=[[1.0]]) == "plant.b[0]"  # too few columns
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=2, b=[[1.0, 0.3, 0.2]])
    assert (exc.value.field, exc.value.reason) == (
        "plant.b[0]",
        "expected 2 entries (q = 2), got 3",
    )
    assert field_of(n=2, rho=2, q=2, b=[[1.0, 0.3], [1.0, 0.3]]) == "plant.b"  # rows: the shape


def test_zero_leading_gain():
    assert field_of(n=2, rho=2, q=2, b=[[1.0, 0.0]]) == "plant.b[0][1]"
    assert field_of(n=3, rho=2, q=1, b=[[1.0], [0.0]]) == "plant.b[1][0]"


@pytest.mark.parametrize(
    ("beta", "field"),
    [
        (["y"], "plant.beta[0]"),
        (["sin(y)"], "plant.beta[0]"),
        ([0.0], "plant.beta[0]"),
        (["cos(y)"], "plant.beta[0]"),
    ],
)
def test_beta_crossing_zero(beta, field):
    assert field_of(n=2, rho=2, q=1, b=[[1.0]], beta=beta) == field


def test_beta_second_actuator_crossing_zero():
    assert field_of(n=2, rho=2, q=2, b=[[1.0, 1.0]], beta=["1", "y - 0.3"]) == "plant.beta[1]"


def test_beta_not_finite():
    assert field_of(n=2, rho=2, q=1, b=[[1.0]], beta=["1/y^2"]) == "plant.beta[0]"


@pytest.mark.parametrize(
    ("F", "field"),
    [
        ([[0, "y"], [0, 0]], "plant.F[0][1]"),  # above the diagonal
        ([[0, 0], ["y", 0]], "plant.F[1][0]"),  # first column
        ([[1.0, 0], [0, 0]], "plant.F[0][0]"),  # first row
    ],
)
def test_F_structure(F, field):
    assert field_of(n=2, rho=2, q=1, b=[[1.0]], F=F) == field


def test_F_strictly_upper_entry_in_larger_plant():
    F = [[0, 0, 0], [0, 0, "y"], [0, 0, 0]]
    assert field_of(n=3, rho=3, q=1, b=[[1.0]], F=F) == "plant.F[1][2]"


def test_f_depending_on_t_string():
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=["t*y", 0.0])
    assert exc.value.field == "plant.f[0]"


def test_f_depending_on_t_callable():
    t = ca.SX.sym("t")
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=lambda y: [t * y, 0.0])
    assert exc.value.field == "plant.f"


@pytest.mark.parametrize("key", ["f", "phi0", "beta"])
def test_unknown_variable_in_expression(key):
    spec = ["z + y", 1.0] if key != "beta" else ["1 + z^2"]
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], **{key: spec})
    assert exc.value.field == f"plant.{key}[0]"
    assert "z" in exc.value.reason


def test_syntax_error_in_expression():
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=["sin(y", 0.0])
    assert exc.value.field == "plant.f[0]"


def test_disturbance_unknown_variable():
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], disturbance=["u1", 0.0])
    assert exc.value.field == "plant.disturbance[0]"


def test_wrong_number_of_entries():
    with pytest.raises(ConfigError) as exc:
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=["y"])
    assert exc.value.field == "plant.f"


# ---------------------------------------------------------------------------
# named coefficients ([parameters])
# ---------------------------------------------------------------------------


def coefficient_plant(**kw) -> Plant:
    """Eq. (63) with its coefficients named; ``k`` scales the known F(y)."""
    params = {"a1": 1.2, "a2": 1.0, "a3": 1.0, "a4": 1.0, "s": 1.0, "k": 1.0} | kw
    return Plant(
        n=2,
        rho=2,
        q=2,
        b=[[1.0, 0.3]],
        f=["s*3*y^2 + a1*y - a2*sin(y)", "s*y^3 + a3*y^2 - a4*y"],
        F=[[0.0, 0.0], [0.0, "k*y"]],
        beta=["1 + abs(y*cos(y))"] * 2,
        parameters=params,
    )


def test_named_coefficients_give_the_paper_plant_and_their_values_enter():
    rng = np.random.default_rng(3)
    nominal, paper = dynamics_fn(coefficient_plant()), dynamics_fn(paper_plant(1))
    for _ in range(5):
        t, x, u = rng.uniform(0, 9), rng.normal(size=2), rng.normal(size=2)
        np.testing.assert_allclose(np.array(nominal(t, x, u)), np.array(paper(t, x, u)), rtol=1e-14)
    # other values: the hand-written right-hand side with a1 = 2, a4 = 0.1, s = 5, k = 3
    fn = dynamics_fn(coefficient_plant(a1=2.0, a4=0.1, s=5.0, k=3.0))
    y, x2 = 0.7, -0.4
    beta = 1 + abs(y * np.cos(y))
    want = [
        x2 + 5 * 3 * y**2 + 2.0 * y - np.sin(y),
        5 * y**3 + y**2 - 0.1 * y + 3 * y * x2 + beta * 1.0 + 0.3 * beta * 2.0,
    ]
    np.testing.assert_allclose(np.array(fn(0.0, [y, x2], [1.0, 2.0])).ravel(), want, rtol=1e-14)


def test_symbolic_coefficients_replace_the_values():
    plant = coefficient_plant()
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    syms = {k: ca.SX.sym(f"parameters.{k}") for k in plant.parameters}
    rhs = plant.dynamics(t, x, u, parameters=syms)
    names = {s.name() for s in ca.symvar(rhs)}
    assert {f"parameters.{k}" for k in plant.parameters} <= names
    fn = ca.Function("rhs", [t, x, u, *syms.values()], [rhs])
    vals = {"a1": 2.0, "a2": 1.0, "a3": 1.0, "a4": 0.1, "s": 5.0, "k": 3.0}
    got = fn(0.0, [0.7, -0.4], [1.0, 2.0], *[vals[k] for k in syms])
    want = dynamics_fn(coefficient_plant(**vals))(0.0, [0.7, -0.4], [1.0, 2.0])
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-14)


def test_known_model_gets_only_the_coefficients_of_known_functions():
    plant = coefficient_plant(k=2.5)
    known = plant.known
    assert known.F.parameters == {"k": 2.5}  # F(y) is known, so is its coefficient
    assert known.phi0.parameters == {} and known.beta.parameters == {}
    y = ca.SX.sym("y")
    for fn in (known.phi0, known.F, known.beta):  # numbers, nothing symbolic but y
        assert {s.name() for s in ca.symvar(ca.vec(fn(y)))} <= {"y"}
    assert float(known.F.numeric(2.0)[1, 1]) == 5.0
    assert plant.f.parameters["a1"] == 1.2  # the truth keeps them all


def test_unused_coefficient_warns_and_unknown_name_is_refused():
    from arftc._validation import ExpressionWarning

    with pytest.warns(ExpressionWarning, match=r"parameters\.zz: is used by no expression"):
        coefficient_plant(zz=1.0)
    with pytest.raises(ConfigError) as info:
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=["a9*y", 0.0], parameters={"a1": 1.0})
    assert info.value.field == "plant.f[0]"
    assert "unknown identifier 'a9'" in info.value.reason and "[parameters]" in info.value.reason


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("sin", "function"),
        ("pi", "constant"),
        ("y", "variable"),
        ("t", "variable"),
        ("x3", "variable"),
        ("1a", "letters"),
        ("a-b", "letters"),
    ],
)
def test_coefficient_names_may_not_clash_with_the_grammar(name, why):
    with pytest.raises(ConfigError) as info:
        Plant(n=2, rho=2, q=1, b=[[1.0]], parameters={name: 1.0})
    assert info.value.field == f"parameters.{name}" and why in info.value.reason


def test_coefficient_values_must_be_finite_numbers():
    for bad in (float("nan"), "1", True):
        with pytest.raises(ConfigError, match="parameters.a"):
            Plant(n=2, rho=2, q=1, b=[[1.0]], f=["a*y", 0.0], parameters={"a": bad})


def test_lifted_known_model_takes_its_coefficients_from_runtime_parameters():
    from arftc.core.parameters import RuntimeParameters

    ps = RuntimeParameters("controller")
    known = coefficient_plant(k=2.5).known
    lifted = known.lifted(ps)
    assert ps.names == ("controller.known.k",) and ps.values.tolist() == [2.5]
    y = ca.SX.sym("y")
    fn = ca.Function("F", [y, ps.symbols], [lifted.F(y)])
    assert float(fn(2.0, 4.0)[1, 1]) == 8.0  # k * y at the parameter's value, not 2.5
    assert paper_plant(1).known.lifted(ps) == paper_plant(1).known  # nothing to lift


def test_the_type_checkers_constructor_lists_every_field():
    """``Plant``'s ``if TYPE_CHECKING: def __init__`` (what mypy checks callers against) must
    name the dataclass's init fields, in order, with the same defaults' presence."""
    import ast
    import inspect

    import arftc.plant as mod

    tree = ast.parse(inspect.getsource(mod))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Plant")
    guard = next(n for n in cls.body if isinstance(n, ast.If))
    init = next(n for n in guard.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    args = init.args.args[1:]  # without self
    with_default = {a.arg for a in args[len(args) - len(init.args.defaults) :]}
    fields = [f for f in dataclasses.fields(Plant) if f.init]
    assert [a.arg for a in args] == [f.name for f in fields]
    has_default = {
        f.name
        for f in fields
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    }
    assert with_default == has_default
