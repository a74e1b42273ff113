"""The configuration layer: JSON Schema, one --set grammar, one definition per parameter."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner

from arftc.campaign.file import campaign_schema
from arftc.cli import main
from arftc.config import (
    ScenarioError,
    apply_overrides,
    load_scenario,
    read_scenario_dict,
    read_toml,
    scenario_from_dict,
    scenario_to_dict,
)
from arftc.config.errors import join
from arftc.config.scenario import FAULT_TYPES, ScenarioDoc
from arftc.report.reproduce import scenarios
from arftc.scenarios.builtin import BUILTIN
from arftc.simulate.integrate import SimulationOptions

EXAMPLES = Path(__file__).parent.parent / "examples"


def schema(kind: str) -> dict:
    res = CliRunner().invoke(main, ["schema", kind])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.mark.parametrize("sid", list(BUILTIN))
def test_schema_validates_every_builtin_show_output(sid: str) -> None:
    res = CliRunner().invoke(main, ["show", sid])
    assert res.exit_code == 0
    jsonschema.validate(tomllib.loads(res.stdout), schema("scenario"))


def test_schema_refuses_what_validate_refuses() -> None:
    doc = tomllib.loads(CliRunner().invoke(main, ["show", "paper-case2-v1"]).stdout)
    doc["controller"]["sigma"]["M"] = 0.0
    doc["faults"][0]["valeu"] = 1.0
    errors = list(jsonschema.Draft202012Validator(schema("scenario")).iter_errors(doc))
    assert len(errors) >= 2


def test_campaign_schema_validates_the_example(tmp_path: Path) -> None:
    doc = tomllib.loads((EXAMPLES / "campaign_case2.toml").read_text())
    jsonschema.validate(doc, schema("campaign"))
    out = tmp_path / "c.json"
    assert CliRunner().invoke(main, ["schema", "campaign", "--out", str(out)]).exit_code == 0
    assert json.loads(out.read_text()) == campaign_schema()


def test_tune_schema_validates_the_example_and_refuses_a_misspelt_key() -> None:
    doc = tomllib.loads((EXAMPLES / "tune_case2.toml").read_text())
    jsonschema.validate(doc, schema("tune"))
    doc["tune"]["trails"] = 3
    errors = list(jsonschema.Draft202012Validator(schema("tune")).iter_errors(doc))
    assert any("trails" in e.message for e in errors)


def test_compare_schema_validates_the_examples() -> None:
    for name in ("compare_case2.toml", "compare_baselines_case2.toml", "ablation_case2.toml"):
        jsonschema.validate(tomllib.loads((EXAMPLES / name).read_text()), schema("compare"))


def test_one_definition_per_parameter() -> None:
    """Every field of the parameter dataclasses is a key of the file and of the schema."""
    from dataclasses import fields

    from arftc.controllers.arftc import ARFTCParameters
    from arftc.controllers.rac import RACParameters

    s = ScenarioDoc.model_json_schema()
    for name, cls in (
        ("ARFTCParameters_ARFTC", ARFTCParameters),
        ("RACParameters_RAC", RACParameters),
    ):
        props = s["$defs"][name]["properties"]
        assert {f.name for f in fields(cls)} <= set(props)
    for kind in FAULT_TYPES:
        assert kind in json.dumps(s)


def test_reproduce_overrides_use_scenario_key_paths() -> None:
    opts = SimulationOptions(t_final=1.0, dt=0.1)
    runs = scenarios(("default",), opts, {"controller.c": [2.0, 12.0], "controller.l": 2.0})
    for (_, _, ctrl), sc in runs.items():
        assert tuple(sc.controller.params.c) == (2.0, 12.0)  # shared: both controllers
        if ctrl == "RAC":
            assert sc.controller.params.l == 2.0  # RAC only
    with pytest.raises(ScenarioError, match="controller.nope"):
        scenarios(("default",), opts, {"controller.nope": 1})
    runs = scenarios(("default",), opts, {"faults[0].value": 4.0})  # Case 1 has no fault
    assert {case: [f.value for f in sc.faults.faults] for (_, case, _), sc in runs.items()} == {
        1: [],
        2: [4.0],
        3: [4.0],
    }
    with pytest.raises(ScenarioError, match=r"faults\[1\].value: index 1 is out of range"):
        scenarios(("default",), opts, {"faults[1].value": 4.0})  # no run has it


def test_same_grammar_for_show_and_run() -> None:
    sc = load_scenario("paper-case1-v1", {"controller.sigma.M": 40.0, "controller.type": "ARFTC"})
    assert scenario_to_dict(sc)["controller"]["sigma"]["M"] == 40.0
    res = CliRunner().invoke(main, ["show", "paper-case1-v1", "--set", "controller.sigma.M=40"])
    assert res.exit_code == 0 and "M = 40.0" in res.stdout


def test_every_registered_fault_type_is_a_file_type(tmp_path: Path) -> None:
    """A fault type registered in arftc.faults (here bias, whose tag is also a key) needs no
    code in the config layer: it is read, written and checked like the others."""
    base = "[plant]\nn = 2\nrho = 2\nq = 2\nb = [[1.0, 0.3]]\n"
    path = tmp_path / "bias.toml"
    path.write_text(base + '[[faults]]\ntype = "bias"\nactuator = 2\nonset = 5.0\nbias = 0.4\n')
    sc = load_scenario(path)
    assert sc.faults.faults[0].actuator == 1 and sc.faults.faults[0].bias == 0.4
    assert scenario_to_dict(sc)["faults"] == [
        {"type": "bias", "actuator": 2, "onset": 5.0, "outside_class": False, "bias": 0.4}
    ]
    path.write_text(base + '[[faults]]\ntype = "bias"\nactuator = 2\nonset = 5.0\nbiass = 1\n')
    res = CliRunner().invoke(main, ["validate", str(path)])
    assert res.exit_code == 2
    assert f"{path}: faults[0].biass: unknown key; did you mean 'bias'?" in res.output


def test_campaign_takes_the_same_set_grammar(tmp_path: Path) -> None:
    from arftc.campaign.spec import load_spec

    spec = load_spec(EXAMPLES / "campaign_case2.toml", sets={"controller.sigma.M": 40.0})
    assert spec.fixed["controller.sigma.M"] == 40.0
    assert spec.scenario(0, "ARFTC").controller.params.sigma.M == 40.0
    out = tmp_path / "never"
    args = ["campaign", str(EXAMPLES / "campaign_case2.toml"), "--out", str(out)]
    res = CliRunner().invoke(main, [*args, "--set", "controller.sigma.MM=1"])
    assert res.exit_code == 2 and "controller.sigma.MM" in res.output and not out.exists()
    assert "Traceback" not in res.output


# -- named coefficients: [parameters] ---------------------------------------------------------

PARAMETERISED = EXAMPLES / "paper_case2_parameters.toml"


def test_parameters_table_round_trips_and_validates_against_the_schema(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["show", str(PARAMETERISED), "--set", "parameters.a1=2.5"])
    assert res.exit_code == 0, res.output
    doc = tomllib.loads(res.stdout)
    assert doc["parameters"] == {"a1": 2.5, "a2": 1.0, "a3": 1.0, "a4": 1.0, "f_scale": 1.0}
    jsonschema.validate(doc, schema("scenario"))
    again = tmp_path / "again.toml"
    again.write_text(res.stdout)
    assert CliRunner().invoke(main, ["show", str(again)]).stdout == res.stdout
    bad = dict(doc, parameters={"a1": "big"})
    assert list(jsonschema.Draft202012Validator(schema("scenario")).iter_errors(bad))


def test_parameters_are_runtime_parameters_of_the_loop() -> None:
    """Nominal values: the right-hand side of paper-case2-v1; other values: one structure."""
    import numpy as np

    from arftc.scenarios.builtin import get_builtin

    a, ref = load_scenario(PARAMETERISED), get_builtin("paper-case2-v1")
    names = a.loop.parameter_names
    assert names[-5:] == tuple(f"parameters.{k}" for k in ("a1", "a2", "a3", "a4", "f_scale"))
    assert a.loop.n_params == ref.loop.n_params + 5
    rng = np.random.default_rng(5)
    for _ in range(3):
        X = rng.normal(size=a.loop.layout.size)
        np.testing.assert_allclose(
            np.array(a.loop.rhs(31.0, X, a.loop.parameters(31.0))),
            np.array(ref.loop.rhs(31.0, X, ref.loop.parameters(31.0))),
            rtol=1e-13,
            atol=1e-13,
        )
    b = load_scenario(PARAMETERISED, {"parameters.a3": 4.0, "parameters.f_scale": 0.2})
    assert b.loop.structure_key == a.loop.structure_key
    P = b.loop.parameters(0.0)
    assert P[names.index("parameters.a3")] == 4.0 and P[names.index("parameters.f_scale")] == 0.2
    X = rng.normal(size=a.loop.layout.size)
    other = np.array(b.loop.rhs(0.0, X, P))
    assert not np.allclose(other, np.array(a.loop.rhs(0.0, X, a.loop.parameters(0.0))))


@pytest.mark.parametrize(
    ("sets", "where", "why"),
    [
        ({"parameters.cos": 1.0}, "parameters.cos", "function of the expression grammar"),
        ({"parameters.x1": 1.0}, "parameters.x1", "variable of the expressions"),
        ({"parameters.a1": "big"}, "parameters.a1", "number"),
        ({"plant.f[1]": "a5*y"}, "plant.f[1]", "[parameters]"),
    ],
)
def test_bad_parameters_name_the_key_path(sets: dict, where: str, why: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(PARAMETERISED, sets)
    assert any(p == where and why in r for p, r in info.value.problems), info.value.problems


def test_a_parameter_name_is_refused_with_the_identifier_rule_not_the_id_rule() -> None:
    # every pattern has its own reason: these names use only an ID's characters, which the
    # message of IDs ("use letters, digits, '.', '_' and '-'") said they should
    rule = "must be an identifier (a letter, then letters, digits or _)"
    doc = read_toml(PARAMETERISED)
    for name in ("a-b", "a.b", "1a", "_a"):
        with pytest.raises(ScenarioError) as info:
            scenario_from_dict({**doc, "parameters": {**doc["parameters"], name: 1.0}})
        ((where, why),) = info.value.problems
        assert (where, why) == (join("parameters", name), f"{rule}, got {name!r}")
    with pytest.raises(ScenarioError) as info:  # the ID's rule says what it breaks
        scenario_from_dict({**doc, "id": "-x"})
    assert info.value.problems == [("id", "'-x' is not allowed: start with a letter or a digit")]


def test_unused_parameter_is_a_warning() -> None:
    res = CliRunner().invoke(main, ["show", str(PARAMETERISED), "--set", "parameters.b9=1"])
    assert res.exit_code == 0
    assert "parameters.b9: is used by no expression" in res.stderr


def test_campaign_schema_validates_the_robustness_example() -> None:
    doc = tomllib.loads((EXAMPLES / "robustness_case2.toml").read_text())
    jsonschema.validate(doc, schema("campaign"))
    assert doc["summary"]["bins"] == 5
    doc["summary"]["bins"] = 0
    assert list(jsonschema.Draft202012Validator(schema("campaign")).iter_errors(doc))


DEEP = "[" * 5000 + "1" + "]" * 5000  # past the recursion limit of the TOML parser
DEEP_DOC: list = [0.0]
for _ in range(40):
    DEEP_DOC = [DEEP_DOC]


def test_a_set_value_nested_past_the_recursion_limit_is_refused_by_name():
    from arftc.config import parse_sets

    with pytest.raises(ScenarioError) as exc:
        parse_sets([f"simulation.t_final={DEEP}"])
    assert exc.value.lines() == ["--set: simulation.t_final: not a TOML value: nested too deeply"]
    r = CliRunner().invoke(main, ["validate", "paper-case2-v1", "--set", f"x={DEEP}"])
    assert r.exit_code == 2 and "nested too deeply" in r.output  # not an internal error


def test_toml_is_parsed_with_the_collector_paused(tmp_path):
    """A deep document takes the parser to the recursion limit: no collection (whose
    finalisers would run at that depth) may start meanwhile, and the collector's state
    is restored."""
    import gc
    import sys

    from arftc.config.files import loads, read_toml

    depths: list[int] = []  # of the stack, at each collection

    def record(phase, info):
        f, depth = sys._getframe(), 0
        while f is not None:
            f, depth = f.f_back, depth + 1
        depths.append(depth)

    p = tmp_path / "deep.toml"
    p.write_text(f"a = {DEEP}\n")
    old = gc.get_threshold()
    gc.callbacks.append(record)
    gc.set_threshold(1)  # a collection at nearly every allocation, were it enabled
    try:
        with pytest.raises(ScenarioError, match="nested too deeply"):
            read_toml(p)
        assert depths and max(depths) < 200  # collections ran, none inside the deep parse
        assert gc.isenabled()
        gc.disable()
        assert loads("a = 1") == {"a": 1} and not gc.isenabled()  # left as it was
    finally:
        gc.enable()
        gc.set_threshold(*old)
        gc.callbacks.remove(record)


# JSON Schema's own validation keywords (draft 2020-12) and the annotations pydantic writes:
# a constraint pydantic cannot place (e.g. after a validator) would appear under its own
# name ("ge"), which editors and jsonschema silently ignore.
_PYDANTIC_ONLY = {"ge", "le", "gt", "lt", "strict", "allow_inf_nan", "min_length", "max_length"}


@pytest.mark.parametrize("kind", ["scenario", "campaign", "tune", "compare"])
def test_schemas_state_every_constraint_in_json_schema_terms(kind: str) -> None:
    found = []

    def walk(node: object, path: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k in _PYDANTIC_ONLY:
                    found.append(f"{path}/{k}")
                if k in ("properties", "$defs"):  # names of keys and models, not keywords
                    for name, sub in v.items():
                        walk(sub, f"{path}/{k}/{name}")
                else:
                    walk(v, f"{path}/{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{path}[{i}]")

    walk(schema(kind), "")
    assert not found, found
    jsonschema.Draft202012Validator.check_schema(schema(kind))


@pytest.mark.parametrize("device", ["/dev/null", "/dev/zero"])
def test_a_device_is_not_read_as_a_file(device: str) -> None:
    """/dev/zero never ends: read_bytes grew without bound (a hang, then gigabytes); any
    device is refused before reading, naming it."""
    from arftc.config import read_toml

    if not Path(device).exists():
        pytest.skip(f"no {device} here")
    with pytest.raises(ScenarioError) as info:
        read_toml(device, "scenario file")
    assert info.value.lines() == [f"{device}: is a device, not a scenario file"]


def test_a_named_pipe_is_not_read_as_a_file(tmp_path: Path) -> None:
    """Reading a named pipe waits for a writer forever (`arftc validate` hung): refused."""
    import os

    from arftc.config import read_toml

    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError) as info:
        read_toml(fifo, "scenario file")
    assert info.value.lines() == [f"{fifo}: is a named pipe, not a scenario file"]


@pytest.mark.parametrize(
    ("key", "value", "why"),
    [
        ("c", {"a": 1.0}, "expected a number or an array, got a table"),
        ("theta_hat0", True, "expected an array or a table, got a boolean (True)"),
        ("c", [1.0, True], "expected a number, got a boolean (True)"),
        ("damping", "cubic", "unknown value 'cubic'; choose one of"),
    ],
)
def test_a_file_and_a_constructor_give_the_same_reason(key: str, value, why: str) -> None:
    """One wording of pydantic's errors: ``--set`` on a file and the Python constructor."""
    from arftc._validation import ConfigError
    from arftc.controllers import ARFTCParameters

    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-case1-v1", {f"controller.{key}": value})
    [(path, file_reason)] = info.value.problems
    with pytest.raises(ConfigError) as err:
        ARFTCParameters(**{key: value})
    assert path.split("[")[0] == f"controller.{key}" and file_reason.startswith(why)
    assert err.value.reason == file_reason.removesuffix(" (set on the command line)")


