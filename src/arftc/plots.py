"""Journal-quality figures of closed-loop runs (matplotlib, no display needed).

Every figure is a :class:`matplotlib.figure.Figure` attached to an Agg canvas
(:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`): nothing goes through
``pyplot``, so no global figure state is kept or shared between calls and no
screen or interactive backend is needed. The style is defined once, in
:data:`JOURNAL_RC`, and applied with :func:`journal_style` (a
:func:`matplotlib.rc_context`) while a figure is built and while it is saved; the
global ``rcParams`` are left as they were.

Fault onsets (``result.meta["breakpoints"]``) are drawn on every panel as thin
dashed vertical lines (``gid="fault-onset"``), labelled "failure" on the top panel.

A start-up spike of the control signal is typically 1e3-1e5 times its settled level in
this scheme, which flattens the settled signal into a line on a linear axis. When
:func:`settled_window` finds such a spike (peak over :data:`SPIKE_RATIO` times the
settled level), :func:`plot_run` adds a second, zoomed panel below the control panel,
showing ``t >= t_s`` on y-limits taken from the settled signal alone, and says so in the
panel's label ("zoom, t >= t_s"; the peak is quoted); :func:`zoom_inset` does the same as an
inset for fixed-layout figures (:mod:`arftc.report.figures`).

Examples
--------
>>> from arftc.scenarios.paper import paper_scenario
>>> from arftc.simulate.integrate import SimulationOptions
>>> r = paper_scenario(2).run(options=SimulationOptions(t_final=40.0, dt=0.01))
>>> fig = plot_run(r, "figures/case2")  # writes case2.png and case2.pdf  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.rcsetup import cycler  # mpl.cycler (the validating one), which mpl's stub lacks

from arftc.core.files import atomic_path
from arftc.simulate.result import Result

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType  # the rcParams names

__all__ = [
    "DOUBLE_COLUMN",
    "FAULT_GID",
    "JOURNAL_RC",
    "SINGLE_COLUMN",
    "SPIKE_RATIO",
    "ZOOM_GID",
    "SettledWindow",
    "available_signals",
    "journal_style",
    "new_figure",
    "plot_comparison",
    "plot_run",
    "save_figure",
    "settled_window",
    "zoom_inset",
]

#: Figure width (in) of a two-column (full page width) journal figure.
DOUBLE_COLUMN = 6.5
#: Figure width (in) of a single-column journal figure.
SINGLE_COLUMN = 3.5
#: Resolution (dots per inch) of saved raster figures.
DPI = 200
#: ``gid`` of the dashed vertical lines marking fault onsets.
FAULT_GID = "fault-onset"

#: ``gid`` of a zoomed axes (panel or inset) showing a control signal after its start-up.
ZOOM_GID = "settled-zoom"
#: A control signal whose peak exceeds its settled level by more than this gets a zoomed view.
SPIKE_RATIO = 20.0
#: Signals that are control inputs (they get a zoomed view of their settled part).
_CONTROL_SIGNALS = ("u", "v", "u_star")

#: Colour-blind-safe line colours (Okabe-Ito), dark enough for print.
_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
_LINESTYLES = ("-", "--", "-.", ":")

#: The journal style: serif 8 pt text, thin lines, inward ticks, light grid.
JOURNAL_RC: dict[RcKeyType, Any] = {
    # text
    "font.family": "serif",
    "font.serif": ["DejaVu Serif"],
    "mathtext.fontset": "dejavuserif",
    "font.size": 8.0,
    "axes.labelsize": 8.0,
    "axes.titlesize": 9.0,
    "legend.fontsize": 7.0,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    # lines and axes
    "lines.linewidth": 0.9,
    "lines.markersize": 3.0,
    "axes.linewidth": 0.6,
    "axes.prop_cycle": cycler(color=list(_COLORS)),
    "axes.xmargin": 0.0,
    "axes.ymargin": 0.06,
    "axes.grid": True,
    "axes.axisbelow": True,
    "grid.color": "0.88",
    "grid.linestyle": "-",
    "grid.linewidth": 0.4,
    # ticks: inward, on all four sides
    "xtick.direction": "in",
    "ytick.direction": "in",
    "xtick.top": True,
    "ytick.right": True,
    "xtick.major.size": 3.0,
    "ytick.major.size": 3.0,
    "xtick.minor.size": 1.5,
    "ytick.minor.size": 1.5,
    "xtick.major.width": 0.5,
    "ytick.major.width": 0.5,
    "xtick.minor.width": 0.4,
    "ytick.minor.width": 0.4,
    "xtick.major.pad": 2.5,
    "ytick.major.pad": 2.5,
    # legend
    "legend.frameon": True,
    "legend.fancybox": False,
    "legend.framealpha": 0.85,
    "legend.edgecolor": "0.75",
    "legend.borderpad": 0.3,
    "legend.handlelength": 1.8,
    "legend.handletextpad": 0.5,
    "legend.columnspacing": 1.2,
    "legend.labelspacing": 0.25,
    # figure and output
    "figure.figsize": (DOUBLE_COLUMN, 4.0),
    "figure.dpi": 100,
    "figure.facecolor": "white",
    "figure.autolayout": True,
    "savefig.dpi": DPI,
    "savefig.bbox": "standard",  # keep the stated size: width_px == round(width_in * dpi)
    "savefig.facecolor": "white",
    "pdf.fonttype": 42,  # embed TrueType, as journals require
    "ps.fonttype": 42,
}

#: Mathtext symbols of the signals of an ARFTC run (others are shown verbatim).
_SYMBOLS: dict[str, str] = {
    "y": "y",
    "y_r": "y_r",
    "z": "z",
    "z1": "z_1",
    "u": "u",
    "v": "v",
    "u_star": "u^*",
    "alpha": r"\alpha",
    "alpha_dot": r"\dot{\alpha}",
    "theta_hat": r"\hat{\theta}",
    "psi_hat": r"\hat{\psi}",
    "k": "k",
    "N": r"N(k)",
    "l": "l",
    "x": "x",
    "xi": r"\xi",
    "xhat": r"\hat{x}",
    "x_tilde": r"\tilde{x}",
    "sigma": r"\sigma",
}

#: Most component lines given a legend entry each.
_MAX_LEGEND = 8


def journal_style(rc: Mapping[RcKeyType, Any] | None = None) -> AbstractContextManager[None]:
    """The journal style as a context manager.

    Parameters
    ----------
    rc : mapping, optional
        rcParams overriding :data:`JOURNAL_RC` (e.g. ``{"font.size": 9}``).

    Returns
    -------
    contextlib.AbstractContextManager
        A :func:`matplotlib.rc_context`; the previous rcParams are restored on exit.

    Examples
    --------
    >>> with journal_style():
    ...     fig = Figure(figsize=(SINGLE_COLUMN, 2.5))
    """
    return mpl.rc_context({**JOURNAL_RC, **(dict(rc) if rc else {})})


# ---------------------------------------------------------------------------
# signals
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Signal:
    """A signal resolved for plotting: data (N, k), line labels and axis label."""

    name: str
    data: np.ndarray
    labels: tuple[str, ...]
    ylabel: str


def available_signals(result: Result) -> list[str]:
    """Names accepted by :func:`plot_run` and :func:`plot_comparison` for ``result``.

    Parameters
    ----------
    result : Result

    Returns
    -------
    list of str
        ``"z1"`` (if ``z`` is present) followed by the sorted names in
        ``result.signals``. A single component, such as ``"u_2"``, is accepted too.
    """
    names = sorted(result.signals)
    return (["z1"] if "z" in result.signals else []) + names


def _math(sym: str) -> str:
    return f"${sym}$"


def _component_label(name: str, j: int) -> str:
    sym = _SYMBOLS.get(name)
    return _math(f"{{{sym}}}_{{{j}}}") if sym else f"{name}_{j}"


def _resolve(result: Result, name: str, units: Mapping[str, str] | None = None) -> _Signal:
    """Look ``name`` up in ``result``; raise ValueError listing the names it has."""
    sig = result.signals
    if name == "z1" and "z" in sig:
        data = np.asarray(sig["z"])[:, :1]
        labels: tuple[str, ...] = (_math(_SYMBOLS["z1"]),)
        ylabel = labels[0]
    elif name in sig:
        arr = np.asarray(sig[name])
        data = arr.reshape(arr.shape[0], -1)
        sym = _SYMBOLS.get(name)
        if data.shape[1] == 1:
            labels = (_math(sym) if sym else name,)
            ylabel = labels[0]
        else:
            labels = tuple(_component_label(name, j + 1) for j in range(data.shape[1]))
            ylabel = _math(f"{{{sym}}}_k") if sym else f"{name}_k"
    else:
        cols = result.columns()
        if name not in cols:
            have = ", ".join(repr(s) for s in available_signals(result))
            raise ValueError(
                f"unknown signal {name!r}; available: {have} "
                "(or one component of a vector signal, such as 'u_1')"
            )
        data = np.asarray(cols[name])[:, None]
        base, _, idx = name.rpartition("_")
        labels = (_component_label(base, int(idx)) if idx.isdigit() else name,)
        ylabel = labels[0]
    unit = (units or {}).get(name)
    if unit:
        ylabel = f"{ylabel} ({unit})"
    n = min(len(result.t), data.shape[0])
    return _Signal(name, data[:n].astype(float, copy=False), labels, ylabel)


def _breakpoints(result: Result) -> list[float]:
    """Fault onsets of ``result`` within its time span."""
    bps = result.meta.get("breakpoints")
    if bps is None:  # older results: fall back on the configured faults
        bps = [f["onset"] for f in result.config.get("faults", []) if "onset" in f]
    if len(result.t) == 0:
        return []
    t0, t1 = float(result.t[0]), float(result.t[-1])
    return sorted({float(b) for b in bps if t0 < float(b) <= t1})


def _mark_faults(ax: Axes, onsets: Iterable[float], *, label: bool) -> None:
    """Dashed vertical lines at the fault onsets, with a small "failure" label."""
    for tf in onsets:
        ax.axvline(tf, color="0.3", lw=0.7, ls=(0, (4, 2)), zorder=1.5, gid=FAULT_GID)
        if label:
            ax.annotate(
                "failure",
                xy=(tf, 0.97),
                xycoords=ax.get_xaxis_transform(),
                xytext=(-1.5, 0.0),
                textcoords="offset points",
                rotation=90,
                ha="right",
                va="top",
                fontsize=6.5,
                color="0.3",
                gid=f"{FAULT_GID}-label",
            )


def _legend(ax: Axes, n_lines: int) -> None:
    if 1 < n_lines <= _MAX_LEGEND:
        ax.legend(loc="best", ncols=min(n_lines, 4))


def _width(width: float | str) -> float:
    if isinstance(width, str):
        try:
            return {"double": DOUBLE_COLUMN, "single": SINGLE_COLUMN}[width]
        except KeyError:
            raise ValueError(f"width must be 'single', 'double' or inches, not {width!r}") from None
    if not np.isfinite(width) or width <= 0:
        raise ValueError(f"width must be positive, not {width!r}")
    return float(width)


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches with its own Agg canvas (no pyplot state).

    Use inside :func:`journal_style` for the journal look; save with :func:`save_figure`.
    """
    fig = Figure(figsize=(width, height), layout="tight")
    FigureCanvasAgg(fig)
    return fig


