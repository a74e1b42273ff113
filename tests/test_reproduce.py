"""`arftc reproduce` end to end (short horizon that still contains the failure at 30 s)."""

from __future__ import annotations

import csv

import pytest
from click.testing import CliRunner
from matplotlib.image import imread

from arftc.cli import main
from arftc.plots import DOUBLE_COLUMN, DPI, SINGLE_COLUMN


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    res = CliRunner().invoke(
        main,
        ["reproduce", "--out", str(out), "--t-final", "33", "--set", "controller.gamma_rho=1.0"],
    )
    assert res.exit_code == 0, res.output
    return out, res.output


def test_every_file_exists(repro):
    out, _ = repro
    for p in ("report.md", "metrics.csv", "metrics.md"):
        assert (out / p).stat().st_size > 0
    for preset_sfx in ("", "_printed"):
        for name in ("fig1_output", "fig2_case1", "fig3_case2", "fig4_case3"):
            for ext in ("png", "pdf"):
                assert (out / "figures" / f"{name}{preset_sfx}.{ext}").stat().st_size > 1000
    for case in (1, 2, 3):
        for sfx in ("", "-rac", "-printed", "-rac-printed"):
            for ext in ("npz", "mat", "csv", "json"):
                assert (out / "results" / f"paper-case{case}{sfx}-v1.{ext}").exists()


def test_metrics_table_has_one_row_per_case_and_controller(repro):
    out, _ = repro
    with (out / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    keys = {(r["preset"], r["case"], r["controller"]) for r in rows}
    assert len(rows) == len(keys) == 12
    assert keys == {
        (p, str(c), k) for p in ("default", "printed") for c in (1, 2, 3) for k in ("ARFTC", "RAC")
    }
    md = (out / "metrics.md").read_text().strip().splitlines()
    assert len(md) == 2 + 12


def test_report_embeds_figures_and_states_claims(repro):
    out, output = repro
    text = (out / "report.md").read_text()
    for name in ("fig1_output.png", "fig2_case1.png", "fig3_case2.png", "fig4_case3.png"):
        assert f"figures/{name}" in text
    assert text.count("Criterion:") == 3
    assert "Fairness rule" in text and "controller.gamma_rho = 1.0" in text
    assert "holds" in output


def test_figures_have_the_stated_size(repro):
    out, _ = repro
    for name, width in (("fig1_output", SINGLE_COLUMN), ("fig3_case2", DOUBLE_COLUMN)):
        img = imread(out / "figures" / f"{name}.png")
        assert img.shape[1] == round(width * DPI)
        assert img.std() > 0.01  # not blank


def test_bad_override_exits_2():
    res = CliRunner().invoke(
        main, ["reproduce", "--out", "/tmp/never", "--set", "controller.nope=1"]
    )
    assert res.exit_code == 2
    assert "controller.nope" in res.output and "Traceback" not in res.output
