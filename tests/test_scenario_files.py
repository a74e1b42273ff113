"""Scenario files: TOML round trip of every built-in, validation of bad files, overrides."""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner

from arftc.cli import main
from arftc.config import (
    ScenarioError,
    apply_overrides,
    load_scenario,
    scenario_from_dict,
    scenario_schema,
    scenario_to_dict,
)
from arftc.plant import Plant
from arftc.scenarios.builtin import BUILTIN, get_builtin

DATA = Path(__file__).parent / "invalid_scenarios"


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


def no_traceback(res) -> None:  # type: ignore[no-untyped-def]
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception


@pytest.fixture(scope="module")
def base() -> dict[str, Any]:
    """A valid resolved document (paper Case 2: one stuck actuator) to mutate."""
    return scenario_to_dict(get_builtin("paper-case2-v1"))


# ---------------------------------------------------------------------------------------------
# Round trip
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sid", list(BUILTIN))
def test_show_round_trip_of_every_builtin(sid: str, tmp_path: Path) -> None:
    res = invoke("show", sid)
    assert res.exit_code == 0, res.output
    path = tmp_path / f"{sid}.toml"
    path.write_text(res.stdout)
    expected = scenario_to_dict(get_builtin(sid))
    assert tomllib.loads(res.stdout) == expected
    reloaded = load_scenario(path)
    assert scenario_to_dict(reloaded) == expected
    assert reloaded.id == sid
    # showing the file again gives the same text; --out writes it
    again = invoke("show", str(path))
    assert again.exit_code == 0 and again.stdout == res.stdout
    out = tmp_path / "out.toml"
    assert invoke("show", sid, "--out", str(out)).exit_code == 0
    assert out.read_text() == res.stdout
    assert invoke("validate", str(path)).output.strip() == f"ok: {path}"


def test_reloaded_case2_simulates_like_the_builtin(tmp_path: Path) -> None:
    path = tmp_path / "case2.toml"
    assert invoke("show", "paper-case2-v1", "--out", str(path)).exit_code == 0
    outdir = tmp_path / "res"
    res = invoke(
        "run",
        str(path),
        "--out",
        str(outdir),
        "--set",
        "simulation.t_final=31",
        "--set",
        "outputs.figure=false",
        "--set",
        'outputs.formats=["npz", "json"]',
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in outdir.iterdir()) == ["paper-case2-v1.json", "paper-case2-v1.npz"]
    data = np.load(outdir / "paper-case2-v1.npz")
    sc = get_builtin("paper-case2-v1")
    ref = sc.run(options=replace(sc.options, t_final=31.0))
    assert ref.t[-1] == pytest.approx(31.0) and data["t"][-1] == pytest.approx(31.0)
    assert np.allclose(data["t"], ref.t)
    assert np.allclose(data["y"], ref["y"])
    assert np.allclose(data["u"], ref["u"])  # the stuck fault at 30 s is in both


def test_minimal_file_gets_every_default(tmp_path: Path) -> None:
    path = tmp_path / "min.toml"
    path.write_text(
        '[plant]\nn = 2\nrho = 2\nq = 2\nb = [[1.0, 0.3]]\nf = ["y^2", 0]\n\n'
        '[[faults]]\ntype = "loss_of_effectiveness"\nactuator = 2\nonset = 5\neta = 0.5\n'
    )
    sc = load_scenario(path)
    d = scenario_to_dict(sc)
    assert d["id"] == "min"
    assert d["plant"]["beta"] == [1.0, 1.0] and d["plant"]["F"] == [[0.0, 0.0], [0.0, 0.0]]
    assert d["x0"] == [0.0, 0.0]
    assert d["controller"]["type"] == "ARFTC"
    assert d["controller"]["q"] == [2.0, 1.0]  # (s + 1)^2
    assert d["controller"]["rbf"] == [{"low": -4.0, "high": 4.0, "nodes": 25, "width": 1.0}] * 2
    assert d["simulation"]["t_final"] == 60.0 and d["simulation"]["method"] == "cvodes"
    assert d["outputs"] == {"formats": ["npz", "mat", "csv", "json"], "figure": True}
    # actuators are 1-based in files, 0-based in the library
    assert d["faults"][0]["actuator"] == 2 and sc.faults.faults[0].actuator == 1
    assert scenario_to_dict(scenario_from_dict(tomllib.loads(tomli_w.dumps(d)))) == d