def test_a_constant_two_controllers_share_is_declared_once() -> None:
    """Where two K-filter controllers both have a constant (``c``, ``gamma_W``, ...), one
    class declares it (their common base), so its range and default exist once."""
    from arftc.controllers import CONTROLLER_TYPES, KFilterBackstepping

    def declared_by(cls: type) -> dict[str, type]:
        return {n: k for k in reversed(cls.__mro__) for n in vars(k).get("__annotations__", {})}

    kf = [
        c.__dataclass_fields__["params"].default_factory
        for c in CONTROLLER_TYPES.values()
        if issubclass(c, KFilterBackstepping)
    ]
    assert len(kf) >= 3
    owners = [declared_by(p) for p in kf]
    for a in owners:
        for b in owners:
            for name in a.keys() & b.keys():
                assert a[name] is b[name], (name, a[name], b[name])


@pytest.mark.parametrize(
    ("key", "why"),
    [
        ("faults[5].eta", "index 5 is out of range: faults has 1 entry"),
        ("plant.b[0][7]", "index 7 is out of range: plant.b[0] has 2 entries"),
        ("plant.b.x", "plant.b is an array: use an index, e.g. [0]"),
        ("simulation.t_final[0]", "simulation.t_final is not an array"),
        ("simulation.t_final.x", "simulation.t_final is not a table"),
        ("faults[0].actuator[1]", "faults[0].actuator is not an array"),
        (
            "controller.cc",
            "unknown key 'cc' in controller; did you mean 'c'? (known keys: type, c,",
        ),
        ("plnt.n", "unknown key 'plnt' at the top level; did you mean 'plant'?"),
        ("faults[0].etaa", "unknown key 'etaa' in faults[0] (known keys: type, actuator, onset,"),
        ("faults..x", "not a key path (use e.g. plant.b, faults[0].eta)"),
        ("a b", "not a key path"),
    ],
)
def test_a_set_path_that_names_no_key_is_refused_by_name(key: str, why: str) -> None:
    doc, _ = read_scenario_dict("paper-case2-v1")
    with pytest.raises(ScenarioError) as info:
        apply_overrides(doc, {key: 1.0})
    assert info.value.source == "--set"
    [(where, reason)] = info.value.problems
    assert where == key and reason.startswith(why), reason


