"""Figures 1-4 of the paper, redrawn from our runs in a journal style.

A control panel whose start-up spike dwarfs the settled signal (the printed constants give
peaks 1e3-1e4 times the settled level) gets an inset zooming on ``t >= t_s``, titled with
the window and the peak (:func:`arftc.plots.zoom_inset`); the full-range axes stay as drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..plots import (
    DOUBLE_COLUMN,
    SINGLE_COLUMN,
    _mark_faults,
    journal_style,
    new_figure,
    save_figure,
    zoom_inset,
)
from ..simulate.result import Result

__all__ = [
    "FIGURE_FORMATS",
    "FIGURE_FORMATS_ALLOWED",
    "figure1",
    "figure2",
    "figure_comparison",
    "figure_diagnostics",
]

FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf")
"""Each figure's files by default: the PNG (the report embeds it) and the PDF (for print)."""
FIGURE_FORMATS_ALLOWED: tuple[str, ...] = ("png", "pdf", "svg")
"""The figure formats the reproduction writes on request."""

COLORS = {"ARFTC": "#0072B2", "RAC": "#D55E00"}
STYLES = {"ARFTC": "-", "RAC": (0, (5, 1.5))}


def _onsets(r: Result) -> list[float]:
    return [float(b) for b in r.meta.get("breakpoints", []) if r.t[0] < b <= r.t[-1]]


def figure1(r: Result, path: Path, formats: Sequence[str] = FIGURE_FORMATS) -> list[Path]:
    """Fig. 1: plant output and reference signal (Case 1, ARFTC)."""
    with journal_style():
        fig = new_figure(SINGLE_COLUMN, 2.4)
        ax = fig.add_subplot()
        ax.plot(r.t, r["y"], color=COLORS["ARFTC"], label="$y$")
        ax.plot(r.t, r["y_r"], color="k", ls=(0, (4, 2)), lw=0.8, label="$y_r$")
        ax.set_xlabel("$t$ (s)")
        ax.set_ylabel("$y$, $y_r$")
        ax.set_xlim(r.t[0], r.t[-1])
        ax.legend(loc="upper right", ncols=2)
        return save_figure(fig, path, formats)


def figure2(r: Result, path: Path, formats: Sequence[str] = FIGURE_FORMATS) -> list[Path]:
    """Fig. 2: Case 1 control signals (a) and tracking error (b), ARFTC."""
    with journal_style():
        fig = new_figure(DOUBLE_COLUMN, 2.5)
        ax1, ax2 = fig.subplots(1, 2)
        for k in range(r["u"].shape[1]):
            ax1.plot(r.t, r["u"][:, k], label=f"$u_{k + 1}$", ls="-" if k == 0 else (0, (4, 1.5)))
        ax1.set_ylabel("$u_k$")
        ax1.legend(loc="upper left")
        zoom_inset(ax1, r.t, r["u"], onsets=_onsets(r))
        ax2.plot(r.t, r.z1, color=COLORS["ARFTC"])
        ax2.set_ylabel("$z_1 = y - y_r$")
        for ax, tag in ((ax1, "(a)"), (ax2, "(b)")):
            ax.set_xlabel("$t$ (s)")
            ax.set_xlim(r.t[0], r.t[-1])
            ax.set_title(tag, fontsize=8)
        return save_figure(fig, path, formats)