def test_stuck_basis_defaults_to_the_fault_signals(base: dict[str, Any]) -> None:
    d = copy.deepcopy(base)
    del d["controller"]["stuck_basis"]
    d["faults"][0]["signals"] = ["sin(2*t)"]
    assert scenario_to_dict(scenario_from_dict(d))["controller"]["stuck_basis"] == ["sin(2*t)"]


def test_grid_and_centre_networks_and_none(base: dict[str, Any]) -> None:
    d = copy.deepcopy(base)
    d["controller"]["rbf"] = [{"centers": [-1.0, 0.0, 2.0], "widths": 0.7}, "none"]
    out = scenario_to_dict(scenario_from_dict(d))
    assert out["controller"]["rbf"] == [
        {"centers": [-1.0, 0.0, 2.0], "widths": [0.7, 0.7, 0.7]},
        "none",
    ]
    assert out["controller"]["theta_hat0"]["W"] == 0.0


def test_rac_and_other_references_round_trip(base: dict[str, Any]) -> None:
    refs = [
        {"type": "sum_of_sinusoids", "amplitudes": [1.0, 0.2], "omegas": [0.5, 2.0]},
        {"type": "smooth_steps", "times": [5.0, 20.0], "heights": [1.0, -0.5], "tau": 0.3},
        {"type": "polynomial", "coefficients": [0.0, 0.1]},
        {"type": "expression", "expression": "sin(0.5*t) + 0.1*cos(t)"},
    ]
    for ref in refs:
        d = copy.deepcopy(base)
        d["reference"] = ref
        d["controller"] = {"type": "RAC", "sign": -1, "l": 2.0}
        d["faults"].append({"type": "healthy", "actuator": 1, "onset": 40.0})
        out = scenario_to_dict(scenario_from_dict(d))
        assert out["reference"]["type"] == ref["type"]
        assert out["controller"]["sign"] == -1 and out["controller"]["gamma_rho"] == 1.0
        assert out["faults"][1] == {
            "type": "healthy",
            "actuator": 1,
            "onset": 40.0,
            "outside_class": False,  # every default is written
        }
        text = tomli_w.dumps(out)
        assert scenario_to_dict(scenario_from_dict(tomllib.loads(text))) == out


def test_python_callables_cannot_be_written() -> None:
    sc = get_builtin("paper-case1-v1")
    p = sc.plant
    plant = Plant(p.n, p.rho, p.q, p.b, f=lambda y: [y**2, 0], F=p.F, beta=p.beta)
    with pytest.raises(ScenarioError, match=r"plant\.f"):
        scenario_to_dict(replace(sc, plant=plant))


def test_a_scenario_a_file_could_not_hold_is_refused_by_key() -> None:
    sc = replace(get_builtin("paper-case1-v1"), id="../etc/x")  # Python accepts any ID
    with pytest.raises(ScenarioError) as info:
        scenario_to_dict(sc)
    assert info.value.lines() == [
        "../etc/x: id: '../etc/x' is not allowed: use letters, digits, '.', '_' and '-'"
    ]


# ---------------------------------------------------------------------------------------------
# TOML writing (tomli-w): what scenario_toml relies on
# ---------------------------------------------------------------------------------------------


def test_toml_writer_round_trips_tricky_values() -> None:
    doc = {
        "s": 'quote " backslash \\ newline \n tab \t bell \x07 del \x7f unicode \u00e9 \U0001f600',
        "a b": 1,
        "ключ": True,
        "ints": [0, -1, 2**62],
        "floats": [0.1, -0.0, 1e16, 1e-300, 5e-324, 1.5e300, 3.141592653589793],
        "infs": [math.inf, -math.inf],
        "nested": [[1.0, "y"], [], [[2]]],
        "inline": [{"a": 1, "b": {"c": [1, 2]}}, "none", {}],
        "empty": [],
        "t": {"x": 1, "sub": {"y": "z"}, "aot": [{"k": 1}, {"k": 2, "deep": {"v": 3.0}}]},
        "aot": [{"name": "first", "tbl": {"q": 1}}, {"name": "second"}],
        "empty_table": {},
    }
    text = tomli_w.dumps(doc)
    assert tomllib.loads(text) == doc
    nan = tomllib.loads(tomli_w.dumps({"v": math.nan, "w": [math.nan]}))
    assert math.isnan(nan["v"]) and math.isnan(nan["w"][0])


@pytest.mark.parametrize("bad", [{"v": None}, {"v": object()}, {"v": [1, None]}, {1: 2}])
def test_toml_writer_refuses_what_toml_cannot_hold(bad: dict) -> None:
    with pytest.raises(TypeError):
        tomli_w.dumps(bad)