def test_a_type_change_drops_the_keys_the_new_type_does_not_have() -> None:
    doc, _ = read_scenario_dict("paper-case2-v1")
    out = apply_overrides(doc, {"controller.type": "PID", "controller.kp": 3.0})
    assert out["controller"] == {"type": "PID", "kp": 3.0}  # the ARFTC constants are gone
    assert doc["controller"]["type"] == "ARFTC" and "sigma" in doc["controller"]  # a copy
    fault = apply_overrides(doc, {"faults[0].type": "loss_of_effectiveness"})["faults"][0]
    assert "value" not in fault and fault["actuator"] == doc["faults"][0]["actuator"]
    assert load_scenario("paper-case2-v1", {"controller.type": "PID"}).controller.name == "PID"


def test_a_set_path_through_a_value_of_another_kind_in_the_file_is_refused() -> None:
    doc = read_toml(Path(__file__).parent / "invalid_scenarios" / "faults_as_table.toml")
    with pytest.raises(ScenarioError) as info:
        apply_overrides(doc, {"faults[0].onset": 1.0})  # [faults] is a table in this file
    assert info.value.problems == [("faults[0].onset", "faults is not an array here")]


@pytest.mark.parametrize(
    ("doc", "line"),
    [
        ([1], "<file>: (document): expected a table, got an array of 1 entry"),
        ({"x0": DEEP_DOC}, "<file>: x0" + "[0]" * 32 + ": tables and arrays nest deeper than 32"),
    ],
)
def test_a_python_document_that_is_no_table_or_nests_too_deep_is_refused(doc, line) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert info.value.lines()[0].startswith(line), info.value.lines()


