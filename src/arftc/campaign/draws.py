"""Distributions of a campaign's parameters and the seeded draws of each run.

Seeding
-------
One integer ``seed`` fixes every draw. Run ``i`` (its draw index, see below) gets the child
``SeedSequence(seed, spawn_key=(i,))`` -- exactly ``SeedSequence(seed).spawn(n)[i]`` for any
``n > i`` -- and each drawn key its own grandchild ``SeedSequence(seed, spawn_key=(i,
crc32(key)))``. So the values of a run depend only on ``(seed, i, key)``: not on the worker
that runs it, the number of workers, the order of execution, or the other keys of the spec
(adding a parameter leaves the draws of the others unchanged).

Grids
-----
``dist = "grid"`` entries are not random: they span a full-factorial set of *cells*
(C order, entries in file order). Run ``r`` is draw ``i = r // n_cells`` in cell ``r %
n_cells``, so every cell sees the same random values for draw ``i`` (paired comparisons
across the grid) and growing ``runs`` only appends run IDs.
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._fields import number
from ..expressions import ExpressionError, parse

__all__ = [
    "DISTRIBUTIONS",
    "PLACEHOLDER",
    "Distribution",
    "Draw",
    "draw_run",
    "run_seed",
]

#: The distributions and their parameters (required, optional).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ()),
    "truncnormal": (("mean", "std"), ("low", "high")),
    "choice": (("values",), ("weights",)),
    "grid": (("values",), ()),
}


def _plain(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


@dataclass(frozen=True)
class Distribution:
    """One distribution: ``kind`` (a key of :data:`DISTRIBUTIONS`) and its parameters.

    Parameters
    ----------
    kind : str
        The distribution (the key ``dist`` of files): uniform, loguniform, normal,
        truncnormal, choice or grid (a full-factorial sweep, not random).
    low, high : float
        The bounds (uniform, loguniform with ``low > 0``, truncnormal: either or both).
    mean, std : float
        Mean and standard deviation (> 0) of a normal or truncated normal.
    values : sequence
        The values of a choice or a grid (any TOML values, tables too).
    weights : sequence of float
        Relative weights (>= 0) of a choice's values; equal by default.
    """

    kind: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: tuple[Any, ...] = ()
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        """The rules of each kind (ValueError), besides the types a file's schema checks."""
        kind, lo, hi, std = self.kind, self.low, self.high, self.std
        if kind not in DISTRIBUTIONS:
            raise ValueError(
                f"unknown distribution {kind!r}; choose one of {', '.join(DISTRIBUTIONS)}"
            )
        missing = [k for k in DISTRIBUTIONS[kind][0] if getattr(self, k) in (None, ())]
        if missing:
            raise ValueError(f"a {kind} distribution needs {' and '.join(missing)}")
        if kind in ("uniform", "loguniform", "truncnormal") and lo is not None and hi is not None:
            if not lo < hi:
                raise ValueError(f"high must be greater than low = {number(lo)}, got {number(hi)}")
        if kind == "loguniform" and not lo > 0:  # type: ignore[operator]
            raise ValueError(f"low must be > 0 for a log-uniform distribution, got {number(lo)}")
        if kind in ("normal", "truncnormal") and not std > 0:  # type: ignore[operator]
            raise ValueError(f"std must be > 0, got {number(std)}")
        if kind == "truncnormal" and lo is None and hi is None:
            raise ValueError("a truncated normal needs low, high or both")
        w = self.weights
        if w is not None and (
            len(w) != len(self.values) or min(w, default=0) < 0 or not sum(w) > 0
        ):
            raise ValueError(
                f"weights: expected {len(self.values)} numbers >= 0 (one per value) with a "
                "positive sum"
            )
        if w is not None and not math.isfinite(sum(w)):  # the draw's cumsum would be inf
            raise ValueError("weights: their sum overflows; scale them down")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Distribution:
        """The inverse of :meth:`to_dict` (arrays become tuples)."""
        kw: dict[str, Any] = {
            k: tuple(x) if isinstance(x, list) else x for k, x in d.items() if k != "dist"
        }
        return cls(d["dist"], **kw)

    @property
    def is_grid(self) -> bool:
        return self.kind == "grid"

    def sample(self, rng: np.random.Generator) -> Any:
        """One value; every kind uses a fixed number of draws from ``rng``."""
        k = self.kind
        if k == "uniform":
            assert self.low is not None and self.high is not None
            return float(self.low + (self.high - self.low) * rng.random())
        if k == "loguniform":
            assert self.low is not None and self.high is not None
            a, b = math.log(self.low), math.log(self.high)
            return float(math.exp(a + (b - a) * rng.random()))
        if k == "normal":
            assert self.mean is not None and self.std is not None
            return float(self.mean + self.std * rng.standard_normal())
        if k == "truncnormal":
            return self._truncnormal(rng.random())
        if k == "choice":
            w = np.asarray(self.weights if self.weights else [1.0] * len(self.values), float)
            cum = np.cumsum(w)
            j = int(np.searchsorted(cum, rng.random() * cum[-1], side="right"))
            return self.values[min(j, len(self.values) - 1)]
        raise ValueError(f"{k!r} values are not drawn at random")

    def share_from(self, x: float) -> float:
        """The probability that a draw is ``>= x`` (of a grid: the share of its values);
        values that are no numbers count as below."""
        k, lo, hi = self.kind, self.low, self.high
        if k == "uniform":
            assert lo is not None and hi is not None
            return min(1.0, max(0.0, (hi - x) / (hi - lo)))
        if k == "loguniform":
            assert lo is not None and hi is not None
            span = math.log(hi) - math.log(lo)
            return 1.0 if x <= lo else 0.0 if x > hi else (math.log(hi) - math.log(x)) / span
        if k in ("normal", "truncnormal"):
            from scipy.stats import norm, truncnorm  # here: 0.7 s of every CLI start otherwise

            assert self.mean is not None and self.std is not None
            z = (x - self.mean) / self.std
            if k == "normal":
                return float(norm.sf(z))
            # truncnorm's own survival function: a window far in a tail has no mass in
            # ndtr's floats (both bounds' CDFs round to 0 or 1)
            return float(truncnorm.sf(z, *self._standard_bounds()))
        w = self.weights or (1.0,) * len(self.values)
        above = sum(wi for v, wi in zip(self.values, w, strict=True) if _at_least(v, x))
        return above / sum(w)

    def _standard_bounds(self) -> tuple[float, float]:
        """A truncated normal's bounds in standard deviations from its mean."""
        assert self.mean is not None and self.std is not None
        lo = -math.inf if self.low is None else (self.low - self.mean) / self.std
        hi = math.inf if self.high is None else (self.high - self.mean) / self.std
        return lo, hi

    def _truncnormal(self, u: float) -> float:
        """Inverse-CDF draw from N(mean, std) restricted to [low, high].

        In log space, the method of :data:`scipy.stats.truncnorm` (its ``ppf``, here without
        its per-call overhead of ~0.2 ms): far in a tail both bounds' CDFs underflow, their
        logs do not, so such a window is drawn from its density, not pinned to a bound.
        """
        from scipy.special import log_ndtr, ndtri_exp

        assert self.mean is not None and self.std is not None
        lo, hi = self._standard_bounds()
        flip = lo > 0  # work in the lower tail, where log_ndtr keeps its precision
        if flip:
            lo, hi = -hi, -lo
        log_p0, log_p1 = float(log_ndtr(lo)), float(log_ndtr(hi))
        # log 0 = -inf gives the lower bound: u = 0, or bounds equal once standardised
        with np.errstate(divide="ignore"):
            log_mass = log_p1 + np.log1p(-np.exp(log_p0 - log_p1))
            log_p = np.logaddexp(log_p0, np.log(u) + log_mass)
        z = float(ndtri_exp(log_p))
        if flip:
            z = -z
        x = self.mean + self.std * z
        if self.low is not None:  # mean + std * z may round just outside
            x = max(x, self.low)
        if self.high is not None:
            x = min(x, self.high)
        return float(x)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"dist": self.kind}
        for name in ("low", "high", "mean", "std"):
            v = getattr(self, name)
            if v is not None:
                out[name] = v
        if self.kind in ("choice", "grid"):
            out["values"] = list(self.values)
        if self.weights is not None:
            out["weights"] = list(self.weights)
        return out


PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _at_least(v: Any, x: float) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v >= x


def _text(v: Any) -> str:
    """A drawn value as text inside an expression (negative numbers in parentheses)."""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, (int, float)):
        s = repr(float(v)) if isinstance(v, float) else str(v)
        return f"({s})" if s.startswith("-") else s
    return str(v)


@dataclass(frozen=True)
class Draw:
    """One entry of ``[draws]``: the value of scenario key ``key`` in each run.

    Exactly one of ``dist`` (a plain distribution), ``template`` (an expression string with
    ``{name}`` placeholders, filled with the values of ``vars``; the scenario loader parses
    it) or ``expr`` (a numeric expression in the names of ``vars``, evaluated to a float,
    e.g. ``"s*m"`` for a sign times a size).

    Parameters
    ----------
    key : str
        The scenario key path drawn.
    dist : Distribution
        A plain distribution of the value.
    template : str
        An expression string with ``{name}`` placeholders, one per entry of ``vars``.
    expr : str
        A numeric expression in the names of ``vars``.
    vars : table of distributions
        The named variables of ``template`` or ``expr``, each drawn from its distribution.
    """

    key: str
    dist: Distribution | None = None
    template: str | None = None
    expr: str | None = None
    vars: Mapping[str, Distribution] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if sum(x is not None for x in (self.dist, self.template, self.expr)) != 1:
            raise ValueError("needs exactly one of dist, template (a string) or expr (a number)")
        if self.template is not None:
            missing = sorted(set(PLACEHOLDER.findall(self.template)) - set(self.vars))
            if missing:
                raise ValueError(f"template: placeholder {{{missing[0]}}} is not in vars")
        if self.expr is not None:
            try:
                parse(self.expr, list(self.vars))
            except ExpressionError as exc:
                raise ValueError(f"expr: invalid expression {self.expr!r}: {exc}") from None
        if any(v.is_grid for v in self.vars.values()):
            raise ValueError("a grid cannot be a template variable")
        if self.expr is not None:
            self._check_numeric_vars()

    def _check_numeric_vars(self) -> None:
        """An expression is evaluated on numbers: a choice of strings or tables cannot feed it."""
        for name, d in self.vars.items():
            bad = [v for v in d.values if not isinstance(v, (int, float))]
            if bad:
                raise ValueError(
                    f"vars.{name}: an expr variable takes numbers, got {bad[0]!r} among its values"
                )

    @classmethod
    def from_dict(cls, key: str, d: Mapping[str, Any]) -> Draw:
        """The draw of ``key`` from its table (the inverse of :meth:`to_dict`)."""
        if "dist" in d:
            return cls(key, dist=Distribution.from_dict(d))
        return cls(
            key, **{**d, "vars": {n: Distribution.from_dict(x) for n, x in d["vars"].items()}}
        )

    @property
    def is_grid(self) -> bool:
        return self.dist is not None and self.dist.is_grid

    @property
    def stream(self) -> int:
        """The key's fixed spawn-key component (CRC-32 of the key path)."""
        return zlib.crc32(self.key.encode("utf-8"))

    def value(self, rng: np.random.Generator) -> tuple[Any, dict[str, Any]]:
        """The value for the scenario and the named values drawn for it (``{}`` if plain)."""
        if self.dist is not None:
            return _plain(self.dist.sample(rng)), {}
        vals = {name: _plain(d.sample(rng)) for name, d in self.vars.items()}
        if self.template is not None:
            return PLACEHOLDER.sub(lambda m: _text(vals[m.group(1)]), self.template), vals
        assert self.expr is not None
        return float(parse(self.expr, list(vals)).evaluate(vals)), vals

    def to_dict(self) -> dict[str, Any]:
        if self.dist is not None:
            return self.dist.to_dict()
        out: dict[str, Any] = {}
        if self.template is not None:
            out["template"] = self.template
        if self.expr is not None:
            out["expr"] = self.expr
        out["vars"] = {k: d.to_dict() for k, d in self.vars.items()}
        return out


