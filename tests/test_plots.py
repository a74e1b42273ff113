"""Tests of arftc.plots: headless figures, saved files, fault markers, errors.

One real run of the paper example (Case 2: actuator 1 stuck from t = 30 s) is
simulated per module, long enough (35 s) to include the fault; a healthy run
(Case 1, no fault) is the second curve of the comparison plots.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread

from arftc.plots import (
    DOUBLE_COLUMN,
    FAULT_GID,
    JOURNAL_RC,
    SINGLE_COLUMN,
    available_signals,
    journal_style,
    plot_comparison,
    plot_run,
    save_figure,
)
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions
from arftc.simulate.result import Result, Status

ONSET = 30.0
DPI = 200
OPTIONS = SimulationOptions(t_final=35.0, dt=0.01)


@pytest.fixture(scope="module")
def run() -> Result:
    """Case 2 of the paper, 0-35 s: one stuck-actuator fault at 30 s."""
    r = paper_scenario(2).run(options=OPTIONS)
    assert r.ok and r.meta["breakpoints"] == [ONSET]
    return r


@pytest.fixture(scope="module")
def healthy() -> Result:
    """Case 1 of the paper, 0-35 s: no fault."""
    r = paper_scenario(1).run(options=OPTIONS)
    assert r.ok and r.meta["breakpoints"] == []
    return r


def fault_lines(ax) -> list:
    return [ln for ln in ax.get_lines() if ln.get_gid() == FAULT_GID]


def legend_texts(ax) -> list[str]:
    leg = ax.get_legend()
    return [] if leg is None else [t.get_text() for t in leg.get_texts()]


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels, read with matplotlib (and PIL if installed)."""
    img = imread(path)
    size = (img.shape[1], img.shape[0])
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - PIL is optional
        return size
    with Image.open(path) as im:
        assert im.size == size
    return size


# ---------------------------------------------------------------------------
# style and headless creation
# ---------------------------------------------------------------------------


def test_journal_style_applies_and_restores() -> None:
    before = dict(mpl.rcParams)
    with journal_style():
        assert mpl.rcParams["font.family"] == ["serif"]
        assert mpl.rcParams["xtick.direction"] == "in"
        assert mpl.rcParams["ytick.direction"] == "in"
        assert mpl.rcParams["axes.grid"] is True
        assert 8.0 <= mpl.rcParams["font.size"] <= 9.0
    with journal_style({"font.size": 9.0}):
        assert mpl.rcParams["font.size"] == 9.0
    assert dict(mpl.rcParams) == before
    assert JOURNAL_RC["savefig.dpi"] == DPI


def test_plot_run_is_headless_and_leaves_rcparams(run: Result) -> None:
    before = dict(mpl.rcParams)
    fig = plot_run(run)
    assert isinstance(fig, Figure)
    assert isinstance(fig.canvas, FigureCanvasAgg)
    assert dict(mpl.rcParams) == before
    fig.canvas.draw()  # renders without a display


def test_no_pyplot_and_no_display_needed() -> None:
    """In a fresh interpreter with no DISPLAY, plotting never imports pyplot."""
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from arftc.plots import plot_run, plot_comparison
        from arftc.simulate.result import Result, Status
        t = np.linspace(0.0, 2.0, 21)
        sig = {"y": np.sin(t), "y_r": np.cos(t), "z": np.c_[t, t], "u": np.c_[t, -t]}
        r = Result(t, sig, Status.OK, meta={"breakpoints": [1.0]})
        plot_run(r).canvas.draw()
        plot_comparison({"a": r, "b": r}, "z1").canvas.draw()
        assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("MPLBACKEND", None)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_figures_use_the_journal_style(run: Result) -> None:
    fig = plot_run(run)
    ax = fig.axes[-1]
    assert ax.xaxis.label.get_fontfamily() == ["serif"]
    assert 8.0 <= ax.xaxis.label.get_fontsize() <= 9.0
    assert fig.get_figwidth() == pytest.approx(DOUBLE_COLUMN)
    assert fig.get_layout_engine() is not None
    assert plot_run(run, width="single").get_figwidth() == pytest.approx(SINGLE_COLUMN)
    assert plot_run(run, width=5.0, height=3.0).get_size_inches() == pytest.approx((5.0, 3.0))


# ---------------------------------------------------------------------------
# plot_run content
# ---------------------------------------------------------------------------