@pytest.mark.parametrize(
    ("setting", "suggested"),
    [
        ("reference.type=step", "smooth_steps"),  # no close match: the choice containing it
        ("controller.type=arftc", "ARFTC"),  # in any case
        ("controller.nussbaum.kind=exp", "exp_cos"),
        ("controller.gama_W=1", "gamma_W"),  # a close match first
    ],
)
def test_an_unknown_value_or_key_suggests_the_closest_or_one_containing_it(
    setting: str, suggested: str
) -> None:
    res = CliRunner().invoke(main, ["validate", "paper-case2-v1", "--set", setting])
    assert res.exit_code == 2 and f"did you mean {suggested!r}?" in res.output, res.output


def test_a_short_word_is_suggested_only_by_closeness() -> None:
    res = CliRunner().invoke(main, ["validate", "paper-case2-v1", "--set", "controller.type=x"])
    assert res.exit_code == 2 and "did you mean" not in res.output, res.output


@pytest.mark.parametrize("kind", ["scenario", "campaign", "tune", "compare"])
def test_every_table_and_key_of_a_file_is_described_for_editors(kind: str) -> None:
    """What an editor shows on hover: each key's entry in its class's numpydoc docstring."""
    s = schema(kind)
    tables = {"(file)": s, **s["$defs"]}
    bare = [
        f"{name}.{key}"
        for name, table in tables.items()
        for key, prop in table.get("properties", {}).items()
        if not prop.get("description")
    ]
    bare += [n for n, t in tables.items() if t.get("type") == "object" and not t.get("description")]
    assert not bare, bare
    text = json.dumps(s)
    assert "``" not in text and ":class:`" not in text and "----------" not in text  # plain text