# ---------------------------------------------------------------------------------------------
# Invalid files: a table of distinct mistakes
# ---------------------------------------------------------------------------------------------


def _set(path: str, value: Any):  # type: ignore[no-untyped-def]
    def mutate(d: dict[str, Any]) -> None:
        node, last = _walk(d, path)
        node[last] = value

    return mutate


def _delete(path: str):  # type: ignore[no-untyped-def]
    def mutate(d: dict[str, Any]) -> None:
        node, last = _walk(d, path)
        del node[last]

    return mutate


def _walk(d: dict[str, Any], path: str) -> tuple[Any, Any]:
    segs: list[Any] = []
    for part in path.split("."):
        name, *idx = re.split(r"\[|\]\[|\]", part.rstrip("]")) if "[" in part else [part]
        segs.append(name)
        segs.extend(int(i) for i in idx if i)
    node: Any = d
    for s in segs[:-1]:
        node = node[s]
    return node, segs[-1]


def _both(*mutations):  # type: ignore[no-untyped-def]
    def mutate(d: dict[str, Any]) -> None:
        for m in mutations:
            m(d)

    return mutate


def _third_order(b: list[list[float]]):  # type: ignore[no-untyped-def]
    """n = 3, rho = 2 (m = 1): B_k(s) = b[0][k] + b[1][k] s."""

    def mutate(d: dict[str, Any]) -> None:
        d["plant"].update(
            n=3,
            rho=2,
            b=b,
            f=["y^2", "y", 0.0],
            phi0=[0.0] * 3,
            F=[[0.0] * 3 for _ in range(3)],
            disturbance=[0.0] * 3,
        )
        d["x0"] = [0.0, 1.0, 0.0]
        d["controller"]["q"] = [3.0, 3.0, 1.0]
        d["controller"]["rbf"] = [d["controller"]["rbf"][0]] * 3

    return mutate


def _fault(**kw: Any):  # type: ignore[no-untyped-def]
    def mutate(d: dict[str, Any]) -> None:
        d["faults"].append(kw)

    return mutate


LOE = {"type": "loss_of_effectiveness", "actuator": 2, "onset": 10.0, "eta": 0.5, "eta_min": 0.2}
RAC = {"type": "RAC"}