def test_default_panels_labels_and_legends(run: Result) -> None:
    fig = plot_run(run)
    ax_y, ax_z, ax_u = fig.axes
    assert ax_y.get_ylabel() == "$y$, $y_r$"
    assert ax_z.get_ylabel() == "$z_1$"
    assert ax_u.get_ylabel() == "${u}_k$"
    assert ax_u.get_xlabel() == "$t$ (s)"
    assert legend_texts(ax_y) == ["$y$", "$y_r$"]
    assert legend_texts(ax_u) == ["${u}_{1}$", "${u}_{2}$"]
    # the data drawn is the run's
    data = [ln for ln in ax_z.get_lines() if ln.get_gid() != FAULT_GID]
    assert len(data) == 1
    np.testing.assert_array_equal(data[0].get_xdata(), run.t)
    np.testing.assert_array_equal(data[0].get_ydata(), run.z1)
    u_lines = [ln for ln in ax_u.get_lines() if ln.get_gid() != FAULT_GID]
    for j, ln in enumerate(u_lines):
        np.testing.assert_array_equal(ln.get_ydata(), run["u"][:, j])
    assert ax_u.get_xlim() == pytest.approx((run.t[0], run.t[-1]))


def test_fault_onset_marked_on_every_panel(run: Result) -> None:
    fig = plot_run(run)
    for ax in fig.axes:
        lines = fault_lines(ax)
        assert len(lines) == 1
        np.testing.assert_array_equal(lines[0].get_xdata(), [ONSET, ONSET])
        assert lines[0].get_linestyle() == "--"
    labels = [t for t in fig.axes[0].texts if t.get_text() == "failure"]
    assert len(labels) == 1


def test_no_fault_no_marker(healthy: Result) -> None:
    fig = plot_run(healthy)
    assert all(not fault_lines(ax) for ax in fig.axes)
    assert all(not ax.texts for ax in fig.axes)


def test_generic_signals(run: Result) -> None:
    fig = plot_run(run, signals=("psi_hat", "x_tilde", "theta_hat", "u_2", "fault_mode"))
    ax_psi, ax_xt, ax_th, ax_u2, ax_fm = fig.axes
    assert ax_psi.get_ylabel() == r"$\hat{\psi}$"
    assert legend_texts(ax_xt) == [r"${\tilde{x}}_{1}$", r"${\tilde{x}}_{2}$"]
    data = [ln for ln in ax_th.get_lines() if ln.get_gid() != FAULT_GID]
    assert len(data) == run["theta_hat"].shape[1]  # one line per component
    assert ax_th.get_legend() is None  # 55 entries would be unreadable
    u2 = [ln for ln in ax_u2.get_lines() if ln.get_gid() != FAULT_GID]
    np.testing.assert_array_equal(u2[0].get_ydata(), run["u"][:, 1])
    assert legend_texts(ax_fm) == ["fault_mode_1", "fault_mode_2"]
    assert plot_run(run, signals="z1").axes[0].get_ylabel() == "$z_1$"


def test_units_in_labels(run: Result) -> None:
    fig = plot_run(run, signals=("u",), units={"u": "N m"})
    assert fig.axes[0].get_ylabel() == "${u}_k$ (N m)"


def test_unknown_signal_raises_listing_available(run: Result) -> None:
    with pytest.raises(ValueError, match="unknown signal 'bogus'") as info:
        plot_run(run, signals=("y", "bogus"))
    msg = str(info.value)
    for name in ("'y'", "'y_r'", "'z1'", "'u'", "'theta_hat'"):
        assert name in msg
    assert available_signals(run)[0] == "z1"
    assert set(run.signals) <= set(available_signals(run))
    with pytest.raises(ValueError, match="at least one"):
        plot_run(run, signals=())
    with pytest.raises(ValueError, match="width"):
        plot_run(run, width="triple")


# ---------------------------------------------------------------------------
# saving
# ---------------------------------------------------------------------------


def test_path_without_suffix_writes_png_and_pdf(run: Result, tmp_path: Path) -> None:
    base = tmp_path / "sub" / "case2"
    fig = plot_run(run, base)
    png, pdf = base.with_suffix(".png"), base.with_suffix(".pdf")
    assert png.stat().st_size > 0 and pdf.stat().st_size > 0
    assert pdf.read_bytes().startswith(b"%PDF")
    w_in, h_in = fig.get_size_inches()
    assert png_size(png) == (round(w_in * DPI), round(h_in * DPI))
    assert png_size(png)[0] == round(DOUBLE_COLUMN * DPI)