# ---------------------------------------------------------------------------
# the settled part of a control signal with a start-up spike
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SettledWindow:
    """Where a signal has settled after its start-up spike, and the y-limits that show it.

    Attributes
    ----------
    t_settle : float
        Start of the zoomed window (s).
    ylim : (float, float)
        y-limits bracketing the signal over ``t >= t_settle`` (with a small margin).
    peak : float
        Largest magnitude of the signal over the whole run.
    level : float
        Largest magnitude over ``t >= t_settle``.
    """

    t_settle: float
    ylim: tuple[float, float]
    peak: float
    level: float

    @property
    def label(self) -> str:
        """Short text naming the zoom, for a panel label or an inset title."""
        return f"zoom, $t \\geq {self.t_settle:.3g}$ s (start-up peak {self.peak:.2g} off scale)"

    @property
    def short_label(self) -> str:
        """The label shortened for an inset title."""
        return f"zoom $t \\geq {self.t_settle:.3g}$ s (peak {self.peak:.2g})"


def settled_window(
    t: np.ndarray, data: np.ndarray, *, ratio: float = SPIKE_RATIO
) -> SettledWindow | None:
    """The settled part of a signal with a start-up spike, or None if it has none.

    The settled level ``L`` is the largest magnitude over the second half of the run. The
    signal has a spike when its peak exceeds ``ratio * L``; the window then starts just
    after the last sample of the first half whose magnitude exceeds ``3 L`` (so a fault
    transient of the first half larger than that is left out too; the full panel shows it).

    Parameters
    ----------
    t : (N,) array
        Sample times.
    data : (N,) or (N, k) array
        The signal (all components are taken together).
    ratio : float
        Peak-to-settled-level ratio above which a spike is reported.

    Returns
    -------
    SettledWindow or None
        None when there is no spike, or too few finite samples to tell.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> u = 1e4 * np.exp(-t / 0.05) + np.sin(t)
    >>> w = settled_window(t, u)
    >>> w.ylim[0] < -0.9 and w.ylim[1] < 3.5 and w.peak > 9e3  # settled: within 3x its level
    True
    """
    t = np.asarray(t, dtype=float)
    arr = np.asarray(data, dtype=float)
    arr = arr.reshape(arr.shape[0], -1)[: len(t)]
    t = t[: len(arr)]
    ok = np.all(np.isfinite(arr), axis=1)
    t, arr = t[ok], arr[ok]
    if len(t) < 8 or t[-1] <= t[0]:
        return None
    mag = np.max(np.abs(arr), axis=1)
    half = t[0] + 0.5 * (t[-1] - t[0])
    late = mag[t >= half]
    level = float(late.max()) if late.size else 0.0
    peak = float(mag.max())
    if peak <= ratio * level or peak == 0.0:
        return None
    big = np.flatnonzero((mag > 3.0 * level) & (t < half))
    i0 = min(int(big[-1]) + 1, len(t) - 1) if big.size else 0
    settled = arr[i0:]
    lo, hi = float(settled.min()), float(settled.max())
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1e-12) * 0.1 + 1e-12
    return SettledWindow(
        t_settle=float(t[i0]),
        ylim=(lo - pad, hi + pad),
        peak=peak,
        level=float(np.max(np.abs(settled))),
    )


