"""Success rate against each drawn parameter: binned success curves with Wilson intervals.

For a robustness family (a campaign whose draws move the unknown parts of the plant, the
gains or the faults), the overall success rate hides *where* a controller stops working.
Here the runs of each variant are grouped by the value of one drawn parameter at a time
(the others vary freely within their ranges, so each curve is a marginal), and each bin
gets its success count, rate and 95 % Wilson score interval.

Bins
----
``bins`` bins per parameter, the same edges for every variant:

* a ``loguniform`` draw: log-spaced edges on its ``[low, high]``;
* a ``uniform`` draw (or a ``truncnormal`` with both bounds): evenly spaced edges on its
  range;
* anything else (``normal``, the named values of ``expr``/``template`` draws): evenly spaced
  on the range of the values drawn;
* a ``choice`` or ``grid`` draw, or a named value with at most ``bins`` distinct values:
  one bin per value.

Bins are half-open ``[low, high)`` except the last, which is closed; a run whose value is
missing or not finite is left out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .draws import Draw

__all__ = ["Bin", "SuccessCurve", "bin_edges", "binned_success", "success_curves"]


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a success rate ``k / n``."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


@dataclass(frozen=True)
class Bin:
    """One bin of a success curve: its range and the runs that fell in it."""

    low: float
    high: float
    n: int
    successes: int
    log: bool = False

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """The 95 % Wilson score interval of :attr:`rate`."""
        return wilson(self.successes, self.n)

    @property
    def centre(self) -> float:
        """The bin's centre (geometric on a log axis)."""
        if self.log and self.low > 0:
            return math.sqrt(self.low * self.high)
        return 0.5 * (self.low + self.high)


@dataclass(frozen=True)
class SuccessCurve:
    """The binned success of every variant against one drawn parameter."""

    key: str
    edges: tuple[float, ...]
    log: bool
    categorical: bool
    variants: dict[str, tuple[Bin, ...]]
    how: str  # how the bins were chosen, for the summary's text


def bin_edges(
    values: np.ndarray,
    bins: int,
    *,
    low: float | None = None,
    high: float | None = None,
    log: bool = False,
) -> np.ndarray:
    """``bins + 1`` edges on ``[low, high]`` (the range of the finite ``values`` by default),
    log-spaced with ``log`` (which needs a positive range)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo = float(v.min()) if low is None else float(low)
    hi = float(v.max()) if high is None else float(high)
    if log and lo > 0:
        return np.geomspace(lo, hi, bins + 1)
    return np.linspace(lo, hi, bins + 1)


def binned_success(
    x: Sequence[float] | np.ndarray,
    success: Sequence[bool] | np.ndarray,
    edges: Sequence[float] | np.ndarray,
    *,
    log: bool = False,
) -> tuple[Bin, ...]:
    """Success counts of the runs with parameter values ``x`` in each bin of ``edges``.

    Bins are ``[e_i, e_{i+1})``, the last one closed; values outside ``[e_0, e_-1]`` or
    not finite are left out.

    Examples
    --------
    >>> b = binned_success([0.1, 0.4, 0.6, 1.0], [True, False, True, True], [0.0, 0.5, 1.0])
    >>> [(x.n, x.successes) for x in b]
    [(2, 1), (2, 2)]
    """
    xs = np.asarray(x, dtype=float)
    ok = np.asarray(success, dtype=bool)
    e = np.asarray(edges, dtype=float)
    keep = np.isfinite(xs) & (xs >= e[0]) & (xs <= e[-1])
    idx = np.clip(np.searchsorted(e, xs[keep], side="right") - 1, 0, e.size - 2)
    n = np.bincount(idx, minlength=e.size - 1)
    k = np.bincount(idx, weights=ok[keep].astype(float), minlength=e.size - 1)
    return tuple(
        Bin(float(e[i]), float(e[i + 1]), int(n[i]), int(k[i]), log) for i in range(e.size - 1)
    )


def _categories(x: np.ndarray, success: np.ndarray, values: np.ndarray) -> tuple[Bin, ...]:
    return tuple(
        Bin(float(v), float(v), int(np.sum(x == v)), int(np.sum(success[x == v]))) for v in values
    )


def _value(r: Mapping[str, Any], key: str) -> float:
    v = r["params"].get(key, math.nan)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    return float(v) if ok else math.nan


def success_curves(
    rows: Mapping[str, Sequence[Mapping[str, Any]]],
    keys: Sequence[str],
    draws: Sequence[Draw],
    bins: int,
) -> list[SuccessCurve]:
    """One :class:`SuccessCurve` per key of ``keys`` (numeric drawn parameters), over the
    stored ``rows`` of each variant (dicts with ``params`` and ``success``)."""
    by_key = {d.key: d.dist for d in draws if d.dist is not None}
    curves = []
    for key in keys:
        xs = {v: np.array([_value(r, key) for r in rs]) for v, rs in rows.items()}
        ss = {v: np.array([bool(r["success"]) for r in rs], dtype=bool) for v, rs in rows.items()}
        every = np.concatenate([a for a in xs.values()]) if xs else np.zeros(0)
        every = every[np.isfinite(every)]
        if not every.size:
            continue
        distinct = np.unique(every)
        dist = by_key.get(key)
        discrete = dist.kind in ("choice", "grid") if dist is not None else distinct.size <= bins
        if discrete:
            curves.append(
                SuccessCurve(
                    key,
                    tuple(map(float, distinct)),
                    False,
                    True,
                    {v: _categories(xs[v], ss[v], distinct) for v in rows},
                    "one bin per value",
                )
            )
            continue
        low = high = None
        log = False
        how = f"{bins} evenly spaced bins on the range drawn"
        if dist is not None and dist.kind in ("uniform", "loguniform"):
            low, high, log = dist.low, dist.high, dist.kind == "loguniform"
            spacing = "log-spaced" if log else "evenly spaced"
            how = f"{bins} {spacing} bins on [{low:g}, {high:g}]"
        elif dist is not None and dist.low is not None and dist.high is not None:
            low, high = dist.low, dist.high
            how = f"{bins} evenly spaced bins on [{low:g}, {high:g}]"
        edges = bin_edges(every, bins, low=low, high=high, log=log)
        curves.append(
            SuccessCurve(
                key,
                tuple(map(float, edges)),
                log,
                False,
                {v: binned_success(xs[v], ss[v], edges, log=log) for v in rows},
                how,
            )
        )
    return curves


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.0f}"


def _range(b: Bin, last: bool, categorical: bool) -> str:
    if categorical:
        return f"{b.low:.4g}"
    return f"[{b.low:.4g}, {b.high:.4g}{']' if last else ')'}"


def curves_markdown(curves: Sequence[SuccessCurve]) -> list[str]:
    """The summary's section: one table per parameter, a column per variant."""
    if not curves:
        return []
    lines = [
        "## Success against each drawn parameter",
        "",
        "Runs grouped by one drawn parameter at a time (the others vary over their ranges);"
        " each cell: successes / runs, rate, 95% Wilson interval (percent).",
        "",
    ]
    for c in curves:
        names = list(c.variants)
        lines += [
            f"### `{c.key}` ({c.how})",
            "",
            "| bin | " + " | ".join(names) + " |",
            "|---|" + "---|" * len(names),
        ]
        nb = len(next(iter(c.variants.values())))
        for i in range(nb):
            first = c.variants[names[0]][i]
            cells = []
            for v in names:
                b = c.variants[v][i]
                lo, hi = b.interval
                cells.append(f"{b.successes}/{b.n}, {_pct(b.rate)}% [{_pct(lo)}, {_pct(hi)}]")
            row = " | ".join([_range(first, i == nb - 1, c.categorical), *cells])
            lines.append(f"| {row} |")
        lines.append("")
    return lines