def test_a_key_is_described_by_the_docstring_of_the_class_that_declares_it() -> None:
    from arftc.controllers import KFilterParameters

    props = schema("scenario")["$defs"]["ARFTCParameters_ARFTC"]["properties"]
    c = "c_i > 0, step gains (eqs. 35, 43, 48), one value or rho values."
    assert props["c"]["description"] == c  # c is declared (and documented) by the base:
    assert "    c : float or sequence" in (KFilterParameters.__doc__ or "")
    assert props["r_psi"]["description"] == "Adaptation gain of psihat (>= 0; 0 freezes it)."
    assert props["type"]["description"].startswith("'ARFTC': Design constants of the ARFTC")


def test_a_saved_result_runs_again_from_its_configuration(tmp_path):
    """Result.config numbers actuators from 0 (the objects' convention) and files from 1:
    read as a file it moved a fault on actuator 2 to actuator 1 and the rerun differed
    (docs/scenarios.md, "Running a saved result again")."""
    import numpy as np

    from arftc import Result
    from arftc.config import scenario_from_config
    from arftc.scenarios.builtin import get_builtin

    doc = scenario_to_dict(get_builtin("paper-case1-v1"))
    doc["simulation"]["t_final"] = 2.0
    doc["faults"] = [{"type": "loss_of_effectiveness", "actuator": 2, "onset": 1.0, "eta": 0.2}]
    r = scenario_from_dict(doc).run()
    r.save(tmp_path / "r", formats=("npz",))
    saved = Result.load(tmp_path / "r.npz")
    assert saved.config["actuators_numbered_from"] == 0
    with pytest.raises(
        ScenarioError, match="actuators_numbered_from: .*config.scenario_from_config"
    ):
        scenario_from_dict(saved.config)
    again = scenario_from_config(saved.config)
    assert [(f.actuator, f.kind) for f in again.faults.faults] == [(1, "loss_of_effectiveness")]
    r2 = again.run()
    for k, v in r.signals.items():
        np.testing.assert_array_equal(r2[k], v, err_msg=k)
    assert scenario_to_dict(again) == scenario_to_dict(scenario_from_dict(doc))