def _is_control(name: str) -> bool:
    base, _, idx = name.rpartition("_")
    return name in _CONTROL_SIGNALS or (idx.isdigit() and base in _CONTROL_SIGNALS)


def zoom_inset(
    ax: Axes,
    t: np.ndarray,
    data: np.ndarray,
    *,
    onsets: Iterable[float] = (),
    styles: Sequence[Mapping[str, Any]] | None = None,
) -> Axes | None:
    """An inset on ``ax`` zooming on the settled part of ``data`` after a start-up spike.

    The inset (``gid`` :data:`ZOOM_GID`) shows ``t >= t_settle`` of :func:`settled_window`
    on the settled y-limits and is titled with the window; it is put in the half of ``ax``
    away from the settled level, so it hides the spike's empty side rather than the signal.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The full-range axes (already drawn).
    t, data : arrays
        The signal as drawn on ``ax``, ``(N,)`` and ``(N,)`` or ``(N, k)``.
    onsets : iterable of float
        Fault onsets to mark in the inset.
    styles : sequence of mapping, optional
        Line keyword arguments per component (colour, line style); by default those of
        the first lines drawn on ``ax``.

    Returns
    -------
    matplotlib.axes.Axes or None
        The inset, or None when the signal has no spike (nothing is drawn).
    """
    t = np.asarray(t, dtype=float)
    arr = np.asarray(data, dtype=float)
    arr = arr.reshape(arr.shape[0], -1)
    win = settled_window(t, arr)
    if win is None:
        return None
    y0, y1 = ax.get_ylim()
    centre = (0.5 * (win.ylim[0] + win.ylim[1]) - y0) / (y1 - y0) if y1 > y0 else 0.5
    bottom = 0.47 if centre < 0.5 else 0.1
    ins = ax.inset_axes((0.42, bottom, 0.55, 0.4))
    ins.set_gid(ZOOM_GID)
    sel = t[: len(arr)] >= win.t_settle
    tt = t[: len(arr)][sel]
    if styles is None:
        drawn = [ln for ln in ax.get_lines() if ln.get_gid() != FAULT_GID]
        styles = [{"color": ln.get_color(), "ls": ln.get_linestyle()} for ln in drawn] or None
    for j in range(arr.shape[1]):
        kw = dict(styles[j % len(styles)]) if styles else {}
        ins.plot(tt, arr[sel, j], lw=0.7, **kw)
    ins.set_xlim(float(tt[0]), float(tt[-1]))
    ins.set_ylim(*win.ylim)
    ins.set_title(win.short_label, fontsize=5.5, pad=2)
    ins.tick_params(labelsize=5.5)
    ins.grid(True)
    _mark_faults(ins, [o for o in onsets if o >= win.t_settle], label=False)
    return ins


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------