# (name, mutation of the valid base, key path the message must name)
CASES: list[tuple[str, Any, str]] = [
    # unknown keys
    ("unknown top-level key", _set("plantt", {}), "plantt"),
    ("unknown plant key", _set("plant.gain", 1.0), "plant.gain"),
    ("misspelt reference key", _set("reference.omgea", 2.0), "reference.omgea"),
    ("unknown controller key", _set("controller.c1", 1.0), "controller.c1"),
    ("unknown simulation key", _set("simulation.tfinal", 1.0), "simulation.tfinal"),
    ("unknown fault key", _set("faults[0].valeu", 1.0), "faults[0].valeu"),
    ("unknown outputs key", _set("outputs.format", ["csv"]), "outputs.format"),
    (
        "unknown dynamic-gain key",
        _set("controller.dynamic_gain.kapa", 1.0),
        "controller.dynamic_gain.kapa",
    ),
    ("RAC-only key on ARFTC", _set("controller.gamma_rho", 1.0), "controller.gamma_rho"),
    ("ARFTC-only key on RAC", _set("controller", {**RAC, "delta": 0.5}), "controller.delta"),
    ("eta on a stuck fault", _set("faults[0].eta", 0.5), "faults[0].eta"),
    ("unknown theta block", _set("controller.theta_hat0.Z", 1.0), "controller.theta_hat0.Z"),
    ("grid and centres mixed", _set("controller.rbf[0].centers", [0.0]), "controller.rbf[0].low"),
    # missing keys
    ("missing plant", _delete("plant"), "plant"),
    ("missing plant.b", _delete("plant.b"), "plant.b"),
    ("missing plant.n", _delete("plant.n"), "plant.n"),
    ("missing fault type", _delete("faults[0].type"), "faults[0].type"),
    ("missing fault actuator", _delete("faults[0].actuator"), "faults[0].actuator"),
    # (eta has a default, 1.0, in LossOfEffectiveness; the onset has none)
    ("missing LoE onset", _fault(type="loss_of_effectiveness", actuator=2), "faults[1].onset"),
    (
        "missing polynomial coefficients",
        _set("reference", {"type": "polynomial"}),
        "reference.coefficients",
    ),
    # wrong types
    ("float order", _set("plant.n", 2.5), "plant.n"),
    ("string order", _set("plant.n", "2"), "plant.n"),
    ("boolean actuator count", _set("plant.q", True), "plant.q"),
    ("string horizon", _set("simulation.t_final", "60"), "simulation.t_final"),
    ("integer for a boolean", _set("controller.robust", 1), "controller.robust"),
    ("table for a number", _set("controller.k0", {"v": 1.0}), "controller.k0"),
    ("string x0", _set("x0", "zero"), "x0"),
    ("number for a function list", _set("plant.f", "y"), "plant.f"),
    ("boolean in a function", _set("plant.phi0[1]", False), "plant.phi0[1]"),
    ("integer id", _set("id", 7), "id"),
    ("unknown reference type", _set("reference.type", "square"), "reference.type"),
    ("unknown controller type", _set("controller.type", "LQR"), "controller.type"),
    ("unknown fault type", _set("faults[0].type", "broken"), "faults[0].type"),
    ("unknown integrator", _set("simulation.method", "euler"), "simulation.method"),
    ("unknown multistep", _set("simulation.multistep", "gear"), "simulation.multistep"),
    ("unknown output format", _set("outputs.formats", ["xlsx"]), "outputs.formats[0]"),
    ("duplicate output format", _set("outputs.formats", ["csv", "csv"]), "outputs.formats"),
    ("unknown Nussbaum function", _set("controller.nussbaum", "k3cos"), "controller.nussbaum"),
    (
        "unknown gain law",
        _set("controller.dynamic_gain.law", "fast"),
        "controller.dynamic_gain.law",
    ),
    ("unsafe id", _set("id", "../../etc/x"), "id"),
    ("rbf entry not a table", _set("controller.rbf[1]", 3.0), "controller.rbf[1]"),
    # wrong shapes
    ("b with 3 columns", _set("plant.b", [[1.0, 0.3, 0.2]]), "plant.b[0]"),
    ("b with 2 rows", _set("plant.b", [[1.0, 0.3], [1.0, 0.3]]), "plant.b"),
    ("b flat", _set("plant.b", [1.0, 0.3]), "plant.b"),
    ("f with 3 entries", _set("plant.f", ["y", "y", "y"]), "plant.f"),
    ("F with 3 columns", _set("plant.F[0]", [0.0, 0.0, 0.0]), "plant.F[0]"),
    ("F flat", _set("plant.F", [0.0, "y"]), "plant.F"),
    ("beta with 1 entry", _set("plant.beta", ["1 + y^2"]), "plant.beta"),
    ("x0 with 3 entries", _set("x0", [0.0, 1.0, 2.0]), "x0"),
    ("c with 3 values", _set("controller.c", [1.0, 2.0, 3.0]), "controller.c"),
    ("K-filter gain with 3 values", _set("controller.q", [1.0, 1.0, 1.0]), "controller.q"),
    ("one rbf for two f_i", _set("controller.rbf", ["none"]), "controller.rbf"),
    (
        "amplitudes without signals",
        _set("faults[0].amplitudes", [2.0, 1.0]),
        "faults[0].amplitudes",
    ),
    (
        "sum of sinusoids lengths",
        _set("reference", {"type": "sum_of_sinusoids", "amplitudes": [1.0, 2.0], "omegas": [1.0]}),
        "reference.omegas",
    ),
    (
        "step lengths",
        _set("reference", {"type": "smooth_steps", "times": [1.0], "heights": [1.0, 2.0]}),
        "reference.heights",
    ),
    ("Gamma of the wrong size", _set("controller.Gamma", [1.0, 1.0]), "controller.Gamma"),
    (
        "theta_hat0 of the wrong size",
        _set("controller.theta_hat0", [0.0, 1.0]),
        "controller.theta_hat0",
    ),
    (
        "theta block of the wrong size",
        _set("controller.theta_hat0.mu", [1.0, 2.0, 3.0]),
        "controller.theta_hat0.mu",
    ),
    (
        "widths per centre",
        _set("controller.rbf[0]", {"centers": [0.0, 1.0, 2.0], "widths": [1.0, 1.0]}),
        "controller.rbf[0].widths",
    ),
    # out-of-range values
    ("eta above 1", _fault(**{**LOE, "eta": 1.5}), "faults[1].eta"),
    ("eta below eta_min", _fault(**{**LOE, "eta": 0.1}), "faults[1].eta"),
    ("eta = 0", _fault(**{**LOE, "eta": 0.0, "eta_min": 0.0}), "faults[1].eta"),
    ("negative eta_min", _fault(**{**LOE, "eta_min": -0.1}), "faults[1].eta_min"),
    ("negative rbf width", _set("controller.rbf[0].width", -1.0), "controller.rbf[0].width"),
    ("zero rbf nodes", _set("controller.rbf[1].nodes", 0), "controller.rbf[1].nodes"),
    ("empty rbf interval", _set("controller.rbf[0].high", -4.0), "controller.rbf[0].high"),
    ("rho above n", _set("plant.rho", 3), "plant.rho"),
    ("rho = 1", _set("plant.rho", 1), "plant.rho"),
    ("n = 1", _set("plant.n", 1), "plant.n"),
    ("no actuators", _set("plant.q", 0), "plant.q"),
    ("fault on actuator 3 of 2", _set("faults[0].actuator", 3), "faults[0].actuator"),
    ("actuator 0 (files count from 1)", _set("faults[0].actuator", 0), "faults[0].actuator"),
    (
        "every actuator stuck (Assumption 1)",
        _fault(type="stuck", actuator=2, onset=40.0, value=1.0),
        "faults",
    ),
    (
        "two faults at one onset",
        _fault(**{**LOE, "actuator": 1, "onset": 30.0}),
        "faults[1]: same actuator (u_1) and onset (30 s) as faults[0]",
    ),
    ("negative onset", _set("faults[0].onset", -1.0), "faults[0].onset"),
    ("non-minimum-phase B(s)", _third_order([[-1.0, 1.0], [1.0, 0.3]]), "plant.b"),
    ("zero leading gain", _set("plant.b", [[0.0, 0.3]]), "plant.b[0][0]"),
    ("infinite gain", _set("plant.b", [[math.inf, 0.3]]), "plant.b[0][0]"),
    ("NaN initial state", _set("x0", [math.nan, 1.0]), "x0[0]"),
    ("F above the diagonal", _set("plant.F", [[0.0, "y"], [0.0, "y"]]), "plant.F[0][1]"),
    ("F in the first column", _set("plant.F", [[0.0, 0.0], ["y", "y"]]), "plant.F[1][0]"),
    ("beta crossing zero", _set("plant.beta[0]", "y"), "plant.beta[0]"),
    (
        "negative gamma(y)",
        _set("controller.dynamic_gain.gamma", "-y^2"),
        "controller.dynamic_gain.gamma",
    ),
    ("l(0) below 1", _set("controller.dynamic_gain.l0", 0.5), "controller.dynamic_gain.l0"),
    (
        "zero gain-law kappa",
        _set("controller.dynamic_gain.kappa", 0.0),
        "controller.dynamic_gain.kappa",
    ),
    ("negative c", _set("controller.c", [-1.0, 12.0]), "controller.c[0]"),
    ("zero delta", _set("controller.delta", 0.0), "controller.delta"),
    ("negative Gamma_W", _set("controller.gamma_W", -0.5), "controller.gamma_W"),
    ("zero M_theta", _set("controller.sigma.M", 0.0), "controller.sigma.M: must be > 0"),
    ("negative sigma0", _set("controller.sigma.sigma0", -0.1), "controller.sigma.sigma0: must"),
    ("negative psi_hat0", _set("controller.psi_hat0", -1.0), "controller.psi_hat0"),
    ("K-filter gain not Hurwitz", _set("controller.q", [-1.0, 1.0]), "controller.q"),
    ("RAC sign 0", _set("controller", {**RAC, "sign": 0}), "controller.sign"),
    ("RAC observer gain below 1", _set("controller", {**RAC, "l": 0.5}), "controller.l"),
    ("zero output step", _set("simulation.dt", 0.0), "simulation.dt"),
    ("negative horizon", _set("simulation.t_final", -1.0), "simulation.t_final"),
    ("start after end", _set("simulation.t0", 100.0), "simulation.t_final"),
    ("step longer than horizon", _set("simulation.dt", 100.0), "simulation.dt"),
    ("negative rtol", _set("simulation.rtol", -1e-6), "simulation.rtol"),
    ("zero chunk", _set("simulation.chunk", 0), "simulation.chunk"),
    # unrolled into the integrator: 10**8 hung, 10**30 overflowed CasADi's step count
    ("huge rk_substeps", _set("simulation.rk_substeps", 10**8), "simulation.rk_substeps"),
    ("infinite amplitude", _set("reference.amplitude", math.inf), "reference.amplitude"),
    (
        "zero step width",
        _set("reference", {"type": "smooth_steps", "times": [1.0], "heights": [1.0], "tau": 0.0}),
        "reference.tau",
    ),
    (
        "no polynomial coefficients",
        _set("reference", {"type": "polynomial", "coefficients": []}),
        "reference.coefficients",
    ),
    # expressions: not code, and only the allowed variables
    ("__import__ in f", _set("plant.f", ["__import__('os').system('x')", "y"]), "plant.f[0]"),
    ("os.system in f", _set("plant.f[1]", "os.system('rm -rf /')"), "plant.f[1]"),
    ("eval in a disturbance", _set("plant.disturbance[0]", "eval('1')"), "plant.disturbance[0]"),
    (
        "dunder attribute in a signal",
        _set("faults[0].signals[0]", "().__class__.__bases__"),
        "faults[0].signals[0]",
    ),
    (
        "lambda reference",
        _set("reference", {"type": "expression", "expression": "lambda t: t"}),
        "reference.expression",
    ),
    (
        "open() in gamma(y)",
        _set("controller.dynamic_gain.gamma", "open('/etc/passwd')"),
        "controller.dynamic_gain.gamma",
    ),
    (
        "exec in the stuck basis",
        _set("controller.stuck_basis[0]", "exec('x')"),
        "controller.stuck_basis[0]",
    ),
    ("statement in F", _set("plant.F[1][1]", "y; import os"), "plant.F[1][1]"),
    ("t in beta(y)", _set("plant.beta[0]", "1 + t^2"), "plant.beta[0]"),
    ("x2 in f(y)", _set("plant.f[0]", "x2^2"), "plant.f[0]"),
    (
        "x3 in a 2nd-order disturbance",
        _set("plant.disturbance[1]", "sin(x3)"),
        "plant.disturbance[1]",
    ),
    ("y in a fault signal", _set("faults[0].signals[0]", "sin(y)"), "faults[0].signals[0]"),
    ("expression too long", _set("plant.f[0]", "+".join(["y"] * 1500)), "plant.f[0]"),
    ("nesting too deep", _set("plant.f[0]", "(" * 200 + "y" + ")" * 200), "plant.f[0]"),
    ("huge exponent", _set("plant.f[0]", "y^1e9"), "plant.f[0]"),
    ("non-ASCII", _set("plant.f[0]", "y\u00b72"), "plant.f[0]"),
    ("empty expression", _set("plant.f[0]", "  "), "plant.f[0]"),
    ("unknown function", _set("plant.f[0]", "system(y)"), "plant.f[0]"),
    (
        "several problems at once",
        _both(_set("plant.n", 2.5), _set("simulation.dt", -1.0)),
        "simulation.dt",
    ),
]


