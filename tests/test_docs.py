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


PY_EXAMPLES = sorted(EXAMPLES.glob("*.py"))
TOML_EXAMPLES = [
    # a comparison runs ARFTC with b and -b (a stiff start-up): one trial takes minutes; the
    # ablation study has eight controllers (eight compiled structures)
    pytest.param(p, marks=pytest.mark.slow) if p.name.startswith(("compare", "ablation")) else p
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
    """Each examples/*.toml is valid and runs: a scenario file for a short horizon,
    a campaign spec for one draw, a tuning or comparison file for one trial at 2 s."""
    text = path.read_text()
    runner = CliRunner()
    short = ["--set", "simulation.t_final=2", "--no-progress", "--out", str(tmp_path / "t")]
    # a wrong-signed start of the Nussbaum gain (a drawn k0, or -b) stops at a small budget
    cheap = ["--set", "simulation.max_steps=3000", "--set", "simulation.max_num_steps=3000"]
    if re.search(r"^\[campaign\]", text, flags=re.M):
        res = runner.invoke(
            main,
            ["campaign", str(path), "--runs", "1", "--workers", "1", "--no-progress"]
            + ["--out", str(tmp_path / "c")],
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