def plot_run(
    result: Result,
    path: str | Path | None = None,
    *,
    signals: Sequence[str] | str = ("y", "z1", "u"),
    width: float | str = "double",
    height: float | None = None,
    units: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Figure:
    """Stacked time-history panels of one run, sharing the time axis.

    Parameters
    ----------
    result : Result
        The run.
    path : str or Path, optional
        Where to save the figure (see :func:`save_figure`): a ``.png`` or ``.pdf``
        suffix writes that file, no suffix writes both. Nothing is written if omitted.
    signals : sequence of str or str
        One panel per name: ``"y"`` (drawn with ``y_r`` dashed when the run has it),
        ``"z1"`` (tracking error ``z[:, 0]``), any name in ``result.signals`` (a
        vector signal gives one line per component, ``u_1, ..., u_q``) or a single
        component such as ``"u_2"``.
    width : float or {"double", "single"}
        Figure width in inches, or a journal column: 6.5 in (two-column) or 3.5 in.
    height : float, optional
        Figure height in inches; default 1.45 in per panel plus 0.45 in.
    units : mapping, optional
        Units appended to the y labels, e.g. ``{"u": "N m"}``; time is in s.
    title : str, optional
        Title of the top panel.

    Returns
    -------
    matplotlib.figure.Figure
        On an Agg canvas; not registered with pyplot.

    Raises
    ------
    ValueError
        If a signal name is unknown (the message lists the available ones), or
        ``signals`` is empty.
    """
    names = (signals,) if isinstance(signals, str) else tuple(signals)
    if not names:
        raise ValueError("signals must name at least one signal")
    if len(result.t) == 0:  # (e.g. a window outside the run)
        raise ValueError("the result has no samples to plot")
    resolved = [_resolve(result, n, units) for n in names]  # fail before drawing
    ref = None
    if "y" in names and "y_r" in result.signals:
        ref = _resolve(result, "y_r", units)
    t = np.asarray(result.t, dtype=float)
    onsets = _breakpoints(result)
    # a control signal with a start-up spike gets a zoomed panel of its settled part below it
    zooms = {
        i: win
        for i, sig in enumerate(resolved)
        if _is_control(sig.name)
        and (win := settled_window(t[: len(sig.data)], sig.data)) is not None
    }
    n_panels = len(names) + len(zooms)
    w = _width(width)
    h = height if height is not None else 1.45 * n_panels + 0.45

    with journal_style():
        fig = new_figure(w, h)
        all_axes = list(fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0])
        axes, k = [], 0
        for i in range(len(resolved)):
            axes.append(all_axes[k])
            k += 2 if i in zooms else 1
        for i, (ax, sig) in enumerate(zip(axes, resolved, strict=True)):
            n = len(sig.data)
            step = sig.name == "fault_mode" or sig.name.startswith("fault_mode_")
            for j, lab in enumerate(sig.labels):
                ax.plot(
                    t[:n], sig.data[:, j], label=lab, drawstyle="steps-post" if step else "default"
                )
            ylabel = sig.ylabel
            n_lines = len(sig.labels)
            if sig.name == "y" and ref is not None:
                ax.plot(
                    t[: len(ref.data)], ref.data[:, 0], ls="--", color="0.2", label=ref.labels[0]
                )
                ylabel = f"{sig.ylabel}, {ref.ylabel}"
                n_lines += 1
            n_lines += _overlay_implementation(ax, sig.name, result, t, ax.get_lines())
            if step:
                ax.set_yticks([0, 1, 2])
            ax.set_ylabel(ylabel)
            _mark_faults(ax, onsets, label=i == 0)
            _legend(ax, n_lines)
            if not result.ok and result.failure is not None:
                ax.axvline(result.failure.time, color="#D55E00", lw=0.7, ls=":", gid="run-failure")
            if i in zooms:
                _zoom_panel(all_axes[all_axes.index(ax) + 1], t, sig, zooms[i], onsets)
                ax.set_ylabel(f"{ylabel}\n(full range)")
        all_axes[-1].set_xlabel("$t$ (s)")
        if len(t) and t[-1] > t[0]:  # (one sample: matplotlib's own margins around it)
            all_axes[-1].set_xlim(float(t[0]), float(t[-1]))
        if title:
            axes[0].set_title(title)
        if path is not None:
            save_figure(fig, path)
    return fig