def plot_curves(curves: Sequence[SuccessCurve], colors: Mapping[str, str]) -> Any:
    """A panel per parameter: success rate per bin with its Wilson interval, per variant."""
    from matplotlib.ticker import NullFormatter

    from ..plots import DOUBLE_COLUMN, new_figure

    ncols = min(3, len(curves))
    nrows = math.ceil(len(curves) / ncols)
    fig = new_figure(DOUBLE_COLUMN, 2.0 * nrows + 0.3)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, c in zip(axes, curves, strict=False):
        nv = len(c.variants)
        for j, (v, bins) in enumerate(c.variants.items()):
            has = [b for b in bins if b.n]
            if not has:
                continue
            # a small offset per variant, so the intervals do not hide each other
            width = [(b.high - b.low) if not c.categorical else 0.0 for b in has]
            shift = (j - (nv - 1) / 2) * 0.08
            if c.log:
                x = np.array([b.centre * (b.high / b.low) ** shift for b in has])
            else:
                x = np.array([b.centre + shift * w for b, w in zip(has, width, strict=True)])
            rate = np.array([b.rate for b in has])
            lo = np.array([b.interval[0] for b in has])
            hi = np.array([b.interval[1] for b in has])
            ax.errorbar(
                x,
                rate,
                yerr=np.clip([rate - lo, hi - rate], 0.0, None),  # rounding at 0 and 1
                color=colors.get(v),
                marker="o",
                ms=3,
                lw=1,
                capsize=2,
                label=v,
            )
        if c.log:
            ax.set_xscale("log")
        # ticks at the bin edges (or the values), plain numbers on either axis
        ax.set_xticks(c.edges, [f"{e:.2g}" for e in c.edges])
        ax.xaxis.set_minor_formatter(NullFormatter())
        if not c.categorical:
            ax.set_xlim(c.edges[0], c.edges[-1])
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel(c.key)
        ax.set_ylabel("success rate")
    for ax in axes[len(curves) :]:
        ax.set_visible(False)
    axes[0].legend(loc="best")
    return fig
