"""arftc.report.html: self-contained report.html pages, and the three of them in a browser.

The unit tests check the embedding, the sortable tables and the guard against reading files
outside the report's directory. The browser test makes the three real reports (a 3 s
reproduction with one protocol, a 2-draw campaign, a 1-trial tuning study), opens each in
headless Chromium (Debian's ``chromium`` through Playwright), checks that it renders with no
console error, no failed image and no request but the page itself, sorts a table by clicking,
and saves a screenshot. Without a browser it skips, unless ``ARFTC_REQUIRE_BROWSER=1`` (CI).
"""

from __future__ import annotations

import base64
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from arftc.cli import main
from arftc.report.html import render_html, write_html_report

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("ARFTC_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg=="
)


def _srcs(page: str) -> list[str]:
    return re.findall(r'<img[^>]*src="([^"]+)"', page)


def test_images_and_image_links_are_embedded(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "a.png").write_bytes(PNG)
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "b.png").write_bytes(PNG)
    md = "# Title here\n\n![Fig. A](figures/a.png)\n\n- [b.png](plots/b.png)\n"
    page = render_html(md, base=tmp_path)
    srcs = _srcs(page)
    assert len(srcs) == 2
    for s in srcs:
        assert s.startswith("data:image/png;base64,")
        assert base64.b64decode(s.split(",", 1)[1]) == PNG
    assert "<figcaption>b.png</figcaption>" in page
    assert "<title>Title here</title>" in page
    assert "figures/a.png" not in page  # no path left to fetch


def test_missing_and_outside_figures_are_named_not_fetched(tmp_path):
    base = tmp_path / "rep"
    base.mkdir()
    (tmp_path / "secret.png").write_bytes(PNG)
    md = "# R\n\n![x](figures/none.png)\n\n![y](../secret.png)\n"
    page = render_html(md, base=base, source="report.md")
    assert _srcs(page) == []
    assert "(figure file missing: figures/none.png)" in page
    assert "outside the report's directory, not read: ../secret.png" in page
    assert "2 figure file(s) missing" in page and "from report.md" in page


def test_tables_are_sortable_and_the_page_is_offline(tmp_path):
    md = "# T\n\n| run | value |\n|---|---:|\n| a | 10 |\n| b | 9.5 |\n| c | 1e-3 |\n"
    page = render_html(md, base=tmp_path)
    assert '<table class="sortable">' in page
    assert "default-src 'none'" in page and "img-src data:" in page
    assert not re.search(r'(src|href)="https?://', page)


def test_extra_figures_and_write_beside_the_markdown(tmp_path):
    (tmp_path / "summary.md").write_text("# Study\n\ntext\n")
    (tmp_path / "history.png").write_bytes(PNG)
    out = write_html_report(tmp_path / "summary.md", figures=["history.png", "importance.png"])
    assert out == tmp_path / "report.html"
    page = out.read_text()
    assert '<h2 id="figures">Figures</h2>' in page and len(_srcs(page)) == 1


# ---------------------------------------------------------------------------
# the three real reports in headless Chromium
# ---------------------------------------------------------------------------

TINY_TUNE = """
[tune]
name = "tiny"
base = "paper-case2-v1"
trials = 1
seed = 1
[set]
"simulation.t_final" = 2.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.0
[space."controller.c[0]"]
low = 0.5
high = 5.0
[train]
seed = 1
runs = 1
[test]
seed = 5
runs = 1
"""

TINY_CAMPAIGN = """
[campaign]
name = "tiny"
base = "paper-case2-v1"
seed = 3
runs = 2
trajectories = true
trajectory_dt = 0.1
[set]
"simulation.t_final" = 3.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.5
[draws."faults[0].value"]
dist = "uniform"
low = 3.0
high = 9.0
[variants.ARFTC]
[success]
bound = 0.5
settle = 0.5
recovery = 1.0
"""


def _browser():
    """Playwright and a Chromium executable, or skip (fail when ARFTC_REQUIRE_BROWSER=1)."""
    why = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        why = "playwright is not installed (pip install -e '.[docs]')"
    if why is None and not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        why = f"no Chromium at {CHROMIUM} (apt-get install chromium)"
    if why is not None:
        if os.environ.get("ARFTC_REQUIRE_BROWSER") == "1":
            pytest.fail(f"ARFTC_REQUIRE_BROWSER=1 but {why}")
        pytest.skip(why)
    return sync_playwright


@pytest.fixture(scope="module")
def sync_playwright():
    """Playwright's entry point; resolved before ``reports`` so a skip costs no simulation."""
    return _browser()