def _overlay_implementation(ax: Axes, name: str, result: Result, t: np.ndarray, lines: Any) -> int:
    """On a sampled run (``[implementation]``): the measured ``y`` under the true one, the
    controller's commands ``v`` (dotted) with the applied ``u``, the actuator limits and the
    start of a loss of stability. Returns the number of labelled lines added."""
    info = result.meta.get("implementation")
    if not info:
        return 0
    added = 0
    if name == "y" and "y_meas" in result.signals:
        ym = result.signals["y_meas"]
        ax.plot(t[: len(ym)], ym, lw=0.5, color="0.55", alpha=0.8, label="$y$ measured", zorder=1)
        added += 1
    if name == "u" and "v" in result.signals:
        v = np.asarray(result.signals["v"]).reshape(len(result.signals["v"]), -1)
        colors = [ln.get_color() for ln in lines]
        for j in range(v.shape[1]):
            c = colors[j] if j < len(colors) else None
            lab = "commanded $v$" if j == 0 else None
            ax.plot(t[: len(v)], v[:, j], ls=":", lw=0.8, color=c, label=lab)
        added += 1
        lim = info.get("limits", 0)
        lims = lim if isinstance(lim, list) else [lim] * v.shape[1]
        for j, U in enumerate(lims if len(lims) == v.shape[1] else lims * v.shape[1]):
            if U and U > 0:
                c = colors[j] if j < len(colors) else "0.3"
                for sgn in (1, -1):
                    ax.axhline(sgn * U, color=c, lw=0.6, ls="-.", alpha=0.7, gid="actuator-limit")
        if v.size:
            lo, hi = np.nanmin(result.signals["u"]), np.nanmax(result.signals["u"])
            top = max(abs(lo), abs(hi), *(U for U in lims if U)) if np.isfinite(lo) else 1.0
            ax.set_ylim(-1.3 * top, 1.3 * top)  # the applied u in view; v may exceed it
    t_unst = info.get("unstable_from")
    if isinstance(t_unst, (int, float)) and np.isfinite(t_unst):  # (a file's "nan": no line)
        ax.axvline(t_unst, color="#CC79A7", lw=0.7, ls="--", gid="unstable-from")
    return added