def figure_comparison(
    runs: dict[str, Result],
    path: Path,
    *,
    error_ylim: float | None = None,
    u_ylim: tuple[float, float] | None = None,
    formats: Sequence[str] = FIGURE_FORMATS,
) -> list[Path]:
    """Figs. 3 and 4: tracking error ARFTC vs RAC (a), control signals of each (b, c)."""
    with journal_style():
        fig = new_figure(DOUBLE_COLUMN, 4.6)
        axes = fig.subplots(2, 2)
        ax_e = axes[0, 0]
        for name, r in runs.items():
            ax_e.plot(r.t, r.z1, color=COLORS.get(name), ls=STYLES.get(name, "-"), label=name)
        ax_e.set_ylabel("$z_1 = y - y_r$")
        ax_e.legend(loc="upper left")
        if error_ylim is not None:
            ax_e.set_ylim(-error_ylim, error_ylim)
        panels = [axes[0, 1], axes[1, 0]]
        for ax, (name, r) in zip(panels, runs.items(), strict=False):
            for k in range(r["u"].shape[1]):
                ax.plot(
                    r.t, r["u"][:, k], label=f"$u_{k + 1}$", ls="-" if k == 0 else (0, (4, 1.5))
                )
            ax.set_ylabel(f"$u_k$ ({name})")
            ax.legend(loc="upper left", ncols=2)
            if u_ylim is not None:
                ax.set_ylim(*u_ylim)
            else:  # a start-up spike: zoom on the settled signal in an inset
                zoom_inset(ax, r.t, r["u"], onsets=_onsets(r))
        ax_k = axes[1, 1]
        for name, r in runs.items():
            key = "k" if "k" in r.signals else "rho_hat"
            lab = "$k$ (ARFTC)" if key == "k" else r"$\hat\varrho$ (RAC)"
            ax_k.plot(r.t, r[key], color=COLORS.get(name), ls=STYLES.get(name, "-"), label=lab)
        ax_k.set_ylabel(r"$k$, $\hat\varrho$")
        ax_k.legend(loc="best")
        first = next(iter(runs.values()))
        for ax, tag in zip(axes.ravel(), "abcd", strict=True):
            ax.set_xlabel("$t$ (s)")
            ax.set_xlim(first.t[0], first.t[-1])
            ax.set_title(f"({tag})", fontsize=8)
            _mark_faults(ax, _onsets(first), label=ax is ax_e)
        return save_figure(fig, path, formats)


def figure_diagnostics(s: dict, path: Path, formats: Sequence[str] = FIGURE_FORMATS) -> list[Path]:
    """Diagnostics of one protocol's Case 2 runs (the series of
    :func:`arftc.report.reproduce.diagnostics`): (a) the learned ``W_i' phi(y)`` at the end
    of the run against the true ``f_i(y)`` over the range of ``y`` visited; (b) the
    approximation error ``f_i(y(t)) - W_i(t)' phi(y(t))``; (c) ``N(k(t))`` of ARFTC; (d) the
    effective step-1 gains, ARFTC ``|N(k)| (c1 + d1)`` and RAC ``|rhohat| (c1 + d1)``."""
    import numpy as np

    with journal_style():
        fig = new_figure(DOUBLE_COLUMN, 4.6)
        axes = fig.subplots(2, 2)
        ax_f, ax_e, ax_n, ax_g = axes.ravel()
        fit, t = s["fit"], s["t"]
        for i in range(fit["truth"].shape[1]):
            c = f"C{i}"
            ax_f.plot(fit["y"], fit["truth"][:, i], color=c, label=f"$f_{i + 1}(y)$")
            ax_f.plot(
                fit["y"], fit["learned"][:, i], color=c, ls=(0, (4, 1.5)),
                label=rf"$\hat W_{i + 1}^\top\phi(y)$ (end)",
            )  # fmt: skip
            ax_e.plot(t, s["truth"][:, i] - s["learned"][:, i], color=c, lw=0.8,
                      label=rf"$f_{i + 1} - \hat W_{i + 1}^\top\phi$")  # fmt: skip
        ax_f.set_xlabel("$y$")
        ax_f.set_ylabel("true and learned $f_i$")
        ax_f.legend(loc="best", fontsize=6)
        ax_e.axvline(s["window_from"], color="0.5", lw=0.6, ls=":")
        ax_e.set_ylabel("approximation error")
        ax_e.legend(loc="best", fontsize=6)
        ax_n.plot(t, s["N"], color=COLORS["ARFTC"])
        ax_n.axhline(0.0, color="0.5", lw=0.6)
        ax_n.set_ylabel("$N(k(t))$ (ARFTC)")
        ax_g.plot(t, s["gain_arftc"], color=COLORS["ARFTC"], label=r"ARFTC $|N(k)|(c_1+d_1)$")
        ax_g.plot(s["t_rac"], s["gain_rac"], color=COLORS["RAC"], ls=STYLES["RAC"],
                  label=r"RAC $|\hat\varrho|(c_1+d_1)$")  # fmt: skip
        pos = np.concatenate([s["gain_arftc"], s["gain_rac"]])
        if np.all(pos > 0):
            ax_g.set_yscale("log")
        ax_g.set_ylabel("step-1 gain")
        ax_g.legend(loc="best", fontsize=6)
        for ax in (ax_e, ax_n, ax_g):
            ax.set_xlabel("$t$ (s)")
            ax.set_xlim(t[0], t[-1])
            _mark_faults(ax, s["onsets"], label=False)
        for ax, tag in zip(axes.ravel(), "abcd", strict=True):
            ax.set_title(f"({tag}) {s['title']}" if tag == "a" else f"({tag})", fontsize=8)
        return save_figure(fig, path, formats)