def test_the_mutation_table_is_large_and_distinct() -> None:
    assert len(CASES) >= 50
    assert len({name for name, _, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("name,mutate,key", CASES, ids=[c[0] for c in CASES])
def test_invalid_scenario_is_refused(
    name: str, mutate: Any, key: str, base: dict[str, Any], tmp_path: Path
) -> None:
    d = copy.deepcopy(base)
    mutate(d)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(d))
    _assert_refused(path, key, tmp_path)


FILES = sorted(DATA.glob("*.toml"))


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_invalid_scenario_file_is_refused(path: Path, tmp_path: Path) -> None:
    first = path.read_bytes().decode("utf-8", "replace").splitlines()[0]
    assert first.startswith("# expect: ")
    _assert_refused(path, first.removeprefix("# expect: "), tmp_path)


def _assert_refused(path: Path, key: str, tmp_path: Path) -> None:
    outdir = tmp_path / "never"
    for args in (["validate", str(path)], ["run", str(path), "--out", str(outdir)]):
        res = invoke(*args)
        assert res.exit_code == 2, (args, res.output)
        no_traceback(res)
        lines = res.output.strip().splitlines()
        assert lines and all(line.startswith(f"{path}: ") for line in lines), res.output
        assert f"{path}: {key}" in res.output, res.output
        assert "ok:" not in res.output
    assert not outdir.exists()  # refused before any simulation


@pytest.mark.parametrize(
    ("mutate", "key"),
    [
        (_set("reference", {"type": "expression", "expression": "y"}), "reference.expression"),
        (_set("controller.dynamic_gain.gamma", "t"), "controller.dynamic_gain.gamma"),
        (
            _set(
                "faults",
                [{"type": "time_varying_effectiveness", "actuator": 1, "onset": 1.0, "eta": "y"}],
            ),
            "faults[0].eta",
        ),
    ],
    ids=["reference", "gamma", "eta"],
)
def test_a_scalar_expression_is_named_without_an_index(
    mutate: Any, key: str, base: dict[str, Any]
) -> None:
    # one expression string, not an array: its key path has no [0] (no such entry in files)
    d = copy.deepcopy(base)
    mutate(d)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d)
    ((where, why),) = info.value.problems
    assert where == key and why.startswith("unknown identifier"), (where, why)