def _zoom_panel(ax: Axes, t: np.ndarray, sig: _Signal, win: SettledWindow, onsets) -> None:
    """The zoomed panel of a control signal: all of it drawn, y-limits of its settled part."""
    n = len(sig.data)
    for j, lab in enumerate(sig.labels):
        ax.plot(t[:n], sig.data[:, j], label=lab)
    ax.set_ylim(*win.ylim)
    ax.axvspan(float(t[0]), win.t_settle, color="0.93", lw=0, zorder=0.5)
    ax.set_ylabel(f"{sig.ylabel}\n(zoom)")
    ax.set_gid(ZOOM_GID)
    ax.text(
        0.995, 0.96, win.label, transform=ax.transAxes, ha="right", va="top", fontsize=6.5,
        color="0.25", bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.0},
    )  # fmt: skip
    _mark_faults(ax, onsets, label=False)


def plot_comparison(
    results: Mapping[str, Result],
    signal: str,
    path: str | Path | None = None,
    *,
    title: str | None = None,
    ylim: tuple[float, float] | None = None,
    width: float | str = "single",
    height: float = 2.4,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """One signal of several runs overlaid on one axes, labelled by run name.

    Parameters
    ----------
    results : mapping of str to Result
        Runs by legend label, e.g. ``{"ARFTC": r1, "RAC": r2}``; drawn in order.
    signal : str
        Name to plot (as in :func:`plot_run`): ``"z1"``, ``"y"``, ``"u"``, ``"u_1"``...
        A vector signal draws every component of each run, in the run's colour.
    path : str or Path, optional
        Where to save the figure (see :func:`save_figure`).
    title : str, optional
        Axes title.
    ylim : (float, float), optional
        y-axis limits (useful when one run has a much larger transient).
    width : float or {"double", "single"}
        Figure width in inches, or a journal column (default single, 3.5 in).
    height : float
        Figure height in inches.
    units : mapping, optional
        Units appended to the y label.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``results`` is empty or a run lacks ``signal`` (naming the run and the
        signals it has).
    """
    if not results:
        raise ValueError("results must hold at least one run")
    resolved: dict[str, _Signal] = {}
    for key, res in results.items():
        try:
            resolved[key] = _resolve(res, signal, units)
        except ValueError as exc:
            raise ValueError(f"run {key!r}: {exc}") from None
    onsets = sorted({tf for res in results.values() for tf in _breakpoints(res)})
    t_lo = min((float(r.t[0]) for r in results.values() if len(r.t)), default=0.0)
    t_hi = max((float(r.t[-1]) for r in results.values() if len(r.t)), default=1.0)

    with journal_style():
        fig = new_figure(_width(width), height)
        ax = fig.add_subplot()
        n_total = sum(len(sig.labels) for sig in resolved.values())
        for i, (key, sig) in enumerate(resolved.items()):
            t = np.asarray(results[key].t, dtype=float)[: len(sig.data)]
            color = _COLORS[i % len(_COLORS)]
            multi = len(sig.labels) > 1
            for j, lab in enumerate(sig.labels):
                ls = _LINESTYLES[(j if multi else i) % len(_LINESTYLES)]
                if not multi:
                    label = key
                elif n_total <= _MAX_LEGEND:
                    label = f"{key}: {lab}"
                else:  # too many lines: one legend entry per run
                    label = key if j == 0 else "_nolegend_"
                ax.plot(t, sig.data[:, j], color=color, ls=ls, label=label)
        ax.set_xlabel("$t$ (s)")
        ax.set_ylabel(next(iter(resolved.values())).ylabel)
        if t_hi > t_lo:
            ax.set_xlim(t_lo, t_hi)
        if ylim is not None:
            ax.set_ylim(*ylim)
        _mark_faults(ax, onsets, label=True)
        if len(resolved) > 1 or 1 < n_total <= _MAX_LEGEND:
            ax.legend(loc="best", ncols=1 if min(n_total, _MAX_LEGEND) <= 3 else 2)
        if title:
            ax.set_title(title)
        if path is not None:
            save_figure(fig, path)
    return fig


def save_figure(
    fig: Figure,
    path: str | Path,
    formats: Sequence[str] = ("png", "pdf"),
    *,
    dpi: float = DPI,
) -> list[Path]:
    """Save ``fig`` in the journal style, creating the parent directory.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        Output file. A suffix naming a supported format (``.png``, ``.pdf``,
        ``.svg``, ...) writes just that file; otherwise (no suffix, or an unknown
        one such as ``run.v2``) one file ``<path>.<fmt>`` is written per format.
    formats : sequence of str, or str
        Formats used when ``path`` has no format suffix (one name is one format).
    dpi : float
        Resolution of raster output: the PNG is ``round(width_in * dpi)`` pixels wide.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ValueError
        On an unsupported format.
    """
    if fig.canvas is None or not hasattr(fig.canvas, "get_supported_filetypes"):
        FigureCanvasAgg(fig)
    supported = fig.canvas.get_supported_filetypes()
    p = Path(path)
    suffix = p.suffix.lstrip(".").lower()
    if suffix in supported:
        targets = [(p, suffix)]
    else:
        fmts = [
            f.lstrip(".").lower() for f in ((formats,) if isinstance(formats, str) else formats)
        ]
        if not fmts:
            raise ValueError("formats must name at least one format")
        targets = [(Path(f"{p}.{f}"), f) for f in fmts]
    for _, fmt in targets:
        if fmt not in supported:
            raise ValueError(f"unsupported format {fmt!r}; use one of {sorted(supported)}")
    p.parent.mkdir(parents=True, exist_ok=True)
    written = []
    with journal_style():
        for out, fmt in targets:
            # reproducible PDFs: no creation date
            meta = {"CreationDate": None} if fmt == "pdf" else None
            with atomic_path(out) as tmp:
                fig.savefig(tmp, format=fmt, dpi=dpi, metadata=meta)
            written.append(out)
    return written