@pytest.fixture(scope="module")
def reports(tmp_path_factory) -> dict[str, Path]:
    """The three report.html files, made by the commands a user types (small sizes)."""
    tmp = tmp_path_factory.mktemp("reports")
    runner = CliRunner()
    out = {}
    res = runner.invoke(
        main,
        ["reproduce", "--out", str(tmp / "rep"), "--t-final", "3", "--protocol", "default"]
        + ["--figure-format", "png", "--set", 'outputs.formats=["npz"]'],
    )
    assert res.exit_code == 0, res.output
    out["reproduce"] = tmp / "rep" / "report.html"
    (tmp / "c.toml").write_text(TINY_CAMPAIGN)
    args = ["campaign", str(tmp / "c.toml"), "--workers", "1", "--no-progress"]
    res = runner.invoke(main, [*args, "--out", str(tmp / "camp")])
    assert res.exit_code == 0, res.output
    (tmp / "camp" / "report.html").unlink()  # summarize must write it again
    res = runner.invoke(main, ["summarize", str(tmp / "camp")])
    assert res.exit_code == 0, res.output
    assert "report.html" in res.output
    out["summarize"] = tmp / "camp" / "report.html"
    (tmp / "t.toml").write_text(TINY_TUNE)
    res = runner.invoke(main, ["tune", str(tmp / "t.toml"), "--out", str(tmp / "tun")])
    assert res.exit_code == 0, res.output
    out["tune"] = tmp / "tun" / "report.html"
    for p in out.values():
        assert p.is_file()
    return out


@pytest.mark.slow
def test_the_three_reports_render_in_headless_chromium(sync_playwright, reports, tmp_path):
    """Each report renders with no console error or failed load, its images decode, a table
    sorts by a click; a screenshot of each is written (ARFTC_SCREENSHOTS=DIR keeps copies)."""
    keep = os.environ.get("ARFTC_SCREENSHOTS")
    with sync_playwright() as pw:
        browser = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"),  # a new, empty user data dir
            executable_path=CHROMIUM,
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1200, "height": 900},
        )
        try:
            for name, path in reports.items():
                page = browser.new_page()
                errors: list[str] = []
                requests: list[str] = []
                page.on(
                    "console",
                    lambda m, e=errors: e.append(m.text) if m.type in ("error", "warning") else 0,
                )
                page.on("pageerror", lambda exc, e=errors: e.append(str(exc)))
                page.on("requestfailed", lambda r, e=errors: e.append(f"failed: {r.url}"))
                page.on("request", lambda r, q=requests: q.append(r.url))
                page.goto(path.as_uri())
                page.wait_for_load_state("load")
                assert errors == [], f"{name}: {errors}"
                assert requests == [path.as_uri()], f"{name} requested {requests}"
                n_img, n_ok = page.evaluate(
                    "() => { const i = [...document.images];"
                    " return [i.length, i.filter(x => x.complete && x.naturalWidth > 0).length]; }"
                )
                assert n_img >= 1 and n_ok == n_img, f"{name}: {n_ok} of {n_img} images decoded"
                assert page.locator("table.sortable").count() >= 1
                shot = tmp_path / f"{name}.png"
                page.screenshot(path=str(shot))
                assert shot.stat().st_size > 20_000  # a rendered page, not a blank one
                if keep:
                    Path(keep).mkdir(parents=True, exist_ok=True)
                    shutil.copy(shot, Path(keep) / f"report-{name}.png")
                _check_sorting(page, name)
                assert errors == [], f"{name} after sorting: {errors}"
                page.close()
        finally:
            browser.close()


def _check_sorting(page, name: str) -> None:
    """Click the header of the table's numeric column with most distinct values: ascending,
    then descending; ties keep their order, so compare against a stable sort."""
    cols = page.evaluate(
        """() => [...document.querySelectorAll('table.sortable')].map((t, ti) => {
             const rows = [...t.tBodies[0].rows];
             return [...t.tHead.rows[0].cells].map((h, ci) => [ti, ci,
               rows.map(r => (r.cells[ci] ? r.cells[ci].textContent : ''))]);
           }).flat()"""
    )

    def num(s: str) -> float:
        m = re.match(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", s.strip())
        return float(m.group(0)) if m else float("nan")

    best = None
    for ti, ci, texts in cols:
        vals = [num(s) for s in texts]
        if len(texts) >= 2 and all(np.isfinite(vals)) and len(set(vals)) >= 2:
            if best is None or len(set(vals)) > len(set(best[2])):
                best = (ti, ci, vals)
    assert best is not None, f"{name}: no numeric column with two distinct values to sort"
    ti, ci, vals = best
    header = page.locator("table.sortable").nth(ti).locator("thead th").nth(ci)
    for order in ("ascending", "descending"):
        header.click()
        got = page.evaluate(
            f"() => [...document.querySelectorAll('table.sortable')[{ti}].tBodies[0].rows]"
            f".map(r => r.cells[{ci}].textContent)"
        )
        got_vals = [num(s) for s in got]
        want = sorted(vals, reverse=order == "descending")
        assert got_vals == want, f"{name}: column {ci} not {order}: {got_vals}"
        assert header.get_attribute("aria-sort") == order