def test_all_problems_are_reported_together(base: dict[str, Any], tmp_path: Path) -> None:
    d = copy.deepcopy(base)
    d["plant"]["F"] = [[0.0, "y"], [0.0, 0.0]]
    d["faults"][0]["actuator"] = 5
    d["reference"]["omgea"] = 1.0
    d["controller"]["rbf"][1]["width"] = -1.0
    d["simulation"]["dt"] = 0.0
    path = tmp_path / "many.toml"
    path.write_text(tomli_w.dumps(d))
    res = invoke("validate", str(path))
    assert res.exit_code == 2
    keys = [
        "plant.F[0][1]",
        "faults[0].actuator",
        "reference.omgea",
        "controller.rbf[1].width",
        "simulation.dt",
    ]
    for key in keys:
        assert f"{path}: {key}: " in res.output, res.output
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    # in the tables' order, a constructor's problem (the plant's F) among the others
    assert [p for p, _ in exc.value.problems] == [
        "plant.F[0][1]",
        "faults[0].actuator",
        "reference.omgea",
        "controller.rbf[1].width",
        "simulation.dt",
    ]
    assert isinstance(exc.value, ValueError)


def test_expression_in_a_file_never_runs(tmp_path: Path) -> None:
    marker = tmp_path / "PWNED"
    path = tmp_path / "evil.toml"
    path.write_text(
        "[plant]\nn = 2\nrho = 2\nq = 2\nb = [[1.0, 0.3]]\n"
        f"f = [\"__import__('os').system('touch {marker}')\", \"y\"]\n"
    )
    for cmd in ("validate", "run", "show"):
        res = invoke(cmd, str(path))
        assert res.exit_code == 2 and f"{path}: plant.f[0]: " in res.output
        no_traceback(res)
    assert not marker.exists()


