"""Runtime parameters: every design constant is an input of one compiled structure."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from arftc import RBFNetwork, Sinusoid
from arftc.blocks.dynamic_gain import DynamicGain
from arftc.blocks.sigma import SwitchingSigma
from arftc.controllers.arftc import ARFTC
from arftc.controllers.rac import RAC
from arftc.core.parameters import RuntimeParameters, symbolic_copy
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.closed_loop import ClosedLoop


def test_names_values_and_symbols_line_up():
    ps = RuntimeParameters("controller")
    c = ps.vector("c", [1.0, 12.0])
    k = ps.scalar("r_psi", 1.5)
    assert ps.names == ("controller.c[0]", "controller.c[1]", "controller.r_psi")
    assert ps.values.tolist() == [1.0, 12.0, 1.5]
    assert ps.symbols.numel() == 3 and len(ps) == 3
    f = ca.Function("f", [ps.symbols], [c[1] * k])
    assert float(f(ps.values)) == 18.0


def test_lift_replaces_only_the_named_fields_and_keeps_the_original():
    sig = SwitchingSigma(sigma0=0.2, M=4.0, smooth=False)
    ps = RuntimeParameters("controller")
    lifted = ps.lift(sig, "sigma", ("sigma0", "M"))
    assert ps.names == ("controller.sigma.sigma0", "controller.sigma.M")
    assert lifted.smooth is False and sig.M == 4.0  # structure kept, original untouched
    s = ca.SX.sym("s")
    f = ca.Function("f", [s, ps.symbols], [lifted(s)])
    for v in (1.0, 5.0, 7.0, 9.0):
        assert float(f(v, ps.values)) == pytest.approx(sig(v), abs=1e-15)
    rbf = RBFNetwork([0.0, 1.0], [0.5, 2.0])
    ps2 = RuntimeParameters()
    lr = ps2.lift(rbf, "rbf[0]", ("centers", "widths"))
    assert isinstance(lr.centers, tuple) and len(lr.centers) == 2
    y = ca.SX.sym("y")
    g = ca.Function("g", [y, ps2.symbols], [lr.basis(y)])
    np.testing.assert_allclose(np.asarray(g(0.3, ps2.values)).ravel(), rbf.basis(0.3), rtol=1e-15)


def test_symbolic_copy_keeps_derived_attributes():
    dg = DynamicGain(kappa=0.7, gamma="2*y^2")
    cp = symbolic_copy(dg, kappa=ca.SX.sym("kappa"))
    assert cp._gamma_fn is dg._gamma_fn and dg.kappa == 0.7  # type: ignore[attr-defined]


def _loops():
    """Pairs of loops that differ in design constants only (and must share a structure)."""
    base = paper_scenario(3)
    ctrl = base.controller
    assert isinstance(ctrl, ARFTC)
    prm = ctrl.params
    changed = replace(
        prm,
        c=(2.0, 7.0),
        d=0.8,
        delta=(0.3, 0.9),
        gamma_mu=10.0,
        gamma_W=0.1,
        r_psi=0.4,
        sigma_psi=0.0,
        sigma=replace(prm.sigma, sigma0=0.3, M=5.0),
        dynamic_gain=replace(prm.dynamic_gain, kappa=2.0),
        q=(3.0, 2.0),
    )
    rbf = tuple(RBFNetwork(np.asarray(r.centers) + 0.1, 0.7) for r in ctrl.rbf if r is not None)
    a = base.loop
    b = ClosedLoop(
        base.plant,
        ARFTC(ctrl.model, rbf, changed, ctrl.stuck_basis),
        Sinusoid(0.8, 0.9, phase=0.2),
        base.faults,
    )
    rac = paper_scenario(3, controller="RAC")
    rctrl = rac.controller
    assert isinstance(rctrl, RAC)
    rprm = replace(rctrl.params, gamma_rho=3.0, sign=-1, c=4.0, Gamma=(0.2,) * 55)
    r2 = ClosedLoop(
        rac.plant, RAC(rctrl.model, rctrl.rbf, rprm, rctrl.stuck_basis), rac.reference, rac.faults
    )
    return [(a, b), (rac.loop, r2)]


@pytest.mark.parametrize("pair", [0, 1], ids=["ARFTC", "RAC"])
def test_new_constants_share_the_structure_and_enter_through_P(pair):
    a, b = _loops()[pair]
    assert a.structure_key == b.structure_key
    assert a.outputs_key == b.outputs_key
    assert a.parameter_names == b.parameter_names
    assert len(a.parameter_names) == a.n_params == a.parameters(0.0).size
    rng = np.random.default_rng(3)
    X = a.initial_state([0.1, 0.9]) + 0.05 * rng.standard_normal(a.layout.size)
    for t in (0.5, 35.0):
        Pa, Pb = a.parameters(t), b.parameters(t)
        # one function: loop a's right-hand side at loop b's P is loop b's right-hand side
        np.testing.assert_array_equal(np.asarray(a.rhs(t, X, Pb)), np.asarray(b.rhs(t, X, Pb)))
        assert not np.allclose(np.asarray(a.rhs(t, X, Pa)), np.asarray(a.rhs(t, X, Pb)))
    # the values differ exactly where a constant was changed, and are named by key path
    diff = {n for n, u, v in zip(a.parameter_names, Pa, Pb, strict=True) if u != v}
    assert all(n.startswith(("controller.", "reference.")) for n in diff)
    if pair == 0:
        for key in (
            "controller.c[0]",
            "controller.delta[1]",
            "controller.sigma.M",
            "controller.dynamic_gain.kappa",
            "controller.q[0]",
            "controller.rbf[1].widths[3]",
            "controller.r_psi",
            "reference.amplitude",
        ):
            assert key in diff, key
        mu = [n for n in a.parameter_names if n.startswith("controller.Gamma[")]
        assert len(mu) == a.controller.filters.n_theta
    else:
        assert {"controller.gamma_rho", "controller.sign", "controller.c[1]"} <= diff


def test_reference_values_match_the_numeric_reference():
    a, b = _loops()[0]
    fn, names = b.outputs
    X = b.initial_state([0.0, 1.0])
    for t in (0.0, 1.3, 7.7):
        out = dict(zip(names, fn(t, X, b.parameters(t)), strict=True))
        assert float(out["y_r"]) == pytest.approx(float(b.reference(t)[0, 0]), abs=1e-14)


def _names(ctrl) -> list[str]:
    return list(ctrl.expressions().param_names)


def test_every_design_constant_is_named_by_its_key_path():
    """The exact list: a renamed or dropped constant would leave P unaddressable by key."""
    sc = paper_scenario(2)
    ctrl = sc.controller
    names = _names(ctrl)
    p = ctrl.filters.n_theta
    centres = [
        f"controller.rbf[{i}].{k}[{j}]"
        for i in (0, 1)
        for j in range(25)
        for k in ("centers", "widths")
    ]
    expected = (
        centres
        + ["controller.q[0]", "controller.q[1]"]
        + ["controller.c[0]", "controller.c[1]", "controller.d[0]", "controller.d[1]"]
        + [f"controller.Gamma[{i}]" for i in range(p)]
        + ["controller.delta[0]", "controller.delta[1]", "controller.r_psi", "controller.sigma_psi"]
        + ["controller.sigma.sigma0", "controller.sigma.M", "controller.dynamic_gain.kappa"]
    )
    assert sorted(names) == sorted(expected) and len(names) == len(set(names))
    values = dict(zip(names, ctrl.expressions().param_values, strict=True))
    prm = ctrl.params
    assert values["controller.r_psi"] == prm.r_psi
    assert values["controller.sigma_psi"] == prm.sigma_psi
    assert values["controller.sigma.M"] == prm.sigma.M
    assert values["controller.dynamic_gain.kappa"] == prm.dynamic_gain.kappa
    assert values["controller.delta[1]"] == ctrl._delta[1]  # type: ignore[attr-defined]
    assert values["controller.rbf[1].widths[24]"] == ctrl.rbf[1].widths[24]
    rac = paper_scenario(2, controller="RAC").controller
    rnames = _names(rac)
    assert {"controller.gamma_rho", "controller.sign"} <= set(rnames)
    assert sorted(rnames) == sorted(
        expected[: len(expected) - 7] + ["controller.gamma_rho", "controller.sign"]
    )
    rvalues = dict(zip(rnames, rac.expressions().param_values, strict=True))
    assert rvalues["controller.sign"] == rac.params.sign
    assert rvalues["controller.gamma_rho"] == rac.params.gamma_rho


def test_a_known_zero_function_has_no_network_and_no_parameters():
    """``rbf[i] = None`` (f_i known to be 0): nothing to lift for that entry."""
    sc = paper_scenario(1)
    ctrl = sc.controller
    assert isinstance(ctrl, ARFTC)
    one = ARFTC(ctrl.model, (ctrl.rbf[0], None), ctrl.params, ctrl.stuck_basis)
    names = _names(one)
    assert not any(n.startswith("controller.rbf[1]") for n in names)
    assert sum(n.startswith("controller.rbf[0]") for n in names) == 50
    loop = ClosedLoop(sc.plant, one, sc.reference, sc.faults)
    X = loop.initial_state([0.0, 1.0])
    assert np.all(np.isfinite(np.asarray(loop.rhs(0.3, X, loop.parameters(0.3)))))


@pytest.mark.parametrize("cls", [ARFTC, RAC])
def test_known_coefficients_are_runtime_parameters_of_the_controller(cls):
    """F(y) = [[0, 0], [0, k y]], phi0 = (0, c y), beta_1 = (1 + g |y cos y|) with named k, c, g:
    the controller built with k = 2, c = 0.5, g = 1 and its parameter vector set to k = 3,
    c = -0.2, g = 0.4 gives the law of the controller built with those numbers written out."""
    from arftc.plant import Plant

    def plant(F: str, phi: str, beta: str, **params: float) -> Plant:
        return Plant(
            n=2,
            rho=2,
            q=2,
            b=[[1.0, 0.3]],
            f=["3*y^2", "y^3"],
            phi0=[0.0, phi],
            F=[[0.0, 0.0], [0.0, F]],
            beta=[beta, "1 + abs(y*cos(y))"],
            parameters=params,
        )

    sc = paper_scenario(2)
    prm = (
        RAC.__dataclass_fields__["params"].default_factory() if cls is RAC else sc.controller.params
    )
    rbf = [RBFNetwork.grid(-4, 4, 5, 1.0)] * 2
    named = plant("k*y", "c*y", "1 + g*abs(y*cos(y))", k=2.0, c=0.5, g=1.0)
    ctrl = cls(named.known, rbf, prm, ("0.5*sin(t)",))
    literal = cls(plant("3*y", "-0.2*y", "1 + 0.4*abs(y*cos(y))").known, rbf, prm, ("0.5*sin(t)",))
    e, e_lit = ctrl.expressions(), literal.expressions()
    names = e.param_names
    assert [n for n in names if ".known." in n] == [
        "controller.known.c",
        "controller.known.g",
        "controller.known.k",
    ]
    p = np.array(e.param_values, dtype=float)
    for key, v in (("c", -0.2), ("g", 0.4), ("k", 3.0)):
        assert p[names.index(f"controller.known.{key}")] == {"c": 0.5, "g": 1.0, "k": 2.0}[key]
        p[names.index(f"controller.known.{key}")] = v
    fn = e.function("c", [e.derivative, e.commands], parametric=True)
    ref = e_lit.function("c", [e_lit.derivative, e_lit.commands])
    rng = np.random.default_rng(4)
    for _ in range(3):
        t, y = rng.uniform(0, 5), rng.normal()
        yr, s = rng.normal(size=3), rng.normal(size=e.state_flat.numel()) * 0.3
        got, want = fn(t, y, yr, s, p), ref(t, y, yr, s)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)
