"""The configuration layer: JSON Schema, one --set grammar, one definition per parameter."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner

from arftc.campaign.file import CampaignDoc
from arftc.cli import main
from arftc.config import ScenarioError, load_scenario, scenario_to_dict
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
    assert json.loads(out.read_text()) == CampaignDoc.model_json_schema()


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
