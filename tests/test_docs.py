"""Executable documentation: the README's Python, every example file, every docstring example."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
import runpy
from pathlib import Path

import pytest
from click.testing import CliRunner

import arftc
from arftc.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _python_blocks(markdown: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown.read_text(), flags=re.S)


def test_readme_python_runs(tmp_path, monkeypatch):
    """The README's Python block runs as printed (it saves into ./results)."""
    blocks = _python_blocks(ROOT / "README.md")
    assert blocks, "the README has a Python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    assert any((tmp_path / "results").iterdir())


@pytest.mark.parametrize("doc", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_docs_python_blocks_compile(doc):
    """Every Python block of docs/*.md is valid Python (the runnable ones run elsewhere)."""
    for code in _python_blocks(doc):
        compile(code, str(doc), "exec")


STATUS_CLAIM = re.compile(r'^(\w+) = .*\.run\([^)]*\)\s*# status "(\w+)"', flags=re.M)
"""A docs line ``r = sc.run()  # status "x"``: the run's status, as the page tells it."""


@pytest.mark.parametrize(
    "doc",
    [d for d in sorted((ROOT / "docs").rglob("*.md")) if STATUS_CLAIM.search(d.read_text())],
    ids=lambda p: p.name,
)
def test_a_status_a_docs_example_names_is_the_status_it_gets(doc, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    for code in _python_blocks(doc):
        if not (claims := STATUS_CLAIM.findall(code)):
            continue
        ns: dict = {"__name__": "__docs__", "print": lambda *a, **k: None}
        exec(compile(code, str(doc), "exec"), ns)
        for name, status in claims:
            assert ns[name].status.value == status, (doc.name, name, ns[name].failure)


PY_EXAMPLES = sorted(EXAMPLES.glob("*.py"))
TOML_EXAMPLES = [
    # a comparison runs ARFTC with b and -b (a stiff start-up): one trial takes minutes; a
    # deployment study's one draw is a whole grid of 30 s sampled runs (up to 5 kHz); the
    # ablation study has eight controllers (eight compiled structures); the robustness family
    # is a campaign of 10-15 s
    pytest.param(p, marks=pytest.mark.slow)
    if p.name.startswith(("compare", "deploy", "ablation", "robustness"))
    else p
    for p in sorted(EXAMPLES.glob("*.toml"))
]


def test_there_are_examples():
    assert PY_EXAMPLES and TOML_EXAMPLES


@pytest.mark.slow
@pytest.mark.parametrize("path", PY_EXAMPLES, ids=lambda p: p.name)
def test_python_example_runs(path, monkeypatch, tmp_path):
    """Each examples/*.py runs to the end as a script (minutes: a 1 kHz loop in Python)."""
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(path), run_name="__main__")


@pytest.mark.parametrize("path", TOML_EXAMPLES, ids=lambda p: p.name)
def test_toml_example_runs(path, tmp_path):
    """Each examples/*.toml is valid and runs: a scenario file for a short horizon, a campaign
    spec for one draw at 2 s, a tuning or comparison file for one trial at 2 s."""
    text = path.read_text()
    runner = CliRunner()
    short = ["--set", "simulation.t_final=2", "--no-progress", "--out", str(tmp_path / "t")]
    # a wrong-signed start of the Nussbaum gain (a drawn k0, or -b) stops at a small budget
    cheap = ["--set", "simulation.max_steps=3000", "--set", "simulation.max_num_steps=3000"]
    if re.search(r"^\[campaign\]", text, flags=re.M):
        res = runner.invoke(
            main,
            ["campaign", str(path), "--runs", "1", "--workers", "1", "--no-progress"]
            + ["--set", "simulation.t_final=2", "--out", str(tmp_path / "c")],
        )
    elif re.search(r"^\[tune\]", text, flags=re.M):
        res = runner.invoke(main, ["tune", str(path), "--trials", "1", "--no-test", *short, *cheap])
    elif re.search(r"^\[compare\]", text, flags=re.M):
        res = runner.invoke(main, ["compare", str(path), "--trials", "1", *short, *cheap])
    else:
        res = runner.invoke(main, ["run", str(path), "--out", str(tmp_path), "--t-final", "2"])
    assert res.exit_code == 0, res.output


def _modules() -> list[str]:
    names = [arftc.__name__]
    for info in pkgutil.walk_packages(arftc.__path__, arftc.__name__ + "."):
        names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("module", _modules())
def test_docstring_examples(module, tmp_path, monkeypatch):
    """Every ``>>>`` example in the package's docstrings runs and prints what it says."""
    monkeypatch.chdir(tmp_path)
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:  # an optional extra (python-control, dask) is missing
        pytest.skip(str(exc))
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(mod, module):
        runner.run(test)
    assert runner.failures == 0, f"{runner.failures} docstring example(s) failed in {module}"


def test_faults_beyond_paper_example_runs_and_says_what_the_theorem_covers(tmp_path):
    """examples/faults_beyond_paper.toml over its whole 20 s: each fault applies its own u
    (hand-computed below) and the two outside the class are reported as such."""
    import json

    import numpy as np

    from arftc.simulate.result import Result

    res = CliRunner().invoke(
        main, ["run", str(ROOT / "examples" / "faults_beyond_paper.toml"), "--out", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    assert "warning: the paper's theorem does not cover this run" in res.stderr
    info = json.loads(res.stdout[res.stdout.index("{") : res.stdout.rindex("}") + 1])
    assert [s.split(" ")[0] for s in info["outside_class"]] == ["faults[0]", "faults[2]"]
    r = Result.load(tmp_path / "faults-beyond-paper.npz")
    assert r.ok and r.meta["breakpoints"] == [2.0, 4.0, 7.0, 10.0, 14.0]
    t, u, v = r.t, np.asarray(r["u"]), np.asarray(r["v"])
    eta = np.where(t >= 2.0, 0.7 + 0.2 * np.cos(0.5 * t), 1.0)
    np.testing.assert_allclose(u[:, 1], eta * v[:, 1], rtol=1e-13, atol=1e-13)
    limp = (t >= 4.0) & (t < 7.0)
    drift = t >= 10.0
    assert np.all(u[limp, 0] == 0.0)
    np.testing.assert_allclose(
        u[drift, 0], np.minimum(1.0 + 0.5 * (t[drift] - 10.0), 3.0), atol=1e-12
    )
    healthy = ~limp & ~drift
    np.testing.assert_array_equal(u[healthy, 0], v[healthy, 0])
    assert np.abs(r.z1[t >= 5.0]).max() < 0.1


def test_every_fault_type_is_in_the_docs_table():
    from arftc.faults import FAULT_TYPES

    text = (ROOT / "docs" / "scenarios.md").read_text()
    rows = re.findall(r"^\| `([a-z_]+)` \|", text, flags=re.M)
    assert sorted(rows) == sorted(FAULT_TYPES)