@pytest.mark.parametrize("depth", [40, 100_000])
def test_hostile_nesting_is_refused(depth: int, tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text(
        "[plant]\nn = 2\nrho = 2\nq = 2\nb = [[1.0, 0.3]]\nf = " + "[" * depth + "]" * depth
    )
    res = invoke("validate", str(path))
    assert res.exit_code == 2 and res.output.startswith(f"{path}: ")
    no_traceback(res)
    res = invoke("validate", "paper-case1-v1", "--set", "plant.f=" + "[" * 40 + "]" * 40)
    assert res.exit_code == 2 and "--set: plant.f: " in res.output
    no_traceback(res)


def test_user_errors_exit_2_without_traceback_in_a_real_process(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[plant]\nn = 2\nrho = 3\nq = 2\nb = [[1.0, 0.3]]\n")
    proc = subprocess.run(
        [sys.executable, "-m", "arftc.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"{path}: plant.rho: must satisfy 2 <= rho <= n = 2, got 3"
    assert "Traceback" not in proc.stderr + proc.stdout


# ---------------------------------------------------------------------------------------------
# --set overrides and IDs
# ---------------------------------------------------------------------------------------------


def test_overrides_apply_before_validation(base: dict[str, Any]) -> None:
    sc = load_scenario(
        "paper-case1-v1",
        {"controller.c": [2.0, 12.0], "plant.b[0][1]": 0.5, "simulation.t_final": 31},
    )
    d = scenario_to_dict(sc)
    assert d["controller"]["c"] == [2.0, 12.0]
    assert d["plant"]["b"] == [[1.0, 0.5]]
    assert d["simulation"]["t_final"] == 31.0
    assert sc.extra["overrides"]["simulation.t_final"] == 31
    # a type change drops the keys the new type does not have
    rac = load_scenario("paper-case2-v1", {"controller.type": "RAC", "controller.l": 2.0})
    assert scenario_to_dict(rac)["controller"]["l"] == 2.0
    # overrides create missing tables
    assert apply_overrides({"plant": {}}, {"simulation.dt": 0.1})["simulation"] == {"dt": 0.1}


@pytest.mark.parametrize(
    "setting,key",
    [
        ("plant.nn=3", "plant.nn"),
        ("simulation.foo=1", "simulation.foo"),
        ("faults[3].eta=0.5", "faults[3].eta"),
        ("plant.n.x=1", "plant.n.x"),
        ("controller.rbf.low=1", "controller.rbf.low"),
        ("bogus=1", "bogus"),
        ("plant..n=1", "plant..n"),
    ],
)
@pytest.mark.parametrize("command", ["validate", "run", "show"])
def test_unknown_override_paths_are_errors(command: str, setting: str, key: str) -> None:
    res = invoke(command, "paper-case2-v1", "--set", setting)
    assert res.exit_code == 2, res.output
    assert f"--set: {key}: " in res.output
    no_traceback(res)


def test_bad_override_values_name_the_key(tmp_path: Path) -> None:
    res = invoke("validate", "paper-case2-v1", "--set", "faults[0].actuator=3")
    assert res.exit_code == 2
    assert (
        "paper-case2-v1: faults[0].actuator: must be <= 2, got 3 (set on the command line)"
        in res.output
    )
    res = invoke("validate", "paper-case2-v1", "--set", "novalue")
    assert res.exit_code == 2 and "--set" in res.output
    no_traceback(res)


@pytest.mark.parametrize(
    ("setting", "reason"),
    [
        ("plant.f=[{a=1}, 0]", "plant.f[0]: expected a number or a string, got a table"),
        ("plant.f=[0, [1]]", "plant.f[1]: expected a number or a string, got an array of 1 entry"),
        ("plant.f=[true, 0]", "plant.f[0]: expected a number, got a boolean (True)"),
        ("faults[0].signals=[[1, 2]]", "faults[0].signals[0]: expected a number or a string"),
    ],
)
def test_an_expression_entry_of_another_kind_says_what_it_may_be(setting: str, reason: str) -> None:
    res = invoke("validate", "paper-case2-v1", "--set", setting)
    assert res.exit_code == 2 and f"paper-case2-v1: {reason}" in res.output, res.output


def test_the_schema_says_stuck_signals_are_expressions() -> None:
    defs = scenario_schema()["$defs"]
    [stuck] = [
        d for d in defs.values() if d.get("properties", {}).get("type", {}).get("const") == "stuck"
    ]
    assert stuck["properties"]["signals"]["items"] == {
        "oneOf": [{"type": "number"}, {"type": "string"}]
    }


def test_unknown_id_or_missing_file(tmp_path: Path) -> None:
    for target in ("paper-case9-v1", str(tmp_path / "missing.toml"), str(tmp_path)):
        for cmd in ("validate", "run", "show"):
            res = invoke(cmd, target)
            assert res.exit_code == 2 and res.output.startswith(f"{target}: ")
            no_traceback(res)


def test_every_builtin_id_is_versioned() -> None:
    assert all(re.fullmatch(r"[a-z0-9-]+-v\d+", sid) for sid in BUILTIN)
    for sid in BUILTIN:
        assert get_builtin(sid).id == sid


def test_a_default_that_does_not_fit_the_plant_says_it_is_the_default() -> None:
    """c defaults to the paper's (1, 12), for rho = 2: a rho = 3 file that does not set it
    is told so, not blamed for a value it does not hold; a value it gives is named as usual."""
    doc = scenario_to_dict(get_builtin("gallery-third-order-v1"))
    del doc["controller"]["c"]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc, source="f.toml")
    assert info.value.lines() == [
        "f.toml: controller.c: expected 1 or rho = 3 values, got 2: the default, [1.0, 12.0], "
        "does not fit this plant; set controller.c"
    ]
    doc["controller"]["c"] = [1.0, 2.0]
    with pytest.raises(ScenarioError, match=r"controller.c: expected 1 or rho = 3 values, got 2$"):
        scenario_from_dict(doc, source="f.toml")


def test_a_reference_not_finite_where_the_run_starts_is_refused_when_validated(base, tmp_path):
    """y_r = log(t - 1) at t0 = 0: the run failed at once, and its failure blamed the plant
    ("plant (x2') = non-finite"; the filters start from y_r(t0))."""
    doc = dict(base, reference={"type": "expression", "expression": "log(t - 1)"})
    path = tmp_path / "r.toml"
    path.write_text(tomli_w.dumps(doc))
    for cmd in ("validate", "run"):
        res = invoke(cmd, str(path), *(["--out", str(tmp_path)] if cmd == "run" else []))
        no_traceback(res)
        assert res.exit_code == 2, res.output
        assert "reference: y_r = nan at t0 = 0, where the run starts" in res.output
    late = dict(doc, simulation=dict(doc["simulation"], t0=2.0, t_final=2.5))  # finite from 1 on
    assert scenario_from_dict(late).loop is not None