@pytest.mark.parametrize("suffix", [".png", ".pdf"])
def test_suffix_selects_format(run: Result, tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"fig{suffix}"
    plot_run(run, path, signals=("z1",), width="single")
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    assert path.stat().st_size > 0
    if suffix == ".png":
        assert png_size(path)[0] == round(SINGLE_COLUMN * DPI)


def test_save_figure(run: Result, tmp_path: Path) -> None:
    fig = plot_run(run, signals=("y",), width="single", height=2.0)
    written = save_figure(fig, tmp_path / "a")
    assert written == [tmp_path / "a.png", tmp_path / "a.pdf"]
    assert all(p.stat().st_size > 0 for p in written)
    assert png_size(written[0]) == (round(SINGLE_COLUMN * DPI), round(2.0 * DPI))
    assert save_figure(fig, tmp_path / "b", formats=("svg",)) == [tmp_path / "b.svg"]
    assert save_figure(fig, tmp_path / "c.pdf") == [tmp_path / "c.pdf"]
    assert save_figure(fig, tmp_path / "d.v2", formats=("png",)) == [tmp_path / "d.v2.png"]
    low = save_figure(fig, tmp_path / "e.png", dpi=100)[0]
    assert png_size(low) == (round(SINGLE_COLUMN * 100), round(2.0 * 100))
    with pytest.raises(ValueError, match="unsupported format 'xyz'"):
        save_figure(fig, tmp_path / "f", formats=("xyz",))


def test_pdf_is_reproducible(run: Result, tmp_path: Path) -> None:
    fig = plot_run(run, signals=("z1",))
    a = save_figure(fig, tmp_path / "a.pdf")[0].read_bytes()
    b = save_figure(fig, tmp_path / "b.pdf")[0].read_bytes()
    assert a == b


# ---------------------------------------------------------------------------
# plot_comparison
# ---------------------------------------------------------------------------


def test_comparison_overlays_runs(run: Result, healthy: Result, tmp_path: Path) -> None:
    results = {"fault": run, "healthy": healthy}
    fig = plot_comparison(results, "z1", tmp_path / "cmp", title="Tracking error", ylim=(-0.1, 0.1))
    (ax,) = fig.axes
    assert legend_texts(ax) == ["fault", "healthy"]
    assert ax.get_title() == "Tracking error"
    assert ax.get_ylim() == pytest.approx((-0.1, 0.1))
    assert ax.get_ylabel() == "$z_1$" and ax.get_xlabel() == "$t$ (s)"
    data = [ln for ln in ax.get_lines() if ln.get_gid() != FAULT_GID]
    np.testing.assert_array_equal(data[0].get_ydata(), run.z1)
    np.testing.assert_array_equal(data[1].get_ydata(), healthy.z1)
    assert data[0].get_color() != data[1].get_color()
    # the fault of the faulty run is marked once
    lines = fault_lines(ax)
    assert len(lines) == 1
    np.testing.assert_array_equal(lines[0].get_xdata(), [ONSET, ONSET])
    png = tmp_path / "cmp.png"
    assert png_size(png) == (round(SINGLE_COLUMN * DPI), round(fig.get_figheight() * DPI))
    assert (tmp_path / "cmp.pdf").stat().st_size > 0


def test_comparison_of_vector_signal(run: Result, healthy: Result) -> None:
    fig = plot_comparison({"ARFTC": run, "RAC": healthy}, "u", width="double")
    assert fig.get_figwidth() == pytest.approx(DOUBLE_COLUMN)
    assert legend_texts(fig.axes[0]) == [
        "ARFTC: ${u}_{1}$",
        "ARFTC: ${u}_{2}$",
        "RAC: ${u}_{1}$",
        "RAC: ${u}_{2}$",
    ]
    fig = plot_comparison({"ARFTC": run, "RAC": healthy}, "theta_hat")
    assert legend_texts(fig.axes[0]) == ["ARFTC", "RAC"]


def test_comparison_errors(run: Result) -> None:
    t = run.t
    other = Result(t, {"y": run["y"]}, Status.OK)
    with pytest.raises(ValueError, match=r"run 'other': unknown signal 'z1'; available: 'y'"):
        plot_comparison({"ARFTC": run, "other": other}, "z1")
    with pytest.raises(ValueError, match="at least one run"):
        plot_comparison({}, "z1")


# ---------------------------------------------------------------------------
# the control axis after a start-up spike (zoomed panel, inset)
# ---------------------------------------------------------------------------


def _spiky(t: np.ndarray) -> np.ndarray:
    """A start-up spike of 2e4 decaying in 0.05 s over a settled sinusoid of amplitude 1."""
    return np.column_stack([2e4 * np.exp(-t / 0.05) + np.sin(t), 0.5 * np.cos(t)])


def test_settled_window_brackets_the_settled_signal_not_the_spike():
    from arftc.plots import settled_window

    t = np.linspace(0.0, 20.0, 2001)
    u = _spiky(t)
    w = settled_window(t, u)
    assert w is not None and w.peak > 1.9e4
    after = u[t >= w.t_settle]
    assert w.ylim[0] <= after.min() and w.ylim[1] >= after.max()
    # the settled range: within 3x the late level (1) of it, never the spike (2e4)
    assert -1.5 < w.ylim[0] and w.ylim[1] < 3.5
    assert 0.0 < w.t_settle < 1.0  # the spike is over well before 1 s (3 x level at t = 0.5)
    assert "zoom" in w.label and "2e+04" in w.label


def test_settled_window_is_none_without_a_spike():
    from arftc.plots import settled_window

    t = np.linspace(0.0, 20.0, 2001)
    assert settled_window(t, np.column_stack([np.sin(t), 3 * np.cos(t)])) is None
    assert settled_window(t, 5.0 * np.exp(-t) + np.sin(t)) is None  # peak 5x level: readable
    assert settled_window(t[:3], np.ones(3)) is None


@pytest.fixture(scope="module")
def printed_run() -> Result:
    """Case 3 with the paper's printed constants, 0-8 s: a start-up peak of |u| about 2e4."""
    from arftc.scenarios.builtin import get_builtin

    r = get_builtin("paper-case3-printed-v1").run(options=SimulationOptions(t_final=8.0, dt=0.01))
    assert r.ok
    return r


def test_plot_run_adds_a_zoomed_control_panel_after_a_spike(printed_run, tmp_path):
    from arftc.plots import ZOOM_GID

    fig = plot_run(printed_run, tmp_path / "spike.png")
    zoomed = [ax for ax in fig.axes if ax.get_gid() == ZOOM_GID]
    assert len(fig.axes) == 4 and len(zoomed) == 1
    ax = zoomed[0]
    t, u = printed_run.t, np.asarray(printed_run["u"])
    text = " ".join(x.get_text() for x in ax.texts)
    t_s = float(text.split("geq ")[1].split("$")[0])
    settled = u[t >= t_s]
    lo, hi = ax.get_ylim()
    assert lo <= settled.min() and hi >= settled.max()
    assert hi - lo < 0.02 * np.abs(u).max()  # readable: far below the spike
    full = fig.axes[fig.axes.index(ax) - 1]
    assert full.get_ylim()[1] >= np.abs(u).max() * 0.9 or full.get_ylim()[0] <= -np.abs(u).max()
    assert "full range" in full.get_ylabel() and "zoom" in ax.get_ylabel()
    assert (tmp_path / "spike.png").stat().st_size > 10_000


def test_plot_run_has_no_zoom_panel_without_a_spike(run):
    from arftc.plots import ZOOM_GID

    fig = plot_run(run)  # the hand-tuned Case 2: peak about 12x the settled level
    assert len(fig.axes) == 3 and not [ax for ax in fig.axes if ax.get_gid() == ZOOM_GID]


def test_report_figure2_has_a_zoom_inset_after_a_spike(printed_run, tmp_path, monkeypatch):
    from arftc.plots import ZOOM_GID
    from arftc.report import figures

    seen = {}
    orig = figures.save_figure

    def keep(fig, path, *args):
        seen["fig"] = fig
        return orig(fig, path, *args)

    monkeypatch.setattr(figures, "save_figure", keep)
    figures.figure2(printed_run, tmp_path / "fig2")
    insets = [a for ax in seen["fig"].axes for a in ax.child_axes if a.get_gid() == ZOOM_GID]
    assert len(insets) == 1
    lo, hi = insets[0].get_ylim()
    t_s = insets[0].get_xlim()[0]
    settled = np.asarray(printed_run["u"])[printed_run.t >= t_s]
    assert lo <= settled.min() and hi >= settled.max() and hi - lo < 200.0
    assert "zoom" in insets[0].get_title()


def test_one_format_named_as_a_string_and_a_result_with_no_samples(healthy, tmp_path):
    """``formats="png"`` was read letter by letter ("unsupported format 'p'"); a result with
    no samples (a window outside the run) failed in a numpy reshape."""
    fig = plot_run(healthy, signals="y")
    assert [p.name for p in save_figure(fig, tmp_path / "one", formats="png")] == ["one.png"]
    assert [p.name for p in healthy.save(tmp_path / "r", formats="npz")] == ["r.npz"]
    with pytest.raises(ValueError, match="no samples to plot"):
        plot_run(healthy.window(100.0, 200.0))
