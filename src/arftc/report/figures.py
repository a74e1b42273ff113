"""Figures 1-4 of the paper, redrawn from our runs in a journal style."""

from __future__ import annotations

from pathlib import Path

from ..plots import (
    DOUBLE_COLUMN,
    SINGLE_COLUMN,
    _mark_faults,
    journal_style,
    new_figure,
    save_figure,
)
from ..simulate.result import Result

__all__ = ["figure1", "figure2", "figure_comparison"]

COLORS = {"ARFTC": "#0072B2", "RAC": "#D55E00"}
STYLES = {"ARFTC": "-", "RAC": (0, (5, 1.5))}


def _onsets(r: Result) -> list[float]:
    return [float(b) for b in r.meta.get("breakpoints", []) if r.t[0] < b <= r.t[-1]]


def figure1(r: Result, path: Path) -> list[Path]:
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
        return save_figure(fig, path)


def figure2(r: Result, path: Path) -> list[Path]:
    """Fig. 2: Case 1 control signals (a) and tracking error (b), ARFTC."""
    with journal_style():
        fig = new_figure(DOUBLE_COLUMN, 2.5)
        ax1, ax2 = fig.subplots(1, 2)
        for k in range(r["u"].shape[1]):
            ax1.plot(r.t, r["u"][:, k], label=f"$u_{k + 1}$", ls="-" if k == 0 else (0, (4, 1.5)))
        ax1.set_ylabel("$u_k$")
        ax1.legend(loc="best")
        ax2.plot(r.t, r.z1, color=COLORS["ARFTC"])
        ax2.set_ylabel("$z_1 = y - y_r$")
        for ax, tag in ((ax1, "(a)"), (ax2, "(b)")):
            ax.set_xlabel("$t$ (s)")
            ax.set_xlim(r.t[0], r.t[-1])
            ax.set_title(tag, fontsize=8)
        return save_figure(fig, path)


def figure_comparison(
    runs: dict[str, Result],
    path: Path,
    *,
    error_ylim: float | None = None,
    u_ylim: tuple[float, float] | None = None,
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
        return save_figure(fig, path)
