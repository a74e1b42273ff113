"""``arftc compare``: equal budgets, one table, every number from the studies."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from arftc.cli import main
from arftc.config import ScenarioError
from arftc.tune.compare import compare_spec_from_dict, load_compare_spec, run_compare

SPEC = """
[compare]
name = "tiny"
base = "paper-case2-v1"
trials = 1
seed = 2
[set]
"simulation.t_final" = 2.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.0
[train]
seed = 1
runs = 1
[test]
seed = 5
runs = 2
[test.draws."faults[0].value"]
dist = "uniform"
low = 3.0
high = 9.0
[constraints]
max_abs_u = 1e6
[controllers.ARFTC]
sign_neutral = false
[controllers.ARFTC.space."controller.c[0]"]
low = 0.5
high = 5.0
[controllers.RAC]
sign_neutral = false
[controllers.RAC.set]
"controller.type" = "RAC"
[controllers.RAC.space."controller.gamma_rho"]
low = 0.5
high = 5.0
"""


def test_bad_comparison_files_name_the_key():
    with pytest.raises(ScenarioError) as info:
        compare_spec_from_dict(
            {
                "compare": {"base": "paper-case2-v1", "trials": 0},
                "train": {"seed": 1},
                "controllers": {"A": {"space": {"controller.k0": {"low": 1.0, "high": 0.0}}}},
                "extra": {},
            },
            source="c.toml",
        )
    text = "\n".join(info.value.lines())
    assert "c.toml: extra: unknown table" in text
    with pytest.raises(ScenarioError) as info:
        compare_spec_from_dict(
            {
                "compare": {"base": "paper-case2-v1", "trials": 0},
                "train": {"seed": 1},
                "controllers": {"A": {"space": {"controller.k0": {"low": 1.0, "high": 0.0}}}},
            },
            source="c.toml",
        )
    text = "\n".join(info.value.lines())
    assert "c.toml: compare.trials" in text
    assert 'c.toml: controllers.A.space."controller.k0"' in text


def test_the_example_gives_every_controller_the_same_budget_and_draws():
    spec = load_compare_spec("examples/compare_case2.toml")
    a, r = spec.specs["ARFTC"], spec.specs["RAC"]
    assert a.trials == r.trials and a.train.runs == r.train.runs
    assert a.train.params(3) == r.train.params(3) and a.test.params(7) == r.test.params(7)
    assert a.constraints == r.constraints and a.objective == r.objective
    assert a.sign_neutral and not r.sign_neutral  # RAC is told the sign; ARFTC is not
    assert r.train.base_doc == a.train.base_doc
    assert r.doc["set"]["controller.type"] == "RAC"


def test_compare_writes_a_table_from_the_studies(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(SPEC)
    spec = load_compare_spec(p)
    results = run_compare(spec, tmp_path / "out", progress=False)
    table = json.loads((tmp_path / "out" / "comparison.json").read_text())
    text = (tmp_path / "out" / "comparison.md").read_text()
    for name, res in results.items():
        row = table["rows"][f"{name} (tuned)"]
        assert row["mean"] == pytest.approx(res.test["mean"], rel=1e-12)
        assert f"{res.test['mean']:.4g}" in text
        assert (tmp_path / "out" / name / "best.toml").exists()
    assert "Told the true sign" in text and "RAC" in text


def test_cli_compare_bad_file_exits_2(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[compare]\nbase = "paper-case2-v1"\n')
    r = CliRunner().invoke(main, ["compare", str(p), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "controllers" in r.output