def grid_shape(draws: Sequence[Draw]) -> tuple[int, ...]:
    """Number of values of each grid entry, in file order (``()`` without grids)."""
    return tuple(len(d.dist.values) for d in draws if d.is_grid and d.dist is not None)


def n_cells(draws: Sequence[Draw]) -> int:
    return int(np.prod(grid_shape(draws), dtype=np.int64)) if grid_shape(draws) else 1


def run_seed(seed: int, index: int) -> int:
    """The recorded seed of draw ``index``: 63 bits of its child SeedSequence."""
    ss = np.random.SeedSequence(seed, spawn_key=(index,))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def draw_run(seed: int, draws: Sequence[Draw], run_id: int) -> dict[str, Any]:
    """The drawn parameters of run ``run_id``: ``{key: value}``, plus ``{"key:var": value}``
    for the named values of templates and expressions. Deterministic in ``(seed, run_id)``.
    """
    shape = grid_shape(draws)
    cells = int(np.prod(shape, dtype=np.int64)) if shape else 1
    index, cell = divmod(int(run_id), cells)
    cell_idx = np.unravel_index(cell, shape) if shape else ()
    out: dict[str, Any] = {}
    g = 0
    for d in draws:
        if d.is_grid:
            assert d.dist is not None
            out[d.key] = _plain(d.dist.values[int(cell_idx[g])])
            g += 1
            continue
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, d.stream)))
        value, named = d.value(rng)
        out[d.key] = value
        for name, v in named.items():
            out[f"{d.key}:{name}"] = v
    return out
